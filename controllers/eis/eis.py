"""Electronic image stabilization (EIS) on the MCPU: a crop window inside the sensor image, per video frame.

Thesis sec. 3.4: the Q6155-E's MCPU already runs an EIS on its gyro data ("to remove low amplitude vibration with
high frequency"); its future work (sec. 10.4-10.5) is to let the EIS and the mechanics cooperate by mid-ranging
(sec. 8.2, Fig. 8.5). This module is that EIS, pure (numpy, no simulator), fed only with what the MCPU has.

Image conventions (also those of the twin's records ``eis_*``, twin/loop/eis_part.py): sensor pixels, origin at
the sensor centre, +x right, +y down; the crop is a (1 - 2 m) W x (1 - 2 m) H window (m = ``margin_fraction`` per
side) centred at the *shift* (x, y) and rotated by the *roll*, positive counter-clockwise as a viewer sees the
image. A camera that rolls right (right side down, +twist about the optical axis) turns the scene counter-clockwise
in the image, so the crop that levels it is rotated by +twist.

Per frame k (mid-exposure time t_k = ``frame_offset_s`` + k / ``fps``), :meth:`Eis.update`:

1. feeds the gyro/accelerometer samples stamped t <= t_k - ``gyro_latency_s`` into its attitude filter (the
   quaternion complementary filter of controllers/estimation/quaternion.py, with the predictive stack's slow
   accelerometer gain: the horizon comes from the accelerometer, the wave band from the gyro);
2. extrapolates the attitude to t_k with the newest bias-corrected rate over t_k - t_newest + ``gyro_delay_s``
   (a sample stamped t carries the rate of t - the DLPF group delay); ``extrapolate = False`` holds it instead;
3. the target: the desired optical axis (the operator's desired attitude, yaw relative to the start-up heading as
   every estimator here) seen from the estimated camera, as image-plane angles e = (h, v) = (atan2(d_y, d_x),
   atan2(d_z, d_x)), d = R_est^T x_des (FRD: x optical, y right, z down), so the target's pixel is f tan(e);
4. centring (the high-pass of every EIS): the crop requests e - s with s <- s + a (e - s), a = 1 - exp(-dt/tau),
   tau = ``centering_tau_s`` (0: no centring: the crop follows the desired direction until the margin; with
   mid-ranging the mechanics centre the crop instead, sec. 8.2);
5. the roll: the twist of R_est about the optical axis relative to the desired attitude (the definition of the
   roll error in twin/evaluation/metrics.py), if ``rotate_crop``;
6. saturation: the roll first (zoom-independent: clamped to the largest that fits with no shift), then the shift
   per zoom within what the rotated crop leaves; a frame whose request did not fit is *saturated*. The margin used
   is m*/m, m* the smallest margin per side that would have held the requested crop.

The crop angles (after centring) also give the mechanics' mid-ranging input (:class:`MidRanging`): the pan/tilt
offsets that would bring the crop back to the centre (pan = h / cos(tilt), tilt = -v, small angles).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from controllers.core.interface import EncoderReading, ImuChunk
from controllers.core.rotations import R_body_from_ned
from controllers.core.validation import bad, finite, in_range, non_negative, positive
from controllers.estimation.quaternion import QuaternionAttitude, QuaternionSettings, quat_from_R

#: the MPU-6050's gyro DLPF group delay at DLPF_CFG 3 (4.8 ms; register map, register 26 table; docs/sources.md
#: sec. 2), the twin's default (twin/sensors/imu_params.py).
MPU6050_GYRO_DELAY_CFG3_S = 0.0048


def _eis_attitude() -> QuaternionSettings:
    # the predictive stack's gains (controllers/stacks/predictive.py PredictiveStackConfig: k_p 0.01 1/s,
    # k_i = k_p^2 / 2): on a boat the mount's horizontal accelerations leak into the horizon in proportion to k_p
    return QuaternionSettings(k_p_1_s=0.01, k_i_1_s2=0.00005)


@dataclass(frozen=True)
class EisSettings:
    """The EIS of the Q6155-E's MCPU (module doc). Angles in rad, times in s.

    fps: video frame rate (assumption: 30 fps, a common stream rate; the datasheet's maximum is 60 fps [3P],
        docs/sources.md sec. 1.1, as twin/evaluation/metrics.py CameraOptics). frame_offset_s: mid-exposure time
        of frame 0 (assumption: 0, frames locked to the twin's clock).
    margin_fraction: crop margin per side, of the width and of the height (assumption: 10 %, issue 11; EIS
        implementations crop 10-20 %). exposure_s: exposure time (assumption: 10 ms, a daylight video exposure
        at 30 fps; only the blur metric uses it).
    gyro_latency_s: the newest gyro sample the crop of frame k may use is stamped <= t_k - gyro_latency_s
        (assumption: 2 ms, one 500 Hz FIFO sample: the MCPU reads the FIFO at the frame's mid-exposure).
    gyro_delay_s: the DLPF group delay the EIS compensates (MPU6050_GYRO_DELAY_CFG3_S). extrapolate: predict the
        attitude from the newest sample to t_k with its rate (else hold it).
    rotate_crop: rotate the crop by the estimated roll. centering_tau_s: the centring time constant (0: none).
    width_px, height_px, hfov_wide_rad, hfov_tele_rad: the pinhole of the video (1920 x 1080, HFOV 66.7 ... 2.36
        deg [3P], docs/sources.md sec. 1.1; the same numbers as twin/evaluation/metrics.py CameraOptics, which
        this pure module must not import).
    desired_*_rad: the desired camera attitude in NED (yaw relative to the start-up heading), the crop's target.
    attitude: the EIS's own attitude filter (controllers/estimation/quaternion.py).
    """

    fps: float = 30.0
    frame_offset_s: float = 0.0
    margin_fraction: float = 0.10
    exposure_s: float = 0.010
    gyro_latency_s: float = 0.002
    gyro_delay_s: float = MPU6050_GYRO_DELAY_CFG3_S
    extrapolate: bool = True
    rotate_crop: bool = True
    centering_tau_s: float = 2.0
    width_px: int = 1920
    height_px: int = 1080
    hfov_wide_rad: float = math.radians(66.7)
    hfov_tele_rad: float = math.radians(2.36)
    desired_roll_rad: float = 0.0
    desired_pitch_rad: float = 0.0
    desired_yaw_rad: float = 0.0
    attitude: QuaternionSettings = field(default_factory=_eis_attitude)

    def __post_init__(self) -> None:
        c = "EisSettings"
        in_range(c, "fps", self.fps, 1.0, 240.0)
        in_range(c, "frame_offset_s", self.frame_offset_s, 0.0, 1.0)
        in_range(c, "margin_fraction", self.margin_fraction, 0.0, 0.45)
        if not 0.0 < self.exposure_s <= 1.0 / self.fps:
            raise bad(c, "exposure_s", self.exposure_s, f"a time in (0, 1/fps = {1.0 / self.fps:.4g}] s")
        in_range(c, "gyro_latency_s", self.gyro_latency_s, 0.0, 0.2)
        in_range(c, "gyro_delay_s", self.gyro_delay_s, 0.0, 0.05)
        non_negative(c, "centering_tau_s", self.centering_tau_s)
        for name in ("extrapolate", "rotate_crop"):
            if not isinstance(getattr(self, name), bool):
                raise bad(c, name, getattr(self, name), "true or false")
        for name in ("width_px", "height_px"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 16 <= v <= 100_000:
                raise bad(c, name, v, "an integer number of pixels in [16, 100000]")
        for name in ("hfov_wide_rad", "hfov_tele_rad"):
            v = getattr(self, name)
            finite(c, name, v)
            if not 0.0 < v < math.pi:
                raise bad(c, name, v, "an angle in (0, pi) rad")
        for name in ("desired_roll_rad", "desired_pitch_rad", "desired_yaw_rad"):
            finite(c, name, getattr(self, name))
        if not isinstance(self.attitude, QuaternionSettings):
            raise bad(c, "attitude", self.attitude, "a QuaternionSettings")

    def focal_px(self, zoom: str) -> float:
        """Pinhole focal length in pixels, f = (W/2) / tan(HFOV/2), of zoom "wide" or "tele"."""
        return 0.5 * self.width_px / math.tan(0.5 * (self.hfov_wide_rad if zoom == "wide" else self.hfov_tele_rad))

    def frame_time_s(self, k: int) -> float:
        return self.frame_offset_s + k / self.fps


ZOOMS = ("wide", "tele")


@dataclass(frozen=True)
class EisCrop:
    """The crop of one frame (module doc for the conventions).

    shift_px: {"wide": (x, y), "tele": (x, y)} on the sensor [px]; roll_rad: the crop's rotation (CCW in the
    image); saturated: {"wide": bool, "tele": bool}, the request did not fit; margin_used: {zoom: m*/m}
    (> 1 saturated; 0 with a zero margin and a centred request); angles_rad: the crop's request (h, v) after
    centring [rad]; joint_offset_rad: (pan, tilt) that would centre the crop (the mid-ranging input); ready: the
    attitude filter has calibrated (before, the crop stays centred).
    """

    t_s: float
    shift_px: dict
    roll_rad: float
    saturated: dict
    margin_used: dict
    angles_rad: tuple[float, float]
    joint_offset_rad: tuple[float, float]
    ready: bool


def _rotvec_exp(phi: np.ndarray) -> np.ndarray:
    """Rodrigues: exp([phi]x)."""
    th = float(np.linalg.norm(phi))
    K = np.array([[0.0, -phi[2], phi[1]], [phi[2], 0.0, -phi[0]], [-phi[1], phi[0], 0.0]])
    if th < 1e-12:
        return np.eye(3) + K
    return np.eye(3) + math.sin(th) / th * K + (1.0 - math.cos(th)) / th ** 2 * (K @ K)


def twist_rad(R_ned_body: np.ndarray, R_ned_des: np.ndarray) -> float:
    """Twist of the camera about the optical axis relative to the desired frame: 2 atan2(q_x, q_w) of
    q(R_des^T R_cam) (swing-twist split; twin/evaluation/metrics.py roll_error_rad)."""
    w, x, _, _ = quat_from_R(R_ned_des.T @ R_ned_body)
    a = 2.0 * math.atan2(x, w)
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class CropGeometry:
    """Which crops fit the sensor: a (1 - 2 m) W x (1 - 2 m) H window, shifted by (x, y) and rotated by theta,
    fits iff |x| + a|cos| + b|sin| <= W/2 and |y| + a|sin| + b|cos| <= H/2 (a, b its half sizes)."""

    def __init__(self, width_px: int, height_px: int, margin_fraction: float):
        self.W2, self.H2 = 0.5 * width_px, 0.5 * height_px
        self.m = margin_fraction
        self.a, self.b = (1.0 - 2.0 * self.m) * self.W2, (1.0 - 2.0 * self.m) * self.H2
        lo, hi = 0.0, 0.5 * math.pi                 # the largest roll with no shift (monotone up to pi/2 here)
        if self._room(0.0)[1] < 0.0:
            hi = 0.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if min(self._room(mid)) >= 0.0:
                lo = mid
            else:
                hi = mid
        self.roll_max_rad = lo

    def _room(self, theta: float) -> tuple[float, float]:
        c, s = abs(math.cos(theta)), abs(math.sin(theta))
        return self.W2 - (self.a * c + self.b * s), self.H2 - (self.a * s + self.b * c)

    def required_margin(self, x: float, y: float, theta: float) -> float:
        """m*: the smallest margin per side that holds the crop (x, y, theta) (>= 0.5: it cannot fit at all)."""
        c, s = abs(math.cos(theta)), abs(math.sin(theta))
        rx = (self.W2 - abs(x)) / (self.W2 * c + self.H2 * s)
        ry = (self.H2 - abs(y)) / (self.W2 * s + self.H2 * c)
        return max(0.0, 0.5 * (1.0 - min(rx, ry)))

    def clamp(self, x: float, y: float, theta: float) -> tuple[float, float, float, bool]:
        """(x, y, theta) clamped into the sensor, roll first; and whether anything was clamped."""
        th = min(max(theta, -self.roll_max_rad), self.roll_max_rad)
        rx, ry = self._room(th)
        rx, ry = max(rx, 0.0), max(ry, 0.0)
        xc, yc = min(max(x, -rx), rx), min(max(y, -ry), ry)
        return xc, yc, th, (xc != x or yc != y or th != theta)


class Eis:
    """The EIS, one :meth:`update` per video frame (module doc). Fed only with MCPU data: IMU chunks, encoders."""

    def __init__(self, settings: EisSettings | None = None):
        self.settings = s = settings if settings is not None else EisSettings()
        if not isinstance(s, EisSettings):
            raise bad("Eis", "settings", s, "an EisSettings")
        self.geometry = CropGeometry(s.width_px, s.height_px, s.margin_fraction)
        self.focal_px = {z: s.focal_px(z) for z in ZOOMS}
        self.R_des = R_body_from_ned(s.desired_roll_rad, s.desired_pitch_rad, s.desired_yaw_rad).T
        self.reset()

    def reset(self) -> None:
        self.filter = QuaternionAttitude(self.settings.attitude)
        self._t = np.zeros(0)
        self._g = np.zeros((0, 3))
        self._a = np.zeros((0, 3))
        self._last_gyro_s: np.ndarray | None = None
        self._slow: np.ndarray | None = None          # the centring state (h, v) [rad]
        self._t_prev: float | None = None
        self.frames = 0

    def _feed(self, t_cut: float) -> None:
        n = int(np.searchsorted(self._t, t_cut, side="right"))
        if n == 0:
            return
        g = self._g[:n]
        self.filter.update(ImuChunk(self._t[:n], g, self._a[:n]))
        ok = np.all(np.isfinite(g), axis=1)
        if ok.any():
            self._last_gyro_s = g[np.flatnonzero(ok)[-1]].copy()
        self._t, self._g, self._a = self._t[n:], self._g[n:], self._a[n:]

    def add_imu(self, imu: ImuChunk) -> None:
        """Buffer samples the MCPU has read (a tick without a frame); the next frames consume them."""
        if len(imu):
            self._t = np.concatenate((self._t, np.asarray(imu.t_s, dtype=float)))
            self._g = np.concatenate((self._g, np.asarray(imu.gyro_rad_s, dtype=float)))
            self._a = np.concatenate((self._a, np.asarray(imu.accel_m_s2, dtype=float)))

    def attitude_at(self, t_s: float) -> np.ndarray:
        """R_ned_body the EIS believes at t_s (after the samples fed so far; extrapolated, module doc step 2)."""
        s, f = self.settings, self.filter
        R = f.R_ned_body
        if s.extrapolate and self._last_gyro_s is not None and math.isfinite(f.t_last_s):
            w_s = self._last_gyro_s - f.gyro_bias_sensor_rad_s
            w_b = np.array([w_s[2], w_s[1], -w_s[0]])                # sensor -> FRD body
            R = R @ _rotvec_exp(w_b * (t_s - f.t_last_s + s.gyro_delay_s))
        return R

    def update(self, t_frame_s: float, imu: ImuChunk | None = None,
               encoders: EncoderReading | None = None) -> EisCrop:
        """The crop of the frame whose mid-exposure is at ``t_frame_s``. ``imu``: the samples the MCPU read since
        the last call (any not yet given; those newer than the frame's cut-off wait for later frames);
        ``encoders``: the latest reading (its tilt converts the crop into the mechanics' offset)."""
        s = self.settings
        finite("Eis.update", "t_frame_s", t_frame_s)
        if imu is not None:
            self.add_imu(imu)
        self._feed(t_frame_s - s.gyro_latency_s)
        self.frames += 1
        dt = (t_frame_s - self._t_prev) if self._t_prev is not None else 1.0 / s.fps
        self._t_prev = t_frame_s
        zero = {z: (0.0, 0.0) for z in ZOOMS}
        if not self.filter.ready:
            return EisCrop(t_frame_s, zero, 0.0, {z: False for z in ZOOMS}, {z: 0.0 for z in ZOOMS}, (0.0, 0.0),
                           (0.0, 0.0), False)
        R = self.attitude_at(t_frame_s)
        d = R.T @ self.R_des[:, 0]
        e = np.array([math.atan2(d[1], d[0]), math.atan2(d[2], d[0])])
        if s.centering_tau_s > 0.0:
            if self._slow is None:
                self._slow = e.copy()
            else:
                self._slow += (1.0 - math.exp(-max(dt, 0.0) / s.centering_tau_s)) * (e - self._slow)
            req = e - self._slow
        else:
            req = e
        theta = twist_rad(R, self.R_des) if s.rotate_crop else 0.0
        shift, sat, used = {}, {}, {}
        geo = self.geometry
        for z in ZOOMS:
            f = self.focal_px[z]
            # f tan(angle), kept finite for a target at or behind the image plane (it saturates anyway)
            x, y = (f * math.tan(min(max(a, -1.5), 1.5)) for a in req)
            need = geo.required_margin(x, y, theta)
            xc, yc, th, clamped = geo.clamp(x, y, theta)
            shift[z], sat[z] = (xc, yc), clamped
            used[z] = need / s.margin_fraction if s.margin_fraction > 0 else (0.0 if need == 0.0 else math.inf)
        roll = min(max(theta, -geo.roll_max_rad), geo.roll_max_rad)
        tilt = float(encoders.tilt_rad) if encoders is not None and math.isfinite(encoders.tilt_rad) else 0.0
        joint = (float(req[0]) / max(math.cos(tilt), 0.2), -float(req[1]))
        return EisCrop(t_frame_s, shift, roll, sat, used, (float(req[0]), float(req[1])), joint, True)


@dataclass(frozen=True)
class MidRangingSettings:
    """Mid-ranging (thesis sec. 8.2, Fig. 8.5): the mechanics (C2, large range, slow) drive the EIS's crop (C1,
    small range, fast) back to the middle of its range: offset' = crop joint offset / tau_s, clamped to
    +-limit_rad. tau_s: integral time (assumption: 2 s, slower than the mechanics' ~1 Hz loop so the two do not
    fight; fast enough to keep the wave band's slow offsets off the margin). limit_rad: assumption 5 deg."""

    tau_s: float = 2.0
    limit_rad: float = math.radians(5.0)

    def __post_init__(self) -> None:
        positive("MidRangingSettings", "tau_s", self.tau_s)
        positive("MidRangingSettings", "limit_rad", self.limit_rad)


class MidRanging:
    """C2 of Fig. 8.5 as an integrator on the EIS's joint offset (``feed`` per frame, ``step`` per MCPU tick)."""

    def __init__(self, settings: MidRangingSettings | None = None, period_s: float = 0.05):
        self.settings = settings if settings is not None else MidRangingSettings()
        positive("MidRanging", "period_s", period_s)
        self.period_s = float(period_s)
        self.reset()

    def reset(self) -> None:
        self.input_rad = (0.0, 0.0)
        self.offset_rad = [0.0, 0.0]

    def feed(self, pan_offset_rad: float, tilt_offset_rad: float) -> None:
        if math.isfinite(pan_offset_rad) and math.isfinite(tilt_offset_rad):
            self.input_rad = (float(pan_offset_rad), float(tilt_offset_rad))

    def step(self) -> tuple[float, float]:
        s, k = self.settings, self.period_s / self.settings.tau_s
        for i in (0, 1):
            self.offset_rad[i] = min(max(self.offset_rad[i] + k * self.input_rad[i], -s.limit_rad), s.limit_rad)
        return self.offset_rad[0], self.offset_rad[1]

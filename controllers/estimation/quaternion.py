"""Camera attitude on the unit quaternion: no Euler angles inside, so nothing is singular at tilt -90 deg.

Beyond the thesis (its Euler-angle Kalman/complementary filters in :mod:`controllers.estimation.attitude` stay the
reference). The filter is the explicit complementary filter on SO(3) with gyro-bias estimation (Mahony, Hamel,
Pflimlin, "Nonlinear complementary filters on the special orthogonal group", IEEE TAC 53(5), 2008, eqs 32-33),
run per 500 Hz sample (sec. 8.4) on the samples of one :class:`~controllers.core.interface.ImuChunk`.

State: q, the unit quaternion (w, x, y, z) of the camera's FRD body frame in NED (active: v_ned = R(q) v_body;
R(q) = R_ned_body = rotations.R_body_from_ned(roll, pitch, yaw)^T), and b, the gyro bias in FRD body coordinates.
Per sample k (h = t_k - t_(k-1); gyro and accelerometer turned into FRD with rotations.body_from_sensor)::

    f_k   = accel - a_lever                           specific force minus the known lever-arm terms (below)
    d     = -f_k / |f_k|                              measured down direction, body coordinates
    d_hat = R(q)^T e_down                             estimated down direction (the third row of R(q))
    w_mes = d x d_hat                                 |w_mes| = sin(angle between them)          (Mahony eq. 32)
    Omega = gyro - b + k_P w_mes                      (w_mes = 0 while the accelerometer is rejected)
    b    <- b - k_I w_mes h                                                                       (Mahony eq. 33)
    q    <- q (x) exp(Omega h / 2)                    exact exponential map (rate held over the sample)

Linearized about the truth (static camera), the tilt error e about a horizontal axis obeys
``e'' + k_P e' + k_I e = 0`` with ``e'(0) = -k_P e(0)``; without the integral term the large-angle solution is
``tan(e/2) = tan(e0/2) exp(-k_P t)``. The correction w_mes is perpendicular to the measured down direction, so it
never changes the heading, and the bias component along gravity is not observed (as in the thesis, eq. 4.29: yaw
is gyro-integrated relative to the start heading; no magnetometer).

Gains (default k_P = 0.227 1/s, k_I = 0.0236 1/s^2): per axis and about level, the linearized filter has the form
of the steady-state thesis Kalman filter (eqs 4.23-4.27: angle += (rate - b) h, b += K_2 (z - angle)) with
k_P = K_1/h and k_I = -K_2/h. The defaults are those steady-state gains for the thesis filter's own noise model
(:class:`~controllers.estimation.fusion.KalmanSettings` defaults, h = 2 ms), so on a level camera the two
estimators have the same roll/pitch dynamics: a 4.4 s time constant (crossover 0.036 Hz, below the 0.1-0.3 Hz wave
band, whose lever-arm accelerations the filter must not follow) and damping 0.74 (natural frequency 0.154 rad/s).
:func:`gains_from_kalman` solves the DARE (scipy) for other noise settings.

Acceleration rejection (the idea of x-io's Fusion/imufusion ``acceleration_rejection``): the accelerometer is
skipped for a sample when ``| |f| - g | > accel_norm_tolerance_m_s2``, or the angle between d and d_hat exceeds
``accel_rejection_angle_rad``, or ``|gyro - b| > max_rate_rad_s`` (slews, where lever-arm terms and the gyro's
scale error dominate). A leaky timer ``recovery_trigger`` rises by h while the norm/angle tests reject and falls by
h/9 while they pass; when it reaches ``rejection_timeout_s`` the filter is in *recovery*: the norm/angle tests are
ignored (a wrong estimate could otherwise reject the right gravity for ever) until a sample passes them again.
The rate test is never overridden. Skipped samples are still gyro-integrated.

Lever arm (optional): an accelerometer at r from a point O measures f = a_O + w x (w x r) + alpha x r - g. The
filter assumes a_O = 0 (O is not accelerating: a boat's centre of roll/pitch, a shaker's pivot; heave and surge are
NOT compensated) and removes the two rotational terms before using f as gravity:

* ``LeverArmSettings.imu_offset_body_m``: the IMU's position from O, fixed in the camera (the case where the
  camera turns rigidly about O, e.g. O = the pan/tilt pivot, or the motors held still on a rotating base); w is the
  camera's own bias-corrected gyro rate and alpha its backward difference, low-passed (``alpha_filter_tau_s``);
* :class:`BaseMotion`, per chunk: the base's rotation (w_base, alpha_base) and the pivot's position from the base's
  point O, all in camera FRD coordinates at this tick (the caller rotates them with the encoders), held over the
  chunk: the pivot's acceleration w_b x (w_b x r) + alpha_b x r, for a stabilized camera on a moving mast.

Start-up (sec. 4.5, the eq. 4.29 bias idea): the first valid sample's accelerometer gives the tilt (eqs 4.10-4.11)
and yaw = ``calibration.initial_yaw_rad``; then, while a still window of ``calibration.calibration_s`` is collected
(:class:`~controllers.estimation.attitude.YawSettings`: a moving sample restarts the window, a timeout falls back to
the mean of all samples), the window's mean gyro is the bias, the accelerometer correction runs with
``startup_gain_1_s`` and no integral term, and the rate about the estimated vertical is removed (the heading is
held, as the thesis holds yaw, without any Euler angle). The mean becomes b when the window completes.

Power-on self-calibration (controllers/calibration/, the predictive stack): :meth:`QuaternionAttitude.start_calibrated`
starts the filter at a given attitude with a given gyro bias, skips the still window, and from then on corrects
every accelerometer sample, f = M^-1 (a - b), before the tests and the correction above use it.

Samples that are not finite, clipped (>= 32767/32768 of full scale, like the thesis' estimator), or not later than
the previous one are rejected and counted; an empty chunk changes nothing; the state never becomes NaN.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from controllers.core.interface import ImuChunk
from controllers.core.rotations import R_body_from_ned, euler_from_R
from controllers.core.validation import bad, finite, in_range, non_negative, positive
from controllers.estimation.attitude import SATURATION_FRACTION, YawSettings, accel_roll_pitch
from controllers.estimation.fusion import STANDARD_GRAVITY_M_S2, KalmanSettings

#: MPU-6050 initial zero-rate-output tolerance +-20 deg/s (PS-MPU-6000A rev 3.4 sec. 6.1, docs/sources.md): the bias
#: estimate is clamped to it per axis (anti-windup).
ZRO_TOLERANCE_RAD_S = math.radians(20.0)


def gains_from_kalman(kalman: KalmanSettings, h_s: float = 0.002) -> tuple[float, float]:
    """(k_P [1/s], k_I [1/s^2]) equal to the steady-state gains of the thesis' per-axis Kalman filter (eqs 4.23-4.27)
    with this noise model and sample interval: K from the discrete algebraic Riccati equation, k_P = K_1/h,
    k_I = -K_2/h (the thesis' bias is subtracted from the rate; Mahony's b is too, with b' = -k_I w_mes)."""
    import scipy.linalg as sla  # only here: the filter itself is plain floats

    positive("gains_from_kalman", "h_s", h_s)
    F = np.array([[1.0, -h_s], [0.0, 1.0]])
    H = np.array([[1.0, 0.0]])
    Q = np.diag([kalman.q_angle_rad2(h_s), kalman.q_bias_rad2_s2(h_s)])
    R = np.array([[kalman.r_angle_rad2()]])
    P = sla.solve_discrete_are(F.T, H.T, Q, R)  # a-priori steady-state covariance
    K = P @ H.T / float((H @ P @ H.T + R)[0, 0])
    return float(K[0, 0]) / h_s, -float(K[1, 0]) / h_s


@dataclass(frozen=True)
class LeverArmSettings:
    """The IMU's position from a non-accelerating point O about which the camera turns rigidly (module doc).

    imu_offset_body_m: (forward, right, down) [m] in the camera's FRD frame. Default (0, 0, 0) = off (assumption:
    the MPU-6050 sits near the tilt axis; the twin's geometry gives the real figure).
    alpha_filter_tau_s: low-pass time constant [s] of the backward-difference angular acceleration. Assumption:
    20 ms; the gyro's 1.4e-3 rad/s per-sample noise differentiated over 2 ms is ~1 rad/s^2, filtered ~0.2 rad/s^2,
    and 20 ms lag is 2.5 % of a 0.2 Hz roll's period.
    """

    imu_offset_body_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    alpha_filter_tau_s: float = 0.02

    def __post_init__(self) -> None:
        r = self.imu_offset_body_m
        if not (isinstance(r, tuple) and len(r) == 3):
            raise bad("LeverArmSettings", "imu_offset_body_m", r, "a tuple of 3 finite lengths [m]")
        for v in r:
            finite("LeverArmSettings", "imu_offset_body_m", v)
        non_negative("LeverArmSettings", "alpha_filter_tau_s", self.alpha_filter_tau_s)

    @property
    def enabled(self) -> bool:
        return any(v != 0.0 for v in self.imu_offset_body_m)


@dataclass(frozen=True)
class QuaternionSettings:
    """Every setting of :class:`QuaternionAttitude` (module doc for the equations). Units in the names.

    * k_p_1_s, k_i_1_s2: Mahony gains; defaults = the thesis Kalman's steady state (:func:`gains_from_kalman`).
    * startup_gain_1_s: k_P while the still calibration runs. Assumption: 1 1/s (tau 1 s, the thesis' Fig. 4.2
      complementary filter): fast enough to average the first sample's 6 mg noise away in the 2 s window.
    * accel_norm_tolerance_m_s2: | |f| - g | above it rejects the sample. Assumption: 0.1 g; above the sensor's
      +-3 % sensitivity tolerance (PS-MPU-6000A sec. 6.2, docs/sources.md), below any manoeuvre worth rejecting.
    * accel_rejection_angle_rad: imufusion's default acceleration_rejection, 10 deg (docs/api_notes.md sec. 5).
    * rejection_timeout_s: imufusion's default rejection_timeout, 5 s.
    * max_rate_rad_s: |gyro - b| above it rejects the accelerometer. Assumption: 1 rad/s; ~3x a boat's peak roll
      rate, and at 1 rad/s a 0.1 m lever arm already adds 0.1 m/s^2 (0.6 deg).
    * max_bias_rad_s: per-axis clamp of b: the MPU-6050's initial ZRO tolerance, 20 deg/s.
    * gravity_m_s2: standard gravity (the accelerometer's unit g).
    * calibration: the still start of the thesis' estimator (:class:`YawSettings`: window, threshold, timeout,
      initial yaw). calibration_s = 0 turns it off (bias starts at 0).
    * lever_arm: :class:`LeverArmSettings`.
    * sample_period_s, max_sample_gap_s, gyro/accel full scales: as :class:`EstimatorSettings` (sec. 3.3, 8.4).
    """

    k_p_1_s: float = 0.227
    k_i_1_s2: float = 0.0236
    startup_gain_1_s: float = 1.0
    accel_norm_tolerance_m_s2: float = 0.1 * STANDARD_GRAVITY_M_S2
    accel_rejection_angle_rad: float = math.radians(10.0)
    rejection_timeout_s: float = 5.0
    max_rate_rad_s: float = 1.0
    max_bias_rad_s: float = ZRO_TOLERANCE_RAD_S
    gravity_m_s2: float = STANDARD_GRAVITY_M_S2
    calibration: YawSettings = field(default_factory=YawSettings)
    lever_arm: LeverArmSettings = field(default_factory=LeverArmSettings)
    sample_period_s: float = 0.002
    max_sample_gap_s: float = 0.05
    gyro_full_scale_rad_s: float = math.radians(250.0)
    accel_full_scale_m_s2: float = 8.0 * STANDARD_GRAVITY_M_S2

    def __post_init__(self) -> None:
        c = "QuaternionSettings"
        for name in ("k_p_1_s", "k_i_1_s2", "startup_gain_1_s"):
            non_negative(c, name, getattr(self, name))
        for name in ("accel_norm_tolerance_m_s2", "rejection_timeout_s", "max_rate_rad_s", "max_bias_rad_s",
                     "gravity_m_s2", "sample_period_s", "max_sample_gap_s", "gyro_full_scale_rad_s",
                     "accel_full_scale_m_s2"):
            positive(c, name, getattr(self, name))
        in_range(c, "accel_rejection_angle_rad", self.accel_rejection_angle_rad, 0.0, math.pi)
        if not isinstance(self.calibration, YawSettings):
            raise bad(c, "calibration", self.calibration, "a YawSettings")
        if not isinstance(self.lever_arm, LeverArmSettings):
            raise bad(c, "lever_arm", self.lever_arm, "a LeverArmSettings")
        if self.max_sample_gap_s < self.sample_period_s:
            raise bad(c, "max_sample_gap_s", self.max_sample_gap_s, f">= sample_period_s = {self.sample_period_s}")


class BaseMotion(NamedTuple):
    """The base's rotation for one chunk, in the camera's FRD coordinates at this tick (module doc, lever arm).

    omega_body_rad_s: the base's angular velocity; alpha_body_rad_s2: its angular acceleration; lever_arm_body_m:
    the pan/tilt pivot's position from the base's non-accelerating point O. The base term
    w x (w x r) + alpha x r is removed from every sample of the chunk.
    """

    omega_body_rad_s: tuple[float, float, float]
    alpha_body_rad_s2: tuple[float, float, float]
    lever_arm_body_m: tuple[float, float, float]

    def accel_m_s2(self) -> tuple[float, float, float]:
        w, a, r = (tuple(float(v) for v in x) for x in (self.omega_body_rad_s, self.alpha_body_rad_s2,
                                                        self.lever_arm_body_m))
        wxr = _cross(w, r)
        c1, c2 = _cross(w, wxr), _cross(a, r)
        return c1[0] + c2[0], c1[1] + c2[1], c1[2] + c2[2]


def _cross(a, b) -> tuple[float, float, float]:
    return a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]


def quat_from_R(R: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z), w >= 0, of a rotation matrix (Shepperd's method: the largest pivot)."""
    m = np.asarray(R, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    cand = (tr, m[0, 0], m[1, 1], m[2, 2])
    i = int(np.argmax(cand))
    if i == 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = (0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s)
    elif i == 1:
        s = 2.0 * math.sqrt(max(1.0 + m[0, 0] - m[1, 1] - m[2, 2], 0.0))
        q = ((m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s)
    elif i == 2:
        s = 2.0 * math.sqrt(max(1.0 - m[0, 0] + m[1, 1] - m[2, 2], 0.0))
        q = ((m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s)
    else:
        s = 2.0 * math.sqrt(max(1.0 - m[0, 0] - m[1, 1] + m[2, 2], 0.0))
        q = ((m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s)
    n = math.sqrt(sum(v * v for v in q))
    sign = -1.0 if q[0] < 0 else 1.0
    return tuple(float(sign * v / n) for v in q)  # type: ignore[return-value]


def R_from_quat(q) -> np.ndarray:
    """Rotation matrix of a unit quaternion (w, x, y, z) (active: v_ned = R v_body)."""
    w, x, y, z = (float(v) for v in q)
    return np.array([
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ])


class _StillCalibration:
    """Sec. 4.5 still-window gyro mean (the logic of AttitudeEstimator._calibrate, sensor frame)."""

    def __init__(self, s: YawSettings) -> None:
        self.s = s
        self.t_first_s = self.win_t0_s = 0.0
        self.win_n = self.all_n = 0
        self.win = [0.0, 0.0, 0.0]
        self.all = [0.0, 0.0, 0.0]

    def start(self, t: float) -> None:
        self.t_first_s = self.win_t0_s = t

    def update(self, t: float, g: tuple[float, float, float]) -> tuple[list[float], bool | None]:
        """Returns (mean to use now, None while running / True finished still / False finished by timeout)."""
        s, w, al = self.s, self.win, self.all
        self.all_n += 1
        for i in range(3):
            al[i] += g[i]
        n = self.win_n
        if n:
            dd = sum((g[i] - w[i] / n) ** 2 for i in range(3))
            if dd >= s.still_threshold_rad_s ** 2:  # moved: restart the window
                n, w[0], w[1], w[2], self.win_t0_s = 0, 0.0, 0.0, 0.0, t
        n += 1
        for i in range(3):
            w[i] += g[i]
        self.win_n = n
        mean = [v / n for v in w]
        if t - self.win_t0_s >= s.calibration_s:
            return mean, True
        if t - self.t_first_s >= s.calibration_timeout_s:
            return [v / self.all_n for v in al], False
        return mean, None


class QuaternionAttitude:
    """The camera's attitude in NED as a unit quaternion, from ImuChunks (module doc).

    Use: ``f = QuaternionAttitude(settings); f.update(chunk)`` every tick (``base=BaseMotion(...)`` optional), then
    read ``f.R_ned_body`` (3x3), ``f.quaternion_wxyz``, ``f.gyro_bias_body_rad_s``, the flags and counters, or
    ``f.diagnostics()`` (the keys of :attr:`SIGNALS`). ``f.ready`` is False until the first valid sample and while
    the still calibration runs.
    """

    SIGNALS = ("quat_w", "quat_x", "quat_y", "quat_z", "est_roll_rad", "est_pitch_rad", "est_yaw_rad",
               "axis_tilt_rad", "gyro_bias_x_rad_s", "gyro_bias_y_rad_s", "gyro_bias_z_rad_s", "accel_error_rad",
               "accel_ignored", "norm_rejected", "angle_rejected", "rate_rejected", "recovering", "recovery_trigger",
               "calibrating", "calibration_still", "accepted_samples", "rejected_samples", "accel_ignored_samples",
               "recovery_triggers", "filter_resets")

    def __init__(self, settings: QuaternionSettings | None = None) -> None:
        self.settings = s = settings if settings is not None else QuaternionSettings()
        if not isinstance(s, QuaternionSettings):
            raise bad("QuaternionAttitude", "settings", s, "a QuaternionSettings")
        self._g_lim = s.gyro_full_scale_rad_s * SATURATION_FRACTION
        self._a_lim = s.accel_full_scale_m_s2 * SATURATION_FRACTION
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self, R_ned_body: np.ndarray | None = None) -> None:
        """Power-on state. With ``R_ned_body`` the attitude starts there (not from the first accelerometer sample)."""
        s = self.settings
        self.q = (1.0, 0.0, 0.0, 0.0)
        self._initialized = False
        if R_ned_body is not None:
            R = np.asarray(R_ned_body, dtype=float)
            if R.shape != (3, 3) or not np.isfinite(R).all() or not np.allclose(R @ R.T, np.eye(3), atol=1e-6):
                raise bad("QuaternionAttitude.reset", "R_ned_body", R_ned_body, "a finite 3x3 rotation matrix")
            self.q = quat_from_R(R)
            self._initialized = True
        self.bias = [0.0, 0.0, 0.0]  # FRD body
        self.accel_correction = None  # power-on self-calibration (start_calibrated), cleared at power-on
        self.gyro_correction = None   # likewise, the gyro's sensitivity matrix
        self.calibrating = s.calibration.calibration_s > 0.0
        self.calibration_still = not self.calibrating
        self._cal = _StillCalibration(s.calibration)
        self._cal_started = False
        self.t_last_s = -math.inf
        self.accel_error_rad = 0.0
        self.accel_ignored = self.norm_rejected = self.angle_rejected = self.rate_rejected = False
        self.recovering = False
        self.recovery_trigger_s = 0.0
        self.accepted_samples = self.rejected_samples = self.accel_ignored_samples = 0
        self.recovery_triggers = self.filter_resets = 0
        self._omega_prev: tuple[float, float, float] | None = None
        self._alpha = [0.0, 0.0, 0.0]
        self._last_down = (0.0, 0.0, 1.0)

    def start_calibrated(self, R_ned_body: np.ndarray, gyro_bias_sensor_rad_s, accel_correction=None,
                         gyro_correction=None) -> None:
        """Start from a power-on self-calibration (controllers/calibration/sweep.py) instead of the still window:
        the attitude ``R_ned_body`` (camera FRD -> NED), the gyro bias (sensor frame, clamped to the ZRO
        tolerance) and ``accel_correction`` (an object with ``apply((N, 3)) -> (N, 3)``, e.g.
        controllers.calibration.solver.AccelCorrection: f = M^-1 (a - b)), applied to every later accelerometer
        sample before the filter uses it (the saturation test stays on the raw register values); likewise
        ``gyro_correction`` (e.g. controllers.calibration.gyro.GyroCorrection: w = M^-1 (g - b) + b) on the gyro."""
        bias = np.asarray(gyro_bias_sensor_rad_s, dtype=float)
        if bias.shape != (3,) or not np.all(np.isfinite(bias)):
            raise bad("QuaternionAttitude.start_calibrated", "gyro_bias_sensor_rad_s", gyro_bias_sensor_rad_s,
                      "3 finite rates [rad/s] (sensor frame)")
        for name, c in (("accel_correction", accel_correction), ("gyro_correction", gyro_correction)):
            if c is not None and not callable(getattr(c, "apply", None)):
                raise bad("QuaternionAttitude.start_calibrated", name, c, "None or an object with apply((N, 3)) -> (N, 3)")
        self.reset(R_ned_body)
        lim = self.settings.max_bias_rad_s
        bx, by, bz = (min(max(float(v), -lim), lim) for v in (bias[2], bias[1], -bias[0]))  # sensor -> FRD
        self.bias = [bx, by, bz]
        self.calibrating, self.calibration_still = False, True
        self.accel_correction = accel_correction
        self.gyro_correction = gyro_correction

    @property
    def ready(self) -> bool:
        return self._initialized and not self.calibrating

    @property
    def quaternion_wxyz(self) -> np.ndarray:
        return np.array(self.q)

    @property
    def R_ned_body(self) -> np.ndarray:
        """Camera FRD -> NED coordinates (= rotations.R_body_from_ned(roll, pitch, yaw)^T)."""
        return R_from_quat(self.q)

    @property
    def R_ned_sensor(self) -> np.ndarray:
        """Sensor (X_s, Y_s, Z_s) -> NED coordinates."""
        from controllers.core.rotations import R_BODY_FROM_SENSOR
        return self.R_ned_body @ R_BODY_FROM_SENSOR

    @property
    def optical_axis_ned(self) -> np.ndarray:
        """Unit vector of the optical axis (Z_s = FRD x) in NED."""
        return self.R_ned_body[:, 0]

    @property
    def gyro_bias_body_rad_s(self) -> np.ndarray:
        return np.array(self.bias)

    @property
    def gyro_bias_sensor_rad_s(self) -> np.ndarray:
        """The bias in the sensor frame (X_s, Y_s, Z_s) = (-z_b, y_b, x_b)."""
        b = self.bias
        return np.array([-b[2], b[1], b[0]])

    def euler_rpy_rad(self) -> tuple[float, float, float]:
        """(roll, pitch, yaw) of eq. 4.5 for plotting/comparison only (eqs 5.3-5.6: finite, degenerate at +-90 deg)."""
        return euler_from_R(self.R_ned_body.T)

    # ------------------------------------------------------------------ per chunk / per sample
    def update(self, imu: ImuChunk, base: BaseMotion | None = None) -> int:
        """Consume one chunk (any length, 0 included); returns the number of accepted samples."""
        n = len(imu)
        if n == 0:
            return 0
        t = np.asarray(imu.t_s, dtype=float)
        g = np.asarray(imu.gyro_rad_s, dtype=float)
        a = np.asarray(imu.accel_m_s2, dtype=float)
        with np.errstate(invalid="ignore"):
            ok = (np.abs(g) < self._g_lim).all(axis=1) & (np.abs(a) < self._a_lim).all(axis=1) & np.isfinite(t)
        if self.accel_correction is not None:
            a = self.accel_correction.apply(a)
        if self.gyro_correction is not None:   # after the saturation test, which is the raw registers'
            g = self.gyro_correction.apply(g)
        a_base = (0.0, 0.0, 0.0)
        if base is not None:
            a_base = base.accel_m_s2()
            if not all(math.isfinite(v) for v in a_base):
                a_base = (0.0, 0.0, 0.0)  # a NaN base motion is ignored, never propagated
        accepted = 0
        for ok_k, t_k, g_k, a_k in zip(ok.tolist(), t.tolist(), g.tolist(), a.tolist()):
            if ok_k and t_k > self.t_last_s:
                self._step(t_k, g_k, a_k, a_base)
                accepted += 1
            else:  # NaN/inf, clipped, repeated or backwards in time
                self.rejected_samples += 1
        self.accepted_samples += accepted
        if accepted and not (all(math.isfinite(v) for v in self.q) and all(math.isfinite(v) for v in self.bias)):
            self._recover()
        return accepted

    process = update  # the name AttitudeEstimator uses

    def _init_from_accel(self, fx: float, fy: float, fz: float) -> None:
        # eqs 4.10-4.11 on the sensor-frame reading (X_s, Y_s, Z_s) = (-z_b, y_b, x_b); finite everywhere
        roll, pitch = accel_roll_pitch(-fz, fy, fx)
        self.q = quat_from_R(R_body_from_ned(roll, pitch, self.settings.calibration.initial_yaw_rad).T)
        self._initialized = True

    def _step(self, t: float, g_s: list[float], a_s: list[float], a_base: tuple[float, float, float]) -> None:
        s = self.settings
        # sensor (X_s, Y_s, Z_s) -> FRD (x, y, z) = (Z_s, Y_s, -X_s)
        wx, wy, wz = g_s[2], g_s[1], -g_s[0]
        fx, fy, fz = a_s[2], a_s[1], -a_s[0]
        if not self._initialized:
            self._init_from_accel(fx, fy, fz)
        if self.t_last_s == -math.inf:
            dt = s.sample_period_s
        else:
            dt = min(t - self.t_last_s, s.max_sample_gap_s)
        self.t_last_s = t
        if not self._cal_started:
            self._cal.start(t)
            self._cal_started = True

        # gyro bias: the still window's running mean while calibrating, else the filter's state
        if self.calibrating:
            mean_s, done = self._cal.update(t, (g_s[0], g_s[1], g_s[2]))
            bx, by, bz = mean_s[2], mean_s[1], -mean_s[0]
            if done is not None:
                self.calibrating, self.calibration_still = False, done
                self.bias = [bx, by, bz]
        else:
            bx, by, bz = self.bias
        ox, oy, oz = wx - bx, wy - by, wz - bz

        # lever-arm compensation (module doc): own rotation about O, and the base's pivot acceleration
        la = s.lever_arm
        if la.enabled:
            if self._omega_prev is None:
                ax_, ay_, az_ = 0.0, 0.0, 0.0
            else:
                px, py, pz = self._omega_prev
                k = dt / (la.alpha_filter_tau_s + dt)
                al = self._alpha
                al[0] += k * ((ox - px) / dt - al[0])
                al[1] += k * ((oy - py) / dt - al[1])
                al[2] += k * ((oz - pz) / dt - al[2])
                ax_, ay_, az_ = al
            r = la.imu_offset_body_m
            om = (ox, oy, oz)
            c1 = _cross(om, _cross(om, r))
            c2 = _cross((ax_, ay_, az_), r)
            fx -= c1[0] + c2[0]
            fy -= c1[1] + c2[1]
            fz -= c1[2] + c2[2]
        self._omega_prev = (ox, oy, oz)
        fx -= a_base[0]
        fy -= a_base[1]
        fz -= a_base[2]

        # estimated down direction d_hat = R^T e_down (third row of R(q))
        qw, qx, qy, qz = self.q
        ex = 2.0 * (qx * qz - qw * qy)
        ey = 2.0 * (qy * qz + qw * qx)
        ez = 1.0 - 2.0 * (qx * qx + qy * qy)

        # accelerometer tests
        fn = math.sqrt(fx * fx + fy * fy + fz * fz)
        rate = math.sqrt(ox * ox + oy * oy + oz * oz)
        self.rate_rejected = rate > s.max_rate_rad_s
        self.norm_rejected = abs(fn - s.gravity_m_s2) > s.accel_norm_tolerance_m_s2
        mx = my = mz = 0.0
        if fn > 1e-9 * s.gravity_m_s2:
            dx, dy, dz = -fx / fn, -fy / fn, -fz / fn
            mx, my, mz = dy * ez - dz * ey, dz * ex - dx * ez, dx * ey - dy * ex  # w_mes = d x d_hat
            cos_e = dx * ex + dy * ey + dz * ez
            self.accel_error_rad = math.atan2(math.sqrt(mx * mx + my * my + mz * mz), cos_e)
            self._last_down = (dx, dy, dz)
        else:  # free fall: no gravity direction
            self.norm_rejected = True
        self.angle_rejected = self.accel_error_rad > s.accel_rejection_angle_rad
        if self.norm_rejected or self.angle_rejected:
            self.recovery_trigger_s = min(self.recovery_trigger_s + dt, s.rejection_timeout_s)
            if not self.recovering and self.recovery_trigger_s >= s.rejection_timeout_s:
                self.recovering = True
                self.recovery_triggers += 1
        else:
            self.recovery_trigger_s = max(self.recovery_trigger_s - dt / 9.0, 0.0)
            self.recovering = False
        use = (not self.rate_rejected and fn > 1e-9 * s.gravity_m_s2
               and (self.recovering or not (self.norm_rejected or self.angle_rejected)))
        self.accel_ignored = not use
        if not use:
            self.accel_ignored_samples += 1
            mx = my = mz = 0.0

        # Mahony eqs 32-33
        if self.calibrating:
            kp = s.startup_gain_1_s
            Ox, Oy, Oz = ox + kp * mx, oy + kp * my, oz + kp * mz
            # hold the heading: remove the rate about the estimated vertical (module doc)
            p = Ox * ex + Oy * ey + Oz * ez
            Ox, Oy, Oz = Ox - p * ex, Oy - p * ey, Oz - p * ez
        else:
            kp, ki = s.k_p_1_s, s.k_i_1_s2
            Ox, Oy, Oz = ox + kp * mx, oy + kp * my, oz + kp * mz
            if ki > 0.0 and use:
                lim = s.max_bias_rad_s
                b = self.bias
                b[0] = min(max(b[0] - ki * mx * dt, -lim), lim)
                b[1] = min(max(b[1] - ki * my * dt, -lim), lim)
                b[2] = min(max(b[2] - ki * mz * dt, -lim), lim)

        # q <- q (x) exp(Omega dt / 2), exact for a rate held over the sample
        th = math.sqrt(Ox * Ox + Oy * Oy + Oz * Oz) * dt
        if th < 1e-6:
            c = 1.0 - th * th / 8.0
            k = dt * (0.5 - th * th / 48.0)
        else:
            c = math.cos(0.5 * th)
            k = math.sin(0.5 * th) * dt / th
        ux, uy, uz = Ox * k, Oy * k, Oz * k
        nw = qw * c - qx * ux - qy * uy - qz * uz
        nx = qw * ux + qx * c + qy * uz - qz * uy
        ny = qw * uy - qx * uz + qy * c + qz * ux
        nz = qw * uz + qx * uy - qy * ux + qz * c
        n = math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
        if nw < 0.0:
            n = -n  # keep w >= 0 (q and -q are the same rotation)
        self.q = (nw / n, nx / n, ny / n, nz / n)

    def _recover(self) -> None:
        """Never let NaN out: restart the tilt from the last measured down direction, the bias from 0."""
        self.filter_resets += 1
        dx, dy, dz = self._last_down
        self._init_from_accel(-dx, -dy, -dz)
        self.bias = [0.0, 0.0, 0.0]
        self._alpha = [0.0, 0.0, 0.0]
        self._omega_prev = None

    # ------------------------------------------------------------------ outputs
    def diagnostics(self) -> dict[str, float]:
        """Unit-named floats for plotting: the keys of :attr:`SIGNALS`. Bias in the sensor frame (X_s, Y_s, Z_s)."""
        roll, pitch, yaw = self.euler_rpy_rad()
        axis = self.optical_axis_ned
        b = self.gyro_bias_sensor_rad_s
        w, x, y, z = self.q
        return {
            "quat_w": w, "quat_x": x, "quat_y": y, "quat_z": z,
            "est_roll_rad": roll, "est_pitch_rad": pitch, "est_yaw_rad": yaw,
            "axis_tilt_rad": math.asin(max(-1.0, min(1.0, -float(axis[2])))),
            "gyro_bias_x_rad_s": float(b[0]), "gyro_bias_y_rad_s": float(b[1]), "gyro_bias_z_rad_s": float(b[2]),
            "accel_error_rad": self.accel_error_rad, "accel_ignored": float(self.accel_ignored),
            "norm_rejected": float(self.norm_rejected), "angle_rejected": float(self.angle_rejected),
            "rate_rejected": float(self.rate_rejected), "recovering": float(self.recovering),
            "recovery_trigger": self.recovery_trigger_s / self.settings.rejection_timeout_s,
            "calibrating": float(self.calibrating), "calibration_still": float(self.calibration_still),
            "accepted_samples": float(self.accepted_samples), "rejected_samples": float(self.rejected_samples),
            "accel_ignored_samples": float(self.accel_ignored_samples),
            "recovery_triggers": float(self.recovery_triggers), "filter_resets": float(self.filter_resets),
        }

"""Camera attitude from the MPU-6050 (thesis ch. 4): accelerometer tilt, Kalman / complementary fusion, yaw.

Accelerometer attitude, eqs 4.8-4.11 re-derived for THIS sensor
--------------------------------------------------------------
At rest the accelerometer measures specific force f = a - g = -g. In NED g = (0, 0, +g), so in FRD body
coordinates ``f_b = R_body_from_ned (0, 0, -g)^T = g (sin t, -cos t sin f, -cos t cos f)`` (minus g times
the third column of eq. 4.5; this is eq. 4.9 with the thesis' (Z_s, Y_s, X_s) read as FRD (x_b, y_b, z_b)).
Our MPU-6050 reads +1 g on the up axis X_s, and ``f_b = (a_z, a_y, -a_x)`` of the sensor, so::

    a_z = g sin(theta),   a_y = -g cos(theta) sin(phi),   a_x = +g cos(theta) cos(phi)
    phi   = atan2(-a_y, a_x)                      (eq. 4.10; the thesis' -X_s is our +a_x)
    theta = atan2(a_z, sqrt(a_x^2 + a_y^2))       (eq. 4.11)

Checks: level (g, 0, 0) -> (0, 0); nose 30 deg down -> a_z = -g/2 -> theta = -30 deg; base rolled +10 deg
(right side down) -> a_y = -g sin 10 deg -> phi = +10 deg.

Per 500 Hz sample (sec. 8.4) the gyro is bias-corrected, turned into FRD rates (p, q, r) = (g_z, g_y, -g_x)
and into Euler rates with eq. 4.7 using the *previous* estimate (Fig. 4.3); roll and pitch are fused with the
accelerometer angles by the Kalman filter (eqs 4.23-4.27) or the complementary filter (eq. 4.15), and yaw is
integrated (eq. 4.29).

Acceleration rejection (beyond the thesis; off by default, so the thesis' stack is unchanged; ``thesis-ff`` turns
it on, controllers/stacks/feedforward.py): :class:`AccelRejectionSettings`. The thesis' filters correct every
sample toward the accelerometer angles; a turn, a slam or a shock makes those angles wrong by tens of degrees for
a second (measured in the 300 deg/s turn of the 1 m / 3 m mast, default boat, seed 0: the accelerometer's
inclination 18-70 deg off for 1 s, 18-50 deg of it while |f| was still within the guard's 0.5 g of g), and one
second of that at the Kalman's gain left a 16 deg roll and 5.5 deg pitch error that decays with 4.4 s. With rejection a
sample only corrects (eq. 4.27) when the accelerometer's inclination is within a threshold of the gyro-predicted one
(xioTechnologies/Fusion's acceleration rejection); otherwise the filter only predicts (eq. 4.25).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from controllers.estimation.fusion import (ACCEL_NOISE_DENSITY_M_S2_SQRT_HZ,  # noqa: F401 (re-exported)
                                GYRO_NOISE_DENSITY_RAD_S_SQRT_HZ, STANDARD_GRAVITY_M_S2, ComplementaryFilter,
                                ComplementarySettings, KalmanSettings, RollPitchKalman, _check_positive)
from controllers.core.compiled import compiled_or_none
from controllers.core.interface import ImuChunk
from controllers.core.rotations import COS_PITCH_MIN, clamp_cos_pitch
from controllers.core.validation import bad

#: The 16-bit ADC's largest code is 32767 of 32768 LSB: a reading at >= this fraction of full scale is clipped.
SATURATION_FRACTION = 32767.0 / 32768.0
KINDS = ("kalman", "complementary")


@dataclass(frozen=True)
class YawSettings:
    """Yaw integration (eq. 4.29) and the start-up still calibration of the gyro bias (sec. 4.5).

    The thesis averages the yaw rate over a still period; we average the whole gyro vector in the sensor frame
    (identical for yaw at the calibration attitude, and still right after the camera tilts) and subtract it
    from every later sample, so the roll/pitch filters also start with the static bias removed.

    * calibration_s: assumption, 2 s = 1000 samples -> bias error ~ 1.4e-3/sqrt(1000) = 4e-5 rad/s. 0 = off.
    * still_threshold_rad_s: a sample is still if |gyro - window mean| < threshold; 0.02 rad/s is ~14x the
      per-sample gyro noise (KalmanSettings), and well below boat motion rates (0.05-0.3 rad/s).
      A moving sample restarts the window.
    * calibration_timeout_s: if no still window was found by then, the mean of *all* samples since start is
      used (wave motion roughly averages out) and ``calibration_still`` reports 0.
    * initial_yaw_rad: eq. 4.29 starts at 0 (no magnetometer); yaw is held there while calibrating.
    """

    calibration_s: float = 2.0
    still_threshold_rad_s: float = 0.02
    calibration_timeout_s: float = 10.0
    initial_yaw_rad: float = 0.0

    def __post_init__(self) -> None:
        _check_positive(self, ("calibration_s",), allow_zero=True)
        _check_positive(self, ("still_threshold_rad_s",))
        if not (math.isfinite(self.calibration_timeout_s) and self.calibration_timeout_s >= self.calibration_s):
            raise bad("YawSettings", "calibration_timeout_s", self.calibration_timeout_s,
                       f"a finite number >= calibration_s = {self.calibration_s}")
        if not (isinstance(self.initial_yaw_rad, (int, float)) and math.isfinite(self.initial_yaw_rad)):
            raise bad("YawSettings", "initial_yaw_rad", self.initial_yaw_rad, "a finite number")


@dataclass(frozen=True)
class AccelRejectionSettings:
    """Skip the accelerometer correction while its inclination disagrees with the gyro's (module doc).

    * enabled: False keeps the thesis' filters (every sample corrects, eqs 4.15 / 4.27).
    * inclination_error_rad: the gate, the angle between the specific force measured and the one the gyro-predicted
      roll/pitch expect (eqs 4.10-4.11 inverted). 10 deg is Fusion's recommended ``accelerationRejection``
      (xioTechnologies/Fusion README, "Algorithm settings"); measured fault-free with thesis-ff (seed 3: boat,
      boat-abeam 20 s, shakespear, robot-arm 15 s; boat seed 0 60 s) the largest per-sample angle is 7.7 deg (the
      mast's lever-arm accelerations at sea), so the gate never closes in those runs.
    * recovery_trigger_s: Fusion's recovery trigger (5 s, the same README): each rejected sample adds its dt to a
      trigger, each accepted one subtracts 9 dt (clamped to [0, recovery_trigger_s]); when it reaches
      recovery_trigger_s (the gate closed for > 90 % of the samples for about that long) every sample corrects
      until it is back at 0, so a gyro-only estimate that went wrong by more than the gate (a saturated gyro) is
      pulled back and rejection can never last for ever.
    * held samples: the stack may name samples whose acceleration is not a measurement
      (:meth:`AttitudeEstimator.hold_accelerations`: controllers/core/health.py ImuGuard replaces a shocked
      sample's acceleration by the last good one); they never correct and do not count toward the trigger.
      (Recognising them by three accelerometer axes equal to the previous sample's was tried: with the DLPF's
      correlation that happens by chance, 3 samples in 20 s on the fault-free boat.)
    """

    enabled: bool = False
    inclination_error_rad: float = math.radians(10.0)
    recovery_trigger_s: float = 5.0

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise bad("AccelRejectionSettings", "enabled", self.enabled, "True or False")
        v = self.inclination_error_rad
        if not (isinstance(v, (int, float)) and not isinstance(v, bool) and 0.0 < v <= math.pi):
            raise bad("AccelRejectionSettings", "inclination_error_rad", v, "an angle in (0, pi] rad")
        _check_positive(self, ("recovery_trigger_s",))


class AccelRejection:
    """The gate and Fusion's recovery trigger of :class:`AccelRejectionSettings`, one decision per sample."""

    #: Fusion's ratio: an accepted sample lowers the trigger 9x as much as a rejected one raises it
    RECOVERY_DECREMENT = 9.0

    def __init__(self, settings: AccelRejectionSettings) -> None:
        self.s = settings
        self._cos_gate = math.cos(settings.inclination_error_rad)
        self.reset()

    def reset(self) -> None:
        self.trigger_s = 0.0
        self.recovering = False
        self.rejected = self.held = 0
        self.held_t_s: frozenset[float] = frozenset()
        self.error_rad = 0.0

    def accept(self, t_s: float, roll_rad: float, pitch_rad: float, ax: float, ay: float, az: float,
               dt_s: float) -> bool:
        """True if the sample at t_s (X_s, Y_s, Z_s specific force) may correct roll/pitch predicted as given."""
        s = self.s
        if t_s in self.held_t_s:
            self.held += 1
            return False
        n = math.sqrt(ax * ax + ay * ay + az * az)
        if not n > 0.0:
            self.rejected += 1
            return False
        # the specific force the predicted attitude expects, (X_s, Y_s, Z_s) / g (module doc, eqs 4.10-4.11)
        ct = math.cos(pitch_rad)
        c = (ax * ct * math.cos(roll_rad) - ay * ct * math.sin(roll_rad) + az * math.sin(pitch_rad)) / n
        self.error_rad = math.acos(min(1.0, max(-1.0, c)))
        inside = c >= self._cos_gate
        self.trigger_s += -self.RECOVERY_DECREMENT * dt_s if inside else dt_s
        self.trigger_s = min(max(self.trigger_s, 0.0), s.recovery_trigger_s)
        if self.trigger_s >= s.recovery_trigger_s:
            self.recovering = True
        elif self.trigger_s <= 0.0:
            self.recovering = False
        if inside or self.recovering:
            return True
        self.rejected += 1
        return False


@dataclass(frozen=True)
class EstimatorSettings:
    """Everything the attitude estimator needs. Full scales are the Axis defaults of sec. 3.3."""

    #: "kalman" (eqs 4.23-4.27, the thesis' final choice, sec. 4.5) or "complementary" (eq. 4.15)
    kind: str = "kalman"
    kalman: KalmanSettings = field(default_factory=KalmanSettings)
    complementary: ComplementarySettings = field(default_factory=ComplementarySettings)
    yaw: YawSettings = field(default_factory=YawSettings)
    #: 500 Hz IMU rate (sec. 8.4); used for the very first sample only, afterwards the timestamps count.
    sample_period_s: float = 0.002
    #: assumption: a gap longer than one 20 Hz tick is integrated as one tick (the rates in between are lost).
    max_sample_gap_s: float = 0.05
    gyro_full_scale_rad_s: float = math.radians(250.0)
    accel_full_scale_m_s2: float = 8.0 * STANDARD_GRAVITY_M_S2
    #: start roll/pitch from the first sample's accelerometer angles instead of 0 (Fig. 4.7 starts at 0).
    init_from_accel: bool = True
    #: beyond the thesis, off by default: skip the accelerometer correction while it disagrees (module doc)
    accel_rejection: AccelRejectionSettings = field(default_factory=AccelRejectionSettings)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise bad("EstimatorSettings", "kind", self.kind, "one of " + ", ".join(KINDS))
        if not isinstance(self.init_from_accel, bool):
            raise bad("EstimatorSettings", "init_from_accel", self.init_from_accel, "True or False")
        for name, cls in (("kalman", KalmanSettings), ("complementary", ComplementarySettings),
                          ("yaw", YawSettings), ("accel_rejection", AccelRejectionSettings)):
            if not isinstance(getattr(self, name), cls):
                raise bad("EstimatorSettings", name, getattr(self, name), f"a {cls.__name__}")
        _check_positive(self, ("sample_period_s", "max_sample_gap_s", "gyro_full_scale_rad_s",
                               "accel_full_scale_m_s2"))
        if self.max_sample_gap_s < self.sample_period_s:
            raise bad("EstimatorSettings", "max_sample_gap_s", self.max_sample_gap_s,
                       f">= sample_period_s = {self.sample_period_s}")


def accel_roll_pitch(ax: float, ay: float, az: float) -> tuple[float, float]:
    """Eqs 4.10-4.11 for this sensor (module doc): (roll, pitch) [rad] from specific force (X_s, Y_s, Z_s)."""
    return math.atan2(-ay, ax), math.atan2(az, math.sqrt(ax * ax + ay * ay))


class AttitudeEstimator:
    """Roll, pitch (fused) and yaw (integrated) of the camera's FRD frame relative to NED, from ImuChunks."""

    def __init__(self, settings: EstimatorSettings | None = None) -> None:
        self.settings = s = settings if settings is not None else EstimatorSettings()
        self._kalman = RollPitchKalman(s.kalman, s.sample_period_s) if s.kind == "kalman" else None
        self._cf_roll = ComplementaryFilter(s.complementary)
        self._cf_pitch = ComplementaryFilter(s.complementary)
        self._g_lim = s.gyro_full_scale_rad_s * SATURATION_FRACTION
        self._a_lim = s.accel_full_scale_m_s2 * SATURATION_FRACTION
        self._rejection = AccelRejection(s.accel_rejection) if s.accel_rejection.enabled else None
        self._cf_state = np.empty(7)
        self.reset()

    def reset(self) -> None:
        s = self.settings
        self.roll_rad = self.pitch_rad = 0.0
        self.yaw_rad = s.yaw.initial_yaw_rad
        self.roll_bias_rad_s = self.pitch_bias_rad_s = 0.0
        self.gyro_bias_rad_s = [0.0, 0.0, 0.0]  # static calibration, sensor frame (X_s, Y_s, Z_s)
        self.yaw_rate_bias_rad_s = 0.0
        self.accel_roll_rad = self.accel_pitch_rad = 0.0
        self.yaw_rate_rad_s = 0.0
        self.accepted_samples = self.rejected_samples = self.filter_resets = 0
        self.calibrating = s.yaw.calibration_s > 0.0
        self.calibration_still = not self.calibrating
        self.t_last_s = -math.inf
        self._initialized = False
        self._t_first_s = 0.0
        self._win_t0_s = 0.0
        self._win_n = 0
        self._win_sum = [0.0, 0.0, 0.0]
        self._all_n = 0
        self._all_sum = [0.0, 0.0, 0.0]
        if self._rejection is not None:
            self._rejection.reset()

    # ------------------------------------------------------------------ per chunk / per sample
    def hold_accelerations(self, t_s) -> None:
        """With acceleration rejection on: the samples of the next chunk (their time stamps [s]) whose acceleration
        is not a measurement (a guard's held value); they do not correct (AccelRejectionSettings). No-op when off."""
        if self._rejection is not None:
            self._rejection.held_t_s = frozenset(float(t) for t in t_s)

    def process(self, imu: ImuChunk) -> int:
        """Consume one chunk (any length, 0 included); returns the number of accepted samples."""
        n = len(imu)
        if n == 0:
            return 0
        t = np.asarray(imu.t_s, dtype=float)
        g = np.asarray(imu.gyro_rad_s, dtype=float)
        a = np.asarray(imu.accel_m_s2, dtype=float)
        # finite and not clipped: |x| < lim is False for NaN, so one comparison covers both (no warnings)
        ok = (np.abs(g) < self._g_lim).all(axis=1) & (np.abs(a) < self._a_lim).all(axis=1) & np.isfinite(t)
        accepted = 0
        step = self._step
        if self._fast_complementary():   # the same per-sample arithmetic, compiled (_complementary_loop)
            st = self._cf_state
            st[:] = (self.roll_rad, self.pitch_rad, self.yaw_rad, self.t_last_s, self.yaw_rate_rad_s,
                     self.accel_roll_rad, self.accel_pitch_rad)
            bx, by, bz = self.gyro_bias_rad_s
            accepted = _COMPLEMENTARY_LOOP(ok, t, g, a, st, self._cf_roll.tau_s, self.settings.max_sample_gap_s,
                                           bx, by, bz)
            (self.roll_rad, self.pitch_rad, self.yaw_rad, self.t_last_s, self.yaw_rate_rad_s, self.accel_roll_rad,
             self.accel_pitch_rad) = st.tolist()
            self._cf_roll.angle_rad, self._cf_pitch.angle_rad = self.roll_rad, self.pitch_rad
            self.rejected_samples += n - accepted
        else:
            for ok_k, t_k, g_k, a_k in zip(ok.tolist(), t.tolist(), g.tolist(), a.tolist()):
                if ok_k and t_k > self.t_last_s:
                    step(t_k, g_k[0], g_k[1], g_k[2], a_k[0], a_k[1], a_k[2])
                    accepted += 1
                else:  # NaN/inf, clipped, repeated or backwards in time
                    self.rejected_samples += 1
        self.accepted_samples += accepted
        if accepted and not (math.isfinite(self.roll_rad) and math.isfinite(self.pitch_rad)
                             and math.isfinite(self.yaw_rad)):
            self._recover()
        return accepted

    def _fast_complementary(self) -> bool:
        """Whether the chunk can run compiled: the complementary filter after its start (initialized, not
        calibrating, no acceleration rejection), its two filters on the estimate (they always are; checked), numba
        installed and PTZ_TWIN_KERNEL not "python"."""
        return (_COMPLEMENTARY_LOOP is not None and self._kalman is None and self._rejection is None
                and self._initialized and not self.calibrating and self._cf_roll.angle_rad == self.roll_rad
                and self._cf_pitch.angle_rad == self.pitch_rad and self._cf_roll.tau_s == self._cf_pitch.tau_s)

    def _step(self, t: float, gx: float, gy: float, gz: float, ax: float, ay: float, az: float) -> None:
        s = self.settings
        roll_acc, pitch_acc = accel_roll_pitch(ax, ay, az)
        self.accel_roll_rad, self.accel_pitch_rad = roll_acc, pitch_acc
        if not self._initialized:
            self._initialize(t, roll_acc, pitch_acc)
            dt = s.sample_period_s
        else:
            dt = min(t - self.t_last_s, s.max_sample_gap_s)
        self.t_last_s = t
        if self.calibrating:
            bx, by, bz = self._calibrate(t, gx, gy, gz)
        else:
            bx, by, bz = self.gyro_bias_rad_s
        p, q, r = gz - bz, gy - by, -(gx - bx)  # FRD body rates, bias-corrected
        # eq. 4.7 with the previous estimate (Fig. 4.3), cos(theta) clamped against gimbal lock
        sf, cf = math.sin(self.roll_rad), math.cos(self.roll_rad)
        ct = clamp_cos_pitch(math.cos(self.pitch_rad))
        qr = q * sf + r * cf
        roll_rate = p + qr * math.sin(self.pitch_rad) / ct
        pitch_rate = q * cf - r * sf
        self.yaw_rate_rad_s = qr / ct
        kal, rej = self._kalman, self._rejection
        correct = rej is None or self.calibrating or rej.accept(
            t, self.roll_rad + (roll_rate - self.roll_bias_rad_s) * dt,       # eq. 4.25's prediction
            self.pitch_rad + (pitch_rate - self.pitch_bias_rad_s) * dt, ax, ay, az, dt)
        if kal is not None:
            kal.set_dt(dt)
            if correct:
                kal.step(roll_rate, pitch_rate, roll_acc, pitch_acc, ct)
            else:                                       # eq. 4.25 only: the gyro carries the angles
                u = kal._u
                u[0, 0], u[1, 0] = roll_rate, pitch_rate
                kal.kf.predict(u=u)
            x = kal.kf.x
            self.roll_rad, self.roll_bias_rad_s = float(x[0, 0]), float(x[1, 0])
            self.pitch_rad, self.pitch_bias_rad_s = float(x[2, 0]), float(x[3, 0])
        elif correct:
            self.roll_rad = self._cf_roll.step(roll_rate, roll_acc, dt)
            self.pitch_rad = self._cf_pitch.step(pitch_rate, pitch_acc, dt)
        else:                                           # eq. 4.15 with alpha = 1
            self.roll_rad = self._cf_roll.angle_rad = self.roll_rad + roll_rate * dt
            self.pitch_rad = self._cf_pitch.angle_rad = self.pitch_rad + pitch_rate * dt
        if not self.calibrating:  # eq. 4.29; held at its initial value during the calibration
            self.yaw_rad += self.yaw_rate_rad_s * dt

    def _initialize(self, t: float, roll_acc: float, pitch_acc: float) -> None:
        self._initialized = True
        self._t_first_s = self._win_t0_s = t
        roll0, pitch0 = (roll_acc, pitch_acc) if self.settings.init_from_accel else (0.0, 0.0)
        self._set_angles(roll0, pitch0)

    def _set_angles(self, roll_rad: float, pitch_rad: float) -> None:
        self.roll_rad, self.pitch_rad = roll_rad, pitch_rad
        self.roll_bias_rad_s = self.pitch_bias_rad_s = 0.0
        if self._kalman is not None:
            self._kalman.reset(roll_rad, pitch_rad)
        self._cf_roll.angle_rad, self._cf_pitch.angle_rad = roll_rad, pitch_rad

    def _calibrate(self, t: float, gx: float, gy: float, gz: float) -> tuple[float, float, float]:
        """Sec. 4.5 still calibration; returns the bias to use for this sample (the running window mean)."""
        ys = self.settings.yaw
        self._all_n += 1
        al = self._all_sum
        al[0] += gx; al[1] += gy; al[2] += gz
        n, w = self._win_n, self._win_sum
        if n:
            dx, dy, dz = gx - w[0] / n, gy - w[1] / n, gz - w[2] / n
            if dx * dx + dy * dy + dz * dz >= ys.still_threshold_rad_s ** 2:  # moved: restart the window
                n, w[0], w[1], w[2], self._win_t0_s = 0, 0.0, 0.0, 0.0, t
        n += 1
        w[0] += gx; w[1] += gy; w[2] += gz
        self._win_n = n
        mean = [w[0] / n, w[1] / n, w[2] / n]
        if t - self._win_t0_s >= ys.calibration_s:
            self._finish_calibration(mean, still=True)
        elif t - self._t_first_s >= ys.calibration_timeout_s:
            self._finish_calibration([v / self._all_n for v in al], still=False)
        return mean[0], mean[1], mean[2]

    def _finish_calibration(self, bias_rad_s: list[float], still: bool) -> None:
        self.gyro_bias_rad_s = bias_rad_s
        self.calibrating, self.calibration_still = False, still
        # the sec. 4.5 figure: the Euler yaw rate this bias produced at the calibration attitude (eq. 4.7)
        bx, by, bz = bias_rad_s
        sf, cf = math.sin(self.roll_rad), math.cos(self.roll_rad)
        self.yaw_rate_bias_rad_s = (by * sf - bx * cf) / clamp_cos_pitch(math.cos(self.pitch_rad))

    def _recover(self) -> None:
        """Never let NaN out: restart roll/pitch from the last accelerometer angles, keep the last finite yaw."""
        self.filter_resets += 1
        self._set_angles(self.accel_roll_rad, self.accel_pitch_rad)
        if not math.isfinite(self.yaw_rad):
            self.yaw_rad = self.settings.yaw.initial_yaw_rad

    # ------------------------------------------------------------------ outputs
    #: the keys of :meth:`diagnostics` (plus :data:`KALMAN_SIGNALS` with the Kalman filter).
    SIGNALS = ("est_roll_rad", "est_pitch_rad", "est_yaw_rad", "accel_roll_rad", "accel_pitch_rad", "yaw_rate_rad_s",
               "roll_bias_rad_s", "pitch_bias_rad_s", "gyro_bias_x_rad_s", "gyro_bias_y_rad_s", "gyro_bias_z_rad_s",
               "yaw_rate_bias_rad_s", "calibrating", "calibration_still", "accepted_samples", "rejected_samples",
               "filter_resets")
    KALMAN_SIGNALS = ("roll_innovation_rad", "pitch_innovation_rad", "roll_var_rad2", "pitch_var_rad2",
                      "roll_bias_var_rad2_s2", "pitch_bias_var_rad2_s2")
    #: with acceleration rejection on: the counts of skipped corrections, the trigger, the last sample's error
    REJECTION_SIGNALS = ("accel_rejected_samples", "accel_held_samples", "accel_recovery_trigger_s",
                         "accel_recovering", "accel_inclination_error_rad")

    @property
    def signals(self) -> tuple[str, ...]:
        return (self.SIGNALS + (self.KALMAN_SIGNALS if self._kalman is not None else ())
                + (self.REJECTION_SIGNALS if self._rejection is not None else ()))

    def diagnostics(self) -> dict[str, float]:
        """Estimates and internal states (floats, unit-named) for plotting: the keys of :attr:`signals`."""
        d = {
            "est_roll_rad": self.roll_rad, "est_pitch_rad": self.pitch_rad, "est_yaw_rad": self.yaw_rad,
            "accel_roll_rad": self.accel_roll_rad, "accel_pitch_rad": self.accel_pitch_rad,
            "yaw_rate_rad_s": self.yaw_rate_rad_s,
            "roll_bias_rad_s": self.roll_bias_rad_s, "pitch_bias_rad_s": self.pitch_bias_rad_s,
            "gyro_bias_x_rad_s": self.gyro_bias_rad_s[0], "gyro_bias_y_rad_s": self.gyro_bias_rad_s[1],
            "gyro_bias_z_rad_s": self.gyro_bias_rad_s[2], "yaw_rate_bias_rad_s": self.yaw_rate_bias_rad_s,
            "calibrating": float(self.calibrating), "calibration_still": float(self.calibration_still),
            "accepted_samples": float(self.accepted_samples), "rejected_samples": float(self.rejected_samples),
            "filter_resets": float(self.filter_resets),
        }
        if self._kalman is not None:
            kf = self._kalman.kf
            d["roll_innovation_rad"], d["pitch_innovation_rad"] = float(kf.y[0, 0]), float(kf.y[1, 0])
            d["roll_var_rad2"], d["pitch_var_rad2"] = float(kf.P[0, 0]), float(kf.P[2, 2])
            d["roll_bias_var_rad2_s2"], d["pitch_bias_var_rad2_s2"] = float(kf.P[1, 1]), float(kf.P[3, 3])
        rej = self._rejection
        if rej is not None:
            d["accel_rejected_samples"], d["accel_held_samples"] = float(rej.rejected), float(rej.held)
            d["accel_recovery_trigger_s"], d["accel_recovering"] = rej.trigger_s, float(rej.recovering)
            d["accel_inclination_error_rad"] = rej.error_rad
        return d


def _complementary_loop(ok, t, g, a, state, tau_s, max_gap_s, bx, by, bz):
    """AttitudeEstimator._step for a chunk, the complementary kind after its start (not calibrating, no rejection):
    operation for operation the same arithmetic (eqs 4.10-4.11, 4.7, 4.15, 4.29), so compiled it gives the same
    bits (tests/unit/controllers/test_complementary_compiled.py). ``state`` = (roll, pitch, yaw, t_last, yaw rate,
    accel roll, accel pitch), updated in place; returns the number of samples taken (the rest: not ok, or not later
    than the previous one)."""
    roll, pitch, yaw, t_last = state[0], state[1], state[2], state[3]
    yaw_rate, roll_acc, pitch_acc = state[4], state[5], state[6]
    taken = 0
    for k in range(t.shape[0]):
        t_k = t[k]
        if not (ok[k] and t_k > t_last):
            continue
        gx, gy, gz, ax, ay, az = g[k, 0], g[k, 1], g[k, 2], a[k, 0], a[k, 1], a[k, 2]
        roll_acc, pitch_acc = math.atan2(-ay, ax), math.atan2(az, math.sqrt(ax * ax + ay * ay))
        dt = t_k - t_last
        if max_gap_s < dt:                     # min(dt, max_gap) as Python's min picks it
            dt = max_gap_s
        t_last = t_k
        p, q, r = gz - bz, gy - by, -(gx - bx)
        sf, cf = math.sin(roll), math.cos(roll)
        ct = math.cos(pitch)                   # clamp_cos_pitch
        if ct >= 0.0:
            ct = ct if ct > COS_PITCH_MIN else COS_PITCH_MIN
        else:
            ct = ct if ct < -COS_PITCH_MIN else -COS_PITCH_MIN
        qr = q * sf + r * cf
        roll_rate = p + qr * math.sin(pitch) / ct
        pitch_rate = q * cf - r * sf
        yaw_rate = qr / ct
        al = tau_s / (dt + tau_s)              # ComplementaryFilter.step, roll then pitch
        roll = al * (roll + roll_rate * dt) + (1.0 - al) * roll_acc
        al = tau_s / (dt + tau_s)
        pitch = al * (pitch + pitch_rate * dt) + (1.0 - al) * pitch_acc
        yaw += yaw_rate * dt
        taken += 1
    state[0], state[1], state[2], state[3] = roll, pitch, yaw, t_last
    state[4], state[5], state[6] = yaw_rate, roll_acc, pitch_acc
    return taken


_COMPLEMENTARY_LOOP = compiled_or_none(_complementary_loop)   # numba when installed (controllers/core/compiled.py)

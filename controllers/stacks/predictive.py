"""``predictive``: the stabilizer the Q6155-E's hardware allows (thesis ch. 10.3-10.4: the motion profile as the
model, prediction across the delay).

Every MCPU tick (``period_s``, 20 Hz like the thesis):
  1. the camera's attitude from the MPU-6050: a quaternion filter with a slow accelerometer correction
     (controllers/estimation/quaternion.py; the thesis' Kalman estimator with ``predictive.estimator = "thesis"``);
  2. a model of the two TMC4361A chips it commands (controllers/models/tmc4361a.py): every target it sent, applied
     after the I2C latency it knows; the encoder-minus-model offset through a slow low-pass (the 14-bit encoders'
     0.38 mrad steps would otherwise reach the image: 18 px at tele);
  3. the chassis' angular rate from the gyro's chunk mean minus the joint rates of that model over the same
     samples (stamped at the chunk's mean time minus the DLPF's delay), with (p, t) the joint angles:
         w_ch = Rz(p) [ Ry(t) (w_cam - t' e_y) - p' e_z ]          (camera = chassis · Rz(pan) · Ry(tilt))
  4. prediction: a polynomial fit (order ``fit_order``) of w_ch over the last ``history_s``, integrated from the
     chassis attitude now, R_ch(t) = R_ch(t_i) exp([∫ w dt]x) (small-angle composition over < 0.1 s);
  5. the joint angles that point the desired optical axis from the predicted chassis when the *next* command
     arrives (t_i + T + latency), and the velocity target that makes the modelled ramp land there
     (controllers/models/ramp_inversion.py, the same stability-bounded inversion as the oracle's, twin/oracle.py):
     pan first, toward pan* = atan2 of the axis in the chassis through a trajectory limited to a fraction of the
     pan chip's AMAX (``pan_goal.accel_fraction``); then tilt for the pan the chip will *be at* (the tilt on the
     reachable arc closest to the axis, controllers/pointing/axis.py tilt_for_pan), inside the stops by
     ``tilt_margin_rad``.
The keyhole (looking down, the axis near the pan axis, where pan* is undefined and turns arbitrarily fast): inside
a cone of ``pan_goal.keyhole_half_angle_rad`` about the pan axis (left again beyond it + its hysteresis) pan
holds and tilt carries the axis. Because tilt = -90 deg is reachable at every pan, the error is then at most the
axis' angle from the pan axis, which is also the error of a camera held at tilt -90 deg: never worse than holding
still there (the shaker pointed at -90 deg, seed 0, 20 s: 3.59 deg against 4.98 held, the thesis stack 5.33).
Until the estimator has calibrated (the still start) it holds the camera still, like the thesis' stack.
Power-on self-calibration (``calibration``, on by default with the quaternion estimator;
controllers/calibration/sweep.py, docs/calibration.md): before stabilizing, with the base still for
``power_on_still_s``, the stack drives the gimbal through a sweep of poses on its chip models, fits the
accelerometer's offset, sensitivity and cross-axis terms and the base's tilt to the pose means (the encoders as the
known rotations), averages the gyro's bias, and starts the quaternion filter from that attitude with the corrected
accelerometer (:meth:`PredictiveStack._calibration_step`, :meth:`PredictiveStack.calibration_report`).
Not done: an MCU part (a 100 Hz inversion was tried: the soft falling bows allow only tiny rate steps per 10 ms and
it limit-cycled) and positioning mode (velocity mode inverted at 20 Hz already reaches the oracle's figures on the
boat and the shaker: README, bench/bench_stabilizers.py).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from controllers.calibration.sweep import PowerOnCalibration, SweepSettings, move_target
from controllers.core import health
from controllers.core.interface import Command, EncoderReading, ImuChunk
from controllers.core.overrides import apply_overrides
from controllers.core.rotations import R_body_from_ned
from controllers.core.units import DEG
from controllers.core.validation import bad
from controllers.estimation.attitude import AttitudeEstimator, EstimatorSettings
from controllers.estimation.fusion import STANDARD_GRAVITY_M_S2
from controllers.estimation.quaternion import QuaternionAttitude, QuaternionSettings
from controllers.eis.eis import MidRanging, MidRangingSettings
from controllers.pointing.axis import tilt_for_pan
from controllers.pointing.pan_goal import PanGoal, PanGoalSettings
from controllers.pointing.reference import PanUnwrapper
# the commanded camera rate stays inside the MPU-6050's +-250 deg/s range (80 %, thesis-ff's limit): a faster slew
# would saturate the gyro
from controllers.stacks.feedforward import SLEW_LIMIT_RAD_S
from controllers.models.ramp_inversion import RampModel, invert_interval, max_rate_step
from controllers.registry import ControllerContext, UnknownControllerError, register



@dataclass(frozen=True)
class PredictiveSettings:
    """Settings of the predictive stack.

    estimator: "quaternion" (controllers/estimation/quaternion.py: no Euler singularity, acceleration rejection) or
        "thesis" (the thesis' Kalman/Euler estimator). mcu_period_s: the MCU part's period [s] (assumption: 10 ms, 100 Hz; the TMC4361A accepts a new VMAX at any
        time over SPI). history_s: window of the chassis-rate fit [s] (assumption: 0.4 s, several ticks, short
        against the 2.5-10 s sea and shaker periods). fit_order: polynomial order of that fit (2: constant angular
        jerk is left). imu_delay_s: the gyro's DLPF group delay at CFG 3 (4.8 ms, MPU-6050 register 26 table,
        docs/sources.md sec. 2). offset_tau_s: time constant of the MCU's encoder-offset filter [s] (assumption:
        1 s: slow against the quantization, fast against belt creep and lost steps). tilt_margin_rad: the
        trajectory stays this far inside the tilt stops (0.5 deg; clamping at the +20 deg stop loses steps; on the
        shaker pointed at +20 deg, seed 0, 20 s: LOS 3.17 / 2.83 / 2.77 deg at a margin of 1 / 0.5 / 0.25 deg, no
        lost steps; the thesis stack 3.08 deg, 68 lost).
        pan_goal: the pan goal near the pan axis, the keyhole and the pan trajectory (controllers/pointing/pan_goal.py
        PanGoalSettings: its fields, their sources and the measurements that chose them).
        gyro_tempco_sensor_rad_s_per_c: the unit's gyro bias temperature coefficient (X_s, Y_s, Z_s) [rad/s per C]
        from a thermal calibration (controllers/core/health.py fit_gyro_tempco: the unit at rest while its
        temperature changes); the gyro samples are corrected by it times the die temperature's change since
        power-on (TEMP_OUT). Default 0: the datasheet gives no typical coefficient (only +-20 deg/s over
        -40 ... 85 C, PS-MPU-6000A sec. 6.1), so an uncalibrated unit is not compensated (docs/faults.md).
    """

    mcu_period_s: float = 0.01
    estimator: str = "quaternion"
    history_s: float = 0.6
    fit_order: int = 2
    imu_delay_s: float = 0.0048
    offset_tau_s: float = 1.0
    tilt_margin_rad: float = 0.5 * DEG
    pan_goal: PanGoalSettings = field(default_factory=PanGoalSettings)
    gyro_tempco_sensor_rad_s_per_c: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        c = "PredictiveSettings"
        tc = self.gyro_tempco_sensor_rad_s_per_c
        if not (isinstance(tc, tuple) and len(tc) == 3 and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and abs(v) <= 0.01
                for v in tc)):
            raise bad(c, "gyro_tempco_sensor_rad_s_per_c", tc, "3 numbers in [-0.01, 0.01] rad/s per C "
                      "(0.57 deg/s per C, beyond the datasheet's +-20 deg/s over 125 C)")
        for name in ("mcu_period_s", "history_s", "offset_tau_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise bad(c, name, v, "a finite number > 0 [s]")
        if self.estimator not in ("quaternion", "thesis"):
            raise bad(c, "estimator", self.estimator, "'quaternion' or 'thesis'")
        if not (isinstance(self.fit_order, int) and 0 <= self.fit_order <= 3):
            raise bad(c, "fit_order", self.fit_order, "an integer in [0, 3]")
        if not isinstance(self.pan_goal, PanGoalSettings):
            raise bad(c, "pan_goal", self.pan_goal, "a PanGoalSettings")
        for name in ("imu_delay_s", "tilt_margin_rad"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v < 0.1):
                raise bad(c, name, v, "a number in [0, 0.1)")


@dataclass(frozen=True)
class PredictiveStackConfig:
    """attitude: the quaternion filter's settings. Its gains are slower than the thesis Kalman's steady state
    (k_p 0.227 1/s): on a boat the mount's horizontal acceleration at the wave frequency (sway, 0.67 m/s^2 RMS at
    SS4, docs/sea.md) leaks into the gravity direction in proportion to k_p. Measured on boat-abeam (30 s, seed 0,
    tele image motion / LOS jitter): k_p = 0.227 -> 10.7 px / 0.31 deg, 0.05 -> 3.2 px / 0.072 deg, 0.02 -> 2.5 px /
    0.037 deg; shakespear 5.4 -> 4.9 px. The default, k_p = 0.01 (k_i = k_p^2 / 2, critically damped) with a 0.6 s
    second-order rate fit, was chosen on seeds 5-7 (30 s; a grid of k_p 0.01/0.02 x history 0.3/0.4/0.6 s x order
    1/2: 2.51 px / 0.036 deg on boat-abeam, 5.08 px on shakespear) and is reported on seeds 0-4 (README). The gyro
    carries the wave band; the accelerometer only the drift (tau = 1/k_p = 100 s, against the MPU-6050's bias
    instability, docs/sources.md sec. 2).
    desired_*: desired camera attitude in NED [rad] (yaw relative to the start heading, as the thesis').
    period_s: the MCPU tick [s]. latency_s: the I2C latency to the MCU [s]. tilt limits [rad] (eq. 3.2).
    drive_limits: the TMC4361A registers per axis (from the twin's model.drive, ControllerContext).
    mid_ranging: the EIS's crop offset drives the pointing (controllers/eis/eis.py MidRanging, thesis Fig. 8.5);
    mid_ranging_settings: its integral time and limit.

    calibration: the power-on self-calibration (controllers/calibration/sweep.py SweepSettings; ``enabled =
    false`` starts as before, from the quaternion filter's 2 s still window; the thesis estimator never runs it)."""

    estimator: EstimatorSettings = field(default_factory=EstimatorSettings)
    attitude: QuaternionSettings = field(default_factory=lambda: QuaternionSettings(k_p_1_s=0.01, k_i_1_s2=0.00005))
    predictive: PredictiveSettings = field(default_factory=PredictiveSettings)
    desired_roll_rad: float = 0.0
    desired_pitch_rad: float = 0.0
    desired_yaw_rad: float = 0.0
    period_s: float = 0.05
    latency_s: float = 0.008
    tilt_min_rad: float = -90.0 * DEG
    tilt_max_rad: float = 20.0 * DEG
    drive_limits: dict | None = None
    mid_ranging: bool = False
    mid_ranging_settings: MidRangingSettings = field(default_factory=MidRangingSettings)
    calibration: SweepSettings = field(default_factory=SweepSettings)

    def __post_init__(self) -> None:
        c = "PredictiveStackConfig"
        if not isinstance(self.mid_ranging, bool) or not isinstance(self.mid_ranging_settings, MidRangingSettings):
            raise bad(c, "mid_ranging", self.mid_ranging, "true or false (and mid_ranging_settings a MidRangingSettings)")
        if not isinstance(self.calibration, SweepSettings):
            raise bad(c, "calibration", self.calibration, "a SweepSettings")
        if not isinstance(self.estimator, EstimatorSettings):
            raise bad(c, "estimator", self.estimator, "an EstimatorSettings")
        if not isinstance(self.predictive, PredictiveSettings):
            raise bad(c, "predictive", self.predictive, "a PredictiveSettings")
        for name in ("desired_roll_rad", "desired_pitch_rad", "desired_yaw_rad", "tilt_min_rad", "tilt_max_rad"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise bad(c, name, v, "a finite angle [rad]")
        if not (math.isfinite(self.period_s) and self.period_s > 0):
            raise bad(c, "period_s", self.period_s, "a finite number > 0 [s]")
        n = self.period_s / self.predictive.mcu_period_s
        if abs(n - round(n)) > 1e-9 or round(n) < 1:
            raise bad(c, "predictive.mcu_period_s", self.predictive.mcu_period_s,
                      f"a divisor of period_s = {self.period_s} s")
        if self.drive_limits is None or set(self.drive_limits) != {"pan", "tilt"}:
            raise bad(c, "drive_limits", self.drive_limits, "{'pan': RampLimits, 'tilt': RampLimits}")


def _Rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _Ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _exp(phi: np.ndarray) -> np.ndarray:
    """Rodrigues: exp([phi]x)."""
    th = float(np.linalg.norm(phi))
    K = np.array([[0.0, -phi[2], phi[1]], [phi[2], 0.0, -phi[0]], [-phi[1], phi[0], 0.0]])
    if th < 1e-12:
        return np.eye(3) + K
    return np.eye(3) + math.sin(th) / th * K + (1.0 - math.cos(th)) / th ** 2 * (K @ K)


class PredictiveStack:
    """``Controller`` v2 (module docstring); ``mcu`` is None: the MCPU models the chips it commands through the I2C
    latency it knows, exactly as the oracle does with the truth (twin/oracle.py)."""

    name = "predictive"
    mcu = None
    signals = ("est_roll_rad", "est_pitch_rad", "est_yaw_rad", "pan_ref_rad", "tilt_ref_rad", "calibrating",
               "chassis_rate_x_rad_s", "chassis_rate_y_rad_s", "chassis_rate_z_rad_s", "tilt_ref_clamped",
               "pan_offset_rad", "tilt_offset_rad", "in_keyhole", "calibration_segment",
               "calibration_residual_mg", "pan_residual_rad", "tilt_residual_rad") + health.SIGNALS

    def __init__(self, config: PredictiveStackConfig):
        self.config = config
        self.reset()

    @property
    def period_s(self) -> float:
        return self.config.period_s

    @property
    def mid_ranging(self) -> bool:
        return self.config.mid_ranging

    def eis_feedback(self, pan_offset_rad: float, tilt_offset_rad: float) -> None:
        """The EIS's latest crop as joint offsets (mid-ranging input, twin/loop/eis_part.py)."""
        self._mr.feed(pan_offset_rad, tilt_offset_rad)

    def reset(self, seed: int | None = None) -> None:
        c = self.config
        lim = c.drive_limits
        self.estimator = (QuaternionAttitude(c.attitude) if c.predictive.estimator == "quaternion"
                          else AttitudeEstimator(c.estimator))
        n = max(c.predictive.fit_order + 2, int(round(c.predictive.history_s / c.period_s)))
        self.history: deque[tuple[float, np.ndarray]] = deque(maxlen=n)
        self.models = {a: RampModel(lim[a]) for a in ("pan", "tilt")}      # the chips, from power-on (at rest)
        self.pending: deque[tuple[float, float, float]] = deque()          # (arrival time, pan, tilt targets)
        self._snap = None                   # the chips' models and pending targets at the previous tick
        self.dv_max = {a: max_rate_step(lim[a], 0.5 * c.period_s) for a in ("pan", "tilt")}
        self.q0: dict[str, float] | None = None
        self.offset = {"pan": 0.0, "tilt": 0.0}
        self._pan = PanUnwrapper()
        p = c.predictive
        self._pan_goal = PanGoal(p.pan_goal, c.period_s, min(lim["pan"].amax_rad_s2, lim["pan"].dmax_rad_s2),
                                 lim["pan"].vmax_rad_s)
        self._mr = MidRanging(c.mid_ranging_settings, c.period_s)
        R = R_body_from_ned(c.desired_roll_rad, c.desired_pitch_rad, c.desired_yaw_rad).T
        self.axis_des_ned = R[:, 0]
        # a restart (mcpu_restart) with a retained attitude warm-starts (controllers/core/health.py): no new
        # power-on sweep at sea; the finished calibration's accelerometer correction is kept
        prev = getattr(self, "_calib", None)
        warm = getattr(self, "retained", None) is not None and self.retained.valid
        if warm:
            self._calib = prev if (prev is not None and prev.done) else None
            self._restore(self.retained.stack_state)
        else:
            self._calib = self._make_calibration()
        self._cal_goal: tuple[int, dict[str, float]] | None = None
        self._gyro_fix = self._gyro_correction()
        self._health_reset()

    def _gyro_correction(self):
        """The finished sweep's gyro sensitivity correction (controllers/calibration/gyro.py), or None."""
        cal = self._calib
        return cal.result.gyro_correction() if (cal is not None and cal.done and cal.result is not None) else None

    def _retain(self) -> dict:
        """What the MCU's retained RAM keeps of the chip models (module doc of controllers/core/health.py): the
        chips keep their last target through a restart, so the restarted models must know it."""
        return {"models": {a: RampModel.from_model(m) for a, m in self.models.items()},
                "pending": list(self.pending), "q0": dict(self.q0), "offset": dict(self.offset),
                "pan_unwrap": (self._pan.unwrapped_rad, self._pan._last_wrapped_rad), "snap": self._snap}

    def _restore(self, st: dict | None) -> None:
        if not st:
            return
        self.models = {a: RampModel.from_model(m) for a, m in st["models"].items()}
        self.pending = deque(st["pending"])
        self.q0, self.offset = dict(st["q0"]), dict(st["offset"])
        self._pan.unwrapped_rad, self._pan._last_wrapped_rad = st["pan_unwrap"]
        self._snap = st["snap"]

    # ------------------------------------------------------------------ survival (controllers/core/health.py)
    def _health_reset(self) -> None:
        """Guards fresh; the retained state (what survives a restart) kept: a warm start if it holds a calibration."""
        self.retained = getattr(self, "retained", None) or health.RetainedState()
        self._warm = self.retained.valid
        self._imu_guard = health.ImuGuard()
        self._enc_guard = health.EncoderGuard()
        self._ticks = health.TickMonitor(self.config.period_s)
        self._last: Command | None = None
        self._measured = {"pan": True, "tilt": True}
        if self._warm:                          # bridge the FIFO's samples of the downtime to the retained one
            self._imu_guard.resume(self.retained.imu_last_sample)
        self._temp = health.TemperatureMonitor(self.config.predictive.gyro_tempco_sensor_rad_s_per_c)
        self._resid = health.ResidualMonitor(self.config.period_s)
        self._temp.t_ref_c = self.retained.temperature_ref_c

    def _health_inputs(self, imu: ImuChunk, encoders: EncoderReading, t_s: float) -> tuple[ImuChunk, EncoderReading]:
        """The chunk cleaned, the encoders gated against the chip models (after _advance_models); a warm start
        after a restart: the retained gyro bias and heading, no still calibration."""
        self._ticks.update(t_s)
        imu = self._imu_guard.filter(imu)
        pred = {"pan": math.nan, "tilt": math.nan}
        if self.q0 is not None:
            pred = {a: self.models[a].x + self.q0[a] + self.offset[a] for a in ("pan", "tilt")}
        encoders, self._measured = self._enc_guard.filter(encoders, pred, wrap={"pan": True})
        if self._warm and math.isfinite(encoders.pan_rad):
            self._warm_start(encoders.pan_rad, imu)
        return imu, encoders

    def _warm_start(self, pan_rad: float, imu: ImuChunk) -> None:
        """The retained attitude, bias and accelerometer correction. If the chunk continues the retained last
        sample (the FIFO kept the downtime's samples, the guard bridged what it lost), the estimator resumes at
        that sample and integrates the downtime: the whole rotation, the chassis' own included. Else (the FIFO was
        reset) the heading is the retained one plus the pan turned since (the chassis' turn is not observable)."""
        est, r = self.estimator, self.retained
        bx, by, bz = r.gyro_bias_sensor_rad_s
        last = r.imu_last_sample
        h = self._imu_guard.s.sample_period_s
        resumed = last is not None and len(imu) > 0 and float(imu.t_s[0]) - float(last[0]) <= 1.5 * h
        yaw = r.yaw_rad if resumed else r.heading_now(pan_rad)
        est.calibrating, est.calibration_still = False, True
        est._initialized = True                          # the retained attitude, not one accelerometer sample's
        if isinstance(est, QuaternionAttitude):
            from controllers.estimation.quaternion import quat_from_R
            cal = self._calib.result if self._calib is not None else None
            if cal is not None and cal.applied:          # keep the power-on calibration's accelerometer correction
                est.start_calibrated(R_body_from_ned(r.roll_rad, r.pitch_rad, yaw).T, [bx, by, bz], cal.correction(),
                                     self._gyro_fix)
            est.bias = [bz, by, -bx]                     # sensor (X_s, Y_s, Z_s) -> FRD (Z_s, Y_s, -X_s)
            est.q = quat_from_R(R_body_from_ned(r.roll_rad, r.pitch_rad, yaw).T)
            if resumed and r.filter_state is not None:   # exactly the retained quaternion and bias
                est.q, est.bias = tuple(r.filter_state[0]), list(r.filter_state[1])
            if resumed:
                est.t_last_s = float(last[0])
        else:
            est.gyro_bias_rad_s = [bx, by, bz]
            est._set_angles(r.roll_rad, r.pitch_rad)
            est.yaw_rad = yaw
        self._warm, self._restart_flag = False, True

    def _slew_bounds(self, pan_rad: float) -> dict[str, tuple[float, float]]:
        """Joint-rate bounds keeping the camera inside the gyro's range, from the latest chassis rate."""
        w = self.history[-1][1] if self.history else np.zeros(3)
        c, s = math.cos(pan_rad), math.sin(pan_rad)
        wy, wz = -s * w[0] + c * w[1], w[2]               # the chassis rate in the pan frame: Rz(pan)^T w
        b_pan, b_tilt = health.slew_bounds((wy, wz), SLEW_LIMIT_RAD_S)
        return {"pan": b_pan, "tilt": b_tilt}

    def _resync(self, a: str, meas: float) -> None:
        """The gate found the axis persistently elsewhere: the encoder is the truth, the offset jumps to it."""
        self.offset[a] = meas - (self.models[a].x + self.q0[a])

    def _health_outputs(self, cmd: Command, t_s: float, calibrating: bool, pan_rad: float) -> Command:
        """Slews inside the gyro's range; the retained state stored; the health flags published; while the chunk
        held no sample (after the calibration) the last command and signals again instead of a stop."""
        flags = {**self._imu_guard.flags, **self._enc_guard.flags, "health_tick_late": self._ticks.late,
                 "health_restart": getattr(self, "_restart_flag", False), "health_imu_temperature": self._temp.flag,
                 "health_drive_residual": self._resid.flag}
        self._restart_flag = False
        if self._last is not None and not calibrating and math.isnan(cmd.diagnostics.get("pan_ref_rad", 0.0)):
            cmd = Command(self._last.pan_rate_rad_s, self._last.tilt_rate_rad_s,
                          {**self._last.diagnostics, **{k: v for k, v in cmd.diagnostics.items()
                                                        if math.isfinite(v)}})
            self.pending.pop()                           # the chips get the last target again, not a stop
            self._command(t_s, cmd.pan_rate_rad_s, cmd.tilt_rate_rad_s)
        u = (cmd.pan_rate_rad_s, cmd.tilt_rate_rad_s)
        if not calibrating:
            bias = np.asarray(self.estimator.gyro_bias_sensor_rad_s if isinstance(self.estimator, QuaternionAttitude)
                              else self.estimator.gyro_bias_rad_s)
            d = cmd.diagnostics
            self.retained.store(bias, d["est_roll_rad"], d["est_pitch_rad"], d["est_yaw_rad"], pan_rad)
            if isinstance(self.estimator, QuaternionAttitude):
                self.retained.filter_state = (tuple(self.estimator.q), list(self.estimator.bias))
            self.retained.imu_last_sample = self._imu_guard.last_good
            self.retained.stack_state = self._retain()
        diag = dict(cmd.diagnostics)
        diag.update({k: float(v) for k, v in flags.items()})
        diag["health_imu_filled_samples"] = float(self._imu_guard.filled)
        out = Command(u[0], u[1], diag)
        if not calibrating:
            self._last = out
        return out

    def _advance_models(self, t_s: float) -> None:
        while self.pending and self.pending[0][0] <= t_s:
            t_a, vp, vt = self.pending.popleft()
            for a, v in (("pan", vp), ("tilt", vt)):
                self.models[a].advance_until(t_a)
                self.models[a].set_target(v)
        for m in self.models.values():
            m.advance_until(t_s)

    def _command(self, t_s: float, vp: float, vt: float) -> None:
        self.pending.append((t_s + self.config.latency_s, vp, vt))
        self._snap = (t_s, {a: RampModel.from_model(m) for a, m in self.models.items()}, list(self.pending))

    @property
    def in_keyhole(self) -> bool:
        """Whether the pan goal holds in the keyhole (controllers/pointing/pan_goal.py)."""
        return self._pan_goal.in_keyhole

    def _chip_at(self, axis: str, t_a: float) -> RampModel:
        """A copy of the chip model as it will be at t_a (after the I2C latency): its pending targets applied."""
        m = RampModel.from_model(self.models[axis])
        for t_arr, vp, vt in self.pending:
            m.advance_until(t_arr)
            m.set_target(vp if axis == "pan" else vt)
        m.advance_until(t_a)
        return m

    def _model_x_at(self, axis: str, t: float) -> float:
        """The chip model's position at a time since the previous tick (its profile replayed from the snapshot)."""
        t_snap, models, pending = self._snap
        m = RampModel.from_model(models[axis])
        if t <= t_snap:
            return m.x - m.v * (t_snap - t)
        for t_arr, vp, vt in pending:
            if t_arr > t:
                break
            m.advance_until(t_arr)
            m.set_target(vp if axis == "pan" else vt)
        m.advance_until(t)
        return m.x

    def step(self, imu: ImuChunk, encoders: EncoderReading, t_s: float) -> Command:
        imu = self._temp.correct(imu)            # the gyro bias' temperature change (TEMP_OUT), if calibrated
        self.retained.temperature_ref_c = self._temp.t_ref_c
        if self._calib is not None and not self._calib.done:
            return self._calibration_step(imu, encoders, t_s)
        self._advance_models(t_s)
        imu, encoders = self._health_inputs(imu, encoders, t_s)
        cmd = self._step(imu, encoders, t_s)
        d = cmd.diagnostics
        return self._health_outputs(cmd, t_s, bool(d["calibrating"]), encoders.pan_rad)

    def _step(self, imu: ImuChunk, encoders: EncoderReading, t_s: float) -> Command:
        c, p = self.config, self.config.predictive
        est = self.estimator
        quat = isinstance(est, QuaternionAttitude)
        if quat:
            est.update(imu)
            calibrating = not est.ready
            roll, pitch, yaw = est.euler_rpy_rad()
            bias_s = np.asarray(est.gyro_bias_sensor_rad_s)
        else:
            est.process(imu)
            calibrating = est.calibrating or est.accepted_samples == 0
            roll, pitch, yaw = est.roll_rad, est.pitch_rad, est.yaw_rad
            bias_s = np.asarray(est.gyro_bias_rad_s)
        meas = {"pan": self._pan.update(encoders.pan_rad), "tilt": encoders.tilt_rad}
        if self.q0 is None:
            self.q0 = dict(meas)
        k = min(1.0, c.period_s / p.offset_tau_s)
        resid = {a: (meas[a] - (self.models[a].x + self.q0[a]) - self.offset[a]) if self._measured[a] else 0.0
                 for a in ("pan", "tilt")}
        if not calibrating:
            self._resid.update(resid)
        for a in ("pan", "tilt"):                       # encoder - model: belt deflection, slip (slow, low-passed)
            if self._enc_guard.flags["health_drive_mismatch"] and self._measured[a]:
                self._resync(a, meas[a])
            elif self._measured[a]:                      # a rejected or missing reading leaves the offset
                self.offset[a] += k * (meas[a] - (self.models[a].x + self.q0[a]) - self.offset[a])
        q = {a: self.models[a].x + self.q0[a] + self.offset[a] for a in ("pan", "tilt")}
        qd = {a: self.models[a].v for a in ("pan", "tilt")}
        qdd = {a: self.models[a].a for a in ("pan", "tilt")}
        diag = {"calibrating": float(calibrating), "pan_ref_rad": math.nan, "tilt_ref_rad": math.nan,
                "chassis_rate_x_rad_s": math.nan, "chassis_rate_y_rad_s": math.nan,
                "chassis_rate_z_rad_s": math.nan, "tilt_ref_clamped": 0.0, "pan_offset_rad": self.offset["pan"],
                "tilt_offset_rad": self.offset["tilt"], "est_roll_rad": roll, "est_pitch_rad": pitch,
                "est_yaw_rad": yaw, "in_keyhole": float(self.in_keyhole), "pan_residual_rad": resid["pan"],
                "tilt_residual_rad": resid["tilt"]}
        g = np.asarray(imu.gyro_rad_s, dtype=float)
        if self._gyro_fix is not None and len(imu):   # the sweep's gyro scale / cross-axis fit (the filter: its own)
            g = self._gyro_fix.apply(g)
        ok = np.all(np.isfinite(g), axis=1) if len(imu) else np.zeros(0, bool)
        if calibrating or not ok.any():
            self.history.clear()
            self._command(t_s, 0.0, 0.0)
            return Command(0.0, 0.0, diag)
        # 2. the chassis rate at the chunk's mean time (the gyro through its DLPF), joint angles/rates then
        wx, wy, wz = g[ok].mean(axis=0) - bias_s
        w_cam = np.array([wz, wy, -wx])                               # sensor -> FRD body (X_s up, Z_s optical)
        t_imu = np.asarray(imu.t_s)[ok] - p.imu_delay_s
        t_g = float(np.mean(t_imu))
        t0, t1 = float(t_imu[0]), float(t_imu[-1])
        if self._snap is not None and t1 > t0:           # the joints' mean rate over the chunk (as the gyro's)
            rg = {a: (self._model_x_at(a, t1) - self._model_x_at(a, t0)) / (t1 - t0) for a in q}
            qg = {a: self._model_x_at(a, t_g) + self.q0[a] + self.offset[a] for a in q}
        else:
            back = t_s - t_g
            qg = {a: q[a] - qd[a] * back + 0.5 * qdd[a] * back * back for a in q}
            rg = {a: qd[a] - qdd[a] * back for a in q}
        w_ch = _Rz(qg["pan"]) @ (_Ry(qg["tilt"]) @ (w_cam - rg["tilt"] * np.array([0.0, 1.0, 0.0]))
                                 - rg["pan"] * np.array([0.0, 0.0, 1.0]))
        self.history.append((t_g, w_ch))
        diag.update(chassis_rate_x_rad_s=w_ch[0], chassis_rate_y_rad_s=w_ch[1], chassis_rate_z_rad_s=w_ch[2])
        R_cam = np.asarray(est.R_ned_body) if quat else R_body_from_ned(roll, pitch, yaw).T   # the estimate
        R_ch0 = R_cam @ (_Rz(q["pan"]) @ _Ry(q["tilt"])).T                       # the chassis at the tick
        # 3. prediction of w_ch: polynomial fit in (t - t_g), integrated from the tick
        ts = np.array([hh[0] for hh in self.history]) - t_g
        ws = np.array([hh[1] for hh in self.history])
        order = min(p.fit_order, len(ts) - 1)
        coef = np.linalg.lstsq(np.vander(ts, order + 1, increasing=True), ws, rcond=None)[0]

        def integral(t: float) -> np.ndarray:
            dt = t - t_g
            return sum(coef[j] * dt ** (j + 1) / (j + 1) for j in range(order + 1))

        mr = self._mr.step() if c.mid_ranging else (0.0, 0.0)      # mid-ranging: the crop's offset (Fig. 8.5)

        def axis_c(t: float) -> np.ndarray:
            """The desired optical axis in the predicted chassis frame at t."""
            return (R_ch0 @ _exp(integral(t) - integral(t_s))).T @ self.axis_des_ned

        lo, hi = c.tilt_min_rad + p.tilt_margin_rad, c.tilt_max_rad - p.tilt_margin_rad
        # 4. the goal when the next command arrives (t_b), and the rate then. Pan first: pan* = atan2 of the axis in
        # the chassis, except in the keyhole (the axis within keyhole_half_angle of the pan axis, left again beyond
        # it + hysteresis: controllers/pointing/axis.py), where pan* turns arbitrarily fast and pan holds instead.
        t_a, t_b, dt = t_s + c.latency_s, t_s + c.period_s + c.latency_s, 1e-3
        d_b = axis_c(t_b)
        pan_goal, pan_rate = self._pan_goal.step(axis_c(t_b - dt), d_b, axis_c(t_b + dt), dt,
                                                 q["pan"] + qd["pan"] * (t_b - t_s), qd["pan"], offset_rad=mr[0])
        # 5. the ramp inversion from the chips' state when this command arrives (their pending targets applied);
        # then tilt carries the axis for the pan the chip will *be at* (the tilt on the reachable arc closest to the
        # axis: axis.tilt_for_pan), so a pan that lags (or holds in the keyhole) costs at most the axis' angle from
        # the pan axis, never more than a camera held at tilt -90 deg
        ms = {a: self._chip_at(a, t_a) for a in ("pan", "tilt")}
        out = {}
        bounds = self._slew_bounds(q["pan"])          # the camera's rate inside the gyro's range (survival)
        out["pan"], _ = invert_interval(ms["pan"], pan_goal - self.q0["pan"] - self.offset["pan"], pan_rate,
                                        c.period_s, self.dv_max["pan"])
        out["pan"] = health.clamp(out["pan"], bounds["pan"])
        x_b, v_b = ms["pan"].state_after(out["pan"], c.period_s)
        pan_b = x_b + self.q0["pan"] + self.offset["pan"]
        tb = min(max(tilt_for_pan(d_b, pan_b, lo, hi) + mr[1], lo), hi)
        t_p = tilt_for_pan(axis_c(t_b + dt), pan_b + v_b * dt, lo, hi)
        t_m = tilt_for_pan(axis_c(t_b - dt), pan_b - v_b * dt, lo, hi)
        tilt_star = math.atan2(-d_b[2], math.hypot(d_b[0], d_b[1]))
        clamped = not lo <= tilt_star <= hi
        diag.update(pan_ref_rad=pan_goal, tilt_ref_rad=tb, tilt_ref_clamped=float(clamped),
                    in_keyhole=float(self.in_keyhole))
        out["tilt"], _ = invert_interval(ms["tilt"], tb - self.q0["tilt"] - self.offset["tilt"],
                                         (t_p - t_m) / (2 * dt), c.period_s, self.dv_max["tilt"])
        out["tilt"] = health.clamp(out["tilt"], bounds["tilt"])
        self._command(t_s, out["pan"], out["tilt"])
        return Command(out["pan"], out["tilt"], diag)


    # ------------------------------------------------------------------ power-on self-calibration
    def _make_calibration(self) -> PowerOnCalibration | None:
        c = self.config
        if not (c.calibration.enabled and c.predictive.estimator == "quaternion"):
            return None
        return PowerOnCalibration(c.calibration, c.drive_limits, c.period_s, c.latency_s,
                                  initial_yaw_rad=c.attitude.calibration.initial_yaw_rad)

    @property
    def power_on_still_s(self) -> float:
        """How long the base must stay still from power-on for the self-calibration [s] (0: none)."""
        return 0.0 if self._calib is None else self._calib.budget_s

    def calibration_report(self) -> dict | None:
        """The self-calibration's result (controllers/calibration/sweep.py CalibrationResult.report), or None."""
        cal = self._calib
        if cal is None:
            return None
        if cal.result is None:
            return {"applied": False, "reason": "not finished", "duration_s": cal.budget_s}
        return cal.result.report()

    def _calibration_step(self, imu: ImuChunk, encoders: EncoderReading, t_s: float) -> Command:
        """One tick of the sweep: the chip models and encoder offsets kept as in :meth:`step`, the sweep's goal
        reached with :func:`~controllers.calibration.sweep.move_target` on the models, and at its end the
        quaternion filter started from the calibrated attitude, bias and accelerometer correction."""
        c, cal = self.config, self._calib
        self._advance_models(t_s)
        meas = {"pan": self._pan.update(encoders.pan_rad), "tilt": encoders.tilt_rad}
        if self.q0 is None:
            self.q0 = dict(meas)
        k = min(1.0, c.period_s / c.predictive.offset_tau_s)
        for a in ("pan", "tilt"):      # not while moving: the 50 Hz encoder lags the model by up to 20 ms there
            if not cal.moving:
                self.offset[a] += k * (meas[a] - (self.models[a].x + self.q0[a]) - self.offset[a])
        at_rest = not self.pending and all(m.v == 0.0 and m.a == 0.0 and m.target == 0.0
                                           for m in self.models.values())
        cal.update(t_s, np.asarray(imu.t_s), np.asarray(imu.gyro_rad_s), np.asarray(imu.accel_m_s2), meas, at_rest)
        diag = {"calibrating": 1.0, "calibration_segment": float(cal.segment), "pan_offset_rad": self.offset["pan"],
                "tilt_offset_rad": self.offset["tilt"]}
        out = {"pan": 0.0, "tilt": 0.0}
        if cal.done:
            r = cal.result
            self._gyro_fix = r.gyro_correction()
            if r.applied:
                self.estimator.start_calibrated(r.R_ned_body_end, r.gyro_bias_sensor_rad_s, r.correction(),
                                                self._gyro_fix)
            diag["calibration_residual_mg"] = (r.fit.residual_rms_m_s2 / (1e-3 * STANDARD_GRAVITY_M_S2)
                                               if r.fit is not None else math.nan)
            self.history.clear()
        elif cal.moving:
            if self._cal_goal is None or self._cal_goal[0] != cal.segment:   # frozen per move, in model coordinates
                self._cal_goal = (cal.segment, {a: cal.goal[a] - self.q0[a] - self.offset[a] for a in ("pan", "tilt")})
            goal = self._cal_goal[1]
            t_a = t_s + c.latency_s
            for a in ("pan", "tilt"):
                out[a] = move_target(self._chip_at(a, t_a), goal[a], cal.cruise[a], c.period_s)
        self._command(t_s, out["pan"], out["tilt"])
        return Command(out["pan"], out["tilt"], diag)


@register("predictive", "beyond the thesis: gyro prediction across the delay and the TMC4361A ramp as the model "
          "(inverted over each 20 Hz interval; ch. 10.3-10.4)")
def _make(ctx: ControllerContext, overrides: dict) -> PredictiveStack:
    if ctx.reference_fn is not None:
        raise UnknownControllerError(f"controller 'predictive' stabilizes against base motion; scenario "
                                     f"{ctx.scenario!r} is a joint experiment (use pid-joint)")
    if ctx.drive_limits is None:
        raise UnknownControllerError("controller 'predictive' needs the TMC4361A registers (ControllerContext."
                                     "drive_limits); build it through twin.run.run or pass them")
    r, p, y = ctx.desired_euler_rad
    cfg = PredictiveStackConfig(desired_roll_rad=r, desired_pitch_rad=p, desired_yaw_rad=y, period_s=ctx.period_s,
                                latency_s=ctx.command_latency_s, drive_limits=dict(ctx.drive_limits))
    return PredictiveStack(apply_overrides(cfg, overrides))

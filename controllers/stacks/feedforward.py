"""Beyond the thesis: the same stack with reference feed-forward and dead-time compensation.

The thesis' loop acts on the *error* only, so a disturbance that the reference generator already knows (the base
rotation, through eq. 5.1) is corrected a loop delay late: at sea frequencies most of the residual LOS error is
this lag (|1 - T(jw)| of the design, controllers/design/pid_design.py). Two classic additions (Astrom & Hagglund, Advanced
PID Control, 2006, sec. 5.5 "feedforward"; the plant's dead time is known from Fig. 6.5):

* velocity feed-forward: the inverse of the identified plant e^{-Ts} a/(s (s + a)) (eq. 8.14) is
  e^{sT}(s + s^2/a), i.e. u_ff = r_dot(t + T) + r_ddot(t + T)/a ~ r_dot(t + tau) ~ r_dot + tau r_ddot with
  tau = T + 1/a + h/2 (dead time, lag, and the half sample of the backward differences);
* prediction: the PID tracks r(t + tau) ~ r + tau r_dot, so it does not fight the lag the feed-forward expects;
* a slew limit inside the gyro's range (SLEW_LIMIT_RAD_S), so the estimator never loses the camera;
* survival (docs/faults.md): the guards of controllers/core/health.py, acceleration rejection in the attitude
  update (controllers/estimation/attitude.py AccelRejectionSettings: a fast turn's centripetal acceleration no
  longer drags the tilt estimate) and an encoder guard that predicts each reading with the chips' ramps
  (:class:`ChipModels`).
r_dot and r_ddot are backward differences of the reference (eq. 5.1 output), low-pass filtered (first order,
tau_filter_s) because the reference carries the estimator's noise. Everything else is the thesis' stack.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np

from controllers.core import health
from controllers.core.interface import Command, EncoderReading, ImuChunk
from controllers.estimation.attitude import AccelRejectionSettings, EstimatorSettings
from controllers.loops.pid import PidSettings, pan_pid_settings, tilt_pid_settings
from controllers.stacks.thesis import ThesisStack, ThesisStackConfig, _desired_config
from controllers.core.overrides import apply_overrides
from controllers.core.validation import ParameterError, bad
from controllers.registry import ControllerContext, register
from controllers.eis.eis import MidRanging, MidRangingSettings
from controllers.models.ramp_inversion import RampModel
from controllers.models.tmc4361a import RampLimits



@dataclass(frozen=True)
class FeedforwardSettings:
    """gain: share of r_dot fed forward [-] (1 = full); tau_lead_s: prediction horizon [s]. T + 1/a + h/2 of
    Fig. 6.5 and the 20 Hz loop is 0.079 s, but the set-point weight (beta < 1) and the rate filter already add
    lead/lag of their own: 0.05 s minimizes the 0.1-0.4 Hz residual on the identified plant (tests/test_feedforward.py
    simulates it: the error falls to 0.2, 0.16 and 0.27 of the thesis loop's at 0.1, 0.2, 0.4 Hz); tau_filter_s: r_dot/r_ddot low-pass time constant [s] (assumption:
    0.05 s keeps the estimator's noise out while adding < 18 deg of phase at 1 Hz)."""

    gain: float = 1.0
    tau_lead_s: float = 0.05
    tau_filter_s: float = 0.05

    def __post_init__(self) -> None:
        if not (isinstance(self.gain, (int, float)) and 0.0 <= self.gain <= 2.0):
            raise bad("FeedforwardSettings", "gain", self.gain, "a number in [0, 2]")
        if not (isinstance(self.tau_lead_s, (int, float)) and 0.0 <= self.tau_lead_s <= 1.0):
            raise bad("FeedforwardSettings", "tau_lead_s", self.tau_lead_s, "a number in [0, 1] s")
        if not (isinstance(self.tau_filter_s, (int, float)) and 0.0 <= self.tau_filter_s <= 5.0):
            raise bad("FeedforwardSettings", "tau_filter_s", self.tau_filter_s, "a number in [0, 5] s")


#: Slew limit of the feed-forward stack: 80 % of the MPU-6050's +-250 deg/s range (thesis sec. 3.3). The thesis'
#: 700/500 deg/s limits (eqs 3.3-3.4) let a large pan correction spin the camera faster than the gyro can measure;
#: saturated samples are rejected, the attitude estimate freezes and the reference runs away (sec. 10.1 warns that
#: +-250 deg/s saturates easily). tests/test_feedforward.py shows both.
SLEW_LIMIT_RAD_S = math.radians(200.0)


def _slew_limited(settings_fn):
    return lambda: replace(settings_fn(), output_limit_rad_s=SLEW_LIMIT_RAD_S)


#: thesis-ff's acceleration-rejection gate. Assumption 15 deg, not imufusion's default 10 deg: at 10 deg the gate
#: rejected beam-sea samples whose sway and lever-arm accelerations tilt the specific force beyond it, and the
#: accepted rest biased the tilt (boat-abeam, seeds 0-4, 60 s: LOS RMS 0.795 -> 0.846 deg, mean jitter 0.591 ->
#: 0.576 deg); at 15 and 20 deg the same runs are those without the gate, to the bit, and a 300 deg/s base turn,
#: whose tangential acceleration puts the accelerometer 18-50 deg off, is still held out (recovery 1.30 s at 15 deg,
#: 1.31 s at 20; docs/faults.md).
ACCEL_GATE_RAD = math.radians(15.0)


def _rejecting_estimator() -> EstimatorSettings:
    """The thesis' estimator with acceleration rejection (controllers/estimation/attitude.py AccelRejectionSettings):
    a fast turn or a slam no longer drags the tilt estimate toward the accelerometer's wrong inclination."""
    return EstimatorSettings(accel_rejection=AccelRejectionSettings(enabled=True,
                                                                    inclination_error_rad=ACCEL_GATE_RAD))


@dataclass(frozen=True)
class FeedforwardStackConfig(ThesisStackConfig):
    estimator: EstimatorSettings = field(default_factory=_rejecting_estimator)
    pan_pid: PidSettings = field(default_factory=_slew_limited(pan_pid_settings))
    tilt_pid: PidSettings = field(default_factory=_slew_limited(tilt_pid_settings))
    feedforward: FeedforwardSettings = field(default_factory=FeedforwardSettings)
    #: the EIS's crop offset drives the references (controllers/eis/eis.py MidRanging, thesis Fig. 8.5)
    mid_ranging: bool = False
    mid_ranging_settings: MidRangingSettings = field(default_factory=MidRangingSettings)
    #: {"pan": RampLimits, "tilt": RampLimits}: the TMC4361A registers the firmware writes (ControllerContext
    #: drive_limits, the registry fills them in). Given, the encoder guard predicts each reading with the chips' S-ramps
    #: (:class:`ChipModels`); None: the last reading plus the commanded rate (no ramp, no latency).
    drive_limits: dict | None = None
    #: the MCPU -> chip (I2C) latency [s] the chip models apply to each command (ControllerContext
    #: command_latency_s; 8 ms: twin model.drive.command_latency_s)
    command_latency_s: float = 0.008

    def __post_init__(self) -> None:
        super().__post_init__()
        d = self.drive_limits
        if d is not None and not (isinstance(d, dict) and set(d) == {"pan", "tilt"}
                                  and all(isinstance(v, RampLimits) for v in d.values())):
            raise bad("FeedforwardStackConfig", "drive_limits", d, "None or {'pan': RampLimits, 'tilt': RampLimits}")
        v = self.command_latency_s
        if not (isinstance(v, (int, float)) and math.isfinite(v) and 0.0 <= v < self.pan_pid.h_s):
            raise bad("FeedforwardStackConfig", "command_latency_s", v, f"a number in [0, {self.pan_pid.h_s}) s")
        if not isinstance(self.mid_ranging, bool) or not isinstance(self.mid_ranging_settings, MidRangingSettings):
            raise ParameterError(f"FeedforwardStackConfig.mid_ranging = {self.mid_ranging!r} is not allowed; "
                                 "expected true or false (and mid_ranging_settings a MidRangingSettings)")
        if not isinstance(self.feedforward, FeedforwardSettings):
            raise ParameterError(f"FeedforwardStackConfig.feedforward = {self.feedforward!r} is not allowed; "
                             "expected a FeedforwardSettings")


class ChipModels:
    """The two TMC4361A chips as thesis-ff commands them: each velocity target reaches its chip ``latency_s`` after
    the tick that sent it, and the chip's S-ramp (thesis ch. 7, eqs 7.9-7.14; controllers/models/ramp_inversion.py
    RampModel) carries the axis toward it. :meth:`moved` is how far the ramps carried each axis since the previous
    tick: the encoder guard's prediction is the last accepted reading plus that. Without it (the last reading plus
    the commanded rate) a fast slew's ramp lag looked like a bad reading: a 200 deg/s rate change takes the pan
    ~0.2 s (AMAX 20 / DMAX 25 rad/s^2 with the S-ramp's bows, twin/plant/params.py PAN_PROFILE), over which the
    axis falls ~15-20 deg behind the commanded rate's integral. Measured after the 300 deg/s turn (default boat,
    seed 0): the guard rejected true readings up to 3 ticks in a row, used its wrong prediction instead, and the
    pan oscillated for 1.3 s (up to 39 deg of LOS error; recovery 1.84 s, 1.42 s with the chip models)."""

    AXES = ("pan", "tilt")

    def __init__(self, limits: dict, latency_s: float) -> None:
        self.limits, self.latency_s = limits, float(latency_s)
        self.models: dict[str, RampModel] | None = None      # built at the first tick (the chips at rest)
        self.pending: deque = deque()                         # (arrival time, pan target, tilt target)
        self.x_prev: dict[str, float] = {}

    def _advance(self, t_s: float) -> None:
        m = self.models
        while self.pending and self.pending[0][0] <= t_s:
            t_a, vp, vt = self.pending.popleft()
            for a, v in zip(self.AXES, (vp, vt)):
                m[a].advance_until(t_a)
                m[a].set_target(v)
        for a in self.AXES:
            m[a].advance_until(t_s)

    def moved(self, t_s: float) -> dict[str, float]:
        """{axis: displacement [rad] of the ramps from the previous call to ``t_s``} (0 at the first call)."""
        if self.models is None:
            self.models = {a: RampModel(self.limits[a]) for a in self.AXES}
            for m in self.models.values():
                m.t = t_s
        self._advance(t_s)
        x = {a: self.models[a].x for a in self.AXES}
        out = {a: x[a] - self.x_prev.get(a, x[a]) for a in self.AXES}
        self.x_prev = x
        return out

    def command(self, t_s: float, pan_rad_s: float, tilt_rad_s: float) -> None:
        """The targets sent in the tick at ``t_s`` (they arrive ``latency_s`` later)."""
        self.pending.append((t_s + self.latency_s, float(pan_rad_s), float(tilt_rad_s)))

    def state(self) -> dict:
        """A copy for the retained state (the chips keep their last target through an MCPU restart)."""
        return {"models": None if self.models is None else {a: RampModel.from_model(m) for a, m in
                                                             self.models.items()},
                "pending": list(self.pending), "x_prev": dict(self.x_prev)}

    def restore(self, st: dict) -> None:
        self.models = None if st["models"] is None else {a: RampModel.from_model(m) for a, m in st["models"].items()}
        self.pending, self.x_prev = deque(st["pending"]), dict(st["x_prev"])


class RateFilter:
    """Backward difference + first-order low-pass (backward Euler, like eq. 4.13): r_dot of a sampled signal."""

    def __init__(self, h_s: float, tau_s: float):
        self.alpha = tau_s / (tau_s + h_s)
        self.h = h_s
        self.prev: float | None = None
        self.rate = 0.0

    def reset(self) -> None:
        self.prev, self.rate = None, 0.0

    def update(self, x: float) -> float:
        if self.prev is not None:
            raw = (x - self.prev) / self.h
            self.rate = self.alpha * self.rate + (1.0 - self.alpha) * raw
        self.prev = x
        return self.rate


class FeedforwardLaw:
    """One axis: u = PID(r + tau_lead r_dot, y) + gain r_dot, saturated like eq. 8.22 (the PID's own limit)."""

    def __init__(self, pid, settings: FeedforwardSettings, limits: tuple[float, float] = (-math.inf, math.inf)):
        self.pid, self.s = pid, settings
        self.rate = RateFilter(pid.settings.h_s, settings.tau_filter_s)
        self.acc = RateFilter(pid.settings.h_s, settings.tau_filter_s)
        self.limits = limits                       # clamp of the predicted reference (tilt limits, eq. 3.2)

    def reset(self) -> None:
        self.rate.reset()
        self.acc.reset()

    def step(self, r: float, y: float) -> tuple[float, float]:
        """(u, r_dot) for reference r and measurement y: the PID tracks r(t + tau), u_ff = r_dot(t + tau)."""
        r_dot = self.rate.update(r)
        r_ddot = self.acc.update(r_dot)
        tau = self.s.tau_lead_s
        r_pred = min(max(r + tau * r_dot, self.limits[0]), self.limits[1])
        u = self.pid.step(r_pred, y) + self.s.gain * (r_dot + tau * r_ddot)
        return _clip(u, self.pid.settings.output_limit_rad_s), r_dot


class FeedforwardStack(ThesisStack):
    """``thesis-ff``: the thesis' stack + reference velocity feed-forward and dead-time prediction."""

    name = "thesis-ff"
    EXTRA_SIGNALS = ("pan_ff_rate_rad_s", "tilt_ff_rate_rad_s") + health.SIGNALS

    def __init__(self, config: FeedforwardStackConfig | None = None) -> None:
        super().__init__(config if config is not None else FeedforwardStackConfig())

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        ff, s = self.config.feedforward, self.config.reference
        self.laws = (FeedforwardLaw(self.loops.pan_pid, ff),
                     FeedforwardLaw(self.loops.tilt_pid, ff, (s.tilt_min_rad, s.tilt_max_rad)))
        self.ff_rates_rad_s = (0.0, 0.0)
        self._mr = MidRanging(self.config.mid_ranging_settings, self.period_s)
        self._health_reset()

    @property
    def mid_ranging(self) -> bool:
        return self.config.mid_ranging

    def eis_feedback(self, pan_offset_rad: float, tilt_offset_rad: float) -> None:
        """The EIS's latest crop as joint offsets (mid-ranging input, twin/loop/eis_part.py)."""
        self._mr.feed(pan_offset_rad, tilt_offset_rad)

    # ------------------------------------------------------------------ survival (controllers/core/health.py)
    def _health_reset(self) -> None:
        """Guards fresh; the retained state (what survives a restart) kept: a warm start if it holds a calibration."""
        self.retained = getattr(self, "retained", None) or health.RetainedState()
        self._warm = self.retained.valid
        self._restart_flag = False
        self._imu_guard = health.ImuGuard()
        self._enc_guard = health.EncoderGuard()
        self._ticks = health.TickMonitor(self.period_s)
        self._temp = health.TemperatureMonitor()          # flags only: no thermal coefficient (docs/faults.md)
        self._resid = health.ResidualMonitor(self.period_s)
        self._temp.t_ref_c = self.retained.temperature_ref_c
        self._u_prev = self._u_prev2 = (0.0, 0.0)
        c = self.config
        self._chips = ChipModels(c.drive_limits, c.command_latency_s) if c.drive_limits is not None else None
        st = self.retained.stack_state
        if self._chips is not None and st is not None and "chips" in st:
            self._chips.restore(st["chips"])       # the chips kept moving toward their last targets

    def step(self, imu: ImuChunk, encoders: EncoderReading, t_s: float) -> Command:
        """The thesis' tick on guarded inputs (module doc of controllers/core/health.py)."""
        dt = self.period_s
        if self._ticks.update(t_s) and self._ticks.t_prev is not None:
            dt = self.period_s * 2          # a skipped tick: the axes moved for two periods
        imu = self._temp.correct(imu)
        self._hold_shocked(imu)
        imu = self._imu_guard.filter(imu)
        self.retained.temperature_ref_c = self._temp.t_ref_c
        pred, extra = {"pan": math.nan, "tilt": math.nan}, {}
        moved = self._chips.moved(t_s) if self._chips is not None else None
        for i, a in enumerate(("pan", "tilt")):
            last = self._enc_guard.accepted[a]
            if last is not None:            # the last accepted reading moved as the chips' ramps (or the command)
                pred[a] = last + (moved[a] if moved is not None else self._u_prev[i] * dt)
                extra[a] = abs(self._u_prev[i] - self._u_prev2[i]) * dt
        resid = {a: health._diff(float(getattr(encoders, f"{a}_rad")), pred[a], a == "pan") for a in pred
                 if math.isfinite(pred[a])}
        if not self.estimator.calibrating:
            self._resid.update(resid)             # the reading against the commanded motion (flag only)
        encoders, _ = self._enc_guard.filter(encoders, pred, wrap={"pan": True}, gate_extra_rad=extra)
        if self._warm and math.isfinite(encoders.pan_rad):
            est, r = self.estimator, self.retained
            est.calibrating, est.calibration_still = False, True
            est.gyro_bias_rad_s = list(r.gyro_bias_sensor_rad_s)
            est._initialized = True                          # roll/pitch retained, not one accelerometer sample's
            est._set_angles(r.roll_rad, r.pitch_rad)
            if est._kalman is not None and r.filter_state is not None:
                est._kalman.kf.x, est._kalman.kf.P = (a.copy() for a in r.filter_state)
            est.yaw_rad = r.heading_now(encoders.pan_rad)
            self._warm, self._restart_flag = False, True
        cmd = super().step(imu, encoders, t_s)
        est = self.estimator
        if not est.calibrating:
            self.retained.store(est.gyro_bias_rad_s, est.roll_rad, est.pitch_rad, est.yaw_rad, encoders.pan_rad)
            if est._kalman is not None:
                self.retained.filter_state = (est._kalman.kf.x.copy(), est._kalman.kf.P.copy())
        d = cmd.diagnostics
        d.update({k: float(v) for k, v in {**self._imu_guard.flags, **self._enc_guard.flags}.items()})
        d["health_tick_late"], d["health_restart"] = float(self._ticks.late), float(self._restart_flag)
        d["health_imu_temperature"] = float(self._temp.flag)
        d["health_drive_residual"] = float(self._resid.flag)
        d["health_imu_filled_samples"] = float(self._imu_guard.filled)
        self._restart_flag = False
        self._u_prev2, self._u_prev = self._u_prev, (cmd.pan_rate_rad_s, cmd.tilt_rate_rad_s)
        if self._chips is not None:
            self._chips.command(t_s, cmd.pan_rate_rad_s, cmd.tilt_rate_rad_s)
            self.retained.stack_state = {"chips": self._chips.state()}
        return cmd

    def _hold_shocked(self, imu: ImuChunk) -> None:
        """Tell the estimator which samples' accelerations the guard is about to replace by the last good one (its
        own shock rule, health.ImuGuard.filter): they carry no measurement, so they must not correct the tilt."""
        n = len(imu)
        if n == 0:
            self.estimator.hold_accelerations(())
            return
        t, a = np.asarray(imu.t_s, dtype=float), np.asarray(imu.accel_m_s2, dtype=float)
        s = self._imu_guard.s
        with np.errstate(invalid="ignore"):
            shocked = np.abs(np.linalg.norm(a, axis=1) - s.gravity_m_s2) > s.accel_shock_m_s2
        self.estimator.hold_accelerations(t[shocked])

    def _hold(self) -> tuple[float, float]:
        for law in self.laws:
            law.reset()
        self.ff_rates_rad_s = (0.0, 0.0)
        return self.loops.hold()

    def _track(self, ref) -> tuple[float, float]:
        loops = self.loops
        d_pan, d_tilt = self._mr.step() if self.config.mid_ranging else (0.0, 0.0)   # mid-ranging (Fig. 8.5)
        lo, hi = self.config.reference.tilt_min_rad, self.config.reference.tilt_max_rad
        pan_ref, tilt_ref = ref.pan_ref_rad + d_pan, min(max(ref.tilt_ref_rad + d_tilt, lo), hi)
        loops.pan_ref_rad, loops.tilt_ref_rad = pan_ref, tilt_ref
        u_pan, rate_pan = self.laws[0].step(pan_ref, loops.pan_meas_rad)
        u_tilt, rate_tilt = self.laws[1].step(tilt_ref, loops.tilt_meas_rad)
        self.ff_rates_rad_s = (rate_pan, rate_tilt)
        return u_pan, u_tilt

    def _extra_diagnostics(self, d: dict[str, float]) -> None:
        d["pan_ff_rate_rad_s"], d["tilt_ff_rate_rad_s"] = self.ff_rates_rad_s


def _clip(u: float, limit: float) -> float:
    return limit if u > limit else -limit if u < -limit else (u if math.isfinite(u) else 0.0)


@register("thesis-ff", "beyond the thesis: the same stack + reference velocity feed-forward and dead-time prediction")
def _make(ctx: ControllerContext, overrides: dict) -> FeedforwardStack:
    cfg = _desired_config(FeedforwardStackConfig, ctx)
    if ctx.drive_limits is not None:
        cfg = replace(cfg, drive_limits=dict(ctx.drive_limits), command_latency_s=ctx.command_latency_s)
    return FeedforwardStack(apply_overrides(cfg, overrides))

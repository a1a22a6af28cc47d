"""The power-on sweep the MCPU runs with the base still: poses, moves on the TMC4361A model, averaging, the fit.

Timeline (every step at an MCPU tick; the base must stay still for :attr:`PowerOnCalibration.budget_s`)::

    start pose (p0, t0): settle, dwell ─ move ─ pose 1: settle, dwell ─ ... ─ pose N ─ move back to (p0, t0):
    settle, dwell until the budget ends ─ fit, correction to the attitude filter

A *move* commands velocity targets on the chip model the stack already keeps (controllers/models/ramp_inversion.py
RampModel: the profile the TMC4361A executes, with the I2C latency): cruise towards the goal and, at the last
tick before the landing would pass it, the rate whose stop lands on it (:func:`move_target`). A pose counts as
reached when both chip models are at rest; *settle* then waits for the belts, the stepper's load angle and the
accelerometer's DLPF (4.9 ms group delay at DLPF_CFG 3), and *dwell* averages every accelerometer and gyro sample
and every encoder reading in its window. The fit (:mod:`controllers.calibration.solver`) uses the pose means with
the encoders as the known joint angles; the windows between the dwells (move + settle) give the gyro's
sensitivity matrix (:mod:`controllers.calibration.gyro`: its integral against the encoders' rotation); the gyro bias is the sample-weighted mean of the dwell means (the base
and the joints at rest: the true rate is zero; the Earth's rate, 0.004 deg/s, is below the twin's and is not
modelled by it).

The default poses (pan offset from the start pan, tilt): the start pose, then tilts +15, -45, -85 deg at the start
pan, a 180 deg pan, the same tilts back, and the start pose again: gravity sweeps 100 deg through the sensor's
X_s-Z_s plane at two pans 180 deg apart, which separates the offset from the X and Z columns of E and the base's
tilt from both (solver module doc; tests/unit/controllers/test_self_calibration.py). Monte Carlo over the
twin's unit statistics (5 mg, 1 %, 0.67 %, 1 deg base tilt) with 1 s dwells: 0.020 deg RMS error of the
corrected gravity direction at the operating tilts (docs/calibration.md).

The budget is fixed before the run (the still phase the scenario must give): the moves are simulated on the chip
model at construction, the first and last with the worst start tilt; a faster start lengthens the last dwell.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
from scipy.optimize import brentq

from controllers.calibration.gyro import MAX_FIT_ERROR, GyroCorrection, GyroFit, fit_gyro, joint_rotation_increment
from controllers.calibration.solver import DEFAULT_FREE, UNOBSERVABLE_ON_LEVEL_BASE, AccelCorrection, AccelFit, fit
from controllers.core.rotations import R_body_from_chassis, R_body_from_ned, body_from_sensor, euler_from_R
from controllers.core.units import DEG
from controllers.core.validation import bad, in_range, non_negative, positive
from controllers.estimation.fusion import STANDARD_GRAVITY_M_S2
from controllers.models.ramp_inversion import RampModel
from controllers.models.tmc4361a import RampLimits

_MG = 1e-3 * STANDARD_GRAVITY_M_S2
#: The tilt range the sweep may use: the stops of eq. 3.2 (-90 ... +20 deg) less 2 deg (assumption: the moves land
#: on the chip model within microsteps, the belts deflect < 0.1 deg; 2 deg keeps the stops untouched).
TILT_RANGE_RAD = (-88.0 * DEG, 18.0 * DEG)
_DEFAULT_POSES = ((0.0, 15.0 * DEG), (0.0, -45.0 * DEG), (0.0, -85.0 * DEG), (math.pi, -85.0 * DEG),
                  (math.pi, -45.0 * DEG), (math.pi, 15.0 * DEG))


@dataclass(frozen=True)
class SweepSettings:
    """The power-on calibration of the predictive stack (module doc).

    * enabled: run it at power-on (default True; the quaternion estimator only).
    * poses_rad: the poses between the start pose and its return, (pan offset from the start pan, tilt) [rad].
    * settle_s: wait after the chip models stop. Assumption 0.5 s: the belts' modes (> 10 Hz, twin/plant/params.py)
      and the DLPF (4.9 ms) have died out; measured on the twin: docs/calibration.md.
    * dwell_s: averaging window per pose. Assumption 1 s: 500 samples, 0.28 mg of noise on each pose mean at the
      datasheet's 400 ug/sqrt(Hz) (PS-MPU-6000A sec. 6.2), 0.016 deg.
    * final_dwell_s: the shortest last window at the start pose (the gyro's bias average goes on there until the
      budget ends). Assumption 3 s.
    * pan_rate_rad_s, tilt_rate_rad_s: cruise rates of the moves. Assumption: 2.5 and 1.5 rad/s, below the gyro's
      250 deg/s full scale (4.4 rad/s; thesis sec. 3.3) and far below the drives' VMAX (700 / 500 deg/s, eqs
      3.3-3.4), where the twin's steppers lose no steps.
    * max_residual_mg: the fit is applied only if the RMS residual of the pose means is below it. Assumption 1 mg:
      4x the 0.25 mg of noise alone (0.28 mg per 1 s pose mean, 11 of 30 degrees of freedom fitted; measured
      0.24-0.26 mg on the twin's still base); a base rocking 0.5 deg at 0.2 Hz gives 1.6 mg.
    * max_gyro_scatter_rad_s: ... and only if every dwell's mean gyro is this close to the bias. Assumption 1e-3
      rad/s (0.057 deg/s): 5x the largest of the 8 dwell means' deviations seen on the twin's still base (1.8e-4
      rad/s: 0.005 deg/s/sqrt(Hz) over 1 s, 6e-5 rad/s each); a base rocking 0.1 deg at 0.2 Hz gives 1.3e-3.
    * gyro_sensitivity: also fit the gyro's sensitivity matrix (scale and cross-axis errors) from the moves
      between the dwells (controllers/calibration/gyro.py) and remove it from every reading after the sweep.
      Default True: the datasheet's +-3 % / +-2 % (PS-MPU-6000A sec. 6.1) over a 60 deg excursion of the camera
      is up to 1.8 deg of attitude error, which the accelerometer corrects only with its 100 s.
    * max_gyro_residual_rad: the gyro fit is applied only if the RMS residual of the moves' integrals is below it.
      Assumption 2e-3 rad (0.11 deg): 20x the 0.004-0.006 deg (7e-5 - 1.1e-4 rad) measured on the twin's still
      base (seeds 0, 3, 7; docs/calibration.md), which the noise explains (0.005 deg/s/sqrt(Hz) over ~3 s
      windows: 0.009 deg); a base rocking 0.1 deg at 0.2 Hz turns the camera by ~0.2 deg per window.
    """

    enabled: bool = True
    poses_rad: tuple[tuple[float, float], ...] = _DEFAULT_POSES
    settle_s: float = 0.5
    dwell_s: float = 1.0
    final_dwell_s: float = 3.0
    pan_rate_rad_s: float = 2.5
    tilt_rate_rad_s: float = 1.5
    max_residual_mg: float = 1.0
    max_gyro_scatter_rad_s: float = 1e-3
    gyro_sensitivity: bool = True
    max_gyro_residual_rad: float = 2e-3

    def __post_init__(self) -> None:
        c = "SweepSettings"
        for name in ("enabled", "gyro_sensitivity"):
            if not isinstance(getattr(self, name), bool):
                raise bad(c, name, getattr(self, name), "true or false")
        poses = self.poses_rad
        ok = isinstance(poses, tuple) and all(isinstance(p, tuple) and len(p) == 2 for p in poses)
        if not ok:
            raise bad(c, "poses_rad", poses, "a tuple of (pan offset, tilt) pairs [rad]")
        for pan, tilt in poses:
            in_range(c, "poses_rad (pan offset)", pan, -4.0 * math.pi, 4.0 * math.pi)
            in_range(c, "poses_rad (tilt)", tilt, *TILT_RANGE_RAD)
        for name in ("dwell_s", "pan_rate_rad_s", "tilt_rate_rad_s", "max_residual_mg", "max_gyro_scatter_rad_s",
                     "max_gyro_residual_rad"):
            positive(c, name, getattr(self, name))
        for name in ("settle_s", "final_dwell_s"):
            non_negative(c, name, getattr(self, name))
        in_range(c, "settle_s", self.settle_s, 0.0, 60.0)
        in_range(c, "dwell_s", self.dwell_s, 0.0, 60.0)
        in_range(c, "final_dwell_s", self.final_dwell_s, 0.0, 600.0)
        in_range(c, "pan_rate_rad_s", self.pan_rate_rad_s, 0.0, 4.0)   # below the gyro's 250 deg/s full scale
        in_range(c, "tilt_rate_rad_s", self.tilt_rate_rad_s, 0.0, 4.0)


# ----------------------------------------------------------------------------------------------- moves
def _land(m: RampModel, v: float, T_s: float) -> float:
    """Where the axis comes to rest if ``v`` is the target for ``T_s`` from the model's state and 0 after."""
    mm = RampModel.from_model(m)
    mm.set_target(v)
    mm.advance_until(mm.t + T_s)
    mm.set_target(0.0)
    mm.advance_until(mm.t + mm.profile.duration_s + 1e-9)
    return mm.x


def move_target(m: RampModel, x_goal: float, cruise_rad_s: float, T_s: float, tol_rad: float = 1e-5) -> float:
    """The velocity target for the next interval ``T_s`` that brings the chip model ``m`` (its state when the target
    arrives) to rest at ``x_goal``: cruise towards it while a stop after this interval would still land short, else
    the rate in [0, cruise] whose stop lands on it (brentq on the exact ramp), else 0 (already braking past it)."""
    e = x_goal - m.x
    if abs(e) <= tol_rad and m.v == 0.0 and m.a == 0.0:
        return 0.0
    s = 1.0 if e > 0 else -1.0
    if s * (_land(m, s * cruise_rad_s, T_s) - x_goal) <= 0.0:
        return s * cruise_rad_s
    if s * (_land(m, 0.0, T_s) - x_goal) >= 0.0:
        return 0.0
    return s * brentq(lambda v: _land(m, s * v, T_s) - x_goal, 0.0, cruise_rad_s, xtol=1e-10)


def simulate_move(limits: dict[str, RampLimits], distance_rad: dict[str, float], cruise_rad_s: dict[str, float],
                  period_s: float, latency_s: float) -> float:
    """Ticks x period until both chip models are at rest after a move of ``distance_rad`` per axis from rest, with
    :func:`move_target` every tick and each target arriving ``latency_s`` later (the stack's bookkeeping)."""
    models = {a: RampModel(limits[a]) for a in limits}
    pending: list[tuple[float, dict[str, float]]] = []
    for k in range(100000):
        t = k * period_s
        while pending and pending[0][0] <= t:
            t_a, v = pending.pop(0)
            for a in models:
                models[a].advance_until(t_a)
                models[a].set_target(v[a])
        for m in models.values():
            m.advance_until(t)
        if k > 0 and all(m.v == 0.0 and m.a == 0.0 and m.target == 0.0 for m in models.values()) and not pending:
            return t
        out = {}
        for a, m0 in models.items():
            m = RampModel.from_model(m0)
            for t_a, v in pending:
                m.advance_until(t_a)
                m.set_target(v[a])
            m.advance_until(t + latency_s)
            out[a] = move_target(m, distance_rad[a], cruise_rad_s[a], period_s)
        pending.append((t + latency_s, out))
    raise RuntimeError("simulate_move: no rest after 100000 ticks")  # unreachable for finite moves


@lru_cache(maxsize=32)
def sweep_budget_s(s: SweepSettings, pan: RampLimits, tilt: RampLimits, period_s: float, latency_s: float) -> float:
    """The still time the sweep needs [s]: its moves simulated on the chip models (:func:`simulate_move`; the first
    and the last with the worst start tilt inside the stops, 5 deg grid), every settle and dwell window, the
    shortest final dwell, and 3 ticks of slack per window (each phase change waits for the next tick)."""
    limits, cruise = {"pan": pan, "tilt": tilt}, {"pan": s.pan_rate_rad_s, "tilt": s.tilt_rate_rad_s}

    def move(d_pan: float, d_tilt: float) -> float:
        return simulate_move(limits, {"pan": d_pan, "tilt": d_tilt}, cruise, period_s, latency_s)
    poses = list(s.poses_rad)
    inner = sum(move(b[0] - a[0], b[1] - a[1]) for a, b in zip(poses[:-1], poses[1:]))
    worst = 0.0
    for t0 in np.linspace(-90.0 * DEG, 20.0 * DEG, 23):   # any start tilt inside the stops (eq. 3.2)
        first = move(poses[0][0], poses[0][1] - t0) if poses else 0.0
        last = move(-poses[-1][0], t0 - poses[-1][1]) if poses else 0.0
        worst = max(worst, first + last)
    n_windows = len(poses) + 2
    return float(inner + worst + n_windows * s.settle_s + (n_windows - 1) * s.dwell_s + s.final_dwell_s
                 + 3 * n_windows * period_s + period_s)


# ----------------------------------------------------------------------------------------------- the runtime
@dataclass
class _Pose:
    accel_sum: np.ndarray
    gyro_sum: np.ndarray
    n: int = 0
    pan_sum: float = 0.0
    tilt_sum: float = 0.0
    n_enc: int = 0


@dataclass
class _Move:
    """A move window (move + settle, between two dwells): the gyro's sum of g dt and of dt, and the joints'
    rotation integral from the encoders (controllers/calibration/gyro.py)."""

    enc: tuple[float, float]
    gyro_dt_sum: np.ndarray
    dt_sum: float = 0.0
    rotation: np.ndarray = field(default_factory=lambda: np.zeros(3))
    valid: bool = True


class PowerOnCalibration:
    """The sweep's state machine (module doc). Per MCPU tick: :meth:`update` with the tick's samples, the encoders
    (pan unwrapped) and whether the chip models are at rest; then :attr:`goal` is where the joints should go (None
    once done). When :attr:`done`, :attr:`result` holds the fit, gyro bias and the attitude to start from."""

    def __init__(self, settings: SweepSettings, limits: dict[str, RampLimits], period_s: float, latency_s: float,
                 initial_yaw_rad: float = 0.0) -> None:
        self.s, self.limits, self.period_s, self.latency_s = settings, dict(limits), float(period_s), float(latency_s)
        self.initial_yaw_rad = float(initial_yaw_rad)
        self.cruise = {"pan": settings.pan_rate_rad_s, "tilt": settings.tilt_rate_rad_s}
        self.budget_s = self._budget()
        self.reset()

    # -------------------------------------------------------------- the budget
    def _budget(self) -> float:
        return sweep_budget_s(self.s, self.limits["pan"], self.limits["tilt"], self.period_s, self.latency_s)

    # -------------------------------------------------------------- state
    def reset(self) -> None:
        self.t_start_s: float | None = None
        self.start: dict[str, float] | None = None
        self.segment = 0                      # 0: start pose, 1..N: poses_rad, N+1: back at the start pose
        self.phase = "move"
        self.t_phase_s = 0.0
        self.poses: list[_Pose] = []
        self._cur: _Pose | None = None
        self.moves: list[_Move] = []
        self._mv: _Move | None = None
        self._t_last_sample: float | None = None
        self._dt_sample: float | None = None
        self.done = False
        self.result: CalibrationResult | None = None

    @property
    def n_segments(self) -> int:
        return len(self.s.poses_rad) + 2

    @property
    def goal(self) -> dict[str, float] | None:
        """Joint goals [rad] (pan unwrapped, as the encoders after unwrapping) of the current segment."""
        if self.done or self.start is None:
            return None
        i = self.segment
        if 1 <= i <= len(self.s.poses_rad):
            dp, tilt = self.s.poses_rad[i - 1]
            return {"pan": self.start["pan"] + dp, "tilt": tilt}
        return dict(self.start)

    @property
    def moving(self) -> bool:
        return not self.done and self.phase == "move"

    def update(self, t_s: float, t_imu_s: np.ndarray, gyro_rad_s: np.ndarray, accel_m_s2: np.ndarray,
               encoders: dict[str, float], at_rest: bool) -> None:
        """One tick: the chunk's samples (sensor frame), the encoders, and whether both chip models are at rest."""
        if self.done:
            return
        if self.t_start_s is None:
            self.t_start_s, self.start = float(t_s), dict(encoders)
            self.t_phase_s = float(t_s)
        s = self.s
        if self.phase in ("move", "settle") and self._mv is not None:
            self._accumulate_move(t_imu_s, gyro_rad_s, encoders)
        else:
            self._note_times(t_imu_s)
        if self.phase == "dwell":
            self._accumulate(t_imu_s, gyro_rad_s, accel_m_s2, encoders)
            last = self.segment == self.n_segments - 1
            end = self.t_phase_s + s.dwell_s   # the last window: until the budget ends, at least one dwell
            if last:
                end = max(end, self.t_start_s + self.budget_s)
            if t_s >= end - 1e-9:
                self.poses.append(self._cur)
                self._cur = None
                if last:
                    self._finish(t_s)
                    return
                self.segment += 1
                self.phase, self.t_phase_s = "move", float(t_s)
                self._mv = _Move((float(encoders["pan"]), float(encoders["tilt"])), np.zeros(3))
        if self.phase == "move" and at_rest and t_s > self.t_phase_s:
            self.phase, self.t_phase_s = "settle", float(t_s)
        if self.phase == "settle" and t_s >= self.t_phase_s + s.settle_s - 1e-9:
            self.phase, self.t_phase_s = "dwell", float(t_s)
            self._cur = _Pose(np.zeros(3), np.zeros(3))
            if self._mv is not None:
                self.moves.append(self._mv)
                self._mv = None

    def _note_times(self, t_imu: np.ndarray) -> None:
        t = np.asarray(t_imu, dtype=float)
        if t.size:
            if t.size > 1 and self._dt_sample is None:
                self._dt_sample = float(np.median(np.diff(t)))
            self._t_last_sample = float(t[-1])

    def _accumulate_move(self, t_imu: np.ndarray, g: np.ndarray, enc: dict[str, float]) -> None:
        """The chunk's rectangle sum of g dt (dt: the time since the previous sample, the first one of a window
        counted from the last sample before it) and the joints' rotation since the last tick's encoders."""
        mv = self._mv
        t = np.asarray(t_imu, dtype=float)
        g = np.asarray(g, dtype=float).reshape(-1, 3)
        if t.size:
            prev = self._t_last_sample if self._t_last_sample is not None else t[0] - (self._dt_sample or 0.0)
            dt = np.diff(np.concatenate(([prev], t)))
            self._note_times(t)
            nominal = self._dt_sample or float(np.median(dt))
            if not np.all(np.isfinite(g)) or np.any(dt > 1.5 * nominal) or np.any(dt <= 0.0):
                mv.valid = False            # a lost or rejected sample while moving: the integral is not known
            else:
                mv.gyro_dt_sum += (g * dt[:, None]).sum(axis=0)
                mv.dt_sum += float(dt.sum())
        p, t_ = float(enc["pan"]), float(enc["tilt"])
        if not (math.isfinite(p) and math.isfinite(t_)):
            mv.valid = False
            return
        mv.rotation += joint_rotation_increment(mv.enc[0], mv.enc[1], p, t_)
        mv.enc = (p, t_)

    def _accumulate(self, t_imu: np.ndarray, g: np.ndarray, a: np.ndarray, enc: dict[str, float]) -> None:
        cur = self._cur
        t = np.asarray(t_imu, dtype=float)
        g, a = np.asarray(g, dtype=float).reshape(-1, 3), np.asarray(a, dtype=float).reshape(-1, 3)
        ok = (t > self.t_phase_s) & np.all(np.isfinite(g), axis=1) & np.all(np.isfinite(a), axis=1)
        cur.accel_sum += a[ok].sum(axis=0)
        cur.gyro_sum += g[ok].sum(axis=0)
        cur.n += int(ok.sum())
        cur.pan_sum += enc["pan"]
        cur.tilt_sum += enc["tilt"]
        cur.n_enc += 1

    # -------------------------------------------------------------- the fit
    def _finish(self, t_s: float) -> None:
        self.done = True
        used = [p for p in self.poses if p.n > 0 and p.n_enc > 0]
        reason = None
        if len(used) < 5:
            self.result = CalibrationResult(applied=False, reason=f"{len(used)} poses with samples (need >= 5)",
                                            end_s=t_s, start_s=self.t_start_s, budget_s=self.budget_s)
            return
        n = np.array([p.n for p in used], dtype=float)
        accel = np.array([p.accel_sum / p.n for p in used])
        gyro = np.array([p.gyro_sum / p.n for p in used])
        poses = np.array([(p.pan_sum / p.n_enc, p.tilt_sum / p.n_enc) for p in used])
        f = fit(poses, accel, weights=np.sqrt(n / n.mean()), free=DEFAULT_FREE)
        bias = (gyro * n[:, None]).sum(axis=0) / n.sum()
        scatter = float(np.abs(gyro - bias).max())
        if not f.full_rank:
            reason = f"the poses do not observe every free term (rank {f.rank} of {len(f.free)})"
        elif f.residual_rms_m_s2 > self.s.max_residual_mg * _MG:
            reason = f"residual {f.residual_rms_m_s2 / _MG:.2f} mg > {self.s.max_residual_mg} mg (did the base move?)"
        elif scatter > self.s.max_gyro_scatter_rad_s:
            reason = f"gyro scatter {scatter:.4f} rad/s > {self.s.max_gyro_scatter_rad_s} rad/s (did the base move?)"
        s_gyro = self.s.gyro_sensitivity
        gyro_fit, gyro_reason = self._fit_gyro(bias) if s_gyro else (None, None)
        # the camera's attitude at the last pose: the fitted chassis tilt, its heading such that the camera's
        # heading at the start pose is initial_yaw (eq. 4.29 starts at 0), then the joints (encoders)
        roll, pitch = f.base_tilt_rad
        R_ch0 = R_body_from_ned(roll, pitch, 0.0).T                                 # chassis -> NED, yaw 0
        R_cam0 = R_ch0 @ R_body_from_chassis(poses[0][0], poses[0][1]).T
        yaw0 = euler_from_R(R_cam0.T)[2]
        R_ch = R_body_from_ned(roll, pitch, self.initial_yaw_rad - yaw0).T
        R_end = R_ch @ R_body_from_chassis(poses[-1][0], poses[-1][1]).T
        self.result = CalibrationResult(applied=reason is None, reason=reason, fit=f, gyro_bias_sensor_rad_s=bias,
                                        gyro_scatter_rad_s=scatter, R_ned_body_end=R_end, end_s=t_s,
                                        start_s=self.t_start_s, budget_s=self.budget_s, samples=int(n.sum()),
                                        poses_rad=poses, gyro_fit=gyro_fit,
                                        gyro_applied=bool(s_gyro and reason is None and gyro_reason is None),
                                        gyro_reason=gyro_reason if s_gyro else "gyro_sensitivity = false")

    def _fit_gyro(self, bias: np.ndarray) -> tuple[GyroFit | None, str | None]:
        """The gyro's sensitivity matrix from the valid move windows (controllers/calibration/gyro.py), and why
        it is not applied (None: applied)."""
        used = [m for m in self.moves if m.valid]
        if len(used) < 3:
            return None, f"{len(used)} valid moves (need >= 3)"
        K = np.array([m.rotation for m in used])
        G = np.array([m.gyro_dt_sum - bias * m.dt_sum for m in used])
        f = fit_gyro(K, G)
        if not f.full_rank:
            return f, f"the moves excite {f.rank} of 3 gyro axes"
        if f.residual_rms_rad > self.s.max_gyro_residual_rad:
            return f, (f"gyro residual {f.residual_rms_rad / DEG:.3f} deg > {self.s.max_gyro_residual_rad / DEG:.3f}"
                       " deg (did the base move?)")
        e_max = float(np.abs(f.matrix - np.eye(3)).max())
        if e_max > MAX_FIT_ERROR:
            return f, f"a fitted gyro sensitivity term of {e_max:.3f} > {MAX_FIT_ERROR} (did the base move?)"
        try:
            f.correction(bias)
        except ValueError as e:   # validation.ParameterError: beyond MAX_SENSITIVITY_ERROR
            return f, str(e)
        return f, None


@dataclass(frozen=True)
class CalibrationResult:
    """What the sweep found. ``applied``: the correction is used (else ``reason``). R_ned_body_end: the camera's
    attitude (FRD -> NED) at the end of the sweep, from the fitted chassis tilt and the encoders."""

    applied: bool
    reason: str | None = None
    fit: AccelFit | None = None
    gyro_bias_sensor_rad_s: np.ndarray | None = None
    gyro_scatter_rad_s: float | None = None
    R_ned_body_end: np.ndarray | None = None
    start_s: float | None = None
    end_s: float | None = None
    budget_s: float | None = None
    samples: int = 0
    poses_rad: np.ndarray | None = None
    gyro_fit: GyroFit | None = None
    gyro_applied: bool = False
    gyro_reason: str | None = None

    def correction(self) -> AccelCorrection | None:
        return self.fit.correction() if (self.applied and self.fit is not None) else None

    def gyro_correction(self) -> GyroCorrection | None:
        """The gyro's sensitivity correction, if the sweep and its gyro fit were both accepted."""
        if not (self.applied and self.gyro_applied and self.gyro_fit is not None):
            return None
        return self.gyro_fit.correction(self.gyro_bias_sensor_rad_s)

    def gyro_bias_body_rad_s(self) -> np.ndarray:
        return body_from_sensor(self.gyro_bias_sensor_rad_s)

    def report(self) -> dict[str, Any]:
        """JSON-ready summary (degrees, mg and deg/s at this edge)."""
        out: dict[str, Any] = {"applied": self.applied, "reason": self.reason, "duration_s": self.budget_s,
                               "sweep_end_s": self.end_s, "samples": self.samples}
        f = self.fit
        if f is not None:
            E = f.theta[3:12].reshape(3, 3)
            out.update({
                "poses": int(f.poses_rad.shape[0]),
                "residual_mg": f.residual_rms_m_s2 / _MG,
                "accel_offset_mg": [float(v) / _MG for v in f.offset_m_s2],
                "accel_offset_sigma_mg": [float(v) / _MG for v in f.sigma[0:3]],
                "accel_scale_error": [float(E[0, 0]), None, float(E[2, 2])],
                "accel_cross_axis": [[None if (i, j) in ((0, 1), (1, 1), (2, 1)) or i == j else float(E[i, j])
                                      for j in range(3)] for i in range(3)],
                "base_tilt_deg": {"roll": f.base_tilt_rad[0] / DEG, "pitch": f.base_tilt_rad[1] / DEG},
                "rank": f.rank, "free_terms": len(f.free), "condition": f.condition,
                "unobservable": list(UNOBSERVABLE_ON_LEVEL_BASE),
            })
        if self.gyro_bias_sensor_rad_s is not None:
            out["gyro_bias_dps"] = [float(v) / DEG for v in self.gyro_bias_sensor_rad_s]
            out["gyro_scatter_dps"] = float(self.gyro_scatter_rad_s) / DEG
        g = self.gyro_fit
        reason = self.gyro_reason
        if reason is None and not self.applied:
            reason = f"the sweep was refused ({self.reason})"
        out["gyro_sensitivity"] = {"applied": bool(self.applied and self.gyro_applied), "reason": reason}
        if g is not None:
            E = g.matrix - np.eye(3)
            out["gyro_sensitivity"].update({
                "moves": g.moves, "rank": g.rank, "residual_deg": g.residual_rms_rad / DEG,
                "scale_error": [float(E[i, i]) for i in range(3)],
                "cross_axis": [[None if i == j else float(E[i, j]) for j in range(3)] for i in range(3)]})
        return out


"""``--controller oracle``: what the drive and the controller placement allow, with perfect knowledge.

The only controller allowed to read truth. It knows the base's trajectory ahead (the scenario's own generator), the
desired attitude, the true joint angles, and the TMC4361A ramp exactly (its state, its pending commands, its
planner, controllers/models/tmc4361a.py). At every MCPU tick t_i it picks each axis' velocity target (VMAX) so that the ramp,
planned exactly from the state it will have when this command arrives (t_i + L, after the I2C latency L), lands on
the joint angle the desired optical axis needs when the *next* command arrives (t_i + T + L): a model inversion of
the S-ramp over one command interval, solved by bracketing (scipy.optimize.brentq) on the target velocity.

Joint angles from the desired optical axis in the true chassis frame (camera = chassis · Rz(pan) · Ry(tilt), the
gimbal of models/q6155e/gimbal.xml), with the same pointing strategy as ``predictive`` so that the two differ only
in what they know: the pan goal of controllers/pointing/pan_goal.py (pan* = atan2(d_y, d_x); near the pan axis a
trajectory within 0.75 of the pan AMAX; in the keyhole pan holds), then the tilt for the pan the chip will be at
(controllers/pointing/axis.py tilt_for_pan), 0.5 deg inside the stops (eq. 3.2; clamping exactly at the +20 deg
stop loses steps, README). The belt's deflection and any slip are taken out with the current difference between
the true joint angle and the ramp's position. Without that strategy (pan* and tilt* as such) the oracle kept
2.5 dB on boat-nadir and 17.9 dB on boat-look-down (seeds 0-4, 60 s): near the pan axis pan* asks for more than
the chip can do, and an unreachable goal makes the inversion overshoot.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.core.interface import Command
from controllers.core.units import DEG
from controllers.registry import ControllerContext, UnknownControllerError, register
from controllers.models.ramp_inversion import RampModel, invert_interval, max_rate_step
from controllers.pointing.axis import tilt_for_pan
from controllers.pointing.pan_goal import PanGoal, PanGoalSettings
from twin.plant import frames

#: a target whose best landing misses by more than this is flagged unreachable [rad] (assumption: 0.05 deg).
UNREACHABLE_RAD = 0.05 * DEG
#: margin inside the tilt stops for the oracle's targets [rad] (assumption: 0.5 deg as predictive's: clamping exactly at
#: the +20 deg stop loses steps, README).
TILT_MARGIN_RAD = 0.5 * DEG


@dataclass(frozen=True)
class OracleTruth:
    """What the oracle may read: the twin itself, the base trajectory, the desired attitude in NED (the same
    function the LOS truth uses)."""

    twin: object
    base_trajectory: object
    desired_fn: object


class PreviewOracle:
    """The preview oracle described in the module docstring (velocity mode, at the MCPU period)."""

    name = "oracle"
    mcu = None
    signals = ("pan_ref_rad", "tilt_ref_rad", "pan_target_rad", "tilt_target_rad", "pan_unreachable",
               "tilt_unreachable", "in_keyhole")

    def __init__(self, truth: OracleTruth, period_s: float):
        self.truth, self.period_s = truth, float(period_s)
        tw = truth.twin
        self._tilt_lim = (tw.config.model.gimbal.tilt_min_rad + TILT_MARGIN_RAD,
                          tw.config.model.gimbal.tilt_max_rad - TILT_MARGIN_RAD)
        self._angle0 = {"pan": tw.config.initial_pan_rad, "tilt": tw.config.initial_tilt_rad}
        T = tw.n_tick * tw.h
        self._dv_max = {a: max_rate_step(tw.drives[a].ramp.limits, 0.5 * T) for a in ("pan", "tilt")}
        lim = tw.drives["pan"].ramp.limits
        self._pan_goal = PanGoal(PanGoalSettings(), T, min(lim.amax_rad_s2, lim.dmax_rad_s2), lim.vmax_rad_s)

    def reset(self, seed: int | None = None) -> None:
        self._pan_goal.reset()

    def _axis_chassis(self, t_s: float) -> np.ndarray:
        """The desired optical axis in the true chassis frame at t_s."""
        tr = self.truth
        m = tr.base_trajectory.sample(np.array([t_s]))
        R_c = frames.R_ned_from_frd_from_euler(np.asarray(m.euler_rad).reshape(1, 3))[0]
        R_d = frames.R_ned_from_frd_from_euler(np.asarray(tr.desired_fn(t_s), dtype=float).reshape(1, 3))[0]
        return R_c.T @ R_d[:, 0]

    def step(self, imu, encoders, t_s: float) -> Command:
        tw = self.truth.twin
        h, n_tick, n_lat = tw.h, tw.n_tick, tw.schedule.n_latency
        s0 = tw.step_index
        q, qd = tw.d.qpos, tw.d.qvel
        joint = {"pan": float(q[tw.qadr["pan"]]), "tilt": float(q[tw.qadr["tilt"]])}
        t_b = (s0 + n_tick + n_lat) * h
        dt = 1e-3                                                 # required joint rates at t_b (central difference)
        d = {k: self._axis_chassis(t_b + k * dt) for k in (-1, 0, 1)}
        pan_rate_now = float(qd[tw.vadr["pan"]])
        pan_goal, pan_rate = self._pan_goal.step(d[-1], d[0], d[1], dt, joint["pan"] + pan_rate_now * (t_b - s0 * h),
                                                 pan_rate_now)
        lo, hi = self._tilt_lim
        tilt_star = math.atan2(-d[0][2], math.hypot(d[0][0], d[0][1]))
        diag = {"pan_ref_rad": pan_goal, "tilt_unreachable": float(not lo <= tilt_star <= hi), "pan_unreachable": 0.0,
                "in_keyhole": float(self._pan_goal.in_keyhole)}
        out, st, offset = {}, {}, {}
        for axis in ("pan", "tilt"):
            dr = tw.drives[axis]
            m = RampModel.from_generator(dr.ramp)
            for arrival, target in dr._pending:                  # commands already on their way
                if arrival > s0 + n_lat:
                    break
                m.advance_until((arrival - s0) * h)
                m.set_target(target)
            m.advance_until(n_lat * h)
            st[axis] = m
            offset[axis] = joint[axis] - (dr.ramp.x + self._angle0[axis])   # belt deflection + slip, as now
        # pan first, then tilt for the pan the chip will be at when the next command arrives (axis.tilt_for_pan)
        T = n_tick * h
        goals = {"pan": (pan_goal, pan_rate)}
        v, ok = invert_interval(st["pan"], pan_goal - self._angle0["pan"] - offset["pan"], pan_rate, T,
                                self._dv_max["pan"], UNREACHABLE_RAD)
        out["pan"] = v
        diag["pan_unreachable"] = 0.0 if ok else 1.0
        x_b, v_b = st["pan"].state_after(v, T)
        pan_b = x_b + self._angle0["pan"] + offset["pan"]
        tb = tilt_for_pan(d[0], pan_b, lo, hi)
        t_rate = (tilt_for_pan(d[1], pan_b + v_b * dt, lo, hi) - tilt_for_pan(d[-1], pan_b - v_b * dt, lo, hi)) / (2 * dt)
        goals["tilt"] = (tb, t_rate)
        diag["tilt_ref_rad"] = tb
        v, ok = invert_interval(st["tilt"], tb - self._angle0["tilt"] - offset["tilt"], t_rate, T,
                                self._dv_max["tilt"], UNREACHABLE_RAD)
        out["tilt"] = v
        if not ok:
            diag["tilt_unreachable"] = 1.0
        for axis in ("pan", "tilt"):
            diag[f"{axis}_target_rad"] = goals[axis][0] - self._angle0[axis] - offset[axis]
        return Command(out["pan"], out["tilt"], diag)


@register("oracle", "what the drive allows: knows the base motion ahead and inverts the TMC4361A ramp (reads truth; "
          "twin/oracle.py)")
def _make_oracle(ctx: ControllerContext, overrides: dict) -> PreviewOracle:
    if ctx.truth is None:
        raise UnknownControllerError("controller 'oracle' reads the twin's truth: it runs only inside ptz-twin run / "
                                     "twin.run.run")
    if ctx.reference_fn is not None:
        raise UnknownControllerError(f"controller 'oracle' stabilizes against base motion; scenario {ctx.scenario!r} "
                                     "is a joint experiment (use pid-joint)")
    if overrides:
        raise UnknownControllerError("controller 'oracle' has no parameters; got "
                                     + ", ".join("controller." + k for k in overrides))
    return PreviewOracle(ctx.truth, ctx.period_s)

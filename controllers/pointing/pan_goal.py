"""The pan goal of a controller that inverts the TMC4361A ramp (``predictive``, the ``oracle``), near the pan axis
included: the keyhole and the smoothing of pan* (controllers/stacks/predictive.py docstring; docs/limits.md).

Given the desired optical axis in the chassis frame at the time t_b the next command arrives (and a millisecond
either side), pan* = atan2(d_y, d_x) is the pan that points it exactly. Its sensitivity to the chassis' motion is
1 / sin(beta), beta the axis' angle from the pan axis; at beta = 0 it is undefined. Per tick:

1. **keyhole** (beta < ``keyhole_half_angle_rad``, left again beyond it + ``keyhole_hysteresis_rad``): pan holds
   where it was going to be when the axis entered;
2. **near the pan axis** (beta < ``filter_cone_rad``) the goal is a trajectory that tracks pan* with at most
   ``accel_fraction`` of the pan chip's min(AMAX, DMAX) and ``rate_limit_rad_s`` (a time-optimal braking law: it
   lags pan* by about a tick, and that smoothing is what keeps the inversion from overshooting a goal the chip
   cannot reach);
3. **elsewhere** the goal is pan* itself wherever the limits allow (else the trajectory's law as in 2).
The caller then chooses tilt for the pan the chip will be at (controllers/pointing/axis.py ``tilt_for_pan``), so
that a lagging or held pan costs at most beta: never more than a camera held at tilt -90 deg.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.core.units import DEG
from controllers.core.validation import bad


@dataclass(frozen=True)
class PanGoalSettings:
    """keyhole_half_angle_rad, keyhole_hysteresis_rad: assumption, 2 deg and 0.5 deg (as axis.py
    AxisPointingSettings). accel_fraction: 0.75 of the pan chip's min(AMAX, DMAX) (chosen on seeds 5-7, 30 s, from
    0.2/0.4/0.75 x 20 rad/s^2: boat-look-down LOS 0.95/0.85/0.86 deg, boat-nadir 2.15/1.24/1.15 deg; 0 = off, the
    goal is pan* everywhere). rate_limit_rad_s: 200 deg/s, 80 % of the MPU-6050's +-250 deg/s range (axis.py
    PAN_RATE_LIMIT_RAD_S; the chip's VMAX if lower). filter_cone_rad: assumption, 30 deg (pan*'s sensitivity <= 2
    outside it). Measured (predictive, 30 s): shakespear seeds 0/1 tele 5.17/5.23 px with the law everywhere,
    4.90/4.92 with pan* itself outside the cone; boat-look-down seed 1 (60 s) LOS 1.08 deg with the law, 3.6 deg
    with pan* itself."""

    keyhole_half_angle_rad: float = 2.0 * DEG
    keyhole_hysteresis_rad: float = 0.5 * DEG
    accel_fraction: float = 0.75
    rate_limit_rad_s: float = 200.0 * DEG
    filter_cone_rad: float = 30.0 * DEG

    def __post_init__(self) -> None:
        c = "PanGoalSettings"
        for name, lo, hi in (("keyhole_half_angle_rad", 0.0, math.pi / 4), ("keyhole_hysteresis_rad", 0.0, 0.2),
                             ("accel_fraction", 0.0, 1.0), ("filter_cone_rad", 0.0, math.pi / 2)):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
                raise bad(c, name, v, f"a number in [{lo:g}, {hi:g}]")
        v = self.rate_limit_rad_s
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise bad(c, "rate_limit_rad_s", v, "a finite number > 0 [rad/s]")


def _pan_star(d, pan_near: float) -> float:
    p = math.atan2(float(d[1]), float(d[0]))
    return p + 2 * math.pi * round((pan_near - p) / (2 * math.pi))


class PanGoal:
    """One :meth:`step` per MCPU tick (module doc). ``in_keyhole`` is exposed for the diagnostics."""

    def __init__(self, settings: PanGoalSettings, period_s: float, accel_limit_rad_s2: float, vmax_rad_s: float):
        if not isinstance(settings, PanGoalSettings):
            raise bad("PanGoal", "settings", settings, "a PanGoalSettings")
        self.settings, self.period_s = settings, float(period_s)
        self.accel_rad_s2 = settings.accel_fraction * float(accel_limit_rad_s2)
        self.vmax_rad_s = min(settings.rate_limit_rad_s, float(vmax_rad_s))
        self.reset()

    def reset(self) -> None:
        self.in_keyhole = False
        self._hold: float | None = None
        self._traj: tuple[float, float] | None = None

    def step(self, d_minus, d_b, d_plus, dt_s: float, pan_b_rad: float, pan_rate_rad_s: float,
             offset_rad: float = 0.0) -> tuple[float, float]:
        """(pan goal at t_b [rad], its rate [rad/s]).

        d_minus, d_b, d_plus: the desired axis in the chassis frame at t_b - dt_s, t_b, t_b + dt_s; pan_b_rad,
        pan_rate_rad_s: where the pan chip is expected at t_b and its rate (the start of the trajectory and the turn
        pan* is unwrapped next to); offset_rad: added to pan* (e.g. mid-ranging).
        """
        s = self.settings
        d_b = np.asarray(d_b, dtype=float)
        beta = math.atan2(math.hypot(d_b[0], d_b[1]), abs(d_b[2]))
        edge = s.keyhole_half_angle_rad + (s.keyhole_hysteresis_rad if self.in_keyhole else 0.0)
        self.in_keyhole = beta < edge
        if self.in_keyhole:
            if self._hold is None:
                self._hold = pan_b_rad
            self._traj = None
            return self._hold, 0.0
        self._hold = None
        p_m, p_b, p_p = (_pan_star(d, pan_b_rad) for d in (d_minus, d_b, d_plus))
        goal, rate = p_b + offset_rad, (p_p - p_m) / (2 * dt_s)
        if s.accel_fraction <= 0:
            return goal, rate
        return self._trajectory(goal, rate, pan_b_rad, pan_rate_rad_s, beta)

    def _trajectory(self, goal: float, goal_rate: float, x0: float, v0: float, beta: float) -> tuple[float, float]:
        dt, a, vmax = self.period_s, self.accel_rad_s2, self.vmax_rad_s
        if self._traj is None:
            self._traj = (x0, v0)
        x, v = self._traj
        if (beta > self.settings.filter_cone_rad and abs(goal_rate - v) <= a * dt
                and abs(goal - (x + 0.5 * (v + goal_rate) * dt)) <= a * dt * dt):
            self._traj = (goal, goal_rate)             # well-conditioned and trackable: pan* itself
            return goal, goal_rate
        e = goal - (x + v * dt)
        ae = abs(e)
        # the fastest closing speed from which the discrete trajectory (speed -a dt per tick) still stops within |e|
        v_brake = a * dt * (math.sqrt(0.25 + 2.0 * ae / (a * dt * dt)) - 0.5)
        v_new = min(max(goal_rate + math.copysign(min(ae / dt, v_brake), e), v - a * dt), v + a * dt)
        v_new = min(max(v_new, -vmax), vmax)
        self._traj = (x + 0.5 * (v + v_new) * dt, v_new)
        return self._traj

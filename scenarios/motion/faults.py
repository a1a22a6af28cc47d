"""Base-motion faults composed into a trajectory: a vertical slam and a fast heading change (twin/faults/).

Both are added to the inner trajectory's DOFs with exact derivatives, outside the physics kernel (the base servo
samples the trajectory at its nodes, twin/loop/parts.py):

* slam: down(t) += A exp(-tau^2 / (2 s^2)), tau = t - t_mid, s = duration / 12, A = peak s^2: the base drops by A
  into the water and is thrown back, its upward acceleration -down'' = peak (1 - tau^2/s^2) exp(-tau^2/(2 s^2))
  peaking at ``peak`` at t_mid (the lowest point; 0.45 peak downward at tau = +-sqrt(3) s), and position and
  velocity return to the inner motion's (a kick and a rebound; cut at +-6 s, where exp(-18) = 2e-8 of the peak);
* turn: yaw(t) += angle e(t) with e the minimum-jerk ramp 10 u^3 - 15 u^4 + 6 u^5, u = (t - start) / duration,
  whose rate peaks at 1.875 angle / duration (u = 1/2); the heading stays turned.
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from scenarios.motion.base import BaseMotion, BaseTrajectory, as_times
from scenarios.motion.fade import quintic_envelope


def slam_down_m(t_s: np.ndarray, start_s: float, duration_s: float, peak_m_s2: float):
    """(x, x', x'') of the slam's down displacement [m, m/s, m/s^2] (module doc)."""
    t = np.asarray(t_s, dtype=float)
    s = duration_s / 12.0
    tau = t - (start_s + 0.5 * duration_s)
    inside = np.abs(tau) <= 6.0 * s
    g = np.where(inside, np.exp(-0.5 * (tau / s) ** 2), 0.0)
    a = peak_m_s2 * s * s
    x = a * g
    xd = -a * tau / (s * s) * g
    xdd = a * (tau * tau / s ** 4 - 1.0 / (s * s)) * g
    return x, xd, xdd


def turn_yaw_rad(t_s: np.ndarray, start_s: float, duration_s: float, angle_rad: float):
    """(yaw, yaw', yaw'') added by the turn [rad, rad/s, rad/s^2]."""
    e, e1, e2 = quintic_envelope(t_s, start_s, duration_s)
    return angle_rad * e, angle_rad * e1, angle_rad * e2


class BaseWithFaults(BaseTrajectory):
    """``inner`` plus slams (start_s, duration_s, peak_m_s2) and turns (start_s, duration_s, angle_rad)."""

    def __init__(self, inner: BaseTrajectory, slams: Sequence[tuple[float, float, float]] = (),
                 turns: Sequence[tuple[float, float, float]] = ()):
        self.inner = inner
        self.slams, self.turns = tuple(slams), tuple(turns)
        self.name = inner.name

    @property
    def duration_s(self) -> float | None:
        return self.inner.duration_s

    @property
    def settle_s(self) -> float:
        return float(getattr(self.inner, "settle_s", 0.0))

    def mean_motion(self, t_s) -> BaseMotion:
        return self.inner.mean_motion(t_s)

    def describe(self) -> dict[str, Any]:
        return {**self.inner.describe(), "fault_slams": [list(s) for s in self.slams],
                "fault_turns": [list(s) for s in self.turns]}

    def sample(self, t_s) -> BaseMotion:
        t = as_times(t_s)
        m = self.inner.sample(t)
        pos, vel, acc = m.pos_ned_m.copy(), m.vel_ned_m_s.copy(), m.acc_ned_m_s2.copy()
        eul, rate, eacc = m.euler_rad.copy(), m.euler_rate_rad_s.copy(), m.euler_acc_rad_s2.copy()
        for start, dur, peak in self.slams:
            x, xd, xdd = slam_down_m(t, start, dur, peak)
            pos[:, 2] += x
            vel[:, 2] += xd
            acc[:, 2] += xdd
        for start, dur, angle in self.turns:
            y, yd, ydd = turn_yaw_rad(t, start, dur, angle)
            eul[:, 2] += y
            rate[:, 2] += yd
            eacc[:, 2] += ydd
        return BaseMotion(t, pos, vel, acc, eul, rate, eacc)

"""Start a base motion gently: at its mean pose for ``still_s``, then the motion about that pose faded in.

The thesis calibrates the yaw-gyro bias over a still period at start-up (sec. 4.5); a camera switched on at the
quay and then taken to sea is that case. The boat must neither freeze at the pose of a wave nor jump: each DOF
follows

    x(t) = xm(t) + e(t) (x_in(t) - xm(t)),

with xm the inner generator's :meth:`~scenarios.motion.base.BaseTrajectory.mean_motion` (the boat: level, mean
course, zero heave; a program that starts at rest: its start pose) and e a quintic (minimum-jerk) envelope from 0
(t <= still_s) to 1 (t >= still_s + fade_in_s) with e' = e'' = 0 at both ends, so position, velocity and
acceleration stay continuous (product rule below).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from scenarios.motion.base import BaseMotion, BaseTrajectory, as_times, check_range

_PAIRS = (("pos_ned_m", "vel_ned_m_s", "acc_ned_m_s2"), ("euler_rad", "euler_rate_rad_s", "euler_acc_rad_s2"))


def quintic_envelope(t_s: np.ndarray, start_s: float, length_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(e, e', e'') of the minimum-jerk ramp 10 s^3 - 15 s^4 + 6 s^5, s = (t - start) / length clipped to [0, 1]."""
    s = np.clip((np.asarray(t_s, dtype=float) - start_s) / length_s, 0.0, 1.0)
    inside = (s > 0) & (s < 1)
    e = 10 * s**3 - 15 * s**4 + 6 * s**5
    e1 = np.where(inside, (30 * s**2 - 60 * s**3 + 30 * s**4) / length_s, 0.0)
    e2 = np.where(inside, (60 * s - 180 * s**2 + 120 * s**3) / length_s**2, 0.0)
    return e, e1, e2


class FadeIn(BaseTrajectory):
    """``inner`` held at its mean motion for ``still_s``, then its motion about the mean faded in over ``fade_in_s``."""

    def __init__(self, inner: BaseTrajectory, still_s: float, fade_in_s: float):
        self.inner = inner
        self.still_s = check_range("FadeIn", "start_still_s", still_s, 0.0, 3600.0, unit="s")
        self.fade_s = check_range("FadeIn", "fade_in_s", fade_in_s, 0.0, 3600.0, lo_open=True, unit="s")
        self.name = inner.name

    @property
    def settle_s(self) -> float:
        return self.still_s + self.fade_s

    @property
    def duration_s(self) -> float | None:
        return self.inner.duration_s

    def describe(self) -> dict[str, Any]:
        return {**self.inner.describe(), "start_still_s": self.still_s, "fade_in_s": self.fade_s}

    def mean_motion(self, t_s) -> BaseMotion:
        return self.inner.mean_motion(t_s)

    def sample(self, t_s) -> BaseMotion:
        t = as_times(t_s)
        m = self.inner.sample(t)
        if t.size and t.min() >= self.settle_s:
            return m                                   # fully faded in: the inner motion itself
        mm = self.inner.mean_motion(t)
        e, e1, e2 = (a[:, None] for a in quintic_envelope(t, self.still_s, self.fade_s))
        done = (t >= self.settle_s)[:, None]           # row by row: a time's motion never depends on the other
        out = {}                                       # times of the call (the loop samples a block of ticks)
        for x, v, a in _PAIRS:
            dx, dv, da = (getattr(m, f) - getattr(mm, f) for f in (x, v, a))
            out[x] = np.where(done, getattr(m, x), getattr(mm, x) + e * dx)
            out[v] = np.where(done, getattr(m, v), getattr(mm, v) + e1 * dx + e * dv)
            out[a] = np.where(done, getattr(m, a), getattr(mm, a) + e2 * dx + 2 * e1 * dv + e * da)
        return BaseMotion(t, **out)

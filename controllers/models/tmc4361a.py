"""TMC4361A S-curve ramp generator, velocity mode and positioning mode (thesis ch. 7 and appendix A).

Positioning mode (:func:`plan_position_ramp`, :class:`PositionRampGenerator`): the 7-phase profile of eqs 7.2-7.8
built from two velocity-mode ramps joined at the peak velocity (a = 0 there, eq. 7.7), a cruise only at VMAX; with
equal bows and AMAX = DMAX it is ruckig's time-optimal position profile except after an unavoidable overshoot
(stop first, then return: the chip's algorithm is not public, see the function's docstring).

The chip drives |v| toward the target VMAX with piecewise-constant jerk: 3 phases ``[+-J1, 0, -J3] * d_v``
(eqs 7.9-7.11, A.6-A.8), Case 1 without (A.12-A.15) and Case 2 with acceleration saturation (A.16-A.18).
Limit sets (TMC4361A semantics, docs/sources.md sec. 3): a ramp that raises |v| uses (AMAX, BOW1, BOW2), one that
lowers |v| toward a same-sign target uses (DMAX, BOW3, BOW4). A u-turn with BOW2 != BOW4 (J3 != J7) first stops
with a = 0 at v = 0 (eq. 7.13), then accelerates to the real target (eq. 7.14); otherwise it is one ramp (Fig. 7.6).

Deliberate reading of A.3/A.5/A.7 when J1 != J3: a phase that moves a *toward zero* (a0 pointing away from the
target, or |a0| beyond its limit) uses the falling bow J3 of the ramp's set (BOW2/BOW4 are "a returns to 0" on the
chip), and the velocity reached by zeroing a (A.3's v_const) uses J3 too. With J1 there, targets between v0 + a0|a0|/2J1 and
v0 + a0|a0|/2J3 give negative phase durations. When J1 = J3 this is exactly A.1-A.18 and ruckig's time-optimal
velocity profile (incl. its brake pre-phase); tests/test_ramp.py checks both.
"""
from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np
from scipy.optimize import brentq

from controllers.core.compiled import compiled_or_none
from controllers.core.validation import positive


def _real(name: str, value: object) -> float:
    """Return ``value`` as a float, or raise ValueError naming the argument (NaN/inf/non-numbers)."""
    if type(value) is float and math.isfinite(value):     # the common case, without the conversions
        return value
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} is not allowed; expected a finite number") from None
    if not math.isfinite(x) or isinstance(value, bool):
        raise ValueError(f"{name} = {value!r} is not allowed; expected a finite number")
    return x


def _positive_dt(name: str, value: object) -> float:
    x = _real(name, value)
    if x <= 0.0:
        raise ValueError(f"{name} = {value!r} is not allowed; expected a finite number > 0")
    return x


@dataclass(frozen=True)
class RampLimits:
    """TMC4361A S-ramp registers in SI units of the driven quantity (rotor or axis radians).

    vmax_rad_s : VMAX clamp of the target velocity. amax_rad_s2 / dmax_rad_s2 : AMAX / DMAX, the |a| limit
    while |v| rises / falls (eqs 7.8, 7.11, 7.13-7.14). bow1..4_rad_s3 : BOW1 = J1 (|a| rising from 0 in an
    acceleration), BOW2 = J3 (a back to 0 as v reaches the target), BOW3 = J5 / BOW4 = J7 (the same in a
    deceleration) (eqs 7.10, 7.13, 7.14; docs/sources.md sec. 3). Values come from the caller (twin.plant.params).
    """

    vmax_rad_s: float
    amax_rad_s2: float
    dmax_rad_s2: float
    bow1_rad_s3: float
    bow2_rad_s3: float
    bow3_rad_s3: float
    bow4_rad_s3: float

    def __post_init__(self) -> None:
        for f in fields(self):
            positive(type(self).__name__, f.name, getattr(self, f.name))
            object.__setattr__(self, f.name, float(getattr(self, f.name)))

    @classmethod
    def symmetric(cls, vmax: float, amax: float, jerk: float) -> "RampLimits":
        """AMAX = DMAX = ``amax`` and all four bows = ``jerk`` (the ruckig-comparable case)."""
        return cls(vmax, amax, amax, jerk, jerk, jerk, jerk)

    @property
    def is_symmetric(self) -> bool:
        return (self.amax_rad_s2 == self.dmax_rad_s2
                and self.bow1_rad_s3 == self.bow2_rad_s3 == self.bow3_rad_s3 == self.bow4_rad_s3)


class RampPhase(NamedTuple):
    """One constant-jerk phase: duration [s] and jerk [rad/s^3] (eq. 7.3/7.10)."""

    duration_s: float
    jerk_rad_s3: float


class RampProfile:
    """Piecewise-constant-jerk velocity ramp from (v0, a0) to (v_target, 0); x is relative to the start.

    Built by :func:`plan_velocity_ramp`. ``mode`` says which limit set(s) were used: "symmetric", "accelerate",
    "decelerate", "u-turn direct" or "u-turn split".
    """

    __slots__ = ("v0", "a0", "v_target", "phases", "mode", "duration_s", "_start_list", "_seg", "_starts_arr",
                 "_coef_arr")

    def __init__(self, v0: float, a0: float, v_target: float, phases: tuple[RampPhase, ...], mode: str,
                 x_end: float | None = None) -> None:
        self.v0, self.a0, self.v_target, self.phases, self.mode = v0, a0, v_target, phases, mode
        # Start state of every phase by exact integration (eqs 7.4-7.6); a last segment holds v_target, a = 0.
        t = x = 0.0
        v, a = v0, a0
        starts, seg = [], []
        for dur, j in phases:
            starts.append(t)
            seg.append((x, v, a, j))
            x += dur * (v + dur * (0.5 * a + dur * j / 6.0))  # eq. 7.6
            v += dur * (a + 0.5 * j * dur)                       # eq. 7.5
            a += j * dur                                         # eq. 7.4
            t += dur
        starts.append(t)
        seg.append((x if x_end is None else x_end, v_target, 0.0, 0.0))  # snap the ~1e-16 integration residue:
        # hold the target velocity (and, for a positioning ramp, the target position ``x_end``) exactly
        self.duration_s = t
        # Horner coefficients: x = c0 + tau(c1 + tau(c2 + tau c3)), v = c1 + tau(c4 + tau c5), a = c4 + tau c6.
        # The scalar and the vectorized evaluators use them in the same order, so they agree bit for bit.
        self._seg = [(x0, v0_, 0.5 * a0_, j / 6.0, a0_, 0.5 * j, j) for x0, v0_, a0_, j in seg]
        self._start_list = starts
        self._starts_arr = self._coef_arr = None    # the arrays for the vectorized evaluators, made when first used

    @property
    def _starts(self) -> np.ndarray:
        if self._starts_arr is None:
            self._starts_arr = np.array(self._start_list)
        return self._starts_arr

    @property
    def _coef(self) -> np.ndarray:
        if self._coef_arr is None:
            self._coef_arr = np.array(self._seg)
        return self._coef_arr

    def _finite(self) -> bool:
        """Every segment's start state and jerk finite (then so is every Horner coefficient: halves and sixths of
        finite numbers), and the duration."""
        isf = math.isfinite
        if not isf(self.duration_s):
            return False
        for x0, v, _, _, a, _, j in self._seg:
            if not (isf(x0) and isf(v) and isf(a) and isf(j)):
                return False
        return True

    def __repr__(self) -> str:
        return (f"RampProfile(v0={self.v0!r}, a0={self.a0!r}, v_target={self.v_target!r}, mode={self.mode!r}, "
                f"duration_s={self.duration_s!r}, phases={list(self.phases)!r})")

    def sample(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, v, a) at times ``t`` >= 0 [s] from the start; past the end v = v_target, a = 0."""
        t = np.asarray(t, dtype=float)
        if not np.all(np.isfinite(t)) or np.any(t < 0.0):
            raise ValueError(f"t = {t!r} is not allowed; expected finite times >= 0 s")
        return self._eval(t)

    def _eval(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        i = np.searchsorted(self._starts, t, side="right") - 1
        tau = t - self._starts[i]
        c = self._coef[i].T
        x = c[0] + tau * (c[1] + tau * (c[2] + tau * c[3]))
        v = c[1] + tau * (c[4] + tau * c[5])
        a = c[4] + tau * c[6]
        return x, v, a

    def _eval_scalar(self, t: float) -> tuple[float, float, float]:
        i = bisect_right(self._start_list, t) - 1
        tau = t - self._start_list[i]
        c0, c1, c2, c3, c4, c5, c6 = self._seg[i]
        return c0 + tau * (c1 + tau * (c2 + tau * c3)), c1 + tau * (c4 + tau * c5), c4 + tau * c6


_SNAP_REL = 1e-12  # relative velocity tolerance treated as "target reached" (float round-off of a replanned state)


def _ramp(v0: float, a0: float, vt: float, a_lim: float, j_rise: float, j_fall: float,
          out: list[tuple[float, float]]) -> None:
    """Append the time-optimal phases from (v0, a0) to (vt, 0) for one limit set (appendix A)."""
    v_const = v0 + a0 * abs(a0) / (2.0 * j_fall)  # A.2-A.3: velocity reached by zeroing a now
    if abs(vt - v_const) <= _SNAP_REL * (abs(v0) + abs(vt) + 0.5 * a0 * a0 / j_fall):
        # On v_const up to round-off: one falling phase. (The exact answer adds a sqrt(J * 1e-12 v) bump lasting
        # ~1e-7 s; skipping it keeps replans from a state on the stop curve independent of round-off.)
        if a0 != 0.0:
            out.append((abs(a0) / j_fall, -math.copysign(j_fall, a0)))
        return
    d = 1.0 if vt > v_const else -1.0            # A.1
    w0, b0, wt = d * v0, d * a0, d * vt          # mirrored: the final approach accelerates upward
    if b0 < 0.0:                                 # a points away from the target: |a| falls to 0 first (A.5)
        out.append((-b0 / j_fall, d * j_fall))
        w0 -= 0.5 * b0 * b0 / j_fall
        b0 = 0.0
    elif b0 > a_lim:                             # beyond its limit: pull a down to it ("double deceleration", A.5)
        out.append(((b0 - a_lim) / j_fall, -d * j_fall))
        w0 += 0.5 * (b0 * b0 - a_lim * a_lim) / j_fall
        b0 = a_lim
    dv = max(wt - w0, 0.0)
    ap2 = (2.0 * j_rise * j_fall * dv + j_fall * b0 * b0) / (j_rise + j_fall)  # A.14 with d_a = 1
    if ap2 <= a_lim * a_lim:                     # Case 1, A.12 (A.15 false)
        ap = math.sqrt(ap2)
        t1, t2, t3 = (ap - b0) / j_rise, 0.0, ap / j_fall
    else:                                        # Case 2, A.16 and A.18
        t1, t3 = (a_lim - b0) / j_rise, a_lim / j_fall
        t2 = (dv - 0.5 * (a_lim * a_lim - b0 * b0) / j_rise - 0.5 * a_lim * a_lim / j_fall) / a_lim
    out.append((max(t1, 0.0), d * j_rise))
    out.append((max(t2, 0.0), 0.0))
    out.append((t3, -d * j_fall))


def plan_velocity_ramp(v0: float, a0: float, v_target: float, limits: RampLimits) -> RampProfile:
    """Plan the TMC4361A S-ramp from velocity ``v0`` [rad/s] and acceleration ``a0`` [rad/s^2] to ``v_target``.

    ``v_target`` is clamped to +-vmax. |a0| beyond the limit is pulled back first (A.5); a0 pointing toward the
    target by more than it can absorb overshoots (e.g. 0.5, 1.9 -> 0.6 with amax 2, jerk 10 peaks at 0.6805).
    Returns a :class:`RampProfile` (phases, duration_s, sample(t)).
    """
    if not isinstance(limits, RampLimits):
        raise ValueError(f"limits = {limits!r} is not allowed; expected a RampLimits")
    v0, a0 = _real("v0", v0), _real("a0", a0)
    vt = min(max(_real("v_target", v_target), -limits.vmax_rad_s), limits.vmax_rad_s)
    L = limits
    acc = (L.amax_rad_s2, L.bow1_rad_s3, L.bow2_rad_s3)
    dec = (L.dmax_rad_s2, L.bow3_rad_s3, L.bow4_rad_s3)
    raw: list[tuple[float, float]] = []
    if L.is_symmetric:
        mode = "symmetric"
        _ramp(v0, a0, vt, *acc, raw)
    elif v0 * vt < 0.0:
        if L.bow2_rad_s3 == L.bow4_rad_s3:
            # J3 = J7: a passes v = 0 without stopping (Fig. 7.6). Starts as a deceleration (rise BOW3), ends with
            # the common falling bow. Assumption: |a| <= min(AMAX, DMAX) since the plateau spans both regimes.
            mode = "u-turn direct"
            _ramp(v0, a0, vt, min(L.amax_rad_s2, L.dmax_rad_s2), L.bow3_rad_s3, L.bow2_rad_s3, raw)
        elif ((v0 + a0 * abs(a0) / (2.0 * L.bow4_rad_s3)) * math.copysign(1.0, vt)
              > _SNAP_REL * (abs(v0) + 0.5 * a0 * a0 / L.bow4_rad_s3)):
            mode = "accelerate"  # a0 already carries v past 0: a stop at v = 0 with a = 0 is impossible
            _ramp(v0, a0, vt, *acc, raw)
        else:
            mode = "u-turn split"
            _ramp(v0, a0, 0.0, *dec, raw)   # eq. 7.13: to v = 0 with a = 0 using DMAX, BOW3, BOW4
            _ramp(0.0, 0.0, vt, *acc, raw)  # eq. 7.14: then to the real target with AMAX, BOW1, BOW2
    else:
        speeds_up = abs(vt) > abs(v0) or (abs(vt) == abs(v0) and a0 * v0 < 0.0)
        mode = "accelerate" if speeds_up else "decelerate"
        _ramp(v0, a0, vt, *(acc if speeds_up else dec), raw)
    phases: list[RampPhase] = []
    for dur, j in raw:  # drop empty phases, merge equal-jerk neighbours (e.g. brake + phase 1 of ruckig)
        if dur <= 0.0:
            continue
        if phases and phases[-1].jerk_rad_s3 == j:
            phases[-1] = RampPhase(phases[-1].duration_s + dur, j)
        else:
            phases.append(RampPhase(dur, j))
    prof = RampProfile(v0, a0, vt, tuple(phases), mode)
    if not prof._finite():                       # float overflow, never NaN out
        raise ValueError(f"v0 = {v0!r}, a0 = {a0!r} are not allowed with {limits!r}; expected magnitudes whose "
                         "ramp stays finite in float64")
    return prof


# ---------------------------------------------------------------- positioning mode (RAMPMODE bit 2 = 1)

def _end_x(prof: RampProfile) -> float:
    """Distance a profile covers until its end (the hold segment's start, exact integration of eqs 7.4-7.6)."""
    return prof._seg[-1][0]


def _merge(raw: list[tuple[float, float]]) -> tuple[RampPhase, ...]:
    phases: list[RampPhase] = []
    for dur, j in raw:
        if dur <= 0.0:
            continue
        if phases and phases[-1].jerk_rad_s3 == j:
            phases[-1] = RampPhase(phases[-1].duration_s + dur, j)
        else:
            phases.append(RampPhase(dur, j))
    return tuple(phases)


def _to_peak_and_stop(v0: float, a0: float, vp: float, limits: RampLimits) -> tuple[RampProfile, RampProfile]:
    """Phases 1-3 (v0, a0) -> (vp, 0) and phases 5-7 (vp, 0) -> (0, 0) of eq. 7.3, each a velocity-mode ramp."""
    return plan_velocity_ramp(v0, a0, vp, limits), plan_velocity_ramp(vp, 0.0, 0.0, limits)


def _plan_forward(v0: float, a0: float, dist: float, s: float, limits: RampLimits,
                  raw: list[tuple[float, float]]) -> None:
    """Append phases 1-7 that cover ``dist`` from (v0, a0) and end at rest; ``s`` = +-1, the sign of dist - s_stop.

    The caller guarantees that the direct stop covers at most ``dist`` along the travel direction and that the state
    does not move away from the target; the peak velocity vp in [0, VMAX] toward the target solves
    x_acc(vp) + x_dec(vp) = dist (eqs 7.6-7.7, a3 = a7 = v7 = 0), cruise (phase 4, a4 = 0, v4 = VMAX, eq. 7.8) only
    when VMAX is reached.
    """
    vmax = limits.vmax_rad_s

    def gap(w: float) -> float:  # covered minus wanted along s; gap(0) = s (s_stop - dist) < 0, increasing in w
        acc, dec = _to_peak_and_stop(v0, a0, s * w, limits)
        return s * (_end_x(acc) + _end_x(dec) - dist)

    g_hi = gap(vmax)
    if g_hi <= 0.0:
        w, cruise = vmax, -g_hi / vmax                       # phase 4 at v4 = VMAX (eq. 7.8)
    else:
        # The peak vp is where a crosses 0 (a3 = 0): at or beyond the velocity reached by zeroing a0 now (A.3). A vp
        # short of it would force a = 0 mid-deceleration, a slower profile covering the same distance: gap has a
        # second root there, so bracket from v_const (where gap is the direct stop's, < 0) when that holds.
        j_fall = limits.bow2_rad_s3 if s * a0 > 0.0 else limits.bow4_rad_s3   # the set a ramp to v_const uses
        w_const = min(max(s * (v0 + a0 * abs(a0) / (2.0 * j_fall)), 0.0), vmax)
        if w_const > 0.0 and s * a0 < 0.0 and gap(w_const) >= 0.0:
            # Braking (a0 against the motion) toward a target between the direct stop and "zero a, then stop":
            # no velocity peak, so no a3 = 0. Time-optimal (ruckig's profile): |a| eases with the falling bow to
            # a1 (between a0 and 0), then the velocity-mode stop from there; a1 solves the distance.
            def gap_a(u: float) -> float:
                a1 = a0 * (1.0 - u)
                t1 = (a1 - a0) / (s * j_fall)
                x1 = t1 * (v0 + t1 * (0.5 * a0 + t1 * s * j_fall / 6.0))          # eq. 7.6
                stop = plan_velocity_ramp(v0 + t1 * (a0 + 0.5 * s * j_fall * t1), a1, 0.0, limits)  # eq. 7.5
                return s * (x1 + _end_x(stop) - dist)

            u = float(brentq(gap_a, 0.0, 1.0, xtol=1e-16, rtol=4.0 * np.finfo(float).eps, maxiter=200))
            a1 = a0 * (1.0 - u)
            t1 = (a1 - a0) / (s * j_fall)
            raw.append((t1, s * j_fall))
            raw.extend(plan_velocity_ramp(v0 + t1 * (a0 + 0.5 * s * j_fall * t1), a1, 0.0, limits).phases)
            return
        lo = w_const if w_const > 0.0 and gap(w_const) < 0.0 else 0.0
        w = float(brentq(gap, lo, vmax, xtol=1e-15 * vmax, rtol=4.0 * np.finfo(float).eps, maxiter=200))
        cruise = 0.0
    acc, dec = _to_peak_and_stop(v0, a0, s * w, limits)
    raw.extend(acc.phases)
    raw.append((cruise, 0.0))
    raw.extend(dec.phases)


def plan_position_ramp(x0: float, v0: float, a0: float, x_target: float, limits: RampLimits) -> RampProfile:
    """Plan the TMC4361A positioning-mode S-ramp from (x0, v0, a0) to rest at ``x_target`` [rad].

    The 7-phase profile of eqs 7.2-7.8: jerk [+-J1, 0, -J3, 0, -J5, 0, J7], a3 = a4 = a7 = 0, v7 = 0 (eq. 7.7),
    plateaus at +-AMAX (phase 2), -+DMAX (phase 6) and +-VMAX (phase 4, eq. 7.8). Phases 1-3 are the velocity-mode ramp
    (v0, a0) -> (vp, 0) with its limit set (accelerate: AMAX, BOW1, BOW2; decelerate: DMAX, BOW3, BOW4), phases 5-7
    the velocity-mode stop (vp, 0) -> (0, 0) with DMAX, BOW3, BOW4 (:func:`plan_velocity_ramp`); the peak velocity
    vp (|vp| <= VMAX) is the root of the covered distance (scipy brentq), the cruise exists only at |vp| = VMAX.
    When the direct stop would pass the target (overshoot unavoidable) or the axis moves away from it, the ramp first
    stops (velocity ramp to 0, a = 0 at v = 0, like the split u-turn of eq. 7.13), then plans from rest.

    Datasheet rules followed (docs/sources.md sec. 3): RAMPMODE bit 2 selects positioning; the same VMAX, AMAX, DMAX,
    BOW1-4 apply; the ramp ends at XTARGET with v = 0 and a = 0; a new XTARGET may be written at any time.
    Assumptions (the chip's exact algorithm is not public): VSTART = VSTOP = 0 and VBREAK = 0; the chip's internal
    decision of when to start decelerating is modelled as the exact (time-optimal when all bows are equal and
    AMAX = DMAX) solution in real arithmetic; the stop-then-return for overshoot is not time-optimal (ruckig
    reverses without stopping). ``sample`` gives x relative to x0; past the end x = x_target - x0 exactly, v = a = 0.
    """
    if not isinstance(limits, RampLimits):
        raise ValueError(f"limits = {limits!r} is not allowed; expected a RampLimits")
    x0, v0, a0 = _real("x0", x0), _real("v0", v0), _real("a0", a0)
    dist = _real("x_target", x_target) - x0
    if not math.isfinite(dist):
        raise ValueError(f"x_target = {x_target!r} is not allowed with x0 = {x0!r}; expected a finite distance")
    stop = plan_velocity_ramp(v0, a0, 0.0, limits)
    s_stop = _end_x(stop)
    rest = dist - s_stop
    raw: list[tuple[float, float]] = []
    tol = _SNAP_REL * (abs(dist) + abs(s_stop))
    if abs(rest) <= tol:                                     # the direct stop lands on the target
        mode = "stop"
        raw.extend(stop.phases)
    else:
        s = 1.0 if rest > 0.0 else -1.0                      # where the target lies from the stop point
        moving = v0 if v0 != 0.0 else a0
        if s * moving < 0.0:                                 # overshoot unavoidable / moving away: stop first
            mode = "stop, then position"
            raw.extend(stop.phases)
            _plan_forward(0.0, 0.0, rest, s, limits, raw)
        else:
            mode = "position"
            _plan_forward(v0, a0, dist, s, limits, raw)
    prof = RampProfile(v0, a0, 0.0, _merge(raw), mode, x_end=dist)
    if not prof._finite():
        raise ValueError(f"x0 = {x0!r}, v0 = {v0!r}, a0 = {a0!r}, x_target = {x_target!r} are not allowed with "
                         f"{limits!r}; expected magnitudes whose ramp stays finite in float64")
    return prof


def _eval_ahead_loop(starts, coef, tl, dt, x0, x, v, a):
    """RampProfile._eval at tl + dt, tl + 2 dt, ... (sequential sums, as np.add.accumulate), x shifted by x0, into
    x, v, a; returns the last time. Operation for operation the numpy path of :meth:`_RampFollower.sample_ahead`
    (searchsorted 'right' - 1, Horner in the same order), so compiled it gives the same bits
    (tests/unit/controllers/test_ramp_compiled.py)."""
    t = tl
    ns = starts.shape[0]
    for k in range(x.shape[0]):
        t = t + dt
        lo, hi = 0, ns                            # first index with starts[idx] > t, minus 1
        while lo < hi:
            mid = (lo + hi) // 2
            if starts[mid] <= t:
                lo = mid + 1
            else:
                hi = mid
        i = lo - 1
        tau = t - starts[i]
        c0, c1, c2, c3, c4, c5, c6 = coef[i, 0], coef[i, 1], coef[i, 2], coef[i, 3], coef[i, 4], coef[i, 5], coef[i, 6]
        x[k] = (c0 + tau * (c1 + tau * (c2 + tau * c3))) + x0
        v[k] = c1 + tau * (c4 + tau * c5)
        a[k] = c4 + tau * c6
    return t


_eval_ahead = compiled_or_none(_eval_ahead_loop)   # numba when installed (controllers/core/compiled.py)


class _RampFollower:
    """The state (x, v, a, t) following a planned profile exactly; the two generators below differ in what they plan."""

    __slots__ = ("_limits", "_profile", "_target", "_x0", "_t0", "_tl", "_x", "_v", "_a", "_buf")

    def _start(self, limits: RampLimits, x0: float, v0: float, a0: float) -> None:
        if not isinstance(limits, RampLimits):
            raise ValueError(f"limits = {limits!r} is not allowed; expected a RampLimits")
        self._limits = limits
        self._x, self._v, self._a = _real("x0", x0), _real("v0", v0), _real("a0", a0)
        self._t0 = self._tl = 0.0
        self._buf: dict[int, np.ndarray] = {}
        self._target = math.nan  # forces the first plan

    @property
    def limits(self) -> RampLimits:
        return self._limits

    @property
    def x(self) -> float:
        return self._x

    @property
    def v(self) -> float:
        return self._v

    @property
    def a(self) -> float:
        return self._a

    @property
    def t(self) -> float:
        return self._t0 + self._tl

    @property
    def profile(self) -> RampProfile:
        """The ramp being executed; its time 0 is the last replan."""
        return self._profile

    def _restart(self, target: float) -> None:
        self._t0 += self._tl
        self._tl = 0.0
        self._x0 = self._x
        self._target = target

    def advance(self, dt_s: float) -> tuple[float, float, float]:
        """Move the state ``dt_s`` > 0 along the profile (exact piecewise-cubic x). Returns (x, v, a)."""
        self._tl += _positive_dt("dt_s", dt_s)
        x, self._v, self._a = self._profile._eval_scalar(self._tl)
        self._x = self._x0 + x
        return self._x, self._v, self._a

    def sample_ahead(self, dt_s: float, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, v, a) arrays at t + dt .. t + n dt, and advance the state by n dt (one controller tick)."""
        dt = _positive_dt("dt_s", dt_s)
        k = self._buf.get(n) if type(n) is int else None
        if k is None:
            if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
                raise ValueError(f"n = {n!r} is not allowed; expected an integer >= 1")
            k = self._buf[int(n)] = np.empty(int(n) + 1)
        p = self._profile
        if _eval_ahead is not None:               # compiled: the same operations in the same order (below)
            x, v, a = np.empty(n), np.empty(n), np.empty(n)
            self._tl = _eval_ahead(p._starts, p._coef, self._tl, dt, self._x0, x, v, a)
        else:
            # t + dt + dt + ...: the same sequential sums as n calls of advance(dt), so both paths agree exactly
            k.fill(dt)
            k[0] = self._tl
            tt = np.add.accumulate(k)[1:]
            x, v, a = p._eval(tt)
            x += self._x0
            self._tl = float(tt[-1])
        self._x, self._v, self._a = float(x[-1]), float(v[-1]), float(a[-1])
        return x, v, a

class VelocityRampGenerator(_RampFollower):
    """Online TMC4361A emulator: VMAX may change at any time; the state follows the planned ramp exactly.

    ``x`` [rad], ``v`` [rad/s], ``a`` [rad/s^2], ``t`` [s] since construction. The initial target is ``v0``
    (clamped). ``set_target`` with an unchanged (clamped) target keeps the current profile.
    """

    __slots__ = ()

    def __init__(self, limits: RampLimits, x0: float = 0.0, v0: float = 0.0, a0: float = 0.0) -> None:
        self._start(limits, x0, v0, a0)
        self._replan(min(max(self._v, -limits.vmax_rad_s), limits.vmax_rad_s))

    @property
    def v_target(self) -> float:
        return self._target

    def _replan(self, vt: float) -> None:
        self._restart(vt)
        self._profile = plan_velocity_ramp(self._v, self._a, vt, self._limits)

    def set_target(self, v_target: float) -> RampProfile:
        """New VMAX [rad/s] (clamped to +-vmax); replans from the current (x, v, a). Returns the new profile."""
        vmax = self._limits.vmax_rad_s
        vt = min(max(_real("v_target", v_target), -vmax), vmax)
        if vt != self._target:
            self._replan(vt)
        return self._profile


class PositionRampGenerator(_RampFollower):
    """Online TMC4361A emulator in positioning mode: XTARGET may change at any time; replans from (x, v, a).

    Same interface as :class:`VelocityRampGenerator` (``x``, ``v``, ``a``, ``t``, ``advance``, ``sample_ahead``), with
    ``set_target_position`` [rad] instead of ``set_target``. The initial target is ``x_target`` (default ``x0``).
    At the end of a ramp ``x`` is x_target up to one rounding of x0 + (x_target - x0).
    """

    __slots__ = ()

    def __init__(self, limits: RampLimits, x0: float = 0.0, v0: float = 0.0, a0: float = 0.0,
                 x_target: float | None = None) -> None:
        self._start(limits, x0, v0, a0)
        self._replan(self._x if x_target is None else _real("x_target", x_target))

    @property
    def x_target(self) -> float:
        return self._target

    def _replan(self, xt: float) -> None:
        x, v, a = self._x, self._v, self._a
        self._profile = plan_position_ramp(x, v, a, xt, self._limits)  # raises before any state changes
        self._restart(xt)

    def set_target_position(self, x_target: float) -> RampProfile:
        """New XTARGET [rad]; replans from the current (x, v, a) if it changed. Returns the profile."""
        xt = _real("x_target", x_target)
        if xt != self._target:
            self._replan(xt)
        return self._profile

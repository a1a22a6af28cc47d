"""Hull and engine vibration at the mast top: the > 1 Hz content of the sea data that the boat model leaves out.

Thesis sec. 3.6: the sea data has "frequency components with higher frequencies but with smaller amplitude as
well, [...] easier to handle with the EIS"; scenarios/motion/boat.py stops at 1 Hz. This component adds them.

Spectrum (all of it a named **assumption**; the order of magnitude from ship-vibration guidance): the mast top's
translational *velocity*, on each of the three axes of the boat (forward, starboard, down) with independent phases:

* discrete lines (``lines_hz``, RMS ``line_velocity_rms_m_s``): default 10 Hz (propeller shaft rate, 600 rpm:
  imbalance, 1st order) and 30 Hz (blade rate of a 3-bladed propeller = 3 x shaft rate, the dominant excitation of
  ship vibration; also a 1800 rpm diesel's shaft rate), 2 and 4 mm/s RMS;
* a broadband hull component, a flat velocity spectrum from ``broadband_band_hz`` = 5-40 Hz with RMS
  ``broadband_velocity_rms_m_s`` = 3 mm/s (``broadband_components`` sinusoids, one per bin at a random frequency
  inside it, amplitude sqrt(2 S df), random phase: the spectrum's RMS exactly).

The total, sqrt(2^2 + 4^2 + 3^2) = 5.4 mm/s per axis, is the order of the habitability guidance for ships
(ISO 6954:2000 / ISO 20283-5:2016: overall frequency-weighted RMS velocity 1-80 Hz, limits of a few mm/s, 2-8 mm/s
between passenger cabins and work spaces) — a mast top is not a habitability area and masts may resonate, so this
is a moderate level, not a bound (docs/eis.md). The seed stream is ``stream(seed, "base/vibration")``.

Rotation (what the image sees): the mast is a cantilever of length ``mast_length_m`` bending in its first mode;
its tip turns by ``slope_factor`` x deflection / length, slope_factor = L phi'(L) / phi(L) = 1.3765 for the first
Euler-Bernoulli cantilever mode (beta L = 1.8751, derived). A forward tip deflection dx pitches the top nose-down
(pitch = -k dx), a starboard one rolls it right (roll = +k dy), k = slope_factor / mast_length_m; vertical motion
(hull girder) does not bend the mast. The base's reference point (the mast foot) moves by (1 - slope_factor) dx,
(1 - slope_factor) dy, dz, so that a camera at the mast top (lever arm = the mast) translates by exactly (dx, dy, dz).

Composition: added to the inner base motion (:class:`WithVibration`; a scenario's ``[base.vibration]`` table,
scenarios/loader.py), rotated from the boat's axes into NED by the inner motion's mean heading at t = 0, the angles
added to its roll and pitch (small angles: the boat's roll of ~10 deg changes the directions by < 2 %). Off unless
a scenario asks for it (``kind = "still"`` with ``[base.vibration]``: the vibration alone, :class:`StillVibration`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from scenarios.seeding import stream

from .base import BaseMotion, BaseTrajectory, SineKernel, StillBase, as_times, check_range, motion_from_dofs
from .params import params_from_dict, params_to_dict

#: L phi'(L) / phi(L) of the first Euler-Bernoulli cantilever mode (beta L = 1.8751): derived, module doc.
CANTILEVER_SLOPE_FACTOR = 1.3765
_AXES = ("forward", "starboard", "down")


@dataclass(frozen=True)
class VibrationParams:
    """Mast-top vibration (module doc; every value an assumption named there). Velocities RMS [m/s] per axis."""

    lines_hz: tuple[float, ...] = (10.0, 30.0)
    line_velocity_rms_m_s: tuple[float, ...] = (0.002, 0.004)
    broadband_band_hz: tuple[float, float] = (5.0, 40.0)
    broadband_velocity_rms_m_s: float = 0.003
    broadband_components: int = 70
    axis_gain: tuple[float, float, float] = (1.0, 1.0, 1.0)   # per-axis scale of the spectrum (forward, stbd, down)
    mast_length_m: float = 3.0              # assumption: the default boat's 3 m mast (its [mount] lever arm)
    slope_factor: float = CANTILEVER_SLOPE_FACTOR
    seed: int = 0

    def __post_init__(self) -> None:
        o = "VibrationParams"
        lines = tuple(float(check_range(o, "lines_hz[]", f, 1.0, 200.0, lo_open=True, unit="Hz"))
                      for f in self.lines_hz)
        amps = tuple(float(check_range(o, "line_velocity_rms_m_s[]", v, 0.0, 1.0, unit="m/s"))
                     for v in self.line_velocity_rms_m_s)
        if len(lines) != len(amps):
            raise ValueError(f"{o}.line_velocity_rms_m_s = {self.line_velocity_rms_m_s!r} is not allowed; expected "
                             f"one value per line of lines_hz ({len(lines)})")
        object.__setattr__(self, "lines_hz", lines)
        object.__setattr__(self, "line_velocity_rms_m_s", amps)
        band = tuple(self.broadband_band_hz)
        if len(band) != 2:
            raise ValueError(f"{o}.broadband_band_hz = {self.broadband_band_hz!r} is not allowed; expected [lo, hi]")
        lo = check_range(o, "broadband_band_hz[0]", band[0], 0.5, 200.0, unit="Hz")
        hi = check_range(o, "broadband_band_hz[1]", band[1], lo, 200.0, lo_open=True, unit="Hz (above the low edge)")
        object.__setattr__(self, "broadband_band_hz", (lo, hi))
        check_range(o, "broadband_velocity_rms_m_s", self.broadband_velocity_rms_m_s, 0.0, 1.0, unit="m/s")
        n = self.broadband_components
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= 5000:
            raise ValueError(f"{o}.broadband_components = {n!r} is not allowed; expected an integer 1..5000")
        g = tuple(float(check_range(o, "axis_gain[]", v, 0.0, 10.0)) for v in self.axis_gain)
        if len(g) != 3:
            raise ValueError(f"{o}.axis_gain = {self.axis_gain!r} is not allowed; expected 3 numbers")
        object.__setattr__(self, "axis_gain", g)
        check_range(o, "mast_length_m", self.mast_length_m, 0.1, 100.0, unit="m")
        check_range(o, "slope_factor", self.slope_factor, 0.0, 10.0)
        s = self.seed
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or not 0 <= s < 2**63:
            raise ValueError(f"{o}.seed = {s!r} is not allowed; expected an integer >= 0")


class Vibration:
    """The mast top's deflection (dx, dy, dz) in the boat's axes as sinusoids, and the base DOFs it implies."""

    def __init__(self, params: VibrationParams | None = None) -> None:
        self.params = p = params or VibrationParams()
        rng = stream(p.seed, "base/vibration")
        lo, hi = p.broadband_band_hz
        edges = np.linspace(lo, hi, p.broadband_components + 1)
        f_bb = edges[:-1] + np.diff(edges) * rng.random(p.broadband_components)
        s_v = p.broadband_velocity_rms_m_s ** 2 / (hi - lo)               # one-sided velocity PSD [(m/s)^2/Hz]
        v_amp = np.r_[np.sqrt(2.0) * np.asarray(p.line_velocity_rms_m_s), np.sqrt(2.0 * s_v * np.diff(edges))]
        self.freq_hz = np.r_[np.asarray(p.lines_hz), f_bb]
        self.velocity_amplitude_m_s = v_amp                                # per axis before axis_gain
        phase = 2.0 * math.pi * rng.random((self.freq_hz.size, 3))
        w = 2.0 * math.pi * self.freq_hz
        d_amp = v_amp[:, None] / w[:, None] * np.asarray(p.axis_gain)[None, :]   # deflection amplitude [m]
        # deflection d(t) = A sin(w t + phase) = A cos(phase) sin(wt) + A sin(phase) cos(wt)
        sin_c, cos_c = d_amp * np.cos(phase), d_amp * np.sin(phase)
        self._deflection = SineKernel(w, _pad6(sin_c), _pad6(cos_c))

    def deflection(self, t_s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(d, d', d''), each (N, 3): the mast top's deflection (forward, starboard, down) [m, m/s, m/s^2]."""
        x, xd, xdd = self._deflection.evaluate(as_times(t_s))
        return x[:, :3], xd[:, :3], xdd[:, :3]

    def base_dofs(self, t_s, heading_rad: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, x', x''), each (N, 6) in DOF order (north, east, down, roll, pitch, yaw): what to add to the base."""
        p = self.params
        k = p.slope_factor / p.mast_length_m
        c, s = math.cos(heading_rad), math.sin(heading_rad)
        out = []
        for d in self.deflection(t_s):
            fwd, stb = (1.0 - p.slope_factor) * d[:, 0], (1.0 - p.slope_factor) * d[:, 1]
            x = np.zeros((d.shape[0], 6))
            x[:, 0], x[:, 1], x[:, 2] = c * fwd - s * stb, s * fwd + c * stb, d[:, 2]
            x[:, 3], x[:, 4] = k * d[:, 1], -k * d[:, 0]
            out.append(x)
        return out[0], out[1], out[2]

    def describe(self) -> dict[str, Any]:
        p = self.params
        total = math.sqrt(sum(v * v for v in p.line_velocity_rms_m_s) + p.broadband_velocity_rms_m_s ** 2)
        rms_d = math.sqrt(0.5 * float(np.sum((self.velocity_amplitude_m_s / (2 * math.pi * self.freq_hz)) ** 2)))
        return {**params_to_dict(p), "velocity_rms_m_s": total, "deflection_rms_m": rms_d,
                "tilt_rms_rad": p.slope_factor / p.mast_length_m * rms_d}


def _pad6(a: np.ndarray) -> np.ndarray:
    out = np.zeros((a.shape[0], 6))
    out[:, :3] = a
    return out


class WithVibration(BaseTrajectory):
    """``inner`` + the mast-top vibration (module doc); the mean motion is the inner's (vibration removed)."""

    def __init__(self, inner: BaseTrajectory, vibration: Vibration) -> None:
        self.inner, self.vibration = inner, vibration
        self.name = inner.name
        self._heading = float(inner.mean_motion(np.zeros(1)).euler_rad[0, 2])

    @property
    def duration_s(self) -> float | None:
        return self.inner.duration_s

    def sample(self, t_s) -> BaseMotion:
        t = as_times(t_s)
        m = self.inner.sample(t)
        x, xd, xdd = self.vibration.base_dofs(t, self._heading)
        return BaseMotion(t, m.pos_ned_m + x[:, :3], m.vel_ned_m_s + xd[:, :3], m.acc_ned_m_s2 + xdd[:, :3],
                          m.euler_rad + x[:, 3:], m.euler_rate_rad_s + xd[:, 3:], m.euler_acc_rad_s2 + xdd[:, 3:])

    def mean_motion(self, t_s) -> BaseMotion:
        return self.inner.mean_motion(t_s)

    def describe(self) -> dict[str, Any]:
        return {**self.inner.describe(), "vibration": self.vibration.describe()}


def with_vibration(inner: BaseTrajectory, table: dict[str, Any], seed: int | None) -> WithVibration:
    """The loader's hook: ``[base.vibration]`` (VibrationParams keys; ``seed`` defaults to the run's seed)."""
    table = dict(table)
    if seed is not None:
        table.setdefault("seed", seed)
    return WithVibration(inner, Vibration(params_from_dict(VibrationParams, table)))


class StillVibration(WithVibration):
    """The mast-top vibration alone, on a still, level base heading north."""

    def __init__(self, params: VibrationParams | None = None) -> None:
        super().__init__(StillBase(), Vibration(params))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "StillVibration":
        return cls(params_from_dict(VibrationParams, d))

"""The thesis' identification experiment (sec. 6.2) run on the twin.

A velocity-command step is sent to one axis with the base still and the sensor frame aligned with the chassis
(pan = tilt = 0 for pan; tilt starts low so the move stays inside its limits); the output is the gyro rate about
that axis at 500 Hz, as in the thesis. The model e^{-Ts} a/(s+a) (Fig. 6.5, without the integrator) is fitted by
nonlinear least squares (scipy.optimize.least_squares) to the measured rate.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import least_squares

from controllers.core.interface import Command, EncoderReading, ImuChunk
from scenarios.motion.base import StillBase
from twin.loop.twin import Twin, TwinConfig
from controllers.core.units import DEG


#: Step magnitude of the identification. Assumption: the thesis gives the step in steps/s without a value (Fig. 6.4);
#: 30 deg/s is a typical slow-pan speed well inside VMAX and small enough to stay linear.
STEP_RAD_S = 30 * DEG
STEP_TIME_S = 0.5
RECORD_S = 0.6


class StepCommand:
    """A velocity-command step on one axis (a test fixture; not a controller a camera would run)."""

    name = "step"

    def __init__(self, axis: str, step_rad_s: float, t_step_s: float):
        self.axis, self.step_rad_s, self.t_step_s = axis, step_rad_s, t_step_s

    def step(self, imu: ImuChunk, encoders: EncoderReading, t_s: float) -> Command:
        v = self.step_rad_s if t_s >= self.t_step_s - 1e-9 else 0.0
        return Command(v, 0.0) if self.axis == "pan" else Command(0.0, v)


@dataclass(frozen=True)
class IdentificationResult:
    axis: str
    a_rad_s: float
    delay_s: float
    residual_rms_rad_s: float
    residual_rel: float
    step_rad_s: float
    t_s: np.ndarray
    rate_rad_s: np.ndarray

    def to_json(self) -> dict:
        return {"axis": self.axis, "a_rad_s": self.a_rad_s, "delay_s": self.delay_s,
                "fit_residual_rms_rad_s": self.residual_rms_rad_s, "fit_residual_rel": self.residual_rel,
                "step_rad_s": self.step_rad_s, "thesis": {"a_rad_s": 35.0, "delay_s": 0.025}}


def fopdt_step(t_s: np.ndarray, a_rad_s: float, delay_s: float, gain: float) -> np.ndarray:
    """Step response of gain e^{-Ts} a/(s+a) to a unit step at t = 0."""
    tau = np.clip(t_s - delay_s, 0.0, None)
    return gain * (1.0 - np.exp(-a_rad_s * tau))


def fit_fopdt(t_s: np.ndarray, y: np.ndarray, step: float) -> tuple[float, float, float]:
    """Least-squares (a, T) with the static gain fixed to the commanded step (the drive has unit gain)."""
    def resid(p):
        return fopdt_step(t_s, p[0], p[1], step) - y
    sol = least_squares(resid, x0=[30.0, 0.02], bounds=([1.0, 0.0], [500.0, 0.2]))
    return float(sol.x[0]), float(sol.x[1]), float(np.sqrt(np.mean(sol.fun ** 2)))


def identify(axis: str, config: TwinConfig | None = None, seed: int = 0, step_rad_s: float = STEP_RAD_S) -> IdentificationResult:
    if axis not in ("pan", "tilt"):
        raise ValueError(f"axis = {axis!r} is not allowed; expected 'pan' or 'tilt'")
    cfg = config or TwinConfig()
    if axis == "tilt":
        cfg = replace(cfg, initial_tilt_rad=-60 * DEG)
    twin = Twin(cfg, StillBase(), seed=seed)
    rec = twin.run(StepCommand(axis, step_rad_s, STEP_TIME_S), STEP_TIME_S + RECORD_S)
    t, gyro = rec.imu["t_s"], rec.imu["gyro_rad_s"]
    # Sensor X_s is up = -(pan axis, which points down); Y_s is the tilt axis.
    rate = -gyro[:, 0] if axis == "pan" else gyro[:, 1]
    keep = t >= STEP_TIME_S - 0.1
    t_rel, y = t[keep] - STEP_TIME_S, rate[keep]
    a, delay, rms = fit_fopdt(t_rel, y, step_rad_s)
    return IdentificationResult(axis, a, delay, rms, rms / step_rad_s, step_rad_s, t_rel, y)


def summary_lines(r: IdentificationResult) -> list[str]:
    """The fit beside the thesis' values (Fig. 6.5: a = 35 rad/s, T = 25 ms), with units."""
    t = r.to_json()["thesis"]
    return [f"axis                {r.axis}",
            f"step                {r.step_rad_s / DEG:g} deg/s velocity command at t = {STEP_TIME_S:g} s",
            f"pole a              {r.a_rad_s:.1f} rad/s  (thesis {t['a_rad_s']:g} rad/s; time constant "
            f"{1e3 / r.a_rad_s:.1f} ms)",
            f"delay T             {r.delay_s * 1e3:.1f} ms  (thesis {t['delay_s'] * 1e3:g} ms)",
            f"fit residual rms    {r.residual_rms_rad_s / DEG:.2f} deg/s = {100 * r.residual_rel:.1f} % of the step"]


def write_plot(r: IdentificationResult, path) -> None:
    """The measured gyro rate and the fitted e^(-Ts) a/(s+a) step response (matplotlib Agg, degrees at the edge)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(9.0, 4.5), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    ax.plot(r.t_s * 1e3, r.rate_rad_s / DEG, ".", ms=3, color="tab:blue", label="gyro rate (MPU-6050, 500 Hz)")
    tt = np.linspace(float(r.t_s.min()), float(r.t_s.max()), 600)
    ax.plot(tt * 1e3, fopdt_step(tt, r.a_rad_s, r.delay_s, r.step_rad_s) / DEG, "-", color="tab:red", lw=1.5,
            label=f"fit: a = {r.a_rad_s:.1f} rad/s, T = {r.delay_s * 1e3:.1f} ms")
    ax.plot(tt * 1e3, fopdt_step(tt, 35.0, 0.025, r.step_rad_s) / DEG, "--", color="gray", lw=1.0,
            label="thesis (Fig. 6.5): a = 35 rad/s, T = 25 ms")
    ax.axvline(0.0, color="black", lw=0.8, alpha=0.5)
    ax.set_xlabel("time after the step command [ms]")
    ax.set_ylabel(f"{r.axis} rate [deg/s]")
    ax.set_title(f"{r.axis.capitalize()} velocity step of {r.step_rad_s / DEG:g} deg/s (thesis sec. 6.2)")
    ax.grid(True, alpha=0.35)
    ax.legend(loc="lower right", fontsize=8)
    fig.savefig(path, dpi=110)

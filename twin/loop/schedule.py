"""The loop's periods, checked together, and where the controller runs (its placement).

Every period is a whole number of physics steps h. Per controller (MCPU) tick of ``n_tick`` steps the loop runs, in
this order (dm_control's before_step -> substeps -> after_step, with the substeps batched so that everything that
runs every physics step is one kernel per tick — the part the speed work compiles):

    observe:   the MPU-6050 output of the steps since the last tick (its FIFO), the latest encoder reading
    MCPU:      controller.step(imu, encoders, t) -> Command; the message leaves over I2C (latency L)
    MCU:       with an MCU part, every n_mcu steps: mcu.step(encoders, latest arrived message, t) -> TMC4361A
               targets (SPI, no latency); without one the message itself reaches the TMC4361A after L
    before:    base references and feed-forward for the tick, the drives' microstep plan
    publish:   every part writes its tick signals to the recorder
    substeps:  n steps of: base servo + stepper torque -> mj_step -> IMU raw sample; every n_truth: truth (and
               the camera view); every n_enc: encoders
    after:     stability check

The rules (violations are a :class:`~controllers.core.validation.ParameterError` naming the key to change):
controller_dt_s is a whole multiple of truth_dt_s (truth samples stay evenly spaced across ticks); a controller's
own period equals controller_dt_s; an MCU part's period is a whole number of physics steps dividing controller_dt_s.
The MCU sees the latest encoder sample (every ``model.loop.encoder_dt_s``; set it to the MCU's period for fresh
readings at every MCU step).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from controllers.core.validation import ParameterError


def _steps(period_s: float, h: float) -> int | None:
    n = round(period_s / h)
    return n if n >= 1 and abs(n * h - period_s) <= 1e-9 * max(period_s, h) else None


@dataclass(frozen=True)
class Schedule:
    """The loop's periods in physics steps. Build it with :meth:`build`, which checks them together."""

    physics_dt_s: float
    n_tick: int
    n_enc: int
    n_truth: int
    n_latency: int
    n_mcu: int | None = None

    @staticmethod
    def build(loop, command_latency_s: float, controller_period_s: float | None = None,
              mcu_period_s: float | None = None, controller_name: str = "controller") -> "Schedule":
        h = loop.physics_dt_s
        n_tick, n_enc, n_truth = loop.steps("controller_dt_s"), loop.steps("encoder_dt_s"), loop.steps("truth_dt_s")
        if n_tick % n_truth:
            raise ParameterError(
                f"model.loop.controller_dt_s = {loop.controller_dt_s} s is not allowed with model.loop.truth_dt_s = "
                f"{loop.truth_dt_s} s; expected a whole multiple of it (set model.loop.truth_dt_s to a divisor of "
                f"controller_dt_s, e.g. {h * math.gcd(n_tick, n_truth):g})")
        if controller_period_s is not None and abs(controller_period_s - loop.controller_dt_s) > 1e-9:
            raise ParameterError(
                f"controller {controller_name!r} runs at period_s = {controller_period_s} s but "
                f"model.loop.controller_dt_s = {loop.controller_dt_s} s; set both to the same period (for the "
                "thesis' stacks: controller.pan_pid.h_s and controller.tilt_pid.h_s)")
        n_mcu = None
        if mcu_period_s is not None:
            n_mcu = _steps(float(mcu_period_s), h)
            if n_mcu is None or n_tick % n_mcu:
                raise ParameterError(
                    f"the MCU part of {controller_name!r} has period_s = {mcu_period_s!r}; expected a whole number "
                    f"of physics steps (model.loop.physics_dt_s = {h} s) that divides model.loop.controller_dt_s = "
                    f"{loop.controller_dt_s} s")
        n_lat = round(command_latency_s / h)
        if not (math.isfinite(command_latency_s) and command_latency_s >= 0
                and abs(n_lat * h - command_latency_s) <= 1e-9 * max(1.0, command_latency_s / h)):
            raise ParameterError(
                f"model.drive.command_latency_s = {command_latency_s!r} s is not allowed; expected a whole number of "
                f"physics steps >= 0 (model.loop.physics_dt_s = {h} s), e.g. {max(n_lat, 0) * h:g}")
        return Schedule(h, n_tick, n_enc, n_truth, n_lat, n_mcu)

    @property
    def controller_dt_s(self) -> float:
        return self.n_tick * self.physics_dt_s

    def placement(self) -> dict:
        """Where the controller runs, for metrics.json: the periods and whether it has an MCU part."""
        h = self.physics_dt_s
        return {"mcpu_period_s": self.n_tick * h, "mcu_part": self.n_mcu is not None,
                "mcu_period_s": None if self.n_mcu is None else self.n_mcu * h,
                "i2c_latency_s": self.n_latency * h, "encoder_period_s": self.n_enc * h, "physics_dt_s": h,
                "truth_period_s": self.n_truth * h}

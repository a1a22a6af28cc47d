"""The fault injector: what the loop's parts consult at their own period (never inside the physics kernel).

Per controller tick (twin/loop/twin.py), in the order of the loop (twin/loop/schedule.py):

* observe: :meth:`FaultInjector.imu` turns the MPU-6050's chunk into what the MCPU reads (sample faults by each
  sample's time, chunk faults by the tick's time) and :meth:`FaultInjector.encoders` the latest encoder reading;
* MCPU: :meth:`controller_down` (a skipped tick, a restart's downtime: the controller is not called) and
  :meth:`restart_due` (its state is reset before the tick);
* I2C: :meth:`command_delay_steps` per axis (None: the command is lost; else the extra latency in physics steps);
* before the substeps: :meth:`drive_faults` (a chip reset; an obstruction as a dry friction on the joint,
  MuJoCo's dof_frictionloss, which the constraint solver applies at every physics step);
* publish: :class:`FaultPart` writes ``fault_<kind>`` (1 while a fault of that kind is active) into the ticks.

Base faults (slam, fast turn) are not here: :func:`with_base_faults` composes them into the base trajectory
(scenarios/motion/faults.py). Every random draw comes from the run's seed (stream "faults/i2c_jitter").
"""
from __future__ import annotations

import dataclasses
import math
from typing import Iterable, Sequence

import numpy as np

from controllers.core.interface import EncoderReading, ImuChunk
from scenarios.seeding import stream
from twin.faults.catalogue import (BaseFastTurn, BaseSlam, DriveObstruction, DriveReset, EncoderMissing,
                                   EncoderSpike, EncoderStuck, Fault, I2cCommandLost, I2cLatencyJitter,
                                   ImuAccelShock, ImuBiasStep, ImuChunkDrop, ImuFifoOverflow, ImuGyroShock,
                                   ImuStuck, ImuTemperatureRamp, McpuRestart, TickOverrun, TIME_TOL_S,
                                   fault_from_table)
from twin.sensors.imu import TEMP_LSB_PER_C, TEMP_OFFSET_C   # TEMP_OUT's scale (RM-MPU-6000A 4.18)
from twin.sensors.imu_fifo import Mpu6050Fifo

_COUNTS_MAX, _COUNTS_MIN = 32767, -32768


def as_faults(items: Iterable, where: str = "faults") -> tuple[Fault, ...]:
    """Fault objects from Fault objects or ``[[faults]]`` tables (user units)."""
    out = []
    for i, f in enumerate(items or ()):
        out.append(f if isinstance(f, Fault) else fault_from_table(f, f"{where} #{i}"))
    return tuple(out)


def with_base_faults(base, faults: Sequence[Fault]):
    """The base trajectory with the base faults composed in (unchanged without any)."""
    slams = [(f.start_s, f.duration_s, f.peak_m_s2) for f in faults if isinstance(f, BaseSlam)]
    # a settled turn ends 1 s before the run's (and the scenario's) t = 0: its heading offset is there throughout
    turns = [(-(f.duration_s + 1.0) if f.settled else f.start_s, f.duration_s, f.turn_rad)
             for f in faults if isinstance(f, BaseFastTurn)]
    if not slams and not turns:
        return base
    from scenarios.motion.faults import BaseWithFaults
    return BaseWithFaults(base, slams, turns)


def _registers(x: np.ndarray, lsb: float) -> np.ndarray:
    """Back to what the 16-bit registers can hold: rounded to the LSB, saturated (RM-MPU-6000A 59-72)."""
    return np.clip(np.rint(x / lsb), _COUNTS_MIN, _COUNTS_MAX) * lsb


def _ramp_offset_c(f: ImuTemperatureRamp, t_s):
    """The die temperature's offset of a temperature ramp at t_s (in its window): a triangle, back to 0."""
    half, tau = 0.5 * f.duration_s, np.asarray(t_s, dtype=float) - f.start_s
    d_t = f.rate_c_per_s * np.where(tau < half, tau, f.duration_s - tau)
    return float(d_t) if d_t.ndim == 0 else d_t


def _wrap_pi(x: float) -> float:
    return (x + math.pi) % (2.0 * math.pi) - math.pi


class FaultInjector:
    """The faults of one run, with the state they need (FIFO, held samples, jitter stream). Fresh per reset."""

    def __init__(self, faults: Sequence[Fault], seed: int, *, imu_params, imu_unit, physics_dt_s: float):
        self.faults = tuple(faults)
        self.kinds = tuple(sorted({f.kind for f in self.faults}))
        self.h = float(physics_dt_s)
        self._gyro_lsb, self._accel_lsb = imu_params.gyro_lsb_rad_s, imu_params.accel_lsb_m_s2
        self._gyro_tc = np.asarray(imu_unit.gyro_bias_tempco_rad_s_per_c, dtype=float)
        self._accel_tc = np.asarray(imu_unit.accel_bias_tempco_m_s2_per_c, dtype=float)
        self._rng = stream(seed, "faults/i2c_jitter")
        self._of = lambda cls: [f for f in self.faults if isinstance(f, cls)]  # noqa: E731
        self.fifo = Mpu6050Fifo()
        self._fifo_holding = False
        self._carry: list[ImuChunk] = []
        self._last_row: tuple[float, np.ndarray, np.ndarray] | None = None   # the last sample delivered upstream
        self._stuck_rows: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._enc_held: dict[int, tuple[float, float]] = {}
        self._restarted: set[int] = set()
        self._chip_reset: set[int] = set()
        self._last_arrival = -1
        self._friction0: dict[str, float] | None = None
        self.samples_lost = 0           # IMU samples that never reach the MCPU
        self.commands_lost = 0

    def active(self, t_s: float) -> list[Fault]:
        return [f for f in self.faults if f.active(t_s)]

    # ------------------------------------------------------------------------------------------- IMU
    def imu(self, chunk: ImuChunk, t_s: float) -> ImuChunk:
        """What the MCPU reads at the tick at t_s instead of ``chunk`` (the MPU-6050's output since the last), and
        the TEMP_OUT it reads then (NaN in a tick that does not run; a temperature ramp's offset added)."""
        out = self._imu(chunk, t_s)
        temp = math.nan if self._down(t_s) else self._temp_out(chunk.temperature_c, t_s)
        if temp == out.temperature_c or (math.isnan(temp) and math.isnan(out.temperature_c)):
            return out
        return dataclasses.replace(out, temperature_c=temp)

    def _temp_out(self, temp_c: float, t_s: float) -> float:
        d_t = sum(_ramp_offset_c(f, t_s) for f in self._of(ImuTemperatureRamp) if f.active(t_s))
        if d_t == 0.0 or not math.isfinite(temp_c):
            return temp_c
        return round((temp_c + d_t - TEMP_OFFSET_C) * TEMP_LSB_PER_C) / TEMP_LSB_PER_C + TEMP_OFFSET_C

    def _imu(self, chunk: ImuChunk, t_s: float) -> ImuChunk:
        chunk = self._sample_faults(chunk)
        rebooting = [f for f in self._of(McpuRestart) if f.active(t_s)]
        if rebooting and all(f.fifo == "reset" for f in rebooting):   # the FIFO reset at boot: samples lost
            self.samples_lost += len(chunk)
            self._carry.clear()
            return ImuChunk.empty()
        for f in self._of(TickOverrun):                    # a skipped tick: the samples wait in the FIFO
            if f.mode == "skip" and f.active(t_s):
                self._carry.append(chunk)
                return ImuChunk.empty()
        for f in self._of(ImuChunkDrop):
            if f.active(t_s):
                if f.mode == "drop":
                    self.samples_lost += len(chunk)
                    return self._with_carry(ImuChunk.empty())
                self._carry.append(chunk)
                return ImuChunk.empty()
        stalled = bool(rebooting) or any(f.active(t_s) for f in self._of(ImuFifoOverflow))   # nobody reads
        if stalled or self._fifo_holding:
            n0 = self.fifo.frames_lost
            for c in self._carry + [chunk]:
                self.fifo.push(c.t_s, c.gyro_rad_s, c.accel_m_s2)
            self._carry.clear()
            self.samples_lost += self.fifo.frames_lost - n0     # the oldest frames, overwritten
            if stalled:
                self._fifo_holding = True
                return ImuChunk.empty()
            t, g, a = self.fifo.read()
            self._fifo_holding = False
            return ImuChunk(t, g, a)
        return self._with_carry(chunk)

    def _with_carry(self, chunk: ImuChunk) -> ImuChunk:
        if not self._carry:
            return chunk
        parts = self._carry + [chunk]
        self._carry = []
        return ImuChunk(np.concatenate([c.t_s for c in parts]), np.concatenate([c.gyro_rad_s for c in parts]),
                        np.concatenate([c.accel_m_s2 for c in parts]))

    def _sample_faults(self, chunk: ImuChunk) -> ImuChunk:
        n = len(chunk)
        if n == 0:
            return chunk
        t = np.asarray(chunk.t_s, dtype=float)
        g0, a0 = np.asarray(chunk.gyro_rad_s, dtype=float), np.asarray(chunk.accel_m_s2, dtype=float)
        g, a = g0.copy(), a0.copy()
        touched = False
        for f in self.faults:
            m = (t >= f.start_s - TIME_TOL_S) & (t < f.end_s - TIME_TOL_S)
            if not m.any():
                continue
            if isinstance(f, ImuStuck):
                if f.mode == "zero":
                    g[m], a[m] = 0.0, 0.0
                else:
                    key = id(f)
                    if key not in self._stuck_rows:
                        i0 = int(np.argmax(m))
                        if i0 > 0:
                            self._stuck_rows[key] = (g0[i0 - 1].copy(), a0[i0 - 1].copy())
                        elif self._last_row is not None:
                            self._stuck_rows[key] = (self._last_row[1].copy(), self._last_row[2].copy())
                        else:
                            self._stuck_rows[key] = (g0[i0].copy(), a0[i0].copy())
                    g[m], a[m] = self._stuck_rows[key]
                touched = True
            elif isinstance(f, ImuBiasStep):
                g[m] += np.asarray(f.gyro_bias_rad_s)
                touched = True
            elif isinstance(f, ImuTemperatureRamp):
                d_t = _ramp_offset_c(f, t[m])
                g[m] += d_t[:, None] * self._gyro_tc
                a[m] += d_t[:, None] * self._accel_tc
                touched = True
            elif isinstance(f, ImuGyroShock):
                g[m] += np.asarray(f.rate_rad_s)
                touched = True
            elif isinstance(f, ImuAccelShock):
                a[m, f.axis] += f.peak_m_s2 * np.sin(math.pi * (t[m] - f.start_s) / f.duration_s)
                touched = True
        self._last_row = (float(t[-1]), g0[-1].copy(), a0[-1].copy())
        if not touched:
            return chunk
        return ImuChunk(t, _registers(g, self._gyro_lsb), _registers(a, self._accel_lsb))

    # ------------------------------------------------------------------------------------------- encoders
    def encoders(self, reading: EncoderReading, t_s: float) -> EncoderReading:
        """The encoder reading the MCPU gets at the tick at t_s."""
        pan, tilt = reading.pan_rad, reading.tilt_rad
        for f in self.faults:
            if not isinstance(f, (EncoderSpike, EncoderStuck, EncoderMissing)) or not f.active(t_s):
                continue
            on_pan, on_tilt = f.axis in ("pan", "both"), f.axis in ("tilt", "both")
            if isinstance(f, EncoderSpike):
                pan = _wrap_pi(pan + f.magnitude_rad) if on_pan else pan
                tilt = tilt + f.magnitude_rad if on_tilt else tilt
            elif isinstance(f, EncoderStuck):
                held = self._enc_held.setdefault(id(f), (pan, tilt))
                pan, tilt = (held[0] if on_pan else pan), (held[1] if on_tilt else tilt)
            else:
                pan, tilt = (math.nan if on_pan else pan), (math.nan if on_tilt else tilt)
        if pan == reading.pan_rad and tilt == reading.tilt_rad:
            return reading
        return EncoderReading(pan_rad=pan, tilt_rad=tilt, t_s=reading.t_s)

    # ------------------------------------------------------------------------------------------- MCPU
    def _down(self, t_s: float, restart_only: bool = False) -> bool:
        if any(f.active(t_s) for f in self._of(McpuRestart)):
            return True
        return not restart_only and any(f.mode == "skip" and f.active(t_s) for f in self._of(TickOverrun))

    def controller_down(self, t_s: float) -> bool:
        """The controller does not run at this tick (a skipped tick, a restart's downtime)."""
        return self._down(t_s)

    def restart_due(self, t_s: float) -> bool:
        """True once, at the first tick after a restart's downtime: reset the controller before it runs."""
        for f in self._of(McpuRestart):
            if t_s >= f.end_s - TIME_TOL_S and id(f) not in self._restarted:
                self._restarted.add(id(f))
                return True
        return False

    # ------------------------------------------------------------------------------------------- I2C, drives
    def command_delay_steps(self, t_s: float, step_index: int, latency_steps: int) -> dict[str, int | None]:
        """Per axis: None if the command sent at t_s is lost, else its extra latency [physics steps]."""
        if self._down(t_s) or any(f.active(t_s) for f in self._of(I2cCommandLost)):
            self.commands_lost += 1
            return {"pan": None, "tilt": None}
        extra = 0
        for f in self._of(TickOverrun):
            if f.mode == "late" and f.active(t_s):
                extra += round(f.late_s / self.h)
        for f in self._of(I2cLatencyJitter):
            if f.active(t_s):
                extra += int(self._rng.integers(0, round(f.max_extra_s / self.h) + 1))
        arrival = max(step_index + latency_steps + extra, self._last_arrival)   # I2C keeps the order
        self._last_arrival = arrival
        extra = arrival - step_index - latency_steps
        out: dict[str, int | None] = {"pan": extra, "tilt": extra}
        for f in self._of(DriveReset):
            if f.active(t_s):
                for a in ("pan", "tilt"):
                    if f.axis in (a, "both"):
                        out[a] = None
        return out

    def drive_faults(self, t_s: float, drives: dict, model, dof: dict[str, int]) -> None:
        """Before the tick's physics steps: chip resets (once, at onset) and obstructions, a dry friction on the
        joint (MuJoCo's dof_frictionloss, solved with the constraints at every physics step) for the ticks in the
        window, the joint's own friction outside it."""
        for f in self._of(DriveReset):
            if f.active(t_s) and id(f) not in self._chip_reset:
                self._chip_reset.add(id(f))
                for a in ("pan", "tilt"):
                    if f.axis in (a, "both"):
                        drives[a].reset_ramp()
        obstructions = self._of(DriveObstruction)
        if obstructions:
            if self._friction0 is None:
                self._friction0 = {a: (float(model.dof_frictionloss[dof[a]]), model.dof_solref[dof[a]].copy(),
                                       model.dof_solimp[dof[a]].copy()) for a in ("pan", "tilt")}
            extra = {"pan": 0.0, "tilt": 0.0}
            for f in obstructions:
                if f.active(t_s):
                    extra[f.axis] += f.torque_nm
            for a, tq in extra.items():
                loss, solref, solimp = self._friction0[a]
                j = dof[a]
                model.dof_frictionloss[j] = loss + tq
                # MuJoCo's friction is a soft constraint: with the default solref (0.02 s) it creeps at the drive's
                # speed; a stall needs it stiff: time constant 2 physics steps (MuJoCo's lower bound), impedance
                # 0.99-0.999 (measured: creep < 0.1 deg/s against the stalled stepper)
                model.dof_solref[j] = (2.0 * self.h, 1.0) if tq else solref
                model.dof_solimp[j] = (0.99, 0.999, 0.001, 0.5, 2.0) if tq else solimp


class FaultPart:
    """The loop part that records the faults: ``fault_<kind>`` = 1 while a fault of that kind is active."""

    def __init__(self, injector: FaultInjector):
        self.injector = injector
        self.TICK_SIGNALS = {f"fault_{k}": 0 for k in injector.kinds}

    def publish(self, T, i: int) -> None:
        t = float(T["t_s"][i])
        on = {f.kind for f in self.injector.active(t)}
        for k in self.injector.kinds:
            T[f"fault_{k}"][i] = 1.0 if k in on else 0.0

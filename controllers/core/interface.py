"""The one interface between the twin (or a real camera) and a controller.

Called every controller tick (20 Hz in the thesis, sec. 8.4) with what the camera's MCPU has:

* the MPU-6050 samples read from the FIFO since the last tick (:class:`ImuChunk`), in the
  **sensor frame** of thesis sec. 4.1: ``X_s`` opposite gravity when the camera is level
  (up), ``Z_s`` along the optical axis (forward), ``Y_s = Z_s x X_s`` (to the right).
  The accelerometer reports specific force, so a camera at rest and level reads
  ``accel_m_s2 = (+9.81, 0, 0)`` (an MPU-6050 reads +1 g on an axis that points up).
  Values are what the MPU-6050 delivers after quantization, already scaled to SI.
* the latest encoder reading (:class:`EncoderReading`): pan and tilt angles of the camera module
  relative to the chassis, measured on the camera side of the belt (sec. 3.3).
  Pan is positive turning right (clockwise seen from above, about the chassis' down axis),
  tilt is 0 at the horizon, positive above it, limited to -90 deg ... +20 deg (eq. 3.2).
* the current time.

It returns a :class:`Command`: pan and tilt velocity commands for the motion controllers
(rad/s of the camera axis, not of the motor).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class ImuChunk:
    """IMU samples since the last controller tick (may be empty).

    t_s: (N,) sample timestamps [s]; gyro_rad_s: (N, 3) angular rate in the sensor frame [rad/s];
    accel_m_s2: (N, 3) specific force in the sensor frame [m/s^2]. Columns are (X_s, Y_s, Z_s).
    temperature_c: the die temperature the MCPU read at the tick [deg C] (MPU-6050 TEMP_OUT, registers 65-66;
    NaN: not read, the default).
    """

    t_s: np.ndarray
    gyro_rad_s: np.ndarray
    accel_m_s2: np.ndarray
    temperature_c: float = float("nan")

    def __post_init__(self) -> None:
        n = np.shape(self.t_s)[0] if np.ndim(self.t_s) == 1 else -1
        if n < 0:
            raise ValueError(f"ImuChunk.t_s must be 1-D, got shape {np.shape(self.t_s)}")
        for name in ("gyro_rad_s", "accel_m_s2"):
            shape = np.shape(getattr(self, name))
            if shape != (n, 3):
                raise ValueError(f"ImuChunk.{name} must have shape ({n}, 3), got {shape}")

    def __len__(self) -> int:
        return int(np.shape(self.t_s)[0])

    @staticmethod
    def empty() -> "ImuChunk":
        return ImuChunk(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)))


@dataclass(frozen=True)
class EncoderReading:
    """Latest pan/tilt encoder angles [rad] and the time they were sampled [s]."""

    pan_rad: float
    tilt_rad: float
    t_s: float


@dataclass(frozen=True)
class JointTrajectory:
    """A joint trajectory the MCPU sends to its MCU part: per axis a polynomial in (t - t_ref_s),
    q(t) = sum_k c_k (t - t_ref)^k [rad], valid over [t_ref_s, t_end_s] (pan unwrapped, tilt within its stops)."""

    t_ref_s: float
    t_end_s: float
    pan_coef: tuple[float, ...]
    tilt_coef: tuple[float, ...]

    def __post_init__(self) -> None:
        vals = (self.t_ref_s, self.t_end_s, *self.pan_coef, *self.tilt_coef)
        if not all(isinstance(v, (int, float)) and np.isfinite(v) for v in vals) or not self.pan_coef \
                or not self.tilt_coef:
            raise ValueError(f"JointTrajectory: every value must be finite, got {self!r}")

    def at(self, t_s: float) -> tuple[float, float, float, float]:
        """(pan, tilt, pan rate, tilt rate) at t_s (extrapolated beyond t_end_s)."""
        dt = t_s - self.t_ref_s
        out = []
        for c in (self.pan_coef, self.tilt_coef):
            q = v = 0.0
            for k in range(len(c) - 1, -1, -1):
                q = q * dt + c[k]
            for k in range(len(c) - 1, 0, -1):
                v = v * dt + k * c[k]
            out.append((q, v))
        return out[0][0], out[1][0], out[0][1], out[1][1]


@dataclass(frozen=True)
class Command:
    """Velocity commands for the pan and tilt motion controllers [rad/s of the axis].

    ``diagnostics`` carries controller-specific signals for plotting (references, estimates, ...);
    keys carry their unit (``pan_ref_rad``), values are floats.
    """

    pan_rate_rad_s: float
    tilt_rate_rad_s: float
    diagnostics: dict[str, float] = field(default_factory=dict)
    #: optional: a joint trajectory for the controller's MCU part (the MCPU -> MCU message over I2C)
    trajectory: JointTrajectory | None = None


@runtime_checkable
class Controller(Protocol):
    """Interface v1: anything with this one method can drive the twin (and, in principle, the camera).

    The twin calls it every ``model.loop.controller_dt_s`` (the MCPU's tick). A v1 controller is adapted by the
    loop: its name is its ``name`` attribute or class name, its period the loop's, its signals whatever keys its
    first :class:`Command` carries. Interface v2 (:class:`ControllerV2`) declares all of that.
    """

    def step(self, imu: ImuChunk, encoders: EncoderReading, t_s: float) -> Command:
        """Consume one tick's sensor data and return the velocity commands."""
        ...


@runtime_checkable
class McuPart(Protocol):
    """The part of a controller that runs on the camera's MCU (thesis sec. 3.4, Fig. 3.2), at its own period.

    Every ``period_s`` (a whole multiple of the physics step, dividing the MCPU's period) it gets the latest encoder
    reading (sampled every ``model.loop.encoder_dt_s``), the latest message of the MCPU part that has arrived over I2C
    (``None`` before the first one; it arrives ``model.drive.command_latency_s`` after the MCPU sent it) and the
    time, and returns the velocity targets it writes to the TMC4361A motion controllers (over SPI: no latency).
    """

    period_s: float

    def reset(self, seed: int | None = None) -> None: ...

    def step(self, encoders: EncoderReading, message: "Command | None", t_s: float) -> Command: ...


@runtime_checkable
class ControllerV2(Protocol):
    """Interface v2: a controller that says what it is.

    ``name``: registered name. ``period_s``: the MCPU tick [s]; the twin refuses to run it at another period.
    ``signals``: every key its commands' ``diagnostics`` may carry (unit-named floats); the recorder allocates one
    column per signal and refuses undeclared keys. ``reset(seed)``: back to the power-on state (``seed`` for
    controllers that draw random numbers). ``mcu``: an optional :class:`McuPart`; without one, the MCPU's commands go
    to the motion controllers after the I2C latency, as in the thesis (the MCU only forwards them).
    """

    name: str
    period_s: float
    signals: tuple[str, ...]
    mcu: McuPart | None

    def reset(self, seed: int | None = None) -> None: ...

    def step(self, imu: ImuChunk, encoders: EncoderReading, t_s: float) -> Command: ...


class HoldController:
    """Motors still: the unstabilized camera, used as the baseline for attenuation."""

    name = "hold"
    signals: tuple[str, ...] = ()
    mcu = None
    #: what step() returns whatever its inputs: a loop may run several ticks at once (the twin does, docs/speed.md)
    constant_command = Command(0.0, 0.0)

    def __init__(self, period_s: float = 0.05) -> None:
        self.period_s = float(period_s)

    def reset(self, seed: int | None = None) -> None:
        pass

    def step(self, imu: ImuChunk, encoders: EncoderReading, t_s: float) -> Command:
        return Command(0.0, 0.0)


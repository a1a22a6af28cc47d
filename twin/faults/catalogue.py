"""The fault catalogue: one frozen, validated dataclass per kind, registered with :func:`register_fault`.

Every fault has ``start_s`` and ``duration_s`` (active for ``start_s <= t < start_s + duration_s``; a sample, a
reading or a tick at time t) and the parameters of its kind, in SI inside. A scenario declares them in TOML, in the
user's units (``*_deg``, ``*_dps``, ``*_g``; :func:`fault_from_table`)::

    [[faults]]
    kind = "encoder_spike"
    start_s = 10.0
    axis = "tilt"
    magnitude_deg = 22.5

``LAYER`` says which part of the loop the injector (twin/faults/inject.py) changes; ``DETECTED_BY`` the controller
diagnostics (controllers/core/health.py) that count as having seen it. Magnitudes carry their source or a named
assumption; the MPU-6050 figures are the twin's configured ranges (twin/sensors/imu_params.py: gyro +-250 deg/s,
accelerometer +-8 g, 500 Hz output, the 1024-byte FIFO = 85 gyro+accel frames of 12 bytes).
"""
from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from typing import Any, ClassVar

from controllers.core.units import DEG
from controllers.core.validation import ParameterError

G0_M_S2 = 9.80665            # standard gravity: the unit of the *_g keys (the MPU-6050's g, RM-MPU-6000A)
MAX_FAULT_TIME_S = 1.0e6     # assumption: only rejects garbage
TIME_TOL_S = 1e-9            # window edges: a tick at 0.1 + 0.05 s is outside a 50 ms window from 0.1 s


def _fail(owner: str, name: str, value: Any, expected: str) -> ParameterError:
    return ParameterError(f"{owner}.{name} = {value!r} is not allowed; expected {expected}")


def _number(owner: str, name: str, v: Any, lo: float, hi: float, *, lo_open: bool = False) -> float:
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and \
        (v > lo if lo_open else v >= lo) and v <= hi
    if not ok:
        raise _fail(owner, name, v, f"a number in {'(' if lo_open else '['}{lo:g}, {hi:g}]")
    return float(v)


def _choice(owner: str, name: str, v: Any, allowed: tuple[str, ...]) -> str:
    if v not in allowed:
        raise _fail(owner, name, v, "one of " + ", ".join(repr(a) for a in allowed))
    return v


@dataclass(frozen=True)
class Fault:
    """Base of every kind: when it is active. start_s: onset [s] (default 10 s: after the boat's 8 s still start
    and fade-in, scenarios/boat.toml, plus 2 s); duration_s: how long it lasts [s]."""

    KIND: ClassVar[str] = ""
    LAYER: ClassVar[str] = ""
    DETECTED_BY: ClassVar[tuple[str, ...]] = ()

    start_s: float = 10.0
    duration_s: float = 0.05

    def __post_init__(self) -> None:
        o = type(self).__name__
        _number(o, "start_s", self.start_s, 0.0, MAX_FAULT_TIME_S)
        _number(o, "duration_s", self.duration_s, 0.0, MAX_FAULT_TIME_S, lo_open=True)
        self._check(o)

    def _check(self, o: str) -> None:
        pass

    @property
    def kind(self) -> str:
        return self.KIND

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s

    def active(self, t_s: float) -> bool:
        """start_s <= t < end_s, to 1 ns (tick times are step counts times the physics step)."""
        return self.start_s - TIME_TOL_S <= t_s < self.end_s - TIME_TOL_S

    def describe(self) -> dict[str, Any]:
        return {"kind": self.KIND, **dataclasses.asdict(self)}

    def settled_reference(self, scenario: Any) -> Any:
        """For a fault that moves the operating point for good (a heading change): the scenario (scenarios.loader
        Scenario) of the reference the recovery is judged against (twin/faults/campaign.py), the system already
        on the new operating point from the start. None: the fault-free run is the reference (every fault that
        ends leaves the system where it was)."""
        return None


_REGISTRY: dict[str, type[Fault]] = {}


def register_fault(kind: str):
    """Class decorator: register a :class:`Fault` subclass as ``kind`` (the TOML ``kind``)."""
    if not isinstance(kind, str) or not kind.isidentifier():
        raise ValueError(f"register_fault kind = {kind!r} is not allowed; expected an identifier")

    def deco(cls: type[Fault]) -> type[Fault]:
        if kind in _REGISTRY and _REGISTRY[kind] is not cls:
            raise ValueError(f"fault kind {kind!r} is registered twice")
        cls.KIND = kind
        _REGISTRY[kind] = cls
        return cls
    return deco


def fault_kinds() -> tuple[str, ...]:
    """The registered kinds, in catalogue order (IMU, encoders, drive, host, base)."""
    return tuple(_REGISTRY)


def fault_class(kind: str) -> type[Fault]:
    if kind not in _REGISTRY:
        raise ParameterError(f"fault kind = {kind!r} is not allowed; expected one of {', '.join(_REGISTRY)}")
    return _REGISTRY[kind]


def make_fault(kind: str, **si: Any) -> Fault:
    """A fault of ``kind`` with SI parameters (the dataclass fields), defaults for the rest."""
    return fault_class(kind)(**si)


# ------------------------------------------------------------------------------------------- the TOML edge
#: field suffix in SI -> (TOML suffix, factor from the TOML unit to SI)
_UNITS = (("_rad_s", "_dps", DEG), ("_rad", "_deg", DEG), ("_m_s2", "_g", G0_M_S2))


def _toml_name(field: str) -> tuple[str, float]:
    for si, user, k in _UNITS:
        if field.endswith(si):
            return field[: -len(si)] + user, k
    return field, 1.0


def fault_from_table(table: dict[str, Any], where: str = "[[faults]]") -> Fault:
    """One ``[[faults]]`` table (user units) -> a Fault. Errors name ``where`` and the key."""
    if not isinstance(table, dict):
        raise ParameterError(f"{where}: expected a table with kind, start_s, duration_s, ...; got {table!r}")
    kind = table.get("kind")
    if kind is None:
        raise ParameterError(f"{where}: missing key 'kind'; expected one of {', '.join(_REGISTRY)}")
    if kind not in _REGISTRY:
        raise ParameterError(f"{where}: kind = {kind!r} is not allowed; expected one of {', '.join(_REGISTRY)}")
    cls = _REGISTRY[kind]
    names = {f.name: _toml_name(f.name) for f in dataclasses.fields(cls)}
    by_user = {user: (f, k) for f, (user, k) in names.items()}
    unknown = sorted(set(table) - set(by_user) - {"kind"})
    if unknown:
        raise ParameterError(f"{where} ({kind}): unknown key {unknown[0]!r}; allowed keys: "
                             f"{', '.join(sorted(by_user))}")
    si = {}
    for user, v in table.items():
        if user == "kind":
            continue
        f, k = by_user[user]
        if k != 1.0:
            if isinstance(v, list):
                v = tuple(_scaled(where, kind, user, x, k) for x in v)
            else:
                v = _scaled(where, kind, user, v, k)
        elif isinstance(v, list):
            v = tuple(v)
        si[f] = v
    try:
        return cls(**si)
    except ParameterError as e:
        msg = str(e)
        for f, (user, k) in names.items():       # the message in the user's key and unit
            if msg.startswith(f"{cls.__name__}.{f} ="):
                rest = msg.split("is not allowed", 1)[1]
                if k != 1.0:                      # the allowed range in the key's unit
                    rest = re.sub(r"([\[(])([-0-9.e+]+), ([-0-9.e+]+)\]",
                                  lambda m_: f"{m_.group(1)}{float(m_.group(2)) / k:g}, {float(m_.group(3)) / k:g}]",
                                  rest)
                msg = f"{user} = {table.get(user)!r} is not allowed" + rest
                break
        raise ParameterError(f"{where} ({kind}): {msg}") from None


def _exact_user(si: float, k: float) -> float:
    """The shortest decimal x with x * k == si exactly (what :func:`fault_from_table` reads back), else si / k."""
    for digits in range(17):
        c = round(si / k, digits)
        if c * k == si:
            return c + 0.0           # no -0.0
    return si / k


def fault_to_table(fault: Fault) -> dict[str, Any]:
    """A Fault as its ``[[faults]]`` table in the user's units (the inverse of :func:`fault_from_table`: reading
    the table back gives an equal Fault), every parameter explicit."""
    out: dict[str, Any] = {"kind": fault.KIND}
    for f in dataclasses.fields(fault):
        user, k = _toml_name(f.name)
        v = getattr(fault, f.name)
        if isinstance(v, tuple):
            out[user] = [_exact_user(float(x), k) if k != 1.0 else x for x in v]
        else:
            out[user] = _exact_user(float(v), k) if k != 1.0 else v
    return out


def _scaled(where: str, kind: str, key: str, v: Any, k: float) -> Any:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ParameterError(f"{where} ({kind}): {key} = {v!r} is not allowed; expected a number")
    return v * k


def _vec3(o: str, name: str, v: Any, bound: float) -> None:
    if not (isinstance(v, tuple) and len(v) == 3):
        raise _fail(o, name, v, "3 numbers (sensor axes X_s, Y_s, Z_s)")
    for x in v:
        _number(o, name, x, -bound, bound)


_AXES = ("pan", "tilt")
_AXES_BOTH = ("pan", "tilt", "both")

# =========================================================================================== IMU
#: gyro full scale of the twin's MPU-6050 (FS_SEL 0, thesis sec. 3.3; twin/sensors/imu_params.py)
GYRO_FULL_SCALE_RAD_S = 250.0 * DEG


@register_fault("imu_fifo_overflow")
@dataclass(frozen=True)
class ImuFifoOverflow(Fault):
    """The MCPU does not read the MPU-6050's FIFO for ``duration_s`` (busy: assumption, 0.3 s, e.g. a video
    encoder burst); the FIFO holds 1024 bytes = 85 frames of 12 bytes (RM-MPU-6000A register 116; 0.17 s at 500 Hz)
    and then loses its oldest frames. At the first tick after the stall the MCPU reads the 85 newest frames."""

    LAYER = "imu"
    DETECTED_BY = ("health_imu_gap",)
    duration_s: float = 0.3


@register_fault("imu_chunk_drop")
@dataclass(frozen=True)
class ImuChunkDrop(Fault):
    """The chunks of the ticks in the window are lost (mode "drop": an I2C read error, assumption) or arrive one
    tick late, together with the next one (mode "late"). Default one tick (50 ms)."""

    LAYER = "imu"
    DETECTED_BY = ("health_imu_gap",)
    mode: str = "drop"

    def _check(self, o: str) -> None:
        _choice(o, "mode", self.mode, ("drop", "late"))


@register_fault("imu_stuck")
@dataclass(frozen=True)
class ImuStuck(Fault):
    """Every sample in the window repeats the last one before it (mode "hold": the data registers stop updating,
    a known MPU-6050 failure after an I2C lock-up; assumption) or reads zero (mode "zero": the part reset)."""

    LAYER = "imu"
    DETECTED_BY = ("health_imu_stuck",)
    duration_s: float = 0.2
    mode: str = "hold"

    def _check(self, o: str) -> None:
        _choice(o, "mode", self.mode, ("hold", "zero"))


@register_fault("imu_bias_step")
@dataclass(frozen=True)
class ImuBiasStep(Fault):
    """A gyro zero-rate step in the window, on the sensor axes (X_s, Y_s, Z_s). Assumption: 1 deg/s per axis for
    1 s, 5 % of the MPU-6050's +-20 deg/s initial ZRO tolerance (PS-MPU-6000A sec. 6.1), e.g. after a mechanical
    shock. A yaw error of the integral (1 deg) stays: there is no heading reference (thesis eq. 4.29)."""

    LAYER = "imu"
    DETECTED_BY = ()
    duration_s: float = 1.0
    gyro_bias_rad_s: tuple[float, float, float] = (1.0 * DEG, 1.0 * DEG, 1.0 * DEG)

    def _check(self, o: str) -> None:
        _vec3(o, "gyro_bias_rad_s", self.gyro_bias_rad_s, GYRO_FULL_SCALE_RAD_S)


@register_fault("imu_temperature_ramp")
@dataclass(frozen=True)
class ImuTemperatureRamp(Fault):
    """The die temperature rises at ``rate_c_per_s`` for the first half of the window and falls back in the
    second; the twin's unit's drawn bias tempcos (gyro sigma 0.02 deg/s/C, accel 0.1 mg/C, twin/sensors/
    imu_params.py) turn it into offsets, and TEMP_OUT (registers 65-66), which the MCPU reads every tick, shows it.
    Assumption: 2 C/s (sun on the housing after a cloud), 4 s: +4 C peak."""

    LAYER = "imu"
    DETECTED_BY = ("health_imu_temperature",)
    duration_s: float = 4.0
    rate_c_per_s: float = 2.0

    def _check(self, o: str) -> None:
        _number(o, "rate_c_per_s", self.rate_c_per_s, -100.0, 100.0)


@register_fault("imu_gyro_shock")
@dataclass(frozen=True)
class ImuGyroShock(Fault):
    """A mechanical shock saturates the gyro without a real rotation (MEMS resonance; the MPU-6050 survives
    10000 g, PS-MPU-6000A sec. 6.4, but its output rails): ``rate_rad_s`` is added per sensor axis and the
    registers clip at +-250 deg/s. Assumption: 2000 deg/s on every axis for 20 ms."""

    LAYER = "imu"
    DETECTED_BY = ("health_gyro_saturated",)
    duration_s: float = 0.02
    rate_rad_s: tuple[float, float, float] = (2000.0 * DEG, 2000.0 * DEG, 2000.0 * DEG)

    def _check(self, o: str) -> None:
        _vec3(o, "rate_rad_s", self.rate_rad_s, 1e5)


@register_fault("imu_accel_shock")
@dataclass(frozen=True)
class ImuAccelShock(Fault):
    """Hull slamming seen by the accelerometer only: a half-sine of ``peak_m_s2`` over the window on sensor axis
    ``axis`` (0 = X_s, up when level). Assumption: 3 g for 40 ms (planing-craft slamming peaks of 2-6 g lasting
    tens of ms: Riley, Coats & Haupt 2010, "A methodology for quantifying and characterizing shock in planing craft";
    ISO 12215-5 design vertical accelerations up to ~7 g); the registers clip at +-8 g."""

    LAYER = "imu"
    DETECTED_BY = ("health_accel_shock",)
    duration_s: float = 0.04
    peak_m_s2: float = 3.0 * G0_M_S2
    axis: int = 0

    def _check(self, o: str) -> None:
        _number(o, "peak_m_s2", self.peak_m_s2, -100 * G0_M_S2, 100 * G0_M_S2)
        if self.axis not in (0, 1, 2) or isinstance(self.axis, bool):
            raise _fail(o, "axis", self.axis, "0, 1 or 2 (X_s, Y_s, Z_s)")


# =========================================================================================== encoders
@register_fault("encoder_spike")
@dataclass(frozen=True)
class EncoderSpike(Fault):
    """The reading the MCPU gets is off by ``magnitude_rad`` in the window. Assumption: a flipped bit 10 of the
    14-bit word (2^10 / 2^14 of a turn = 22.5 deg; a serial-link error), for one tick (50 ms)."""

    LAYER = "encoder"
    DETECTED_BY = ("health_encoder_rejected",)
    axis: str = "tilt"
    magnitude_rad: float = 22.5 * DEG

    def _check(self, o: str) -> None:
        _choice(o, "axis", self.axis, _AXES_BOTH)
        _number(o, "magnitude_rad", self.magnitude_rad, -math.pi, math.pi)


@register_fault("encoder_stuck")
@dataclass(frozen=True)
class EncoderStuck(Fault):
    """The reading holds the value it had at the fault's start (assumption: 0.5 s, a frozen serial interface)."""

    LAYER = "encoder"
    DETECTED_BY = ("health_encoder_stuck",)
    duration_s: float = 0.5
    axis: str = "both"

    def _check(self, o: str) -> None:
        _choice(o, "axis", self.axis, _AXES_BOTH)


@register_fault("encoder_missing")
@dataclass(frozen=True)
class EncoderMissing(Fault):
    """No reading (NaN at the controller's input; assumption: 0.5 s, a disconnected cable)."""

    LAYER = "encoder"
    DETECTED_BY = ("health_encoder_missing",)
    duration_s: float = 0.5
    axis: str = "both"

    def _check(self, o: str) -> None:
        _choice(o, "axis", self.axis, _AXES_BOTH)


# =========================================================================================== drive, I2C
@register_fault("drive_obstruction")
@dataclass(frozen=True)
class DriveObstruction(Fault):
    """Something brakes the axis (ice in the bearing, a snagged cable, a hand): a dry friction of ``torque_nm`` on
    the joint, camera side of the belt (MuJoCo's frictionloss on the joint for the window, on top of its own).
    Default 2 N m on tilt for 0.5 s: twice the stepper's holding torque at the axis (0.2 N m x belt ratio 5,
    twin/plant/params.py), so the axis stalls and the rotor slips (lost steps are this fault's effect)."""

    LAYER = "drive"
    DETECTED_BY = ("health_drive_mismatch", "health_drive_residual")
    duration_s: float = 0.5
    axis: str = "tilt"
    torque_nm: float = 2.0

    def _check(self, o: str) -> None:
        _choice(o, "axis", self.axis, _AXES)
        _number(o, "torque_nm", self.torque_nm, 0.0, 1e3)


@register_fault("drive_reset")
@dataclass(frozen=True)
class DriveReset(Fault):
    """The axis' TMC4361A resets (brown-out; assumption): ramp state and registers lost (XACTUAL, VACTUAL and VMAX
    to 0; the rotor stops where it is) and the chip ignores the commands of the window (assumption: 0.1 s)."""

    LAYER = "drive"
    DETECTED_BY = ("health_drive_mismatch", "health_drive_residual")
    duration_s: float = 0.1
    axis: str = "pan"

    def _check(self, o: str) -> None:
        _choice(o, "axis", self.axis, _AXES_BOTH)


@register_fault("i2c_command_lost")
@dataclass(frozen=True)
class I2cCommandLost(Fault):
    """The MCPU's velocity commands of the window never reach the motion controllers, which keep the last
    target (assumption: 0.2 s, four commands)."""

    LAYER = "i2c"
    DETECTED_BY = ("health_drive_mismatch", "health_drive_residual")
    duration_s: float = 0.2


@register_fault("i2c_latency_jitter")
@dataclass(frozen=True)
class I2cLatencyJitter(Fault):
    """Each command of the window arrives up to ``max_extra_s`` later than the nominal latency (uniform, seeded
    from the run's seed: stream "faults/i2c_jitter"; I2C keeps the order). Assumption: 20 ms (clock stretching and
    bus contention), 2 s."""

    LAYER = "i2c"
    DETECTED_BY = ()
    duration_s: float = 2.0
    max_extra_s: float = 0.02

    def _check(self, o: str) -> None:
        _number(o, "max_extra_s", self.max_extra_s, 0.0, 0.045)


# =========================================================================================== controller host
@register_fault("tick_overrun")
@dataclass(frozen=True)
class TickOverrun(Fault):
    """The MCPU's tick overruns: mode "skip" (default): the ticks of the window do not run (no command; the IMU
    samples wait in the FIFO for the next tick); mode "late": their command leaves ``late_s`` late. Default one
    tick."""

    LAYER = "host"
    DETECTED_BY = ("health_tick_late",)
    mode: str = "skip"
    late_s: float = 0.02

    def _check(self, o: str) -> None:
        _choice(o, "mode", self.mode, ("skip", "late"))
        _number(o, "late_s", self.late_s, 0.0, 0.045)


@register_fault("mcpu_restart")
@dataclass(frozen=True)
class McpuRestart(Fault):
    """The controller host restarts: for ``duration_s`` no tick runs (no command: the drives keep the last target),
    then the controller's state is reset (``reset(seed)``) and it runs again. Assumption: 0.2 s (a watchdog reset).
    What survives a restart is the controller's business (its non-volatile store, controllers/core/health.py).

    ``fifo``: the MPU-6050 is a separate chip on the I2C bus, which a watchdog reset of the MCPU does not reset: it
    samples on into its FIFO, which keeps the newest 1024 // 12 = 85 frames (RM-MPU-6000A register 116), and the
    restarted MCPU reads them at its first tick ("kept", default; assumption: the boot code reads the FIFO before
    it re-configures the IMU) or resets the FIFO at boot (USER_CTRL FIFO_RESET, register 106: "reset", the
    downtime's samples lost)."""

    LAYER = "host"
    DETECTED_BY = ("health_restart",)
    duration_s: float = 0.2
    fifo: str = "kept"

    def _check(self, o: str) -> None:
        _choice(o, "fifo", self.fifo, ("kept", "reset"))


# =========================================================================================== base
@register_fault("base_slam")
@dataclass(frozen=True)
class BaseSlam(Fault):
    """A vertical shock of the base (hull slamming): the base drops into the water and is thrown back, its down
    position + A exp(-tau^2 / (2 s^2)), tau from the window's middle, s = duration_s / 12, A = peak_m_s2 s^2, so
    its upward acceleration peaks at ``peak_m_s2`` (scenarios/motion/faults.py) and position and velocity return
    to the sea's. Assumption: 3 g, 0.12 s (s = 10 ms, a ~20 ms main lobe; see :class:`ImuAccelShock` for the
    sources)."""

    LAYER = "base"
    DETECTED_BY = ("health_accel_shock",)
    duration_s: float = 0.12
    peak_m_s2: float = 3.0 * G0_M_S2

    def _check(self, o: str) -> None:
        _number(o, "peak_m_s2", self.peak_m_s2, -100 * G0_M_S2, 100 * G0_M_S2)


@register_fault("base_fast_turn")
@dataclass(frozen=True)
class BaseFastTurn(Fault):
    """The base turns about the vertical faster than the gyro's +-250 deg/s: a minimum-jerk heading change over
    the window whose rate peaks at ``peak_rate_rad_s`` (turn angle = peak rate x duration / 1.875). Assumption:
    300 deg/s, 1 s (160 deg): beyond a boat, within a robot arm or a vehicle; peak angular acceleration
    5.77 x angle / duration^2 = 920 deg/s^2, inside the pan drive's AMAX (20 rad/s^2, twin/plant/params.py).

    ``settled``: the turn is already made before the run starts (the boat on its new heading, the camera's target
    where it was: the post-turn operating point, the campaign's reference for this kind; nothing happens during
    the run, so the fault is never active).
    """

    LAYER = "base"
    DETECTED_BY = ("health_gyro_saturated",)
    duration_s: float = 1.0
    peak_rate_rad_s: float = 300.0 * DEG
    settled: bool = False

    def _check(self, o: str) -> None:
        _number(o, "peak_rate_rad_s", self.peak_rate_rad_s, -100.0, 100.0)
        if not isinstance(self.settled, bool):
            raise ParameterError(f"{o}.settled = {self.settled!r} is not allowed; expected true or false")

    def active(self, t_s: float) -> bool:
        return not self.settled and super().active(t_s)

    def settled_reference(self, scenario: Any) -> Any:
        """The boat already turned (this turn, ``settled``) and the camera built on its target: the pan turned back
        by the heading change, so the reference run starts without a slew."""
        pan0 = (scenario.initial_pan_rad - self.turn_rad + math.pi) % (2.0 * math.pi) - math.pi
        return dataclasses.replace(scenario, initial_pan_rad=pan0, faults=(dataclasses.replace(self, settled=True),))

    @property
    def turn_rad(self) -> float:
        return self.peak_rate_rad_s * self.duration_s / 1.875


def _register_with_the_loader() -> None:
    from scenarios.loader import set_fault_parser
    set_fault_parser(fault_from_table, fault_to_table)


_register_with_the_loader()

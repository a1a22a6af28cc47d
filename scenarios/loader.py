"""Scenario files (TOML): load, validate, list.

A scenario is declared in one file; the built-in ones sit beside this module, and any path works too::

    description = "Patrol boat, sea state 4, beam seas"
    duration_s = 60.0
    seed = 0
    controller = "thesis"          # default controller (the CLI's --controller overrides it)

    [base]                         # base motion: kind + that generator's parameters (degrees allowed here)
    kind = "boat"                  # one of scenarios.motion.base_kinds() (each generator registers its kind)
    sea_state = 4
    wave_heading_deg = 90.0
    # seed = 3                     # optional: pin the sea to this seed; by default the run's seed draws the waves
    start_still_s = 3.0            # optional: at the mean pose for 3 s, then the motion faded in over fade_in_s
    fade_in_s = 5.0
    # [base.vibration]             # optional: hull/engine vibration at the mast top (scenarios/motion/vibration.py)

    [mount]                        # where the camera sits on the base (forward, right, down) [m]
    lever_arm_frd_m = [1.0, 0.0, -3.0]

    [desired]                      # desired camera attitude [deg], held fixed in NED
    roll_deg = 0.0                 # [-180, 180]; pan/tilt cannot roll the camera: it only scores the roll error
    pitch_deg = -5.0               # elevation of the optical axis above the horizon; within the tilt range
    yaw_deg = 0.0                  # azimuth relative to the vessel's heading (the base's mean heading), + to starboard

    [initial]                      # pan/tilt at power-on [deg] (pan from the base's forward axis, + to starboard)
    pan_deg = 0.0                  # default 0: with a desired yaw_deg the camera slews there after calibrating
    tilt_deg = -5.0                # default: the desired pitch_deg

    [experiment]                   # optional: closed-loop joint experiment (scenarios/experiments.py)
    kind = "sine"
    axis = "tilt"

    [eis]                          # optional: the MCPU's electronic image stabilization (controllers/eis/eis.py)
    enabled = true                 # the CLI's --eis turns it on for any scenario
    margin_fraction = 0.1          # crop margin per side; also fps, exposure_s, gyro_latency_s, centering_tau_s ...

    [overrides]                    # any parameter by its SI field path (controllers/core/overrides.py)
    "model.gimbal.camera_com_offset_m" = [0.01, 0.0, 0.0]
    "controller.estimator.kind" = "complementary"

    [calibration]                  # optional: the still base before the scenario for a controller's power-on
    still_s = 30.0                 # self-calibration (default: as long as the controller asks; 0 = none, it then
                                   # calibrates on the scenario's own start; twin/run.py)

Unknown keys anywhere are errors that name the key and list the allowed ones. Two more top-level keys exist for
the files that ``ptz-twin run`` writes beside its results (``scenario.resolved.toml``, :func:`dump`): ``name`` (the
scenario's name in reports; default the file's stem) and a ``[provenance]`` table (what produced the run: package
version, git commit, the source file; informational, ignored on load).

Desired yaw: relative to the vessel's heading, i.e. the base generator's mean heading at t = 0
(``BaseTrajectory.mean_motion``: the boat's mean course, a program's start pose), not to the camera's start-up
heading, so ``[initial] pan_deg`` does not move the target: ``yaw_deg = 90`` looks to starboard whatever the camera
starts at. (The controllers' own yaw starts at 0 at power-on, eq. 4.29; twin/run.py converts.) The gimbal's reach
(tilt within its joint range, twin/plant/params.py GimbalParams) is checked when the run is built, with the
overrides applied; here only the angles' own ranges are.

Seeds: the scenario's ``seed`` (the CLI's ``--seed``/``--seeds``) draws the sea's waves (the boat's stream
``"sea/waves"``, scenarios/seeding.py) as well as the sensors' noise, so ``--seeds 0-19`` is 20 realizations of
the sea state. A ``seed`` key in ``[base]`` of a seeded generator (the boat) pins its realization instead, whatever
the run's seed (then ``--seeds`` varies the sensor noise only).
"""
from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from scenarios.experiments import Experiment
from controllers.core.units import DEG
from controllers.core.validation import ParameterError

SCENARIO_DIR = Path(__file__).resolve().parent
_TOP = {"name", "description", "duration_s", "seed", "controller", "base", "mount", "desired", "initial", "experiment",
        "overrides", "provenance", "eis", "calibration", "faults"}
# The angles' own ranges [deg] (Euler angles of eq. 4.5; pan is endless, so +-360 only rejects garbage). Whether the
# gimbal can reach them (the tilt stops) is checked by twin/run.py against the model's joint range.
_DESIRED_RANGE_DEG = {"roll_deg": (-180.0, 180.0), "pitch_deg": (-90.0, 90.0), "yaw_deg": (-360.0, 360.0)}
_INITIAL_RANGE_DEG = {"pan_deg": (-360.0, 360.0), "tilt_deg": (-90.0, 90.0)}


class ScenarioError(ParameterError):
    """A scenario file or name that cannot be loaded as written."""


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    duration_s: float
    seed: int
    controller: str
    base: dict[str, Any]
    lever_arm_frd_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    desired_euler_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    initial_pan_rad: float = 0.0
    initial_tilt_rad: float = 0.0
    experiment: Experiment | None = None
    overrides: dict[str, Any] = field(default_factory=dict)
    source: str = ""
    #: the [eis] table (controllers/eis/eis.py EisSettings fields + ``enabled``), None without one
    eis: dict[str, Any] | None = None
    calibration_still_s: float | None = None
    #: ``[[faults]]``: validated fault objects (twin/faults/catalogue.py) once the twin has set the parser
    #: (:func:`set_fault_parser`), else the checked tables
    faults: tuple = ()

    def make_base(self, seed: int | None = None):
        """The base trajectory, its random sources drawn under ``seed`` (default: the scenario's seed; a ``seed``
        key in [base] pins it). ``start_still_s`` / ``fade_in_s`` in [base] wrap it in a still start at the mean
        pose and a fade-in of the motion about it (scenarios/motion/fade.py)."""
        from scenarios.motion.registry import make_trajectory
        kind = self.base.get("kind", "still")
        table = {k: v for k, v in self.base.items() if k not in ("kind", "start_still_s", "fade_in_s", "vibration")}
        try:
            base = make_trajectory(kind, table, seed=self.seed if seed is None else seed)
            if "vibration" in self.base:          # hull/engine vibration at the mast top (scenarios/motion/vibration.py)
                from scenarios.motion.vibration import with_vibration
                vib = self.base["vibration"]
                if not isinstance(vib, dict):
                    raise ValueError(f"vibration = {vib!r} is not allowed; expected a table [base.vibration]")
                base = with_vibration(base, vib, self.seed if seed is None else seed)
            if "fade_in_s" in self.base or "start_still_s" in self.base:
                from scenarios.motion.fade import FadeIn
                base = FadeIn(base, self.base.get("start_still_s", 0.0), self.base.get("fade_in_s", 1.0))
            return base
        except ValueError as e:
            raise ScenarioError(f"{self.source or self.name}: [base] {_in_degrees(str(e), self.base)}") from None

    @property
    def settle_s(self) -> float:
        """Time excluded from the statistics: the still start and the fade-in of the base motion (a robot arm's
        ``start_dwell_s`` counts as a still start)."""
        return (float(self.base.get("start_still_s", 0.0)) + float(self.base.get("fade_in_s", 0.0))
                + float(self.base.get("start_dwell_s", 0.0)))


#: ``[[faults]]`` tables -> fault objects: set by twin/faults/catalogue.py on import (scenarios never import the
#: twin, pyproject's import contracts); without it the tables are only checked for their shape here.
_fault_parser = None
_fault_dumper = None


def set_fault_parser(fn, dumper=None) -> None:
    """``fn(table, where) -> fault``; raises a ParameterError that names ``where`` and the key. ``dumper(fault) ->
    table``: the inverse, in the file's units (:func:`dump` writes it)."""
    global _fault_parser, _fault_dumper
    _fault_parser, _fault_dumper = fn, dumper


def _parse_faults(where: str, faults: Any) -> tuple:
    """``[[faults]]``: a list of tables, each with ``kind``, ``start_s``, ``duration_s`` and its kind's keys (user
    units: *_deg, *_dps, *_g, *_s). Errors name the file, the entry's index and the key."""
    if not isinstance(faults, list):
        raise ScenarioError(f"{where}: faults must be a list of [[faults]] tables, got {faults!r}")
    out = []
    for i, table in enumerate(faults):
        w = f"{where}: [[faults]] #{i}"
        if not isinstance(table, dict):
            raise ScenarioError(f"{w}: expected a table with kind, start_s, duration_s, ...; got {table!r}")
        if not isinstance(table.get("kind"), str):
            raise ScenarioError(f"{w}: missing or non-text key 'kind'")
        for key in ("start_s", "duration_s"):
            if key in table:
                v = _num(f"{w} {key}", table[key])
                if v < 0:
                    raise ScenarioError(f"{w}: {key} = {v!r} is not allowed; expected >= 0 s")
        if _fault_parser is None:
            out.append(dict(table))
            continue
        try:
            out.append(_fault_parser(table, w))
        except ParameterError as e:
            raise ScenarioError(str(e)) from None
    return tuple(out)


_RAD_FIELD = re.compile(r"(?:\w+\.)?(\w+) = (\S+) is not allowed; expected (.*)$")
_RAD_RANGE = re.compile(r"([\[(])([-+0-9.eE]+), ([-+0-9.eE]+)([\])]) rad\b")


def _in_degrees(message: str, table: dict[str, Any]) -> str:
    """A generator's error about ``Owner.x_rad = v`` rephrased for the file: ``x_deg = <the file's value>`` and its
    range in degrees, when the file gave the value in degrees (scenarios/motion/params.py: ``*_deg`` keys)."""
    m = _RAD_FIELD.search(message)
    if not m:
        return message
    parts = m.group(1).split("_")
    if "rad" not in parts:
        return message
    parts[parts.index("rad")] = "deg"
    key = "_".join(parts)
    if key not in table:
        return message
    allowed = _RAD_RANGE.sub(lambda r: f"{r.group(1)}{float(r.group(2)) / DEG:g}, {float(r.group(3)) / DEG:g}"
                                       f"{r.group(4)} deg", m.group(3))
    return f"{key} = {table[key]!r} is not allowed; expected {allowed}"


def _check_keys(where: str, d: dict, allowed: set[str]) -> None:
    unknown = sorted(set(d) - allowed)
    if unknown:
        raise ScenarioError(f"{where}: unknown key {unknown[0]!r}; allowed keys: {', '.join(sorted(allowed))}")


def _num(where: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ScenarioError(f"{where} = {v!r} is not allowed; expected a finite number")
    return float(v)


def _angle_deg(where: str, v: Any, lo_hi: tuple[float, float]) -> float:
    x = _num(where, v)
    lo, hi = lo_hi
    if not lo <= x <= hi:
        raise ScenarioError(f"{where} = {v!r} is not allowed; expected an angle in [{lo:g}, {hi:g}] deg")
    return x


def parse(data: dict[str, Any], name: str, source: str = "") -> Scenario:
    _check_keys(name, data, _TOP)
    if "name" in data:
        if not isinstance(data["name"], str) or not data["name"].strip():
            raise ScenarioError(f"{name}: name = {data['name']!r} is not allowed; expected a non-empty string")
        name = data["name"]
    if not isinstance(data.get("provenance", {}), dict):
        raise ScenarioError(f"{name}: [provenance] must be a table (it is informational and ignored on load)")
    duration = _num(f"{name}: duration_s", data.get("duration_s", 30.0))
    if duration <= 0:
        raise ScenarioError(f"{name}: duration_s = {duration} is not allowed; expected > 0")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ScenarioError(f"{name}: seed = {seed!r} is not allowed; expected an integer >= 0")
    base = dict(data.get("base", {"kind": "still"}))
    from scenarios.motion.registry import base_kinds
    if base.get("kind", "still") not in base_kinds():
        raise ScenarioError(f"{name}: [base] kind = {base.get('kind')!r} is not allowed; expected one of "
                            f"{', '.join(base_kinds())}")
    mount = data.get("mount", {})
    _check_keys(f"{name}: [mount]", mount, {"lever_arm_frd_m"})
    lever = mount.get("lever_arm_frd_m", [0.0, 0.0, 0.0])
    if not isinstance(lever, list) or len(lever) != 3:
        raise ScenarioError(f"{name}: [mount] lever_arm_frd_m = {lever!r} is not allowed; expected [fwd, right, down]")
    desired = data.get("desired", {})
    _check_keys(f"{name}: [desired]", desired, {"roll_deg", "pitch_deg", "yaw_deg"})
    where = source or name          # errors name the file when there is one
    des_deg = {k: _angle_deg(f"{where}: [desired] {k}", desired.get(k, 0.0), r) for k, r in _DESIRED_RANGE_DEG.items()}
    des = tuple(des_deg[k] * DEG for k in ("roll_deg", "pitch_deg", "yaw_deg"))
    initial = data.get("initial", {})
    _check_keys(f"{name}: [initial]", initial, {"pan_deg", "tilt_deg"})
    exp = None
    if "experiment" in data:
        try:
            exp = Experiment.from_dict(data["experiment"])
        except (ValueError, TypeError) as e:
            raise ScenarioError(f"{name}: [experiment] {e}") from None
    pan0 = _angle_deg(f"{where}: [initial] pan_deg", initial.get("pan_deg", 0.0),
                      _INITIAL_RANGE_DEG["pan_deg"]) * DEG
    tilt0 = _angle_deg(f"{where}: [initial] tilt_deg", initial.get("tilt_deg", des_deg["pitch_deg"]),
                       _INITIAL_RANGE_DEG["tilt_deg"]) * DEG
    if exp is not None and "initial" not in data:
        pan0, tilt0 = exp.initial_angles_rad()
    overrides = data.get("overrides", {})
    if not isinstance(overrides, dict):
        raise ScenarioError(f"{name}: [overrides] must be a table of \"dotted.key\" = value")
    from controllers.core.overrides import flatten
    eis = _eis_table(name, data["eis"]) if "eis" in data else None
    controller = data.get("controller", "pid-joint" if exp is not None else "thesis")
    cal = data.get("calibration", {})
    if not isinstance(cal, dict):
        raise ScenarioError(f"{name}: [calibration] must be a table")
    _check_keys(f"{name}: [calibration]", cal, {"still_s"})
    cal_still = None
    if "still_s" in cal:
        cal_still = _num(f"{name}: [calibration] still_s", cal["still_s"])
        if not 0.0 <= cal_still <= 3600.0:
            raise ScenarioError(f"{name}: [calibration] still_s = {cal_still} is not allowed; expected 0 ... 3600 s")
    return Scenario(name=name, description=str(data.get("description", "")), duration_s=duration, seed=seed,
                    controller=str(controller), base=base, lever_arm_frd_m=tuple(_num("lever", x) for x in lever),
                    desired_euler_rad=des, initial_pan_rad=pan0, initial_tilt_rad=tilt0, experiment=exp,
                    overrides=flatten(overrides), source=source, eis=eis,
                    calibration_still_s=cal_still, faults=_parse_faults(source or name, data.get("faults", [])))


#: the [eis] keys: ``enabled`` and the EisSettings fields a scenario may set (the target is [desired])
EIS_KEYS = {"enabled", "fps", "frame_offset_s", "margin_fraction", "exposure_s", "gyro_latency_s", "gyro_delay_s",
            "extrapolate", "rotate_crop", "centering_tau_s"}


def _eis_table(name: str, table: Any) -> dict[str, Any]:
    """The [eis] table, checked now (unknown keys, and the values through EisSettings' own validation)."""
    if not isinstance(table, dict):
        raise ScenarioError(f"{name}: [eis] must be a table, e.g. enabled = true, margin_fraction = 0.1")
    _check_keys(f"{name}: [eis]", table, EIS_KEYS)
    if not isinstance(table.get("enabled", True), bool):
        raise ScenarioError(f"{name}: [eis] enabled = {table['enabled']!r} is not allowed; expected true or false")
    from controllers.eis import EisSettings
    try:
        EisSettings(**{k: v for k, v in table.items() if k != "enabled"})
    except (ValueError, TypeError) as e:
        raise ScenarioError(f"{name}: [eis] {e}") from None
    return dict(table)


def exact_deg(angle_rad: float) -> float:
    """The degrees that give back exactly ``angle_rad`` when read (``deg * DEG``, as :func:`parse` does): the
    shortest decimal near ``angle_rad / DEG`` that round-trips bit for bit (-60, not -59.99999999999999), else the
    nearest float that does (a few ulps away at most)."""
    d = float(angle_rad) / DEG
    for digits in range(16):
        c = round(d, digits)
        if c * DEG == angle_rad:
            return c + 0.0          # no -0.0
    if d * DEG == angle_rad:
        return d
    up = down = d
    for _ in range(16):
        up, down = math.nextafter(up, math.inf), math.nextafter(down, -math.inf)
        for c in (up, down):
            if c * DEG == angle_rad:
                return c
    return d


def dump(s: Scenario, provenance: dict[str, Any] | None = None) -> dict[str, Any]:
    """The scenario as a TOML-ready table that :func:`parse` reads back to an equal Scenario (every default made
    explicit, the overrides merged, angles in degrees that round-trip exactly); ``provenance`` is stored as the
    informational ``[provenance]`` table."""
    out: dict[str, Any] = {"name": s.name, "description": s.description, "duration_s": float(s.duration_s),
                           "seed": int(s.seed), "controller": s.controller, "base": dict(s.base),
                           "mount": {"lever_arm_frd_m": [float(x) for x in s.lever_arm_frd_m]},
                           "desired": {k: exact_deg(v) for k, v in zip(("roll_deg", "pitch_deg", "yaw_deg"),
                                                                       s.desired_euler_rad)},
                           "initial": {"pan_deg": exact_deg(s.initial_pan_rad), "tilt_deg": exact_deg(s.initial_tilt_rad)}}
    if s.experiment is not None:
        out["experiment"] = dataclasses.asdict(s.experiment)
    if s.overrides:
        out["overrides"] = {k: list(v) if isinstance(v, tuple) else v for k, v in s.overrides.items()}
    if s.eis is not None:
        out["eis"] = dict(s.eis)
    if s.calibration_still_s is not None:
        out["calibration"] = {"still_s": float(s.calibration_still_s)}
    if s.faults:
        # the [[faults]] tables in the file's units (*_deg, *_dps, *_g: the catalogue's dumper, exact round trip)
        if _fault_dumper is not None or all(isinstance(f, dict) for f in s.faults):
            out["faults"] = [dict(f) if isinstance(f, dict) else _fault_dumper(f) for f in s.faults]
        else:
            provenance = {**(provenance or {}), "faults_not_reproduced": [f.describe() for f in s.faults]}
    if provenance:
        out["provenance"] = provenance
    return out


def builtin_names() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def load(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name, or a TOML file by path."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        if p.is_dir():
            raise ScenarioError(f"scenario file {str(p)!r} is a folder; expected a .toml file")
        if not p.is_file():
            raise ScenarioError(f"scenario file {str(p)!r} does not exist")
    else:
        p = SCENARIO_DIR / f"{name_or_path}.toml"
        if not p.is_file():
            raise ScenarioError(f"unknown scenario {str(name_or_path)!r}; built-in scenarios: {', '.join(builtin_names())}"
                                " (or give a path to a .toml file)")
    try:
        data = tomllib.loads(p.read_text())
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(f"cannot read scenario file {str(p)!r}: {e}") from None
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"scenario file {str(p)!r} is not valid TOML: {e}") from None
    scenario = parse(data, p.stem, str(p))
    scenario.make_base()          # validate the base table now, not mid-run
    return scenario

"""Sweep and tune specs: frozen, validated, loaded from TOML; every error names the file and the key.

A sweep (``ptz-twin sweep SPEC.toml``) is scenarios x controllers x configurations x seeds, where the
configurations are the full cross product of ``[grid]`` (dotted ``--set`` keys -> lists of values) times
``[random].samples`` random draws of ``[random.params]``::

    description = "The thesis' stack and its feed-forward variant at three sea states"
    scenarios = ["boat-ss2-quartering", "boat-abeam", "boat-ss6-head"]   # built-in names or .toml paths (relative
    controllers = ["thesis", "thesis-ff"]                                 #   to this file)
    seeds = "0-4"                      # or a list [0, 1, 2]
    duration_s = 30.0                  # optional: default each scenario's own
    metrics = ["los_error_deg.rms", "image_motion_px.tele.rms"]        # optional: the summary's and plots' columns

    [overrides]                        # optional: applied to every run
    "controller.estimator.kind" = "complementary"

    [grid]                             # optional: the full cross product
    "model.drive.command_latency_s" = [0.004, 0.008, 0.016]

    [random]                           # optional: random configurations (drawn once, seeded)
    samples = 8
    seed = 0
    [random.params]
    "controller.pan_pid.gains.k_rad_s_per_rad" = {low = 2.0, high = 20.0, log = true}
    "controller.estimator.kind" = {choices = ["kalman", "complementary"]}

A tune (``ptz-twin tune SPEC.toml``) searches ``[params]`` (same range tables) for the lowest ``[cost]`` over
scenarios x seeds, then compares the best against the hand design (the spec without ``[params]``) on
``holdout_seeds``::

    scenarios = ["shakespear", "boat-abeam"]
    controller = "thesis"
    seeds = [10, 11]                   # the tuning seeds
    holdout_seeds = "0-4"              # the held-out seeds of the final comparison (disjoint from seeds)
    duration_s = 20.0
    trials = 40
    sampler_seed = 0                   # Optuna's TPE sampler seed

    [params]
    "controller.pan_pid.gains.k_rad_s_per_rad" = {low = 1.0, high = 40.0, log = true}

    [cost]                             # metric key -> weight (absolute), or {weight, relative = true}: divided by
    "image_motion_px.tele.rms" = {weight = 1.0, relative = true}   # the hand design's value on the same run
    "pan.lost_steps" = 0.01

The cost of one configuration is the mean over its runs of sum(weight * term). Metric keys are the dotted keys of
``metrics.json`` (README "Metrics") plus ``saturated_fraction.pan`` / ``.tilt`` (twin/sweep/runner.py): a sweep's
``metrics`` and a tune's ``[cost]`` keys are checked against the names the spec's runs produce
(twin/evaluation/metrics.py ``run_metric_names``) before anything runs, and so is the duration against each
scenario's statistics window (a run that ends before it opens has no statistics).
"""
from __future__ import annotations

import difflib
import itertools
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controllers.core.validation import ParameterError

#: the summary's and plots' columns when a sweep names none.
DEFAULT_METRICS = ("los_error_deg.rms", "los_jitter_deg.rms", "image_motion_px.tele.rms", "attenuation_db")

_SWEEP_KEYS = ("description", "scenarios", "controllers", "seeds", "duration_s", "metrics", "overrides", "grid",
               "random")
_RANDOM_KEYS = ("samples", "seed", "params")
_TUNE_KEYS = ("description", "scenarios", "controller", "seeds", "holdout_seeds", "duration_s", "trials",
              "sampler_seed", "overrides", "params", "cost")
_RANGE_KEYS = ("low", "high", "log", "int", "choices")
_COST_KEYS = ("weight", "relative")


class SpecError(ParameterError):
    """A sweep or tune spec that cannot be used as written (the message names the file and the key)."""


def _fail(path: Path | str, key: str, value: Any, expected: str) -> SpecError:
    return SpecError(f"{path}: {key} = {value!r} is not allowed; expected {expected}")


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


@dataclass(frozen=True)
class Range:
    """A parameter's search range: ``choices`` (a list), or ``low``..``high`` (``log``: log-uniform; ``int``:
    integers only, inclusive)."""

    key: str
    low: float | None = None
    high: float | None = None
    log: bool = False
    integer: bool = False
    choices: tuple[Any, ...] = ()

    def draw(self, rng: np.random.Generator) -> Any:
        """One random value (a sweep's [random] sampling)."""
        if self.choices:
            return self.choices[int(rng.integers(len(self.choices)))]
        if self.integer:
            if self.log:
                return int(round(math.exp(rng.uniform(math.log(self.low), math.log(self.high)))))
            return int(rng.integers(int(self.low), int(self.high) + 1))
        if self.log:
            return float(math.exp(rng.uniform(math.log(self.low), math.log(self.high))))
        return float(rng.uniform(self.low, self.high))

    def extremes(self) -> list[Any]:
        """The values the up-front check tries (every choice, or both ends)."""
        if self.choices:
            return list(self.choices)
        return [int(self.low), int(self.high)] if self.integer else [float(self.low), float(self.high)]


def _range(path: Path, where: str, key: str, v: Any) -> Range:
    name = f"{where}.{_q(key)}"
    if not isinstance(v, dict):
        raise _fail(path, name, v, "a table {low = .., high = .., log = false, int = false} or {choices = [..]}")
    unknown = sorted(set(v) - set(_RANGE_KEYS))
    if unknown:
        raise SpecError(f"{path}: unknown key {name}.{unknown[0]}; allowed: {', '.join(_RANGE_KEYS)}")
    if "choices" in v:
        if set(v) != {"choices"}:
            raise SpecError(f"{path}: {name}: choices goes alone (no low/high/log/int beside it)")
        c = v["choices"]
        if not isinstance(c, list) or not c:
            raise _fail(path, f"{name}.choices", c, "a non-empty list of values")
        return Range(key, choices=tuple(tuple(x) if isinstance(x, list) else x for x in c))
    for k in ("low", "high"):
        if k not in v:
            raise SpecError(f"{path}: {name}.{k} is missing; expected {{low = .., high = ..}} or {{choices = [..]}}")
        if not _is_num(v[k]):
            raise _fail(path, f"{name}.{k}", v[k], "a finite number")
    lo, hi = float(v["low"]), float(v["high"])
    log, integer = v.get("log", False), v.get("int", False)
    for k, b in (("log", log), ("int", integer)):
        if not isinstance(b, bool):
            raise _fail(path, f"{name}.{k}", b, "true or false")
    if not lo < hi:
        raise _fail(path, f"{name}.high", v["high"], f"a number > low = {v['low']!r}")
    if log and lo <= 0:
        raise _fail(path, f"{name}.low", v["low"], "a number > 0 (log = true)")
    if integer and not (float(lo).is_integer() and float(hi).is_integer()):
        raise _fail(path, f"{name}.low/high", (v["low"], v["high"]), "integers (int = true)")
    return Range(key, lo, hi, log, integer)


def _q(key: str) -> str:
    """A dotted key as TOML writes it in a table: quoted."""
    return f'"{key}"'


def _check_keys(path: Path, doc: dict, allowed: tuple[str, ...], where: str = "") -> None:
    for k in doc:
        if k not in allowed:
            raise SpecError(f"{path}: unknown key {where}{k}; allowed: {', '.join(allowed)}")


def _seeds(path: Path, key: str, v: Any) -> tuple[int, ...]:
    form = 'a list of distinct integers >= 0 ([0, 1, 2]) or a range "A-B" with 0 <= A <= B ("0-4")'
    if isinstance(v, str):
        a, sep, b = v.partition("-")
        if not (sep and a.strip().isdigit() and b.strip().isdigit() and int(a) <= int(b)):
            raise _fail(path, key, v, form)
        return tuple(range(int(a), int(b) + 1))
    if (not isinstance(v, list) or not v or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in v)
            or len(set(v)) != len(v)):
        raise _fail(path, key, v, form)
    return tuple(v)


def _scenarios(path: Path, v: Any) -> tuple[str, ...]:
    """Built-in names as they are; .toml paths resolved against the spec's folder; each one loads."""
    from scenarios.loader import ScenarioError, load
    if not isinstance(v, list) or not v or any(not isinstance(s, str) or not s for s in v):
        raise _fail(path, "scenarios", v, "a non-empty list of scenario names or .toml paths")
    out = []
    for i, s in enumerate(v):
        ref = str((path.parent / s).resolve()) if s.endswith(".toml") else s
        try:
            load(ref)
        except ScenarioError as e:
            raise SpecError(f"{path}: scenarios[{i}] = {s!r}: {' '.join(str(e).split())}") from None
        out.append(ref)
    if len(set(out)) != len(out):
        raise _fail(path, "scenarios", v, "each scenario once")
    return tuple(out)


def _controller_names(path: Path, key: str, v: list) -> tuple[str, ...]:
    from twin.run import controllers
    known = controllers()
    for i, c in enumerate(v):
        if c not in known:
            raise SpecError(f"{path}: {key}[{i}] = {c!r} is not a registered controller; available: "
                            f"{', '.join(known)}")
    if len(set(v)) != len(v):
        raise _fail(path, key, v, "each controller once")
    return tuple(v)


def _duration(path: Path, v: Any) -> float | None:
    if v is None:
        return None
    if not (_is_num(v) and v > 0):
        raise _fail(path, "duration_s", v, "a finite number of seconds > 0")
    return float(v)


def _table(path: Path, doc: dict, key: str) -> dict:
    v = doc.get(key, {})
    if not isinstance(v, dict):
        raise _fail(path, key, v, f"a table [{key}] of dotted keys")
    return v


def _overrides(path: Path, doc: dict) -> tuple[tuple[str, Any], ...]:
    return tuple(_table(path, doc, "overrides").items())


def _read(path: str | Path) -> tuple[Path, dict]:
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise SpecError(f"{p}: cannot read the spec ({e.strerror})") from None
    try:
        return p, tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SpecError(f"{p}: not valid TOML ({e})") from None


def _try_config(path: Path, scenario: str, controller: str, overrides: dict[str, Any], where: str) -> Any:
    """The overrides build this scenario's twin and controller (before anything runs): unknown keys, wrong types
    and values the dataclasses refuse are errors naming the file and the table. Returns the controller (None for
    the oracle, which is built inside a run only)."""
    from scenarios.loader import load
    from twin.run import make_controller, twin_config
    s = load(scenario)
    merged = {**s.overrides, **overrides}
    twin_o = {k: v for k, v in merged.items() if not k.startswith("controller.")}
    ctrl_o = {k[len("controller."):]: v for k, v in merged.items() if k.startswith("controller.")}
    try:
        cfg = twin_config(s, twin_o)
        if controller != "oracle":           # the oracle reads the twin's truth: it is built inside a run only
            return make_controller(controller, s, ctrl_o, s.experiment.desired_euler if s.experiment else None,
                                   period_s=cfg.model.loop.controller_dt_s, drive=cfg.model.drive)
    except ParameterError as e:
        raise SpecError(f"{path}: {where}: {' '.join(str(e).split())}") from None
    return None


#: the shortest statistics window a sweep or tune accepts [s]: 20 controller ticks, 30 video frames (a shorter one
#: has few samples, none at all for the image motion or the tracking error when it is a few ticks long)
MIN_STATISTICS_S = 1.0


def statistics_window(scenario: str, controller: Any, duration_s: float) -> tuple[float, float, str]:
    """(when a run's statistics window opens [s, on the scenario's clock], the shortest duration that leaves a
    window of ``MIN_STATISTICS_S`` [s], what the start-up before the controller's is) for this scenario and
    controller object (None: no power-on calibration), as twin/run.py sets the window: after the base's start-up
    ([base] start_still_s + fade_in_s + start_dwell_s) or a power-on calibration that runs inside the scenario,
    whichever ends later, plus the controller's start-up, min(DEFAULT_TRANSIENT_S, duration / 4)."""
    from scenarios.loader import load
    from twin.evaluation.metrics import DEFAULT_TRANSIENT_S as D
    s = load(scenario)
    need = float(getattr(controller, "power_on_still_s", 0.0) or 0.0)
    pre = need if s.calibration_still_s is None else float(s.calibration_still_s)
    if not (need > 0.0 and pre > 0.0 and s.experiment is None):
        pre = 0.0                                  # no still phase before the scenario (twin/run.py StillFirst)
    base_keys = [f"{k} = {s.base[k]:g} s" for k in ("start_still_s", "fade_in_s", "start_dwell_s") if k in s.base]
    why = (f"the base's {s.settle_s:g} s start-up ([base] {' + '.join(base_keys)})" if base_keys
           else "no base start-up")
    start = s.settle_s
    if need - pre > start:
        start = need - pre
        why = (f"the controller's {need:g} s power-on calibration"
               + (f" ({pre:g} s of it on the still base before the scenario)" if pre else ""))
    opens = start + min(D, duration_s / 4.0)
    w = MIN_STATISTICS_S            # the root of d - start - min(D, d / 4) = w
    minimum = start + D + w if start + w >= 3.0 * D else 4.0 * (start + w) / 3.0
    return opens, minimum, why


def _check_duration(path: Path, scenario: str, controller: Any, duration_s: float | None, where: str) -> None:
    """A duration whose runs would end before (or just after) the statistics window opens is an error (every
    statistic would be None, or rest on a handful of samples): one line with the scenario's start-up and the
    shortest duration."""
    from scenarios.loader import load
    from twin.evaluation.metrics import DEFAULT_TRANSIENT_S as D
    s = load(scenario)
    dur = float(duration_s if duration_s is not None else s.duration_s)
    opens, minimum, why = statistics_window(scenario, controller, dur)
    if dur - opens >= MIN_STATISTICS_S - 1e-9:
        return
    key = "duration_s" if duration_s is not None else (f"duration_s (not set: {s.name}'s own duration_s = {dur:g} "
                                                        f"in {s.source or s.name})")
    raise SpecError(f"{path}: {key} = {dur:g} is too short for {s.name}{where}: its statistics window opens at "
                    f"{opens:g} s, after {why} and the controller's start-up of min({D:g} s, duration_s / 4) = "
                    f"{min(D, dur / 4.0):g} s; expected duration_s >= {minimum:g} s (a statistics window of at least "
                    f"{MIN_STATISTICS_S:g} s)")


def _metric_names(scenarios: tuple[str, ...], controllers: tuple[str, ...]) -> set[str]:
    """Every name a run of these scenarios and controllers has a column for (twin/evaluation/metrics.py
    ``run_metric_names``: the experiment's, the hold baseline's and the EIS's where they apply) plus the sweep's
    own ``saturated_fraction.pan`` / ``.tilt``."""
    from scenarios.loader import load
    from twin.evaluation.metrics import run_metric_names
    from twin.run import _needs_baseline, eis_settings
    out = {"saturated_fraction.pan", "saturated_fraction.tilt"}
    for sc in scenarios:
        s = load(sc)
        exp = s.experiment.meta() if s.experiment else None
        eis = eis_settings(s, None, {}) is not None
        for c in controllers:
            out |= set(run_metric_names(experiment=exp, baseline=_needs_baseline(s, c), eis=eis))
    return out


def _check_metric(path: Path, where: str, key: str, valid: set[str]) -> None:
    if key in valid:
        return
    near = difflib.get_close_matches(key, sorted(valid), n=3, cutoff=0.6)
    hint = (f"nearest: {', '.join(near)}" if near else
            "e.g. los_error_deg.rms, image_motion_px.tele.rms, attenuation_db")
    raise SpecError(f"{path}: {where} is not a metric of a run of this spec; {hint} (the names: docs/sweeps.md "
                    "\"The output folder\", results.parquet's columns)")


def _where(sources: dict[str, str], config: dict[str, Any]) -> str:
    tables = sorted({sources[k] for k in config if k in sources})
    shown = ", ".join(f"{k} = {v!r}" for k, v in config.items())
    return f"{' / '.join(tables) or '[overrides]'} ({shown})" if shown else "the scenario's own parameters"


@dataclass(frozen=True)
class SweepSpec:
    path: str
    scenarios: tuple[str, ...]
    controllers: tuple[str, ...]
    seeds: tuple[int, ...]
    duration_s: float | None = None
    description: str = ""
    metrics: tuple[str, ...] = DEFAULT_METRICS
    overrides: tuple[tuple[str, Any], ...] = ()
    grid: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    samples: int = 0
    sample_seed: int = 0
    sample_params: tuple[Range, ...] = field(default_factory=tuple)

    @property
    def varied(self) -> tuple[str, ...]:
        """The keys that differ between configurations (the results' ``param.*`` columns)."""
        return tuple(k for k, _ in self.grid) + tuple(r.key for r in self.sample_params)

    def configurations(self) -> list[dict[str, Any]]:
        """Every configuration's overrides (fixed ``[overrides]`` first, then its grid point and random draw)."""
        keys = [k for k, _ in self.grid]
        points = [dict(zip(keys, combo)) for combo in itertools.product(*(vals for _, vals in self.grid))]
        if self.samples:
            rng = np.random.default_rng(self.sample_seed)
            draws = [{r.key: r.draw(rng) for r in self.sample_params} for _ in range(self.samples)]
            points = [{**p, **d} for p in points for d in draws]
        return [{**dict(self.overrides), **p} for p in points]


def load_sweep(path: str | Path, check: bool = True) -> SweepSpec:
    """Read and validate a sweep spec; ``check`` also builds every configuration's twin and controller."""
    p, doc = _read(path)
    _check_keys(p, doc, _SWEEP_KEYS)
    for k in ("scenarios", "controllers", "seeds"):
        if k not in doc:
            raise SpecError(f"{p}: {k} is missing; a sweep needs scenarios, controllers and seeds")
    desc = doc.get("description", "")
    if not isinstance(desc, str):
        raise _fail(p, "description", desc, "a string")
    ctrl = doc["controllers"]
    if not isinstance(ctrl, list) or not ctrl or any(not isinstance(c, str) for c in ctrl):
        raise _fail(p, "controllers", ctrl, "a non-empty list of controller names")
    metrics = doc.get("metrics", list(DEFAULT_METRICS))
    if not isinstance(metrics, list) or not metrics or any(not isinstance(m, str) or not m for m in metrics):
        raise _fail(p, "metrics", metrics, "a non-empty list of dotted metric keys (e.g. \"los_error_deg.rms\")")
    grid = []
    for k, vals in _table(p, doc, "grid").items():
        if not isinstance(vals, list) or not vals:
            raise _fail(p, f"grid.{_q(k)}", vals, "a non-empty list of values")
        grid.append((k, tuple(tuple(v) if isinstance(v, list) else v for v in vals)))
    rnd = _table(p, doc, "random")
    _check_keys(p, rnd, _RANDOM_KEYS, "random.")
    samples, sample_seed = rnd.get("samples", 0), rnd.get("seed", 0)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 0:
        raise _fail(p, "random.samples", samples, "an integer >= 0")
    if isinstance(sample_seed, bool) or not isinstance(sample_seed, int) or sample_seed < 0:
        raise _fail(p, "random.seed", sample_seed, "an integer >= 0")
    params = rnd.get("params", {})
    if not isinstance(params, dict):
        raise _fail(p, "random.params", params, "a table of dotted keys -> ranges")
    ranges = tuple(_range(p, "random.params", k, v) for k, v in params.items())
    if samples and not ranges:
        raise SpecError(f"{p}: random.samples = {samples} but random.params is empty; name the parameters to draw")
    if ranges and not samples:
        raise SpecError(f"{p}: random.params given but random.samples is missing or 0; expected samples >= 1")
    overrides = _overrides(p, doc)
    both = set(dict(overrides)) & ({k for k, _ in grid} | {r.key for r in ranges})
    grid_random = {k for k, _ in grid} & {r.key for r in ranges}
    for k in sorted(both | grid_random):
        raise SpecError(f"{p}: {k!r} is set in more than one of [overrides], [grid], [random.params]; "
                        "expected each key in one table")
    spec = SweepSpec(path=str(p), scenarios=_scenarios(p, doc["scenarios"]),
                     controllers=_controller_names(p, "controllers", ctrl), seeds=_seeds(p, "seeds", doc["seeds"]),
                     duration_s=_duration(p, doc.get("duration_s")), description=desc, metrics=tuple(metrics),
                     overrides=overrides, grid=tuple(grid), samples=samples, sample_seed=sample_seed,
                     sample_params=ranges)
    valid = _metric_names(spec.scenarios, spec.controllers)
    for i, m in enumerate(spec.metrics):
        _check_metric(p, f"metrics[{i}] = {m!r}", m, valid)
    if check:
        sources = {**{k: "[overrides]" for k, _ in overrides}, **{k: "[grid]" for k, _ in grid},
                   **{r.key: "[random.params]" for r in ranges}}
        for k, v in overrides:      # one key at a time first: the message names the key's table
            for s in spec.scenarios:
                for c in spec.controllers:
                    if c != "hold" or not k.startswith("controller."):
                        _try_config(p, s, c, {k: v}, f"[overrides] {_q(k)}")
        for config in spec.configurations():
            for s in spec.scenarios:
                for c in spec.controllers:
                    cfg = {k: v for k, v in config.items() if c != "hold" or not k.startswith("controller.")}
                    ctrl = _try_config(p, s, c, cfg, _where(sources, cfg))
                    _check_duration(p, s, ctrl, spec.duration_s, f" with {c}")
    return spec


@dataclass(frozen=True)
class CostTerm:
    """``weight`` x the metric ``key`` of a run; ``relative``: divided by the hand design's value on that run."""

    key: str
    weight: float
    relative: bool = False


@dataclass(frozen=True)
class TuneSpec:
    path: str
    scenarios: tuple[str, ...]
    controller: str
    seeds: tuple[int, ...]
    params: tuple[Range, ...]
    cost: tuple[CostTerm, ...]
    holdout_seeds: tuple[int, ...] = ()
    duration_s: float | None = None
    trials: int = 40
    sampler_seed: int = 0
    description: str = ""
    overrides: tuple[tuple[str, Any], ...] = ()

    @property
    def relative(self) -> bool:
        return any(t.relative for t in self.cost)


def load_tune(path: str | Path, check: bool = True) -> TuneSpec:
    p, doc = _read(path)
    _check_keys(p, doc, _TUNE_KEYS)
    for k in ("scenarios", "controller", "seeds", "params", "cost"):
        if k not in doc:
            raise SpecError(f"{p}: {k} is missing; a tune spec needs scenarios, controller, seeds, [params], [cost]")
    desc = doc.get("description", "")
    if not isinstance(desc, str):
        raise _fail(p, "description", desc, "a string")
    ctrl = doc["controller"]
    if not isinstance(ctrl, str):
        raise _fail(p, "controller", ctrl, "one controller name")
    if ctrl == "oracle":
        raise _fail(p, "controller", ctrl, "a controller with parameters to tune (the oracle has none)")
    for k, lo in (("trials", 1), ("sampler_seed", 0)):
        v = doc.get(k, 40 if k == "trials" else 0)
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            raise _fail(p, k, v, f"an integer >= {lo}")
    seeds = _seeds(p, "seeds", doc["seeds"])
    holdout = _seeds(p, "holdout_seeds", doc["holdout_seeds"]) if "holdout_seeds" in doc else ()
    if set(seeds) & set(holdout):
        raise _fail(p, "holdout_seeds", doc["holdout_seeds"],
                    f"seeds not used for tuning (seeds = {list(seeds)}): held-out means unseen")
    params_doc = _table(p, doc, "params")
    if not params_doc:
        raise SpecError(f"{p}: [params] is empty; name at least one parameter to tune")
    params = tuple(_range(p, "params", k, v) for k, v in params_doc.items())
    overrides = _overrides(p, doc)
    for r in params:
        if r.key in dict(overrides):
            raise SpecError(f"{p}: {r.key!r} is in both [overrides] and [params]; expected it in one")
    cost = []
    for k, v in _table(p, doc, "cost").items():
        name = f"cost.{_q(k)}"
        if isinstance(v, dict):
            unknown = sorted(set(v) - set(_COST_KEYS))
            if unknown:
                raise SpecError(f"{p}: unknown key {name}.{unknown[0]}; allowed: {', '.join(_COST_KEYS)}")
            w, rel = v.get("weight", 1.0), v.get("relative", False)
            if not isinstance(rel, bool):
                raise _fail(p, f"{name}.relative", rel, "true or false")
        else:
            w, rel = v, False
        if not (_is_num(w) and w > 0):
            raise _fail(p, name if not isinstance(v, dict) else f"{name}.weight", w, "a finite weight > 0")
        cost.append(CostTerm(k, float(w), rel))
    if not cost:
        raise SpecError(f"{p}: [cost] is empty; expected metric keys -> weights (e.g. \"image_motion_px.tele.rms\" = 1)")
    spec = TuneSpec(path=str(p), scenarios=_scenarios(p, doc["scenarios"]),
                    controller=_controller_names(p, "controller", [ctrl])[0], seeds=seeds, params=params,
                    cost=tuple(cost), holdout_seeds=holdout, duration_s=_duration(p, doc.get("duration_s")),
                    trials=doc.get("trials", 40), sampler_seed=doc.get("sampler_seed", 0), description=desc,
                    overrides=overrides)
    valid = _metric_names(spec.scenarios, (spec.controller,))
    for t in spec.cost:
        _check_metric(p, f"cost.{_q(t.key)}", t.key, valid)
    if check:
        for k, v in overrides:
            for s in spec.scenarios:
                _try_config(p, s, spec.controller, {k: v}, f"[overrides] {_q(k)}")
        for s in spec.scenarios:
            ctrl = _try_config(p, s, spec.controller, dict(overrides), "[overrides]")
            _check_duration(p, s, ctrl, spec.duration_s, f" with {spec.controller}")
        for r in params:
            for v in r.extremes():
                for s in spec.scenarios:
                    ctrl = _try_config(p, s, spec.controller, {**dict(overrides), r.key: v},
                                       f"[params] {_q(r.key)} = {v!r}")
                    _check_duration(p, s, ctrl, spec.duration_s, f" with {spec.controller} ({r.key} = {v!r})")
    return spec

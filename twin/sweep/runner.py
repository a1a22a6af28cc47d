"""The tasks of a sweep and the backends that execute them: local processes (default) or Ray.

A sweep is a list of :class:`RunTask` (scenario, controller, seed, duration, overrides). Their hold baselines
(``attenuation_db``, twin/run.py :func:`~twin.run.hold_baseline`) depend on the scenario, the seed, the duration and
the twin's overrides only, so :func:`execute` computes each distinct one once (``baselines/``) and hands it to every
run that shares it. Each finished run is one JSON file ``runs/<run_id>.json`` (written to a temporary name, then
renamed), so an interrupted sweep leaves no half-written file and resumes with the runs that are missing; the
combined tables are rebuilt from those files (twin/sweep/tables.py).

Backends share one interface, :class:`Backend` ``.imap(fn, items)``: results in completion order. ``LocalBackend``
uses a ``multiprocessing.Pool`` (``jobs == 1``: in this process); ``RayBackend`` submits ``ray.remote`` tasks
(``--ray local`` starts Ray in this process with ``num_cpus = jobs``; ``--ray auto`` / ``--ray HOST:PORT`` joins a
running cluster, whose nodes need ptz-twin installed: docs/sweeps.md).
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import math
import multiprocessing
import os
import signal
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

import numpy as np

#: the row columns that identify a run (the rest are its metrics).
ID_COLUMNS = ("run_id", "config_id", "scenario", "controller", "seed", "duration_s", "status", "error")
#: metrics that measure the computer, not the twin (excluded when two backends' rows are compared).
WALL_COLUMNS = ("wall_s", "realtime_factor")


def digest(doc: Any, n: int = 12) -> str:
    """A short stable hash of a JSON document (4 and 4.0 stay distinct: the override types differ)."""
    return hashlib.sha1(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:n]


def split_overrides(overrides: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(twin overrides, controller.* overrides) as twin/run.py splits them."""
    twin_o = {k: v for k, v in overrides.items() if not k.startswith("controller.")}
    return twin_o, {k: v for k, v in overrides.items() if k.startswith("controller.")}


@dataclass(frozen=True)
class BaselineTask:
    """The hold baseline of one (scenario, seed, duration, twin overrides): the camera held (motors still) from the
    pan/tilt that point it along the desired axis at t = 0, on the same base motion, as :func:`twin.run.run`
    simulates it for its ``attenuation_db`` and ``attenuation_jitter_db``.

    Its value (:meth:`compute`; the ``los_error_hold_deg`` of its file ``baselines/<key>.json``, which is what each
    run that shares it is handed) is None where a run has no baseline (a still base, an experiment), or the held
    camera's LOS error statistics (``rms``, ``p95``, ``max``; none when the statistics window is empty) with
    ``jitter`` (its ``los_jitter_deg``: the run's ``los_jitter_hold_deg``) and ``start_pan_tilt_deg``, or
    ``{"error": why}`` when the held camera's simulation went unstable."""

    scenario: str
    seed: int
    duration_s: float
    twin_overrides: tuple[tuple[str, Any], ...]
    scenario_digest: str = ""
    #: the value's format, part of the key: a folder's baselines of an older format (the LOS error alone, no jitter)
    #: have other names and are computed again, never handed to a run
    FORMAT = 2

    @property
    def key(self) -> str:
        return digest({"scenario": self.scenario_digest or self.scenario, "seed": self.seed, "duration_s": self.duration_s,
                       "overrides": [list(kv) for kv in self.twin_overrides], "format": self.FORMAT})

    def compute(self) -> dict[str, Any] | None:
        """The value (class doc): :func:`twin.run.hold_baseline`."""
        import twin.run as R
        return R.hold_baseline(self.scenario, duration_s=self.duration_s, seed=self.seed,
                               overrides=dict(self.twin_overrides))


@dataclass(frozen=True)
class RunTask:
    scenario: str           # a built-in name or an absolute .toml path
    scenario_name: str
    controller: str
    seed: int
    duration_s: float
    overrides: tuple[tuple[str, Any], ...] = ()
    config_id: str = ""
    params: tuple[tuple[str, Any], ...] = ()     # the varied keys of this configuration (results' param.* columns)
    scenario_digest: str = ""                    # of the scenario's content: a moved folder still resumes
    #: the row's format, part of the run id: a folder's rows of an older format (no hold jitter, no warnings, a
    #: statistic without a value as one column) have other names and are run again, never mixed with these
    FORMAT = 2

    @property
    def run_id(self) -> str:
        h = digest({"scenario": self.scenario_digest or self.scenario, "controller": self.controller, "seed": self.seed,
                    "duration_s": self.duration_s, "overrides": [list(kv) for kv in self.overrides],
                    "format": self.FORMAT}, 10)
        return f"{self.scenario_name}__{self.controller}__s{self.seed}__{h}"

    def baseline_task(self) -> BaselineTask | None:
        if self.controller == "hold":
            return None
        twin_o, _ = split_overrides(dict(self.overrides))
        return BaselineTask(self.scenario, self.seed, self.duration_s, tuple(sorted(twin_o.items())),
                            self.scenario_digest)


def scenario_digest(s) -> str:
    """A digest of a scenario's content (its parsed TOML: comments and layout do not count)."""
    import tomllib
    try:
        return digest({"name": s.name, "toml": tomllib.loads(Path(s.source).read_text())})
    except (OSError, ValueError):
        return digest({"name": s.name})


def make_tasks(scenarios: Iterable[str], controllers: Iterable[str], configs: list[dict[str, Any]],
               seeds: Iterable[int], duration_s: float | None, varied: Iterable[str] = ()) -> list[RunTask]:
    """scenarios x controllers x configurations x seeds (in that nesting order); ``duration_s`` None: each
    scenario's own. A configuration's id is a digest of its overrides (stable when the spec grows).

    ``hold`` (motors still) has no parameters: its runs drop the ``controller.*`` keys, so configurations that
    differ in those only share one hold run per (scenario, seed)."""
    from scenarios.loader import load
    varied = tuple(varied)
    out, seen = [], set()
    for sc in scenarios:
        s = load(sc)
        sdig = scenario_digest(s)
        dur = float(duration_s if duration_s is not None else s.duration_s)
        for c in controllers:
            for cfg in configs:
                if c == "hold":
                    cfg = split_overrides(cfg)[0]
                cid = "c" + digest({k: cfg[k] for k in sorted(cfg)}, 8)
                params = tuple((k, cfg.get(k)) for k in varied)
                for seed in seeds:
                    t = RunTask(sc, s.name, c, int(seed), dur, tuple(cfg.items()), cid, params, sdig)
                    if t.run_id not in seen:
                        seen.add(t.run_id)
                        out.append(t)
    return out


# ---------------------------------------------------------------------------------------------------------------
# What one worker does

def saturated_fraction(result) -> dict[str, float | None]:
    """Per axis, the fraction of controller ticks after the transient whose command the controller clipped at its
    rate limit (its ``<axis>_saturated`` diagnostic, eq. 8.22); None for a controller without that diagnostic."""
    t = np.asarray(result.ticks["t_s"], dtype=float)
    tr = result.metrics.get("transient_s") or 0.0
    keep = t >= (t[0] if t.size else 0.0) + tr
    out: dict[str, float | None] = {}
    for axis in ("pan", "tilt"):
        d = result.diagnostics.get(f"{axis}_saturated")
        if d is None or not np.any(keep):
            out[axis] = None
        else:
            out[axis] = float(np.mean(np.asarray(d, dtype=float)[keep] > 0.5))
    return out


def metric_row(metrics: dict[str, Any], names: Iterable[str] = ()) -> dict[str, Any]:
    """The numeric leaves of a metrics dict as dotted keys (bools and strings dropped, None kept as a gap); the
    run's ``provenance``, ``warnings`` and ``calibration`` report are what produced it, not results.

    ``names`` (twin/evaluation/metrics.py ``run_metric_names``): the columns the row has whatever the values, so
    that a statistic without a value is its dotted columns, each None (``los_error_deg.rms``, ...), not one
    ``los_error_deg`` column; a leaf that is not among them is kept as well."""
    from controllers.core.overrides import flatten
    out = {}
    for k, v in flatten({k: v for k, v in metrics.items()
                         if k not in ("provenance", "warnings", "calibration")}).items():
        if k in ("scenario", "seed", "duration_s", "controller"):
            continue
        if v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)):
            out[k] = None if v is None or not math.isfinite(v) else float(v)
    names = tuple(names)
    if names:
        parents = {n.rsplit(".", i)[0] for n in names for i in range(1, n.count(".") + 1)}
        out = {k: v for k, v in out.items() if not (v is None and k in parents)}
        for n in names:
            out.setdefault(n, None)
    return out


def _worker_init() -> None:
    """Workers leave Ctrl-C to the parent (which terminates them), so that one interrupt gives one message."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    import logging
    logging.getLogger("absl").setLevel(logging.ERROR)


def execute(task: BaselineTask | tuple[RunTask, Any]) -> dict[str, Any]:
    """One task in a worker: a hold baseline -> ``{"key", "los_error_hold_deg": its value, "error"}``
    (:class:`BaselineTask`); a run with its baseline -> its row. The baseline handed to a run is the value or the
    whole baseline document (``{"los_error_hold_deg": value, ...}``); None where the run needs none. A run whose
    scenario needs a baseline but is handed none, or one of an older format without the jitter, simulates its own
    (as a run alone does), so a row never lacks a figure a run alone has.

    The row: the id columns, ``param.*``, ``warnings`` (the run's, a list of strings) and one column per name of
    ``run_metric_names`` (None where a statistic has no value) plus ``saturated_fraction.pan`` / ``.tilt``. An
    unstable simulation is a row with status "unstable" and the reason in ``error``, not a failed sweep."""
    from collections.abc import Mapping
    import twin.run
    from twin.evaluation.metrics import run_metric_names
    from twin.loop.twin import SimulationUnstableError
    if isinstance(task, BaselineTask):
        try:
            return {"key": task.key, "los_error_hold_deg": task.compute(), "error": None}
        except SimulationUnstableError as e:
            why = str(e).splitlines()[0]
            return {"key": task.key, "los_error_hold_deg": {"error": why}, "error": why}
    rt, base = task
    row: dict[str, Any] = {"run_id": rt.run_id, "config_id": rt.config_id, "scenario": rt.scenario_name,
                           "controller": rt.controller, "seed": rt.seed, "duration_s": rt.duration_s,
                           "status": "ok", "error": None}
    row.update({f"param.{k}": v for k, v in rt.params})
    warnings: list[str] = []
    if isinstance(base, Mapping) and "los_error_hold_deg" in base:      # the whole baseline document
        base = base["los_error_hold_deg"]
    if rt.controller == "hold":
        baseline: Any = False
    elif isinstance(base, Mapping) and "error" in base:
        baseline = False
        warnings.append(f"no attenuation_db / attenuation_jitter_db: the hold baseline's simulation went unstable "
                        f"({base['error']})")
    elif isinstance(base, Mapping) and "jitter" in base:
        baseline = base                          # twin.run.hold_baseline's figures: run() uses them as its own
    else:       # none (the scenario needs none, or it is missing) or an older one without the jitter: its own
        baseline = base is not None or twin.run._needs_baseline(
            twin.run.resolve_scenario(rt.scenario, duration_s=rt.duration_s, seed=rt.seed,
                                      overrides=dict(rt.overrides)), rt.controller)
    row["warnings"] = warnings
    try:
        r = twin.run.run(rt.scenario, rt.controller, duration_s=rt.duration_s, seed=rt.seed,
                         overrides=dict(rt.overrides), baseline=baseline,
                         record=False)                 # metrics only: a long run streams no rrd to the spool
    except SimulationUnstableError as e:
        row.update(status="unstable", error=str(e).splitlines()[0])
        return row
    m = r.metrics
    warnings += list(m.get("warnings") or [])
    names = run_metric_names(experiment=r.meta.get("experiment"), baseline="los_error_hold_deg" in m,
                             eis="eis" in m)
    row.update(metric_row(m, names))
    for axis, v in saturated_fraction(r).items():
        row[f"saturated_fraction.{axis}"] = v
    return row


# ---------------------------------------------------------------------------------------------------------------
# Backends

class Backend:
    """``imap(fn, items)`` yields ``(index, fn(items[index]))`` as tasks finish; ``close()`` frees the workers."""

    name = "backend"
    workers = 1

    def imap(self, fn: Callable, items: list) -> Iterator[tuple[int, Any]]:
        raise NotImplementedError

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _indexed(arg):
    fn, i, item = arg
    return i, fn(item)


class LocalBackend(Backend):
    """``jobs`` local processes (a ``multiprocessing.Pool``; ``jobs == 1``: this process). On an interrupt the pool
    is terminated: no worker outlives the sweep."""

    name = "local"

    def __init__(self, jobs: int | None = None):
        self.workers = max(1, jobs or os.cpu_count() or 1)
        self._pool = None

    def imap(self, fn, items):
        if self.workers == 1 or len(items) <= 1:
            for i, item in enumerate(items):
                yield i, fn(item)
            return
        if self._pool is None:
            self._pool = multiprocessing.get_context().Pool(self.workers, initializer=_worker_init)
        try:
            yield from self._pool.imap_unordered(_indexed, [(fn, i, it) for i, it in enumerate(items)])
        except BaseException:
            self._pool.terminate()
            self._pool.join()
            self._pool = None
            raise

    def close(self):
        if self._pool is not None:
            self._pool.close()
            self._pool.join()
            self._pool = None


class RayBackend(Backend):
    """Ray tasks (one CPU each). ``address == "local"``: a Ray instance started here with ``num_cpus = jobs``
    (default: all cores) and shut down at the end; otherwise ``ray.init(address=...)`` joins a running cluster
    ("auto": the one on this machine, ``ray start --head``)."""

    name = "ray"

    def __init__(self, address: str, jobs: int | None = None):
        try:
            import ray
        except ImportError:
            raise RuntimeError("--ray needs Ray: pip install 'ptz-twin[ray]'") from None
        self._ray = ray
        self._started = not ray.is_initialized()
        if self._started:
            if address == "local":      # the workers inherit this process' environment (PYTHONPATH, MUJOCO_GL)
                ray.init(num_cpus=jobs or os.cpu_count() or 1, include_dashboard=False, log_to_driver=False,
                         configure_logging=False)
            else:
                ray.init(address=address, log_to_driver=False, configure_logging=False)
        self.workers = int(ray.cluster_resources().get("CPU", 1))

    def imap(self, fn, items):
        ray = self._ray
        remote = ray.remote(num_cpus=1, max_retries=0)(_indexed)
        pending = [remote.remote((fn, i, it)) for i, it in enumerate(items)]
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                yield ray.get(done[0])
        except BaseException:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise

    def close(self):
        if self._started and self._ray.is_initialized():
            self._ray.shutdown()
            self._started = False


def make_backend(jobs: int | None = None, ray: str | None = None) -> Backend:
    return RayBackend(ray, jobs) if ray else LocalBackend(jobs)


# ---------------------------------------------------------------------------------------------------------------
# Files: one per finished run and per baseline, each written to a temporary name and renamed

@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """A temporary name beside ``path`` to write to; renamed to ``path`` when the block ends, removed if it
    raises (an interrupt included): ``path`` is either the old file or the whole new one, never a part."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_text(path: Path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def clean_temporaries(folder: Path) -> None:
    """Temporary files an interrupted writer left (never a finished file)."""
    if folder.is_dir():
        for p in folder.rglob(".*.tmp"):
            p.unlink(missing_ok=True)


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


@dataclass
class SweepProgress:
    """What :func:`execute_tasks` did: rows of every task (in task order), how many ran now, how many were on disk."""

    rows: list[dict[str, Any]] = field(default_factory=list)
    ran: int = 0
    reused: int = 0
    baselines_ran: int = 0


def execute_tasks(tasks: list[RunTask], out: Path, backend: Backend, *, progress: bool = True,
                  desc: str = "sweep") -> SweepProgress:
    """Run the tasks whose ``runs/<run_id>.json`` is missing (baselines first, each once), writing each result as
    it arrives; return every task's row."""
    from tqdm import tqdm
    runs_dir, base_dir = out / "runs", out / "baselines"
    runs_dir.mkdir(parents=True, exist_ok=True)
    base_dir.mkdir(parents=True, exist_ok=True)
    clean_temporaries(out)
    rows: dict[str, dict] = {}
    for t in tasks:
        r = _read_json(runs_dir / f"{t.run_id}.json")
        if r is not None and r.get("run_id") == t.run_id:
            rows[t.run_id] = r
    todo = [t for t in tasks if t.run_id not in rows]
    todo = list({t.run_id: t for t in todo}.values())           # a task listed twice runs once
    baselines: dict[str, dict | None] = {}
    need: dict[str, BaselineTask] = {}
    for t in todo:
        b = t.baseline_task()
        if b is None or b.key in need or b.key in baselines:
            continue
        doc = _read_json(base_dir / f"{b.key}.json")
        if doc is not None and "los_error_hold_deg" in doc:
            baselines[b.key] = doc["los_error_hold_deg"]
        else:
            need[b.key] = b
    report = SweepProgress(reused=len(tasks) - len(todo))
    bar = tqdm(total=len(need) + len(todo), desc=desc, unit="run", disable=not progress, dynamic_ncols=True,
               file=sys.stderr)
    try:
        blist = list(need.values())
        for i, res in backend.imap(execute, blist):
            b = blist[i]
            atomic_write_text(base_dir / f"{b.key}.json", json.dumps(
                {"scenario": b.scenario, "seed": b.seed, "duration_s": b.duration_s,
                 "overrides": dict(b.twin_overrides), **res}, indent=1, default=str) + "\n")
            baselines[b.key] = res["los_error_hold_deg"]
            report.baselines_ran += 1
            bar.update(1)
        work = [(t, baselines.get(t.baseline_task().key) if t.baseline_task() else None) for t in todo]
        for i, row in backend.imap(execute, work):
            t = todo[i]
            atomic_write_text(runs_dir / f"{t.run_id}.json", json.dumps(row, indent=1, default=str) + "\n")
            rows[t.run_id] = row
            report.ran += 1
            bar.update(1)
    finally:
        bar.close()
    report.rows = [rows[t.run_id] for t in tasks]
    return report


def run_sweep(spec, out: str | Path, *, jobs: int | None = None, ray: str | None = None, progress: bool = True,
              plots: bool = True) -> tuple[SweepProgress, dict[str, Path]]:
    """A :class:`~twin.sweep.spec.SweepSpec` into ``out``: the missing runs, then the tables rebuilt from all of
    the spec's run files (a second call with the same spec and folder runs nothing and rebuilds the tables)."""
    from twin.sweep.tables import write_all
    out = Path(out)
    tasks = make_tasks(spec.scenarios, spec.controllers, spec.configurations(), spec.seeds, spec.duration_s,
                       spec.varied)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "spec.toml", Path(spec.path).read_text())
    with make_backend(jobs, ray) as backend:
        report = execute_tasks(tasks, out, backend, progress=progress, desc=Path(spec.path).stem)
    title = f"Sweep {Path(spec.path).name}" + (f": {spec.description}" if spec.description else "")
    return report, write_all(out, report.rows, spec.metrics, title, plots=plots)

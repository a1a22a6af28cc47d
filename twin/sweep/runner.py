"""The tasks of a sweep and the backends that execute them: local processes (default) or Ray.

A sweep is a list of :class:`RunTask` (scenario, controller, seed, duration, overrides). Their hold baselines
(``attenuation_db``, twin/run.py :func:`~twin.run.hold_baseline`) depend on the scenario, the seed, the duration and
the twin's overrides only, so :func:`execute` computes each distinct one once (``baselines/``) and hands it to every
run that shares it. Each finished run is one JSON file ``runs/<run_id>.json`` (written to a temporary name, then
renamed), so an interrupted sweep leaves no half-written file and resumes with the runs that are missing; the
combined tables are rebuilt from those files (twin/sweep/tables.py).

Backends share one interface, :class:`Backend` ``.imap(fn, items)``: results in completion order. ``LocalBackend``
uses a ``multiprocessing.Pool`` of at most one process per item (``jobs == 1``: in this process); ``RayBackend``
submits ``ray.remote`` tasks (``--ray local`` starts Ray in this process with ``num_cpus = jobs``; ``--ray auto`` /
``--ray HOST:PORT`` joins a running cluster, whose nodes need ptz-twin installed: docs/sweeps.md).
:func:`plan_workers` caps ``--jobs`` at the runs still to do and refuses local processes that cannot fit in memory
(the estimate of ``ptz-twin run --seeds --jobs``); :func:`connect_ray` connects before anything is written and turns
a missing cluster into one line (:class:`BackendError`); :func:`sigterm_as_interrupt` makes SIGTERM stop a sweep as
Ctrl-C does.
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


def _worker_exit(signum, frame):
    """A worker's SIGTERM: SystemExit once; a repeat (``timeout`` signals the group, then the parent's
    ``Pool.terminate`` signals each worker) is ignored, so that it does not interrupt the cleanup on the way out."""
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise SystemExit(128 + signum)


def _worker_init() -> None:
    """Workers leave Ctrl-C to the parent (which terminates them), so that one interrupt gives one message. SIGTERM
    (the parent's ``Pool.terminate``, or ``timeout`` signalling the whole process group) ends a worker by SystemExit
    rather than the kernel's default: the locks of the pool's queues are released on the way out (a worker killed
    while it waits for a task holds the queue's lock, and ``Pool.terminate`` then waits for it forever) and a child
    process of its own (``git`` for the provenance) is reaped. (A forked worker would otherwise also inherit the
    parent's :func:`sigterm_as_interrupt` handler.)"""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _worker_exit)
    # the provenance's `git` (twin/run.py git_commit, cached per process) run now with SIGTERM held back: a
    # SIGTERM while Python starts a child process can leave that child unreaped (the sweep's first results, when
    # an interrupt is likely, would otherwise start it)
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
    try:
        from twin.run import git_commit
        git_commit()
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGTERM})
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

class BackendError(RuntimeError):
    """A backend that cannot run as asked (Ray missing or unreachable, more processes than the memory holds): one
    line for the user, naming the flag."""


class Terminated(KeyboardInterrupt):
    """SIGTERM (``timeout``, ``kill``) raised in the main thread as an interrupt: the sweep stops as on Ctrl-C."""


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """While the block runs, the first SIGTERM raises :class:`Terminated` (a KeyboardInterrupt: the backends end
    and reap their workers, finished files stay, temporaries are removed); a repeated one (``timeout`` signals the
    process and then its group) is ignored while that cleanup runs and after it (the caller is reporting the
    interrupt and exiting). Without a SIGTERM, the previous handler is restored at the end."""
    fired = []

    def handler(signum, frame):
        if not fired:
            fired.append(signum)
            raise Terminated()
    try:
        prev = signal.signal(signal.SIGTERM, handler)
    except ValueError:          # not the main thread: signals stay as they are
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_IGN if fired else prev)


class Backend:
    """``imap(fn, items)`` yields ``(index, fn(items[index]))`` as tasks finish; ``close()`` frees the workers (at the
    end of a ``with`` block left by an exception, an interrupt included: ``close(terminate=True)``, no waiting for
    the tasks still running)."""

    name = "backend"
    workers = 1

    def imap(self, fn: Callable, items: list) -> Iterator[tuple[int, Any]]:
        raise NotImplementedError

    def close(self, terminate: bool = False) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close(terminate=exc_type is not None)


def _indexed(arg):
    fn, i, item = arg
    return i, fn(item)


class LocalBackend(Backend):
    """Up to ``jobs`` local processes (a ``multiprocessing.Pool``; ``jobs == 1``: this process), never more than the
    items of one ``imap`` (``peak_processes``: the largest pool started). On an interrupt the pool is terminated
    and its processes joined: no worker outlives the sweep."""

    name = "local"

    def __init__(self, jobs: int | None = None):
        self.workers = max(1, jobs or os.cpu_count() or 1)
        self._pool = None
        self._pool_size = 0
        self.peak_processes = 0

    def imap(self, fn, items):
        n = min(self.workers, len(items))
        if n <= 1:
            for i, item in enumerate(items):
                yield i, fn(item)
            return
        if self._pool is not None and self._pool_size < n:     # more items than the pool started for: a larger one
            self.close()
        if self._pool is None:
            # the provenance's commit (twin.run.git_commit, cached) found here, before the fork: the workers inherit
            # it and start no `git` of their own, which a SIGTERM to a worker would leave an orphan zombie
            import twin.run
            twin.run.git_commit()
            self._pool = multiprocessing.get_context().Pool(n, initializer=_worker_init)
            self._pool_size = n
            self.peak_processes = max(self.peak_processes, n)
        try:
            yield from self._pool.imap_unordered(_indexed, [(fn, i, it) for i, it in enumerate(items)])
        except BaseException:
            self.close(terminate=True)
            raise

    def close(self, terminate: bool = False):
        if self._pool is not None:
            pool, self._pool = self._pool, None
            if terminate:
                pool.terminate()        # SIGTERM to each worker; join() reaps them (no zombie)
            else:
                pool.close()
            pool.join()


#: seconds a TCP connect to a cluster's head may take before ``--ray HOST:PORT`` is refused as unreachable
RAY_CONNECT_TIMEOUT_S = 5.0
#: seconds ``ray.init`` retries a head that accepts the connection but does not answer as Ray's GCS (Ray's own
#: default is 20 attempts a second apart); sets RAY_gcs_server_port_wait_time_s unless the environment has it
RAY_GCS_WAIT_S = 10


@contextlib.contextmanager
def _stderr_to(buf: list[str]) -> Iterator[None]:
    """File descriptor 2 into a temporary file for the block (Ray's C++ core prints its retries there), its text
    appended to ``buf`` at the end."""
    import tempfile
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            buf.append(tmp.read().decode(errors="replace"))


def parse_ray_address(address: str) -> tuple[str, int] | None:
    """``--ray``'s value: None for ``local`` and ``auto``, else the (host, port) of ``HOST:PORT`` or
    ``ray://HOST:PORT``; anything else is a :class:`BackendError`."""
    a = address.strip()
    if a in ("local", "auto"):
        return None
    rest = a[len("ray://"):] if a.startswith("ray://") else a
    host, sep, port = rest.rpartition(":")
    host = host.strip("[]")                                  # [::1]:6379
    if not sep or not host or "/" in rest or not port.isdigit() or not 0 < int(port) < 65536:
        raise BackendError(f"--ray {address!r}: expected local, auto, HOST:PORT (a running cluster's head, e.g. "
                           "10.0.0.5:6379) or ray://HOST:PORT (the Ray Client, e.g. ray://10.0.0.5:10001)")
    return host, int(port)


def _reachable(address: str, host: str, port: int, timeout_s: float = RAY_CONNECT_TIMEOUT_S) -> None:
    """Before ``ray.init`` (which retries an address that does not answer for minutes, printing warnings): a TCP
    connect to the head, then a gRPC handshake (Ray's GCS and Ray Client servers speak gRPC; skipped with
    RAY_USE_TLS), each within ``timeout_s``."""
    import socket
    hint = (f"start the cluster's head there (`ray start --head --port={port}`), or use --ray local to run Ray on "
            "this machine")
    at = f"{host}:{port}"
    try:
        socket.create_connection((host, port), timeout=timeout_s).close()
    except socket.gaierror as e:
        raise BackendError(f"--ray {address}: cannot resolve the host {host!r} ({e.strerror}); expected the address "
                           f"of a running Ray cluster's head, or use --ray local to run Ray on this machine") from None
    except TimeoutError:
        raise BackendError(f"--ray {address}: no answer from {at} within {timeout_s:g} s; {hint}") from None
    except OSError as e:
        raise BackendError(f"--ray {address}: nothing accepts connections at {at} ({e.strerror or e}); "
                           f"{hint}") from None
    if os.environ.get("RAY_USE_TLS", "0").lower() in ("1", "true"):
        return
    try:
        import grpc         # a dependency of Ray
    except ImportError:
        return
    channel = grpc.insecure_channel(at)
    try:
        grpc.channel_ready_future(channel).result(timeout=timeout_s)
    except grpc.FutureTimeoutError:
        raise BackendError(f"--ray {address}: {at} accepts connections but does not answer as Ray (gRPC) within "
                           f"{timeout_s:g} s; expected the port of a Ray cluster's head (`ray start --head` prints "
                           "it), or use --ray local") from None
    finally:
        channel.close()


def _ray_host_port(address: str) -> tuple[str, int] | None:
    """The (host, port) ``ray.init`` will connect to for ``address`` (None: ``local``): Ray's own resolution (``auto``:
    RAY_ADDRESS or the cluster ``ray start`` made here; ``localhost``: this node's IP); a :class:`BackendError`
    for ``auto`` without a cluster."""
    hostport = parse_ray_address(address)
    if address == "local" or address.startswith("ray://"):
        return hostport
    try:
        from ray._private.services import canonicalize_bootstrap_address
        resolved = canonicalize_bootstrap_address(address)
    except ConnectionError:
        raise BackendError("--ray auto: no Ray cluster is running on this machine; start one with "
                           "`ray start --head` (docs/sweeps.md, Ray), or use --ray local to run Ray in this "
                           "process") from None
    except Exception:           # Ray's internals moved, or a host that does not resolve: checked below as given
        resolved = None
    if resolved:
        with contextlib.suppress(BackendError):
            hostport = parse_ray_address(resolved)
    return hostport


def connect_ray(address: str, jobs: int | None = None) -> bool:
    """``ray.init`` for ``--ray address``, or a :class:`BackendError` of one line: Ray not installed, no cluster
    running (``auto``), an address that does not answer (checked first by :func:`_reachable`, within
    RAY_CONNECT_TIMEOUT_S), a head that does not let Ray join (within RAY_GCS_WAIT_S; what Ray prints meanwhile is
    held back). ``local`` starts Ray here with ``num_cpus = jobs`` (default all cores). Returns whether this call
    initialised Ray (False: it already was). A SIGTERM handler of ours survives ``ray.init`` (which installs its
    own)."""
    try:
        import ray
    except ImportError:
        raise BackendError(f"--ray {address}: Ray is not installed; pip install 'ptz-twin[ray]'") from None
    if ray.is_initialized():
        return False
    hostport = _ray_host_port(address)
    if hostport is not None:
        try:
            _reachable(address, *hostport)
        except BackendError as e:
            if address != "auto":
                raise
            why = str(e).split(": ", 1)[1].split("; ")[0]     # a cluster `ray start` made here and that is gone
            raise BackendError(f"--ray auto: no Ray cluster answers on this machine (the last one `ray start` "
                               f"made: {why}); start one with `ray start --head` (docs/sweeps.md, Ray), or use "
                               "--ray local to run Ray in this process") from None
    prev = signal.getsignal(signal.SIGTERM)
    wait_key = "RAY_gcs_server_port_wait_time_s"
    set_wait = address != "local" and wait_key not in os.environ
    printed: list[str] = []
    try:
        if set_wait:
            os.environ[wait_key] = str(RAY_GCS_WAIT_S)
        with _stderr_to(printed):
            if address == "local":  # the workers inherit this process' environment (PYTHONPATH, MUJOCO_GL)
                ray.init(num_cpus=jobs or os.cpu_count() or 1, include_dashboard=False, log_to_driver=False,
                         configure_logging=False)
            else:
                ray.init(address=address, log_to_driver=False, configure_logging=False)
    except Exception as e:          # what Ray printed while it retried is replaced by this one line
        with contextlib.suppress(Exception):
            ray.shutdown()
        first = (str(e).strip().splitlines() or [type(e).__name__])[0]
        if address == "local":
            raise BackendError(f"--ray local: Ray did not start in this process: {first}; run without --ray "
                               "(local processes) or see Ray's logs under /tmp/ray") from None
        raise BackendError(f"--ray {address}: could not join a Ray cluster: {first}; expected the address of a "
                           "running cluster's head (`ray start --head` there), or use --ray local") from None
    else:
        sys.stderr.write("".join(printed))      # connected: whatever Ray said is shown
    finally:
        if set_wait:
            os.environ.pop(wait_key, None)
        if callable(prev):
            with contextlib.suppress(ValueError):
                signal.signal(signal.SIGTERM, prev)
    return True


@contextlib.contextmanager
def ray_connection(address: str | None, jobs: int | None = None) -> Iterator[None]:
    """Ray connected (:func:`connect_ray`) for the block, shut down at its end if connected here; None: no Ray.
    A :class:`RayBackend` made inside uses this connection."""
    if address is None:
        yield
        return
    started = connect_ray(address, jobs)
    try:
        yield
    finally:
        if started:
            import ray
            if ray.is_initialized():
                ray.shutdown()


class RayBackend(Backend):
    """Ray tasks (one CPU each). ``address == "local"``: a Ray instance started here with ``num_cpus = jobs``
    (default: all cores) and shut down at the end; otherwise ``ray.init(address=...)`` joins a running cluster
    ("auto": the one on this machine, ``ray start --head``). Ray already initialised (:func:`ray_connection`):
    that connection, left open."""

    name = "ray"

    def __init__(self, address: str, jobs: int | None = None):
        self._started = connect_ray(address, jobs)
        import ray
        self._ray = ray
        self.workers = int(ray.cluster_resources().get("CPU", 1))

    def imap(self, fn, items):
        ray = self._ray
        remote = ray.remote(num_cpus=1, max_retries=0)(_indexed)
        pending = [remote.remote((fn, i, it)) for i, it in enumerate(items)]
        # no ray.cancel on an interrupt: cancelling tasks that are finishing meanwhile aborts this process inside
        # Ray's core worker (ray 2.61, "Tried to complete task that was not pending"); ray.shutdown (close) ends
        # this driver's job, and Ray ends the job's tasks with it
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])

    def close(self, terminate: bool = False):
        if self._started and self._ray.is_initialized():
            self._ray.shutdown()
            self._started = False


def make_backend(jobs: int | None = None, ray: str | None = None) -> Backend:
    return RayBackend(ray, jobs) if ray else LocalBackend(jobs)


def plan_workers(jobs: int | None, ray: str | None, runs: int, duration_s: float, out: Path | str) -> int:
    """The workers for ``runs`` runs still to do, at most ``duration_s`` long each: ``--jobs`` (default all cores)
    capped at ``runs`` (as ``ptz-twin run --seeds`` caps it at the seeds). Processes on this machine (local ones,
    ``--ray local``) are refused with a :class:`BackendError` when they cannot fit in the available memory, by the
    estimate ``ptz-twin run --seeds --jobs`` uses (twin/loop/recorder.py ``memory_check``, metrics only: no
    recording). A cluster (``--ray auto`` / an address) sizes itself: ``ray start --num-cpus`` on each node."""
    workers = max(1, min(jobs or os.cpu_count() or 1, runs))
    if runs < 1 or ray not in (None, "local"):
        return workers
    import psutil
    from twin.loop.recorder import PEAK_MARGIN, _disk_free_bytes, disk_bytes, memory_check, peak_memory_bytes
    avail = float(psutil.virtual_memory().available)

    def fits(n: int) -> bool:
        return memory_check(duration_s, rrd=False, processes=n, available_bytes=avail, out_dir=out) is None
    if fits(workers):
        return workers
    lo, hi = 0, workers                 # the largest count that fits, by bisection (the need grows with the count)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if fits(mid) else (lo, mid)
    flag = f"--jobs {jobs}" if jobs else f"--jobs (default: all {os.cpu_count() or 1} cores)"
    runs_at_once = f"{workers} runs of {duration_s:g} s at once" if workers > 1 else f"one run of {duration_s:g} s"
    need = PEAK_MARGIN * peak_memory_bytes(duration_s, False, workers)
    if need > avail:
        what = (f"{runs_at_once} {'need' if workers > 1 else 'needs'} about {need / 1e9:.1f} GB of memory but "
                f"{avail / 1e9:.1f} GB is available")
        one_gb = PEAK_MARGIN * peak_memory_bytes(duration_s, False) / 1e9
        one = f"one run of {duration_s:g} s needs about {one_gb:.1f} GB"
    else:                               # a streamed run's memory fits; its temporary files do not
        free = _disk_free_bytes(out)
        what = (f"{runs_at_once} {'write' if workers > 1 else 'writes'} about "
                f"{PEAK_MARGIN * disk_bytes(duration_s, False, workers) / 1e9:.1f} GB of temporary files but "
                f"{free / 1e9:.1f} GB of disk is free")
        one = f"one run of {duration_s:g} s writes about {PEAK_MARGIN * disk_bytes(duration_s, False) / 1e9:.1f} GB"
    if lo >= 1:
        raise BackendError(f"{flag}: {what}; at most {lo} fit: use --jobs {lo} or fewer")
    raise BackendError(f"{flag}: {what}" + (f", and {one}" if workers > 1 else "")
                       + ": expected a shorter duration_s in the spec")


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


def _finished_rows(tasks: list[RunTask], runs_dir: Path) -> dict[str, dict]:
    rows: dict[str, dict] = {}
    for t in tasks:
        r = _read_json(runs_dir / f"{t.run_id}.json")
        if r is not None and r.get("run_id") == t.run_id:
            rows[t.run_id] = r
    return rows


def pending_tasks(tasks: list[RunTask], out: Path, rows: dict[str, dict] | None = None) -> list[RunTask]:
    """The tasks whose ``runs/<run_id>.json`` in ``out`` is missing (or not theirs), each once; reads only."""
    rows = _finished_rows(tasks, Path(out) / "runs") if rows is None else rows
    return list({t.run_id: t for t in tasks if t.run_id not in rows}.values())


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
    rows = _finished_rows(tasks, runs_dir)
    todo = pending_tasks(tasks, out, rows)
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
    the spec's run files (a second call with the same spec and folder runs nothing and rebuilds the tables).

    Before anything is written: the workers planned (:func:`plan_workers`: at most one per missing run, refused
    when they cannot fit in memory) and the backend started (Ray connected); a :class:`BackendError` leaves
    ``out`` as it was."""
    from twin.sweep.tables import write_all
    out = Path(out)
    tasks = make_tasks(spec.scenarios, spec.controllers, spec.configurations(), spec.seeds, spec.duration_s,
                       spec.varied)
    todo = pending_tasks(tasks, out)
    workers = plan_workers(jobs, ray, len(todo), max((t.duration_s for t in todo), default=0.0), out)
    with make_backend(workers, ray) as backend:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "spec.toml", Path(spec.path).read_text())
        report = execute_tasks(tasks, out, backend, progress=progress, desc=Path(spec.path).stem)
    title = f"Sweep {Path(spec.path).name}" + (f": {spec.description}" if spec.description else "")
    return report, write_all(out, report.rows, spec.metrics, title, plots=plots)

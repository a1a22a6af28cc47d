"""``ptz-twin sweep`` / ``tune`` against what a new user did to them: a huge ``--jobs``, ``--ray`` with no cluster or
a bad address, SIGTERM (``timeout``), and the resume command after an interrupt.

- ``--jobs`` is capped at the runs still to do (the pool sizes are recorded by a stand-in ``get_context`` that
  refuses a large pool instead of starting it, so a broken cap fails the test without filling the machine), and a
  ``--jobs`` whose processes cannot fit in memory (``psutil``'s available memory made small) is one line, status 2,
  and no output folder.
- ``--ray`` that cannot connect is one line, status 2, in seconds, nothing written (subprocesses: ``ray.init``
  installs a SIGTERM handler of its own, which must not leak into the test process).
- SIGTERM (to the process group, as ``timeout`` sends it) stops a sweep as Ctrl-C does: status 143, the message and
  the resume command, finished files kept, the workers reaped; the printed command resumes (``--trials`` kept).
"""
from __future__ import annotations

import argparse
import contextlib
import json
import multiprocessing
import os
import shlex
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

import twin.sweep.runner as runner
from twin.cli import _interrupted, main

pytestmark = pytest.mark.integration

SHAKER = """description = "test: the shaker, fading in at once"
duration_s = 6.0
seed = 0
[base]
kind = "shaker"
start_still_s = 0.0
fade_in_s = 0.2
"""
#: 3 hold baselines and 3 runs of 2 s (a statistics window of 1.3 s: the sweep's minimum is 1 s)
SWEEP = """description = "robustness"
scenarios = ["t-shaker.toml"]
controllers = ["thesis"]
seeds = [0, 1, 2]
duration_s = 2.0
"""
#: 8 hold baselines and 16 runs of 10 s: long enough to be stopped after its first run file
LONG = """description = "robustness: long enough to interrupt"
scenarios = ["t-shaker.toml"]
controllers = ["thesis", "hold"]
seeds = "0-7"
duration_s = 10.0
"""
#: the hand design and each trial: 2 runs (seeds 10, 11) of 6 s; no held-out check
TUNE = """description = "robustness tune"
scenarios = ["t-shaker.toml"]
controller = "thesis"
seeds = [10, 11]
duration_s = 6.0
trials = 1
sampler_seed = 0

[params]
"controller.tilt_pid.gains.k_rad_s_per_rad" = {low = 2.0, high = 20.0, log = true}

[cost]
"image_motion_px.tele.rms" = {weight = 1.0, relative = true}
"""


def _spec(folder: Path, text: str, name: str = "spec.toml") -> Path:
    (folder / "t-shaker.toml").write_text(SHAKER)
    p = folder / name
    p.write_text(text)
    return p


def _error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ptz-twin: error: "), err
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture
def pools(monkeypatch):
    """The sizes of the process pools the local backend starts; a pool of more than 8 is refused, not started."""
    real = multiprocessing.get_context()
    sizes: list[int] = []

    class Context:
        def Pool(self, processes, *args, **kw):
            sizes.append(processes)
            assert processes <= 8, f"a pool of {processes} processes was asked for"
            return real.Pool(processes, *args, **kw)
    monkeypatch.setattr(runner.multiprocessing, "get_context", lambda *a, **k: Context())
    return sizes


# ---------------------------------------------------------------------------------------------------------------
# --jobs: capped at the runs to do, refused when it cannot fit

def test_a_huge_jobs_starts_one_process_per_run_still_to_do(tmp_path, pools, capsys):
    spec = _spec(tmp_path, SWEEP)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--jobs", "100000", "--out", str(out), "--quiet"]) == 0
    assert pools == [3]                       # 3 baselines, then 3 runs: one pool of 3
    assert len(list((out / "runs").glob("*.json"))) == 3
    next((out / "runs").glob("*.json")).unlink()
    capsys.readouterr()
    assert main(["sweep", str(spec), "--jobs", "100000", "--out", str(out), "--quiet"]) == 0
    assert pools == [3]                       # one run to do: in this process, no pool
    assert "(1 run now, 2 from before" in capsys.readouterr().out


def test_the_local_backend_starts_no_more_processes_than_items(pools):
    """Its own cap (for callers of make_backend that did not plan): a pool per the items, larger when needed."""
    with runner.LocalBackend(100000) as b:
        assert sorted(b.imap(abs, [-1, -2, -3])) == [(0, 1), (1, 2), (2, 3)]
        assert sorted(b.imap(abs, [-4, -5])) == [(0, 4), (1, 5)]            # the pool of 3 serves 2 items
        assert sorted(b.imap(abs, [-1, -2, -3, -4, -5])) == [(i, i + 1) for i in range(5)]
        assert sorted(b.imap(abs, [-7])) == [(0, 7)]                         # one item: in this process
    assert pools == [3, 5] and b.peak_processes == 5


def test_an_interrupt_between_results_ends_the_workers_without_waiting_for_their_tasks(pools):
    """An exception in the consumer (e.g. while a result is written) leaves the ``with`` block: the pool is
    terminated, not closed (which would let the queued tasks, here 3 x 5 s on 2 processes, run to the end)."""
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        with runner.LocalBackend(2) as b:
            results = b.imap(time.sleep, [0.0, 5.0, 5.0, 5.0])   # held: not closed when the exception leaves
            next(results)
            raise KeyboardInterrupt
    assert time.monotonic() - t0 < 4.0 and pools == [2]
    del results


WORKERS_SIGNALLED = """
import os, signal, time
import psutil
from twin.sweep.runner import LocalBackend
b = LocalBackend(2)
results = b.imap(time.sleep, [0.0, 3.0])
next(results)               # the 0 s task's worker now waits for the next task, holding the task queue's read lock
time.sleep(0.5)
for c in psutil.Process().children():
    os.kill(c.pid, signal.SIGTERM)          # as `timeout` signals the whole group
time.sleep(0.3)
b.close(terminate=True)
print("closed", flush=True)
"""


def test_workers_signalled_from_outside_do_not_hang_the_pool_s_termination():
    """A worker killed by SIGTERM's default action while it waits for a task keeps the queue's lock, and
    Pool.terminate waits for that lock for ever; the workers' own SIGTERM handler exits through the lock."""
    p = subprocess.Popen([sys.executable, "-c", WORKERS_SIGNALLED], env=_env(), stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        out, err = p.communicate(timeout=30)
    finally:                                  # a hung pool's workers (and respawns) go with their group
        with contextlib.suppress(ProcessLookupError):
            os.killpg(p.pid, signal.SIGKILL)
        p.wait()
    assert p.returncode == 0 and out.strip() == "closed", err


def test_plan_workers_caps_at_the_runs_and_leaves_a_cluster_alone(tmp_path):
    assert runner.plan_workers(100000, None, 6, 1.0, tmp_path) == 6
    assert runner.plan_workers(100000, "local", 6, 1.0, tmp_path) == 6
    assert runner.plan_workers(None, None, 1, 1.0, tmp_path) == 1
    assert runner.plan_workers(2, None, 6, 1.0, tmp_path) == 2
    assert runner.plan_workers(100000, None, 0, 1.0, tmp_path) == 1        # nothing to do: no check, one worker


def test_a_huge_jobs_on_tune_starts_one_process_per_run_of_a_trial(tmp_path, pools, capsys):
    spec = _spec(tmp_path, TUNE, "tune.toml")
    out = tmp_path / "out"
    assert main(["tune", str(spec), "--jobs", "100000", "--out", str(out), "--quiet"]) == 0
    assert pools and max(pools) == 2          # the hand design's and each trial's 2 runs (seeds 10, 11)
    assert "1 trials" in capsys.readouterr().out


def test_ray_local_gets_one_cpu_per_run_still_to_do(tmp_path, monkeypatch, capsys):
    ray = pytest.importorskip("ray")
    if ray.is_initialized():
        pytest.skip("Ray is already initialised in this process")
    asked = []

    def init(**kw):          # stands in for ray.init: what it was asked for, then a failure (no Ray is started)
        asked.append(kw)
        raise RuntimeError("stand-in ray.init")
    monkeypatch.setattr(ray, "init", init)
    spec = _spec(tmp_path, SWEEP)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--ray", "local", "--jobs", "100000", "--out", str(out), "--quiet"]) == 2
    assert [kw.get("num_cpus") for kw in asked] == [3]
    line = _error_line(capsys.readouterr().err)
    assert "--ray local" in line and "stand-in ray.init" in line
    assert not out.exists()


def _small_memory(monkeypatch, duration_s: float, runs_that_fit: float) -> None:
    import psutil
    from twin.loop.recorder import PEAK_MARGIN, peak_memory_bytes
    one = PEAK_MARGIN * peak_memory_bytes(duration_s, False)
    monkeypatch.setattr(psutil, "virtual_memory", lambda: SimpleNamespace(available=runs_that_fit * one))


def test_jobs_that_cannot_fit_in_memory_are_one_line_and_nothing_written(tmp_path, monkeypatch, capsys, pools):
    spec = _spec(tmp_path, SWEEP)
    out = tmp_path / "out"
    _small_memory(monkeypatch, 2.0, 2.5)      # room for 2 processes
    assert main(["sweep", str(spec), "--jobs", "100000", "--out", str(out), "--quiet"]) == 2
    line = _error_line(capsys.readouterr().err)
    assert "--jobs 100000: 3 runs of 2 s at once need about" in line and "use --jobs 2 or fewer" in line, line
    assert not out.exists() and pools == []
    monkeypatch.setattr(os, "cpu_count", lambda: 3)
    assert main(["sweep", str(spec), "--out", str(out), "--quiet"]) == 2          # the default: all (3) cores
    assert "--jobs (default: all 3 cores): 3 runs" in _error_line(capsys.readouterr().err)
    assert not out.exists()
    assert main(["sweep", str(spec), "--jobs", "2", "--out", str(out), "--quiet"]) == 0   # what it said fits
    assert pools == [2]
    _small_memory(monkeypatch, 2.0, 0.5)      # not even one
    (out / "runs").rename(tmp_path / "runs-before")
    assert main(["sweep", str(spec), "--jobs", "1", "--out", str(out), "--quiet"]) == 2
    line = _error_line(capsys.readouterr().err)
    assert line.startswith("ptz-twin: error: --jobs 1: one run of 2 s needs about") and "shorter duration_s" in line
    assert not (out / "runs").exists()


def test_tune_jobs_that_cannot_fit_in_memory_are_one_line_and_nothing_written(tmp_path, monkeypatch, capsys):
    spec = _spec(tmp_path, TUNE, "tune.toml")
    out = tmp_path / "out"
    _small_memory(monkeypatch, 6.0, 1.5)
    assert main(["tune", str(spec), "--jobs", "100000", "--out", str(out), "--quiet"]) == 2
    line = _error_line(capsys.readouterr().err)
    assert "--jobs 100000: 2 runs of 6 s at once" in line and "use --jobs 1 or fewer" in line, line
    assert not out.exists()


# ---------------------------------------------------------------------------------------------------------------
# --ray: one line, in seconds, nothing written

def _env() -> dict[str, str]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    env.pop("RAY_ADDRESS", None)
    return env


def _cli(args: list[str], timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "twin.cli", *args], env=_env(), capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.parametrize("value", ["nonsense", "host:", "host:99999", "ray://host", ""])
def test_a_malformed_ray_address_is_one_line_naming_the_flag(tmp_path, capsys, value):
    spec = _spec(tmp_path, SWEEP)
    assert main(["sweep", str(spec), "--ray", value, "--out", str(tmp_path / "out")]) == 2
    assert "--ray" in _error_line(capsys.readouterr().err)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("kind", ["sweep", "tune"])
def test_ray_auto_without_a_cluster_is_one_line_and_nothing_written(tmp_path, monkeypatch, kind):
    pytest.importorskip("ray")
    from ray._private.services import canonicalize_bootstrap_address
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    try:                                      # what `--ray auto` finds (Ray's own lookup)
        host, _, port = canonicalize_bootstrap_address("auto").rpartition(":")
    except ConnectionError:
        pass                                  # none: the message says so
    else:                                     # the cluster `ray start` made last: gone, or running
        try:
            socket.create_connection((host, int(port)), timeout=2).close()
            pytest.skip(f"a Ray instance is running on this machine ({host}:{port}): --ray auto would join it")
        except OSError:
            pass                              # gone: the message says so
    spec = _spec(tmp_path, SWEEP if kind == "sweep" else TUNE)
    out = tmp_path / "o_rayauto"
    p = _cli([kind, str(spec), "--ray", "auto", "--jobs", "2", "--out", str(out)])
    assert p.returncode == 2, p.stderr
    line = _error_line(p.stderr)
    assert "--ray auto" in line and "ray start --head" in line and "--ray local" in line, line
    assert not out.exists()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("0.0.0.0", 0))
        return s.getsockname()[1]


def test_a_ray_address_that_does_not_answer_is_refused_in_seconds_and_nothing_written(tmp_path):
    pytest.importorskip("ray")
    spec = _spec(tmp_path, SWEEP)
    grpc = pytest.importorskip("grpc")
    silent = socket.socket()                  # accepts TCP connections (the kernel's backlog), never answers
    silent.bind(("0.0.0.0", 0))
    silent.listen(8)
    server = grpc.server(__import__("concurrent.futures").futures.ThreadPoolExecutor(1))   # gRPC, but not Ray
    other = server.add_insecure_port("0.0.0.0:0")
    server.start()
    cases = [(f"127.0.0.1:{_free_port()}", "nothing accepts connections"),
             (f"127.0.0.1:{silent.getsockname()[1]}", "does not answer as Ray"),
             (f"127.0.0.1:{other}", "could not join a Ray cluster"),     # Ray's own retries: held back, bounded
             ("bogus.invalid:1", "")]
    try:
        for address, needle in cases:
            out = tmp_path / "o_bad"
            t0 = time.monotonic()
            p = _cli(["sweep", str(spec), "--ray", address, "--out", str(out)])
            took = time.monotonic() - t0
            assert p.returncode == 2, (address, p.stderr)
            line = _error_line(p.stderr)
            assert f"--ray {address}:" in line and needle in line, line
            # Ray alone retried such addresses for minutes; with the pre-checks (5 s each) and Ray's join bounded to
            # 10 s (its default: 20 attempts a second apart) each is refused within 20 s, start-up included
            assert took < 20, (address, took)
            assert not out.exists()
    finally:
        silent.close()
        server.stop(0)


# ---------------------------------------------------------------------------------------------------------------
# SIGTERM and the resume command

def test_the_resume_command_has_every_flag_and_quotes_paths(tmp_path, capsys):
    out = tmp_path / "tune out"
    a = argparse.Namespace(spec="my specs/tune 1.toml", jobs=2, ray=None, out=str(out), trials=12, quiet=False)
    assert _interrupted("tune", a, out, KeyboardInterrupt()) == 130
    err = capsys.readouterr().err
    assert "interrupted;" in err and "(SIGTERM)" not in err
    assert shlex.split(err.split("The same command resumes: ")[1]) == [
        "ptz-twin", "tune", "my specs/tune 1.toml", "--jobs", "2", "--out", str(out), "--trials", "12"]
    a = argparse.Namespace(spec="s.toml", jobs=None, ray="local", out=None, quiet=True)      # a sweep: no --trials
    assert _interrupted("sweep", a, out, runner.Terminated()) == 143
    err = capsys.readouterr().err
    assert "interrupted (SIGTERM);" in err
    assert shlex.split(err.split("The same command resumes: ")[1]) == [
        "ptz-twin", "sweep", "s.toml", "--ray", "local", "--out", str(out), "--quiet"]


def test_sigterm_raises_once_and_a_repeat_during_the_cleanup_is_ignored():
    seen: list[int] = []

    def before(signum, frame):                # the handler in place before (records instead of ending pytest)
        seen.append(signum)
    saved = signal.signal(signal.SIGTERM, before)
    cleaned = False
    try:
        with pytest.raises(runner.Terminated):
            with runner.sigterm_as_interrupt():
                try:
                    os.kill(os.getpid(), signal.SIGTERM)
                    time.sleep(5)                              # interrupted by the handler
                    pytest.fail("SIGTERM did not interrupt")
                finally:                                       # the cleanup: a second SIGTERM must not interrupt it
                    os.kill(os.getpid(), signal.SIGTERM)
                    time.sleep(0.05)
                    cleaned = True
        assert cleaned
        os.kill(os.getpid(), signal.SIGTERM)                   # after: ignored while the CLI reports and exits
        time.sleep(0.05)
        assert seen == []
        signal.signal(signal.SIGTERM, before)
        with runner.sigterm_as_interrupt():                    # no SIGTERM: the handler before is back at the end
            pass
        assert signal.getsignal(signal.SIGTERM) is before
    finally:
        signal.signal(signal.SIGTERM, saved)


@pytest.fixture
def start():
    """Start the CLI in a process group of its own; at the end of the test the group is killed if still there
    (a failing test leaves no sweep running)."""
    started: list[subprocess.Popen] = []

    def run(args: list[str], cwd: Path) -> subprocess.Popen:
        p = subprocess.Popen([sys.executable, "-m", "twin.cli", *args], cwd=cwd, env=_env(), stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, start_new_session=True,
                             preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        started.append(p)
        return p
    yield run
    for p in started:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        p.wait()


def _wait_for_a_run_file(p: subprocess.Popen, out: Path) -> None:
    t0 = time.monotonic()
    while not (out / "runs").is_dir() or not list((out / "runs").glob("*.json")):
        assert p.poll() is None and time.monotonic() - t0 < 120, p.communicate()
        time.sleep(0.02)


def _assert_reaped(children) -> None:
    import psutil
    for c in children:
        try:
            status = c.status()
        except psutil.NoSuchProcess:
            continue
        assert not c.is_running(), f"worker {c.pid} outlived the sweep ({status}, {c.name()}, parent {c.ppid()})"


def _resume(err: str, cwd: Path) -> subprocess.CompletedProcess:
    cmd = shlex.split(err.split("The same command resumes: ")[1].strip())
    assert cmd[0] == "ptz-twin"
    return subprocess.run([sys.executable, "-m", "twin.cli", *cmd[1:]], cwd=cwd, env=_env(), capture_output=True,
                          text=True, timeout=300)


def test_sigterm_to_the_process_group_stops_a_sweep_as_ctrl_c_does_with_status_143(tmp_path, start):
    """As ``timeout 20 ptz-twin sweep ...`` sends it: SIGTERM to the process, then to its group (the workers too, and
    the process a second time)."""
    import psutil
    spec = _spec(tmp_path, LONG)
    out = tmp_path / "out"
    p = start(["sweep", spec.name, "--jobs", "2", "--out", "out", "--quiet"], tmp_path)
    _wait_for_a_run_file(p, out)
    children = psutil.Process(p.pid).children(recursive=True)
    assert children, "no worker process"
    os.kill(p.pid, signal.SIGTERM)            # what coreutils' timeout does: the command, then its group
    os.killpg(p.pid, signal.SIGTERM)
    stdout, err = p.communicate(timeout=60)
    assert p.returncode == 143, err
    assert "interrupted (SIGTERM)" in err and "The same command resumes: ptz-twin sweep" in err, err
    assert "Traceback" not in err and stdout == ""
    _assert_reaped(children)
    assert not list(out.rglob("*.tmp")) and not (out / "results.parquet").exists()
    kept = list((out / "runs").glob("*.json"))
    for f in kept + list((out / "baselines").glob("*.json")):
        json.loads(f.read_text())
    assert f"{len(kept)} finished runs kept" in err
    r = _resume(err, tmp_path)
    assert r.returncode == 0, r.stderr
    assert f"16 runs ({16 - len(kept)} run now, {len(kept)} from before" in r.stdout, r.stdout
    assert 16 - len(kept) > 0                  # it was stopped, not finished


@pytest.mark.parametrize("sig, status", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_an_interrupted_tune_keeps_its_runs_and_the_printed_command_keeps_trials(tmp_path, start, sig, status):
    import psutil
    spec = _spec(tmp_path, TUNE, "tune.toml")
    out = tmp_path / "out"
    p = start(["tune", spec.name, "--jobs", "2", "--out", "out", "--trials", "3", "--quiet"], tmp_path)
    _wait_for_a_run_file(p, out)
    children = psutil.Process(p.pid).children(recursive=True)
    p.send_signal(sig)                       # the main process alone (kill PID)
    _, err = p.communicate(timeout=60)
    assert p.returncode == status, err
    assert ("interrupted (SIGTERM)" in err) == (sig == signal.SIGTERM) and "Traceback" not in err, err
    assert "--trials 3" in err, err
    _assert_reaped(children)
    assert not list(out.rglob("*.tmp")) and not (out / "best.toml").exists()
    r = _resume(err, tmp_path)
    assert r.returncode == 0, r.stderr
    assert "3 trials" in r.stdout, r.stdout
    assert len((out / "trials.csv").read_text().strip().splitlines()) == 1 + 3


def test_sigterm_stops_a_ray_local_sweep_too(tmp_path, start):
    """``ray.init`` installs a SIGTERM handler of its own (sys.exit(15)); the sweep's survives it."""
    pytest.importorskip("ray")
    spec = _spec(tmp_path, LONG)
    out = tmp_path / "out"
    p = start(["sweep", spec.name, "--ray", "local", "--jobs", "2", "--out", "out", "--quiet"], tmp_path)
    _wait_for_a_run_file(p, out)
    p.terminate()
    _, err = p.communicate(timeout=120)
    assert p.returncode == 143, err
    assert "interrupted (SIGTERM)" in err and "--ray local --out out" in err and "Traceback" not in err, err
    assert not list(out.rglob("*.tmp")) and not (out / "results.parquet").exists()

"""Long runs (issue 12 sec. 4): a streamed run's memory does not grow with its duration; a run that cannot fit
(memory for a run kept whole, disk for a streamed one) is refused before it starts, with one line.

The whole-run estimate is the measured straight line of twin/loop/recorder.py (docs/speed.md): here it is checked
against the arrays a run really holds (it must not be below them). A streamed run's peak is measured with
tracemalloc (numpy's buffers included) at two durations. The CLI's refusal is exercised end to end.
"""
from __future__ import annotations

import time
import tracemalloc

import pytest

import twin.run as tr
from twin.cli import main as cli_main
from twin.evaluation import streaming as S
from twin.loop import recorder as R


def _held_bytes(r) -> int:
    return sum(v.nbytes for tab in (r.ticks, r.fine, r.imu, r.diagnostics) for v in tab.values())


def test_the_estimate_covers_what_a_run_holds_per_simulated_second():
    a, b = (tr.run("boat", "hold", duration_s=d, seed=0, baseline=False) for d in (1.0, 3.0))
    per_s = (_held_bytes(b) - _held_bytes(a)) / 2.0          # the recorded arrays' growth, full rate
    assert per_s > 0
    # the run and its hold baseline each hold their tables; the estimate's line must be steeper than both together
    assert R.PEAK_PER_SIM_S_BYTES >= 2 * per_s
    assert R.peak_memory_bytes(600, rrd=True) > R.peak_memory_bytes(600, rrd=False) > R.peak_memory_bytes(60, False)
    assert R.peak_memory_bytes(3600, rrd=False) == R.peak_memory_bytes(1e5, rrd=False)    # streamed: a constant


def _peak_traced_bytes(duration_s: float) -> int:
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        r = tr.run("boat", "hold", duration_s=duration_s, seed=0, baseline=False, segment_s=1.0, record=False)
        peak = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    assert r.meta["stream"]["segments"] == int(duration_s)
    return peak, r


def test_a_streamed_runs_peak_memory_does_not_grow_with_its_duration(monkeypatch):
    # the limits that bound memory, small enough to be reached at both durations (the real ones bound at ~60 MB)
    monkeypatch.setattr(R, "MAX_TICK_ROWS", 50)       # the decimated tables
    monkeypatch.setattr(R, "MAX_FINE_ROWS", 250)
    monkeypatch.setattr(R, "MAX_IMU_ROWS", 250)
    monkeypatch.setattr(S, "READ_ROWS", 500)          # the metrics' final pass over the spool
    monkeypatch.setattr(S, "SELECT_LIMIT", 1000)
    short, _ = _peak_traced_bytes(10.0)
    long_, r = _peak_traced_bytes(40.0)
    assert len(r.ticks["t_s"]) <= 50 and len(r.fine["t_s"]) <= 250 and len(r.imu["t_s"]) <= 250
    # what keeping the 30 s more at full rate would hold: every column of the three tables at its rate
    cols = {k: sum(v[:1].size for v in getattr(r, k).values()) for k in ("ticks", "fine", "imu")}
    full_rate_growth = 30.0 * 8 * (20 * cols["ticks"] + 200 * cols["fine"] + 500 * cols["imu"])
    assert full_rate_growth > 2.5e6
    assert long_ - short < 0.05 * full_rate_growth, (short, long_, full_rate_growth)


def test_memory_check_accepts_an_hour_and_refuses_what_does_not_fit_naming_the_longest_that_does():
    avail = 8e9
    assert R.memory_check(3600, rrd=True, available_bytes=avail, disk_free_bytes=1e12) is None
    assert R.memory_check(600, rrd=False, available_bytes=avail) is None          # kept whole: the memory line
    msg = R.memory_check(600, rrd=False, available_bytes=0.5e9)
    assert msg is not None and "\n" not in msg and "--duration 600 s" in msg and "memory" in msg
    fit = float(msg.split("the longest that fits is about ")[1].split(" s")[0])
    assert R.memory_check(fit * 0.99, rrd=False, available_bytes=0.5e9) is None
    assert R.memory_check(fit * 1.02, rrd=False, available_bytes=0.5e9, stream=False) is not None
    # a streamed run: memory is the same at any duration; the disk its files need is what can refuse it
    assert R.peak_memory_bytes(1e5, rrd=True) == R.peak_memory_bytes(700, rrd=True)
    assert R.memory_check(1e5, rrd=True, available_bytes=avail, disk_free_bytes=1e12) is None
    msg = R.memory_check(1e6, rrd=False, available_bytes=avail, disk_free_bytes=10e9)
    assert msg is not None and "\n" not in msg and "--duration 1e+06 s" in msg and "disk" in msg
    fit = float(msg.split("the longest that fits is about ")[1].split(" s")[0])
    assert R.memory_check(fit * 0.99, rrd=False, available_bytes=avail, disk_free_bytes=10e9) is None
    assert R.memory_check(fit * 1.02, rrd=False, available_bytes=avail, disk_free_bytes=10e9) is not None
    assert R.memory_check(3600, rrd=False, processes=4, available_bytes=R.peak_memory_bytes(3600, False) * 2,
                          disk_free_bytes=1e12) is not None      # four parallel processes need four times as much


def test_the_cli_refuses_a_run_that_cannot_fit_before_starting(tmp_path, capsys):
    t0 = time.perf_counter()
    status = cli_main(["run", "boat", "--duration", "1e9", "--no-rrd", "--out", str(tmp_path / "x")])
    assert status != 0 and time.perf_counter() - t0 < 20     # refused up front, not after simulating
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "disk" in err and "free" in err
    assert not (tmp_path / "x").exists()
    status = cli_main(["run", "boat", "--duration", "1e6", "--video", "--out", str(tmp_path / "y")])
    err = capsys.readouterr().err.strip()                    # a video keeps its run whole: memory refuses it
    assert status != 0 and err.count("\n") == 0 and "memory" in err and not (tmp_path / "y").exists()

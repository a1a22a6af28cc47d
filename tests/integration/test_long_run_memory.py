"""Long runs (issue 12 sec. 4): a duration whose memory cannot fit is refused before it starts, with one line.

The estimate is the measured straight line of twin/loop/recorder.py (docs/speed.md): here it is checked against
the arrays a run really holds (it must not be below them) and the CLI's refusal is exercised end to end.
"""
from __future__ import annotations

import time

import pytest

import twin.run as tr
from twin.cli import main as cli_main
from twin.loop import recorder as R


def _held_bytes(r) -> int:
    return sum(v.nbytes for tab in (r.ticks, r.fine, r.imu, r.diagnostics) for v in tab.values())


def test_the_estimate_covers_what_a_run_holds_per_simulated_second():
    a, b = (tr.run("boat", "hold", duration_s=d, seed=0, baseline=False) for d in (1.0, 3.0))
    per_s = (_held_bytes(b) - _held_bytes(a)) / 2.0          # the recorded arrays' growth, full rate
    assert per_s > 0
    # the run and its hold baseline each hold their tables; the estimate's line must be steeper than both together
    assert R.PEAK_PER_SIM_S_BYTES >= 2 * per_s
    assert R.peak_memory_bytes(3600, rrd=True) > R.peak_memory_bytes(3600, rrd=False) > R.peak_memory_bytes(60, False)


def test_memory_check_accepts_an_hour_and_refuses_what_does_not_fit_naming_the_longest_that_does():
    avail = 8e9
    assert R.memory_check(3600, rrd=True, available_bytes=avail) is None
    msg = R.memory_check(1e6, rrd=False, available_bytes=avail)
    assert msg is not None and "\n" not in msg and "--duration 1e+06 s" in msg
    fit = float(msg.split("the longest that fits is about ")[1].split(" s")[0])
    assert R.memory_check(fit * 0.99, rrd=False, available_bytes=avail) is None
    assert R.memory_check(fit * 1.02, rrd=False, available_bytes=avail) is not None
    assert R.memory_check(3600, rrd=False, processes=4, available_bytes=R.peak_memory_bytes(3600, False) * 2) \
        is not None                                        # four parallel processes need four times as much


def test_the_cli_refuses_a_run_that_cannot_fit_before_starting(tmp_path, capsys):
    t0 = time.perf_counter()
    status = cli_main(["run", "boat", "--duration", "1e9", "--no-rrd", "--out", str(tmp_path / "x")])
    assert status != 0 and time.perf_counter() - t0 < 20     # refused up front, not after simulating
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "needs about" in err and "available" in err
    assert not (tmp_path / "x").exists()

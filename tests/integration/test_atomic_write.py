"""An interrupted write leaves no half-written output (issue 13, sec. 3): RunResult.write and the faults files."""
from __future__ import annotations

import json

import pytest

from twin.faults import campaign
from twin.run import run


@pytest.fixture(scope="module")
def result():
    return run("step-tilt-5", "pid-joint", duration_s=1.0, seed=0, baseline=False)


def test_an_interrupted_run_write_leaves_nothing(result, tmp_path, monkeypatch):
    out = tmp_path / "run"
    import twin.run as tr

    def boom(*a, **k):                      # Ctrl-C in the middle: metrics.json is written, the CSV is not
        raise KeyboardInterrupt
    monkeypatch.setattr(tr, "write_timeseries_csv", boom)
    with pytest.raises(KeyboardInterrupt):
        result.write(out, rrd=False, plots=False)
    assert out.is_dir() and list(out.iterdir()) == []      # no metrics.json, no temporary folder


def test_a_complete_write_has_every_file(result, tmp_path):
    out = tmp_path / "run"
    paths = result.write(out, rrd=True, plots=False)
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "recording.rrd", "scenario.resolved.toml",
                                                      "timeseries.csv"]
    assert json.loads(paths["metrics"].read_text())["controller"] == "pid-joint"
    custom = tmp_path / "elsewhere" / "x.rrd"
    paths = result.write(tmp_path / "run2", rrd=custom, plots=False)
    assert paths["recording"] == custom and custom.stat().st_size > 0
    assert sorted(p.name for p in (tmp_path / "run2").iterdir()) == ["metrics.json", "scenario.resolved.toml",
                                                                   "timeseries.csv"]


def test_an_interrupted_faults_write_keeps_the_old_file(tmp_path, monkeypatch):
    p = tmp_path / "faults.json"
    campaign.atomic_write_text(p, "old\n")
    with pytest.raises(TypeError):                 # the write itself fails half-way (not a str)
        campaign.atomic_write_text(p, 12345)
    import os

    def cut(src, dst):                             # Ctrl-C after the new text is on disk, before the rename
        raise KeyboardInterrupt
    monkeypatch.setattr(os, "replace", cut)
    with pytest.raises(KeyboardInterrupt):
        campaign.atomic_write_text(p, "new\n")
    monkeypatch.undo()
    assert p.read_text() == "old\n"
    assert [x.name for x in tmp_path.iterdir()] == ["faults.json"]

"""Scenario files, the run API and the CLI: every scenario runs, determinism, errors, outputs."""
from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from scenarios.loader import ScenarioError, builtin_names, load, parse
from twin import cli
from twin.evaluation.metrics import los_error_rad
from controllers.core.overrides import OverrideError
from twin.run import run

SHORT_S = 2.0


@pytest.mark.parametrize("name", builtin_names())
def test_every_scenario_loads_and_runs_a_short_version(name):
    r = run(name, duration_s=SHORT_S, baseline=False)
    m = r.metrics
    assert m["scenario"] == name and m["duration_s"] == SHORT_S
    json.dumps(m, allow_nan=False)
    # a controller's power-on still phase (predictive's self-calibration) runs before the scenario's clock starts
    assert len(r.ticks["t_s"]) == round((SHORT_S + r.meta.get("power_on_still_s", 0.0)) / 0.05)
    assert np.isfinite(r.ticks["cam_quat_ned_wxyz"]).all()


def test_same_seed_gives_identical_metrics_except_wall_time():
    a = run("shakespear", duration_s=3.0, seed=4).metrics
    b = run("shakespear", duration_s=3.0, seed=4).metrics
    for m in (a, b):
        m.pop("wall_s"), m.pop("realtime_factor")
    assert a == b


def test_unknown_keys_are_errors_not_ignored():
    with pytest.raises(ScenarioError, match="unknown key 'duraton_s'"):
        parse({"duraton_s": 3}, "x")
    with pytest.raises(ScenarioError, match="unknown key"):
        parse({"desired": {"pitch": 3}}, "x")
    with pytest.raises(ScenarioError, match=r"\[base\]"):
        parse({"base": {"kind": "boat", "sea_stat": 3}}, "x").make_base()
    with pytest.raises(ScenarioError, match="unknown scenario 'nope'"):
        load("nope")
    with pytest.raises(OverrideError, match="no field 'tilt_ration'"):
        run("step-tilt-5", duration_s=0.5, overrides={"model.gimbal.tilt_ration": 3.0})
    with pytest.raises(OverrideError, match="tilt_ratio"):
        run("step-tilt-5", duration_s=0.5, overrides={"model.gimbal.tilt_ratio": -3.0})


def test_a_user_file_works_like_a_name(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text('description = "mine"\nduration_s = 1.0\n[base]\nkind = "shaker"\n[overrides]\n'
                 '"model.drive.command_latency_s" = 0.004\n')
    r = run(str(f))
    assert r.metrics["scenario"] == "mine"


def test_timeseries_carries_the_truth_to_recompute_the_los_error(tmp_path):
    r = run("shakespear", duration_s=4.0, seed=1, baseline=False)
    paths = r.write(tmp_path, rrd=False, plots=False)
    with open(paths["timeseries"]) as fh:
        rows = list(csv.DictReader(fh))
    a = np.array([[float(row[f"optical_axis_ned_{c}"]) for c in "ned"] for row in rows])
    b = np.array([[float(row[f"optical_axis_desired_ned_{c}"]) for c in "ned"] for row in rows])
    los_csv = np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.sum(a * b, axis=1)))
    los_q = np.degrees(los_error_rad(r.ticks["cam_quat_ned_wxyz"], r.ticks["desired_quat_ned_wxyz"]))
    np.testing.assert_allclose(los_csv, los_q, atol=1e-9)
    assert np.allclose(np.linalg.norm(a, axis=1), 1.0)


def _cli(*args, cwd=None) -> subprocess.CompletedProcess:
    env = {**os.environ, "CI": "1", "MUJOCO_GL": "egl"}
    return subprocess.run([sys.executable, "-m", "twin.cli", *args], capture_output=True, text=True, cwd=cwd, env=env,
                          timeout=300)


@pytest.mark.parametrize("args, needle", [
    (("run", "nope"), "unknown scenario 'nope'"),
    (("run", "boat", "--set", "model.gimbal.tilt_ration=3"), "no field 'tilt_ration'"),
    (("run", "boat", "--set", "model.gimbal.tilt_ratio=-3"), "tilt_ratio = -3"),
    (("run", "boat", "--set", "garbage"), "expected dotted.key=value"),
    (("run", "/nonexistent/file.toml"), "does not exist"),
    (("run", "boat", "--controller", "nope"), "unknown controller 'nope'"),
])
def test_cli_errors_are_one_clear_line(args, needle):
    p = _cli(*args)
    assert p.returncode == cli.EXIT_USAGE
    assert needle in p.stderr
    assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1


def test_cli_run_writes_outputs_and_the_recording_verifies(tmp_path):
    out = tmp_path / "out"
    p = _cli("run", "shakespear", "--duration", "10", "--out", str(out), "--seed", "2")
    assert p.returncode == 0, p.stderr
    assert "LOS error" in p.stdout and "rerun " in p.stdout
    for f in ("metrics.json", "timeseries.csv", "recording.rrd", "tracking.png", "stabilization_error.png"):
        assert (out / f).is_file(), f
    m = json.loads((out / "metrics.json").read_text())
    for key in ("scenario", "seed", "duration_s", "controller", "wall_s", "realtime_factor", "los_error_deg",
                "roll_error_deg", "attenuation_db", "image_motion_px", "pan", "tilt", "estimation_error_deg"):
        assert key in m, key
    rerun = Path(sys.executable).with_name("rerun")
    v = subprocess.run([str(rerun), "rrd", "verify", str(out / "recording.rrd")], capture_output=True, text=True,
                       env={**os.environ, "CI": "1"}, timeout=120)
    assert v.returncode == 0 and "1 file verified" in (v.stdout + v.stderr)


def test_cli_batch_writes_an_aggregate_table(tmp_path):
    p = _cli("run", "step-pan-5", "--duration", "2", "--seeds", "0-2", "--jobs", "2", "--out", str(tmp_path))
    assert p.returncode == 0, p.stderr
    agg = json.loads((tmp_path / "aggregate.json").read_text())
    assert agg["seeds"] == [0, 1, 2] and len(agg["runs"]) == 3
    los = agg["metrics"]["los_error_deg.rms"]
    vals = sorted(r["los_error_deg"]["rms"] for r in agg["runs"])
    assert los["median"] == pytest.approx(vals[1])


def test_cli_list_names_scenarios_and_controllers():
    p = _cli("list")
    assert p.returncode == 0
    for name in ("boat", "shakespear", "robot-arm", "thesis", "hold"):
        assert name in p.stdout


def test_wheel_installs_and_ships_models_and_scenarios(tmp_path):
    """`pip install .` (not editable) works from any folder: the model and scenario files are in the wheel."""
    root = Path(__file__).resolve().parents[2]
    target = tmp_path / "site"
    p = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                        "--target", str(target), str(root)], capture_output=True, text=True, timeout=300,
                       cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    code = ("import models, scenarios.loader as L; print(models.path('q6155e/gimbal.xml')); "
            "print(len(L.builtin_names()))")
    q = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path,
                       env={**os.environ, "PYTHONPATH": str(target)}, timeout=120)
    assert q.returncode == 0, q.stderr
    lines = q.stdout.split()
    assert str(target) in lines[0] and int(lines[1]) == len(builtin_names())


def test_camera_view_renders_headless_into_the_recording(tmp_path):
    r = run("shakespear", duration_s=2.0, seed=0, baseline=False, camera_fps=2.0)
    t, frames = r.camera_frames
    assert frames.shape == (4, 240, 320, 3) and frames.dtype == np.uint8
    np.testing.assert_allclose(t, [0.0, 0.5, 1.0, 1.5])
    assert frames.std() > 5.0                       # sky, sea and landmarks, not a blank frame
    path = r.write(tmp_path, plots=False)["recording"]
    from rerun.chunk import RrdReader
    paths = {c.entity_path for c in RrdReader(str(path)).store().stream()}
    assert "/world/camera/image" in paths


def test_cli_identify_prints_and_writes_json(tmp_path):
    p = _cli("identify", "--axis", "tilt", "--out", str(tmp_path))
    assert p.returncode == 0, p.stderr
    doc = json.loads((tmp_path / "identify-tilt.json").read_text())
    assert set(doc) >= {"a_rad_s", "delay_s", "fit_residual_rms_rad_s"}
    assert json.loads(p.stdout)["a_rad_s"] == doc["a_rad_s"]

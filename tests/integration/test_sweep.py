"""``ptz-twin sweep``: the run table, hold baselines computed once and reused, resume, Ray = local, spec errors.

The sweep runs on two short scenario files (a still start of 2.5 s for the gyro calibration, a 1 s fade-in, 6 s in
all) so that the whole module stays within seconds. Every number is checked against an independent source: a
direct ``twin.run.run`` (which simulates its own baseline), the hold controller's own run on the same base (the
attenuation's definition), numpy over the results table (the aggregates), a closed form (saturated fraction).
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from twin.cli import main
from twin.sweep.runner import WALL_COLUMNS, saturated_fraction
from twin.sweep.spec import SpecError, load_sweep
from twin.sweep.tables import read_results

pytestmark = pytest.mark.integration

SHAKER = """description = "test: the shaker after a short still start"
duration_s = 6.0
seed = 0
[base]
kind = "shaker"
start_still_s = 2.5
fade_in_s = 1.0
"""
BOAT = """description = "test: sea state 4 beam seas after a short still start"
duration_s = 6.0
seed = 0
[base]
kind = "boat"
start_still_s = 2.5
fade_in_s = 1.0
sea_state = 4
wave_heading_deg = 90.0
[mount]
lever_arm_frd_m = [1.0, 0.0, -3.0]
[initial]
pan_deg = 90.0
tilt_deg = -5.0
[desired]
pitch_deg = -5.0
yaw_deg = 90.0
"""
SPEC = """description = "test sweep"
scenarios = ["t-shaker.toml", "t-boat.toml"]
controllers = ["thesis", "hold"]
seeds = [0, 1]
duration_s = 6.0
metrics = ["los_error_deg.rms", "attenuation_db"]
"""


def _write_spec(folder: Path, text: str = SPEC, name: str = "spec.toml") -> Path:
    (folder / "t-shaker.toml").write_text(SHAKER)
    (folder / "t-boat.toml").write_text(BOAT)
    p = folder / name
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """The tiny sweep, once: 2 scenarios x 2 controllers x 2 seeds on 2 local processes."""
    d = tmp_path_factory.mktemp("sweep")
    spec = _write_spec(d)
    out = d / "out"
    assert main(["sweep", str(spec), "--jobs", "2", "--out", str(out), "--quiet"]) == 0
    return SimpleNamespace(dir=d, spec=spec, out=out, rows=read_results(out / "results.parquet"))


def _key(r):
    return (r["scenario"], r["controller"], r["seed"])


def test_one_row_per_run_with_every_metric(swept):
    rows = swept.rows
    assert len(rows) == 8 and len({r["run_id"] for r in rows}) == 8
    assert sorted(_key(r) for r in rows) == sorted((s, c, k) for s in ("t-shaker", "t-boat")
                                                   for c in ("thesis", "hold") for k in (0, 1))
    assert all(r["status"] == "ok" for r in rows)
    for col in ("los_error_deg.rms", "image_motion_px.tele.rms", "pan.lost_steps", "roll_error_deg.max",
                "saturated_fraction.tilt"):
        assert col in rows[0]
    assert len(list((swept.out / "runs").glob("*.json"))) == 8
    for name in ("results.csv", "aggregate.parquet", "aggregate.csv", "summary.md", "plots/los_error_deg.rms.png",
                 "plots/attenuation_db.png"):
        assert (swept.out / name).stat().st_size > 0, name
    assert not list(swept.out.rglob("*.tmp"))


def test_a_row_is_what_a_direct_run_gives(swept):
    """The sweep's row (baseline computed once, handed over) equals twin.run.run simulating its own baseline."""
    import twin.run
    r = twin.run.run(str(swept.dir / "t-boat.toml"), "thesis", duration_s=6.0, seed=1)
    row = next(x for x in swept.rows if _key(x) == ("t-boat", "thesis", 1))
    for k in ("los_error_deg.rms", "image_motion_px.tele.rms", "tilt.tracking_error_deg.rms", "attenuation_db",
              "los_error_hold_deg.rms"):
        a, b = row[k], r.metrics
        for part in k.split("."):
            b = b[part]
        assert a == pytest.approx(b, rel=1e-12), k


def test_hold_baselines_once_per_scenario_and_seed_and_they_are_the_hold_runs(swept):
    """4 baselines for 8 runs (the hold runs need none); the attenuation of each stabilized run is 20 log10 of the
    hold run's LOS RMS over its own: the definition, from another run of the sweep."""
    bases = [json.loads(p.read_text()) for p in (swept.out / "baselines").glob("*.json")]
    assert sorted((b["scenario"].split("/")[-1], b["seed"]) for b in bases) == sorted(
        (f"t-{s}.toml", k) for s in ("shaker", "boat") for k in (0, 1))
    by = {_key(r): r for r in swept.rows}
    for s in ("t-shaker", "t-boat"):
        for seed in (0, 1):
            hold, th = by[(s, "hold", seed)], by[(s, "thesis", seed)]
            assert th["los_error_hold_deg.rms"] == pytest.approx(hold["los_error_deg.rms"], rel=1e-12)
            assert th["attenuation_db"] == pytest.approx(
                20 * math.log10(hold["los_error_deg.rms"] / th["los_error_deg.rms"]), rel=1e-12)
            assert th["attenuation_db"] > 3.0      # the stabilizer works on both bases


def test_aggregates_are_the_statistics_of_the_rows(swept):
    import pyarrow.parquet as pq
    agg = pq.read_table(swept.out / "aggregate.parquet").to_pylist()
    for a in (x for x in agg if x["metric"] in ("los_error_deg.rms", "image_motion_px.wide.p95")):
        v = [r[a["metric"]] for r in swept.rows if (r["scenario"], r["controller"]) == (a["scenario"], a["controller"])]
        assert a["n"] == 2
        assert a["median"] == pytest.approx(np.median(v)) and a["p95"] == pytest.approx(np.percentile(v, 95))
        assert a["max"] == max(v) and a["min"] == min(v)


def test_resume_runs_only_what_is_missing(swept, tmp_path, capsys):
    out = tmp_path / "out"
    import shutil
    shutil.copytree(swept.out, out)
    files = sorted((out / "runs").glob("*.json"))
    gone, truncated = files[0], files[1]
    gone.unlink()
    truncated.write_text(truncated.read_text()[:40])        # as if written by a writer without temp+rename
    (out / "runs" / ".stale.json.123.tmp").write_text("{")    # a temporary an interrupt left behind
    before = {p.name: p.stat().st_mtime_ns for p in files[2:]}
    capsys.readouterr()
    assert main(["sweep", str(swept.spec), "--jobs", "1", "--out", str(out), "--quiet"]) == 0
    assert "(2 run now, 6 from before, 0 hold baselines)" in capsys.readouterr().out
    assert {p.name: p.stat().st_mtime_ns for p in files[2:]} == before
    assert not list(out.rglob("*.tmp"))
    strip = lambda rows: sorted(({k: v for k, v in r.items() if k not in WALL_COLUMNS} for r in rows), key=_key)  # noqa: E731
    assert strip(read_results(out / "results.parquet")) == strip(swept.rows)


def test_ray_local_gives_the_rows_of_local_processes(swept, tmp_path):
    """The shaker half of the sweep on Ray (num_cpus = 2): the same rows, bit for bit, but the wall time."""
    pytest.importorskip("ray")
    spec = _write_spec(tmp_path, SPEC.replace('["t-shaker.toml", "t-boat.toml"]', '["t-shaker.toml"]'), "ray.toml")
    # (another folder: the run ids depend on the scenario's content, not its path)
    out = tmp_path / "ray"
    assert main(["sweep", str(spec), "--ray", "local", "--jobs", "2", "--out", str(out), "--quiet"]) == 0
    strip = lambda rows: sorted(({k: v for k, v in r.items() if k not in WALL_COLUMNS} for r in rows), key=_key)  # noqa: E731
    rows = read_results(out / "results.parquet")
    assert len(rows) == 4
    assert strip(rows) == strip(r for r in swept.rows if r["scenario"] == "t-shaker")


@pytest.mark.parametrize("extra, needle", [
    ('[grid]\n"controller.pan_pid.gains.kp" = [1.0, 2.0]\n', "controller.pan_pid.gains.kp"),
    ('[grid]\n"controller.pan_pid.gains.k_rad_s_per_rad" = [-1.0]\n', "k_rad_s_per_rad"),
    ('[overrides]\n"model.gimbal.tilt_ratio" = "four"\n', "model.gimbal.tilt_ratio"),
    ('sed = [0]\n', "unknown key sed"),
    ('[random]\nsamples = 2\n[random.params]\n"controller.pan_pid.gains.ti_s" = {low = 2.0, high = 1.0}\n',
     'random.params."controller.pan_pid.gains.ti_s".high'),
])
def test_bad_spec_is_one_line_exit_2_naming_the_key(tmp_path, capsys, extra, needle):
    spec = _write_spec(tmp_path, SPEC + extra)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ptz-twin: error: ") and "\n" not in err
    assert str(spec) in err and needle in err
    assert not out.exists()


def test_bad_spec_values(tmp_path):
    spec = _write_spec(tmp_path, SPEC.replace("seeds = [0, 1]", 'seeds = "3-1"'))
    with pytest.raises(SpecError, match=r"seeds = '3-1' is not allowed"):
        load_sweep(spec)
    spec = _write_spec(tmp_path, SPEC.replace('"hold"]', '"nope"]'))
    with pytest.raises(SpecError, match=r"controllers\[1\] = 'nope' is not a registered controller"):
        load_sweep(spec)
    spec = _write_spec(tmp_path, SPEC.replace("t-boat.toml", "missing.toml"))
    with pytest.raises(SpecError, match=r"scenarios\[1\] = 'missing.toml'"):
        load_sweep(spec)


def test_configurations_cross_product_and_seeded_draws(tmp_path):
    text = SPEC + ('[grid]\n"controller.estimator.kind" = ["kalman", "complementary"]\n'
                   '"model.drive.command_latency_s" = [0.004, 0.008, 0.016]\n'
                   '[random]\nsamples = 4\nseed = 7\n[random.params]\n'
                   '"controller.pan_pid.gains.k_rad_s_per_rad" = {low = 2.0, high = 20.0, log = true}\n')
    spec = load_sweep(_write_spec(tmp_path, text), check=False)
    configs = spec.configurations()
    assert len(configs) == 2 * 3 * 4
    assert {(c["controller.estimator.kind"], c["model.drive.command_latency_s"]) for c in configs} == {
        (k, lat) for k in ("kalman", "complementary") for lat in (0.004, 0.008, 0.016)}
    ks = [c["controller.pan_pid.gains.k_rad_s_per_rad"] for c in configs]
    assert len(set(ks)) == 4 and all(2.0 <= k <= 20.0 for k in ks)
    assert spec.configurations() == configs                                # seeded: the same draws again
    # log-uniform: log(K) is uniform on [log 2, log 20]: its mean over many draws is the middle
    from twin.sweep.spec import Range
    r = Range("k", 2.0, 20.0, log=True)
    rng = np.random.default_rng(0)
    logs = np.log([r.draw(rng) for _ in range(4000)])
    assert np.mean(logs) == pytest.approx(0.5 * (math.log(2) + math.log(20)), abs=0.03)


def test_saturated_fraction_closed_form():
    """10 ticks at 0.1 s, transient 0.35 s: ticks 4..9 count; pan saturated on 3 of them, tilt never."""
    t = np.arange(10) * 0.1
    res = SimpleNamespace(ticks={"t_s": t}, metrics={"transient_s": 0.35},
                          diagnostics={"pan_saturated": np.array([1, 1, 1, 1, 0, 1, 0, 1, 1, 0], float),
                                       "tilt_saturated": np.zeros(10)})
    assert saturated_fraction(res) == {"pan": pytest.approx(3 / 6), "tilt": 0.0}
    res.diagnostics = {}
    assert saturated_fraction(res) == {"pan": None, "tilt": None}


def test_ctrl_c_leaves_only_whole_files_and_exit_130(tmp_path):
    """SIGINT to a running sweep (as Ctrl-C sends it): status 130, one message, no temporary or partial file;
    every file there parses."""
    import signal
    import subprocess
    import sys
    import time
    spec = _write_spec(tmp_path)
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    p = subprocess.Popen([sys.executable, "-m", "twin.cli", "sweep", str(spec), "--jobs", "2", "--out", str(out),
                          "--quiet"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    t0 = time.monotonic()
    while not (out / "baselines").is_dir() or not list((out / "baselines").glob("*.json")):
        assert p.poll() is None and time.monotonic() - t0 < 120, p.communicate()
        time.sleep(0.05)
    os.kill(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "interrupted" in err and "resumes" in err and "Traceback" not in err
    assert not list(out.rglob("*.tmp")) and not (out / "results.parquet").exists()
    for f in list((out / "runs").glob("*.json")) + list((out / "baselines").glob("*.json")):
        json.loads(f.read_text())


def test_the_example_sweep_spec_is_valid():
    spec = load_sweep(Path(__file__).resolve().parents[2] / "scenarios" / "sweeps" / "sea-states.toml")
    assert len(spec.configurations()) == 2 and len(spec.seeds) == 5

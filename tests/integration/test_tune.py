"""``ptz-twin tune``: a handful of trials writes an overrides TOML that ``run --set`` and ``[overrides]`` accept and
that reproduces the tuned runs; the costs are the declared cost recomputed from the run files; the study resumes.

One short scenario (the shaker after a 2.5 s still start, 6 s in all), one tuning seed, one held-out seed.
"""
from __future__ import annotations

import csv
import json
import math
import tomllib
from pathlib import Path
from types import SimpleNamespace

import pytest

from twin.cli import main
from twin.sweep.spec import SpecError, load_tune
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
SPEC = """description = "test tune"
scenarios = ["t-shaker.toml"]
controller = "thesis"
seeds = [10]
holdout_seeds = [0]
duration_s = 6.0
trials = 3
sampler_seed = 0

[params]
"controller.tilt_pid.gains.k_rad_s_per_rad" = {low = 2.0, high = 20.0, log = true}
"controller.tilt_pid.gains.td_s" = {low = 0.0, high = 0.05}

[cost]
"image_motion_px.tele.rms" = {weight = 2.0, relative = true}
"tilt.lost_steps" = 0.01
"saturated_fraction.tilt" = 2.0
"""
KEYS = ("controller.tilt_pid.gains.k_rad_s_per_rad", "controller.tilt_pid.gains.td_s")


def _spec(folder: Path, text: str = SPEC) -> Path:
    (folder / "t-shaker.toml").write_text(SHAKER)
    p = folder / "tune.toml"
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    d = tmp_path_factory.mktemp("tune")
    spec = _spec(d)
    out = d / "out"
    assert main(["tune", str(spec), "--jobs", "1", "--out", str(out), "--quiet"]) == 0
    return SimpleNamespace(dir=d, spec=spec, out=out, best=tomllib.loads((out / "best.toml").read_text()))


def _trials(out: Path) -> list[dict]:
    with open(out / "trials.csv") as f:
        return list(csv.DictReader(f))


def test_outputs_and_best_overrides(tuned):
    for name in ("study.db", "trials.csv", "convergence.png", "report.md", "holdout/results.parquet",
                 "holdout/summary.md"):
        assert (tuned.out / name).stat().st_size > 0, name
    best = tuned.best["overrides"]
    assert set(best) == set(KEYS)
    assert 2.0 <= best[KEYS[0]] <= 20.0 and 0.0 <= best[KEYS[1]] <= 0.05
    trials = _trials(tuned.out)
    assert len(trials) == 3 and trials[0]["note"] == "hand design"
    assert float(trials[0][KEYS[0]]) == 6.38 and float(trials[0][KEYS[1]]) == 0.01   # PidGains' defaults
    costs = [float(t["cost"]) for t in trials if t["state"] == "COMPLETE"]
    assert min(costs) == pytest.approx(min(float(t["cost"]) for t in trials if t["cost"]))
    report = (tuned.out / "report.md").read_text()
    assert "## Held-out seeds [0]" in report and "image_motion_px.tele.rms" in report
    assert not list(tuned.out.rglob("*.tmp"))


def test_costs_are_the_declared_cost_of_the_runs(tuned):
    """Each trial's cost recomputed from its run file: 2 tele / hand tele + 0.01 lost steps + 2 x saturated fraction."""
    runs = [json.loads(p.read_text()) for p in (tuned.out / "runs").glob("*.json")]
    hand = next(r for r in runs if r["seed"] == 10 and r["config_id"] == _config_of(runs, 6.38, 0.01))
    for t in _trials(tuned.out):
        k, td = float(t[KEYS[0]]), float(t[KEYS[1]])
        r = next(r for r in runs if r["seed"] == 10 and r["config_id"] == _config_of(runs, k, td))
        want = (2.0 * r["image_motion_px.tele.rms"] / hand["image_motion_px.tele.rms"] + 0.01 * r["tilt.lost_steps"]
                + 2.0 * r["saturated_fraction.tilt"])
        assert float(t["cost"]) == pytest.approx(want, rel=1e-12)
    assert float(_trials(tuned.out)[0]["cost"]) == pytest.approx(2.0 + 0.01 * hand["tilt.lost_steps"]
                                                                + 2.0 * hand["saturated_fraction.tilt"])


def _config_of(runs, k, td):
    """The config id of the run whose overrides are these gains (the run files carry no overrides: match by the
    gains the tune wrote into trials.csv, through a fresh run task's id)."""
    from twin.sweep.runner import digest
    cfg = {KEYS[0]: k, KEYS[1]: td}
    return "c" + digest({x: cfg[x] for x in sorted(cfg)}, 8)


def test_best_toml_works_with_set_and_overrides_and_reproduces_the_tuned_run(tuned, tmp_path, capsys):
    best = tuned.best["overrides"]
    holdout = [r for r in read_results(tuned.out / "holdout" / "results.parquet")
               if r["config_id"] == _config_of([], best[KEYS[0]], best[KEYS[1]])]
    assert len(holdout) == 1
    want = holdout[0]["los_error_deg.rms"]
    sets = [a for k, v in best.items() for a in ("--set", f"{k}={v!r}")]
    scen = str(tuned.dir / "t-shaker.toml")
    assert main(["run", scen, "--seed", "0", "--no-rrd", "--quiet", "--out", str(tmp_path / "a"), *sets]) == 0
    m = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert m["los_error_deg"]["rms"] == pytest.approx(want, rel=1e-12)
    with_overrides = tmp_path / "tuned-shaker.toml"        # best.toml pasted into a scenario file
    with_overrides.write_text(SHAKER + "\n" + (tuned.out / "best.toml").read_text())
    import twin.run
    r = twin.run.run(str(with_overrides), "thesis", seed=0, baseline=False)
    assert r.metrics["los_error_deg"]["rms"] == pytest.approx(want, rel=1e-12)


def test_resume_adds_only_the_missing_trials(tuned, capsys):
    n_runs = len(list((tuned.out / "runs").glob("*.json")))
    capsys.readouterr()
    assert main(["tune", str(tuned.spec), "--jobs", "1", "--out", str(tuned.out), "--quiet", "--trials", "4"]) == 0
    trials = _trials(tuned.out)
    assert len(trials) == 4 and [t["number"] for t in trials] == ["0", "1", "2", "3"]
    new = len(list((tuned.out / "runs").glob("*.json"))) - n_runs
    assert new in (1, 2)      # the new trial's run (+ its held-out run if it became the best)


@pytest.mark.parametrize("change, needle", [
    (('"tilt.lost_steps" = 0.01', '"tilt.lost_stepz" = 0.01'), 'cost."tilt.lost_stepz" is not a metric'),
    (("holdout_seeds = [0]", "holdout_seeds = [10]"), "holdout_seeds = [10] is not allowed"),
    (('td_s" = {low = 0.0, high = 0.05}', 'td_s" = {low = 0.0, high = 0.05, step = 1}'), "unknown key params."),
    (('"controller.tilt_pid.gains.td_s"', '"controller.tilt_pid.gains.tdd_s"'), "controller.tilt_pid.gains.tdd_s"),
])
def test_bad_tune_spec_is_one_line_exit_2(tmp_path, capsys, change, needle):
    spec = _spec(tmp_path, SPEC.replace(*change))
    assert main(["tune", str(spec), "--jobs", "1", "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ptz-twin: error: ") and "\n" not in err and needle in err and str(spec) in err


def test_a_log_range_must_be_positive(tmp_path):
    with pytest.raises(SpecError, match=r'params."controller.tilt_pid.gains.k_rad_s_per_rad".low = -1.0'):
        load_tune(_spec(tmp_path, SPEC.replace("low = 2.0, high = 20.0, log = true", "low = -1.0, high = 20.0, log = true")))


def test_the_example_tune_spec_is_valid():
    spec = load_tune(Path(__file__).resolve().parents[2] / "scenarios" / "sweeps" / "tune-thesis-pid.toml")
    assert spec.scenarios == ("shakespear", "boat-abeam") and spec.holdout_seeds == (0, 1, 2, 3, 4)
    assert {r.key.split(".")[-1] for r in spec.params} == {"k_rad_s_per_rad", "ti_s", "td_s"}

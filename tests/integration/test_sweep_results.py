"""What a sweep's rows and tables hold: every figure a run alone has (the hold baseline's jitter included), the runs'
warnings, one fixed column layout, metric names and durations checked before anything runs, an aggregate of metrics
only, configurations named by their values.

Independent references: ``twin.run.run`` of the same configuration alone (which simulates its own hold baseline),
runs of the scenario at the durations the check accepts and refuses, numpy over the results table, the code's
own defaults (docs).
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from twin.cli import main
from twin.evaluation.metrics import run_metric_names
from twin.sweep.runner import WALL_COLUMNS, BaselineTask, RunTask, digest, execute, make_tasks, metric_row
from twin.sweep.spec import MIN_STATISTICS_S, SpecError, load_sweep, statistics_window
from twin.sweep.tables import config_labels, read_results, settings

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
# The shaker after a 2.5 s still start and a 1 s fade-in (3.5 s start-up: the statistics open at 3.5 s + min(2 s,
# duration / 4)), with a fault that starts after the run's end: every run of it warns that it was never injected.
FAULT = """description = "test: the shaker, and a fault after the run's end"
duration_s = 6.0
seed = 0
[base]
kind = "shaker"
start_still_s = 2.5
fade_in_s = 1.0
[[faults]]
kind = "encoder_spike"
start_s = 50.0
"""
# Sea state 4 beam seas on a 3 m mast, the camera turned 90 deg (the hold baseline starts at pan/tilt 90/-5 deg).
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
SPEC = """description = "test sweep results"
scenarios = ["t-boat.toml", "t-fault.toml"]
controllers = ["thesis", "hold"]
seeds = [1]
duration_s = 6.0
metrics = ["los_error_deg.rms", "attenuation_jitter_db"]
[grid]
"controller.estimator.kind" = ["kalman", "complementary"]
"""
KIND = "controller.estimator.kind"
#: the figures of a run that come from its hold baseline
BASELINE_KEYS = ("attenuation_db", "attenuation_jitter_db", "los_error_hold_deg.rms", "los_error_hold_deg.p95",
                 "los_error_hold_deg.max", "los_jitter_hold_deg.rms", "los_jitter_hold_deg.p95",
                 "los_jitter_hold_deg.mean_offset_deg.horizontal", "los_jitter_hold_deg.mean_offset_deg.vertical")


def _write(folder: Path, text: str = SPEC, name: str = "spec.toml") -> Path:
    (folder / "t-boat.toml").write_text(BOAT)
    (folder / "t-fault.toml").write_text(FAULT)
    p = folder / name
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """2 scenarios x (thesis with 2 estimators + hold) x 1 seed on 2 local processes: 6 runs, 2 baselines."""
    d = tmp_path_factory.mktemp("results")
    spec = _write(d)
    out = d / "out"
    code = main(["sweep", str(spec), "--jobs", "2", "--out", str(out), "--quiet"])
    assert code == 0
    return SimpleNamespace(dir=d, spec=spec, out=out, rows=read_results(out / "results.parquet"))


def _row(rows, scenario, controller, kind=None):
    return next(r for r in rows if (r["scenario"], r["controller"]) == (scenario, controller)
                and r.get(f"param.{KIND}") == kind)


def _alone(folder: Path, scenario: str, controller: str, seed: int = 1, **overrides):
    import twin.run
    return twin.run.run(str(folder / f"{scenario}.toml"), controller, duration_s=6.0, seed=seed,
                        overrides=overrides, record=False)


def _names(result) -> tuple[str, ...]:
    m = result.metrics
    return run_metric_names(experiment=result.meta.get("experiment"), baseline="los_error_hold_deg" in m,
                            eis="eis" in m)


# ------------------------------------------------------------------------------------------------ A: baselines

def test_every_figure_of_a_row_is_the_run_alone_the_hold_baselines_included(swept):
    """The sweep's row (its hold baseline computed once and handed over) = twin.run.run of the same configuration
    simulating its own baseline: every numeric figure, the baseline's jitter and attenuation_jitter_db included."""
    r = _alone(swept.dir, "t-boat", "thesis", **{KIND: "complementary"})
    want = metric_row(r.metrics, _names(r))
    row = _row(swept.rows, "t-boat", "thesis", "complementary")
    for k in BASELINE_KEYS:
        assert want[k] is not None and row[k] is not None, k
    assert r.metrics["attenuation_jitter_db"] > 3.0       # a real figure, not a floor
    for k, v in want.items():
        if k in WALL_COLUMNS:
            continue
        assert (row[k] is None) == (v is None), k
        if v is not None:
            assert row[k] == pytest.approx(v, rel=1e-12, abs=1e-12), k
    assert set(want) - set(WALL_COLUMNS) <= set(row)


def test_the_baseline_files_hold_the_jitter_and_the_runs_use_them(swept):
    """Each baseline file holds the held camera's LOS error, jitter and pointing; a run handed a baseline uses it
    (a doubled jitter in it doubles the hold's jitter RMS in the row and moves attenuation_jitter_db by 6.02 dB)."""
    docs = [json.loads(p.read_text()) for p in (swept.out / "baselines").glob("*.json")]
    assert len(docs) == 2
    for d in docs:
        v = d["los_error_hold_deg"]
        assert set(v) == {"rms", "p95", "max", "jitter", "start_pan_tilt_deg"}
        assert v["jitter"]["rms"] > 0.0
    boat = next(d for d in docs if d["scenario"].endswith("t-boat.toml"))
    assert boat["los_error_hold_deg"]["start_pan_tilt_deg"] == pytest.approx([90.0, -5.0], abs=0.5)
    task = next(t for t in make_tasks([str(swept.dir / "t-boat.toml")], ["thesis"], [{KIND: "kalman"}], [1], 6.0,
                                      [KIND]))
    value = task.baseline_task().compute()
    assert value == boat["los_error_hold_deg"]
    doubled = {**value, "jitter": {**value["jitter"], "rms": 2 * value["jitter"]["rms"]}}
    row = execute((task, {"los_error_hold_deg": doubled}))        # the whole document form is accepted too
    ref = _row(swept.rows, "t-boat", "thesis", "kalman")
    assert row["los_jitter_hold_deg.rms"] == pytest.approx(2 * ref["los_jitter_hold_deg.rms"], rel=1e-12)
    assert row["attenuation_jitter_db"] == pytest.approx(ref["attenuation_jitter_db"] + 20 * math.log10(2), rel=1e-12)
    assert row["attenuation_db"] == pytest.approx(ref["attenuation_db"], rel=1e-12)


def test_a_baseline_without_the_jitter_is_not_a_null_the_run_simulates_its_own(swept):
    """A baseline of the older format (the LOS error alone) handed to a run: the run simulates its own hold and the
    row has the figures of the run alone, not a null jitter attenuation."""
    task = next(t for t in make_tasks([str(swept.dir / "t-boat.toml")], ["thesis"], [{KIND: "kalman"}], [1], 6.0,
                                      [KIND]))
    value = task.baseline_task().compute()
    old = {k: value[k] for k in ("rms", "p95", "max")}
    row = execute((task, old))
    ref = _row(swept.rows, "t-boat", "thesis", "kalman")
    for k in BASELINE_KEYS:
        assert row[k] == pytest.approx(ref[k], rel=1e-12), k


def test_an_unstable_hold_baseline_is_a_warning_not_a_silent_null(swept):
    task = next(t for t in make_tasks([str(swept.dir / "t-boat.toml")], ["thesis"], [{KIND: "kalman"}], [1], 6.0,
                                      [KIND]))
    row = execute((task, {"error": "the held camera's simulation diverged at t = 3 s"}))
    assert row["status"] == "ok" and row["attenuation_db"] is None and row["attenuation_jitter_db"] is None
    assert any("hold baseline" in w and "diverged at t = 3 s" in w for w in row["warnings"])


def _old_digest_run_id(t: RunTask) -> str:
    h = digest({"scenario": t.scenario_digest or t.scenario, "controller": t.controller, "seed": t.seed,
                "duration_s": t.duration_s, "overrides": [list(kv) for kv in t.overrides]}, 10)
    return f"{t.scenario_name}__{t.controller}__s{t.seed}__{h}"


def _old_digest_key(b: BaselineTask) -> str:
    return digest({"scenario": b.scenario_digest or b.scenario, "seed": b.seed, "duration_s": b.duration_s,
                   "overrides": [list(kv) for kv in b.twin_overrides]})


def test_resuming_a_folder_of_the_older_format_does_not_mix(swept, tmp_path, capsys):
    """A folder written before the jitter was shared: run files (no hold jitter, no warnings) and baseline files
    (the LOS error alone) under the names that code gave them. The same sweep into it runs everything again (its
    rows = a fresh sweep's) and writes baselines with the jitter; the old files are never read."""
    out = tmp_path / "old"
    (out / "runs").mkdir(parents=True)
    (out / "baselines").mkdir()
    spec = load_sweep(swept.spec, check=False)
    tasks = make_tasks(spec.scenarios, spec.controllers, spec.configurations(), spec.seeds, spec.duration_s,
                       spec.varied)
    for t in tasks:
        rid = _old_digest_run_id(t)
        (out / "runs" / f"{rid}.json").write_text(json.dumps(
            {"run_id": rid, "config_id": t.config_id, "scenario": t.scenario_name, "controller": t.controller,
             "seed": t.seed, "duration_s": t.duration_s, "status": "ok", "error": None,
             "los_error_deg.rms": 999.0, "attenuation_db": 999.0, "attenuation_jitter_db": None}))
        b = t.baseline_task()
        if b is not None:
            (out / "baselines" / f"{_old_digest_key(b)}.json").write_text(json.dumps(
                {"scenario": b.scenario, "seed": b.seed, "los_error_hold_deg": {"rms": 999.0, "p95": 999.0,
                                                                                "max": 999.0}, "error": None}))
    capsys.readouterr()
    assert main(["sweep", str(swept.spec), "--jobs", "2", "--out", str(out), "--quiet"]) == 0
    assert "(6 run now, 0 from before, 2 hold baselines)" in capsys.readouterr().out
    strip = lambda rows: sorted(({k: v for k, v in r.items() if k not in WALL_COLUMNS} for r in rows),  # noqa: E731
                                key=lambda r: r["run_id"])
    assert strip(read_results(out / "results.parquet")) == strip(swept.rows)
    new = [json.loads(p.read_text()) for p in (out / "baselines").glob("*.json")]
    assert sum("jitter" in (d["los_error_hold_deg"] or {}) for d in new) == 2


# ---------------------------------------------------------------------------- B, C: names, layout, warnings

@pytest.mark.parametrize("scenario, controller, duration_s", [
    ("shakespear", "thesis", 9.0), ("shakespear", "hold", 9.0), ("sine-pan-0.5hz", "thesis", 4.0),
    ("step-pan-20", "thesis", None), ("boat-vibrating", "thesis", 11.0), ("still", "thesis", 2.0),
])
def test_the_metric_names_are_the_numeric_leaves_of_a_real_run(scenario, controller, duration_s):
    """run_metric_names (a list kept by hand beside the code) = what a real run's metrics hold: a figure a run has
    is listed, a listed figure is a run's leaf or under a statistic that has no value (the hold has no tracking
    error, no estimate). Covers the hold baseline, an experiment of each kind with figures, the EIS, a still base."""
    import twin.run
    r = twin.run.run(scenario, controller, duration_s=duration_s, record=False)
    names = _names(r)
    assert len(set(names)) == len(names)
    flat = metric_row(r.metrics)
    gaps = {k for k, v in flat.items() if v is None and k not in names}
    assert set(flat) - gaps <= set(names), sorted(set(flat) - gaps - set(names))
    assert all(n in flat or any(n.startswith(g + ".") for g in gaps) for n in names), \
        sorted(n for n in names if n not in flat)
    if controller != "hold":
        assert gaps == set()              # every statistic has a value: the names are exactly its leaves
    row = metric_row(r.metrics, names)
    assert set(row) == set(names)         # the fixed layout: gaps are their dotted columns


def test_a_null_statistic_keeps_its_dotted_columns(swept):
    """The hold has no tracking error and no estimate: its row has pan.tracking_error_deg.rms etc. as None, not a
    pan.tracking_error_deg column; every row of a (scenario, controller) has the same columns; the table has no
    undotted statistic."""
    hold = _row(swept.rows, "t-boat", "hold")
    for k in ("pan.tracking_error_deg.rms", "pan.tracking_error_deg.max", "estimation_error_deg.roll"):
        assert k in hold and hold[k] is None
    cols = set(swept.rows[0])
    for parent in ("pan.tracking_error_deg", "estimation_error_deg", "los_error_deg", "los_jitter_hold_deg"):
        assert parent not in cols
    m = {"los_error_deg": None, "los_jitter_deg": None, "pan": {"tracking_error_deg": None, "lost_steps": 0.0}}
    row = metric_row(m, run_metric_names())
    assert row["los_error_deg.rms"] is None and row["los_jitter_deg.mean_offset_deg.vertical"] is None
    assert "los_error_deg" not in row and "pan.tracking_error_deg" not in row and row["pan.lost_steps"] == 0.0


def test_rows_carry_the_runs_warnings_and_the_summary_counts_them(swept, capsys):
    """Each row's warnings are the run's own (twin.run.run alone); the run files keep them; results.csv has the
    column; the summary (what the CLI prints) says how many runs had warnings and which."""
    r = _alone(swept.dir, "t-fault", "thesis", **{KIND: "kalman"})
    assert r.metrics["warnings"] and "never injected" in r.metrics["warnings"][0]
    row = _row(swept.rows, "t-fault", "thesis", "kalman")
    assert row["warnings"] == r.metrics["warnings"]
    assert _row(swept.rows, "t-boat", "thesis", "kalman")["warnings"] == []
    files = [json.loads(p.read_text()) for p in (swept.out / "runs").glob("*.json")]
    assert all("warnings" in f for f in files) and sum(bool(f["warnings"]) for f in files) == 3
    assert "warnings" in (swept.out / "results.csv").read_text().splitlines()[0].split(",")
    summary = (swept.out / "summary.md").read_text()
    assert "3 of 6 runs had warnings" in summary and r.metrics["warnings"][0] in summary
    capsys.readouterr()
    assert main(["sweep", str(swept.spec), "--jobs", "1", "--out", str(swept.out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "3 of 6 runs had warnings" in printed and "never injected" in printed


def test_a_misspelled_metric_is_one_line_exit_2_before_anything_runs(tmp_path, capsys):
    spec = _write(tmp_path, SPEC.replace('"attenuation_jitter_db"]', '"los_eror_deg.rms"]'))
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--jobs", "1", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ptz-twin: error: ") and "\n" not in err and "Traceback" not in err
    assert str(spec) in err and "metrics[1] = 'los_eror_deg.rms'" in err and "nearest: los_error_deg.rms" in err
    assert not out.exists()
    # a name that only a hold baseline gives is not a metric of a sweep without one (hold alone, a still base)
    spec = _write(tmp_path, 'scenarios = ["still"]\ncontrollers = ["thesis"]\nseeds = [0]\nduration_s = 3.0\n'
                  'metrics = ["los_jitter_hold_deg.rms"]\n', "still.toml")
    with pytest.raises(SpecError, match=r"metrics\[0\] = 'los_jitter_hold_deg.rms' is not a metric"):
        load_sweep(spec)


def test_every_default_metric_and_the_docs_examples_are_names():
    """The defaults and the docs' example names pass the check (a check that refused them would be wrong)."""
    from twin.sweep.spec import DEFAULT_METRICS, _metric_names
    valid = _metric_names(("shakespear",), ("thesis",))
    assert set(DEFAULT_METRICS) <= valid
    for k in ("image_motion_px.tele.rms", "pan.lost_steps", "tilt.lost_steps", "saturated_fraction.pan",
              "attenuation_jitter_db", "los_jitter_hold_deg.rms"):
        assert k in valid, k


def _all_statistics(r) -> None:
    row = metric_row(r.metrics, _names(r))
    nulls = [k for k, v in row.items() if v is None and not k.startswith(("placement.", "desired_out_of_reach."))]
    assert nulls == [], nulls


def test_a_duration_too_short_for_the_statistics_is_refused_before_anything_runs(tmp_path, capsys):
    """t-fault's start-up is 3.5 s and the controller's min(2 s, d / 4): a 4.6 s run has no statistics at all (a
    real run shows it), so the sweep refuses it with the start-up and the minimum; at that minimum (a 1 s window)
    a real run has every statistic."""
    import twin.run
    opens, minimum, why = statistics_window("shakespear", None, 5.0)       # the user's case: 6 s + 1.25 s
    assert (opens, minimum) == (pytest.approx(7.25), pytest.approx(6.0 + 2.0 + MIN_STATISTICS_S))
    assert why == "the base's 6 s start-up ([base] start_still_s = 3 s + fade_in_s = 3 s)"
    spec = _write(tmp_path, SPEC.replace("duration_s = 6.0", "duration_s = 4.6"))
    short = twin.run.run(str(tmp_path / "t-fault.toml"), "thesis", duration_s=4.6, seed=1, baseline=False,
                         record=False)
    assert short.metrics["los_error_deg"] is None and short.metrics["image_motion_px"]["tele"] is None
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--jobs", "1", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ptz-twin: error: ") and "\n" not in err and str(spec) in err
    assert "duration_s = 4.6 is too short for t-boat" in err and "3.5 s start-up" in err
    assert "expected duration_s >= 6 s" in err
    assert not out.exists()
    # the minimum (4 (3.5 + 1) / 3 = 6 s) passes and has every statistic
    _, m, _ = statistics_window(str(tmp_path / "t-fault.toml"), None, 6.0)
    assert m == pytest.approx(6.0)
    _all_statistics(twin.run.run(str(tmp_path / "t-fault.toml"), "thesis", duration_s=m, seed=1, record=False))
    # no duration_s in the spec: the scenario's own is checked, and the error names it
    (tmp_path / "t-short.toml").write_text(FAULT.replace("duration_s = 6.0", "duration_s = 4.0"))
    spec = _write(tmp_path, 'scenarios = ["t-short.toml"]\ncontrollers = ["hold"]\nseeds = [0]\n', "own.toml")
    with pytest.raises(SpecError, match=r"duration_s \(not set: t-short's own duration_s = 4 in .*t-short.toml\) = 4 "
                                        r"is too short"):
        load_sweep(spec)


def test_a_power_on_calibration_inside_the_scenario_sets_the_window(tmp_path):
    """predictive calibrates for 24.2 s: before the scenario on a still base by default (the window opens after the
    base's start-up, as for any controller), inside it with [calibration] still_s = 0 (the window opens after the
    calibration). The window is where the run's own transient_s (on its power-on clock) puts it."""
    import twin.run
    from twin.sweep.spec import _try_config
    (tmp_path / "t-fault.toml").write_text(FAULT)
    (tmp_path / "t-cal0.toml").write_text(FAULT + "[calibration]\nstill_s = 0.0\n")
    for name, dur in (("t-fault", 6.0), ("t-cal0", 28.0)):
        sc = str(tmp_path / f"{name}.toml")
        ctrl = _try_config(tmp_path, sc, "predictive", {}, "test")
        r = twin.run.run(sc, "predictive", duration_s=dur, seed=0, baseline=False, record=False)
        opens, minimum, why = statistics_window(sc, ctrl, dur)
        assert opens == pytest.approx(r.metrics["transient_s"] - r.meta["power_on_still_s"], abs=1e-9), name
        assert r.metrics["los_error_deg"] is not None
    assert "24.2 s power-on calibration" in why and minimum == pytest.approx(24.2 + 2.0 + MIN_STATISTICS_S)
    spec = _write(tmp_path, 'scenarios = ["t-cal0.toml"]\ncontrollers = ["predictive"]\nseeds = [0]\n'
                  'duration_s = 20.0\n', "cal0.toml")
    with pytest.raises(SpecError, match=r"duration_s = 20 is too short for t-cal0 with predictive: .* after the "
                                        r"controller's 24.2 s power-on calibration .* expected duration_s >= 27.2 s"):
        load_sweep(spec)


# ---------------------------------------------------------------------------------------- tables and plots

def test_the_aggregate_summarises_metrics_only_and_has_no_empty_rows(swept):
    import pyarrow.parquet as pq
    agg = pq.read_table(swept.out / "aggregate.parquet").to_pylist()
    metrics = {a["metric"] for a in agg}
    assert not metrics & settings()
    for k in ("base_seed", "transient_s", "wall_s", "realtime_factor", "image_motion_px.fps",
              "placement.physics_dt_s"):
        assert k in settings() and k not in metrics
    assert all(a["n"] >= 1 for a in agg)
    assert "estimation_error_deg.roll" not in {a["metric"] for a in agg if a["controller"] == "hold"}
    # every (group, metric) with a value has its row, with numpy's statistics of the rows
    for r in swept.rows:
        for k, v in r.items():
            if k in settings() or k in ("run_id", "config_id", "scenario", "controller", "seed", "duration_s",
                                        "status", "error", "warnings") or k.startswith("param.") or v is None:
                continue
            a = [x for x in agg if (x["scenario"], x["controller"], x["config_id"], x["metric"])
                 == (r["scenario"], r["controller"], r["config_id"], k)]
            assert len(a) == 1, (r["run_id"], k)
            assert a[0]["n"] == 1 and a[0]["median"] == pytest.approx(np.median([v]))


def test_configurations_are_named_by_their_values_in_the_summary_and_the_plots(swept, monkeypatch, tmp_path):
    labels = config_labels(swept.rows)
    kal = _row(swept.rows, "t-boat", "thesis", "kalman")["config_id"]
    hold = _row(swept.rows, "t-boat", "hold")["config_id"]
    assert labels[kal] == f"kind = kalman ({kal})" and labels[hold] == hold
    summary = (swept.out / "summary.md").read_text()
    assert f"| t-boat | thesis | kind = kalman ({kal}) |" in summary
    from twin.sweep import tables
    seen = []
    import matplotlib.axes
    real = matplotlib.axes.Axes.set_xticks

    def spy(self, ticks, labels=None, **kw):
        seen.extend(labels or [])
        return real(self, ticks, labels, **kw)
    monkeypatch.setattr(matplotlib.axes.Axes, "set_xticks", spy)
    written = tables.write_plots(tmp_path, swept.rows, ["los_error_deg.rms", "attenuation_jitter_db"])
    assert [p.name for p in written] == ["los_error_deg.rms.png", "attenuation_jitter_db.png"]
    assert f"thesis\nkind = kalman\n{kal}" in seen and f"hold\n{hold}" in seen
    # the hold has no attenuation: no empty box for it
    assert seen.count(f"hold\n{hold}") == 2       # los_error_deg.rms on both scenarios, not attenuation
    # a metric no run has a value of: no plot, and the summary says so
    rows = [{**r, "attenuation_jitter_db": None} for r in swept.rows]
    assert tables.write_plots(tmp_path / "none", rows, ["attenuation_jitter_db"]) == []
    assert "No stable run has a value of attenuation_jitter_db" in tables.summary_markdown(
        rows, ["attenuation_jitter_db"])


def test_the_docs_state_the_codes_numbers():
    """docs/gym.md's action bounds are the drives' default VMAX (pan 700 deg/s, tilt 500 deg/s)."""
    from twin.plant.params import DriveParams
    d = DriveParams()
    text = (ROOT / "docs" / "gym.md").read_text()
    for axis in ("pan", "tilt"):
        assert f"±{getattr(d, axis).vmax_rad_s:.3g} rad/s {axis}" in text, axis
    assert "12.2 rad/s by default" not in text

"""Every output folder says how to reproduce it: scenario.resolved.toml, accepted back by `ptz-twin run`, gives the
same metrics.json; metrics.json records the base's seed, the --set overrides, the source file and the version."""
from __future__ import annotations

import json
import math
import random
import tomllib
from dataclasses import replace

import pytest

from controllers.core.units import DEG
from scenarios.loader import builtin_names, dump, exact_deg, load, parse
from twin import cli

# A short moving-base scenario with everything that must survive the round trip: a pinned sea ([base] seed), a
# non-default run seed and controller, scenario overrides and --set overrides, desired/initial angles in degrees.
USER_TOML = """description = "provenance check"
duration_s = 2.6
seed = 3
[base]
kind = "boat"
sea_state = 4
wave_heading_deg = 60.0
seed = 7
start_still_s = 0.4
fade_in_s = 0.2
[mount]
lever_arm_frd_m = [0.5, 0.0, -2.0]
[desired]
pitch_deg = -7.3
yaw_deg = 12.5
[initial]
pan_deg = 10.0
[overrides]
"model.drive.command_latency_s" = 0.006
"""
WALL = ("wall_s", "realtime_factor", "provenance")


def _metrics(folder):
    m = json.loads((folder / "metrics.json").read_text())
    return {k: v for k, v in m.items() if k not in WALL}, m


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("prov")
    src = d / "mine.toml"
    src.write_text(USER_TOML)
    first, second = d / "first", d / "second"
    assert cli.main(["run", str(src), "--out", str(first), "--no-rrd", "--quiet", "--controller",
                     "thesis-complementary", "--set", "controller.pan_pid.output_limit_rad_s=3.0"]) == 0
    assert cli.main(["run", str(first / "scenario.resolved.toml"), "--out", str(second), "--no-rrd", "--quiet"]) == 0
    return src, first, second


def test_the_resolved_scenario_reproduces_metrics_json_exactly(two_runs):
    _, first, second = two_runs
    a, _ = _metrics(first)
    b, _ = _metrics(second)
    assert a["los_error_deg"] is not None            # a run with statistics, not two empty tables
    assert a == b


def test_metrics_json_records_what_produced_it(two_runs):
    src, first, _ = two_runs
    _, m = _metrics(first)
    assert m["seed"] == 3 and m["base_seed"] == 7 and m["controller"] == "thesis-complementary"
    p = m["provenance"]
    assert p["scenario_file"] == str(src)
    assert p["overrides_set"] == {"controller.pan_pid.output_limit_rad_s": 3.0}
    assert p["overrides"] == {"model.drive.command_latency_s": 0.006, "controller.pan_pid.output_limit_rad_s": 3.0}
    assert p["base"]["seed"] == 7 and p["package_version"]
    doc = tomllib.loads((first / "scenario.resolved.toml").read_text())
    assert doc["base"]["seed"] == 7 and doc["seed"] == 3 and doc["controller"] == "thesis-complementary"
    assert doc["overrides"]["controller.pan_pid.output_limit_rad_s"] == 3.0
    assert doc["desired"] == {"roll_deg": 0.0, "pitch_deg": -7.3, "yaw_deg": 12.5}
    assert doc["initial"] == {"pan_deg": 10.0, "tilt_deg": -7.3}       # the defaults made explicit
    assert doc["provenance"]["scenario_file"] == str(src)


@pytest.mark.parametrize("name", builtin_names())
def test_every_builtin_round_trips_through_the_resolved_table(name):
    import tomli_w
    s = load(name)
    back = parse(tomllib.loads(tomli_w.dumps(dump(s, {"package_version": "x"}))), "scenario.resolved", "elsewhere")
    assert replace(back, source=s.source) == s


def test_exact_deg_gives_back_the_radians_bit_for_bit():
    rng = random.Random(5)
    for d in [rng.uniform(-360.0, 360.0) for _ in range(20000)] + [-60.0, 17.188733853924695, 0.1, -5.0]:
        rad = d * DEG                                     # what the loader computes from a file's degrees
        assert exact_deg(rad) * DEG == rad
    assert exact_deg(-60.0 * DEG) == -60.0 and math.copysign(1.0, exact_deg(-0.0)) == 1.0


@pytest.fixture(scope="module")
def faulted_runs(tmp_path_factory):
    """A run with faults from --set (replace and append), and its resolved scenario run again."""
    d = tmp_path_factory.mktemp("prov-faults")
    src = d / "mine.toml"
    src.write_text(USER_TOML)
    first, second = d / "first", d / "second"
    assert cli.main(["run", str(src), "--out", str(first), "--no-rrd", "--quiet", "--controller", "thesis-ff",
                     "--set", 'faults=[{kind = "encoder_spike", start_s = 1.5, magnitude_deg = -11.25}]',
                     "--set", 'faults+={kind = "imu_gyro_shock", start_s = 2.0, rate_dps = [400, 0, -300]}']) == 0
    assert cli.main(["run", str(first / "scenario.resolved.toml"), "--out", str(second), "--no-rrd", "--quiet"]) == 0
    return first, second


def test_a_faulted_runs_resolved_scenario_holds_its_faults_in_user_units_and_reproduces_it(faulted_runs):
    first, second = faulted_runs
    doc = tomllib.loads((first / "scenario.resolved.toml").read_text())
    assert [f["kind"] for f in doc["faults"]] == ["encoder_spike", "imu_gyro_shock"]
    spike, shock = doc["faults"]
    assert spike["start_s"] == 1.5 and spike["magnitude_deg"] == -11.25 and spike["axis"] == "tilt"
    assert shock["rate_dps"] == [400.0, 0.0, -300.0] and shock["duration_s"] == 0.02   # the defaults explicit
    a, _ = _metrics(first)
    b, _ = _metrics(second)
    assert a["los_error_deg"] is not None and a == b


def test_set_faults_errors_name_the_key_and_the_kinds(tmp_path):
    from twin.run import resolve_scenario
    from controllers.core.validation import ParameterError
    with pytest.raises(ParameterError, match=r"--set faults #0: kind = 'nope' is not allowed; expected one of "
                                             r"imu_fifo_overflow, .*base_fast_turn"):
        resolve_scenario("boat", overrides={"faults": [{"kind": "nope"}]})
    with pytest.raises(ParameterError, match=r"--set faults\+ = 3 is not allowed; .*kinds: imu_fifo_overflow"):
        resolve_scenario("boat", overrides={"faults+": 3})
    with pytest.raises(ParameterError, match=r"--set faults #0 \(encoder_spike\): magnitude_deg = 400 is not "
                                             r"allowed; expected a number in \[-180, 180\]"):
        resolve_scenario("boat", overrides={"faults": {"kind": "encoder_spike", "magnitude_deg": 400}})
    s = resolve_scenario("boat", overrides={"faults+": {"kind": "imu_stuck", "start_s": 5.0}})
    assert [f.kind for f in s.faults] == ["imu_stuck"] and "faults+" not in s.overrides


def test_repeated_faults_plus_appends_every_one():
    """--set 'faults+=...' given twice injects both (a dict of the assignments kept only the last)."""
    from controllers.core.overrides import parse_assignment
    from twin.run import resolve_scenario
    sets = ['faults+={kind = "imu_stuck", start_s = 5}', 'faults+=[{kind = "imu_stuck", start_s = 8}]',
            'faults+={kind = "encoder_spike", start_s = 9}']
    s = resolve_scenario("boat", overrides=cli._collect_sets(parse_assignment(x) for x in sets))
    assert [(f.kind, f.start_s) for f in s.faults] == [("imu_stuck", 5.0), ("imu_stuck", 8.0), ("encoder_spike", 9.0)]


def test_the_hold_baseline_alone_sees_the_base_faults_as_run_does():
    """hold_baseline (what a sweep shares between controllers) on the faulted base, like run()'s own hold."""
    from twin.run import hold_baseline, run
    sets = {"faults": [{"kind": "base_fast_turn", "start_s": 9.0}]}
    alone = hold_baseline("boat", duration_s=14.0, seed=0, overrides=sets)
    own = run("boat", "thesis-ff", duration_s=14.0, seed=0, overrides=sets, record=False).metrics
    jitter, start = alone.pop("jitter"), alone.pop("start_pan_tilt_deg")
    assert alone == own["los_error_hold_deg"] and alone["rms"] > 20.0   # the held camera turned with the base (160 deg)
    assert jitter == own["los_jitter_hold_deg"] and start == own["hold_start_pan_tilt_deg"]


def test_thermal_calibration_of_the_scenarios_own_unit(tmp_path, monkeypatch):
    """`ptz-twin faults --thermal-calibration` calibrates the IMU the scenario's runs build (its [overrides]), not
    the default one: a hotter unit's drawn tempco is another coefficient."""
    import tomli_w
    import twin.faults.campaign as campaign
    import twin.faults.thermal as thermal
    p = tmp_path / "hot.toml"
    p.write_text(tomli_w.dumps(dump(replace(load("boat"), overrides={"imu.gyro_bias_tempco_std_dps_per_c": 0.1}))))
    seen = {}
    real = thermal.thermal_calibration

    def spy(imu_params=None, seed=0):
        seen["imu"], seen["seed"] = imu_params, seed
        return real(imu_params, seed=seed)
    monkeypatch.setattr(thermal, "thermal_calibration", spy)
    monkeypatch.setattr(campaign, "run_campaign", lambda *a, **k: (seen.update(overrides=k["overrides"]), [])[1])
    monkeypatch.setattr(campaign, "write", lambda rows, out: {"json": out / "faults.json"})
    monkeypatch.setattr(campaign, "table", lambda rows: "")
    cli.main(["faults", "--scenario", str(p), "--controller", "predictive", "--thermal-calibration", "--seed", "3",
              "--kinds", "imu_temperature_ramp", "--out", str(tmp_path / "f")])
    assert seen["seed"] == 3 and seen["imu"].gyro_bias_tempco_std_dps_per_c == 0.1
    assert seen["overrides"]["controller.predictive.gyro_tempco_sensor_rad_s_per_c"] == list(real(seen["imu"], seed=3))
    assert list(real(seen["imu"], seed=3)) != list(real(None, seed=3))      # the default unit would differ


def test_faults_set_reaches_every_run_and_refuses_a_fault_list(tmp_path, monkeypatch, capsys):
    """`ptz-twin faults --set K=V` passes the override to the campaign (every run); `--set faults=...` is refused
    with one line and exit 2 (the campaign injects each kind alone), before any run and with nothing written."""
    import twin.faults.campaign as campaign
    seen = {}
    monkeypatch.setattr(campaign, "run_campaign", lambda *a, **k: (seen.update(overrides=k["overrides"]), [])[1])
    monkeypatch.setattr(campaign, "write", lambda rows, out: {"json": out / "faults.json"})
    monkeypatch.setattr(campaign, "table", lambda rows: "")
    cli.main(["faults", "--kinds", "base_fast_turn", "--set", "controller.calibration.gyro_sensitivity=false",
              "--out", str(tmp_path / "f")])
    assert seen["overrides"] == {"controller.calibration.gyro_sensitivity": False}
    seen.clear()
    assert cli.main(["faults", "--set", "faults=[]", "--out", str(tmp_path / "g")]) == cli.EXIT_USAGE
    assert not seen and not (tmp_path / "g").exists()
    assert "--set faults=...: the campaign injects each kind alone" in capsys.readouterr().err
    assert cli.main(["faults", "--set", 'faults+={kind = "imu_stuck"}', "--out", str(tmp_path / "h")]) == cli.EXIT_USAGE
    assert not seen and not (tmp_path / "h").exists()
    assert cli.main(["faults", "--kinds", "", "--out", str(tmp_path / "k")]) == cli.EXIT_USAGE   # an empty variable
    assert not seen and "--kinds '': expected a comma list" in capsys.readouterr().err
    monkeypatch.undo()
    from controllers.core.validation import ParameterError
    with pytest.raises(ParameterError, match="faults are not allowed"):       # the Python API refuses it too
        campaign.run_campaign("boat", "predictive", kinds=("imu_stuck",), overrides={"faults+": {}})

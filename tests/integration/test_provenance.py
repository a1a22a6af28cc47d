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

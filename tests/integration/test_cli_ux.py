"""A user's day: numbers that cannot mislead (desired yaw, the hold baseline, reach, empty windows), `show`, batches,
identify, the printed commands, and the 3D view's framing. Short runs only (seconds each)."""
from __future__ import annotations

import csv
import json
import math
import shlex
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest

from controllers.core.units import DEG
from scenarios.loader import ScenarioError, load
from twin import cli
from twin.evaluation.metrics import desired_out_of_reach, optical_axis_from_quat
from twin.plant.params import GimbalParams
from twin.run import run, twin_config

STILL = 'duration_s = {d}\n[base]\nkind = "still"\n[desired]\npitch_deg = -5.0\nyaw_deg = {yaw}\n[initial]\npan_deg = {pan}\n'
BOAT = ('duration_s = {d}\nseed = 1\n[base]\nkind = "boat"\nsea_state = 5\nwave_heading_deg = 90.0\nstart_still_s = 1.0\n'
        'fade_in_s = {fade}\n[mount]\nlever_arm_frd_m = [0.0, 0.0, -3.0]\n[desired]\npitch_deg = {pitch}\nyaw_deg = {yaw}\n'
        '[initial]\npan_deg = {pan}\ntilt_deg = -5.0\n')


def _file(tmp_path: Path, name: str, text: str) -> str:
    p = tmp_path / f"{name}.toml"
    p.write_text(text)
    return str(p)


def _azimuth_deg(axis_ned: np.ndarray) -> float:
    return math.degrees(math.atan2(axis_ned[1], axis_ned[0]))


# ----------------------------------------------------------------------------------------------- desired yaw
@pytest.mark.parametrize("pan0", [0.0, 30.0])
def test_desired_yaw_is_relative_to_the_vessel_heading_whatever_the_start_pan(tmp_path, pan0):
    """On a still base heading north, yaw_deg = 30 means azimuth 30 deg in NED, from pan 0 (a slew) or from pan 30
    (no move): the old "relative to the camera's start-up heading" would end at 60 deg from pan 30."""
    r = run(_file(tmp_path, "still", STILL.format(d=4.0, yaw=30.0, pan=pan0)), "thesis", baseline=False)
    des = r.ticks["optical_axis_desired_ned"]
    assert _azimuth_deg(des[0]) == pytest.approx(30.0, abs=1e-9) and np.ptp(des, axis=0).max() < 1e-12
    cam = r.ticks["optical_axis_ned"][-1]
    assert _azimuth_deg(cam) == pytest.approx(30.0, abs=0.3)              # the camera ends on the desired axis
    assert math.degrees(r.ticks["pan_rad"][-1]) == pytest.approx(30.0, abs=0.3)


def test_initial_defaults_pan_0_and_tilt_the_desired_pitch(tmp_path):
    p = _file(tmp_path, "d", 'duration_s = 1.0\n[desired]\nyaw_deg = -45.0\npitch_deg = -10.0\n')
    s = load(p)
    assert s.initial_pan_rad == 0.0 and s.initial_tilt_rad == pytest.approx(-10 * DEG)


# ----------------------------------------------------------------------------------------------- the baseline
def test_the_hold_baseline_starts_on_the_desired_axis(tmp_path):
    """The camera starts 45 deg off the desired axis (pan 0, yaw_deg -45): the held baseline must still start on
    the desired axis (its LOS error at t = 0 is ~0), so the attenuation only measures the motion."""
    r = run(_file(tmp_path, "boat", BOAT.format(d=3.0, fade=0.5, pitch=-5.0, yaw=-45.0, pan=0.0)), "thesis")
    f, b = r.fine, r.baseline_fine
    los0 = lambda tab: math.degrees(math.acos(np.clip(np.dot(optical_axis_from_quat(tab["cam_quat_ned_wxyz"][:1])[0],  # noqa: E731
                                                             optical_axis_from_quat(tab["desired_quat_ned_wxyz"][:1])[0]), -1, 1)))
    assert los0(f) == pytest.approx(45.0, abs=0.5)     # the stabilized camera really starts 45 deg off
    assert los0(b) < 0.05                               # the baseline does not
    assert r.metrics["hold_start_pan_tilt_deg"] == pytest.approx([-45.0, -5.0], abs=1e-6)
    assert r.metrics["los_error_hold_deg"]["max"] < 20.0  # the motion's error (sea state 5, abeam), not 45 deg


# ----------------------------------------------------------------------------------------------- reach
def test_unreachable_desired_and_initial_angles_are_refused_in_degrees_with_file_and_key(tmp_path):
    g = GimbalParams()
    hi = g.tilt_max_rad / DEG
    cases = [('[desired]\npitch_deg = 30.0\n', "[desired] pitch_deg = 30", f"[{g.tilt_min_rad / DEG:g}, {hi:g}] deg"),
             ('[desired]\npitch_deg = -200.0\n', "[desired] pitch_deg = -200", "[-90, 90] deg"),
             ('[initial]\ntilt_deg = 30.0\n', "[initial] tilt_deg = 30", f"{hi:g}] deg"),
             ('[base]\nkind = "boat"\nwave_heading_deg = 720.0\n', "wave_heading_deg = 720", "[-360, 360] deg")]
    for i, (body, key, rng) in enumerate(cases):
        p = _file(tmp_path, f"bad{i}", "duration_s = 1.0\n" + body)
        with pytest.raises(ScenarioError) as e:
            run(p, baseline=False)
        msg = str(e.value)
        assert p in msg and key in msg and rng in msg and "rad" not in msg.replace("params", ""), msg


def test_the_tilt_range_comes_from_the_model_parameters(tmp_path):
    s = load(_file(tmp_path, "p25", "duration_s = 1.0\n[desired]\npitch_deg = 25.0\n"))
    with pytest.raises(ScenarioError):
        twin_config(s, {})
    cfg = twin_config(s, {"model.gimbal.tilt_max_rad": 30 * DEG})     # a wider stop accepts it
    assert cfg.initial_tilt_rad == pytest.approx(25 * DEG)


def _quat_wxyz(R: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation
    return Rotation.from_matrix(R).as_quat(scalar_first=True)


def test_desired_out_of_reach_closed_form():
    """Chassis pitched nose-down by p (world FLU: about +y by +p), desired axis level north: its elevation in the
    chassis is +p, beyond the +20 deg stop by p - 20 deg."""
    g = GimbalParams()
    p = np.radians([0.0, 10.0, 25.0, 30.0])
    Ry = [np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]]) for a in p]
    fine = {"t_s": np.arange(p.size) * 0.005, "chassis_quat_world_wxyz": np.array([_quat_wxyz(R) for R in Ry]),
            "desired_quat_ned_wxyz": np.tile([1.0, 0.0, 0.0, 0.0], (p.size, 1))}
    r = desired_out_of_reach(fine, g.tilt_min_rad, g.tilt_max_rad)
    assert r["samples"] == 2 and r["first_s"] == pytest.approx(0.010)
    assert r["max_beyond_deg"] == pytest.approx(30.0 - g.tilt_max_rad / DEG, abs=1e-9)


def test_a_run_that_asks_for_the_stop_warns_when_the_sea_carries_the_axis_out_of_reach(tmp_path):
    hi = GimbalParams().tilt_max_rad / DEG
    r = run(_file(tmp_path, "stop", BOAT.format(d=4.0, fade=0.5, pitch=hi, yaw=90.0, pan=90.0)), "thesis",
            baseline=False)
    reach = r.metrics["desired_out_of_reach"]
    assert reach["samples"] > 0 and reach["max_beyond_deg"] > 0.1
    assert any("left the gimbal's reachable set" in w for w in r.metrics["warnings"])


# ----------------------------------------------------------------------------------------------- the CLI
def test_a_run_too_short_for_statistics_says_why_in_one_line(tmp_path):
    p = _file(tmp_path, "short", BOAT.format(d=2.5, fade=1.0, pitch=-5.0, yaw=0.0, pan=0.0))
    m = run(p, "thesis").metrics            # window opens at 1 + 1 + min(2, 2.5 / 4) = 2.625 s > 2.5 s
    assert m["los_error_deg"] is None and m["warnings"][0].startswith("no statistics")
    out = cli._summary(m, end_to_end_s=1.0)
    assert "no statistics: the run ends at 2.5 s, before the statistics window opens at 2.625 s" in out
    assert " - / - " not in out and "none (no statistics window, above)" in out


def test_the_summary_says_what_the_real_time_factor_is_and_the_rerun_command_works(tmp_path):
    m = {"scenario": "x", "controller": "c", "seed": 0, "base_seed": 0, "duration_s": 10.0, "realtime_factor": 20.0,
         "los_error_deg": None, "warnings": []}
    out = cli._summary(m, end_to_end_s=2.0)
    assert "20.0x (the stabilized run's simulation alone; 5.0x end to end" in out
    rrd = tmp_path / "r.rrd"
    rrd.write_bytes(b"")
    exe, target = shlex.split(cli._rerun_command(rrd))
    assert (shutil.which(exe) or Path(exe).is_file()) and Path(target) == rrd


def test_show_prints_the_builtin_file_to_start_from(capsys):
    assert cli.main(["show", "boat"]) == 0
    out = capsys.readouterr().out
    text = (Path(load("boat").source)).read_text()
    assert text.strip() in out and tomllib.loads(out) == tomllib.loads(text)     # comments only in front
    assert cli.main(["show", "nope"]) == cli.EXIT_USAGE


def test_a_batch_writes_one_row_per_run_and_aggregates_results_only(tmp_path, capsys):
    assert cli.main(["run", "step-pan-5", "--duration", "1.2", "--seeds", "0-1", "--jobs", "1", "--quiet",
                     "--out", str(tmp_path)]) == 0
    with open(tmp_path / "runs.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["seed"] for r in rows] == ["0", "1"] and "pan.tracking_error_deg.rms" in rows[0]
    assert rows[0]["duration_s"] == "1.2"                     # the settings stay in the per-run rows
    agg = json.loads((tmp_path / "aggregate.json").read_text())["metrics"]
    for constant in ("image_motion_px.fps", "image_motion_px.width_px", "duration_s", "transient_s", "seed"):
        assert constant not in agg
    assert agg["pan.tracking_error_deg.rms"]["median"] == pytest.approx(
        np.median([float(r["pan.tracking_error_deg.rms"]) for r in rows]), rel=1e-12)


def test_identify_help_describes_its_options_and_it_writes_a_plot(tmp_path, capsys):
    with pytest.raises(SystemExit):
        cli.main(["identify", "--help"])
    helptext = capsys.readouterr().out
    for needle in ("--axis", "the axis to step", "--seed", "noise", "--out", "identify-<axis>.png"):
        assert needle in helptext
    assert cli.main(["identify", "--axis", "pan", "--out", str(tmp_path)]) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["a_rad_s"] > 0 and "rad/s" in cap.err and " ms" in cap.err
    assert (tmp_path / "identify-pan.png").stat().st_size > 20_000


# ----------------------------------------------------------------------------------------------- the viewer
def test_the_3d_view_is_framed_on_the_camera_and_follows_it(tmp_path):
    """The automated stand-in for `make check-viewer`: the 3D view's eye tracks the camera entity, looks at the
    camera's t = 0 position, and the logged gimbal (chassis, yoke, camera, the 0.5 m axis arrows) lies in a 30 deg
    cone around its line of sight at 0.5 ... 3 m, while the deck 3 m below does not crowd it."""
    import twin.outputs.recording as rec
    r = run("boat", duration_s=1.0, baseline=False)
    cam0 = r.fine["tilt_pos_world_m"][0]
    view = rec._blueprint(False, cam0).root_container.contents[0].contents[0]
    eye = view.properties["EyeControls3D"]
    assert str(eye.tracking_entity.as_arrow_array()[0]) == rec.CAMERA_ENTITY == "/world/tilt"
    pos = np.asarray(eye.position.as_arrow_array().to_pylist()[0])
    target = np.asarray(eye.look_target.as_arrow_array().to_pylist()[0])
    np.testing.assert_allclose(target, cam0)
    look = (target - pos) / np.linalg.norm(target - pos)
    axis_world = r.ticks["optical_axis_ned"][0] * np.array([1.0, -1.0, -1.0])
    points = [r.fine[f"{b}_pos_world_m"][0] for b in ("chassis", "pan", "tilt")]
    points.append(cam0 + rec.AXIS_ARROW_LENGTH_M * axis_world)
    for pt in points:
        v = pt - pos
        assert 0.5 < np.linalg.norm(v) < 3.0
        assert math.degrees(math.acos(np.dot(v, look) / np.linalg.norm(v))) < 30.0, pt
    deck = r.fine["base_pos_world_m"][0]
    v = deck - pos
    assert math.degrees(math.acos(np.dot(v, look) / np.linalg.norm(v))) > 30.0


# ----------------------------------------------------------------------------------------------- power-on calibration
@pytest.fixture(scope="module")
def predictive_run():
    """predictive on the still scenario for 1 s: its 24.2 s power-on sweep on a still base runs before it."""
    return run("still", "predictive", duration_s=1.0, seed=0, baseline=False)


def _calibration_end_from_diagnostics(r) -> float:
    """Where the controller's own `calibrating` diagnostic stops being 1: the sweep's end, measured."""
    t, c = r.ticks["t_s"], r.diagnostics["calibrating"]
    return float(t[np.flatnonzero(c == 1.0)[-1]])


def test_the_summary_says_the_calibration_is_part_of_the_excluded_start(predictive_run):
    r = predictive_run
    m, dt = r.metrics, 0.05                        # the controller's 20 Hz tick
    end_s = _calibration_end_from_diagnostics(r)
    cal = cli._calibration_s(m)
    assert cal is not None and cal[0] == pytest.approx(end_s, abs=1.5 * dt) and cal[1] == r.meta["power_on_still_s"]
    out = cli._summary(m, end_to_end_s=(m["duration_s"] + cal[1]) / 2.0)
    line = next(x for x in out.splitlines() if "statistics window" in x)
    assert f"t >= {m['transient_s']:g} s (0-{cal[0]:g} s: predictive's power-on calibration sweep, on a still base" \
        in line
    assert f"then {m['transient_s'] - cal[0]:g} s of start-up excluded" in line
    duration = next(x for x in out.splitlines() if x.strip().startswith("duration"))
    assert f"after {cal[1]:g} s of still base" in duration and f"ends at {1.0 + cal[1]:g} s" in duration
    # the end-to-end factor counts the simulated still phase too: (1 + 24.2) s simulated in half that wall time
    assert "; 2.0x end to end" in out


def test_the_plots_shade_the_calibration_where_the_controller_calibrated(predictive_run):
    from matplotlib.figure import Figure
    from twin.outputs import plots
    r = predictive_run
    ax = Figure().subplots()
    handles = plots._shade_window(ax, r.meta, r.ticks["t_s"])
    band = next(h for h in handles if "power-on calibration" in h.get_label())
    x0, x1 = band.get_x(), band.get_x() + band.get_width()       # axvspan: a Rectangle, data x
    assert x0 == 0.0 and x1 == pytest.approx(_calibration_end_from_diagnostics(r), abs=0.075)
    assert f"t < {x1:g} s, base held still" in band.get_label() and "predictive's" in band.get_label()
    window = next(h for h in handles if "statistics window" in h.get_label())
    assert f"t >= {r.meta['statistics_from_s']:g} s" in window.get_label()


def test_a_run_without_calibration_has_no_calibration_band_or_text():
    from matplotlib.figure import Figure
    from twin.outputs import plots
    meta = {"controller": "thesis", "power_on_still_s": 0.0, "statistics_from_s": 2.0}
    handles = plots._shade_window(Figure().subplots(), meta, np.linspace(0.0, 4.0, 81))
    assert [h.get_label() for h in handles] == ["statistics window (t >= 2 s)"]
    m = {"scenario": "x", "controller": "thesis", "seed": 0, "duration_s": 10.0, "realtime_factor": 20.0,
         "transient_s": 2.0, "los_error_deg": {"rms": 0.1, "p95": 0.2, "max": 0.3}}
    out = cli._summary(m, end_to_end_s=2.0)
    assert "t >= 2 s (start-up excluded)" in out and "calibration" not in out and "5.0x end to end" in out


# ----------------------------------------------------------------------------------------------- reproduce progress
@pytest.mark.parametrize("workers", [1, 2])
def test_run_jobs_reports_each_finished_job_and_its_simulated_seconds(workers):
    """The callback counts jobs and simulated seconds up to the totals (what the ETA is computed from), once at 0
    and once per job; the results are the same as without it (keyed, not ordered by completion)."""
    from twin.thesis.jobs import Job, run_jobs
    jobs = [Job("a", "step-pan-5", 0.3, "pid-joint"), Job("b", "step-pan-5", 0.6, "pid-joint"),
            Job("c", "step-pan-5", 0.45, "pid-joint", seed=1)]
    calls = []
    got = run_jobs(jobs, workers, progress=lambda *c: calls.append(c))
    assert [c[0] for c in calls] == [0, 1, 2, 3] and {c[1] for c in calls} == {3}
    assert all(c[3] == pytest.approx(1.35) for c in calls) and calls[-1][2] == pytest.approx(1.35)
    done_s = [c[2] for c in calls]
    assert done_s == sorted(done_s) and sorted(np.diff(done_s)) == pytest.approx([0.3, 0.45, 0.6])
    plain = run_jobs(jobs, 1)
    assert set(got) == set(plain) == {"a", "b", "c"}
    for k in plain:
        assert got[k]["metrics"] == plain[k]["metrics"]


class _Tty:
    """A stderr that says it is a terminal and keeps what is written."""

    def __init__(self):
        self.text = ""

    def write(self, s):
        self.text += s
        return len(s)

    def flush(self):
        pass

    def isatty(self):
        return True


def test_the_reproduce_bar_names_the_stage_and_shows_an_eta(monkeypatch):
    tty = _Tty()
    monkeypatch.setattr("sys.stderr", tty)
    stages = ("twin runs", "identification")
    with cli._StageProgress("reproduce", False, stages) as bar:
        bar("twin runs", 0.0, 100.0, "sim s")
        bar("twin runs", 40.0, 100.0, "sim s")
        bar("identification", 1, 3, "step")
    assert "reproduce 1/2: twin runs:" in tty.text and "40/100 sim s" in tty.text and "ETA" in tty.text
    assert "reproduce 2/2: identification:" in tty.text and "1/3 step" in tty.text
    quiet, not_tty = _Tty(), _Tty()
    monkeypatch.setattr("sys.stderr", quiet)
    with cli._StageProgress("reproduce", True, stages) as bar:         # --quiet
        bar("twin runs", 40.0, 100.0, "sim s")
    not_tty.isatty = lambda: False
    monkeypatch.setattr("sys.stderr", not_tty)
    with cli._StageProgress("reproduce", False, stages) as bar:        # a pipe or a file
        bar("twin runs", 40.0, 100.0, "sim s")
    assert quiet.text == not_tty.text == ""


# ----------------------------------------------------------------------------------------------- a newcomer's tries
def test_an_extra_argument_points_at_the_subcommands_help(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["show", "boat", "extra"])
    err = capsys.readouterr().err.strip()
    assert e.value.code == cli.EXIT_USAGE
    assert err == "ptz-twin: error: unrecognized arguments: extra (see `ptz-twin show --help`)"


def test_the_end_to_end_factor_names_only_what_the_run_did(tmp_path, capsys):
    """A joint experiment has no hold baseline, and --no-rrd writes no recording: the line must not claim them."""
    assert cli.main(["run", "step-pan-5", "--duration", "0.4", "--no-rrd", "--quiet", "--out", str(tmp_path)]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if "real-time factor" in x)
    assert line.endswith("x end to end: plots included)"), line
    assert not (tmp_path / "recording.rrd").exists()
    assert "1.0x end to end: a and b included)" in cli._summary(
        {"scenario": "x", "controller": "c", "seed": 0, "duration_s": 1.0, "realtime_factor": 2.0,
         "los_error_deg": None}, 1.0, included=("a", "b"))


def test_a_batch_without_statistics_says_so_above_its_table(tmp_path, capsys):
    assert cli.main(["run", "boat", "--seeds", "0,1", "--duration", "0.3", "--jobs", "1", "--quiet",
                     "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "no statistics in any run: seed 0: no statistics: the run ends at 0.3 s" in out
    assert "los_error_deg" not in out                    # no empty LOS rows pretending to be results

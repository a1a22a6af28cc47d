"""The CLI's errors a user can fix: one line ``ptz-twin: error: ...`` on stderr, exit 2, no traceback, and nothing
written to --out (the flags are checked before the simulation runs; the unstable run is stopped at t ~ 0)."""
from __future__ import annotations

import os
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import pytest

from twin import cli


def _cli(*args, env_extra=None, drop=(), stdout=subprocess.PIPE, timeout=120) -> subprocess.CompletedProcess:
    env = {**os.environ, "CI": "1", "MUJOCO_GL": "egl", **(env_extra or {})}
    for k in drop:
        env.pop(k, None)
    return subprocess.run([sys.executable, "-m", "twin.cli", *args], stdout=stdout, stderr=subprocess.PIPE,
                          text=True, env=env, timeout=timeout)


def _assert_one_line_error(p: subprocess.CompletedProcess, needle: str) -> None:
    assert p.returncode == cli.EXIT_USAGE, (p.returncode, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert lines[0].startswith("ptz-twin: error: "), lines[0]
    assert "Traceback" not in p.stderr
    assert needle in lines[0], lines[0]


# (extra args, text the line must contain: the flag and the value as typed, or what is allowed)
CASES = [
    (("--seed", "-1"), "--seed -1: expected an integer >= 0"),
    (("--seeds", "3-1"), "--seeds 3-1: the range is empty (3 > 1)"),
    (("--seeds", "0,2,2"), "a seed is repeated"),
    (("--seeds", "0-x"), "--seeds 0-x: expected A-B"),
    (("--duration", "inf"), "--duration inf: expected a finite number of seconds > 0"),
    (("--duration", "nan"), "--duration nan: expected a finite number"),
    (("--duration", "0"), "--duration 0: expected"),
    (("--seeds", "0-1", "--jobs", "0"), "--jobs 0: expected a number of processes >= 1"),
    (("--jobs", "2"), "--jobs 2 without --seeds"),
    (("--seed", "1", "--seeds", "0-1"), "--seed and --seeds together"),
    (("--rrd", "x.rrd", "--no-rrd"), "not allowed with argument --rrd"),
    (("--jobs", "two"), "argument --jobs: invalid int value: 'two'"),
    (("--camera-fps", "0"), "--camera-fps 0: expected a frame rate in (0, 60]"),
    # a batch keeps metrics only: a recording, a viewer or camera frames asked for would be silently dropped
    (("--seeds", "0-1", "--rrd", "x.rrd"), "--rrd with --seeds: a batch writes only aggregate.json and runs.csv"),
    (("--seeds", "0-1", "--spawn"), "--spawn with --seeds"),
    (("--seeds", "0-1", "--camera-fps", "5"), "--camera-fps with --seeds"),
    (("--out", ""), "--out '': expected a folder"),        # not silently the default folder
    (("--set", "controller.nope=1"), "unknown parameter 'controller.nope'"),   # the key as typed, prefix kept
    (("--set", "faults.0.start_s=3"), "--set faults.0.start_s: faults is a list, set whole"),
    (("--set", "faults=[{kind = encoder_spike}]"), "--set faults: cannot parse value"),   # unquoted TOML string
]


@pytest.mark.parametrize("extra, needle", CASES, ids=[" ".join(c[0]) for c in CASES])
def test_bad_flags_are_one_line_before_the_run(tmp_path, extra, needle):
    out = tmp_path / "out"
    p = _cli("run", "step-pan-5", "--duration", "1", "--out", str(out), *extra)
    _assert_one_line_error(p, needle)
    assert not out.exists()


def test_out_that_is_a_file_is_refused_before_the_run(tmp_path):
    f = tmp_path / "results"
    f.write_text("keep me\n")
    p = _cli("run", "step-pan-5", "--duration", "1", "--out", str(f))
    _assert_one_line_error(p, f"--out '{f}' is an existing file")
    assert f.read_text() == "keep me\n"
    p = _cli("run", "step-pan-5", "--duration", "1", "--out", str(f / "sub"))
    _assert_one_line_error(p, "is a file, so the folder cannot be created")
    assert f.read_text() == "keep me\n"


def test_out_in_a_folder_that_cannot_be_written(tmp_path):
    # /proc cannot hold new folders, even for root (a chmod'ed folder would not stop root)
    p = _cli("run", "step-pan-5", "--duration", "1", "--out", "/proc/ptz-twin-out")
    _assert_one_line_error(p, "cannot write in the folder '/proc'")
    assert not Path("/proc/ptz-twin-out").exists()


def test_rrd_that_is_a_folder(tmp_path):
    out = tmp_path / "out"
    p = _cli("run", "step-pan-5", "--duration", "1", "--out", str(out), "--rrd", str(tmp_path))
    _assert_one_line_error(p, "is a folder; expected a file name")
    assert not out.exists()


def test_a_folder_named_like_a_scenario_file(tmp_path):
    d = tmp_path / "x.toml"
    d.mkdir()
    out = tmp_path / "out"
    p = _cli("run", str(d), "--out", str(out))
    _assert_one_line_error(p, "is a folder; expected a .toml file")
    assert not out.exists()


def test_camera_with_an_empty_mujoco_gl_renders_headless(tmp_path):
    """An empty MUJOCO_GL is taken as unset (twin/__init__.py: egl), so the camera view renders instead of failing."""
    out = tmp_path / "out"
    p = _cli("run", "step-pan-5", "--duration", "1", "--camera-fps", "5", "--out", str(out),
             env_extra={"MUJOCO_GL": ""})
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr and (out / "recording.rrd").is_file()


@pytest.mark.parametrize("batch", [(), ("--seeds", "0-1", "--jobs", "2")], ids=["single", "batch"])
def test_an_unstable_simulation_names_the_parameter(tmp_path, batch):
    """A 1e6 N m/rad belt (5 orders above the default) diverges at the first physics steps."""
    out = tmp_path / "out"
    p = _cli("run", "step-tilt-5", "--duration", "1", "--out", str(out),
             "--set", "model.gimbal.tilt_belt_stiffness_nm_rad=1e6", *batch)
    _assert_one_line_error(p, "the simulation went unstable")
    assert "tilt_belt_stiffness_nm_rad" in p.stderr and "model.loop.physics_dt_s" in p.stderr
    assert not out.exists()


def test_spawn_without_a_display_warns_and_still_prints_the_summary(tmp_path):
    out = tmp_path / "out"
    p = _cli("run", "step-pan-5", "--duration", "0.5", "--spawn", "--out", str(out),
             drop=("DISPLAY", "WAYLAND_DISPLAY"))
    assert p.returncode == 0, p.stderr
    assert "LOS error" in p.stdout and "rerun " in p.stdout
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ptz-twin: warning: --spawn: no display"), p.stderr
    assert (out / "recording.rrd").is_file()


def test_a_closed_stdout_ends_quietly_with_141():
    """`ptz-twin list | head`: the reader is gone before the first write (deterministic: the read end is closed
    before the process starts). 141 = 128 + SIGPIPE, what a shell reports for `ls | head` (pipefail sees it)."""
    r, w = os.pipe()
    os.close(r)
    try:
        p = _cli("list", stdout=w)
    finally:
        os.close(w)
    assert p.returncode == cli.EXIT_BROKEN_PIPE == 141
    assert p.stderr == ""


def test_version_is_the_installed_package_version():
    p = _cli("--version")
    assert p.returncode == 0
    assert p.stdout.strip() == f"ptz-twin {version('ptz-twin')}"

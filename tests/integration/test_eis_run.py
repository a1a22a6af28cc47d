"""The EIS in the twin: records and metrics of a short run, the metrics against closed forms, the base servo on the
vibration, and that the EIS only ever gets the MCPU's inputs."""
from __future__ import annotations

import inspect
import math
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from controllers.eis import EisSettings
from twin.evaluation.eis_metrics import compute_eis_metrics, focal_px

ROOT = Path(__file__).resolve().parents[2]
OPT = dict(exposure_s=0.01, width_px=1920, hfov_wide_rad=math.radians(66.7), hfov_tele_rad=math.radians(2.36))


def _fine_yawing(w_rad_s: float, roll_rate_rad_s: float = 0.0, t_end: float = 3.0):
    """Truth: the camera level, looking north, yawing right at w and rolling at roll_rate; desired: level north."""
    t = np.arange(0.0, t_end + 1e-9, 0.001)
    rot = Rotation.from_euler("ZYX", np.column_stack((w_rad_s * t, 0 * t, roll_rate_rad_s * t)))
    q = rot.as_quat(scalar_first=True)
    return {"t_s": t, "cam_quat_ned_wxyz": q, "desired_quat_ned_wxyz": np.tile([1.0, 0, 0, 0], (t.size, 1))}


def _eis_records(t, shift_tele, shift_wide=None, roll=None):
    n = t.size
    return {"eis_frame_t_s": t, "eis_shift_tele_px": shift_tele,
            "eis_shift_wide_px": np.zeros((n, 2)) if shift_wide is None else shift_wide,
            "eis_roll_rad": np.zeros(n) if roll is None else roll, "eis_saturated": np.zeros((n, 2)),
            "eis_margin_used": np.zeros((n, 2)), "eis_ready": np.ones(n)}


def test_metrics_against_closed_forms():
    w = 0.001                                                   # rad/s yaw: the scene drifts left
    fine = _fine_yawing(w)
    t = np.arange(1, 80) / 30.0
    f = focal_px(1920, OPT["hfov_tele_rad"])
    fw = focal_px(1920, OPT["hfov_wide_rad"])
    x = -f * np.tan(w * t)                                      # the desired axis on the sensor, exact
    zero = compute_eis_metrics(_eis_records(t, np.zeros((t.size, 2))), fine, transient_s=0.0, **OPT)
    step = np.abs(np.diff(x))
    assert zero["image_motion_eis_px"]["tele"]["rms"] == pytest.approx(math.sqrt(np.mean(step ** 2)), rel=1e-6)
    assert zero["image_motion_eis_px"]["tele"]["mechanical_rms"] == pytest.approx(
        zero["image_motion_eis_px"]["tele"]["rms"], rel=1e-12)
    assert zero["blur_tele_px"]["rms"] == pytest.approx(f * math.tan(w * 0.01), rel=1e-6)
    perfect = compute_eis_metrics(_eis_records(t, np.column_stack((x, 0 * x)),
                                               np.column_stack((-fw * np.tan(w * t), 0 * t))),
                                  fine, transient_s=0.0, **OPT)
    assert perfect["image_motion_eis_px"]["tele"]["rms"] < 1e-6
    assert perfect["image_motion_eis_px"]["wide"]["rms"] < 1e-6
    # a crop one frame late leaves exactly the per-frame step
    late = compute_eis_metrics(_eis_records(t, np.column_stack((np.r_[0.0, x[:-1]], 0 * x))), fine,
                               transient_s=0.0, **OPT)
    assert late["image_motion_eis_px"]["tele"]["rms"] == pytest.approx(
        math.sqrt(np.mean((np.diff(x) - np.diff(np.r_[0.0, x[:-1]])) ** 2)), rel=1e-6)
    # roll: a camera rolling at 0.1 rad/s, the crop rotated by 80 % of it: 20 % left
    fr = _fine_yawing(0.0, 0.1)
    r = compute_eis_metrics(_eis_records(t, np.zeros((t.size, 2)), roll=0.08 * t), fr, transient_s=0.0, **OPT)
    assert r["horizon_roll_eis_deg"]["max"] == pytest.approx(math.degrees(0.02 * t[-1]), rel=1e-6)


@pytest.fixture(scope="module")
def boat_run():
    from twin.run import run
    return run("boat", "predictive", duration_s=12.0, seed=0, baseline=False, eis=True,
               overrides={"controller.calibration.enabled": False})  # no power-on still phase: 12 s of sea


def test_a_run_records_every_frame_and_reports_the_eis(boat_run):
    r = boat_run
    e = r.eis
    n = e["eis_frame_t_s"].size
    assert n == pytest.approx(12.0 * 30, abs=2)
    np.testing.assert_allclose(np.diff(e["eis_frame_t_s"]), 1 / 30, rtol=1e-9)
    for k, w in (("eis_shift_tele_px", 2), ("eis_shift_wide_px", 2), ("eis_saturated", 2), ("eis_margin_used", 2)):
        assert e[k].shape == (n, w) and np.isfinite(e[k]).all()
    assert np.isfinite(e["eis_roll_rad"]).all()
    assert e["eis_ready"][-1] == 1.0 and e["eis_ready"][0] == 0.0      # the EIS's filter calibrates first
    m = r.metrics
    for k in ("image_motion_eis_px", "horizon_roll_eis_deg", "eis_margin_used", "blur_tele_px"):
        assert m[k] is not None
    # the same per-frame pipeline without a crop reproduces the mechanical image-motion metric (the two differ
    # only by the roll of an off-centre point: the LOS offset here is < 1 deg)
    mech = m["image_motion_eis_px"]["tele"]["mechanical_rms"]
    assert mech == pytest.approx(m["image_motion_px"]["tele"]["rms"], rel=0.1)
    # the EIS removes part of the motion and most of the horizon roll
    assert m["image_motion_eis_px"]["tele"]["rms"] < 0.8 * mech
    assert m["horizon_roll_eis_deg"]["rms"] < 0.8 * m["roll_error_deg"]["rms"]
    # shifts are tele/wide of the same angle
    kz = focal_px(1920, OPT["hfov_tele_rad"]) / focal_px(1920, OPT["hfov_wide_rad"])
    ok = (e["eis_saturated"].max(axis=1) == 0) & (e["eis_ready"] > 0)
    np.testing.assert_allclose(e["eis_shift_tele_px"][ok], kz * e["eis_shift_wide_px"][ok], rtol=1e-3, atol=1e-6)


def test_the_eis_gets_only_the_mcpu_inputs():
    from twin.loop.eis_part import EisPart
    from controllers.eis.eis import Eis
    assert list(inspect.signature(EisPart.tick).parameters) == ["self", "imu", "encoders", "t_s"]
    assert list(inspect.signature(Eis.update).parameters) == ["self", "t_frame_s", "imu", "encoders"]
    for path in ("twin/loop/eis_part.py", "controllers/eis/eis.py"):
        src = (ROOT / path).read_text()
        imports = re.findall(r"^\s*(?:from|import)\s+([\w.]+)", src, flags=re.M)
        assert not [i for i in imports if i.split(".")[0] in ("mujoco", "dm_control", "twin", "scenarios")
                    and i != "controllers"], (path, imports)
        assert "truth" not in re.sub(r'""".*?"""|#.*', "", src, flags=re.S).lower(), path
    # the twin hands the part exactly what the controller gets (observe()), nothing else
    twin_src = (ROOT / "twin/loop/twin.py").read_text()
    assert "eis_part.tick(imu, enc, t_s)" in twin_src


def test_the_base_servo_follows_the_vibration():
    from scenarios.loader import parse
    from twin.run import run
    s = parse({"duration_s": 1.0, "controller": "hold", "base": {"kind": "still", "vibration": {}},
               "mount": {"lever_arm_frd_m": [0.0, 0.0, -3.0]},
               "overrides": {"model": {"loop": {"truth_dt_s": 0.001}}}}, "vibration-test")
    r = run(s, "hold", baseline=False)
    from twin.plant import frames
    F = r.fine
    ok = np.isfinite(F["t_s"])
    R = Rotation.from_quat(F["base_quat_world_wxyz"][ok], scalar_first=True).as_matrix()
    e = frames.euler_from_R_ned_from_frd(frames.R_ned_from_frd(R))
    want = s.make_base().sample(F["t_s"][ok]).euler_rad
    for i in (0, 1):
        err = e[:, i] - want[:, i]
        assert np.sqrt(np.mean(err ** 2)) < 0.1 * np.sqrt(np.mean(want[:, i] ** 2))

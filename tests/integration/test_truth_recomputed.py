"""A boat run's metrics.json recomputed from its recorded truth with code written here, not twin.evaluation.metrics.

* LOS error: the camera's optical axis from the *raw* MuJoCo world quaternion of the camera body (``fine``,
  ``tilt_quat_world_wxyz``: body +x, world North-West-Up -> NED by flipping y and z), the desired axis from the
  scenario's desired Euler angles in closed form (x-column of Rz(yaw) Ry(pitch), yaw relative to the vessel's
  heading: boat.toml starts still at the mean pose, so that is the recorded base's forward axis at t = 0), the angle
  as 2 asin(|a - b| / 2).
* Attenuation: 20 log10 of the LOS RMS of a separate hold run (same seed) over that of the stabilized run.
* Image motion (tele): the camera's orientation interpolated on the geodesic between 200 Hz samples at the 30 fps
  frame times (scipy Rotation, rotation vectors), f_px tan(angle between consecutive optical axes) with
  f_px = (1920 / 2) / tan(2.36 deg / 2) (the [3P] Q6155-E datasheet figures, docs/sources.md sec. 1.1).
* Camera attitude: base pose (recorded Euler angles) composed with the model's chain of body frames and the pan
  and tilt hinges at the recorded joint angles, read from the compiled model and composed with scipy: float
  precision against the recorded ``cam_quat_ned_wxyz``, ``optical_axis_ned`` and ``cam_euler_rad``.
"""
from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import twin.run
from twin.plant.model import GIMBAL_PREFIX, make_physics

DURATION_S, SEED = 14.0, 7          # boat.toml: 3 s still + 5 s fade-in + 2 s transient, then 4 s of statistics
FLIP = np.array([1.0, -1.0, -1.0])  # world NWU <-> NED, and body FLU <-> FRD: a half turn about x


def _angle_rad(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between unit row vectors via the chord, 2 asin(|a - b| / 2) (accurate at small angles)."""
    return 2.0 * np.arcsin(np.clip(np.linalg.norm(a - b, axis=1) / 2.0, 0.0, 1.0))


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def _world_quat_to_rotation(q_wxyz: np.ndarray) -> Rotation:
    q = np.asarray(q_wxyz, dtype=float)
    return Rotation.from_quat(np.column_stack((q[:, 1:], q[:, :1])))


def _optical_axis_ned_from_raw(fine: dict) -> np.ndarray:
    axis_world = _world_quat_to_rotation(fine["tilt_quat_world_wxyz"]).apply([1.0, 0.0, 0.0])
    return axis_world * FLIP


def _desired_axis_ned(result, fine: dict) -> np.ndarray:
    _, pitch, yaw = result.scenario.desired_euler_rad
    a0 = _optical_axis_ned_from_raw({"tilt_quat_world_wxyz": fine["base_quat_world_wxyz"][:1]})[0]
    yaw = yaw + math.atan2(a0[1], a0[0])          # relative to the vessel's heading (the base's forward axis)
    return np.array([math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), -math.sin(pitch)])


def _los_deg(result) -> np.ndarray:
    f = result.fine
    t = f["t_s"]
    sel = t >= t[0] + result.metrics["transient_s"]
    cam = _optical_axis_ned_from_raw(f)[sel]
    return np.degrees(_angle_rad(cam, np.broadcast_to(_desired_axis_ned(result, f), cam.shape)))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    stab = twin.run.run("boat", duration_s=DURATION_S, seed=SEED)
    hold = twin.run.run("boat", controller="hold", duration_s=DURATION_S, seed=SEED, baseline=False)
    out = tmp_path_factory.mktemp("boat")
    stab.write(out, rrd=False, plots=False)
    return stab, hold, json.loads((out / "metrics.json").read_text())


def test_the_run_is_long_enough_to_mean_something(runs):
    stab, hold, mj = runs
    assert mj["transient_s"] == pytest.approx(10.0)
    assert np.count_nonzero(stab.fine["t_s"] >= mj["transient_s"]) >= 700
    assert _rms(_los_deg(hold)) > 0.5           # the boat really moves the unstabilized camera (degrees)


def test_los_error_recomputed(runs):
    stab, _, mj = runs
    los = _los_deg(stab)
    want = mj["los_error_deg"]
    assert _rms(los) == pytest.approx(want["rms"], rel=1e-9)
    assert float(np.max(los)) == pytest.approx(want["max"], rel=1e-9)
    assert float(np.percentile(los, 95)) == pytest.approx(want["p95"], rel=1e-9)


def test_attenuation_recomputed_from_a_separate_hold_run(runs):
    stab, hold, mj = runs
    rms_hold, rms_stab = _rms(_los_deg(hold)), _rms(_los_deg(stab))
    assert rms_hold == pytest.approx(mj["los_error_hold_deg"]["rms"], rel=1e-9)
    assert 20.0 * math.log10(rms_hold / rms_stab) == pytest.approx(mj["attenuation_db"], rel=1e-9)


def _geodesic_at(t: np.ndarray, rot: Rotation, t_query: np.ndarray) -> Rotation:
    """Constant-rate rotation between consecutive samples: R_i exp(s log(R_i^T R_i+1)), s in [0, 1]."""
    i = np.clip(np.searchsorted(t, t_query, side="right") - 1, 0, len(t) - 2)
    s = (t_query - t[i]) / (t[i + 1] - t[i])
    step = (rot[i].inv() * rot[i + 1]).as_rotvec()
    return rot[i] * Rotation.from_rotvec(step * s[:, None])


def test_tele_image_motion_recomputed(runs):
    stab, _, mj = runs
    f = stab.fine
    t = f["t_s"]
    rot = _world_quat_to_rotation(f["tilt_quat_world_wxyz"])      # world-frame: the angle is frame-independent
    t0 = t[0] + mj["transient_s"]
    frames = t0 + np.arange(int(math.floor((t[-1] - t0) * 30.0 + 1e-9)) + 1) / 30.0
    axes = _geodesic_at(t, rot, frames).apply([1.0, 0.0, 0.0])
    f_px = 960.0 / math.tan(math.radians(2.36) / 2.0)
    px = f_px * np.tan(_angle_rad(axes[:-1], axes[1:]))
    tele = mj["image_motion_px"]["tele"]
    assert len(px) >= 100
    assert _rms(px) == pytest.approx(tele["rms"], rel=1e-10)
    assert float(np.percentile(px, 95)) == pytest.approx(tele["p95"], rel=1e-10)


def _chain(m: mujoco.MjModel, body: str, stop: str) -> list[int]:
    """Body ids from ``stop``'s child down to ``body``."""
    ids, b = [], m.body(body).id
    while b != m.body(stop).id:
        ids.append(b)
        b = int(m.body_parentid[b])
        assert b != 0, f"{stop} is not an ancestor of {body}"
    return ids[::-1]


def test_camera_attitude_is_base_pose_then_pan_then_tilt(runs):
    """R_ned_from_cam = D R_world_from_base (prod_i body_quat_i Rot(axis_i, q_i)) D, D = diag(1, -1, -1)."""
    stab, _, _ = runs
    T = stab.ticks
    physics = make_physics(twin.run.twin_config(stab.scenario, {}).model)
    m = physics.model.ptr
    hinges = {m.joint(GIMBAL_PREFIX + j).bodyid[0]: (m.jnt_axis[m.joint(GIMBAL_PREFIX + j).id], T[f"{j}_rad"])
              for j in ("pan", "tilt")}
    D = np.diag(FLIP)
    roll, pitch, yaw = np.asarray(T["base_euler_rad"]).T
    R_ned_base = Rotation.from_euler("ZYX", np.column_stack((yaw, pitch, roll)))
    R = Rotation.from_matrix(D @ R_ned_base.as_matrix() @ D)       # world-from-base (FLU)
    chain = _chain(m, GIMBAL_PREFIX + "camera", "base")
    assert set(hinges) <= set(chain)
    for b in chain:
        q = m.body_quat[b]
        R = R * Rotation.from_quat([q[1], q[2], q[3], q[0]])
        if b in hinges:
            axis, angle = hinges[b]
            R = R * Rotation.from_rotvec(np.outer(angle, axis))
        else:
            assert m.body_jntnum[b] == 0, f"an unexpected joint in body {m.body(b).name}"
    R_cam_ned = D @ R.as_matrix() @ D
    q_rec = np.asarray(T["cam_quat_ned_wxyz"])
    rec = Rotation.from_quat(np.column_stack((q_rec[:, 1:], q_rec[:, :1])))
    err = (rec.inv() * Rotation.from_matrix(R_cam_ned)).magnitude()
    assert np.max(err) < 1e-9
    np.testing.assert_allclose(T["optical_axis_ned"], R_cam_ned[:, :, 0], atol=1e-9)
    ypr = Rotation.from_matrix(R_cam_ned).as_euler("ZYX")
    dq = (np.asarray(T["cam_euler_rad"])[:, ::-1] - ypr + math.pi) % (2 * math.pi) - math.pi
    assert np.max(np.abs(dq)) < 1e-9
    # the joint angles did move: the composition is exercised, not an identity
    assert np.ptp(T["pan_rad"]) > 0.01 and np.ptp(T["tilt_rad"]) > 0.01

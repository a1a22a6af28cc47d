"""The rendered view proves the px/frame numbers, and the video/EIS composition does what it says.

Oracles:
* the image itself: phase correlation (scikit-image) between consecutive rendered tele frames measures how far
  the picture moved; MuJoCo's OpenGL projection with the lens' HFOV made the picture, the metric's
  ``f_px tan(angle)`` (twin/evaluation/metrics.py) predicts it from the true attitude alone;
* the pinhole projection of a known scenery point (models/q6155e/scene.xml) into the rendered image;
* for the EIS crop: images moved/rotated by an independent routine (numpy roll, scipy.ndimage.rotate) come out
  still after the crop with the known motion.
"""
from __future__ import annotations

import math
from dataclasses import replace

import mujoco
import numpy as np
import pytest
import scipy.ndimage

from scenarios.loader import load
from twin.evaluation.image_motion import compare, frame_shifts_px
from twin.evaluation.metrics import CameraOptics
from twin.outputs.video import Composer, eis_crop, write_video
from twin.sensors.camera import HFOV_RAD, CameraFrames, RenderWorld

pytestmark = pytest.mark.integration
W, H = 320, 180          # 1/6 of 1080p, same HFOV: sensor px = 6 x render px


@pytest.fixture(scope="module")
def shaker_run():
    """1.6 s of the hold controller on a shaker (yaw/pitch/roll 1 deg at 0.5/0.8/0.6 Hz, from t = 0): the tele view
    moves ~100 px/frame (1080p) over the vessel at 200 m and the sky; rotation about a pivot at the camera, so
    no parallax."""
    import twin.run as tr
    s = replace(load("shakespear"), base={"kind": "shaker", "yaw_amplitude_deg": 1.0, "pitch_amplitude_deg": 1.0,
                                          "roll_amplitude_deg": 1.0, "yaw_freq_hz": 0.5, "pitch_freq_hz": 0.8,
                                          "roll_freq_hz": 0.6})
    return tr.run(s, "hold", duration_s=1.6, seed=0, baseline=False, camera_fps=30.0, camera_size=(W, H))


def test_the_lens_hfov_is_the_metrics():
    """The rendered lens and the metric use the same datasheet HFOV (docs/sources.md sec. 1.1)."""
    o = CameraOptics()
    assert HFOV_RAD["tele"] == o.hfov_tele_rad and HFOV_RAD["wide"] == o.hfov_wide_rad


def test_image_based_px_per_frame_agrees_with_the_optical_axis_metric(shaker_run):
    r = shaker_run
    c = compare(r.camera_frames, r.fine, "tele", optics=CameraOptics())
    assert c["frames"] >= 45
    assert c["axis_rms_px"] > 50.0, "the scenario must move the tele image visibly"
    # The RMS px/frame, image vs metric, within 10 % (issue 11); per component (right, down) with the sign, the
    # difference within 3 % of the RMS (measured 0.7 %): also catches a 10 % FOV error, which moves the RMS by 9 %.
    assert abs(c["ratio"] - 1.0) < 0.10, c
    assert c["difference_rms_px"] < 0.03 * c["axis_rms_px"], c
    img, ax = c["series"]["image_px"], c["series"]["axis_px"]
    for i in range(2):
        assert np.corrcoef(img[:, i], ax[:, i])[0, 1] > 0.98
    # The metric's own summary (uniform 30 fps from the transient on) agrees with the image over the same window.
    late = c["series"]["t_s"] >= r.fine["t_s"][0] + r.metrics["transient_s"]
    assert late.sum() >= 10
    img_rms = math.sqrt(float(np.mean(np.sum(img[late] ** 2, axis=1))))
    assert abs(img_rms / r.metrics["image_motion_px"]["tele"]["rms"] - 1.0) < 0.10


def test_a_scenery_point_projects_where_the_pinhole_says():
    """Rig at the origin, 3 m above the sea, looking at the north buoy's topmark (70 m north, 2.75 m above the sea)
    with a 0.4 deg offset to the right: the sphere's silhouette is centred f_px tan(0.4 deg) left of the centre."""
    world = RenderWorld(W, H, ("tele",))
    ball = world.m.body("buoy_north").pos + np.array([0.0, 0.0, 2.75 - 4.0])   # scenery body at z = -4 (sea level)
    eye = np.array([0.0, 0.0, -1.0])
    fwd = ball - eye
    yaw_off = math.radians(0.4)                      # camera turned right (towards -y = east) by 0.4 deg
    az = math.atan2(fwd[1], fwd[0]) - yaw_off
    el = math.atan2(fwd[2], math.hypot(fwd[0], fwd[1]))
    look = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    right = np.cross(look, [0, 0, 1.0]); right /= np.linalg.norm(right)
    up = np.cross(right, look)
    R = np.column_stack((right, up, -look))          # MuJoCo camera: x right, y up, looking along -z
    q = np.empty(4); mujoco.mju_mat2Quat(q, R.flatten())
    world.place(eye, q)
    with mujoco.Renderer(world.m, height=H, width=W) as rnd:
        rnd.enable_segmentation_rendering()          # geom ids per pixel: the silhouette, free of shading
        rnd.update_scene(world.d, camera="tele")
        seg = rnd.render()
    sphere = [g for g in range(world.m.ngeom) if world.m.geom_bodyid[g] == world.m.body("buoy_north").id
              and world.m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE]
    mask = (seg[..., 0] == sphere[0]) & (seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM)
    assert mask.sum() > 200
    cx = np.nonzero(mask)[1].mean()
    f_px = 0.5 * W / math.tan(0.5 * HFOV_RAD["tele"])
    assert cx - (W - 1) / 2 == pytest.approx(-f_px * math.tan(yaw_off), abs=0.5)
    assert np.nonzero(mask)[0].mean() == pytest.approx((H - 1) / 2, abs=0.5)


def test_eis_crop_undoes_a_known_translation_and_roll():
    rng = np.random.default_rng(1)
    base = scipy.ndimage.gaussian_filter(rng.uniform(0, 255, (H, W, 3)), (2, 2, 0)).astype(np.uint8)
    ref = eis_crop(base, (0.0, 0.0), 0.0)
    inner = (slice(20, H - 20), slice(30, W - 30))
    # Content moved 7 px right and 4 px down (np.roll: independent of the warp); the crop window follows it.
    moved = np.roll(base, (4, 7), axis=(0, 1))
    out = eis_crop(moved, (7.0, 4.0), 0.0)
    assert np.abs(out[inner].astype(float) - ref[inner]).mean() < 1.0
    assert np.abs(eis_crop(moved, (0.0, 0.0), 0.0)[inner].astype(float) - ref[inner]).mean() > 10.0
    # Content turned 3 deg counter-clockwise on screen (scipy.ndimage.rotate, positive angle = CCW as displayed).
    turned = scipy.ndimage.rotate(base, 3.0, axes=(1, 0), reshape=False, order=1, mode="nearest")
    out = eis_crop(turned, (0.0, 0.0), math.radians(3.0))
    bad = eis_crop(turned, (0.0, 0.0), -math.radians(3.0))
    e_good = np.abs(out[inner].astype(float) - ref[inner]).mean()
    e_bad = np.abs(bad[inner].astype(float) - ref[inner]).mean()
    assert e_good < 3.0 and e_bad > 3 * e_good
    # The crop gives up 10 % of each dimension: input 45 px right of the centre shows 45 / 0.9 = 50 px right.
    dot = np.zeros((H, W, 3), np.uint8)
    cx, cy = (W - 1) / 2, (H - 1) / 2
    dot[int(cy) - 1:int(cy) + 2, int(cx) + 44:int(cx) + 47] = 255          # centred at cx + 45 (cx = 159.5)
    seen = eis_crop(dot, (0.0, 0.0), 0.0)[..., 0].astype(float)
    col = (seen.sum(axis=0) * np.arange(W)).sum() / seen.sum()
    assert col - cx == pytest.approx((int(cx) + 45 - cx) / 0.9, abs=0.2)
    with pytest.raises(ValueError, match="shift"):
        eis_crop(base, (math.nan, 0.0), 0.0)


def test_video_with_and_without_eis(shaker_run, tmp_path):
    """Two panels and "EIS: off" without ``eis``; three with a synthetic ``eis`` that follows the true content
    motion, whose third panel then stands still (phase correlation) while the stabilized one moves."""
    r = replace(shaker_run, video=True, hold_fine=shaker_run.fine, hold_camera_frames=shaker_run.camera_frames)
    comp = Composer(r)
    assert len(comp.panels) == 2 and comp.W % 2 == 0 and comp.H % 2 == 0
    t = np.asarray(r.camera_frames[0])
    n = 12
    c = compare((t[:n], r.camera_frames.views["tele"][:n]), r.fine, "tele")
    axis = np.vstack(([0.0, 0.0], c["series"]["axis_px"]))             # content motion per frame, sensor px
    eis = {"eis_frame_t_s": t[:n], "eis_shift_tele_px": np.cumsum(axis, axis=0),
           "eis_shift_wide_px": np.zeros((n, 2)), "eis_roll_rad": np.zeros(n)}
    cf = CameraFrames(t[:n], {k: v[:n] for k, v in r.camera_frames.views.items()})
    r3 = replace(r, eis=eis, camera_frames=cf, hold_camera_frames=cf)
    comp3 = Composer(r3)
    assert len(comp3.panels) == 3
    frames = np.stack([comp3.frame(k) for k in range(n)])
    y0, x0 = 30, 2 * (comp3.w + 4)                                      # tele row, third panel
    crop = frames[:, y0 + 40:y0 + comp3.h, x0:x0 + comp3.w]              # below the label
    stab = frames[:, y0 + 40:y0 + comp3.h, comp3.w + 4:2 * comp3.w + 4]
    s_eis, _ = frame_shifts_px(crop)
    s_stab, _ = frame_shifts_px(stab)
    assert np.sqrt(np.mean(np.sum(s_eis ** 2, axis=1))) < 0.15 * np.sqrt(np.mean(np.sum(s_stab ** 2, axis=1)))
    path = write_video(tmp_path / "v.mp4", r3)
    import av
    with av.open(str(path)) as cont:
        st = cont.streams.video[0]
        assert (st.codec_context.name, st.width, st.height) == ("h264", comp3.W, comp3.H)
        assert sum(1 for _ in cont.decode(video=0)) == n


@pytest.mark.parametrize("argv, msg", [(["--video", "--seeds", "0-1"], "--seeds"),
                                       (["--video", "--camera-fps", "10"], "30 fps")])
def test_cli_refuses_video_flags_that_cannot_make_one_video(argv, msg, capsys, tmp_path):
    from twin.cli import EXIT_USAGE, main
    assert main(["run", "boat", "--duration", "1", "--out", str(tmp_path / "o"), *argv]) == EXIT_USAGE
    assert msg in capsys.readouterr().err

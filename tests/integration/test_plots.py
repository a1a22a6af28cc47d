"""PNG plots: written, valid PNG files of sensible size, not blank, also without optional signals."""
from __future__ import annotations

import struct

import numpy as np
import pytest
from matplotlib.image import imread
from scipy.spatial.transform import Rotation

from twin.outputs.plots import write_plots

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
MIN_SIDE_PX = 500  # readable on a screen
MAX_SIDE_PX = 2000
MIN_BYTES = 20_000  # an empty white canvas of this size compresses to a few kB
EXPECTED = {"tracking.png", "stabilization_error.png", "estimation.png", "imu.png"}


def synthetic_run(duration_s: float = 4.0, seed: int = 0, optional: bool = True):
    rng = np.random.default_rng(seed)
    t, tf, ti = (np.arange(0, duration_s, dt) for dt in (0.05, 0.005, 0.002))
    n = t.size
    cam_t = Rotation.from_rotvec(np.column_stack((0.02 * np.sin(t), 0.05 * np.sin(2 * t), 0.1 * t)))
    ticks = {"t_s": t, "cam_euler_rad": cam_t.as_euler("ZYX")[:, ::-1],
             "est_euler_rad": cam_t.as_euler("ZYX")[:, ::-1] + rng.normal(0, 2e-3, (n, 3))}
    if not optional:
        ticks["est_euler_rad"] = np.full((n, 3), np.nan)
    for ax, f_hz in (("pan", 0.5), ("tilt", 0.8)):
        ticks[f"{ax}_ref_rad"] = 0.2 * np.sin(2 * np.pi * f_hz * t) if optional else np.full(n, np.nan)
        ticks[f"{ax}_rad"] = 0.2 * np.sin(2 * np.pi * f_hz * (t - 0.1))
        ticks[f"{ax}_encoder_rad"] = np.round(ticks[f"{ax}_rad"], 3)
        ticks[f"{ax}_cmd_rad_s"] = 0.2 * 2 * np.pi * f_hz * np.cos(2 * np.pi * f_hz * t)
    cam_f = Rotation.from_rotvec(np.column_stack((0.02 * np.sin(tf), 0.05 * np.sin(2 * tf), 0.1 * tf)))
    fine = {"t_s": tf, "cam_quat_ned_wxyz": cam_f.as_quat(scalar_first=True),
            "desired_quat_ned_wxyz": np.tile([1.0, 0, 0, 0], (tf.size, 1))}
    imu = {"t_s": ti, "gyro_rad_s": rng.normal(0, 0.02, (ti.size, 3)),
           "accel_m_s2": [9.81, 0, 0] + rng.normal(0, 0.05, (ti.size, 3))}
    return ticks, fine, imu, {"scenario": "synthetic", "controller": "fake", "seed": seed}


def png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == PNG_MAGIC and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


@pytest.mark.parametrize("optional", [True, False])
def test_writes_valid_readable_pngs(tmp_path, optional):
    ticks, fine, imu, meta = synthetic_run(optional=optional)
    meta = {**meta, "statistics_from_s": 1.0, "tilt_range_rad": (-np.pi / 2, np.radians(20.0))}
    ticks["tilt_lost_steps"] = np.where(ticks["t_s"] > 2.0, 4.0, 0.0)
    paths = write_plots(ticks, fine, imu, meta, tmp_path / "plots", baseline_fine=fine)
    # no estimate exposed (a joint experiment's pid-joint): no empty estimation plot
    assert {p.name for p in paths} == (EXPECTED if optional else EXPECTED - {"estimation.png"})
    for p in paths:
        data = p.read_bytes()
        width, height = png_size(data)
        assert MIN_SIDE_PX <= width <= MAX_SIDE_PX and MIN_SIDE_PX <= height <= MAX_SIDE_PX, (p.name, width, height)
        assert len(data) >= MIN_BYTES, (p.name, len(data))
        img = imread(p)  # decodes the whole file: catches truncation
        assert img.shape[:2] == (height, width)
        assert float(np.std(img[..., :3])) > 0.02  # not a blank canvas


def test_true_joint_angles_at_the_truth_rate_closed_form():
    """Camera body = chassis . Rz(-pan) Ry(-tilt) in MuJoCo's FLU axes (pan right about down, tilt up about right):
    the angles come back exactly, pan unwrapped through +-180 deg."""
    from twin.outputs.plots import joint_angles_from_fine
    t = np.linspace(0.0, 2.0, 401)
    pan, tilt = np.radians(200.0) * t, np.radians(15.0) * np.sin(3 * t) - 0.3
    chassis = Rotation.from_rotvec(np.column_stack((0.1 * np.sin(t), 0.05 * t, 0.2 * t)))
    cam = chassis * Rotation.from_euler("ZY", np.column_stack((-pan, -tilt)))
    fine = {"chassis_quat_world_wxyz": chassis.as_quat(scalar_first=True),
            "tilt_quat_world_wxyz": cam.as_quat(scalar_first=True)}
    p, q = joint_angles_from_fine(fine)
    np.testing.assert_allclose(p, pan, atol=1e-9)
    np.testing.assert_allclose(q, tilt, atol=1e-9)


@pytest.mark.parametrize("meta, end_s, still_s, where", [
    ({"power_on_still_s": 1.5}, 1.5, 1.5, "base held still"),
    # [calibration] still_s shorter than the sweep: the run states the sweep's end, the base moves from still_s on
    ({"power_on_still_s": 0.5, "calibration_s": 2.0}, 2.0, 0.5, "base still until 0.5 s, then moving"),
    ({"power_on_still_s": 0.0, "calibration_s": 2.0}, 2.0, 0.0, "on the moving base"),
    # a still phase longer than the sweep: the band ends with the sweep (the rest is stabilizing on a still base)
    ({"power_on_still_s": 3.0, "calibration_s": 2.0}, 2.0, 2.0, "base held still"),
])
def test_the_calibration_band_spans_the_phase_the_meta_states(tmp_path, meta, end_s, still_s, where):
    from matplotlib.figure import Figure
    from twin.outputs.plots import _shade_window, calibration_phase
    ticks, fine, imu, base_meta = synthetic_run()
    meta = {**base_meta, "statistics_from_s": 3.0, **meta}
    assert calibration_phase(meta) == (end_s, still_s)
    band = _shade_window(Figure().subplots(), meta, ticks["t_s"])[0]
    assert (band.get_x(), band.get_x() + band.get_width()) == (0.0, end_s)     # axvspan: a Rectangle, data x
    assert f"fake's power-on calibration\n(t < {end_s:g} s, {where}; not stabilizing)" == band.get_label()
    paths = write_plots(ticks, fine, imu, meta, tmp_path)           # and the figures still draw
    assert all(p.stat().st_size >= MIN_BYTES for p in paths)


def test_no_calibration_phase_without_a_positive_finite_still_phase():
    from twin.outputs.plots import calibration_phase
    for meta in ({}, {"power_on_still_s": 0.0}, {"power_on_still_s": float("nan")}, {"power_on_still_s": None},
                 {"power_on_still_s": True}):
        assert calibration_phase(meta) is None, meta

"""The EIS's figures against the truth: stabilized image motion, horizon roll left, margin used, blur.

Inputs: the EIS's per-frame records (twin/loop/eis_part.py: ``eis_frame_t_s``, ``eis_shift_*_px``,
``eis_roll_rad``, ``eis_saturated``, ``eis_margin_used``) and the run's 200 Hz truth (``fine``: the camera's and
the desired attitude in NED), slerped to the frame times. Per frame k and zoom (pinhole f = (W/2)/tan(HFOV/2)):

* p_k = f (d_y/d_x, d_z/d_x), d = R_cam^T x_des: where the desired optical axis (a scene point at infinity) is on
  the sensor (+x right, +y down), the true image motion of the scene;
* in the crop's coordinates (centre c_k, rotated by theta_k counter-clockwise): u_k = (p_k - c_k) . (cos, -sin),
  v_k = (p_k - c_k) . (sin, cos). ``image_motion_eis_px`` = |(u, v)_{k+1} - (u, v)_k|, frame to frame: what the
  viewer of the stabilized stream sees move. With c = 0, theta = 0 the same formula gives the mechanics alone
  (``mechanical_rms`` / ``mechanical_p95``: like the existing ``image_motion_px``, which takes the angle between
  consecutive optical axes; the two differ only by the roll of an off-centre point);
* ``horizon_roll_eis_deg`` = true twist about the optical axis (twin/evaluation/metrics.py ``roll_error_rad``)
  minus theta_k, wrapped;
* ``blur_tele_px``: f_tele tan(angle between the optical axes at t_k -+ exposure/2): the motion within one exposure,
  which no crop removes (the centre's; a twist adds nothing at the centre);
* ``eis_margin_used`` per zoom: p95 of m*/m, the saturated frames and the frames counted.

Pixels are sensor pixels (the scale of ``image_motion_px``); the cropped stream shown at the sensor's width is
magnified by 1 / (1 - 2 m) (1.25 at m = 10 %). Statistics over frames with t >= t_first + transient_s.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from twin.evaluation.metrics import _clean, _stats, _unit_quats, angle_between_rad, roll_error_rad, wrap_pi


def _slerp(t: np.ndarray, q_wxyz: np.ndarray, t_at: np.ndarray) -> Rotation:
    q = _unit_quats(q_wxyz)
    ok = np.isfinite(t) & np.all(np.isfinite(q), axis=1)
    t, q = t[ok], q[ok]
    keep = np.concatenate(([True], np.diff(t) > 0.0))
    return Slerp(t[keep], Rotation.from_quat(q[keep], scalar_first=True))(t_at)


def focal_px(width_px: int, hfov_rad: float) -> float:
    return 0.5 * width_px / math.tan(0.5 * hfov_rad)


def scene_point_px(R_cam: Rotation, R_des: Rotation, f_px: float) -> np.ndarray:
    """(F, 2) sensor position of the desired optical axis in the true camera's image [px] (module doc)."""
    d = R_cam.inv().apply(R_des.apply(np.array([1.0, 0.0, 0.0])))
    dx = np.maximum(d[:, 0], 1e-6)                     # behind the camera: far off the sensor, finite
    return f_px * np.column_stack((d[:, 1] / dx, d[:, 2] / dx))


def crop_coordinates(p: np.ndarray, c: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """(F, 2) positions p in the crop centred at c, rotated by theta (counter-clockwise in the image)."""
    q = p - c
    ct, st = np.cos(theta), np.sin(theta)
    return np.column_stack((q[:, 0] * ct - q[:, 1] * st, q[:, 0] * st + q[:, 1] * ct))


def compute_eis_metrics(eis: Mapping[str, Any], fine: Mapping[str, Any], *, exposure_s: float, width_px: int,
                        hfov_wide_rad: float, hfov_tele_rad: float, transient_s: float) -> dict:
    """The EIS metrics (module doc) as JSON-ready builtins (None where there is no data, never NaN)."""
    tf = np.asarray(fine["t_s"], dtype=float)
    t = np.asarray(eis["eis_frame_t_s"], dtype=float)
    okf = np.isfinite(tf)
    none = {"image_motion_eis_px": None, "horizon_roll_eis_deg": None, "eis_margin_used": None, "blur_tele_px": None}
    if t.size < 2 or okf.sum() < 2:
        return none
    lo, hi = float(tf[okf].min()), float(tf[okf].max())
    h = 0.5 * exposure_s
    win = (t >= lo + transient_s) & (t - h >= lo) & (t + h <= hi)
    idx = np.flatnonzero(win)
    if idx.size < 2:
        return none
    tw = t[idx]
    R_cam = _slerp(tf, fine["cam_quat_ned_wxyz"], tw)
    R_des = _slerp(tf, fine["desired_quat_ned_wxyz"], tw)
    theta = np.asarray(eis["eis_roll_rad"], dtype=float)[idx]
    pairs = np.diff(idx) == 1                             # consecutive frames both in the window
    image = {}
    for j, (zoom, hfov) in enumerate((("wide", hfov_wide_rad), ("tele", hfov_tele_rad))):
        f = focal_px(width_px, hfov)
        p = scene_point_px(R_cam, R_des, f)
        c = np.asarray(eis[f"eis_shift_{zoom}_px"], dtype=float)[idx]
        uv = crop_coordinates(p, c, theta)
        stab = np.linalg.norm(np.diff(uv, axis=0), axis=1)[pairs]
        mech = np.linalg.norm(np.diff(p, axis=0), axis=1)[pairs]
        s, m = _stats(stab, ("rms", "p95")), _stats(mech, ("rms", "p95"))
        if s is not None and m is not None:
            s.update(mechanical_rms=m["rms"], mechanical_p95=m["p95"])
        image[zoom] = s
    q_cam = R_cam.as_quat(scalar_first=True)
    q_des = R_des.as_quat(scalar_first=True)
    roll_left = np.degrees(wrap_pi(roll_error_rad(q_cam, q_des) - theta))
    ax0 = _slerp(tf, fine["cam_quat_ned_wxyz"], tw - h).apply(np.array([1.0, 0.0, 0.0]))
    ax1 = _slerp(tf, fine["cam_quat_ned_wxyz"], tw + h).apply(np.array([1.0, 0.0, 0.0]))
    blur = focal_px(width_px, hfov_tele_rad) * np.tan(np.minimum(angle_between_rad(ax0, ax1), 0.5 * math.pi - 1e-6))
    sat = np.asarray(eis["eis_saturated"], dtype=float)[idx]
    used = np.asarray(eis["eis_margin_used"], dtype=float)[idx]
    ready = np.asarray(eis.get("eis_ready", np.ones(t.size)), dtype=float)[idx] > 0.5
    margin = {}
    for j, zoom in enumerate(("wide", "tele")):
        u = used[:, j]
        u = u[np.isfinite(u)]
        margin[zoom] = {"p95": float(np.percentile(u, 95.0)) if u.size else None,
                        "saturated_frames": int(np.sum(sat[:, j] > 0.5)), "frames": int(idx.size),
                        "ready_frames": int(ready.sum())}
    return _clean({"image_motion_eis_px": image, "horizon_roll_eis_deg": _stats(roll_left, ("rms", "max")),
                   "eis_margin_used": margin, "blur_tele_px": _stats(blur, ("rms", "p95"))})

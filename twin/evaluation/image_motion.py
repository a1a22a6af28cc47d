"""Image-based check of the image-motion metric: frame-to-frame shifts measured on the rendered frames themselves.

Phase correlation (``skimage.registration.phase_cross_correlation``, sub-pixel by upsampled DFT) between
consecutive rendered tele frames gives the translation of the image content per frame. The optical-axis metric
(twin/evaluation/metrics.py ``image_motion_px``) predicts the same quantity from the true camera attitude alone:
``f_px tan(angle between consecutive optical axes)``, with f_px from the metric's own HFOV and 1920 px.

What each side sees, and so what the comparison may expect:

* Both measure the image-centre translation due to the camera's rotation. Phase correlation finds the dominant
  translation of the whole frame, which for a small rotation is the centre's displacement.
* A twist about the optical axis rotates the image about its centre: the metric scores it 0, and phase correlation
  (a translation estimator) also returns ~0 for it. The component split below is the *translation part*:
  ``(right, down) = -f (v_y, v_z) / v_x`` with ``v`` the next optical axis in the current camera frame (FRD).
* Camera translation (heave, sway) moves near content (parallax, ``baseline / distance``) but not the optical
  axis: the metric ignores it, the image shows it. On the sea at 70 m a 1 m/s sway is 0.5 mrad/frame, comparable
  to the rotation of a stabilized camera; on a shaker (pure rotation about a pivot near the camera) it vanishes.
* Frames are rendered at the twin's 5 ms truth instants (twin/sensors/camera.py), so the metric is evaluated here
  at the frames' own times, not at the uniform 30 fps grid of ``image_motion_px``.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation, Slerp
from skimage.color import rgb2gray
from skimage.filters import window
from skimage.registration import phase_cross_correlation

from twin.evaluation.metrics import CameraOptics, _unit_quats

# Sub-pixel resolution of the phase correlation: 1/10 render px (upsampled DFT, Guizar-Sicairos et al. 2008).
# Assumption: 0.6 px of the 1080p sensor for a 320 px render, well below the 1 px/frame that matters.
UPSAMPLE = 10


def frame_shifts_px(frames: Any, upsample: int = UPSAMPLE) -> tuple[np.ndarray, np.ndarray]:
    """Content motion between consecutive frames [render px], (F-1, 2) as (right, down), and skimage's error
    (with phase normalization it is not a usable quality figure; kept for callers that normalize differently).

    ``frames``: uint8 (F, H, W, 3). Each frame is converted to grey and multiplied by a Hann window (suppresses
    the border discontinuity a non-periodic image has in the DFT). The content of frame k+1 sits at
    (x, y) + shift relative to frame k.
    """
    f = np.asarray(frames)
    if f.ndim != 4 or f.shape[-1] != 3 or f.shape[0] < 2:
        raise ValueError(f"frame_shifts_px: frames must be uint8 (F >= 2, H, W, 3), got {f.dtype} {f.shape}")
    win = window("hann", f.shape[1:3])
    grey = [rgb2gray(x) * win for x in f]
    out, err = np.zeros((len(grey) - 1, 2)), np.zeros(len(grey) - 1)
    for k in range(len(grey) - 1):
        # skimage returns the shift that registers `moving` onto `reference`: the content moved by minus it.
        shift, error, _ = phase_cross_correlation(grey[k], grey[k + 1], upsample_factor=upsample,
                                                  normalization="phase")
        out[k] = (-shift[1], -shift[0])
        err[k] = error
    return out, err


def axis_shifts_px(t_frames_s: Any, t_s: Any, cam_quat_wxyz: Any, hfov_rad: float,
                   optics: CameraOptics = CameraOptics()) -> np.ndarray:
    """The optical-axis metric per frame pair at the frames' own times [sensor px], (F-1, 2) as (right, down).

    The camera attitude (FRD: x optical, y right, z down; e.g. ``fine["cam_quat_ned_wxyz"]``) is slerped at the
    frame times; ``v = R_k^T x_{k+1}`` is the next optical axis in the current camera frame and the image content
    moves by ``-f_px (v_y, v_z) / v_x`` (f_px = ``optics.focal_px(hfov_rad)``, the metric's focal length). Its norm
    is the metric's ``f_px tan(angle)``.
    """
    t, q = np.asarray(t_s, dtype=float), _unit_quats(cam_quat_wxyz)
    ok = np.isfinite(t) & np.all(np.isfinite(q), axis=1)
    t, q = t[ok], q[ok]
    keep = np.concatenate(([True], np.diff(t) > 0.0))
    t, q = t[keep], q[keep]
    tf = np.asarray(t_frames_s, dtype=float)
    if t.size < 2 or tf.size < 2 or tf[0] < t[0] - 1e-9 or tf[-1] > t[-1] + 1e-9:
        raise ValueError(f"axis_shifts_px: frame times {tf[:1]}..{tf[-1:]} s must lie inside the attitude samples "
                         f"{t[:1]}..{t[-1:]} s")
    rot = Slerp(t, Rotation.from_quat(q, scalar_first=True))(np.clip(tf, t[0], t[-1]))
    R = rot.as_matrix()
    v = np.einsum("nji,nj->ni", R[:-1], R[1:, :, 0])          # R_k^T x_{k+1}
    f_px = optics.focal_px(hfov_rad)
    vx = np.maximum(v[:, 0], 1e-9)
    return np.stack((-f_px * v[:, 1] / vx, -f_px * v[:, 2] / vx), axis=1)


def rms(x: Any) -> float:
    """RMS of the rows' norms of an (N, 2) shift series (px/frame)."""
    a = np.asarray(x, dtype=float)
    return math.sqrt(float(np.mean(np.sum(a * a, axis=1)))) if a.size else float("nan")


def compare(camera_frames: Any, fine: dict, lens: str = "tele", t_from_s: float = 0.0,
            optics: CameraOptics = CameraOptics()) -> dict:
    """Image-based vs optical-axis px/frame for one lens of a run's rendered frames (``RunResult.camera_frames``).

    Both are in 1080p sensor px (the render's px scaled by ``optics.width_px / W``); frame pairs whose first frame
    is before ``t_from_s`` are dropped. Returns JSON-ready numbers: RMS of each, their ratio, the RMS of the
    difference of the (right, down) components, and the arrays under ``series`` (not JSON).
    """
    t = np.asarray(camera_frames[0], dtype=float)
    frames = camera_frames.views[lens] if hasattr(camera_frames, "views") else np.asarray(camera_frames[1])
    scale = optics.width_px / frames.shape[2]
    hfov = optics.hfov_tele_rad if lens == "tele" else optics.hfov_wide_rad
    image, _ = frame_shifts_px(frames)
    image *= scale
    axis = axis_shifts_px(t, fine["t_s"], fine["cam_quat_ned_wxyz"], hfov, optics)
    sel = t[:-1] >= t_from_s
    image, axis = image[sel], axis[sel]
    r_img, r_ax = rms(image), rms(axis)
    return {"lens": lens, "frames": int(sel.sum()), "image_rms_px": r_img, "axis_rms_px": r_ax,
            "ratio": r_img / r_ax if r_ax > 0 else None, "difference_rms_px": rms(image - axis),
            "series": {"t_s": t[:-1][sel], "image_px": image, "axis_px": axis}}

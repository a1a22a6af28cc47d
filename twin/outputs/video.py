"""The watchable output: an H.264 MP4 of the tele and wide views, held still | stabilized | stabilized + EIS.

Layout (docs/video.md): a header line (scenario, controller, seed, sim time, EIS on/off) above a grid with one row
per lens (tele, wide) and one column per panel:

* **held still**: the hold controller's run with the same seed (``RunResult.hold_camera_frames``);
* **stabilized**: this run's frames (``RunResult.camera_frames``);
* **stabilized + EIS**: the stabilized frames cropped by the electronic image stabilization of ``RunResult.eis``
  (only when present; otherwise two panels and the header says "EIS: off").

Each panel is labelled with the image motion of that frame and its running RMS in px/frame of the 1080p sensor,
computed exactly as twin/evaluation/metrics.py does (``f_px tan`` of the optical axis' rotation between frames,
twin/evaluation/image_motion.py ``axis_shifts_px``); the RMS runs over the frames after the metrics' transient, so
its last value is the ``image_motion_px`` of metrics.json (frame times on the 5 ms truth grid aside).

EIS contract (per video frame, sensor px of the 1920 px wide 1080p image): ``eis_frame_t_s`` (N,),
``eis_shift_tele_px`` / ``eis_shift_wide_px`` (N, 2) = (right, down), ``eis_roll_rad`` (N,) positive
counter-clockwise in the image. The shift and roll say where the *content* has moved: the crop window follows it,
centred at image centre + shift and turned by +roll, so a correct EIS makes the window's content stand still. The
window is the frame less ``EIS_CROP_MARGIN`` of each dimension, scaled back to the panel size.

Encoder: PyAV (FFmpeg's libx264 in its wheels, no system ffmpeg), yuv420p, even dimensions, constant 30 fps.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

import av
import numpy as np
from PIL import Image, ImageDraw, ImageFont
from skimage.transform import warp

from twin.evaluation.image_motion import axis_shifts_px
from twin.evaluation.metrics import CameraOptics

VIDEO_FPS = CameraOptics().frame_rate_hz     # the metric's 30 fps (twin/evaluation/metrics.py)
PANEL_SIZE_PX = (480, 270)                   # per lens and panel: 16:9 like the 1080p sensor, 1/4 of its width
EIS_CROP_MARGIN = 0.10                       # fraction of each dimension the EIS window gives up (5 % a side)
_HEADER_PX, _GAP_PX = 30, 4
_LENSES = ("tele", "wide")


def eis_crop(frame: np.ndarray, shift_px: Any, roll_rad: float, margin: float = EIS_CROP_MARGIN) -> np.ndarray:
    """The EIS output of one frame: the window centred at centre + shift_px (right, down) [frame px], turned by
    roll_rad counter-clockwise in the image, (1 - margin) of the frame, resampled to the frame's size.

    An output pixel p (relative to the centre c, x right, y down) shows the input at
    c + shift + R(roll) (1 - margin) p with R(a) = [[cos a, sin a], [-sin a, cos a]] (counter-clockwise on screen
    with y down). Outside the frame: black.
    """
    if not (0.0 <= margin < 1.0):
        raise ValueError(f"eis_crop: margin = {margin!r} is not allowed; expected 0 <= margin < 1")
    sx, sy = (float(v) for v in np.asarray(shift_px, dtype=float).reshape(2))
    if not all(math.isfinite(v) for v in (sx, sy, roll_rad)):
        raise ValueError(f"eis_crop: shift {shift_px!r} px / roll {roll_rad!r} rad are not allowed; expected finite")
    h, w = frame.shape[:2]
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    c, s, k = math.cos(roll_rad), math.sin(roll_rad), 1.0 - margin
    A = np.array([[k * c, k * s], [-k * s, k * c]])
    # skimage's warp wants the map output (col, row) -> input (col, row) as a 3 x 3 matrix.
    M = np.eye(3)
    M[:2, :2] = A
    M[:2, 2] = np.array([cx + sx, cy + sy]) - A @ np.array([cx, cy])
    out = warp(frame, M, order=1, mode="constant", cval=0.0, preserve_range=True)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def _per_frame_px(t_frames: np.ndarray, fine: Mapping[str, Any], hfov_rad: float) -> np.ndarray:
    """(F, 2) content motion since the previous frame [sensor px] (first row 0) from the true attitude."""
    out = np.zeros((t_frames.size, 2))
    if t_frames.size > 1:
        out[1:] = axis_shifts_px(t_frames, fine["t_s"], fine["cam_quat_ned_wxyz"], hfov_rad)
    return out


def _running_rms(px: np.ndarray, t: np.ndarray, t_from_s: float) -> np.ndarray:
    """RMS of |px| over frames 1..k with t >= t_from_s (NaN while there are none)."""
    sq = np.where(t >= t_from_s, np.sum(px * px, axis=1), 0.0)
    sq[0] = 0.0
    n = np.cumsum((t >= t_from_s) & (np.arange(t.size) > 0))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, np.sqrt(np.cumsum(sq) / np.maximum(n, 1)), np.nan)


def _eis_at(eis: Mapping[str, Any], t_frames: np.ndarray, lens: str) -> tuple[np.ndarray, np.ndarray]:
    """EIS shift (F, 2) [sensor px] and roll (F,) at the frame times (linear interpolation in eis_frame_t_s)."""
    te = np.asarray(eis["eis_frame_t_s"], dtype=float)
    sh = np.asarray(eis[f"eis_shift_{lens}_px"], dtype=float).reshape(-1, 2)
    roll = np.asarray(eis.get("eis_roll_rad", np.zeros(te.size)), dtype=float).reshape(-1)
    if not (te.size == sh.shape[0] == roll.size and te.size > 0) or not (np.all(np.isfinite(te)) and np.all(np.isfinite(sh))
                                                                          and np.all(np.isfinite(roll))):
        raise ValueError(f"RunResult.eis: eis_frame_t_s {te.shape}, eis_shift_{lens}_px {sh.shape}, eis_roll_rad "
                         f"{roll.shape} must be finite and of one length N > 0")
    return (np.stack([np.interp(t_frames, te, sh[:, i]) for i in range(2)], axis=1), np.interp(t_frames, te, roll))


def _font(size: int):
    try:
        return ImageFont.load_default(size=size)     # Pillow >= 10.1 with FreeType (its wheels have it)
    except TypeError:
        return ImageFont.load_default()


class Composer:
    """Builds the video frames of one run (see module doc); ``frame(k)`` -> uint8 (H, W, 3)."""

    def __init__(self, result: Any, optics: CameraOptics = CameraOptics()):
        stab, hold = result.camera_frames, result.hold_camera_frames
        if stab is None or hold is None:
            raise ValueError("write_video: the run has no rendered frames; run it with twin.run.run(..., video=True)")
        n = min(len(stab[0]), len(hold[0]))
        if n < 1:
            raise ValueError("write_video: the run rendered no frames")
        self.t = np.asarray(stab[0], dtype=float)[:n]
        views = lambda cf: getattr(cf, "views", {"tele": np.asarray(cf[1])})
        self.lenses = [x for x in _LENSES if x in views(stab) and x in views(hold)]
        self.stab = {x: views(stab)[x][:n] for x in self.lenses}
        self.hold = {x: views(hold)[x][:n] for x in self.lenses}
        self.eis = getattr(result, "eis", None) or None
        self.h, self.w = self.stab[self.lenses[0]].shape[1:3]
        self.scale = optics.width_px / self.w         # sensor px per render px
        hfov = {"tele": optics.hfov_tele_rad, "wide": optics.hfov_wide_rad}
        t_from = float(self.t[0]) + float((result.metrics or {}).get("transient_s") or 0.0)
        self.panels = ["held still (hold)", f"stabilized ({result.controller})"] + (["stabilized + EIS"] if self.eis else [])
        self.px, self.rms, self.eis_shift, self.eis_roll = {}, {}, {}, {}
        for lens in self.lenses:
            held = _per_frame_px(np.asarray(hold[0], dtype=float)[:n], result.hold_fine, hfov[lens])
            st = _per_frame_px(self.t, result.fine, hfov[lens])
            series = [held, st]
            if self.eis:
                sh, roll = _eis_at(self.eis, self.t, lens)
                self.eis_shift[lens], self.eis_roll[lens] = sh, roll
                resid = st.copy()
                resid[1:] -= np.diff(sh, axis=0)       # what the crop still moves: content motion - window motion
                series.append(resid)
            self.px[lens] = [np.hypot(*p.T) for p in series]
            self.rms[lens] = [_running_rms(p, self.t, t_from) for p in series]
        self.header = " | ".join(str(v) for v in (result.meta.get("scenario"), result.controller,
                                                  f"seed {result.meta.get('seed')}") if v is not None)
        self.W = _even(len(self.panels) * self.w + (len(self.panels) - 1) * _GAP_PX)
        self.H = _even(_HEADER_PX + len(self.lenses) * self.h + (len(self.lenses) - 1) * _GAP_PX)
        self.font, self.small = _font(18), _font(13)

    def __len__(self) -> int:
        return self.t.size

    def frame(self, k: int) -> np.ndarray:
        canvas = np.full((self.H, self.W, 3), 16, np.uint8)
        for r, lens in enumerate(self.lenses):
            y0 = _HEADER_PX + r * (self.h + _GAP_PX)
            imgs = [self.hold[lens][k], self.stab[lens][k]]
            if self.eis:
                imgs.append(eis_crop(self.stab[lens][k], self.eis_shift[lens][k] / self.scale, self.eis_roll[lens][k]))
            for c, img in enumerate(imgs):
                x0 = c * (self.w + _GAP_PX)
                canvas[y0:y0 + self.h, x0:x0 + self.w] = img
                _crosshair(canvas, x0 + self.w // 2, y0 + self.h // 2)
        im = Image.fromarray(canvas)
        d = ImageDraw.Draw(im)
        eis = "EIS: on" if self.eis else "EIS: off"
        d.text((8, 5), f"{self.header} | t = {self.t[k]:7.2f} s | {eis} | image motion in px/frame of 1920 px at "
                       f"{VIDEO_FPS:g} fps", fill=(235, 235, 235), font=self.font)
        for r, lens in enumerate(self.lenses):
            y0 = _HEADER_PX + r * (self.h + _GAP_PX)
            for c, name in enumerate(self.panels):
                x0 = c * (self.w + _GAP_PX)
                rms = self.rms[lens][c][k]
                txt = (f"{lens.upper()}  {name}\n{self.px[lens][c][k]:6.1f} px/frame   RMS "
                       + ("-" if not math.isfinite(rms) else f"{rms:.1f}"))
                box = d.multiline_textbbox((x0 + 6, y0 + 4), txt, font=self.small)
                d.rectangle((box[0] - 3, box[1] - 2, box[2] + 3, box[3] + 2), fill=(0, 0, 0))
                d.multiline_text((x0 + 6, y0 + 4), txt, fill=(255, 230, 120), font=self.small)
        return np.asarray(im)


def _even(n: int) -> int:
    return n + (n % 2)


def _crosshair(canvas: np.ndarray, x: int, y: int, r: int = 8) -> None:
    """A thin crosshair at the image centre (the optical axis), drawn in yellow, gap in the middle."""
    col = np.array([255, 220, 0], np.uint8)
    canvas[y, x - r:x - 2] = canvas[y, x + 3:x + r + 1] = col
    canvas[y - r:y - 2, x] = canvas[y + 3:y + r + 1, x] = col


def write_video(path: str | Path, result: Any, crf: int = 23) -> Path:
    """Compose and encode the run's video (H.264 yuv420p, 30 fps) to path; returns the path."""
    comp = Composer(result)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with av.open(str(out), mode="w") as container:
        stream = container.add_stream("libx264", rate=int(round(VIDEO_FPS)))
        stream.width, stream.height, stream.pix_fmt = comp.W, comp.H, "yuv420p"
        stream.options = {"crf": str(crf), "preset": "veryfast"}
        for k in range(len(comp)):
            frame = av.VideoFrame.from_ndarray(comp.frame(k), format="rgb24")
            for packet in stream.encode(frame):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return out

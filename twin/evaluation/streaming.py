"""The metrics of :func:`twin.evaluation.metrics.compute_metrics` (and ``desired_out_of_reach``) over a run fed in
segments, with memory that does not grow with the run's duration (issue 12 sec. 4, docs/speed.md "Long runs").

``StreamingMetrics.add(ticks, fine)`` takes one segment of the recorder's tables (consecutive rows, in order);
``result()`` returns what ``compute_metrics`` returns on the whole tables. How each figure merges:

* RMS: sums of squares and counts; maxima; counts; the last finite lost-step count; the first time out of reach.
  Exact but for the order of the floating-point additions (numpy's pairwise sum over the whole array against a sum
  of per-segment sums): relative differences of ~1e-16 per segment.
* Image motion: the 30 fps frames are slerped per segment on the fine samples with the previous segment's last
  sample carried over as the first key frame, and the pair across the boundary uses the previous segment's last
  frame, so every frame and every pair is the same arithmetic as on the whole run (scipy's Slerp interpolates each
  interval from its two key frames only). A frame exactly at a segment's last sample belongs to that segment.
* Percentiles (p95 of the LOS error, of the jitter, of the image motion; the median sample period of the reach
  duration) are not mergeable. The values they rank are spooled to a binary file on disk (``spool_dir``; 8 bytes
  per value: ~4.8 kB per simulated second for the 200 Hz truth, 17 MB per hour) and ranked exactly at the end by
  selection with bounded memory (:func:`spooled_stats`: a histogram pass narrows the two order statistics' range
  until at most ``SELECT_LIMIT`` candidates are left, which are sorted). The result is numpy's linear percentile of
  the same values: identical, but for the jitter, whose values |e - mean(e)| use the window's mean (summed in a
  different order: ~1e-16 relative).
* Jitter (the image-plane error minus its mean over the window): the mean is known only at the end, so the error
  e (2 columns) is spooled and the RMS and p95 of |e - mean| are computed from the spool at the end.
* A joint experiment (step or sine response on one axis) keeps that axis' time, reference, encoder and lost-step
  columns (32 bytes per 20 Hz tick: 2.3 MB per hour) and evaluates them whole with the same functions.
"""
from __future__ import annotations

import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from twin.evaluation.metrics import (CameraOptics, DEFAULT_TRANSIENT_S, _axis_metrics, _clean, _col, _unit_quats,
                                     angle_between_rad, los_error_rad, pointing_error_image_plane_rad,
                                     roll_error_rad, wrap_pi)

#: at most this many candidate values are held in memory to rank a percentile exactly (8 MB)
SELECT_LIMIT = 1 << 20
#: bins per histogram pass of the selection
SELECT_BINS = 1 << 16
#: rows read from a spool file at a time
READ_ROWS = 1 << 18


class Spool:
    """An append-only binary file of float64 rows of ``width`` columns (np.ndarray.tofile), read back in chunks."""

    def __init__(self, path: Path, width: int = 1):
        self.path, self.width, self.rows = Path(path), int(width), 0
        self._f = open(self.path, "wb")

    def append(self, a: np.ndarray) -> None:
        a = np.ascontiguousarray(a, dtype=np.float64).reshape(-1, self.width)
        a.tofile(self._f)
        self.rows += a.shape[0]

    def chunks(self):
        self._f.flush()
        with open(self.path, "rb") as f:
            while True:
                a = np.fromfile(f, dtype=np.float64, count=READ_ROWS * self.width)
                if a.size == 0:
                    return
                yield a.reshape(-1, self.width) if self.width > 1 else a

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()


def _abs_finite(v: np.ndarray) -> np.ndarray:
    a = np.abs(np.asarray(v, dtype=float))
    return a[np.isfinite(a)]


def _virtual_index(n: int, q: float) -> tuple[int, int, float]:
    """numpy's "linear" percentile (Hyndman & Fan type 7) as numpy 2 computes it, virtual index (n - 1) q: the two
    order statistics (0-based, clipped) and the interpolation weight."""
    v = (n - 1) * q
    prev = math.floor(v)
    lo, hi = min(max(prev, 0), n - 1), min(max(prev + 1, 0), n - 1)
    return lo, hi, v - prev


def _lerp(a: float, b: float, t: float) -> float:
    """numpy's _lerp (the same two formulas, so the same bits)."""
    d = b - a
    return float(b - d * (1 - t)) if t >= 0.5 else float(a + d * t)


def _select(values: Callable[[], Any], n: int, ranks: tuple[int, ...], vmin: float, vmax: float) -> dict[int, float]:
    """The order statistics ``ranks`` (0-based) of the n values that ``values()`` yields (a fresh iterator of
    arrays each call), with bounded memory: histogram passes narrow [a, b) until few candidates are left."""
    a, b = float(vmin), float(np.nextafter(vmax, np.inf))
    below, count = 0, n                      # values < a; values in [a, b)
    while count > SELECT_LIMIT:
        edges = np.linspace(a, b, SELECT_BINS + 1)
        edges[-1] = b
        hist = np.zeros(SELECT_BINS + 1, dtype=np.int64)
        for v in values():
            v = v[(v >= a) & (v < b)]
            hist += np.bincount(np.searchsorted(edges, v, side="right") - 1, minlength=SELECT_BINS + 1)
        cum = below + np.cumsum(hist)
        k_lo = int(np.searchsorted(cum, min(ranks), side="right"))
        k_hi = int(np.searchsorted(cum, max(ranks), side="right"))
        new_a, new_b = float(edges[k_lo]), float(edges[min(k_hi + 1, SELECT_BINS)])
        new_below = below + int(hist[:k_lo].sum())
        new_count = int(hist[k_lo:k_hi + 1].sum())
        if new_count >= count:               # cannot narrow (all candidates equal): they are the answer
            break
        a, b, below, count = new_a, new_b, new_below, new_count
    cand = np.sort(np.concatenate([v[(v >= a) & (v < b)] for v in values()] or [np.zeros(0)]))
    return {r: float(cand[r - below]) for r in ranks}


def spooled_stats(values: Callable[[], Any], keys: tuple[str, ...] = ("rms", "p95", "max")) -> dict | None:
    """``metrics._stats`` (RMS / p95 / max of |x| over the finite samples) of the values that ``values()`` yields
    chunk by chunk (called again for each pass); None if there are none."""
    n, ss, vmax, vmin = 0, 0.0, -math.inf, math.inf
    for v in values():
        a = _abs_finite(v)
        if a.size:
            n += a.size
            ss += float(np.sum(a * a))
            vmax, vmin = max(vmax, float(a.max())), min(vmin, float(a.min()))
    if n == 0:
        return None
    out = {"rms": math.sqrt(ss / n), "max": vmax}
    if "p95" in keys:
        lo, hi, g = _virtual_index(n, 0.95)
        got = _select(lambda: (_abs_finite(v) for v in values()), n, (lo, hi), vmin, vmax)
        out["p95"] = _lerp(got[lo], got[hi], g)
    return {k: out[k] for k in keys}


class _Stats:
    """Running RMS / max of |x| over finite samples (``metrics._stats`` without the percentile)."""

    def __init__(self) -> None:
        self.n, self.ss, self.max = 0, 0.0, -math.inf

    def add(self, x: np.ndarray) -> None:
        a = _abs_finite(x)
        if a.size:
            self.n += a.size
            self.ss += float(np.sum(a * a))
            self.max = max(self.max, float(a.max()))

    def result(self, keys: tuple[str, ...]) -> dict | None:
        if self.n == 0:
            return None
        out = {"rms": math.sqrt(self.ss / self.n), "max": self.max}
        return {k: out[k] for k in keys}


class StreamingMetrics:
    """``compute_metrics(ticks, fine, meta, transient_s, optics)`` (and, with ``tilt_range_rad``,
    ``desired_out_of_reach(fine, *tilt_range_rad)``) over segments: :meth:`add` each, then :meth:`result`. The
    spool files live in a fresh folder under ``spool_dir`` (default: the system's temporary folder), removed by
    :meth:`close` (``result`` closes)."""

    def __init__(self, meta: Mapping[str, Any] | None = None, *, transient_s: float = DEFAULT_TRANSIENT_S,
                 optics: CameraOptics = CameraOptics(), tilt_range_rad: tuple[float, float] | None = None,
                 spool_dir: str | Path | None = None):
        if not (math.isfinite(transient_s) and transient_s >= 0.0):
            raise ValueError(f"StreamingMetrics: transient_s = {transient_s!r} is not allowed; expected a value >= 0")
        self.transient_s, self.optics, self.tilt_range = float(transient_s), optics, tilt_range_rad
        self.experiment = (meta or {}).get("experiment") or None
        self.dir = Path(tempfile.mkdtemp(prefix=".ptz-twin-metrics-", dir=spool_dir))
        self.los = Spool(self.dir / "los_deg.f64")
        self.err = Spool(self.dir / "error_hv_rad.f64", 2)
        self.ang = Spool(self.dir / "image_angle_rad.f64")
        self.dt = Spool(self.dir / "reach_dt_s.f64")
        self.roll = _Stats()
        self.err_sum, self.err_n = np.zeros(2), 0
        self.track = {ax: _Stats() for ax in ("pan", "tilt")}
        self.lost: dict[str, float | None] = {"pan": None, "tilt": None}
        self.est = [_Stats() for _ in range(3)]
        self.t0_fine: float | None = None
        self.t0_tick: float | None = None
        self.t_last_fine: float | None = None
        # image motion: the last (filtered) fine sample and the last frame's axis of the previous segment
        self._im_t0: float | None = None
        self._im_prev: tuple[float, np.ndarray] | None = None
        self._im_axis: np.ndarray | None = None
        self._im_next = 0                            # the next frame index
        # reach
        self._reach_n, self._reach_first, self._reach_max = 0, None, 0.0
        self._reach_tlast: float | None = None
        self._reach_beyond_any = False
        self._exp_cols: dict[str, list[np.ndarray]] | None = None
        if self.experiment and self.experiment.get("axis") in ("pan", "tilt"):
            self._exp_cols = {}

    # ---------------------------------------------------------------------------------------------- feeding
    def add(self, ticks: Mapping[str, Any], fine: Mapping[str, Any], last: bool = False) -> None:
        """One segment (the rows after the previous one's); ``last`` for the run's final segment."""
        self._add_fine(fine, last)
        self._add_ticks(ticks)

    def _add_fine(self, fine: Mapping[str, Any], last: bool) -> None:
        tf = np.asarray(fine["t_s"], dtype=float)
        if tf.size == 0:
            return
        if self.t0_fine is None:
            self.t0_fine = float(tf[0])
        self.t_last_fine = float(tf[-1])
        q_cam, q_des = _unit_quats(fine["cam_quat_ned_wxyz"]), _unit_quats(fine["desired_quat_ned_wxyz"])
        wf = tf >= self.t0_fine + self.transient_s
        if wf.any():
            qc, qd = q_cam[wf], q_des[wf]
            self.los.append(np.degrees(los_error_rad(qc, qd)))
            self.roll.add(np.degrees(roll_error_rad(qc, qd)))
            e = pointing_error_image_plane_rad(qc, qd)
            e = e[np.all(np.isfinite(e), axis=1)]
            self.err.append(e)
            self.err_sum += e.sum(axis=0)
            self.err_n += e.shape[0]
        self._add_image(tf, q_cam, last)
        if self.tilt_range is not None:
            self._add_reach(fine, tf)

    def _add_image(self, tf: np.ndarray, q_cam: np.ndarray, last: bool) -> None:
        """``metrics.image_motion_px``'s frames and angles for this segment (module doc)."""
        q = _unit_quats(q_cam)
        ok = np.isfinite(tf) & np.all(np.isfinite(q), axis=1)
        t, q = tf[ok], q[ok]
        if self._im_prev is not None:
            t = np.concatenate(([self._im_prev[0]], t))
            q = np.concatenate((self._im_prev[1][None], q))
        if t.size:
            keep = np.concatenate(([True], np.diff(t) > 0.0))
            t, q = t[keep], q[keep]
        if t.size == 0:
            return
        if self._im_t0 is None:
            self._im_t0 = max(float(t[0]), self.t0_fine + self.transient_s)
        self._im_prev = (float(t[-1]), q[-1].copy())
        fps, t0 = self.optics.frame_rate_hz, self._im_t0
        if t.size < 2 or t[-1] <= t0:
            return
        if last:                                         # the whole-run rule at the run's end
            k_end = int(math.floor((t[-1] - t0) * fps + 1e-9)) + 1
        else:                                            # frames at or before this segment's last sample
            k_end = int(math.floor((t[-1] - t0) * fps)) + 2
            while k_end > self._im_next and t0 + (k_end - 1) / fps > t[-1]:
                k_end -= 1
        k = np.arange(self._im_next, k_end)
        if k.size == 0:
            return
        t_frames = np.minimum(t0 + k / fps, t[-1])
        self._im_next = k_end
        axes = Slerp(t, Rotation.from_quat(q, scalar_first=True))(t_frames).apply(np.array([1.0, 0.0, 0.0]))
        if self._im_axis is not None:
            axes = np.concatenate((self._im_axis[None], axes))
        self._im_axis = axes[-1].copy()
        if axes.shape[0] >= 2:
            self.ang.append(np.minimum(angle_between_rad(axes[:-1], axes[1:]), 0.5 * math.pi - 1e-6))

    def _add_reach(self, fine: Mapping[str, Any], tf: np.ndarray) -> None:
        from twin.plant import frames
        q_c = _unit_quats(fine["chassis_quat_world_wxyz"])
        ok = np.isfinite(tf) & np.all(np.isfinite(q_c), axis=1)
        R_world = Rotation.from_quat(q_c[ok], scalar_first=True).as_matrix() if ok.any() else np.zeros((0, 3, 3))
        R_nc = frames.R_ned_from_frd(R_world)
        u_ned = _optical_axis(np.asarray(fine["desired_quat_ned_wxyz"], dtype=float)[ok])
        u_c = np.einsum("nji,nj->ni", R_nc, u_ned)
        elev = np.arctan2(-u_c[:, 2], np.hypot(u_c[:, 0], u_c[:, 1]))
        lo, hi = self.tilt_range
        beyond = np.maximum(np.maximum(elev - hi, lo - elev), 0.0)
        out = beyond > 1e-9
        t_ok = tf[ok]
        if t_ok.size:
            self.dt.append(np.diff(t_ok if self._reach_tlast is None else np.concatenate(([self._reach_tlast], t_ok))))
            self._reach_tlast = float(t_ok[-1])
        self._reach_n += int(np.count_nonzero(out))
        if out.any() and self._reach_first is None:
            self._reach_first = float(t_ok[out][0])
        if beyond.size:
            self._reach_beyond_any = True
            self._reach_max = max(self._reach_max, float(beyond.max()))

    def _add_ticks(self, ticks: Mapping[str, Any]) -> None:
        t = np.asarray(ticks["t_s"], dtype=float)
        if t.size == 0:
            return
        if self.t0_tick is None:
            self.t0_tick = float(t[0])
        n = t.size
        wt = t >= self.t0_tick + self.transient_s
        est, truth = _col(ticks, "est_euler_rad", n, 3)[wt], _col(ticks, "cam_euler_rad", n, 3)[wt]
        for i in range(3):
            self.est[i].add(np.degrees(wrap_pi(est[:, i] - truth[:, i])))
        for ax in ("pan", "tilt"):
            ref, enc = _col(ticks, f"{ax}_ref_rad", n), _col(ticks, f"{ax}_encoder_rad", n)
            self.track[ax].add(np.degrees(wrap_pi(ref[wt] - enc[wt])))
            lost = _col(ticks, f"{ax}_lost_steps", n)
            lost = lost[np.isfinite(lost)]
            if lost.size:
                self.lost[ax] = float(lost[-1])
        if self._exp_cols is not None:
            ax = self.experiment["axis"]
            for k in ("t_s", f"{ax}_ref_rad", f"{ax}_encoder_rad", f"{ax}_lost_steps"):
                self._exp_cols.setdefault(k, []).append(_col(ticks, k, n).copy())

    # ---------------------------------------------------------------------------------------------- results
    def result(self) -> dict:
        """What ``compute_metrics`` returns (JSON-ready); closes the spool."""
        try:
            return self._result()
        finally:
            self.close()

    def _result(self) -> dict:
        for s in (self.los, self.err, self.ang, self.dt):
            s._f.flush()
        los = spooled_stats(self.los.chunks)
        jitter = None
        if self.err_n:
            mean = self.err_sum / self.err_n
            jitter = spooled_stats(lambda: (np.degrees(np.hypot(*(e - mean).T)) for e in self.err.chunks()),
                                   ("rms", "p95"))
            if jitter is not None:
                jitter["mean_offset_deg"] = {"horizontal": float(np.degrees(mean[0])),
                                             "vertical": float(np.degrees(mean[1]))}
        image = {"fps": float(self.optics.frame_rate_hz), "width_px": int(self.optics.width_px)}
        for name, hfov in (("wide", self.optics.hfov_wide_rad), ("tele", self.optics.hfov_tele_rad)):
            f = self.optics.focal_px(hfov)
            image[name] = spooled_stats(lambda: (f * np.tan(a) for a in self.ang.chunks()), ("rms", "p95"))
        est_err = {name: (s.result(("rms",)) or {}).get("rms") for name, s in zip(("roll", "pitch", "yaw"), self.est)}
        axes = {}
        for ax in ("pan", "tilt"):
            axes[ax] = {"tracking_error_deg": self.track[ax].result(("rms", "max")), "lost_steps": self.lost[ax]}
        if self._exp_cols is not None:
            ax = self.experiment["axis"]
            cols = {k: np.concatenate(v) for k, v in self._exp_cols.items()}
            t = cols["t_s"]
            wt = t >= ((float(t[0]) if t.size else 0.0) + self.transient_s)
            axes[ax] = _axis_metrics(cols, ax, wt, self.experiment, self.transient_s)
        out = {
            "transient_s": self.transient_s,
            "los_error_deg": los,
            "roll_error_deg": self.roll.result(("rms", "max")),
            "los_jitter_deg": jitter,
            "image_motion_px": image,
            "pan": axes["pan"],
            "tilt": axes["tilt"],
            "estimation_error_deg": est_err if any(v is not None for v in est_err.values()) else None,
        }
        if self.tilt_range is not None:
            self.reach = self._reach_result()
        return _clean(out)

    def _reach_result(self) -> dict:
        n = self.dt.rows
        dt = 0.0
        if n >= 1:
            lo, hi = (n - 1) // 2, n // 2              # np.median: the middle value, or the mean of the two
            vmin = min(float(c.min()) for c in self.dt.chunks())
            vmax = max(float(c.max()) for c in self.dt.chunks())
            got = _select(self.dt.chunks, n, (lo, hi), vmin, vmax)
            dt = float(np.mean([got[lo], got[hi]])) if lo != hi else got[lo]
        return {"samples": self._reach_n, "duration_s": float(self._reach_n * dt), "first_s": self._reach_first,
                "max_beyond_deg": float(np.degrees(self._reach_max)) if self._reach_beyond_any else 0.0}

    def close(self) -> None:
        for s in (self.los, self.err, self.ang, self.dt):
            s.close()
        shutil.rmtree(self.dir, ignore_errors=True)

    def __del__(self) -> None:          # a run that failed half-way leaves no spool behind
        try:
            self.close()
        except Exception:
            pass


def _optical_axis(q_wxyz: np.ndarray) -> np.ndarray:
    from twin.evaluation.metrics import optical_axis_from_quat
    return optical_axis_from_quat(q_wxyz)

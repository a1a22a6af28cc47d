"""Ground truth and loop signals, preallocated from what the parts and the controller declare.

``ticks``: one row per controller tick (20 Hz); ``fine``: truth at 200 Hz; ``imu``: the MPU-6050 output at 500 Hz;
``diagnostics``: the controller's declared signals (one column each). Column names carry frame and unit
(``optical_axis_ned``, ``pan_cmd_rad_s``). The recorder subscribes: each part of the loop (twin/loop/parts.py)
declares ``TICK_SIGNALS`` and writes its row in ``publish``; the recorder writes only what the loop itself owns
(time, the controller's inputs and command) and converts MuJoCo's world frame to NED at the end.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.spatial.transform import Rotation

from twin.plant import frames

_NAN = float("nan")
#: controller signals with a column of their own in ``ticks`` (the rest stay in ``diagnostics``).
_CONTROLLER_TICK_SIGNALS = {"pan_ref_rad": "pan_ref_rad", "tilt_ref_rad": "tilt_ref_rad",
                            "roll_residual_rad": "roll_residual_rad"}
_EST = ("est_roll_rad", "est_pitch_rad", "est_yaw_rad")
#: derived in finish() from the parts' raw world-frame poses.
_DERIVED = {"base_pos_ned_m": 3, "base_euler_rad": 3, "cam_quat_ned_wxyz": 4, "desired_quat_ned_wxyz": 4,
            "optical_axis_ned": 3, "optical_axis_desired_ned": 3, "cam_euler_rad": 3}


def _R_from_quat(q_wxyz: np.ndarray) -> np.ndarray:
    return Rotation.from_quat(frames.quat_xyzw_from_wxyz(q_wxyz)).as_matrix()


@dataclass
class Segment:
    """One segment of a streamed run (:class:`Streaming`): the tables of its ticks, as ``Recorder.finish`` would
    give them for those rows alone (``ticks``, ``fine``, ``imu`` read during them, ``diagnostics``)."""

    index: int
    first_tick: int                  # the run's tick index of row 0 (0 = the run's first tick)
    ticks: dict[str, np.ndarray]
    fine: dict[str, np.ndarray]
    imu: dict[str, np.ndarray]
    diagnostics: dict[str, np.ndarray]
    last: bool


#: runs longer than this [s of simulated time] are streamed in segments of STREAM_SEGMENT_S (twin/run.py
#: stream_segment_s, docs/speed.md "Long runs"); shorter ones keep their whole tables at full rate
STREAM_ABOVE_S = 600.0
STREAM_SEGMENT_S = 60.0
#: the decimated tables a streamed run keeps (RunResult.ticks/.fine/.imu, the plots) have at most this many rows
MAX_TICK_ROWS = 20_000
MAX_FINE_ROWS = 50_000
MAX_IMU_ROWS = 50_000


@dataclass
class Streaming:
    """A run processed in segments of ``segment_ticks`` controller ticks (docs/speed.md, "Long runs"): at the end of
    each, the recorder hands the :class:`Segment` to ``sink`` (which may rewrite its columns in place), keeps every
    k-th row of it (k chosen so that the whole run keeps at most ``max_rows`` = (ticks, fine, imu) rows) and drops
    the rest, so its memory does not grow with the run's duration."""

    segment_ticks: int
    sink: Callable[[Segment], None]
    max_rows: tuple[int, int, int] = (MAX_TICK_ROWS, MAX_FINE_ROWS, MAX_IMU_ROWS)
    #: the MPU-6050's output samples per controller tick (500 Hz at 20 Hz), for the imu table's stride
    imu_per_tick: float = 25.0

    def __post_init__(self) -> None:
        if not (isinstance(self.segment_ticks, (int, np.integer)) and self.segment_ticks >= 1):
            raise ValueError(f"Streaming.segment_ticks = {self.segment_ticks!r} is not allowed; expected an integer "
                             ">= 1")
        if len(self.max_rows) != 3 or any(not (isinstance(m, (int, np.integer)) and m >= 1) for m in self.max_rows):
            raise ValueError(f"Streaming.max_rows = {self.max_rows!r} is not allowed; expected 3 integers >= 1")


class Recorder:
    """The run's tables. ``first_tick``: the twin's tick index at the run's start (a second :meth:`Twin.run`
    continues from the current state: rows start at 0, ``t_s`` is the true time). ``streaming``: a
    :class:`Streaming` (the run in segments; the tables left after :meth:`finish` are decimated, ``decimation``
    says by how much), or None: everything kept at full rate."""

    def __init__(self, n_ticks: int, fine_per_tick: int, parts, signals: tuple[str, ...] | None = None,
                 desired_fn=None, first_tick: int = 0, streaming: Streaming | None = None):
        self.n = n_ticks
        self.first_tick = int(first_tick)
        self.streaming = streaming
        self.desired_fn = desired_fn or (lambda t: (0.0, 0.0, 0.0))
        spec = {"t_s": 0, "pan_cmd_rad_s": 0, "tilt_cmd_rad_s": 0, "pan_ref_rad": 0, "tilt_ref_rad": 0,
                "roll_residual_rad": 0, "est_euler_rad": 3}
        for part in parts:
            for k, w in part.TICK_SIGNALS.items():
                if k in spec:
                    raise ValueError(f"tick signal {k!r} published twice ({type(part).__name__})")
                spec[k] = w
        self._spec = spec
        self._fine_per_tick = fine_per_tick
        self._rows = n_ticks if streaming is None else max(1, min(streaming.segment_ticks, n_ticks))
        self._seg_start = 0              # the run's tick index (0-based) of the current segment's first row
        self._seg_index = 0
        self.diagnostics: dict[str, np.ndarray] = {}
        self._diag_keys: list[str] = list(signals) if signals is not None else []
        self._alloc()
        self.fine: dict[str, np.ndarray] = {}
        self.imu: dict[str, np.ndarray] = {}
        self.camera_frames: tuple[np.ndarray, np.ndarray] | None = None
        self.placement: dict | None = None
        self.eis: dict[str, np.ndarray] | None = None    # per video frame, twin/loop/eis_part.py
        #: a streamed run: the stride of the tables kept, {"ticks": k, "fine": k, "imu": k}; None: full rate
        self.decimation: dict[str, int] | None = None
        if streaming is not None:
            mt, mf, mi = streaming.max_rows
            n_fine = n_ticks * fine_per_tick
            n_imu = int(math.ceil(n_ticks * streaming.imu_per_tick))
            self.decimation = {"ticks": max(1, -(-n_ticks // mt)), "fine": max(1, -(-n_fine // mf)),
                               "imu": max(1, -(-n_imu // mi))}
            self._kept: dict[str, list] = {"ticks": [], "fine": [], "imu": [], "diagnostics": []}
            self._imu_seen = 0

    def _alloc(self) -> None:
        rows, spec = self._rows, self._spec
        self.ticks = {k: np.full(rows, _NAN) if w == 0 else np.full((rows, w), _NAN) for k, w in spec.items()}
        nf = rows * self._fine_per_tick
        self._fine_t = np.full(nf, _NAN)
        self._fine_pos = np.full((nf, len(_fine_bodies()), 3), _NAN)
        self._fine_quat = np.full((nf, len(_fine_bodies()), 4), _NAN)
        self.diagnostics = {k: np.full(rows, _NAN) for k in self._diag_keys}

    def tick(self, i: int, t_s: float, inputs, cmd, parts) -> None:
        """Record tick i (the twin's tick index; state at t_s, before the tick's physics steps). Frame conversions
        happen in finish()."""
        i = i - self.first_tick - self._seg_start
        T = self.ticks
        T["t_s"][i] = t_s
        T["pan_cmd_rad_s"][i] = cmd.pan_rate_rad_s
        T["tilt_cmd_rad_s"][i] = cmd.tilt_rate_rad_s
        for part in parts:
            part.publish(T, i)
        dg = cmd.diagnostics or {}
        for k, col in _CONTROLLER_TICK_SIGNALS.items():
            T[col][i] = dg.get(k, _NAN)
        T["est_euler_rad"][i] = tuple(dg.get(k, _NAN) for k in _EST)
        for k, v in dg.items():
            arr = self.diagnostics.get(k)
            if arr is None:
                arr = self.diagnostics[k] = np.full(self._rows, _NAN)
                self._diag_keys.append(k)
            arr[i] = float(v)

    def tick_rows(self, i: int, columns: dict[str, np.ndarray]) -> None:
        """Rows i .. i + n - 1 at once (the twin running several ticks of an open-loop controller per call,
        Twin._run_open_loop): ``columns`` holds every tick column but the controller's (it published nothing; those
        stay NaN), each with n rows, as :meth:`tick` would have written them one by one."""
        missing = self._spec.keys() - columns.keys() - set(_CONTROLLER_TICK_SIGNALS.values()) - {"est_euler_rad"}
        extra = columns.keys() - self._spec.keys()
        if missing or extra:
            raise ValueError(f"Recorder.tick_rows: columns missing {sorted(missing)}, unknown {sorted(extra)}")
        a = i - self.first_tick - self._seg_start
        for k, v in columns.items():
            self.ticks[k][a:a + len(v)] = v

    def fine_rows(self, i: int, t_s: np.ndarray, pos: np.ndarray, quat: np.ndarray) -> None:
        """The truth samples of ticks i, i + 1, ... at once (i: the run's tick, 0-based; :meth:`fine_tick`'s rows)."""
        a = (i - self._seg_start) * self._fine_per_tick
        n = len(t_s)
        self._fine_t[a:a + n] = t_s
        self._fine_pos[a:a + n] = pos
        self._fine_quat[a:a + n] = quat

    def fine_tick(self, i: int, truth) -> None:
        """Copy tick i's truth samples (i: the run's tick, 0-based; world-frame poses at 200 Hz) from the truth
        part's buffer."""
        n = truth.j
        a = (i - self._seg_start) * self._fine_per_tick
        self._fine_t[a:a + n] = truth.t[:n]
        self._fine_pos[a:a + n] = truth.pos[:n]
        self._fine_quat[a:a + n] = truth.quat[:n]

    def end_tick(self, i: int, imu_part) -> None:
        """After tick i (the run's tick, 0-based) is recorded: a streamed run closes its segment when it is full,
        with the MPU-6050 stream read during it (taken from ``imu_part``'s kept chunks). A no-op otherwise."""
        if self.streaming is None or i + 1 - self._seg_start < self._rows or i + 1 >= self.n:
            return
        imu = imu_part.stream()
        imu_part.chunks.clear()
        self._close_segment(self._rows, imu, last=False)
        self._seg_start = i + 1
        self._rows = max(1, min(self.streaming.segment_ticks, self.n - self._seg_start))
        self._alloc()

    def _desired_R(self, t_s: np.ndarray) -> np.ndarray:
        e = np.array([self.desired_fn(float(t)) for t in t_s], dtype=float).reshape(-1, 3)
        return frames.R_ned_from_frd_from_euler(e)

    def _derive(self, rows: int) -> tuple[dict, dict]:
        """The tick and truth tables of the buffers' first ``rows`` ticks, MuJoCo's world frame turned into NED."""
        T = {k: v[:rows] for k, v in self.ticks.items()}
        R_cam = frames.R_ned_from_frd(_R_from_quat(T.pop("_cam_xquat_world_wxyz")))
        R_base = frames.R_ned_from_frd(_R_from_quat(T.pop("_base_xquat_world_wxyz")))
        base_xpos = T.pop("_base_xpos_world_m")
        R_des = self._desired_R(T["t_s"])
        T["base_pos_ned_m"] = frames.vec_ned_from_world(base_xpos)
        T["base_euler_rad"] = frames.euler_from_R_ned_from_frd(R_base)
        T["cam_quat_ned_wxyz"] = frames.quat_wxyz_from_R(R_cam)
        T["desired_quat_ned_wxyz"] = frames.quat_wxyz_from_R(R_des)
        T["optical_axis_ned"] = R_cam[:, :, 0]
        T["optical_axis_desired_ned"] = R_des[:, :, 0]
        T["cam_euler_rad"] = frames.euler_from_R_ned_from_frd(R_cam)
        nf = rows * self._fine_per_tick
        F = {"t_s": self._fine_t[:nf]}
        for j, b in enumerate(_fine_bodies()):
            F[f"{b}_pos_world_m"] = self._fine_pos[:nf, j]
            F[f"{b}_quat_world_wxyz"] = self._fine_quat[:nf, j]
        F["cam_quat_ned_wxyz"] = frames.quat_wxyz_from_R(frames.R_ned_from_frd(_R_from_quat(F["tilt_quat_world_wxyz"])))
        F["desired_quat_ned_wxyz"] = frames.quat_wxyz_from_R(self._desired_R(F["t_s"]))
        return T, F

    def _close_segment(self, rows: int, imu: dict[str, np.ndarray], last: bool) -> None:
        T, F = self._derive(rows)
        D = {k: v[:rows] for k, v in self.diagnostics.items()}
        seg = Segment(self._seg_index, self._seg_start, T, F, imu, D, last)
        self.streaming.sink(seg)
        self._seg_index += 1
        dec, fpt = self.decimation, self._fine_per_tick
        g = self._seg_start + np.arange(rows)
        kt = g % dec["ticks"] == 0
        kf = (self._seg_start * fpt + np.arange(rows * fpt)) % dec["fine"] == 0
        ni = len(next(iter(imu.values()))) if imu else 0
        ki = (self._imu_seen + np.arange(ni)) % dec["imu"] == 0
        self._imu_seen += ni
        K = self._kept
        K["ticks"].append({k: v[kt] for k, v in seg.ticks.items()})
        K["fine"].append({k: v[kf] for k, v in seg.fine.items()})
        K["imu"].append({k: np.asarray(v)[ki] for k, v in seg.imu.items()})
        K["diagnostics"].append(({k: v[kt] for k, v in seg.diagnostics.items()}, int(kt.sum())))
        if len(K["ticks"]) >= 32:                     # one piece per table, not one per segment
            self._merge_kept()

    def _merge_kept(self) -> None:
        K = self._kept
        cat = lambda parts: [{k: np.concatenate([p[k] for p in parts]) for k in parts[0]}]  # noqa: E731
        K["ticks"], K["fine"], K["imu"] = cat(K["ticks"]), cat(K["fine"]), cat(K["imu"])
        keys = list(dict.fromkeys(k for d, _ in K["diagnostics"] for k in d))     # a signal may start late
        n = sum(m for _, m in K["diagnostics"])
        K["diagnostics"] = [({k: np.concatenate([d.get(k, np.full(m, _NAN)) for d, m in K["diagnostics"]])
                              for k in keys}, n)]

    def finish(self, imu_stream: dict[str, np.ndarray]) -> None:
        """The run's tables: all of them at full rate, or (a streamed run) the last segment to the sink and the
        decimated tables kept (``imu_stream``: the MPU-6050 output not yet handed to a segment)."""
        if self.streaming is None:
            self.ticks, self.fine = self._derive(self.n)
            self.imu = imu_stream
            return
        self._close_segment(self.n - self._seg_start, imu_stream, last=True)
        self._merge_kept()
        K, self._kept = self._kept, {}
        self.ticks, self.fine, self.imu = K["ticks"][0], K["fine"][0], K["imu"][0]
        self.diagnostics = K["diagnostics"][0][0]


def _fine_bodies() -> tuple[str, ...]:
    from twin.loop.parts import TruthPart
    return TruthPart.FINE_BODIES


# ------------------------------------------------------------------ long runs: what a run's memory will be
#: Peak resident memory of ``ptz-twin run boat`` (the run, its hold baseline, metrics, CSV, plots), measured with
#: /usr/bin/time -v (docs/speed.md, "Long runs"). Up to STREAM_ABOVE_S everything recorded is kept at full rate
#: (ticks 20 Hz, truth 200 Hz, the MPU-6050's 500 Hz stream) and the metrics are computed on it: a straight line in
#: the simulated duration.
PEAK_BASE_BYTES = 355e6            # line through 376 MB at 60 s and 1596 MB at 3600 s (544 MB at 600 s: 3 % below)
PEAK_PER_SIM_S_BYTES = 0.345e6
#: extra when the rerun recording is written: rerun-sdk itself (468 MB at 60 s) and its column batches per second
PEAK_RRD_BASE_BYTES = 90e6
PEAK_PER_SIM_S_RRD_BYTES = 0.25e6
#: A streamed run (longer than STREAM_ABOVE_S): one segment in memory and the decimated tables (at most MAX_*_ROWS),
#: so its peak does not depend on the duration; measured at 3600 s (docs/speed.md), the larger of that and the
#: whole-run line at STREAM_ABOVE_S (the decimated tables fill up to their maximum between the two).
PEAK_STREAM_BYTES = 570e6          # 566 MB measured at 3600 s with --no-rrd
PEAK_STREAM_RRD_BYTES = 570e6      # 563 MB with the recording streamed to its file (rerun's batches are sent out)
#: margin on the estimate before a run is refused (the line's scatter between the measurements is below 10 %)
PEAK_MARGIN = 1.25
#: Disk a streamed run writes per simulated second (docs/speed.md "Long runs", measured at 3600 s): timeseries.csv,
#: recording.rrd, and the metrics' spool of the run and its hold baseline (removed at the end of the run).
DISK_CSV_PER_SIM_S_BYTES = 33e3   # 117.8 MB in 3600 s
DISK_RRD_PER_SIM_S_BYTES = 79e3   # 284.3 MB in 3600 s
DISK_SPOOL_PER_SIM_S_BYTES = 2 * 6.7e3   # 8 B per value: LOS, error (2), sample period at 200 Hz, angle at 30 fps


def streamed(duration_s: float) -> bool:
    """Whether a run of ``duration_s`` is streamed in segments by default (twin/run.py stream_segment_s)."""
    return float(duration_s) > STREAM_ABOVE_S


def peak_memory_bytes(duration_s: float, rrd: bool = True, processes: int = 1, stream: bool | None = None) -> float:
    """Estimated peak resident memory [bytes] of ``processes`` runs of ``duration_s`` in parallel (``stream``:
    streamed in segments; default: above STREAM_ABOVE_S)."""
    if streamed(duration_s) if stream is None else stream:
        return processes * (PEAK_STREAM_RRD_BYTES if rrd else PEAK_STREAM_BYTES)
    per_s = PEAK_PER_SIM_S_BYTES + (PEAK_PER_SIM_S_RRD_BYTES if rrd else 0.0)
    return processes * (PEAK_BASE_BYTES + (PEAK_RRD_BASE_BYTES if rrd else 0.0) + per_s * float(duration_s))


def disk_bytes(duration_s: float, rrd: bool = True, runs: int = 1) -> float:
    """Estimated disk [bytes] that ``runs`` streamed runs of ``duration_s`` write (outputs and spool)."""
    per_s = DISK_CSV_PER_SIM_S_BYTES + DISK_SPOOL_PER_SIM_S_BYTES + (DISK_RRD_PER_SIM_S_BYTES if rrd else 0.0)
    return runs * per_s * float(duration_s)


def memory_check(duration_s: float, rrd: bool = True, processes: int = 1,
                 available_bytes: float | None = None, *, stream: bool | None = None, runs: int | None = None,
                 disk_free_bytes: float | None = None, out_dir=None) -> str | None:
    """One line refusing a run that cannot fit, None when it fits. A run kept whole (up to STREAM_ABOVE_S, or
    ``stream=False``: video, frames, the EIS) is refused when its estimated peak memory times PEAK_MARGIN exceeds the
    available memory (psutil's ``virtual_memory().available`` unless given). A streamed run's memory does not grow
    with its duration: it is refused only when the files it writes (:func:`disk_bytes` of ``runs``, default
    ``processes``) times PEAK_MARGIN exceed the free disk (``disk_free_bytes``, default: the smaller of the free space
    at ``out_dir``'s nearest existing folder and at the temporary folder, which holds the spool)."""
    if available_bytes is None:
        import psutil
        available_bytes = float(psutil.virtual_memory().available)
    is_stream = streamed(duration_s) if stream is None else stream
    need = PEAK_MARGIN * peak_memory_bytes(duration_s, rrd, processes, is_stream)
    par = f" x {processes} processes" if processes > 1 else ""
    if is_stream:
        if need > available_bytes:
            return (f"--duration {duration_s:g} s (streamed in segments) needs about {need / 1e9:.1f} GB of memory"
                    f"{par} but {available_bytes / 1e9:.1f} GB is available")
        runs = processes if runs is None else runs
        free = _disk_free_bytes(out_dir) if disk_free_bytes is None else float(disk_free_bytes)
        need_disk = PEAK_MARGIN * disk_bytes(duration_s, rrd, runs)
        if need_disk <= free:
            return None
        fit = free / (PEAK_MARGIN * disk_bytes(1.0, rrd, runs))
        return (f"--duration {duration_s:g} s writes about {need_disk / 1e9:.1f} GB of files"
                f"{f' x {runs} runs' if runs > 1 else ''} (timeseries.csv" + (", recording.rrd" if rrd else "")
                + f" and the metrics' spool) but {free / 1e9:.1f} GB of disk is free; the longest that fits is about "
                f"{fit:.0f} s" + ("" if not rrd else " (--no-rrd saves the recording's share)"))
    if need <= available_bytes:
        return None
    per_s = PEAK_PER_SIM_S_BYTES + (PEAK_PER_SIM_S_RRD_BYTES if rrd else 0.0)
    base = PEAK_BASE_BYTES + (PEAK_RRD_BASE_BYTES if rrd else 0.0)
    fit = max(0.0, (available_bytes / (PEAK_MARGIN * processes) - base) / per_s)
    return (f"--duration {duration_s:g} s needs about {need / 1e9:.1f} GB of memory{par} (everything is recorded at "
            f"full rate) but {available_bytes / 1e9:.1f} GB is available; the longest that fits is about "
            f"{fit:.0f} s" + ("" if not rrd else " (--no-rrd saves the recording's share)"))


def _disk_free_bytes(out_dir) -> float:
    import shutil
    import tempfile
    from pathlib import Path
    p = Path(out_dir).resolve() if out_dir is not None else Path.cwd()
    while not p.exists() and p != p.parent:
        p = p.parent
    return float(min(shutil.disk_usage(p).free, shutil.disk_usage(tempfile.gettempdir()).free))

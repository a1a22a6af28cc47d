"""Rerun (rerun-sdk 0.41+) recording of one run: 3D twin, optical axes, time series, optional camera video.

The blueprint's "3D twin" view opens framed on the camera (``CAMERA_ENTITY``, the eye at ``EYE_OFFSET_WORLD_M`` from
its t = 0 position) and follows it on a moving base (``EyeControls3D.tracking_entity``); check it in the viewer
with ``make check-viewer`` (README, "Looking at a recording") when the recording changes.

Uses its own ``rr.RecordingStream`` (never the global one) and the column API (``send_columns``), which is ~250x
cheaper per row than ``log`` (docs/api_notes.md sec. 7). Entities (timeline ``sim_time``, a duration):

* ``world`` (RIGHT_HAND_Z_UP = MuJoCo's North-West-Up), ``world/{base,chassis,pan,tilt}``: world-frame
  Transform3D per ``fine`` sample (200 Hz) and a static box/cylinder; ``world/optical_axis/{actual,desired}``:
  0.5 m Arrows3D from the camera at 20 Hz; ``world/camera/image``: JPEG frames (optional); ``video``: the run's
  composed video.mp4 (twin/outputs/video.py) as one ``AssetVideo`` with a ``VideoFrameReference`` per frame at its
  sim time (optional; the same frames at H.264 size instead of a JPEG per frame. The native viewer decodes H.264
  with an ``ffmpeg`` on PATH, docs/video.md).
* ``plots/pan|tilt/{ref,encoder,true}`` [deg], ``plots/los_error_deg``, ``plots/roll_error_deg``,
  ``plots/imu/gyro`` [deg/s] and ``plots/imu/accel`` [m/s^2] (3 series each, sensor axes X_s, Y_s, Z_s),
  ``plots/estimate|truth/{roll,pitch,yaw}`` [deg], ``plots/cmd/{pan,tilt}`` [deg/s], ``plots/lost_steps/{pan,tilt}``,
  ``plots/faults/<kind>`` (1 while an injected fault is active) and the text log ``faults`` (starts and ends).
  A series with no finite sample (e.g. no reference exposed by the controller) is not written.
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from twin.evaluation.metrics import los_error_rad, roll_error_rad

TIMELINE = "sim_time"
AXIS_ARROW_LENGTH_M = 0.5  # visual only
_NED_TO_WORLD = np.array([1.0, -1.0, -1.0])  # NED = diag(1, -1, -1) world (North-West-Up), project convention
# Plausible visuals only (assumption, not the mechanical model): (archetype kind, size parameters [m], RGB).
_BODY_SHAPES: dict[str, tuple[str, tuple[float, ...], tuple[int, int, int]]] = {
    "base": ("box", (0.6, 0.4, 0.02), (120, 120, 130)),      # deck 0.6 x 0.4 x 0.02
    "chassis": ("cylinder", (0.08, 0.1), (200, 200, 205)),    # radius 0.08, height 0.1
    "pan": ("box", (0.12, 0.12, 0.04), (90, 140, 220)),       # yoke
    "tilt": ("box", (0.10, 0.08, 0.08), (40, 40, 45)),        # camera module
}
_RGB = {"ref": (40, 170, 60), "encoder": (30, 110, 220), "true": (250, 140, 20), "actual": (250, 60, 40),
        "desired": (40, 200, 90), "est": (220, 40, 40), "truth": (20, 20, 20)}
_XYZ = ((220, 50, 50), (50, 170, 60), (50, 90, 230))


def _arr(table: Mapping[str, Any] | None, key: str) -> np.ndarray | None:
    v = None if table is None else table.get(key)
    return None if v is None else np.asarray(v, dtype=float)


def _xyzw(q_wxyz: np.ndarray) -> np.ndarray:
    """MuJoCo/scipy-scalar-first wxyz -> rerun xyzw."""
    return np.ascontiguousarray(np.asarray(q_wxyz, dtype=float)[:, [1, 2, 3, 0]])


class _Writer:
    """Thin helper around one RecordingStream: column sends with NaN rows dropped, static series styling."""

    def __init__(self, rec: rr.RecordingStream) -> None:
        self.rec = rec
        self.styled: set[str] = set()      # the static styling is logged once per path (a streamed run)

    def series(self, path: str, t_s: np.ndarray | None, values: np.ndarray | None, *,
               names: Sequence[str], colors: Sequence[Sequence[int]]) -> None:
        if t_s is None or values is None or values.shape[0] != t_s.shape[0]:
            return
        ok = _finite_rows(t_s, values)
        if not np.any(ok):
            return
        if path not in self.styled:
            self.rec.log(path, rr.SeriesLines(names=list(names), colors=[list(c) for c in colors]), static=True)
            self.styled.add(path)
        self.rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=t_s[ok])],
                              columns=rr.Scalars.columns(scalars=values[ok]))


#: The entity the 3D view is framed on and follows: the camera module (the tilt body).
CAMERA_ENTITY = "/world/tilt"
#: Where the 3D view's eye starts relative to the camera, world (North-West-Up) metres: 1.3 m to starboard (east =
#: -west), 0.6 m aft, 0.5 m up, looking at the camera. Visual only (assumption): the gimbal (~0.15 m) and the 0.5 m
#: optical-axis arrows then fill the middle of the view; the deck 3 m below on a mast is out of the picture.
EYE_OFFSET_WORLD_M = (-0.6, -1.3, 0.5)


def eye_controls(camera_pos_world_m) -> rrb.EyeControls3D:
    """An orbital eye that looks at the camera from EYE_OFFSET_WORLD_M and follows it (tracking_entity) when the
    base carries it away (a boat sails on, an arm swings)."""
    c = np.asarray(camera_pos_world_m, dtype=float).reshape(3)
    return rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=(c + np.asarray(EYE_OFFSET_WORLD_M)).tolist(),
                             look_target=c.tolist(), eye_up=[0.0, 0.0, 1.0], tracking_entity=CAMERA_ENTITY)


def _blueprint(with_image: bool, camera_pos_world_m=(0.0, 0.0, 0.0), with_video: bool = False) -> rrb.Blueprint:
    left = [rrb.Spatial3DView(origin="/world", contents=["+ /world/**", "- /world/camera/**"], name="3D twin",
                              eye_controls=eye_controls(camera_pos_world_m))]
    if with_image:
        left.append(rrb.Spatial2DView(origin="/world/camera/image", name="camera"))
    if with_video:
        left.append(rrb.Spatial2DView(origin="/video", name="video: held | stabilized | EIS"))
    ts = rrb.TimeSeriesView
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(*left),
            rrb.Vertical(
                ts(origin="/plots/pan", name="pan [deg]"),
                ts(origin="/plots/tilt", name="tilt [deg]"),
                ts(origin="/plots", contents=["/plots/los_error_deg", "/plots/roll_error_deg"],
                   name="LOS & roll error [deg]"),
                rrb.Tabs(
                    ts(origin="/plots/imu/gyro", name="gyro [deg/s]"),
                    ts(origin="/plots/imu/accel", name="accel [m/s^2]"),
                    ts(origin="/plots", contents=["/plots/estimate/**", "/plots/truth/**"], name="estimate vs truth"),
                    ts(origin="/plots/cmd", name="command [deg/s]"),
                    ts(origin="/plots/lost_steps", name="lost steps"),
                    ts(origin="/plots/faults", name="faults"),
                    rrb.TextLogView(origin="/faults", name="fault log"),
                    rrb.TextDocumentView(origin="/run_info", name="run info"),
                ),
                row_shares=[2, 2, 2, 3],
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline=TIMELINE, state="collapsed"),   # open on sim_time, not the viewer's own log_time
        collapse_panels=True,
    )


def _finite_rows(*arrays: np.ndarray) -> np.ndarray:
    """Rows where every array is finite (preallocated logs end in NaN rows if a run stops early)."""
    ok = np.ones(arrays[0].shape[0], dtype=bool)
    for a in arrays:
        ok &= np.all(np.isfinite(a), axis=1) if a.ndim == 2 else np.isfinite(a)
    return ok


def _log_world_static(rec: rr.RecordingStream) -> None:
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    for body, (kind, size, rgb) in _BODY_SHAPES.items():
        path = f"world/{body}"
        if kind == "box":
            rec.log(path, rr.Boxes3D(sizes=[size], colors=[rgb], fill_mode="solid"), static=True)
        else:
            rec.log(path, rr.Cylinders3D(radii=[size[0]], lengths=[size[1]], colors=[rgb], fill_mode="solid"),
                    static=True)
    for name in ("actual", "desired"):
        rec.log(f"world/optical_axis/{name}", rr.Arrows3D.from_fields(colors=[_RGB[name]], radii=[0.004]), static=True)


def _log_world(rec: rr.RecordingStream, ticks: Mapping[str, Any], fine: Mapping[str, Any]) -> None:
    tf = _arr(fine, "t_s")
    for body in _BODY_SHAPES:
        path = f"world/{body}"
        pos, quat = _arr(fine, f"{body}_pos_world_m"), _arr(fine, f"{body}_quat_world_wxyz")
        if tf is None or pos is None or quat is None or tf.size == 0:
            continue
        ok = _finite_rows(tf, pos, quat)
        rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=tf[ok])],
                         columns=rr.Transform3D.columns(translation=pos[ok], quaternion=_xyzw(quat[ok])))

    t = _arr(ticks, "t_s")
    if t is None or t.size == 0:
        return
    cam_pos = _arr(fine, "tilt_pos_world_m")
    origin = np.zeros((t.size, 3))
    if cam_pos is not None and tf is not None:
        okf = _finite_rows(tf, cam_pos)
        if np.any(okf):  # camera position at the tick times
            origin = np.column_stack([np.interp(t, tf[okf], cam_pos[okf, i]) for i in range(3)])
    for name, key in (("actual", "optical_axis_ned"), ("desired", "optical_axis_desired_ned")):
        axis_ned = _arr(ticks, key)
        if axis_ned is None:
            continue
        ok = _finite_rows(t, axis_ned, origin)
        path = f"world/optical_axis/{name}"
        rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=t[ok])],
                         columns=rr.Arrows3D.columns(vectors=AXIS_ARROW_LENGTH_M * axis_ned[ok] * _NED_TO_WORLD,
                                                     origins=origin[ok]))


def _log_series(w: _Writer, ticks: Mapping[str, Any], fine: Mapping[str, Any], imu: Mapping[str, Any]) -> None:
    t = _arr(ticks, "t_s")
    for axis in ("pan", "tilt"):
        for name, key in (("ref", f"{axis}_ref_rad"), ("encoder", f"{axis}_encoder_rad"), ("true", f"{axis}_rad")):
            v = _arr(ticks, key)
            w.series(f"plots/{axis}/{name}", t, None if v is None else np.degrees(v),
                     names=[f"{axis} {name}"], colors=[_RGB[name]])
        cmd, lost = _arr(ticks, f"{axis}_cmd_rad_s"), _arr(ticks, f"{axis}_lost_steps")
        w.series(f"plots/cmd/{axis}", t, None if cmd is None else np.degrees(cmd), names=[f"{axis} cmd"],
                 colors=[_RGB["encoder" if axis == "pan" else "true"]])
        w.series(f"plots/lost_steps/{axis}", t, lost, names=[f"{axis} lost steps"],
                 colors=[_RGB["encoder" if axis == "pan" else "true"]])

    tf, q_cam, q_des = _arr(fine, "t_s"), _arr(fine, "cam_quat_ned_wxyz"), _arr(fine, "desired_quat_ned_wxyz")
    if tf is not None and q_cam is not None and q_des is not None and tf.size:
        w.series("plots/los_error_deg", tf, np.degrees(los_error_rad(q_cam, q_des)), names=["LOS error"],
                 colors=[(30, 110, 220)])
        w.series("plots/roll_error_deg", tf, np.degrees(roll_error_rad(q_cam, q_des)), names=["roll error"],
                 colors=[(150, 60, 200)])

    ti = _arr(imu, "t_s")
    gyro, accel = _arr(imu, "gyro_rad_s"), _arr(imu, "accel_m_s2")
    w.series("plots/imu/gyro", ti, None if gyro is None else np.degrees(gyro), names=["X_s", "Y_s", "Z_s"], colors=_XYZ)
    w.series("plots/imu/accel", ti, accel, names=["X_s", "Y_s", "Z_s"], colors=_XYZ)

    est, truth = _arr(ticks, "est_euler_rad"), _arr(ticks, "cam_euler_rad")
    for i, name in enumerate(("roll", "pitch", "yaw")):
        if est is not None:
            w.series(f"plots/estimate/{name}", t, np.degrees(est[:, i]), names=[f"estimated {name}"], colors=[_RGB["est"]])
        if truth is not None:
            w.series(f"plots/truth/{name}", t, np.degrees(truth[:, i]), names=[f"true {name}"], colors=[_RGB["truth"]])


def _log_faults(rec: rr.RecordingStream, w: _Writer, ticks: Mapping[str, Any],
                prev: dict[str, float] | None = None) -> None:
    """``plots/faults/<kind>``: 1 while a fault of that kind is active (twin/faults/); ``faults``: a text log line
    at each start and end. ``prev``: each fault column's last value before these rows (updated; a streamed run)."""
    t = _arr(ticks, "t_s")
    if t is None:
        return
    prev = {} if prev is None else prev
    for key in sorted(k for k in ticks if k.startswith("fault_")):
        on = _arr(ticks, key)
        kind = key[len("fault_"):]
        w.series(f"plots/faults/{kind}", t, on, names=[kind], colors=[(220, 60, 60)])
        on0 = np.nan_to_num(on)
        edges = np.flatnonzero(np.diff(np.r_[prev.get(key, 0.0), on0]) != 0)
        if on0.size:
            prev[key] = float(on0[-1])
        for i in edges:
            rec.set_time(TIMELINE, duration=float(t[i]))
            rec.log("faults", rr.TextLog(f"{kind} {'starts' if on[i] > 0 else 'ends'}",
                                         level=rr.TextLogLevel.WARN if on[i] > 0 else rr.TextLogLevel.INFO))
    rec.reset_time()


def _check_frames(camera_frames: tuple[Any, Any]) -> tuple[np.ndarray, np.ndarray]:
    t_frames, frames = np.asarray(camera_frames[0], dtype=float), np.asarray(camera_frames[1])
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8 or frames.shape[0] != t_frames.size:
        raise ValueError(f"write_recording: camera_frames must be (t_s (F,), uint8 (F, H, W, 3)), got "
                         f"{t_frames.shape} and {frames.dtype} {frames.shape}")
    return t_frames, frames


def _log_frames(rec: rr.RecordingStream, t_frames: np.ndarray, frames: np.ndarray, jpeg_quality: int) -> None:
    for t_s, frame in zip(t_frames, frames):  # per-row log: JPEG encoding dominates anyway
        rec.set_time(TIMELINE, duration=float(t_s))
        rec.log("world/camera/image", rr.Image(frame).compress(jpeg_quality=jpeg_quality))
    rec.reset_time()


def _log_video(rec: rr.RecordingStream, video: Path, t_frames: np.ndarray) -> None:
    """The MP4 as a static asset and, per video frame k, a reference to its timestamp at sim time t_frames[k]."""
    asset = rr.AssetVideo(path=video)
    rec.log("video", asset, static=True)
    ts_ns = np.asarray(asset.read_frame_timestamps_nanos())
    n = min(ts_ns.size, t_frames.size)
    if n:
        rec.send_columns("video", indexes=[rr.TimeColumn(TIMELINE, duration=t_frames[:n])],
                         columns=rr.VideoFrameReference.columns_nanos(ts_ns[:n]))


def _spawn_viewer(rec: rr.RecordingStream) -> bool:
    """Start the rerun viewer (the one installed beside this Python first); False with a warning if it cannot."""
    bindir = os.path.dirname(sys.executable)
    if bindir not in os.environ.get("PATH", "").split(os.pathsep):
        os.environ["PATH"] = bindir + os.pathsep + os.environ.get("PATH", "")
    try:
        rec.spawn(connect=False)
        return True
    except Exception as e:  # no viewer binary or no display: the file is still written
        print(f"ptz-twin: warning: could not start the rerun viewer ({type(e).__name__}: {str(e).splitlines()[0]}); "
              "writing the recording file only", file=sys.stderr)
        return False


class RecordingWriter:
    """The recording written as the run goes (a streamed run, twin/loop/recorder.py Streaming): :meth:`add` logs one
    segment's tables (or the whole run's) to the file sink, which rerun writes out as the data arrive, so only one
    segment is in memory; :meth:`close` flushes and writes the footer. The file is opened at the first
    :meth:`add` (the blueprint frames the camera's first position)."""

    def __init__(self, path: str | Path, meta: Mapping[str, Any] | None = None, *, spawn: bool = False,
                 with_image: bool = False, with_video: bool = False):
        self.path = Path(path)
        self.meta = dict(meta or {})
        self.spawn, self.with_image, self.with_video = spawn, with_image, with_video
        self.rec: rr.RecordingStream | None = None
        self._w: _Writer | None = None
        self._faults: dict[str, float] = {}

    def _open(self, fine: Mapping[str, Any] | None) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        cam = _arr(fine, "tilt_pos_world_m")
        ok = np.all(np.isfinite(cam), axis=1) if cam is not None and cam.ndim == 2 and cam.shape[0] else None
        cam0 = cam[ok][0] if ok is not None and ok.any() else np.zeros(3)
        blueprint = _blueprint(self.with_image, cam0, with_video=self.with_video)
        rec = self.rec = rr.RecordingStream("ptz-twin")
        rec.set_log_time_enabled(False)  # only sim_time: the file does not depend on the wall clock of the writer
        if self.spawn and _spawn_viewer(rec):
            rec.set_sinks(rr.FileSink(str(self.path)), rr.GrpcSink(), default_blueprint=blueprint)
        else:
            rec.save(self.path, default_blueprint=blueprint)
        self._w = _Writer(rec)
        meta = self.meta
        name = " / ".join(str(meta[k]) for k in ("scenario", "controller") if meta.get(k) is not None)
        if name:
            rec.send_recording_name(name)
        rec.log("run_info", rr.TextDocument("```json\n" + json.dumps(meta, indent=2, default=str) + "\n```",
                                            media_type=rr.MediaType.MARKDOWN), static=True)
        _log_world_static(rec)

    def add(self, ticks: Mapping[str, Any], fine: Mapping[str, Any], imu: Mapping[str, Any]) -> None:
        if self.rec is None:
            self._open(fine)
        _log_world(self.rec, ticks, fine)
        _log_series(self._w, ticks, fine, imu)
        _log_faults(self.rec, self._w, ticks, self._faults)

    def close(self) -> Path:
        if self.rec is None:
            self._open(None)
        try:
            self.rec.flush()
        finally:
            self.rec.disconnect()  # closes the file sink and writes the footer
        return self.path


def write_recording(path: str | Path, ticks: Mapping[str, Any], fine: Mapping[str, Any], imu: Mapping[str, Any],
                    meta: Mapping[str, Any] | None, *, spawn: bool = False,
                    camera_frames: tuple[Any, Any] | None = None, jpeg_quality: int = 80,
                    video: str | Path | None = None, video_t_s: Any = None) -> Path:
    """Write the run to an .rrd file (complete and flushed on return); optionally also stream to a spawned viewer.

    camera_frames: optional (t_s (F,), frames uint8 (F, H, W, 3)) logged as ``world/camera/image`` (JPEG).
    video, video_t_s: optional MP4 file and the sim time [s] of each of its frames, logged as ``video``.
    """
    if not (isinstance(jpeg_quality, int) and 1 <= jpeg_quality <= 100):
        raise ValueError(f"write_recording: jpeg_quality = {jpeg_quality!r} is not allowed; expected 1 ... 100")
    checked_frames = None if camera_frames is None else _check_frames(camera_frames)
    if video is not None:
        video = Path(video)
        video_t_s = np.asarray(video_t_s if video_t_s is not None else [], dtype=float).reshape(-1)
        if not video.is_file() or not np.all(np.isfinite(video_t_s)):
            raise ValueError(f"write_recording: video = {str(video)!r} with {video_t_s.size} frame times is not "
                             "allowed; expected an existing MP4 file and finite frame times [s]")
    w = RecordingWriter(path, meta, spawn=spawn, with_image=camera_frames is not None, with_video=video is not None)
    try:
        w.add(ticks, fine, imu)
        if checked_frames is not None:
            _log_frames(w.rec, *checked_frames, jpeg_quality)
        if video is not None:
            _log_video(w.rec, video, video_t_s)
    finally:
        w.close()
    return w.path

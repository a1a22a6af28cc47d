"""Ground truth and loop signals, preallocated from what the parts and the controller declare.

``ticks``: one row per controller tick (20 Hz); ``fine``: truth at 200 Hz; ``imu``: the MPU-6050 output at 500 Hz;
``diagnostics``: the controller's declared signals (one column each). Column names carry frame and unit
(``optical_axis_ned``, ``pan_cmd_rad_s``). The recorder subscribes: each part of the loop (twin/loop/parts.py)
declares ``TICK_SIGNALS`` and writes its row in ``publish``; the recorder writes only what the loop itself owns
(time, the controller's inputs and command) and converts MuJoCo's world frame to NED at the end.
"""
from __future__ import annotations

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


class Recorder:
    def __init__(self, n_ticks: int, fine_per_tick: int, parts, signals: tuple[str, ...] | None = None,
                 desired_fn=None):
        self.n = n_ticks
        self.desired_fn = desired_fn or (lambda t: (0.0, 0.0, 0.0))
        spec = {"t_s": 0, "pan_cmd_rad_s": 0, "tilt_cmd_rad_s": 0, "pan_ref_rad": 0, "tilt_ref_rad": 0,
                "roll_residual_rad": 0, "est_euler_rad": 3}
        for part in parts:
            for k, w in part.TICK_SIGNALS.items():
                if k in spec:
                    raise ValueError(f"tick signal {k!r} published twice ({type(part).__name__})")
                spec[k] = w
        self.ticks = {k: np.full(n_ticks, _NAN) if w == 0 else np.full((n_ticks, w), _NAN) for k, w in spec.items()}
        nf = n_ticks * fine_per_tick
        self._fine_per_tick = fine_per_tick
        self._fine_t = np.full(nf, _NAN)
        self._fine_pos = np.full((nf, len(_fine_bodies()), 3), _NAN)
        self._fine_quat = np.full((nf, len(_fine_bodies()), 4), _NAN)
        self.diagnostics: dict[str, np.ndarray] = {}
        if signals is not None:
            self.diagnostics = {k: np.full(n_ticks, _NAN) for k in signals}
        self.fine: dict[str, np.ndarray] = {}
        self.imu: dict[str, np.ndarray] = {}
        self.camera_frames: tuple[np.ndarray, np.ndarray] | None = None
        self.placement: dict | None = None
        self.eis: dict[str, np.ndarray] | None = None    # per video frame, twin/loop/eis_part.py

    def tick(self, i: int, t_s: float, inputs, cmd, parts) -> None:
        """Record tick i (state at t_s, before the tick's physics steps). Frame conversions happen in finish()."""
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
                arr = self.diagnostics[k] = np.full(self.n, _NAN)
            arr[i] = float(v)

    def fine_tick(self, i: int, truth) -> None:
        """Copy tick i's truth samples (world-frame poses at 200 Hz) from the truth part's buffer."""
        n = truth.j
        a = i * self._fine_per_tick
        self._fine_t[a:a + n] = truth.t[:n]
        self._fine_pos[a:a + n] = truth.pos[:n]
        self._fine_quat[a:a + n] = truth.quat[:n]

    def _desired_R(self, t_s: np.ndarray) -> np.ndarray:
        e = np.array([self.desired_fn(float(t)) for t in t_s], dtype=float).reshape(-1, 3)
        return frames.R_ned_from_frd_from_euler(e)

    def finish(self, imu_stream: dict[str, np.ndarray]) -> None:
        T = self.ticks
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
        F = {"t_s": self._fine_t}
        for j, b in enumerate(_fine_bodies()):
            F[f"{b}_pos_world_m"] = self._fine_pos[:, j]
            F[f"{b}_quat_world_wxyz"] = self._fine_quat[:, j]
        F["cam_quat_ned_wxyz"] = frames.quat_wxyz_from_R(frames.R_ned_from_frd(_R_from_quat(F["tilt_quat_world_wxyz"])))
        F["desired_quat_ned_wxyz"] = frames.quat_wxyz_from_R(self._desired_R(F["t_s"]))
        self.fine = F
        self.imu = imu_stream


def _fine_bodies() -> tuple[str, ...]:
    from twin.loop.parts import TruthPart
    return TruthPart.FINE_BODIES


# ------------------------------------------------------------------ long runs: what a run's memory will be
#: Peak resident memory of ``ptz-twin run boat`` (the run, its hold baseline, metrics, CSV, plots), a straight line
#: in the simulated duration, measured with /usr/bin/time -v at 60, 600 and 3600 s (docs/speed.md, "Long runs"):
#: everything recorded is kept at full rate (ticks 20 Hz, truth 200 Hz, the MPU-6050's 500 Hz stream) because the
#: metrics are computed on it, so memory is proportional to the duration and bounded by it.
PEAK_BASE_BYTES = 355e6            # line through 376 MB at 60 s and 1596 MB at 3600 s (544 MB at 600 s: 3 % below)
PEAK_PER_SIM_S_BYTES = 0.345e6
#: extra when the rerun recording is written: rerun-sdk itself (468 MB at 60 s) and its column batches per second
PEAK_RRD_BASE_BYTES = 90e6
PEAK_PER_SIM_S_RRD_BYTES = 0.25e6
#: margin on the estimate before a run is refused (the line's scatter between the measurements is below 10 %)
PEAK_MARGIN = 1.25


def peak_memory_bytes(duration_s: float, rrd: bool = True, processes: int = 1) -> float:
    """Estimated peak resident memory [bytes] of ``processes`` runs of ``duration_s`` in parallel."""
    per_s = PEAK_PER_SIM_S_BYTES + (PEAK_PER_SIM_S_RRD_BYTES if rrd else 0.0)
    return processes * (PEAK_BASE_BYTES + (PEAK_RRD_BASE_BYTES if rrd else 0.0) + per_s * float(duration_s))


def memory_check(duration_s: float, rrd: bool = True, processes: int = 1,
                 available_bytes: float | None = None) -> str | None:
    """One line refusing a run whose estimated peak memory (times PEAK_MARGIN) exceeds the available memory
    (psutil's ``virtual_memory().available`` unless given); None when it fits."""
    if available_bytes is None:
        import psutil
        available_bytes = float(psutil.virtual_memory().available)
    need = PEAK_MARGIN * peak_memory_bytes(duration_s, rrd, processes)
    if need <= available_bytes:
        return None
    per_s = PEAK_PER_SIM_S_BYTES + (PEAK_PER_SIM_S_RRD_BYTES if rrd else 0.0)
    base = PEAK_BASE_BYTES + (PEAK_RRD_BASE_BYTES if rrd else 0.0)
    fit = max(0.0, (available_bytes / (PEAK_MARGIN * processes) - base) / per_s)
    par = f" x {processes} processes" if processes > 1 else ""
    return (f"--duration {duration_s:g} s needs about {need / 1e9:.1f} GB of memory{par} (everything is recorded at "
            f"full rate) but {available_bytes / 1e9:.1f} GB is available; the longest that fits is about "
            f"{fit:.0f} s" + ("" if not rrd else " (--no-rrd saves the recording's share)"))

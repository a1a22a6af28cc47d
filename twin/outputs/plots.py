"""Headless PNG plots of one run (matplotlib Agg, no pyplot global state).

Degrees (and deg/s) only here, at the output edge; the tables stay SI (data contract of GitHub issue 4).

What each figure shows beyond its curves: the statistics window (the samples ``metrics.json`` is computed over,
``meta["statistics_from_s"]`` on) shaded; a controller's power-on calibration (``predictive``'s joint sweep,
controllers/calibration/) shaded and labelled from 0 to its end: ``meta["calibration_s"]`` when the run states it, else
the still phase before the scenario, ``meta["power_on_still_s"]`` (twin/run.py StillFirst); the tilt stops
(``meta["tilt_range_rad"]``) on the tilt axis; the controller ticks where steps were lost (``<axis>_lost_steps``
grew) as red marks; on the LOS plot the held-still baseline (``baseline_fine``, the camera held from the desired
axis); the true joint angles at the 200 Hz truth rate (from the recorded body orientations), the reference and
encoder as the 20 Hz zero-order holds they are. Legends sit beside the axes, never on the data. ``estimation.png`` is written only when the controller exposes an estimate.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from scipy.spatial.transform import Rotation

from controllers.core.units import DEG
from twin.evaluation.metrics import los_error_rad, roll_error_rad

_DPI = 110
_COLORS = {"ref": "tab:green", "encoder": "tab:blue", "true": "tab:orange", "cmd": "tab:gray",
           "est": "tab:red", "truth": "black", "hold": "tab:gray", "window": "gold", "lost": "tab:red",
           "limit": "tab:brown", "calibration": "0.45"}
_XYZ_COLORS = ("tab:red", "tab:green", "tab:blue")
_FLIP = np.array([1.0, -1.0, -1.0])   # MuJoCo's FLU body axes <-> FRD (twin/plant/frames.py)


def _arr(table: Mapping[str, Any] | None, key: str) -> np.ndarray | None:
    v = table.get(key) if table is not None else None
    return None if v is None else np.asarray(v, dtype=float)


def _has_data(x: np.ndarray | None) -> bool:
    return x is not None and x.size > 0 and bool(np.any(np.isfinite(x)))


def _title(meta: Mapping[str, Any], what: str) -> str:
    parts = [str(meta.get(k)) for k in ("scenario", "controller") if meta.get(k) is not None]
    if meta.get("seed") is not None:
        parts.append(f"seed {meta['seed']}")
    return f"{what} ({', '.join(parts)})" if parts else what


def _new_figure(n_rows: int, height_in: float) -> tuple[Figure, list]:
    fig = Figure(figsize=(12.0, height_in), dpi=_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(n_rows, 1, sharex=True, squeeze=False)[:, 0]
    for ax in axes:
        ax.grid(True, alpha=0.35)
    axes[-1].set_xlabel("time [s]")
    return fig, list(axes)


def _legend(ax, handles=None, offset: float = 1.01, **kw) -> None:
    """The legend beside the axes (right), so it never covers a curve."""
    if handles is None:
        handles, labels = ax.get_legend_handles_labels()
    else:
        labels = [h.get_label() for h in handles]
    if handles:
        ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(offset, 1.0), borderaxespad=0.0, fontsize=8,
                  **kw)


def calibration_phase(meta: Mapping[str, Any]) -> tuple[float, float] | None:
    """(end of the power-on calibration [s], how much of it had the base held still [s]) on the run's clock, or None
    when the run had none. The calibration ends at ``meta["calibration_s"]`` when the run states it (a scenario's
    ``[calibration] still_s`` shorter than the sweep lets it run on into the moving base), else with the still phase
    ``meta["power_on_still_s"]`` (a still base for as long as the controller asked, before the scenario)."""
    def seconds(key: str) -> float:
        v = meta.get(key)
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0
        return float(v) if ok else 0.0
    still_s = seconds("power_on_still_s")
    end_s = seconds("calibration_s") if "calibration_s" in meta else still_s
    return (end_s, min(still_s, end_s)) if end_s > 0.0 else None


def _calibration_label(meta: Mapping[str, Any], end_s: float, still_s: float) -> str:
    who = f"{meta['controller']}'s " if meta.get("controller") else ""
    if still_s >= end_s:
        where = "base held still"
    elif still_s > 0.0:
        where = f"base still until {still_s:g} s, then moving"
    else:
        where = "on the moving base"
    return f"{who}power-on calibration\n(t < {end_s:g} s, {where}; not stabilizing)"


def _shade_window(ax, meta: Mapping[str, Any], t: np.ndarray | None) -> list:
    """The power-on calibration [0, its end] (calibration_phase) and the statistics window [statistics_from_s, end
    of run] as light bands; their handles for the legend."""
    if t is None or not t.size or not np.isfinite(t).any():
        return []
    handles = []
    cal = calibration_phase(meta)
    if cal is not None:
        end_s, still_s = cal
        handles.append(ax.axvspan(0.0, end_s, color=_COLORS["calibration"], alpha=0.12, lw=0, hatch="//",
                                  label=_calibration_label(meta, end_s, still_s)))
    t0 = meta.get("statistics_from_s")
    if t0 is None:
        return handles
    return handles + _statistics_band(ax, float(t0), float(np.nanmax(t)))


def _statistics_band(ax, t0: float, t_end: float) -> list:
    if t0 >= t_end:
        return [ax.axvspan(0.0, 0.0, color=_COLORS["window"], alpha=0.0,
                           label=f"no statistics window (opens at {t0:g} s)")]
    return [ax.axvspan(float(t0), t_end, color=_COLORS["window"], alpha=0.12, lw=0,
                       label=f"statistics window (t >= {t0:g} s)")]


def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=_DPI)
    return path


def joint_angles_from_fine(fine: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray] | None:
    """True (pan, tilt) [rad] at the truth rate from the recorded chassis and camera orientations: the optical axis in
    chassis coordinates is (cos t cos p, cos t sin p, -sin t) (controllers/core/rotations.py, eq. 4.5); pan unwrapped.
    None when the columns are missing."""
    qc, qt = _arr(fine, "chassis_quat_world_wxyz"), _arr(fine, "tilt_quat_world_wxyz")
    if qc is None or qt is None or qc.shape != qt.shape or not qc.size:
        return None
    ok = np.all(np.isfinite(qc), axis=1) & np.all(np.isfinite(qt), axis=1)
    pan, tilt = np.full(qc.shape[0], np.nan), np.full(qc.shape[0], np.nan)
    if not ok.any():
        return pan, tilt
    Rc = Rotation.from_quat(qc[ok], scalar_first=True)
    Rt = Rotation.from_quat(qt[ok], scalar_first=True)
    u = (Rc.inv() * Rt).apply([1.0, 0.0, 0.0]) * _FLIP    # camera forward axis in chassis FRD coordinates
    pan[ok] = np.unwrap(np.arctan2(u[:, 1], u[:, 0]))
    tilt[ok] = np.arctan2(-u[:, 2], np.hypot(u[:, 0], u[:, 1]))
    return pan, tilt


def _lost_step_times(t: np.ndarray, lost: np.ndarray | None) -> np.ndarray:
    if lost is None or t is None or lost.shape != t.shape:
        return np.zeros(0)
    filled = np.where(np.isfinite(lost), lost, -np.inf)
    prev = np.concatenate(([0.0], np.maximum.accumulate(filled)[:-1]))
    return t[np.isfinite(lost) & (lost > prev)]


def _tilt_stops(ax, tilt_range_rad) -> list:
    """The tilt stops as lines where they are near the data; a stop far off the data's range stays off the scale
    (it would squash the curves) and is named in the legend instead."""
    y0, y1 = ax.get_ylim()
    span = max(y1 - y0, 1.0)
    handles, far = [], []
    for v in np.degrees(np.asarray(tilt_range_rad, dtype=float)):
        if y0 - 0.5 * span <= v <= y1 + 0.5 * span:
            handles.append(ax.axhline(v, color=_COLORS["limit"], ls="-.", lw=0.9, label=f"tilt stop {v:g} deg"))
        else:
            far.append(f"{v:g}")
    if far:
        ax.set_ylim(min(y0, *(h.get_ydata()[0] for h in handles)) if handles else y0,
                    max(y1, *(h.get_ydata()[0] for h in handles)) if handles else y1)
        handles.append(ax.plot([], [], ls="-.", color=_COLORS["limit"], lw=0.9,
                               label=f"tilt stop{'s' if len(far) > 1 else ''} {' / '.join(far)} deg (off the scale)")[0])
    return handles


def _plot_tracking(ticks: Mapping[str, Any], fine: Mapping[str, Any], meta: Mapping[str, Any], path: Path) -> Path:
    """Reference and encoder (20 Hz holds) and the true joint angle (200 Hz) per axis, the velocity command on a
    twin axis, the tilt stops, the ticks that lost steps and the statistics window."""
    t = _arr(ticks, "t_s")
    tf = _arr(fine, "t_s")
    true_fine = joint_angles_from_fine(fine)
    fig, axes = _new_figure(2, 7.5)
    fig.suptitle(_title(meta, "Pan / tilt reference tracking"))
    for j, (ax, axis) in enumerate(zip(axes, ("pan", "tilt"))):
        lines = _shade_window(ax, meta, t)
        for key, label in ((f"{axis}_ref_rad", "reference (20 Hz)"), (f"{axis}_encoder_rad", "encoder (20 Hz)")):
            y = _arr(ticks, key)
            if _has_data(y):
                color = _COLORS["ref" if "ref" in key else "encoder"]
                lines += ax.plot(t, np.degrees(y), "-", color=color, lw=1.2, label=label, drawstyle="steps-post")
        y_true = _arr(ticks, f"{axis}_rad")
        if true_fine is not None and tf is not None and _has_data(true_fine[j]):
            yf = true_fine[j]
            if axis == "pan" and _has_data(y_true):     # the representative next to the recorded joint angle
                i0 = int(np.flatnonzero(np.isfinite(yf))[0])
                yf = yf + 2 * np.pi * np.round((np.interp(tf[i0], t, y_true) - yf[i0]) / (2 * np.pi))
            lines += ax.plot(tf, np.degrees(yf), "--", color=_COLORS["true"], lw=1.1, label="true, camera side (200 Hz)")
        elif _has_data(y_true):
            lines += ax.plot(t, np.degrees(y_true), "--", color=_COLORS["true"], lw=1.1, label="true, camera side")
        if axis == "tilt" and meta.get("tilt_range_rad") is not None:
            lines += _tilt_stops(ax, meta["tilt_range_rad"])
        lost = _arr(ticks, f"{axis}_lost_steps")
        when = _lost_step_times(t, lost)
        if when.size:
            total = int(np.nanmax(lost))
            lines.append(ax.scatter(when, np.full(when.size, 0.0), marker="|", s=200, color=_COLORS["lost"],
                                    transform=ax.get_xaxis_transform(), clip_on=False,
                                    label=f"steps lost here ({total} in all)"))
        ax.set_ylabel(f"{axis} angle [deg]")
        ax.set_title(f"{axis.capitalize()} axis")
        cmd = _arr(ticks, f"{axis}_cmd_rad_s")
        if _has_data(cmd):
            ax2 = ax.twinx()
            lines += ax2.plot(t, np.degrees(cmd), ":", color=_COLORS["cmd"], lw=1.0, label="velocity command",
                              drawstyle="steps-post")
            ax2.set_ylabel(f"{axis} command [deg/s]", color=_COLORS["cmd"])
        _legend(ax, lines, offset=1.10)   # right of the command axis's ticks and label
    return _save(fig, path)


def _plot_stabilization(fine: Mapping[str, Any], meta: Mapping[str, Any], path: Path,
                        baseline_fine: Mapping[str, Any] | None = None) -> Path:
    """LOS error and roll (horizon) error from the 200 Hz ground truth, beside the held-still baseline's."""
    t = _arr(fine, "t_s")
    q_cam, q_des = _arr(fine, "cam_quat_ned_wxyz"), _arr(fine, "desired_quat_ned_wxyz")
    fig, axes = _new_figure(2, 6.5)
    fig.suptitle(_title(meta, "Stabilization error vs the desired orientation"))
    for ax in axes:
        _shade_window(ax, meta, t)
    tb = _arr(baseline_fine, "t_s")
    qb_cam, qb_des = _arr(baseline_fine, "cam_quat_ned_wxyz"), _arr(baseline_fine, "desired_quat_ned_wxyz")
    if tb is not None and tb.size and qb_cam is not None and qb_des is not None:
        axes[0].plot(tb, np.degrees(los_error_rad(qb_cam, qb_des)), color=_COLORS["hold"], lw=0.9, alpha=0.8,
                     label="held still from the desired axis (baseline)")
        axes[1].plot(tb, np.degrees(roll_error_rad(qb_cam, qb_des)), color=_COLORS["hold"], lw=0.9, alpha=0.8,
                     label="held still (baseline)")
    if t is not None and t.size and q_cam is not None and q_des is not None:
        axes[0].plot(t, np.degrees(los_error_rad(q_cam, q_des)), color="tab:blue", lw=1.0, label="LOS error")
        axes[1].plot(t, np.degrees(roll_error_rad(q_cam, q_des)), color="tab:purple", lw=1.0,
                     label="roll error (twist about the optical axis)")
    axes[0].set_ylabel("LOS error [deg]")
    axes[0].set_title("Line-of-sight error (angle between true and desired optical axis)")
    axes[1].set_ylabel("roll error [deg]")
    axes[1].set_title("Roll error (not correctable by pan/tilt, thesis sec. 5.1)")
    for ax in axes:
        _legend(ax)
    return _save(fig, path)


def has_estimate(ticks: Mapping[str, Any]) -> bool:
    return _has_data(_arr(ticks, "est_euler_rad"))


def _plot_estimation(ticks: Mapping[str, Any], meta: Mapping[str, Any], path: Path) -> Path:
    """Estimated vs true Euler angles (aerospace ZYX of the camera's FRD frame vs NED, eq. 4.5)."""
    t = _arr(ticks, "t_s")
    est, truth = _arr(ticks, "est_euler_rad"), _arr(ticks, "cam_euler_rad")
    fig, axes = _new_figure(3, 8.0)
    fig.suptitle(_title(meta, "Camera orientation: estimate vs truth"))
    for i, (ax, name) in enumerate(zip(axes, ("roll", "pitch", "yaw"))):
        _shade_window(ax, meta, t)
        if _has_data(truth):
            ax.plot(t, np.degrees(truth[:, i]), color=_COLORS["truth"], lw=1.2, label=f"true {name}")
        if _has_data(est) and np.any(np.isfinite(est[:, i])):
            ax.plot(t, np.degrees(est[:, i]), "--", color=_COLORS["est"], lw=1.2, label=f"estimated {name}")
        else:
            ax.text(0.01, 0.9, f"no {name} estimate exposed by the controller", transform=ax.transAxes, fontsize=8)
        ax.set_ylabel(f"{name} [deg]")
        _legend(ax)
    return _save(fig, path)


def _plot_imu(imu: Mapping[str, Any], meta: Mapping[str, Any], path: Path) -> Path:
    """Raw MPU-6050 samples in the sensor frame (X_s up, Y_s right, Z_s optical axis; sec. 4.1)."""
    t = _arr(imu, "t_s")
    gyro, accel = _arr(imu, "gyro_rad_s"), _arr(imu, "accel_m_s2")
    fig, axes = _new_figure(2, 6.5)
    fig.suptitle(_title(meta, "Raw IMU (MPU-6050, sensor frame)"))
    for ax, data, scale, label in ((axes[0], gyro, 1.0 / DEG, "angular rate [deg/s]"),
                                   (axes[1], accel, 1.0, "specific force [m/s$^2$]")):
        _shade_window(ax, meta, t)
        if _has_data(data):
            for i, axis_name in enumerate(("X_s (up)", "Y_s (right)", "Z_s (optical)")):
                ax.plot(t, data[:, i] * scale, color=_XYZ_COLORS[i], lw=0.6, label=axis_name)
        _legend(ax)
        ax.set_ylabel(label)
    axes[0].set_title("Gyroscope")
    axes[1].set_title("Accelerometer")
    return _save(fig, path)


def write_plots(ticks: Mapping[str, Any], fine: Mapping[str, Any], imu: Mapping[str, Any],
                meta: Mapping[str, Any] | None, out_dir: str | Path,
                baseline_fine: Mapping[str, Any] | None = None) -> list[Path]:
    """Write tracking.png, stabilization_error.png, imu.png and (when the controller exposes an estimate)
    estimation.png into out_dir; return their paths. ``baseline_fine``: the held-still run's truth, drawn on the
    LOS plot."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    meta = meta or {}
    paths = [_plot_tracking(ticks, fine, meta, out / "tracking.png"),
             _plot_stabilization(fine, meta, out / "stabilization_error.png", baseline_fine)]
    if has_estimate(ticks):
        paths.append(_plot_estimation(ticks, meta, out / "estimation.png"))
    paths.append(_plot_imu(imu, meta, out / "imu.png"))
    return paths

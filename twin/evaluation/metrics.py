"""Stabilization metrics of one run: LOS/roll error, image motion, tracking, step/sine response, estimation.

Everything here is pure and deterministic and works on the run-log tables (``ticks`` at 20 Hz, ``fine`` ground
truth at 200 Hz; see the data contract in GitHub issue 4). ``compute_metrics`` returns JSON-ready builtins:
floats, ``None`` where a metric does not apply or has no data, never NaN. Degrees only in the output (the edge).

Definitions (thesis sec. 5, 8.3, 9):

* LOS error: angle between the true and the desired optical axis (first column of ``R_ned_from_cam``).
* Roll error: the relative rotation ``R_rel = R_desired^T R_cam`` (desired-camera coords) is split into a *swing*
  (axis perpendicular to the optical axis: moves the line of sight) and a *twist* about the optical axis
  ``x_b``; the twist angle ``2 atan2(q_x, q_w)`` of ``q_rel`` is the roll error. It does not depend on the order of
  the split. It is the horizon rotation that pan/tilt cannot remove (sec. 5.1: phi_c cannot be commanded).
* Attenuation (``attenuation_db``, twin/run.py): 20 log10(LOS rms of the held-still baseline / LOS rms of the
  stabilized run) over the same statistics window. The baseline is the same base motion with the camera held from
  pan/tilt that point it exactly along the desired axis at t = 0, so its error is the motion's alone and a camera
  that never pointed where it was asked cannot inflate the ratio. ``attenuation_jitter_db`` is the same ratio of
  the LOS jitter (the error minus its mean), which also ignores a steady offset of either run.
* Reach: the gimbal points its optical axis at (cos t cos p, cos t sin p, -sin t) in the chassis (eq. 4.5 with
  roll 0), so a desired axis u (NED) is reachable when its elevation in the chassis, asin(-u_c,z) with
  u_c = R_ned_chassis^T u, is within the tilt range (:func:`desired_out_of_reach`).
* Image motion: frame-to-frame motion of the image centre, ``f_px tan(angle between consecutive optical axes)``.
  It measures the camera's own rotation per video frame, i.e. what EIS would still have to remove (sec. 3.6).
  A pure twist about the optical axis does not move the image centre and so scores 0 here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
from scipy.spatial.transform import Rotation, Slerp
from controllers.core.validation import ParameterError

# Floor for attenuation_db's ratio: assumption, far below any real residual (1e-12 deg ~ 2e-14 rad).
ATTENUATION_FLOOR = 1e-12
# Default start-up window excluded from the statistics: assumption, several closed-loop settling times
# (the thesis' loop settles in ~0.7 s, sec. 8.3) plus filter convergence.
DEFAULT_TRANSIENT_S = 2.0
# Settling band of the step metric: 2 % of the step, as asked in issue 4 (common textbook choice).
SETTLING_BAND = 0.02


@dataclass(frozen=True)
class CameraOptics:
    """Video geometry for the image-motion metric.

    Sources: 1920 px wide (1080p) and horizontal FOV 66.7 deg (wide) ... 2.36 deg (tele) are [3P] third-party
    copies of the Q6155-E datasheet (docs/sources.md sec. 1.1; the official datasheet was not found). 30 fps:
    assumption, a common stream rate (the [3P] tables list 60 fps as the maximum).
    """

    width_px: int = 1920
    frame_rate_hz: float = 30.0
    hfov_wide_rad: float = math.radians(66.7)
    hfov_tele_rad: float = math.radians(2.36)

    def __post_init__(self) -> None:
        if not isinstance(self.width_px, (int, np.integer)) or isinstance(self.width_px, bool) or self.width_px <= 0:
            raise ParameterError(f"CameraOptics.width_px = {self.width_px!r} is not allowed; expected a positive integer")
        if not (math.isfinite(self.frame_rate_hz) and self.frame_rate_hz > 0.0):
            raise ParameterError(f"CameraOptics.frame_rate_hz = {self.frame_rate_hz!r} is not allowed; expected > 0")
        for name in ("hfov_wide_rad", "hfov_tele_rad"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 < v < math.pi):
                raise ParameterError(f"CameraOptics.{name} = {v!r} is not allowed; expected 0 < value < pi")

    def focal_px(self, hfov_rad: float) -> float:
        """Pinhole focal length in pixels, f_px = (W/2) / tan(HFOV/2)."""
        return 0.5 * self.width_px / math.tan(0.5 * hfov_rad)


# ----------------------------------------------------------------------------------------------- rotations
def _unit_quats(q_wxyz: Any) -> np.ndarray:
    q = np.asarray(q_wxyz, dtype=float).reshape(-1, 4)
    n = np.linalg.norm(q, axis=1, keepdims=True)
    return np.where(n > 0.0, q / np.where(n > 0.0, n, 1.0), np.nan)  # a zero quaternion is invalid, not identity


def optical_axis_from_quat(q_wxyz: Any) -> np.ndarray:
    """Optical axis (body x_b) in the parent frame = first column of R(q); (M, 4) wxyz -> (M, 3)."""
    w, x, y, z = _unit_quats(q_wxyz).T
    return np.stack((1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)), axis=1)


def angle_between_rad(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between row vectors, atan2(|a x b|, a . b): accurate near 0 and pi, unlike arccos."""
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.einsum("ij,ij->i", a, b))


def los_error_rad(cam_quat_wxyz: Any, desired_quat_wxyz: Any) -> np.ndarray:
    """Angle between the true and the desired optical axis [rad], (M,)."""
    return angle_between_rad(optical_axis_from_quat(cam_quat_wxyz), optical_axis_from_quat(desired_quat_wxyz))


def roll_error_rad(cam_quat_wxyz: Any, desired_quat_wxyz: Any) -> np.ndarray:
    """Signed twist of the camera about the desired optical axis [rad] in [-pi, pi), (M,) (see module doc)."""
    w1, x1, y1, z1 = _unit_quats(desired_quat_wxyz).T
    w2, x2, y2, z2 = _unit_quats(cam_quat_wxyz).T
    # q_rel = conj(q_des) (x) q_cam  <->  R_rel = R_des^T R_cam; only its w and x parts are needed.
    w = w1 * w2 + x1 * x2 + y1 * y2 + z1 * z2
    x = w1 * x2 - x1 * w2 - y1 * z2 + z1 * y2
    return wrap_pi(2.0 * np.arctan2(x, w))


def pointing_error_image_plane_rad(cam_quat_wxyz: Any, desired_quat_wxyz: Any) -> np.ndarray:
    """The true optical axis seen from the desired camera frame, as (horizontal, vertical) angles [rad], (M, 2).

    With v = R_desᵀ x_cam (the desired frame is FRD: x optical, y right, z down): horizontal = atan2(v_y, v_x)
    (positive: the camera points right of where it should), vertical = atan2(-v_z, v_x) (positive: above). For
    small errors this is the image-plane displacement of the centre divided by the focal length.
    """
    w, x, y, z = _unit_quats(desired_quat_wxyz).T          # rows of R_des (columns of R_desᵀ), NaN-safe
    R_T = np.stack((np.stack((1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)), axis=1),
                    np.stack((2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)), axis=1),
                    np.stack((2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)), axis=1)), axis=1)
    v = np.einsum("nij,nj->ni", R_T, optical_axis_from_quat(cam_quat_wxyz))
    return np.stack((np.arctan2(v[:, 1], v[:, 0]), np.arctan2(-v[:, 2], v[:, 0])), axis=1)


def jitter_rad(error_hv_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(|e - mean(e)| per sample, mean(e)) of an (M, 2) image-plane pointing error over its finite rows."""
    e = np.asarray(error_hv_rad, dtype=float)
    ok = np.all(np.isfinite(e), axis=1)
    if not ok.any():
        return np.zeros(0), np.full(2, np.nan)
    mean = e[ok].mean(axis=0)
    return np.hypot(*(e[ok] - mean).T), mean


def wrap_pi(angle_rad: Any) -> np.ndarray:
    """Wrap to [-pi, pi)."""
    return (np.asarray(angle_rad, dtype=float) + math.pi) % (2.0 * math.pi) - math.pi


# ----------------------------------------------------------------------------------------------- helpers
def _num(x: Any) -> float | None:
    """JSON-safe float: None for NaN/inf/None."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _stats(x: np.ndarray, keys: tuple[str, ...] = ("rms", "p95", "max")) -> dict | None:
    """RMS / 95th percentile / max of |x| over its finite samples; None if there are none."""
    a = np.abs(np.asarray(x, dtype=float))
    a = a[np.isfinite(a)]
    if a.size == 0:
        return None
    out = {"rms": math.sqrt(float(np.mean(a * a))), "p95": float(np.percentile(a, 95.0)), "max": float(a.max())}
    return {k: out[k] for k in keys}


def attenuation_db(rms_hold: float | None, rms_stab: float | None) -> float | None:
    """Disturbance attenuation 20 log10(rms_hold / rms_stab) [dB] (same unit for both inputs).

    Both values are floored at ``ATTENUATION_FLOOR`` so a perfect (0) residual gives a large but finite number
    (20 log10(hold / 1e-12)) and 0/0 gives 0 dB. None in -> None out; negative or non-finite input raises.
    """
    if rms_hold is None or rms_stab is None:
        return None
    for name, v in (("rms_hold", rms_hold), ("rms_stab", rms_stab)):
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"attenuation_db: {name} = {v!r} is not allowed; expected a finite value >= 0")
    return 20.0 * math.log10(max(rms_hold, ATTENUATION_FLOOR) / max(rms_stab, ATTENUATION_FLOOR))


def desired_out_of_reach(fine: Mapping[str, Any], tilt_min_rad: float, tilt_max_rad: float) -> dict:
    """Where the desired optical axis is outside the gimbal's reachable set (module doc, Reach), from the 200 Hz
    truth: ``samples`` and ``duration_s`` outside, ``first_s`` (None if never) and ``max_beyond_deg`` (how far the
    axis' elevation in the chassis is past the nearer tilt stop; 0 if never)."""
    from twin.plant import frames
    t = np.asarray(fine["t_s"], dtype=float)
    q_c = _unit_quats(fine["chassis_quat_world_wxyz"])
    ok = np.isfinite(t) & np.all(np.isfinite(q_c), axis=1)
    R_world = Rotation.from_quat(q_c[ok], scalar_first=True).as_matrix() if ok.any() else np.zeros((0, 3, 3))
    R_nc = frames.R_ned_from_frd(R_world)
    u_ned = optical_axis_from_quat(np.asarray(fine["desired_quat_ned_wxyz"], dtype=float)[ok])
    u_c = np.einsum("nji,nj->ni", R_nc, u_ned)                      # R_ned_chassis^T u
    elev = np.arctan2(-u_c[:, 2], np.hypot(u_c[:, 0], u_c[:, 1]))
    beyond = np.maximum(np.maximum(elev - tilt_max_rad, tilt_min_rad - elev), 0.0)
    out = beyond > 1e-9
    dt = float(np.median(np.diff(t[ok]))) if np.count_nonzero(ok) > 1 else 0.0
    return {"samples": int(np.count_nonzero(out)), "duration_s": float(np.count_nonzero(out) * dt),
            "first_s": float(t[ok][out][0]) if out.any() else None,
            "max_beyond_deg": float(np.degrees(beyond.max())) if beyond.size else 0.0}


# ----------------------------------------------------------------------------------------------- image motion
def image_motion_px(t_s: Any, cam_quat_wxyz: Any, hfov_rad: float, optics: CameraOptics = CameraOptics(),
                    t_from_s: float | None = None) -> np.ndarray:
    """Image-centre motion between consecutive video frames [px], (F-1,).

    The camera orientation is slerped at ``optics.frame_rate_hz`` from ``t_from_s`` (default: first sample);
    per frame pair: f_px tan(angle between optical axes), the angle clipped just below 90 deg so it stays finite.
    """
    t = np.asarray(t_s, dtype=float)
    q = _unit_quats(cam_quat_wxyz)
    ok = np.isfinite(t) & np.all(np.isfinite(q), axis=1)
    t, q = t[ok], q[ok]
    if t.size:
        keep = np.concatenate(([True], np.diff(t) > 0.0))  # Slerp needs strictly increasing times
        t, q = t[keep], q[keep]
    t0 = t[0] if t.size else 0.0
    t0 = max(t0, t_from_s) if t_from_s is not None else t0
    if t.size < 2 or t[-1] <= t0:
        return np.zeros(0)
    n_frames = int(math.floor((t[-1] - t0) * optics.frame_rate_hz + 1e-9)) + 1
    t_frames = t0 + np.arange(n_frames) / optics.frame_rate_hz
    t_frames = np.minimum(t_frames, t[-1])
    rot = Slerp(t, Rotation.from_quat(q, scalar_first=True))(t_frames)
    axes = rot.apply(np.array([1.0, 0.0, 0.0]))
    ang = np.minimum(angle_between_rad(axes[:-1], axes[1:]), 0.5 * math.pi - 1e-6)
    return optics.focal_px(hfov_rad) * np.tan(ang)


# ----------------------------------------------------------------------------------------------- responses
def sine_response(t_s: Any, ref: Any, y: Any, freq_hz: float) -> tuple[float | None, float | None]:
    """Least-squares fit of A sin(wt) + B cos(wt) + C to ref and to y at the known frequency (thesis sec. 9.2).

    Returns (amplitude_ratio = |Y|/|R|, phase_lag_deg = phase(R) - phase(Y) wrapped to [-90, 270)); a response
    that lags the reference has a positive lag (a loop near its phase crossover lags by more than 180 deg, and a
    tracking loop never leads by more than 90 deg). (None, None) with fewer than 3 samples or a zero reference.
    """
    t, r, yy = (np.asarray(v, dtype=float) for v in (t_s, ref, y))
    ok = np.isfinite(t) & np.isfinite(r) & np.isfinite(yy)
    t, r, yy = t[ok], r[ok], yy[ok]
    if t.size < 3 or not (math.isfinite(freq_hz) and freq_hz > 0.0):
        return None, None
    wt = 2.0 * math.pi * freq_hz * (t - t[0])
    X = np.column_stack((np.sin(wt), np.cos(wt), np.ones_like(wt)))
    (a_r, b_r, _), (a_y, b_y, _) = np.linalg.lstsq(X, np.column_stack((r, yy)), rcond=None)[0].T
    amp_r, amp_y = math.hypot(a_r, b_r), math.hypot(a_y, b_y)
    if amp_r <= 1e-12 * max(1.0, float(np.max(np.abs(r)))):
        return None, None
    lag = float(np.mod(math.atan2(b_r, a_r) - math.atan2(b_y, a_y) + math.pi / 2, 2 * math.pi) - math.pi / 2)
    # (a sin + b cos = amp sin(wt + atan2(b, a)))
    return amp_y / amp_r, math.degrees(lag)


def _first_crossing_s(t: np.ndarray, yn: np.ndarray, level: float) -> float | None:
    """First time yn reaches level (linear interpolation between samples)."""
    idx = np.flatnonzero(yn >= level)
    if idx.size == 0:
        return None
    i = int(idx[0])
    if i == 0:
        return float(t[0])
    return float(t[i - 1] + (level - yn[i - 1]) * (t[i] - t[i - 1]) / (yn[i] - yn[i - 1]))


def step_response(t_s: Any, y: Any, *, t_step_s: float, start: float, target: float,
                  band: float = SETTLING_BAND) -> dict:
    """Overshoot [%], 10-90 % rise time [s], settling time [s] (within ``band`` for good) (thesis sec. 9.1).

    Normalized to the commanded step (y - start) / (target - start), so a steady-state error shows up as a late
    or missing settling time (None when the run ends outside the band). Times are measured from t_step_s.
    """
    t, yy = np.asarray(t_s, dtype=float), np.asarray(y, dtype=float)
    ok = np.isfinite(t) & np.isfinite(yy) & (t >= t_step_s)
    t, yy = t[ok] - t_step_s, yy[ok]
    none = {"overshoot_pct": None, "rise_time_s": None, "settling_time_s": None}
    step = target - start
    if t.size < 2 or not math.isfinite(step) or abs(step) < 1e-12:
        return none
    yn = (yy - start) / step
    t10, t90 = _first_crossing_s(t, yn, 0.1), _first_crossing_s(t, yn, 0.9)
    out_idx = np.flatnonzero(np.abs(yn - 1.0) > band)
    if out_idx.size == 0:
        settle = 0.0
    elif out_idx[-1] == t.size - 1:
        settle = None
    else:  # interpolate where the response last re-enters the band
        i = int(out_idx[-1])
        edge = 1.0 + band if yn[i] > 1.0 else 1.0 - band
        settle = float(t[i] + (edge - yn[i]) * (t[i + 1] - t[i]) / (yn[i + 1] - yn[i]))
    return {"overshoot_pct": max(0.0, float(yn.max()) - 1.0) * 100.0,
            "rise_time_s": (t90 - t10) if (t10 is not None and t90 is not None) else None,
            "settling_time_s": settle}


# ----------------------------------------------------------------------------------------------- the summary
def _col(table: Mapping[str, Any], key: str, n: int, width: int | None = None) -> np.ndarray:
    """Column as float array; missing -> NaN of the right shape."""
    if key in table and table[key] is not None:
        return np.asarray(table[key], dtype=float)
    return np.full((n,) if width is None else (n, width), np.nan)


def _axis_metrics(ticks: Mapping[str, Any], axis: str, window: np.ndarray, experiment: Mapping | None,
                  transient_s: float) -> dict:
    t = np.asarray(ticks["t_s"], dtype=float)
    n = t.size
    ref, enc = _col(ticks, f"{axis}_ref_rad", n), _col(ticks, f"{axis}_encoder_rad", n)
    err = np.degrees(wrap_pi(ref[window] - enc[window]))  # wrapped: pan is endless
    lost = _col(ticks, f"{axis}_lost_steps", n)
    lost = lost[np.isfinite(lost)]
    out: dict = {"tracking_error_deg": _stats(err, ("rms", "max")),
                 "lost_steps": float(lost[-1]) if lost.size else None}
    if not experiment or experiment.get("axis") != axis:
        return out
    kind = experiment.get("kind")
    if kind == "sine":
        f_hz, t_start = float(experiment["freq_hz"]), float(experiment.get("t_start_s", 0.0))
        sel = t >= t_start + transient_s
        r = ref[sel]
        if not np.any(np.isfinite(r)):  # controller exposes no reference: the known sine (assumption: sin phase)
            r = float(experiment["amplitude_rad"]) * np.sin(2.0 * math.pi * f_hz * (t[sel] - t_start))
        out["amplitude_ratio"], lag = sine_response(t[sel], r, enc[sel], f_hz)
        out["phase_lag_deg"] = lag
    elif kind == "step":
        t_step = float(experiment["t_step_s"])
        if "start_rad" in experiment and experiment["start_rad"] is not None:
            start = float(experiment["start_rad"])
        else:
            fin = np.isfinite(enc) & (t <= t_step)
            start = float(enc[fin][-1]) if np.any(fin) else 0.0
        out.update(step_response(t, enc, t_step_s=t_step, start=start,
                                 target=start + float(experiment["step_rad"])))
    return out


def compute_metrics(ticks: Mapping[str, Any], fine: Mapping[str, Any], meta: Mapping[str, Any] | None = None, *,
                    transient_s: float = DEFAULT_TRANSIENT_S, optics: CameraOptics = CameraOptics()) -> dict:
    """All metrics of one run as a JSON-ready dict (units in the key names; None = not applicable / no data).

    Statistics use samples with t >= t_first + transient_s (the sine fit: t >= t_start_s + transient_s; step
    metrics use everything after t_step_s; lost_steps is the final cumulative count).
    """
    if not (math.isfinite(transient_s) and transient_s >= 0.0):
        raise ValueError(f"compute_metrics: transient_s = {transient_s!r} is not allowed; expected a value >= 0")
    experiment = (meta or {}).get("experiment") or None

    tf = np.asarray(fine["t_s"], dtype=float)
    q_cam, q_des = _unit_quats(fine["cam_quat_ned_wxyz"]), _unit_quats(fine["desired_quat_ned_wxyz"])
    t_from = (float(tf[0]) if tf.size else 0.0) + transient_s
    wf = tf >= t_from
    los = np.degrees(los_error_rad(q_cam[wf], q_des[wf]))
    roll = np.degrees(roll_error_rad(q_cam[wf], q_des[wf]))
    jit, offset = jitter_rad(pointing_error_image_plane_rad(q_cam[wf], q_des[wf]))
    jitter = _stats(np.degrees(jit), ("rms", "p95"))
    if jitter is not None:
        jitter["mean_offset_deg"] = {"horizontal": float(np.degrees(offset[0])), "vertical": float(np.degrees(offset[1]))}

    image = {"fps": float(optics.frame_rate_hz), "width_px": int(optics.width_px)}
    for name, hfov in (("wide", optics.hfov_wide_rad), ("tele", optics.hfov_tele_rad)):
        image[name] = _stats(image_motion_px(tf, q_cam, hfov, optics, t_from_s=t_from), ("rms", "p95"))

    t = np.asarray(ticks["t_s"], dtype=float)
    wt = t >= ((float(t[0]) if t.size else 0.0) + transient_s)
    est, truth = _col(ticks, "est_euler_rad", t.size, 3)[wt], _col(ticks, "cam_euler_rad", t.size, 3)[wt]
    est_err = {name: _stats(np.degrees(wrap_pi(est[:, i] - truth[:, i])), ("rms",))
               for i, name in enumerate(("roll", "pitch", "yaw"))}
    est_err = {k: (v["rms"] if v else None) for k, v in est_err.items()}

    out = {
        "transient_s": float(transient_s),
        "los_error_deg": _stats(los),
        "roll_error_deg": _stats(roll, ("rms", "max")),
        "los_jitter_deg": jitter,
        "image_motion_px": image,
        "pan": _axis_metrics(ticks, "pan", wt, experiment, transient_s),
        "tilt": _axis_metrics(ticks, "tilt", wt, experiment, transient_s),
        "estimation_error_deg": est_err if any(v is not None for v in est_err.values()) else None,
    }
    return _clean(out)


def run_metric_names(*, experiment: Mapping | None = None, baseline: bool = False, eis: bool = False,
                     settings: bool = True) -> tuple[str, ...]:
    """The dotted keys of the numeric leaves of ``twin.run.run(...).metrics``, whether or not a statistic has a
    value (a sweep's row, twin/sweep/runner.py, has one column per key). Kept by hand beside the code that builds
    them: :func:`compute_metrics` (``experiment``: the run's experiment meta, whose axis gets its sine or step
    figures) and twin/run.py (the run's wall time and base seed, the loop's placement, the desired axis' reach on a
    base, the attenuations; the held camera's figures when the run has a hold ``baseline``; the EIS's with
    ``eis``, twin/evaluation/eis_metrics.py). Booleans, strings, lists, ``warnings``, ``provenance`` and
    ``calibration`` are not numbers and not listed. ``settings=False`` leaves out what describes the run rather
    than measures it (transient_s, the video's fps and width, base_seed, wall_s, realtime_factor, placement.*,
    the EIS's settings eis.*). tests/integration/test_sweep_results.py checks it against real runs."""
    stats = {"rms": None, "p95": None, "max": None}
    jitter = ("rms", "p95", "mean_offset_deg.horizontal", "mean_offset_deg.vertical")
    names: list[str] = []
    if settings:
        names += ["transient_s", "image_motion_px.fps", "image_motion_px.width_px", "base_seed", "wall_s",
                  "realtime_factor"]
        names += [f"placement.{k}" for k in ("mcpu_period_s", "mcu_period_s", "i2c_latency_s", "encoder_period_s",
                                             "physics_dt_s", "truth_period_s")]
    names += [f"los_error_deg.{k}" for k in stats] + ["roll_error_deg.rms", "roll_error_deg.max"]
    names += [f"los_jitter_deg.{k}" for k in jitter]
    names += [f"image_motion_px.{z}.{k}" for z in ("wide", "tele") for k in ("rms", "p95")]
    exp_axis = (experiment or {}).get("axis")
    for axis in ("pan", "tilt"):
        names += [f"{axis}.tracking_error_deg.rms", f"{axis}.tracking_error_deg.max", f"{axis}.lost_steps"]
        if experiment and exp_axis == axis and experiment.get("kind") == "sine":
            names += [f"{axis}.amplitude_ratio", f"{axis}.phase_lag_deg"]
        elif experiment and exp_axis == axis and experiment.get("kind") == "step":
            names += [f"{axis}.overshoot_pct", f"{axis}.rise_time_s", f"{axis}.settling_time_s"]
    names += [f"estimation_error_deg.{k}" for k in ("roll", "pitch", "yaw")]
    if not experiment:
        names += [f"desired_out_of_reach.{k}" for k in ("samples", "duration_s", "first_s", "max_beyond_deg")]
    names += ["attenuation_db", "attenuation_jitter_db"]
    if baseline:
        names += [f"los_error_hold_deg.{k}" for k in stats] + [f"los_jitter_hold_deg.{k}" for k in jitter]
    if eis:
        if settings:
            names += [f"eis.{k}" for k in ("fps", "margin_fraction", "exposure_s", "centering_tau_s")]
        names += [f"image_motion_eis_px.{z}.{k}" for z in ("wide", "tele")
                  for k in ("rms", "p95", "mechanical_rms", "mechanical_p95")]
        names += ["horizon_roll_eis_deg.rms", "horizon_roll_eis_deg.max"]
        names += [f"eis_margin_used.{z}.{k}" for z in ("wide", "tele")
                  for k in ("p95", "saturated_frames", "frames", "ready_frames")]
        names += ["blur_tele_px.rms", "blur_tele_px.p95"]
    return tuple(names)


def _clean(x: Any) -> Any:
    """Recursively turn numpy scalars into builtins and NaN/inf into None."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return _num(x)
    return x

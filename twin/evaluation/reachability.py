"""What no controller can beat: the desired optical axis outside the gimbal's reachable set.

The Q6155-E points its optical axis anywhere with an elevation in [tilt_min, tilt_max] (-90 deg ... +20 deg, thesis
eq. 3.2; twin/plant/params.py GimbalParams) above the chassis' horizontal plane, at any pan. A desired axis u with
elevation el = asin(-u_z) in the chassis (FRD: z down, the pan axis) outside that band is at angle
``max(0, el - tilt_max) + max(0, tilt_min - el)`` from the nearest reachable axis (along its meridian), so every
controller, the oracle included, has at least that LOS error at that instant. Its RMS over the statistics window is
the run's LOS floor: on ``robot-arm`` the arm tips the camera so that the desired horizon sits up to 5.3 deg above
the +20 deg stop for 6 % of the window, a floor of 1.15 deg RMS (bench: docs/limits.md).
"""
from __future__ import annotations

import math

import numpy as np

from twin.plant import frames


def _R_from_quat_wxyz(q: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation
    return Rotation.from_quat(frames.quat_xyzw_from_wxyz(q)).as_matrix()


def desired_elevation_chassis_rad(chassis_quat_world_wxyz: np.ndarray, desired_quat_ned_wxyz: np.ndarray) -> np.ndarray:
    """Elevation of the desired optical axis above the chassis' horizontal plane [rad], one per sample.

    chassis_quat_world_wxyz: the chassis (pan base) body in MuJoCo's world (the recorder's fine series; at pan =
    tilt = 0 the camera frame coincides with it); desired_quat_ned_wxyz: the desired camera attitude (FRD -> NED).
    """
    q_ch = np.asarray(chassis_quat_world_wxyz, dtype=float)
    q_d = np.asarray(desired_quat_ned_wxyz, dtype=float)
    ok = np.all(np.isfinite(q_ch), axis=1) & np.all(np.isfinite(q_d), axis=1)
    el = np.full(len(q_ch), np.nan)
    if not ok.any():
        return el
    R_ned_ch = frames.R_ned_from_frd(_R_from_quat_wxyz(q_ch[ok]))
    from scipy.spatial.transform import Rotation
    u_ned = Rotation.from_quat(frames.quat_xyzw_from_wxyz(q_d[ok])).as_matrix()[:, :, 0]
    u_ch = np.einsum("nji,nj->ni", R_ned_ch, u_ned)              # R^T u
    el[ok] = np.arctan2(-u_ch[:, 2], np.hypot(u_ch[:, 0], u_ch[:, 1]))
    return el


def outside_angle_rad(elevation_rad: np.ndarray, tilt_min_rad: float, tilt_max_rad: float) -> np.ndarray:
    """Angle from the reachable band [tilt_min, tilt_max] of elevations [rad] (0 inside)."""
    el = np.asarray(elevation_rad, dtype=float)
    return np.maximum(0.0, el - tilt_max_rad) + np.maximum(0.0, tilt_min_rad - el)


def los_floor(fine, tilt_min_rad: float, tilt_max_rad: float, t_from_s: float) -> dict | None:
    """{"rms", "max", "fraction_outside"} of the unavoidable LOS error [deg] over t >= t_from_s (None: no data)."""
    t = np.asarray(fine["t_s"], dtype=float)
    w = t >= t_from_s
    if not w.any():
        return None
    el = desired_elevation_chassis_rad(np.asarray(fine["chassis_quat_world_wxyz"])[w],
                                       np.asarray(fine["desired_quat_ned_wxyz"])[w])
    d = outside_angle_rad(el, tilt_min_rad, tilt_max_rad)
    d = d[np.isfinite(d)]
    if d.size == 0:
        return None
    return {"rms": float(np.degrees(math.sqrt(float(np.mean(d * d))))), "max": float(np.degrees(d.max())),
            "fraction_outside": float(np.mean(d > 0.0))}

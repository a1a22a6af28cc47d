"""The accelerometer's static calibration from known joint poses: model, observability, least squares.

Measurement model (the MPU-6050 error model of the twin and of the datasheet, PS-MPU-6000A sec. 6.2: offset,
sensitivity error, cross-axis sensitivity; docs/calibration.md), for pose k with encoder angles (p_k, t_k) and the
base at rest::

    a_k = b + (I + E) f_k + noise
    f_k = S^T  R_body_from_chassis(p_k, t_k)  R_body_from_ned(phi, theta, 0)  (0, 0, -g)

b the offset (sensor frame, m/s^2); E = M - I the 3x3 sensitivity matrix minus identity (row i: how each true
axis leaks into output i; its diagonal is the scale error, the off-diagonal the cross-axis terms, including any
mounting rotation of the chip on the camera); (phi, theta) the chassis' roll and pitch (the base's tilt at
rest, unknown; its yaw does not enter); S = rotations.R_BODY_FROM_SENSOR (sensor X_s up, Y_s right, Z_s optical);
g = 9.80665 m/s^2 (the |g| the twin uses differs by 0.03 %: absorbed in the scale terms, no direction error).
The joints are eq. 4.5 with (0, tilt, pan) (rotations.R_body_from_chassis), the chain the twin's gimbal has.

Observability (:func:`observability`, the Jacobian's rank at the nominal point): the tilt axis is the sensor's
Y_s and, with a level base, the pan axis is vertical, so gravity never has a Y_s component: the three terms of
E's Y column (Y_s scale error, Y_s -> X_s and Y_s -> Z_s cross-axis) are unobservable from any pose on a level
base; they only act when the camera rolls (at sea). A tilt sweep at one pan leaves two more directions: the
base's roll (about the axis the camera looks along at pan 0) shifts Y_s like the offset b_y, and the base's pitch
rotates gravity about the tilt axis like the skew (E_zx - E_xz) part of E; pans of 90 and 180 deg turn the base's
tilt relative to the sensor and separate both. A pan sweep at one tilt does not move gravity in the sensor at all
on a level base: it sees only the sum b + E f, not b. With pans and tilts (the default sweep,
:mod:`controllers.calibration.sweep`) the other 11 of the 14 parameters are observable.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from controllers.core.rotations import R_BODY_FROM_SENSOR, R_body_from_chassis
from controllers.core.validation import bad
from controllers.estimation.fusion import STANDARD_GRAVITY_M_S2

#: Parameter vector order (SI: m/s^2, dimensionless, rad).
PARAM_NAMES = ("b_x", "b_y", "b_z", "E_xx", "E_xy", "E_xz", "E_yx", "E_yy", "E_yz", "E_zx", "E_zy", "E_zz",
               "base_roll", "base_pitch")
N_PARAMS = len(PARAM_NAMES)
#: The terms no pose of this gimbal on a level base observes: E's Y column (module doc).
UNOBSERVABLE_ON_LEVEL_BASE = ("E_xy", "E_yy", "E_zy")
_MG = 1e-3 * STANDARD_GRAVITY_M_S2
#: Typical size of each parameter, to scale the Jacobian's columns for the rank test (assumption: the twin's
#: calibrated-unit statistics, 5 mg offset and ~1 % sensitivity terms, and a 1 deg base tilt).
_SCALE = np.array([5 * _MG] * 3 + [0.01] * 9 + [math.radians(1.0)] * 2)
#: Relative singular-value threshold of the rank test (assumption: far above round-off, 1e-16 * condition of a
#: well-posed 14-column problem, far below any physical sensitivity: 1e-9 of a 5 mg offset is 5e-8 m/s^2).
RANK_TOL = 1e-9


def _chassis_force(roll: float, pitch: float, g_m_s2: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The specific force at rest in chassis coordinates, R_body_from_ned(roll, pitch, 0) (0, 0, -g), and its
    derivatives by roll and by pitch (eq. 4.5's third column times -g)."""
    sf, cf, st, ct = math.sin(roll), math.cos(roll), math.sin(pitch), math.cos(pitch)
    f = -g_m_s2 * np.array([-st, ct * sf, ct * cf])
    d_roll = -g_m_s2 * np.array([0.0, ct * cf, -ct * sf])
    d_pitch = -g_m_s2 * np.array([-ct, -st * sf, -st * cf])
    return f, d_roll, d_pitch


def gravity_sensor(pan_rad: float, tilt_rad: float, base_roll_rad: float = 0.0, base_pitch_rad: float = 0.0,
                   g_m_s2: float = STANDARD_GRAVITY_M_S2) -> np.ndarray:
    """The true specific force of a camera at rest, in the sensor frame (X_s, Y_s, Z_s) [m/s^2] (module doc)."""
    f_ch = _chassis_force(base_roll_rad, base_pitch_rad, g_m_s2)[0]
    return R_BODY_FROM_SENSOR.T @ (R_body_from_chassis(pan_rad, tilt_rad) @ f_ch)


def _check_poses(poses_rad) -> np.ndarray:
    p = np.asarray(poses_rad, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 1 or not np.all(np.isfinite(p)):
        raise bad("calibration", "poses_rad", poses_rad, "an (N, 2) array of finite (pan, tilt) angles [rad]")
    return p


def _sensor_from_chassis(p: np.ndarray) -> np.ndarray:
    """(N, 3, 3): chassis coordinates -> sensor coordinates at each pose (the joints, then S^T)."""
    return np.array([R_BODY_FROM_SENSOR.T @ R_body_from_chassis(pk, tk) for pk, tk in p])


def _unpack(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
    return theta[0:3], theta[3:12].reshape(3, 3), float(theta[12]), float(theta[13])


def predict(theta, poses_rad, g_m_s2: float = STANDARD_GRAVITY_M_S2, _R=None) -> np.ndarray:
    """Readings (N, 3) [m/s^2] the model gives for the parameter vector ``theta`` (PARAM_NAMES) at the poses."""
    p = _check_poses(poses_rad)
    R = _sensor_from_chassis(p) if _R is None else _R
    b, E, roll, pitch = _unpack(np.asarray(theta, dtype=float))
    f = R @ _chassis_force(roll, pitch, g_m_s2)[0]
    return b + f @ (np.eye(3) + E).T


def jacobian(theta, poses_rad, g_m_s2: float = STANDARD_GRAVITY_M_S2, _R=None) -> np.ndarray:
    """d(readings, stacked per pose as x, y, z) / d(theta): (3N, 14), exact (the model is linear in b and E; the
    base's angles enter through :func:`_chassis_force`'s closed-form derivatives)."""
    p = _check_poses(poses_rad)
    R = _sensor_from_chassis(p) if _R is None else _R
    b, E, roll, pitch = _unpack(np.asarray(theta, dtype=float))
    n = p.shape[0]
    f_ch, d_roll, d_pitch = _chassis_force(roll, pitch, g_m_s2)
    f = R @ f_ch                                          # (N, 3)
    M = np.eye(3) + E
    J = np.zeros((n, 3, N_PARAMS))
    J[:, :, 0:3] = np.eye(3)
    for i in range(3):
        J[:, i, 3 + 3 * i:6 + 3 * i] = f                  # d a_i / d E_ij = f_j
    J[:, :, 12] = (R @ d_roll) @ M.T
    J[:, :, 13] = (R @ d_pitch) @ M.T
    return J.reshape(3 * n, N_PARAMS)


@dataclass(frozen=True)
class Observability:
    """The rank test of :func:`observability`: ``rank`` of the scaled Jacobian over the ``free`` parameters, its
    singular values (m/s^2 per typical parameter size), the condition number of the non-zero part, and
    ``unobservable``: the parameter combinations of its null space, as unit vectors over ``free``."""

    free: tuple[str, ...]
    rank: int
    singular_values: np.ndarray
    condition: float
    null_space: np.ndarray

    @property
    def full_rank(self) -> bool:
        return self.rank == len(self.free)

    def null_parameters(self, tol: float = 1e-6) -> set[str]:
        """The parameters that take part in some unobservable combination."""
        if self.null_space.size == 0:
            return set()
        weight = np.abs(self.null_space).max(axis=0)
        return {name for name, w in zip(self.free, weight) if w > tol}


def _free_index(free: tuple[str, ...] | None) -> tuple[tuple[str, ...], np.ndarray]:
    names = PARAM_NAMES if free is None else tuple(free)
    unknown = [n for n in names if n not in PARAM_NAMES]
    if unknown or len(set(names)) != len(names):
        raise bad("calibration", "free", free, f"distinct names from {', '.join(PARAM_NAMES)}")
    return names, np.array([PARAM_NAMES.index(n) for n in names], dtype=int)


def observability(poses_rad, free: tuple[str, ...] | None = None, theta=None) -> Observability:
    """Rank and null space of the Jacobian at ``theta`` (default: the nominal sensor on a level base) over the
    ``free`` parameters (default: all 14), columns scaled by each parameter's typical size (_SCALE)."""
    names, idx = _free_index(free)
    th = np.zeros(N_PARAMS) if theta is None else np.asarray(theta, dtype=float)
    J = jacobian(th, poses_rad)[:, idx] * _SCALE[idx]
    _, s, vt = np.linalg.svd(J, full_matrices=True)
    s_full = np.zeros(len(names))
    s_full[:s.size] = s
    rank = int(np.sum(s_full > RANK_TOL * s_full[0])) if s_full[0] > 0 else 0
    cond = float(s_full[0] / s_full[rank - 1]) if rank else math.inf
    return Observability(names, rank, s_full, cond, vt[rank:].copy())


@dataclass(frozen=True)
class AccelCorrection:
    """f = M^-1 (a - b): the corrected specific force from a reading (sensor frame). Default: no correction.

    offset_m_s2: b (3,); matrix_inverse: M^-1 (3x3), M = I + E. Validated: finite, M^-1 within 20 % of I (the
    datasheet's worst unit is +-3 % scale and +-2 % cross axis, PS-MPU-6000A sec. 6.2)."""

    offset_m_s2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    matrix_inverse: tuple[tuple[float, float, float], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))

    def __post_init__(self) -> None:
        b = np.asarray(self.offset_m_s2, dtype=float)
        if b.shape != (3,) or not np.all(np.isfinite(b)) or np.abs(b).max() > 2.0 * STANDARD_GRAVITY_M_S2:
            raise bad("AccelCorrection", "offset_m_s2", self.offset_m_s2, "3 finite numbers, |b| <= 2 g")
        m = np.asarray(self.matrix_inverse, dtype=float)
        if m.shape != (3, 3) or not np.all(np.isfinite(m)) or np.abs(m - np.eye(3)).max() > 0.2:
            raise bad("AccelCorrection", "matrix_inverse", self.matrix_inverse, "a finite 3x3 matrix within 0.2 of I")

    @classmethod
    def from_arrays(cls, offset_m_s2, matrix_inverse) -> "AccelCorrection":
        return cls(tuple(float(v) for v in np.asarray(offset_m_s2, dtype=float)),
                   tuple(tuple(float(v) for v in row) for row in np.asarray(matrix_inverse, dtype=float)))

    def apply(self, accel_m_s2: np.ndarray) -> np.ndarray:
        """(N, 3) readings -> (N, 3) corrected specific force."""
        a = np.asarray(accel_m_s2, dtype=float)
        return (a - np.asarray(self.offset_m_s2)) @ np.asarray(self.matrix_inverse).T


@dataclass(frozen=True)
class AccelFit:
    """The least-squares result. theta: all 14 parameters (the fixed ones at their start value, 0); sigma: their
    1-sigma from the residual and the Jacobian (NaN for fixed ones); residual_rms_m_s2: RMS of a_k - model over
    all poses and axes; rank/n_free: the Jacobian's rank over the free parameters (full rank = every free term
    determined)."""

    theta: np.ndarray
    sigma: np.ndarray
    free: tuple[str, ...]
    residual_rms_m_s2: float
    residuals_m_s2: np.ndarray
    rank: int
    condition: float
    iterations: int
    poses_rad: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 2)))

    @property
    def offset_m_s2(self) -> np.ndarray:
        return self.theta[0:3].copy()

    @property
    def matrix(self) -> np.ndarray:
        """M = I + E (the unobserved entries at their nominal value)."""
        return np.eye(3) + self.theta[3:12].reshape(3, 3)

    @property
    def base_tilt_rad(self) -> tuple[float, float]:
        return float(self.theta[12]), float(self.theta[13])

    @property
    def full_rank(self) -> bool:
        return self.rank == len(self.free)

    def correction(self) -> AccelCorrection:
        return AccelCorrection.from_arrays(self.offset_m_s2, np.linalg.inv(self.matrix))

    def value(self, name: str) -> float:
        return float(self.theta[PARAM_NAMES.index(name)])


#: The default free set: everything a sweep of pans and tilts observes (module doc).
DEFAULT_FREE = tuple(n for n in PARAM_NAMES if n not in UNOBSERVABLE_ON_LEVEL_BASE)


def fit(poses_rad, readings_m_s2, weights=None, free: tuple[str, ...] | None = DEFAULT_FREE,
        g_m_s2: float = STANDARD_GRAVITY_M_S2, max_iterations: int = 20) -> AccelFit:
    """Gauss-Newton least squares of the model on pose means (readings (N, 3) at poses (N, 2) [rad]); ``weights``
    (N,) multiply each pose's residuals (sqrt of its sample count, for means over unequal windows). Starts at the
    nominal sensor on a level base; a rank-deficient free set is solved in the minimum-norm sense (lstsq) and
    reported by ``rank`` < len(free). Converges in 2-3 iterations (the model is linear in b and E)."""
    p = _check_poses(poses_rad)
    a = np.asarray(readings_m_s2, dtype=float)
    if a.shape != (p.shape[0], 3) or not np.all(np.isfinite(a)):
        raise bad("calibration.fit", "readings_m_s2", readings_m_s2, f"a finite ({p.shape[0]}, 3) array [m/s^2]")
    w = np.ones(p.shape[0]) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != (p.shape[0],) or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise bad("calibration.fit", "weights", weights, f"({p.shape[0]},) finite numbers > 0")
    names, idx = _free_index(free)
    w3 = np.repeat(w, 3)
    R = _sensor_from_chassis(p)
    theta = np.zeros(N_PARAMS)
    it = 0
    rank, cond = 0, math.inf
    sc = _SCALE[idx]
    for it in range(1, max_iterations + 1):
        r = (a - predict(theta, p, g_m_s2, R)).reshape(-1) * w3
        J = jacobian(theta, p, g_m_s2, R)[:, idx] * w3[:, None]
        step, _, rank, s = np.linalg.lstsq(J * sc, r, rcond=RANK_TOL)
        cond = float(s[0] / s[rank - 1]) if rank else math.inf
        theta[idx] += step * sc
        if np.max(np.abs(step)) < 1e-10:       # 1e-10 of a typical size: far below any noise
            break
    res = a - predict(theta, p, g_m_s2, R)
    m, n = res.size, len(names)
    J = jacobian(theta, p, g_m_s2, R)[:, idx] * w3[:, None]
    sigma = np.full(N_PARAMS, np.nan)
    if m > n and rank == n:
        s2 = float(np.sum((res.reshape(-1) * w3) ** 2)) / (m - n)
        sigma[idx] = np.sqrt(np.clip(np.diag(np.linalg.inv(J.T @ J)) * s2, 0.0, None))
    return AccelFit(theta, sigma, names, float(np.sqrt(np.mean(res ** 2))), res, int(rank), cond, it, p.copy())

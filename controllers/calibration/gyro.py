"""The gyro's sensitivity matrix from the power-on sweep's joint moves: model, least squares, correction.

Measurement model (the MPU-6050 error model of the twin and of the datasheet, PS-MPU-6000A sec. 6.1: sensitivity
scale tolerance +-3 %, cross-axis sensitivity +-2 %; docs/calibration.md), with the base still::

    g(t) = b + M w(t) + noise,   M = I + E_g
    w(t) = S^T ( pan'(t) R_body_from_chassis(pan, tilt) e_z + tilt'(t) e_y )

w the camera's true angular rate in the sensor frame (X_s, Y_s, Z_s); S = rotations.R_BODY_FROM_SENSOR; the
joints as eq. 4.5 with (0, tilt, pan) (pan about the chassis' down axis, tilt about the panned right axis: the
same chain as the predictive stack's chassis rate, controllers/stacks/predictive.py step 2); b the zero-rate
offset the dwells measure (sweep module). The model is linear in the rate, so over a move window that starts and
ends at rest (the sweep's move + settle, between two dwells)::

    G_k = sum_i (g_i - b) dt_i = M K_k,   K_k = int w dt = S^T sum_j ( a(tilt) dpan + dtilt e_y )

exactly, whatever the path and the DLPF (unit DC gain: the filtered and the true rate have the same integral
between two rests; the sample sum is the trapezoid rule of a rate that is 0 at both ends). K_k comes from the
encoders at each MCPU tick (trapezoid in pan; a(tilt) = R_body_from_chassis(0, tilt) e_z, the pan axis in the
camera frame): exact for a move of one joint (the tilt held while the pan moves, or a tilt move), and to second
order in the tick's step for a move of both.

Observability: a tilt move gives M's Y_s column; a pan move at tilt t gives M a(t), with a(t) turning in the
X_s-Z_s plane as the tilt changes (-X_s at tilt 0, the camera's down; Z_s at tilt -90 deg, the optical axis). The
default sweep pans by 180 deg at tilt -85 deg and pans back while it tilts from +15 deg to the start tilt: three
independent directions from every start tilt in the stops (the return move's path differs from the -85 deg pan's
even when it ends there; tests/unit/controllers/test_self_calibration.py). The Y_s column rests on the 5 tilt
moves, the X_s and Z_s columns on those two pan moves alone: the residual checks the first, while a disturbance
confined to a pan move goes into E unseen, so a fitted term beyond MAX_FIT_ERROR is refused. :func:`fit_gyro`
solves ``E_g`` in the minimum-norm least-squares sense (lstsq on ``G - K``), so a direction the moves do not
excite keeps its nominal (zero) error instead of a wild value, and reports the rank.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.core.rotations import R_SENSOR_FROM_BODY, R_body_from_chassis
from controllers.core.validation import bad

#: Relative singular-value threshold below which a direction of the moves' rotation integrals counts as not
#: excited (assumption: a 1 deg component of a 180 deg move, 1/180 = 0.0056, is still measured to the noise's
#: 1e-4 rad, so 1e-3 of the largest move keeps it; below that a 3 % error would be fitted from noise).
EXCITATION_RTOL = 1e-3
#: The correction is refused beyond this distance of M^-1 from I (assumption: 5x the datasheet's worst unit,
#: +-3 % scale and +-2 % cross-axis, PS-MPU-6000A sec. 6.1; more means the moves or the encoders were wrong).
MAX_SENSITIVITY_ERROR = 0.15
#: A fitted E_g entry beyond this is refused (assumption: twice the datasheet's worst unit, +-3 % scale, PS-MPU-6000A
#: sec. 6.1: a larger term is a disturbed pan move, which the residual cannot see, module doc).
MAX_FIT_ERROR = 0.06


def pan_axis_sensor(tilt_rad: float) -> np.ndarray:
    """The pan axis (the chassis' down axis) in sensor coordinates at a tilt (the pan does not change it)."""
    return R_SENSOR_FROM_BODY @ (R_body_from_chassis(0.0, tilt_rad) @ np.array([0.0, 0.0, 1.0]))


#: The tilt axis in sensor coordinates (the camera's right axis, body Y = sensor Y_s).
TILT_AXIS_SENSOR = R_SENSOR_FROM_BODY @ np.array([0.0, 1.0, 0.0])


def joint_rotation_increment(pan0_rad: float, tilt0_rad: float, pan1_rad: float, tilt1_rad: float) -> np.ndarray:
    """int w dt (sensor frame) [rad] between two encoder readings, the trapezoid rule in pan (module doc)."""
    a = 0.5 * (pan_axis_sensor(tilt0_rad) + pan_axis_sensor(tilt1_rad))
    return a * (pan1_rad - pan0_rad) + TILT_AXIS_SENSOR * (tilt1_rad - tilt0_rad)


@dataclass(frozen=True)
class GyroCorrection:
    """w = M^-1 (g - b) + b: the reading with the sensitivity matrix removed and the offset kept, so that the
    attitude filter's own bias estimate (started from ``b``) goes on subtracting it. Default: no correction.

    matrix_inverse: M^-1 (3x3, sensor frame); offset_rad_s: b (3,) [rad/s]. Validated: finite, M^-1 within
    MAX_SENSITIVITY_ERROR of I, |b| below the gyro's 250 deg/s full scale."""

    matrix_inverse: tuple[tuple[float, float, float], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    offset_rad_s: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        try:
            m = np.asarray(self.matrix_inverse, dtype=float)
            b = np.asarray(self.offset_rad_s, dtype=float)
        except (TypeError, ValueError):
            raise bad("GyroCorrection", "matrix_inverse / offset_rad_s", (self.matrix_inverse, self.offset_rad_s),
                      "a 3x3 matrix and 3 numbers") from None
        if m.shape != (3, 3) or not np.all(np.isfinite(m)) or np.abs(m - np.eye(3)).max() > MAX_SENSITIVITY_ERROR:
            raise bad("GyroCorrection", "matrix_inverse", self.matrix_inverse,
                      f"a finite 3x3 matrix within {MAX_SENSITIVITY_ERROR} of I")
        if b.shape != (3,) or not np.all(np.isfinite(b)) or np.abs(b).max() > math.radians(250.0):
            raise bad("GyroCorrection", "offset_rad_s", self.offset_rad_s, "3 finite numbers, |b| <= 250 deg/s")
        object.__setattr__(self, "_minv", m)
        object.__setattr__(self, "_b", b)

    @classmethod
    def from_arrays(cls, matrix_inverse, offset_rad_s) -> "GyroCorrection":
        return cls(tuple(tuple(float(v) for v in row) for row in np.asarray(matrix_inverse, dtype=float)),
                   tuple(float(v) for v in np.asarray(offset_rad_s, dtype=float)))

    def apply(self, gyro_rad_s: np.ndarray) -> np.ndarray:
        """(N, 3) readings -> (N, 3) readings without the sensitivity error (a non-finite row stays non-finite)."""
        g = np.asarray(gyro_rad_s, dtype=float)
        return (g - self._b) @ self._minv.T + self._b


@dataclass(frozen=True)
class GyroFit:
    """The least-squares result: ``matrix`` M = I + E_g (sensor frame), the rank of the moves' rotation integrals
    (3 = every column determined), ``residual_rms_rad``: RMS of G_k - M K_k over the moves and axes,
    ``largest_move_rad``: the largest |K_k| (the scale the residual compares with)."""

    matrix: np.ndarray
    rank: int
    residual_rms_rad: float
    largest_move_rad: float
    moves: int

    @property
    def full_rank(self) -> bool:
        return self.rank == 3

    def correction(self, offset_rad_s) -> GyroCorrection:
        return GyroCorrection.from_arrays(np.linalg.inv(self.matrix), offset_rad_s)


def fit_gyro(rotation_sensor_rad, gyro_integral_sensor_rad) -> GyroFit:
    """M from moves: ``rotation_sensor_rad`` (N, 3) the joints' K_k, ``gyro_integral_sensor_rad`` (N, 3) the
    bias-free gyro integrals G_k (module doc). E_g = M - I solves (G - K) = E_g K in the minimum-norm least-squares
    sense (numpy lstsq, relative cut EXCITATION_RTOL): directions no move excites keep E_g = 0."""
    K = np.asarray(rotation_sensor_rad, dtype=float)
    G = np.asarray(gyro_integral_sensor_rad, dtype=float)
    if K.ndim != 2 or K.shape[1] != 3 or K.shape[0] < 1 or not np.all(np.isfinite(K)):
        raise bad("fit_gyro", "rotation_sensor_rad", rotation_sensor_rad, "a finite (N, 3) array [rad]")
    if G.shape != K.shape or not np.all(np.isfinite(G)):
        raise bad("fit_gyro", "gyro_integral_sensor_rad", gyro_integral_sensor_rad, f"a finite {K.shape} array [rad]")
    Et, _, rank, _ = np.linalg.lstsq(K, G - K, rcond=EXCITATION_RTOL)
    M = np.eye(3) + Et.T
    res = G - K @ M.T
    return GyroFit(M, int(rank), float(np.sqrt(np.mean(res ** 2))), float(np.linalg.norm(K, axis=1).max()),
                   int(K.shape[0]))

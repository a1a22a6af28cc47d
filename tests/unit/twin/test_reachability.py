"""The LOS floor (twin/evaluation/reachability.py) against closed forms and a second implementation."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from controllers.core.rotations import R_body_from_chassis
from twin.evaluation.reachability import desired_elevation_chassis_rad, los_floor, outside_angle_rad
from twin.plant import frames


def _wxyz(R):
    return frames.quat_wxyz_from_R(np.asarray(R))


def test_elevation_of_a_known_axis_in_a_rolled_chassis():
    """Chassis rolled by r about its forward axis, desired axis level at azimuth 90 deg (to the right): in the
    chassis the axis rises by r above its horizontal plane (closed form: elevation = r)."""
    for r_deg in (-15.0, 0.0, 7.0, 30.0):
        R_ned_ch = Rotation.from_euler("ZYX", [0.0, 0.0, math.radians(r_deg)]).as_matrix()
        R_world_ch = frames.R_ned_from_frd(R_ned_ch)  # the same conversion both ways (an involution)
        R_des = Rotation.from_euler("ZYX", [math.pi / 2, 0.0, 0.0]).as_matrix()
        el = desired_elevation_chassis_rad(_wxyz(R_world_ch)[None], _wxyz(R_des)[None])[0]
        # rolling right-wing-down (positive roll) lowers the right side: the level axis to the right is above the
        # chassis' plane by the roll angle
        assert math.degrees(el) == pytest.approx(r_deg, abs=1e-9)


def test_elevation_equals_the_gimbal_tilt_that_points_there():
    """A second implementation: point the camera with R_body_from_chassis(pan, tilt) from a random chassis; the
    desired axis = that optical axis has elevation = tilt."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        R_ned_ch = Rotation.random(random_state=rng).as_matrix()
        pan, tilt = rng.uniform(-3, 3), rng.uniform(-1.5, 1.5)
        R_ned_cam = R_ned_ch @ R_body_from_chassis(pan, tilt).T
        el = desired_elevation_chassis_rad(_wxyz(frames.R_ned_from_frd(R_ned_ch))[None], _wxyz(R_ned_cam)[None])[0]
        assert el == pytest.approx(tilt, abs=1e-9)


def test_outside_angle_and_floor_statistics():
    lo, hi = math.radians(-90), math.radians(20)
    el = np.radians([0.0, 20.0, 25.0, -95.0, 30.0])
    assert np.degrees(outside_angle_rad(el, lo, hi)) == pytest.approx([0, 0, 5, 5, 10])
    n = 5
    fine = {"t_s": np.arange(n, dtype=float),
            "chassis_quat_world_wxyz": np.tile(_wxyz(frames.R_ned_from_frd(np.eye(3))), (n, 1)),
            "desired_quat_ned_wxyz": np.array([_wxyz(Rotation.from_euler("ZYX", [0, math.radians(p), 0]).as_matrix())
                                               for p in (0.0, 10.0, 25.0, 30.0, 30.0)])}
    f = los_floor(fine, lo, hi, t_from_s=1.0)  # samples 1..4: 0, 5, 10, 10 deg outside
    assert f["max"] == pytest.approx(10.0)
    assert f["rms"] == pytest.approx(math.sqrt((0 + 25 + 100 + 100) / 4))
    assert f["fraction_outside"] == pytest.approx(0.75)
    assert los_floor(fine, lo, hi, t_from_s=10.0) is None

"""The cascade stack (beyond the thesis, sec. 8.2): settings, the pan-axis projection, and the twin."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from controllers.stacks.cascade import (CascadeSettings, CascadeStack, CascadeStackConfig, axis_rates_from_gyro,
                                 pan_axis_in_sensor)
from controllers.core.rotations import R_SENSOR_FROM_BODY
from twin.run import run

AXIS_TOL = 1e-12          # float round-off of a unit vector
BOAT_PITCH_RAD = math.radians(-5.0)   # scenarios/boat.toml [desired]


def test_settings_are_validated():
    for kw, field in ((dict(outer_gain_1_s=0.0), "outer_gain_1_s"), (dict(outer_ti_s=-1.0), "outer_ti_s"),
                      (dict(rate_gain=float("nan")), "rate_gain"), (dict(rate_gain=2.0), "rate_gain"),
                      (dict(rate_limit_rad_s=math.radians(300.0)), "rate_limit_rad_s"),
                      (dict(limit_gain_1_s=0.0), "limit_gain_1_s")):
        with pytest.raises(ValueError, match=f"CascadeSettings.{field}"):
            CascadeSettings(**kw)
    with pytest.raises(ValueError, match="CascadeStackConfig.cascade"):
        CascadeStackConfig(cascade=3.0)
    CascadeSettings(outer_ti_s=math.inf)          # inf = no outer integral is allowed


@pytest.mark.parametrize("tilt_deg", [-90.0, -45.0, -5.0, 0.0, 12.0, 20.0])
@pytest.mark.parametrize("pan_deg", [0.0, 73.0])
def test_pan_axis_projection_matches_an_independent_rotation(tilt_deg, pan_deg):
    """Oracle: scipy. The camera's FRD attitude relative to the chassis is intrinsic z(pan) then y(tilt)
    (eq. 4.5 with (0, tilt, pan)); the chassis' down axis e_z in body coordinates is R^T e_z."""
    R_chassis_from_body = Rotation.from_euler("ZY", [pan_deg, tilt_deg], degrees=True).as_matrix()
    down_body = R_chassis_from_body.T @ np.array([0.0, 0.0, 1.0])
    down_sensor = R_SENSOR_FROM_BODY @ down_body
    np.testing.assert_allclose(pan_axis_in_sensor(math.radians(tilt_deg)), down_sensor, atol=AXIS_TOL)


@pytest.mark.parametrize("tilt_deg", [-60.0, 0.0, 15.0])
def test_axis_rates_are_the_joint_rates_of_a_camera_on_a_still_base(tilt_deg):
    """Oracle: the camera turns by pan_dot about the chassis' down axis and tilt_dot about its right axis;
    scipy differentiates the attitude numerically and the gyro reads the body rate in sensor coordinates."""
    pan_dot, tilt_dot, dt = 0.3, -0.2, 1e-6
    att = lambda t: Rotation.from_euler("ZY", [0.1 + pan_dot * t, math.radians(tilt_deg) + tilt_dot * t])  # noqa
    w_body = (att(0.0).inv() * att(dt)).as_rotvec() / dt   # body-frame rate (FRD)
    gx, gy, gz = R_SENSOR_FROM_BODY @ w_body
    pan_rate, tilt_rate = axis_rates_from_gyro(gx, gy, gz, math.radians(tilt_deg))
    assert pan_rate == pytest.approx(pan_dot, abs=1e-6)
    assert tilt_rate == pytest.approx(tilt_dot, abs=1e-6)


def _cascade(pitch_rad: float = 0.0) -> CascadeStack:
    return CascadeStack(CascadeStackConfig(desired_pitch_rad=pitch_rad))


def test_shakespear_beats_the_thesis_stack():
    base = run("shakespear", "thesis", duration_s=20.0, seed=0).metrics
    m = run("shakespear", controller=_cascade(), duration_s=20.0, seed=0).metrics
    # measured: thesis 8.96 dB (LOS rms 1.80 deg), thesis-ff 16.6 dB, cascade (g = 0.5) 16.2 dB
    assert m["attenuation_db"] > base["attenuation_db"] + 6.0
    assert m["pan"]["lost_steps"] == 0 and m["tilt"]["lost_steps"] == 0


def test_boat_is_no_worse_than_the_thesis_stack_and_does_not_drift():
    """Boat LOS error is the estimator's pitch error (measured 0.68 deg rms, sea-state-4 lever-arm
    accelerations): no loop on the eq. 5.1 references beats it, so the cascade ties the thesis here.
    measured 30 s: thesis 6.96 dB / 0.679 deg, cascade 6.91 dB / 0.683 deg; 60 s: 7.62 vs 7.59 dB;
    300 s: thesis 7.07 dB / 0.702 deg, cascade 7.09 dB / 0.700 deg (a pure gyro rate servo drifts to 4.3 deg
    at 600 s). The 150 s run here keeps the file fast."""
    base = run("boat", "thesis", duration_s=30.0, seed=0).metrics
    m = run("boat", controller=_cascade(BOAT_PITCH_RAD), duration_s=30.0, seed=0).metrics
    assert m["attenuation_db"] > base["attenuation_db"] - 0.2
    long = run("boat", controller=_cascade(BOAT_PITCH_RAD), duration_s=150.0, seed=0).metrics
    assert long["los_error_deg"]["rms"] < 1.5
    assert long["los_error_deg"]["rms"] < 1.1 * m["los_error_deg"]["rms"]   # no growth with time


def test_never_nan_and_bit_identical():
    a = run("shakespear", controller=_cascade(), duration_s=6.0, seed=3)
    b = run("shakespear", controller=_cascade(), duration_s=6.0, seed=3)
    for k in ("pan_cmd_rad_s", "tilt_cmd_rad_s"):
        assert np.isfinite(a.ticks[k]).all()
        np.testing.assert_array_equal(a.ticks[k], b.ticks[k])


def test_robot_arm_drives_into_the_tilt_limit_without_losing_steps():
    """The arm turns the camera past +20 deg tilt at ~19 s (eq. 3.2): without the end-stop bound the rate
    integrator wound up against the stop (measured: 1008 lost tilt steps, LOS 12.9 deg rms at 40 s).
    measured 25 s: thesis 22.98 dB, cascade 25.00 dB; 40 s: thesis 23.16, thesis-ff 25.76, cascade 25.99 dB."""
    base = run("robot-arm", "thesis", duration_s=25.0, seed=0).metrics
    m = run("robot-arm", controller=_cascade(), duration_s=25.0, seed=0).metrics
    assert m["tilt"]["lost_steps"] == 0 and m["pan"]["lost_steps"] == 0
    assert m["attenuation_db"] > base["attenuation_db"]


def test_no_limit_cycle_after_a_large_start_up_correction_on_the_fitted_tilt():
    """A 15 deg tilt correction at start-up on boat-abeam (the camera starts at +10 deg, desired -5 deg). The
    fitted camera's tilt profile (AMAX 5 rad/s^2) follows the command slower than the rate integrator moves it:
    unscheduled, the loop falls into a limit cycle and loses steps (measured: -4.6 dB, 312 lost steps, 30 s);
    scheduled by the drive's AMAX (CascadeSettings.accel_fraction) it settles (24.5 dB vs the thesis' 23.6). (Those
    dB were against a held camera that started at +10 deg; the baseline now starts on the desired axis, which lowers
    all three by the same amount: the comparisons asserted are unchanged.)"""
    o = {"initial_tilt_rad": math.radians(10.0)}
    base = run("boat-abeam", "thesis", duration_s=30.0, seed=0, overrides=o).metrics
    m = run("boat-abeam", "thesis-cascade", duration_s=30.0, seed=0, overrides=o).metrics
    assert m["tilt"]["lost_steps"] == 0 and m["pan"]["lost_steps"] == 0
    assert m["attenuation_db"] > base["attenuation_db"]
    bad = run("boat-abeam", "thesis-cascade", duration_s=30.0, seed=0,
              overrides={**o, "controller.cascade.drive_amax_rad_s2": [math.inf, math.inf]}).metrics
    assert bad["tilt"]["lost_steps"] > 0 and bad["attenuation_db"] < base["attenuation_db"] - 10.0

"""The predictive stack's power-on self-calibration on the twin (controllers/calibration/, twin/run.py).

On the still scenario (base at rest, level ahead) the absolute line of sight after the calibration is checked
against the issue's target (<= 0.1 deg RMS; seed 0 measured 0.025 deg over 30 s, the uncalibrated stack 0.67 deg),
the fit against the unit the twin drew for the seed (twin/sensors/imu.py: offset, sensitivity and cross-axis
terms, the gyro's bias), and the bookkeeping: the still phase is added before the scenario and the statistics
window starts after it, metrics.json and the diagnostics carry the calibration.
"""
from __future__ import annotations

import numpy as np
import pytest

import twin.run as tr
from twin.sensors.imu import Mpu6050, Mpu6050Params

MG = 1e-3 * 9.80665


@pytest.fixture(scope="module")
def still_runs():
    cal = tr.run("still", "predictive", duration_s=8.0, seed=0, baseline=False)
    nocal = tr.run("still", "predictive", duration_s=8.0, seed=0, baseline=False,
                   overrides={"controller.calibration.enabled": False})
    return cal, nocal


def test_the_absolute_line_of_sight_after_calibration(still_runs):
    cal, nocal = still_runs
    los = cal.metrics["los_error_deg"]["rms"]
    assert los <= 0.1
    # without it the accelerometer's offset and cross-axis terms remain (the issue's ~0.6 deg)
    assert nocal.metrics["los_error_deg"]["rms"] > 5.0 * los


def test_the_fit_is_the_unit_the_twin_drew(still_runs):
    """The twin's MPU-6050 for seed 0 (Mpu6050(params, seed) draws it from the seed, as the twin's ImuPart does):
    at the operating pose (level, f = (g, 0, 0)) the corrected reading must be gravity; offset and X-column terms
    within 4 of their reported sigmas; the gyro bias within 0.005 deg/s (noise 0.005 deg/s/sqrt(Hz) over ~12 s
    of dwells, plus the bias walk)."""
    rep = still_runs[0].metrics["calibration"]
    u = Mpu6050(Mpu6050Params(), seed=0).unit
    M = np.diag(1.0 + np.array(u.accel_scale_error)) @ (np.eye(3) + np.array(u.accel_cross_axis))
    b = np.array(u.accel_bias_m_s2)
    assert rep["applied"] and rep["rank"] == rep["free_terms"] == 11
    off = np.array(rep["accel_offset_mg"]) * MG
    sig = np.array(rep["accel_offset_sigma_mg"]) * MG
    assert np.all(np.abs(off - b) < 4 * sig)
    # the reading at tilt 0 (X_s up) as the fit predicts it vs the true unit: b + M (g, 0, 0)
    g = 9.81                                            # the twin's gravity (twin/plant/model.py)
    E_x = np.array([rep["accel_scale_error"][0], rep["accel_cross_axis"][1][0], rep["accel_cross_axis"][2][0]])
    fitted = off + (np.array([1.0, 0.0, 0.0]) + E_x) * 9.80665
    assert np.all(np.abs(fitted - (b + M[:, 0] * g)) < 0.5 * MG)
    np.testing.assert_allclose(rep["gyro_bias_dps"], np.degrees(u.gyro_bias_rad_s), atol=0.005)
    # the gyro's sensitivity matrix (controllers/calibration/gyro.py) against the unit's drawn scale and
    # cross-axis errors (twin/sensors/imu.py: g = b + diag(1 + s) (I + C) w): within 1e-3 per entry, a tenth of
    # the drawn errors, 0.06 deg over a 60 deg excursion
    g = rep["gyro_sensitivity"]
    Mg = np.diag(1.0 + np.array(u.gyro_scale_error)) @ (np.eye(3) + np.array(u.gyro_cross_axis))
    E = np.array([[g["scale_error"][i] if i == j else g["cross_axis"][i][j] for j in range(3)] for i in range(3)])
    assert g["applied"] and g["rank"] == 3 and np.abs(Mg - np.eye(3)).max() > 5e-3
    np.testing.assert_allclose(E, Mg - np.eye(3), atol=1e-3)
    assert 0.1 < rep["residual_mg"] < 1.0                # noise-level residual, not zero


def test_the_still_phase_comes_before_the_scenario_and_is_reported(still_runs):
    cal, nocal = still_runs
    m, d = cal.metrics, cal.metrics["calibration"]
    assert d["still_s"] == d["duration_s"] > 10.0 and d["sweep_end_s"] <= d["duration_s"] + 1e-9
    assert m["duration_s"] == 8.0 and cal.ticks["t_s"][-1] == pytest.approx(8.0 + d["still_s"], abs=0.06)
    assert m["transient_s"] >= d["still_s"]               # the window starts after the calibration
    t, calibrating = cal.ticks["t_s"], cal.diagnostics["calibrating"]
    assert np.all(calibrating[t < d["duration_s"] - 0.1] == 1.0) and np.all(calibrating[t > d["duration_s"] + 0.1] == 0)
    res = cal.diagnostics["calibration_residual_mg"]
    assert res[np.isfinite(res)] == pytest.approx([d["residual_mg"]])
    assert "calibration" not in nocal.metrics or nocal.metrics["calibration"]["still_s"] == 0.0
    assert nocal.metrics["duration_s"] == 8.0
    assert cal.metrics["pan"]["lost_steps"] == 0 and cal.metrics["tilt"]["lost_steps"] == 0


def test_a_scenario_can_withhold_the_still_phase(tmp_path):
    """[calibration] still_s = 0: nothing is added; the sweep then runs inside the scenario's own time (not
    finished in 2 s here) and the statistics window still starts after its duration."""
    p = tmp_path / "s.toml"
    p.write_text('duration_s = 2.0\n[base]\nkind = "still"\n[calibration]\nstill_s = 0.0\n')
    r = tr.run(p, "predictive", seed=0, baseline=False)
    assert r.metrics["duration_s"] == 2.0 and r.metrics["calibration"]["still_s"] == 0.0
    assert r.metrics["calibration"]["applied"] is False and r.ticks["t_s"][-1] < 2.0
    assert r.metrics["transient_s"] >= r.metrics["calibration"]["duration_s"] and r.metrics["los_error_deg"] is None

"""controllers/core/health.py: the temperature monitor, the thermal fit, the residual monitor and a warm start's
IMU bridge, each on a signal whose right answer is known in closed form."""
from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.core import health
from controllers.core.interface import ImuChunk
from controllers.core.validation import ParameterError

H = 0.002


def _chunk(k0: int, n: int, temp_c: float = math.nan) -> ImuChunk:
    t = H * np.arange(k0, k0 + n)
    return ImuChunk(t, np.c_[0.1 * t, -0.2 * t, 0.05 + 0 * t], np.c_[9.7 + 0.01 * t, 0.3 + 0 * t, -0.1 + 0 * t],
                    temp_c)


def test_the_temperature_monitor_removes_tempco_times_the_change_since_power_on_and_flags_beyond_1_c():
    c = (1e-4, -2e-4, 3e-5)
    m = health.TemperatureMonitor(c)
    first = m.correct(_chunk(0, 25, 25.0))                    # the reference reading: no change yet
    np.testing.assert_array_equal(first.gyro_rad_s, _chunk(0, 25).gyro_rad_s)
    assert not m.flag
    warm = m.correct(_chunk(25, 25, 27.5))
    np.testing.assert_allclose(warm.gyro_rad_s, _chunk(25, 25).gyro_rad_s - 2.5 * np.asarray(c), atol=1e-15)
    np.testing.assert_array_equal(warm.accel_m_s2, _chunk(25, 25).accel_m_s2)
    assert m.flag and warm.temperature_c == 27.5
    m.correct(_chunk(50, 25))                                 # no reading: unchanged, the flag holds
    assert m.flag
    assert not (m.correct(_chunk(75, 25, 25.95)), m.flag)[1]  # within 1 C again
    assert (m.correct(_chunk(100, 25, 26.05)), m.flag)[1]      # just beyond
    flag_only = health.TemperatureMonitor()
    out = flag_only.correct(_chunk(0, 5, 20.0)), flag_only.correct(_chunk(5, 5, 30.0))
    assert flag_only.flag and np.array_equal(out[1].gyro_rad_s, _chunk(5, 5).gyro_rad_s)
    with pytest.raises(ParameterError, match="tempco_sensor_rad_s_per_c"):
        health.TemperatureMonitor((0.0, math.nan, 0.0))


def test_the_thermal_fit_is_the_least_squares_slope():
    rng = np.random.default_rng(1)
    temp = np.linspace(20.0, 30.0, 200)
    slope = np.array([3e-4, -1e-4, 5e-5])
    g = 0.01 + temp[:, None] * slope + rng.normal(0.0, 1e-4, (200, 3))
    oracle = np.array([np.polyfit(temp, g[:, i], 1)[0] for i in range(3)])    # numpy's own fit
    np.testing.assert_allclose(health.fit_gyro_tempco(temp, g), oracle, rtol=1e-9, atol=1e-15)
    with pytest.raises(ParameterError, match="at least 3 finite readings at different temperatures"):
        health.fit_gyro_tempco(np.full(10, 25.0), g[:10])


def test_the_residual_monitor_ignores_its_own_noise_and_flags_a_6_sigma_departure():
    rng = np.random.default_rng(2)
    m = health.ResidualMonitor(0.05)
    sigma = math.radians(0.02)
    flags = [m.update({"pan": float(x), "tilt": 0.0}) for x in np.clip(rng.normal(0, sigma, 2000), -4 * sigma,
                                                                         4 * sigma)]
    assert not any(flags)
    assert math.sqrt(m.ms["pan"]) == pytest.approx(sigma, rel=0.2)
    ms = m.ms["pan"]
    assert m.update({"pan": 7 * sigma, "tilt": 0.0})           # beyond 6 sigma
    assert m.ms["pan"] == ms                                   # a flagged residual does not teach the RMS
    assert not m.update({"pan": 5 * sigma, "tilt": math.nan})
    fresh = health.ResidualMonitor(0.05)                       # nothing flagged while it learns (2 s)
    assert not any(fresh.update({"pan": 1.0, "tilt": 1.0}) for _ in range(40))


def test_a_resumed_guard_bridges_the_downtime_to_the_retained_sample():
    g = health.ImuGuard()
    g.filter(_chunk(0, 25))
    last = g.last_good
    restarted = health.ImuGuard()
    restarted.resume(last)
    out = restarted.filter(_chunk(40, 25))                     # samples 25 .. 39 lost in the downtime
    assert restarted.flags["health_imu_gap"] and restarted.filled == 15
    ref = _chunk(25, 40)
    np.testing.assert_allclose(out.t_s, ref.t_s, atol=1e-12)
    np.testing.assert_allclose(out.gyro_rad_s, ref.gyro_rad_s, atol=1e-12)   # the exact line of the ramp
    cold = health.ImuGuard()
    assert len(cold.filter(_chunk(40, 25))) == 25 and cold.filled == 0
    cold.resume(np.full(7, np.nan))                            # a non-finite record is not resumed
    assert cold.last_good is not None and np.isfinite(cold.last_good).all()

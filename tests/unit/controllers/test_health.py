"""controllers/core/health.py: each guard on a signal whose right answer is known in closed form."""
from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.core import health
from controllers.core.interface import EncoderReading, ImuChunk

H = 0.002
FS = math.radians(250.0) * 32767 / 32768


def _chunk(k0: int, n: int, rate=lambda t: np.c_[0.1 * t, -0.2 * t, 0.05 + 0 * t]) -> ImuChunk:
    """Samples k0 .. k0+n-1 of a linear gyro ramp (exactly interpolable) and gravity plus a little tilt."""
    t = H * np.arange(k0, k0 + n)
    a = np.c_[9.7 + 0.01 * t, 0.3 + 0.02 * t, -0.1 + 0 * t]
    return ImuChunk(t, rate(t), a)


def test_a_gap_is_bridged_by_the_straight_line_on_the_sample_grid():
    g = health.ImuGuard()
    g.filter(_chunk(0, 25))
    out = g.filter(_chunk(40, 25))                 # samples 25 .. 39 lost
    assert g.flags["health_imu_gap"] and g.filled == 15
    ref = _chunk(25, 40)
    np.testing.assert_allclose(out.t_s, ref.t_s, atol=1e-12)
    np.testing.assert_allclose(out.gyro_rad_s, ref.gyro_rad_s, atol=1e-12)
    np.testing.assert_allclose(out.accel_m_s2, ref.accel_m_s2, atol=1e-12)
    g.filter(_chunk(65, 25))
    assert not g.flags["health_imu_gap"] and g.filled == 0


def test_stuck_samples_are_dropped_and_bridged():
    g = health.ImuGuard()
    g.filter(_chunk(0, 25))
    c = _chunk(25, 25)
    gy, ac = c.gyro_rad_s.copy(), c.accel_m_s2.copy()
    gy[5:10], ac[5:10] = gy[4], ac[4]              # samples 30..34 repeat sample 29
    out = g.filter(ImuChunk(c.t_s, gy, ac))
    assert g.flags["health_imu_stuck"] and g.filled == 5
    np.testing.assert_allclose(out.gyro_rad_s, c.gyro_rad_s, atol=1e-12)   # the ramp restored
    z = g.filter(ImuChunk(_chunk(50, 3).t_s, np.zeros((3, 3)), np.zeros((3, 3))))
    assert g.flags["health_imu_stuck"] and len(z) == 0


def test_saturated_axes_and_shocked_accelerations_hold_the_last_good():
    g = health.ImuGuard()
    g.filter(_chunk(0, 25))
    c = _chunk(25, 10)
    gy, ac = c.gyro_rad_s.copy(), c.accel_m_s2.copy()
    gy[3:6, 1] = FS                                # axis Y_s rails
    ac[3:5, 0] += 3 * 9.80665                      # a 3 g kick
    out = g.filter(ImuChunk(c.t_s, gy, ac))
    assert g.flags["health_gyro_saturated"] and g.flags["health_accel_shock"]
    np.testing.assert_array_equal(out.gyro_rad_s[3:6, 1], gy[2, 1])
    np.testing.assert_array_equal(out.gyro_rad_s[3:6, [0, 2]], gy[3:6, [0, 2]])
    np.testing.assert_array_equal(out.accel_m_s2[3:5], np.tile(ac[2], (2, 1)))


@pytest.mark.parametrize("excess", [0.999, 1.001, 3.0])
def test_a_shock_alone_is_held_and_a_sample_inside_the_band_passes(excess):
    """|f| = g + excess * accel_shock_m_s2 along X_s, no gyro event in the chunk (the whole-chunk shortcut decides)."""
    g = health.ImuGuard()
    g.filter(_chunk(0, 25))
    c = _chunk(25, 10)
    ac = c.accel_m_s2.copy()
    s = health.HealthSettings()
    ac[4] = (s.gravity_m_s2 + excess * s.accel_shock_m_s2, 0.0, 0.0)
    out = g.filter(ImuChunk(c.t_s, c.gyro_rad_s, ac))
    shocked = excess > 1.0
    assert g.flags["health_accel_shock"] is shocked and not g.flags["health_gyro_saturated"]
    np.testing.assert_array_equal(out.accel_m_s2[4], ac[3] if shocked else ac[4])
    np.testing.assert_array_equal(np.delete(out.accel_m_s2, 4, axis=0), np.delete(ac, 4, axis=0))
    np.testing.assert_array_equal(out.gyro_rad_s, c.gyro_rad_s)


def test_encoder_gate_spike_missing_and_persistence():
    s = health.HealthSettings()
    e = health.EncoderGuard(s)
    r = lambda p, t: EncoderReading(p, t, 0.0)  # noqa: E731
    out, m = e.filter(r(0.1, 0.2), {"pan": math.nan, "tilt": math.nan})
    assert m == {"pan": True, "tilt": True}
    out, m = e.filter(r(0.1, 0.2 + math.radians(22.5)), {"pan": 0.1, "tilt": 0.2})
    assert out.tilt_rad == 0.2 and not m["tilt"] and e.flags["health_encoder_rejected"]
    out, m = e.filter(r(0.1, 0.2 + math.radians(2.9)), {"pan": 0.1, "tilt": 0.2})
    assert m["tilt"] and not e.flags["health_encoder_rejected"]           # inside the 3 deg gate
    out, m = e.filter(r(math.nan, 0.25), {"pan": 0.11, "tilt": 0.25})
    assert out.pan_rad == 0.11 and e.flags["health_encoder_missing"]
    out, m = e.filter(r(0.5, 0.25), {"pan": 0.12, "tilt": 0.25})        # after a gap: taken as it is
    assert out.pan_rad == 0.5 and m["pan"]
    far = 0.25 + math.radians(10.0)
    for k in range(s.persist_ticks - 1):
        out, m = e.filter(r(0.5, far), {"pan": 0.5, "tilt": 0.25})
        assert not m["tilt"] and not e.flags["health_drive_mismatch"]
    out, m = e.filter(r(0.5, far), {"pan": 0.5, "tilt": 0.25})
    assert m["tilt"] and out.tilt_rad == far and e.flags["health_drive_mismatch"]


def test_pan_is_compared_modulo_a_turn():
    e = health.EncoderGuard()
    e.filter(EncoderReading(math.pi - 0.01, 0.0, 0.0), {"pan": math.nan, "tilt": math.nan})
    out, m = e.filter(EncoderReading(-math.pi + 0.01, 0.0, 0.0), {"pan": math.pi - 0.005, "tilt": 0.0},
                      wrap={"pan": True})
    assert m["pan"]                                                       # 0.015 rad across the wrap


@pytest.mark.parametrize("w_z", [0.0, 1.0, -3.0, 6.0])
def test_slew_bounds_keep_the_camera_in_range_and_contain_zero(w_z):
    L = math.radians(200.0)
    (lo, hi), _ = health.slew_bounds((0.0, w_z), L)
    assert lo <= 0.0 <= hi
    for u in np.linspace(lo, hi, 11):
        assert abs(w_z + u) <= max(L, abs(w_z)) + 1e-12                   # never adds to the camera's rate
    if abs(w_z) <= L:
        assert abs(w_z + lo) == pytest.approx(L) and abs(w_z + hi) == pytest.approx(L)


def test_retained_heading_adds_the_pan_turned_since():
    r = health.RetainedState()
    assert not r.valid
    r.store((0.01, 0.0, -0.02), 0.1, -0.05, 0.3, math.pi - 0.1)
    assert r.valid
    assert r.heading_now(-math.pi + 0.1) == pytest.approx(0.5)            # +0.2 rad across the wrap
    r.store((math.nan, 0, 0), 0, 0, 0, 0)                                 # non-finite: not stored
    assert r.yaw_rad == 0.3

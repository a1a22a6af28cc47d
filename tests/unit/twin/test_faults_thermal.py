"""TEMP_OUT, the temperature ramp's effect on it, the factory thermal calibration and the [[faults]] round trip."""
from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.core.interface import EncoderReading, ImuChunk
from twin.faults.catalogue import fault_from_table, fault_kinds, fault_to_table, make_fault
from twin.faults.inject import FaultInjector
from twin.faults.thermal import thermal_calibration
from twin.loop.twin import TwinConfig
from twin.sensors.imu import TEMP_LSB_PER_C, TEMP_OFFSET_C, Mpu6050


def test_temp_out_is_the_register_of_rm_mpu_6000a_4_18():
    from dataclasses import replace
    imu = Mpu6050(replace(TwinConfig().imu, temperature_c=30.0), seed=0)
    imu.process(np.arange(10) / 1000.0, np.zeros((10, 3)), np.tile([9.80665, 0, 0], (10, 1)))
    counts = (imu.temp_out_c - TEMP_OFFSET_C) * TEMP_LSB_PER_C
    assert counts == pytest.approx(round((30.0 - 36.53) * 340.0), abs=1e-9)       # -2220 LSB
    assert abs(imu.temp_out_c - 30.0) <= 0.5 / 340.0


def test_a_temperature_ramp_shows_in_temp_out_as_its_triangle():
    p = TwinConfig().imu
    unit = Mpu6050(p, seed=0).unit
    f = make_fault("imu_temperature_ramp", start_s=1.0, duration_s=4.0, rate_c_per_s=2.0)
    inj = FaultInjector([f], 0, imu_params=p, imu_unit=unit, physics_dt_s=0.001)
    for t, d_t in ((0.5, 0.0), (2.0, 2.0), (3.0, 4.0), (4.5, 1.0), (5.5, 0.0)):
        c = ImuChunk(np.array([t]), np.zeros((1, 3)), np.tile([9.80665, 0, 0], (1, 1)), 25.0)
        assert inj.imu(c, t).temperature_c == pytest.approx(25.0 + d_t, abs=0.5 / 340.0)
    assert math.isnan(inj.imu(ImuChunk.empty(), 6.0).temperature_c)      # nothing read, nothing invented


@pytest.mark.parametrize("seed", [0, 3])
def test_the_thermal_calibration_finds_the_units_drawn_coefficient_from_its_readings(seed):
    unit = Mpu6050(TwinConfig().imu, seed=seed).unit         # the unit Twin(..., seed) draws
    fitted = np.asarray(thermal_calibration(seed=seed))
    # noise: 0.005 deg/s/rtHz over 50 ms means and a 10 C sweep resolve ~1e-4 deg/s/C; the unit's sigma is 0.02
    np.testing.assert_allclose(fitted, unit.gyro_bias_tempco_rad_s_per_c, atol=math.radians(5e-4))


@pytest.mark.parametrize("kind", fault_kinds())
def test_every_fault_round_trips_through_its_table_in_user_units(kind):
    f = make_fault(kind, start_s=12.3)
    assert fault_from_table(fault_to_table(f)) == f


def test_a_non_default_fault_is_written_in_the_users_degrees():
    t = fault_to_table(fault_from_table({"kind": "encoder_spike", "start_s": 2.0, "magnitude_deg": -60.0}))
    assert t["magnitude_deg"] == -60.0 and t["axis"] == "tilt" and "magnitude_rad" not in t   # not -59.99999999999999
    t = fault_to_table(fault_from_table({"kind": "imu_accel_shock", "peak_g": 3.3}))
    assert t["peak_g"] == 3.3                                                        # not 3.3000000000000003
    t = fault_to_table(make_fault("imu_bias_step"))
    assert t["gyro_bias_dps"] == [1.0, 1.0, 1.0]


def test_a_restart_keeps_the_fifo_by_default_and_loses_it_when_reset():
    p = TwinConfig().imu
    unit = Mpu6050(p, seed=0).unit

    def chunk(t0):                        # one 50 ms tick of 500 Hz samples
        t = t0 + 0.002 * np.arange(1, 26)
        return ImuChunk(t, np.zeros((25, 3)) + 0.01, np.tile([9.80665, 0, 0], (25, 1)), 25.0)
    for fifo, expect in (("kept", 85), ("reset", 25)):
        f = make_fault("mcpu_restart", start_s=1.0, duration_s=0.2, fifo=fifo)
        inj = FaultInjector([f], 0, imu_params=p, imu_unit=unit, physics_dt_s=0.001)
        for t in (0.95, 1.0, 1.05, 1.1, 1.15):
            out = inj.imu(chunk(t - 0.05), t)
            assert len(out) == (25 if t < 1.0 else 0)
        after = inj.imu(chunk(1.15), 1.2)
        assert len(after) == expect                       # the FIFO's 1024 bytes: the newest 85 frames
        np.testing.assert_allclose(after.t_s[-1], 1.2)
        assert inj.encoders(EncoderReading(0.1, 0.2, 1.2), 1.2).pan_rad == 0.1

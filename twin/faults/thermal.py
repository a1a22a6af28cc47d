"""The factory's thermal calibration of a unit's gyro: the twin's MPU-6050 (the same unit a run with this seed
draws) at rest in a climate chamber while its temperature sweeps, its gyro registers averaged per 50 ms and fitted
against TEMP_OUT (controllers.core.health.fit_gyro_tempco; PX4's thermal calibration does the same on a board
warming up). Only the sensor's readings go into the fit, never the unit's drawn coefficients. The result is the
``controller.predictive.gyro_tempco_sensor_rad_s_per_c`` of a calibrated camera (docs/faults.md)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from controllers.core.health import fit_gyro_tempco
from controllers.core.validation import ParameterError

#: the sweep: 20 -> 30 C at 0.5 C/s (assumption: a chamber's ramp; 10 C spans 10 x the 1 C alarm of the monitor)
SWEEP_START_C, SWEEP_RATE_C_PER_S, SWEEP_S, READ_S = 20.0, 0.5, 20.0, 0.05
G0_M_S2 = 9.80665


def thermal_calibration(imu_params=None, seed: int = 0) -> tuple[float, float, float]:
    """The fitted gyro bias tempco (X_s, Y_s, Z_s) [rad/s per C] of the unit of ``seed`` (twin/sensors/imu.py
    Mpu6050(params, seed): the IMU of ``Twin(..., seed)``), level and still (X_s up) in the chamber."""
    from twin.loop.twin import TwinConfig
    from twin.sensors.imu import Mpu6050
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError(f"thermal_calibration seed = {seed!r} is not allowed; expected an integer >= 0")
    p = replace(imu_params if imu_params is not None else TwinConfig().imu, temperature_c=SWEEP_START_C,
                temperature_ramp_c_per_s=SWEEP_RATE_C_PER_S)
    imu = Mpu6050(p, seed=int(seed))
    n = round(READ_S * p.input_rate_hz)
    still = np.zeros((n, 3))
    gravity = np.tile([G0_M_S2, 0.0, 0.0], (n, 1))          # specific force at rest, X_s up
    temps, means = [], []
    for k in range(round(SWEEP_S / READ_S)):
        t = (np.arange(n) + k * n) / p.input_rate_hz
        _, g, _ = imu.process(t, still, gravity)
        temps.append(imu.temp_out_c)
        means.append(g.mean(axis=0))
    return tuple(float(v) for v in fit_gyro_tempco(temps, means))

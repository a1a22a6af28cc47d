"""The MPU-6050 model's compiled per-sample arithmetic (twin/sensors/imu_compiled.py) against its numpy path: every
register, SI value and error part bit for bit, for every DLPF setting (CFG 0 is the 8 kHz multirate path), with the
noise on and off, chunked as the loop chunks it and at odd sizes, through a saturating shock."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from twin.sensors.imu import Mpu6050, Mpu6050Params


def _signals(n: int, rng) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n) * 1e-3
    g = 0.5 * np.sin(2 * np.pi * np.outer(t, [0.3, 1.1, 4.0])) + 1e-3 * rng.standard_normal((n, 3))
    a = np.array([0.3, -0.2, -9.7]) + 2.0 * np.sin(2 * np.pi * np.outer(t, [0.7, 2.0, 9.0]))
    g[400:420] += 6.0        # a gyro shock beyond +-250 deg/s: the clip at the ADC's headroom
    a[600:610, 2] -= 60.0    # a slam beyond +-2 g
    return g, a


def _run(params, compiled: bool, sizes, g, a, input_rate_hz: float):
    imu = Mpu6050(params, seed=11, compiled=compiled)
    out, i = [], 0
    dt = 1.0 / input_rate_hz
    for m in sizes:
        t = (i + np.arange(m)) * dt
        b = imu.process_batch(t, g[i:i + m], a[i:i + m])
        out.append(np.concatenate([np.asarray(x, dtype=float).reshape(len(b.t_s), -1) for x in b], axis=1))
        i += m
    return np.concatenate(out), imu


@pytest.mark.parametrize("cfg", [0, 1, 3, 6])
@pytest.mark.parametrize("noise", [True, False])
def test_compiled_imu_is_bit_identical_to_numpy(cfg, noise):
    p = Mpu6050Params(dlpf_cfg=cfg, input_rate_hz=8000.0 if cfg == 0 else 1000.0)  # CFG 0: an 8 kHz input
    if not noise:
        p = dataclasses.replace(p, gyro_noise_density_dps_rthz=0.0, accel_noise_density_ug_rthz=0.0,
                                gyro_bias_rw_dps_rts=0.0, accel_bias_rw_mg_rts=0.0)
    rate = p.input_rate_hz
    rng = np.random.default_rng(3)
    n = 2000
    g, a = _signals(n, rng)
    sizes = [50] * 20 + [7, 13, 1, 29, 900]
    ref, imu_ref = _run(p, False, sizes, g, a, rate)
    fast, imu_fast = _run(p, True, sizes, g, a, rate)
    assert any(path.compiled for path in ([imu_fast._both] if cfg else [imu_fast._gyro, imu_fast._accel]))
    assert ref.shape == fast.shape and ref.shape[0] > 100
    assert np.array_equal(ref, fast)
    assert np.array_equal(imu_ref.gyro_bias_rad_s, imu_fast.gyro_bias_rad_s)
    assert np.ptp(ref[:, 0:3]) > 0.5               # the signal moved through the model (not a trivial comparison)


def test_a_temperature_ramp_keeps_the_numpy_path():
    p = dataclasses.replace(Mpu6050Params(), temperature_ramp_c_per_s=0.05)
    assert not Mpu6050(p, seed=1, compiled=True)._both.compiled


@pytest.mark.parametrize("cfg", [1, 3])
def test_the_unquantized_dlpf_output_is_bit_identical(cfg):
    """Below the register's LSB: the filtered signal itself (quantization would hide a last-bit difference)."""
    rng = np.random.default_rng(5)
    g, a = _signals(1500, rng)
    x = np.concatenate((g, a), axis=1)
    paths = []
    for compiled in (False, True):
        imu = Mpu6050(Mpu6050Params(dlpf_cfg=cfg), seed=4, compiled=compiled)
        out = [imu._both.run(x[i:i + 37], np.arange(i, i + 37) * 1e-3) for i in range(0, 1480, 37)]
        paths.append((np.concatenate([u for u, _, _ in out]), np.concatenate([b for _, b, _ in out]), imu._both.rw))
    (u0, b0, rw0), (u1, b1, rw1) = paths
    assert np.array_equal(u0, u1) and np.array_equal(b0, b1) and np.array_equal(rw0, rw1)

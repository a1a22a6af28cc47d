"""MPU-6050 model vs the datasheet (PS-MPU-6000A rev 3.4, RM-MPU-6000A), closed forms and scipy as oracles.

The datasheet numbers are typed in here again on purpose (not imported from twin.sensors.imu), so a wrong table in the
module cannot agree with itself.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import optimize, signal

from twin.sensors.imu import ImuBatch, Mpu6050, Mpu6050Fifo, Mpu6050Params, Mpu6050Unit

DEG = math.pi / 180.0
G0 = 9.80665
GYRO_LSB_PER_DPS = {250: 131.0, 500: 65.5, 1000: 32.8, 2000: 16.4}      # sec. 6.1
ACCEL_LSB_PER_G = {2: 16384.0, 4: 8192.0, 8: 4096.0, 16: 2048.0}        # sec. 6.2
# DLPF_CFG: (accel Hz, accel ms, gyro Hz, gyro ms), RM-MPU-6000A register 26
DLPF_TABLE = {0: (260, 0.0, 256, 0.98), 1: (184, 2.0, 188, 1.9), 2: (94, 3.0, 98, 2.8), 3: (44, 4.9, 42, 4.8),
              4: (21, 8.5, 20, 8.3), 5: (10, 13.8, 10, 13.4), 6: (5, 19.0, 5, 18.6)}
ZERO_CFGS = (5, 6)  # table delay below a single pole's 1/Wc: critically damped pair + a real zero (dlpf.py)
ZERO_PEAK_MAX = 10 ** (0.5 / 20)  # design bound for those: <= 0.5 dB of peaking (vs 5-8 dB for a zero-free 2nd order)

BANDWIDTH_TOL_REL = 1e-6   # the design is exact (pre-warped); solver tolerance only
DELAY_TOL_S = 2e-6         # group delay evaluated at 1 mHz, not DC: its curvature costs < 0.05 us (CFG 6)
QUANT_TOL = 0.5 + 1e-9     # |output - exact| <= half an LSB (rounding), in LSB
STAT_SIGMAS = 5.0          # statistical tests: 5 standard errors


def _still(n: int, rate_hz: float = 1000.0, up_m_s2: float = 0.0):
    t = np.arange(n) / rate_hz
    acc = np.zeros((n, 3))
    acc[:, 0] = up_m_s2
    return t, np.zeros((n, 3)), acc


def _dc_delay_and_bw(b, a, fs):
    _, gd = signal.group_delay((b, a), w=[1e-3], fs=fs)
    mag2 = lambda f: abs(signal.freqz(b, a, worN=[f], fs=fs)[1][0]) ** 2 - 0.5  # noqa: E731
    return gd[0] / fs, optimize.brentq(mag2, 0.01, 0.4999 * fs, xtol=1e-10)


def _impulse(b, a, n=40000):
    return signal.lfilter(b, a, np.r_[1.0, np.zeros(n - 1)])


# ---------------------------------------------------------------- LSB, saturation, rates

@pytest.mark.parametrize("fs_dps", [250, 500, 1000, 2000])
def test_gyro_lsb_is_datasheet_sensitivity(fs_dps):
    p = Mpu6050Params.ideal(gyro_fs_dps=fs_dps)
    lsb = DEG / GYRO_LSB_PER_DPS[fs_dps]
    assert p.gyro_lsb_rad_s == pytest.approx(lsb, rel=1e-15)
    t, g, a = _still(200)
    g[:] = np.array([7.0, -3.0, 1000.0]) * lsb  # whole LSB multiples read back exactly
    s = Mpu6050(p, seed=0)
    b = s.process_batch(t, g, a)
    assert b.gyro_counts.dtype == np.int16
    assert np.all(b.gyro_counts == np.array([7, -3, 1000], dtype=np.int16))
    rng = np.random.default_rng(1)
    t2 = t + 0.2
    out = s.process(t2, rng.uniform(-0.9, 0.9, (200, 3)) * fs_dps * DEG, a)[1]
    assert np.allclose(out / lsb, np.rint(out / lsb), rtol=0, atol=1e-9)  # multiples of 1 LSB


@pytest.mark.parametrize("fs_g", [2, 4, 8, 16])
def test_accel_lsb_is_datasheet_sensitivity(fs_g):
    p = Mpu6050Params.ideal(accel_fs_g=fs_g)
    lsb = G0 / ACCEL_LSB_PER_G[fs_g]
    assert p.accel_lsb_m_s2 == pytest.approx(lsb, rel=1e-15)
    t, g, a = _still(100)
    a[:] = np.array([1.0, 0.0, -0.5]) * G0  # 1 g = sensitivity counts
    b = Mpu6050(p, seed=0).process_batch(t, g, a)
    assert np.all(b.accel_counts == np.array([ACCEL_LSB_PER_G[fs_g], 0, -ACCEL_LSB_PER_G[fs_g] / 2]))


def test_defaults_are_axis_settings_and_500_hz():
    p = Mpu6050Params()
    assert (p.gyro_fs_dps, p.accel_fs_g) == (250, 8)        # thesis sec. 3.3
    assert p.gyro_lsb_rad_s == pytest.approx(DEG / 131.0)
    assert p.accel_lsb_m_s2 == pytest.approx(G0 / 4096.0)
    assert p.output_rate_hz == 500.0                         # thesis sec. 8.4
    t, g, a = _still(1000)
    t_out, go, ao = Mpu6050(p, seed=0).process(t, g, a)
    assert t_out.shape == (500,) and go.shape == ao.shape == (500, 3)
    assert np.allclose(np.diff(t_out), 0.002, rtol=0, atol=1e-12) and t_out[0] == 0.0


@pytest.mark.parametrize("cfg,div,rate_in,rate_out", [(3, 0, 1000.0, 1000.0), (3, 9, 2000.0, 100.0),
                                                      (6, 255, 1000.0, 1000.0 / 256), (0, 7, 8000.0, 1000.0),
                                                      (0, 1, 16000.0, 4000.0)])
def test_sample_rate_divider(cfg, div, rate_in, rate_out):
    p = Mpu6050Params.ideal(dlpf_cfg=cfg, smplrt_div=div, input_rate_hz=rate_in)
    assert p.output_rate_hz == pytest.approx(rate_out)
    n = int(rate_in)  # 1 s
    t_out = Mpu6050(p).process(*_still(n, rate_in))[0]
    assert t_out.shape[0] == math.ceil(rate_out - 1e-9)
    assert np.allclose(np.diff(t_out), 1.0 / rate_out, rtol=0, atol=1e-9)


def test_saturation_at_register_limits():
    p = Mpu6050Params.ideal()
    t, g, a = _still(100)
    g[:] = np.array([300.0, -300.0, 250.0]) * DEG          # +-250 deg/s full scale
    a[:] = np.array([10.0, -10.0, 8.0]) * G0                # +-8 g full scale
    b = Mpu6050(p).process_batch(t, g, a)
    assert np.all(b.gyro_counts == [32767, -32768, 32750])  # 250 * 131 = 32750 fits
    assert np.all(b.accel_counts == [32767, -32768, 32767])  # 8 g * 4096 = 32768 saturates
    assert np.all(b.gyro_rad_s[:, 0] == 32767 * p.gyro_lsb_rad_s)


def test_never_nan_far_beyond_full_scale_and_absurd_input_rejected():
    p = Mpu6050Params()
    t, g, a = _still(100)
    g[::2], a[1::2] = 1e8, -1e8  # far beyond full scale, alternating with 0
    b = Mpu6050(p, seed=4).process_batch(t, g, a)
    for arr in b:
        assert np.all(np.isfinite(arr))
    assert np.all(b.gyro_counts == 32767) and np.all(b.accel_counts[10:] == -32768)  # accel starts at 0
    g[3, 0] = 1e300
    with pytest.raises(ValueError, match="gyro_true_rad_s contains NaN, inf or"):
        Mpu6050(p).process(t, g, a)


# ---------------------------------------------------------------- DLPF vs the table

@pytest.mark.parametrize("cfg", sorted(DLPF_TABLE))
@pytest.mark.parametrize("which", ["gyro", "accel"])
def test_dlpf_bandwidth_and_delay_match_table(cfg, which):
    acc_hz, acc_ms, gyr_hz, gyr_ms = DLPF_TABLE[cfg]
    p = Mpu6050Params(dlpf_cfg=cfg, input_rate_hz=8000.0)
    if which == "gyro":
        (b, a), fs, bw_hz, delay_s = p.gyro_dlpf_ba, (8000.0 if cfg == 0 else 1000.0), gyr_hz, gyr_ms * 1e-3
    else:
        (b, a), fs, bw_hz, delay_s = p.accel_dlpf_ba, 1000.0, acc_hz, acc_ms * 1e-3
    if delay_s == 0.0:  # CFG 0 accelerometer: no digital filter (its 260 Hz is the analog chain)
        assert np.allclose(_impulse(b, a, 8), np.r_[1.0, np.zeros(7)])
        return
    _, h = signal.freqz(b, a, worN=4096, fs=fs)
    if cfg in ZERO_CFGS:
        assert np.abs(h).max() <= ZERO_PEAK_MAX
        f_hz, h10 = signal.freqz(b, a, worN=[10.0 * bw_hz], fs=fs)   # at least a single pole's roll-off
        assert abs(h10[0]) <= 1.0 / math.sqrt(101.0)
    else:
        assert np.abs(h).max() <= 1.0 + 1e-9          # no resonance peak
    assert abs(h[0]) == pytest.approx(1.0, abs=1e-12)  # unity DC gain
    got_delay_s, got_bw_hz = _dc_delay_and_bw(b, a, fs)
    assert got_bw_hz == pytest.approx(bw_hz, rel=BANDWIDTH_TOL_REL)
    assert got_delay_s == pytest.approx(delay_s, abs=DELAY_TOL_S)
    # the -3 dB point is the bandwidth: below it the gain stays above 1/sqrt(2), above it below
    f, hh = signal.freqz(b, a, worN=np.linspace(0.0, 0.49 * fs, 20000), fs=fs)
    assert np.all(np.abs(hh[f < 0.999 * bw_hz]) > 1 / math.sqrt(2)) and np.all(np.abs(hh[f > 1.001 * bw_hz]) < 1 / math.sqrt(2))


def test_sensor_applies_that_filter_streaming():
    """The sensor output equals scipy's lfilter of the input (steady-state start), quantized, in any chunking."""
    p = Mpu6050Params.ideal()
    rng = np.random.default_rng(7)
    n = 3000
    t = np.arange(n) / 1000.0
    g = np.cumsum(rng.normal(0.0, 0.02, (n, 3)), axis=0)
    a = 3.0 * np.sin(2 * np.pi * 13.0 * t)[:, None] * np.array([1.0, -1.0, 0.5]) + np.array([9.8, 0, 0])
    s = Mpu6050(p, seed=0)
    outs = [s.process(t[i:i + 50], g[i:i + 50], a[i:i + 50]) for i in range(0, n, 50)]
    go, ao = np.concatenate([o[1] for o in outs]), np.concatenate([o[2] for o in outs])
    for x, (b, aa), lsb, got in ((g, p.gyro_dlpf_ba, p.gyro_lsb_rad_s, go), (a, p.accel_dlpf_ba, p.accel_lsb_m_s2, ao)):
        zi = signal.lfilter_zi(b, aa)[:, None] * x[0]
        ref = signal.lfilter(b, aa, x, axis=0, zi=zi)[0][::2]
        assert np.abs(got - ref).max() <= QUANT_TOL * lsb


def test_end_to_end_gain_at_bandwidth_and_delay_at_low_frequency():
    """Sine fits of the sensor output: -3 dB at the table bandwidth; phase lag = 2 pi f tau at 1 Hz."""
    p = Mpu6050Params.ideal()
    fs, n = 1000.0, 4000
    t = np.arange(n) / fs
    for f_hz, check in ((42.0, "gain"), (1.0, "delay")):
        amp = 100.0 * DEG
        g = np.zeros((n, 3))
        g[:, 1] = amp * np.sin(2 * np.pi * f_hz * t)
        t_out, go, _ = Mpu6050(p).process(t, g, np.zeros((n, 3)))
        keep = t_out >= 1.0  # past the start transient
        basis = np.column_stack([np.sin(2 * np.pi * f_hz * t_out), np.cos(2 * np.pi * f_hz * t_out)])[keep]
        (c_s, c_c), *_ = np.linalg.lstsq(basis, go[keep, 1], rcond=None)
        if check == "gain":  # half an LSB in 1.3e4 LSB of amplitude
            assert math.hypot(c_s, c_c) / amp == pytest.approx(1 / math.sqrt(2), abs=1e-3)
        else:
            lag_s = -math.atan2(c_c, c_s) / (2 * np.pi * f_hz)
            assert lag_s == pytest.approx(4.8e-3, abs=2e-5)


# ---------------------------------------------------------------- noise

def _expected_sigma_and_se(density_si, b, a, fs, decim, lsb, m):
    """sigma^2 = d^2 (fs/2) sum h^2 + LSB^2/12; standard error of the sample variance of a correlated series."""
    h = _impulse(b, a)
    sigma2 = density_si ** 2 * (fs / 2.0) * np.sum(h * h) + lsb ** 2 / 12.0
    hs = h[:4000]  # the tail beyond 4 s of even CFG 6 is < 1e-50
    acf = np.correlate(hs, hs, "full")[hs.size - 1:] / np.sum(hs * hs)  # rho(lag)
    rho = acf[::decim]
    rho2_sum = 1.0 + 2.0 * np.sum(rho[1:] ** 2)
    return math.sqrt(sigma2), sigma2 * math.sqrt(2.0 * rho2_sum / m)


def test_still_noise_matches_density_times_sqrt_enbw():
    p = Mpu6050Params.ideal(gyro_noise_density_dps_rthz=0.005, accel_noise_density_ug_rthz=400.0)
    n = 200_000  # 200 s at 1 kHz -> 100 000 samples at 500 Hz
    t, g, a = _still(n, up_m_s2=G0)
    b = Mpu6050(p, seed=11).process_batch(t, g, a)
    m = b.t_s.shape[0]
    for out, mean, dens, (bb, aa), lsb in ((b.gyro_rad_s, 0.0, 0.005 * DEG, p.gyro_dlpf_ba, p.gyro_lsb_rad_s),
                                          (b.accel_m_s2, np.array([G0, 0, 0]), 400e-6 * G0, p.accel_dlpf_ba,
                                           p.accel_lsb_m_s2)):
        sigma, se_var = _expected_sigma_and_se(dens, bb, aa, 1000.0, 2, lsb, m)
        var = np.var(out - mean, axis=0)
        assert np.all(np.abs(var - sigma ** 2) < STAT_SIGMAS * se_var), (var, sigma ** 2, se_var)


def test_total_rms_noise_at_cfg2_is_near_datasheet_typical():
    """Datasheet: total RMS noise 0.05 deg/s at FS_SEL 0, DLPF_CFG 2 (typ.). Model: 0.005 sqrt(ENBW) = 0.054."""
    typ_tol_rel = 0.15  # a "typ." figure vs a density measured at 10 Hz: agreement to ~10 % is all one can ask
    p = Mpu6050Params.ideal(gyro_noise_density_dps_rthz=0.005, dlpf_cfg=2)
    t_out, go, _ = Mpu6050(p, seed=2).process(*_still(50_000))
    assert np.std(go) / DEG == pytest.approx(0.05, rel=typ_tol_rel)


# ---------------------------------------------------------------- bias, random walk, unit errors

def test_bias_random_walk_variance_grows_linearly_in_time():
    """Ensemble over seeds: var(b(t) - b(0)) = K^2 t for the rate / acceleration random walk density K."""
    k_gyro, k_acc = 2e-4 * DEG, 0.02e-3 * G0
    p = Mpu6050Params.ideal(gyro_bias_rw_dps_rts=2e-4, accel_bias_rw_mg_rts=0.02)
    n_seeds, n = 1500, 2001
    t, g, a = _still(n)
    idx = {0.5: 250, 1.0: 500, 2.0: 1000}  # output index at 500 Hz
    dg = {tt: [] for tt in idx}
    da = {tt: [] for tt in idx}
    for seed in range(n_seeds):
        b = Mpu6050(p, seed=seed).process_batch(t, g, a)
        for tt, i in idx.items():
            dg[tt].append(b.gyro_bias_rad_s[i] - b.gyro_bias_rad_s[0])
            da[tt].append(b.accel_bias_m_s2[i] - b.accel_bias_m_s2[0])
    for d, k in ((dg, k_gyro), (da, k_acc)):
        for tt in idx:
            x = np.asarray(d[tt]).ravel()  # 3 independent axes per seed
            expected = k * k * tt
            se = expected * math.sqrt(2.0 / x.size)
            assert abs(np.mean(x * x) - expected) < STAT_SIGMAS * se
            assert abs(np.mean(x)) < STAT_SIGMAS * math.sqrt(expected / x.size)


def test_drawn_unit_errors_have_documented_std_inside_datasheet_tolerance():
    p = Mpu6050Params()
    draws = [Mpu6050Unit.draw(p, np.random.default_rng(s)) for s in range(3000)]
    checks = (("gyro_bias_rad_s", 0.5 * DEG, 20 * DEG), ("accel_bias_m_s2", 5e-3 * G0, 50e-3 * G0),
              ("gyro_scale_error", 0.01, 0.03), ("accel_scale_error", 0.01, 0.03),
              ("gyro_bias_tempco_rad_s_per_c", 0.02 * DEG, 20 * DEG / 62.5),
              ("accel_bias_tempco_m_s2_per_c", 0.1e-3 * G0, 35e-3 * G0 / 35))
    for name, std, tol in checks:
        x = np.array([getattr(u, name) for u in draws]).ravel()
        assert np.std(x) == pytest.approx(std, rel=STAT_SIGMAS * math.sqrt(0.5 / x.size))
        _assert_inside_tolerance_as_often_as_3_sigma(x, tol)
    cross = np.array([u.gyro_cross_axis for u in draws])
    assert np.all(cross[:, [0, 1, 2], [0, 1, 2]] == 0.0)
    off = cross[:, ~np.eye(3, dtype=bool)].ravel()
    assert np.std(off) == pytest.approx(0.02 / 3, rel=STAT_SIGMAS * math.sqrt(0.5 / off.size))
    _assert_inside_tolerance_as_often_as_3_sigma(off, 0.02)  # cross-axis +-2 %, sec. 6.1


def _assert_inside_tolerance_as_often_as_3_sigma(x, tol):
    """The drawn units themselves, counted against the datasheet's +- tolerance: at most the 0.27 % of a normal
    beyond 3 sigma lie outside (plus 5 binomial standard errors), so the datasheet limit is a >= 3 sigma limit of
    the population the twin draws from. Independent of the std the module uses: it counts outcomes."""
    p_out = math.erfc(3.0 / math.sqrt(2.0))  # two-sided tail of a normal beyond 3 sigma, 0.0027
    n = x.size
    outside = np.count_nonzero(np.abs(x) > tol)
    assert outside <= n * p_out + STAT_SIGMAS * math.sqrt(n * p_out * (1.0 - p_out)), (outside, n, tol)


def test_scale_factor_cross_axis_and_bias_applied_as_specified():
    """Noise off: steady output = (1 + s) (I + C) x + b0, quantized (an independent implementation here)."""
    s_g, s_a = np.array([0.02, -0.01, 0.03]), np.array([-0.02, 0.015, 0.0])
    c_g = np.array([[0, 0.01, -0.02], [0.005, 0, 0.015], [-0.01, 0.02, 0]])
    c_a = np.array([[0, -0.015, 0.01], [0.02, 0, -0.005], [0.0, 0.01, 0]])
    b_g, b_a = np.array([0.3, -0.2, 0.1]) * DEG, np.array([0.02, -0.03, 0.05])
    unit = Mpu6050Unit(gyro_bias_rad_s=tuple(b_g), accel_bias_m_s2=tuple(b_a), gyro_scale_error=tuple(s_g),
                       accel_scale_error=tuple(s_a), gyro_cross_axis=tuple(map(tuple, c_g)),
                       accel_cross_axis=tuple(map(tuple, c_a)))
    p = Mpu6050Params.ideal()
    rng = np.random.default_rng(3)
    s = Mpu6050(p, seed=0, unit=unit)
    n = 400
    for k in range(5):
        xg, xa = rng.uniform(-150, 150, 3) * DEG, rng.uniform(-5, 5, 3) * G0
        t = (np.arange(n) + k * n) / 1000.0
        _, go, ao = s.process(t, np.tile(xg, (n, 1)), np.tile(xa, (n, 1)))
        settled = slice(100, None)  # 200 ms after the step between cases
        exp_g = (1 + s_g) * ((np.eye(3) + c_g) @ xg) + b_g
        exp_a = (1 + s_a) * ((np.eye(3) + c_a) @ xa) + b_a
        assert np.abs(go[settled] - exp_g).max() <= QUANT_TOL * p.gyro_lsb_rad_s + 1e-12
        assert np.abs(ao[settled] - exp_a).max() <= QUANT_TOL * p.accel_lsb_m_s2 + 1e-12


def test_explicit_unit_overrides_draw_and_default_is_seeded():
    p = Mpu6050Params()
    assert Mpu6050(p, seed=5).unit == Mpu6050(p, seed=5).unit
    assert Mpu6050(p, seed=5).unit != Mpu6050(p, seed=6).unit
    assert Mpu6050(p, seed=5, unit=Mpu6050Unit()).unit == Mpu6050Unit()


def test_temperature_ramp_moves_bias_and_sensitivity():
    """T(t) = T0 + ramp t; offset b0 + b_T (T - 25 C); sensitivity (1 + s_T (T - 25 C)); ramp lag <= tau."""
    b_tc_g, s_tc_g = np.array([0.05, -0.02, 0.01]) * DEG, np.array([1e-4, -2e-4, 0.0])
    b_tc_a, s_tc_a = np.array([2e-3, 0.0, -2e-3]), np.array([-1e-4, 2e-4, 1e-4])
    unit = Mpu6050Unit(gyro_bias_tempco_rad_s_per_c=tuple(b_tc_g), gyro_scale_tempco_per_c=tuple(s_tc_g),
                       accel_bias_tempco_m_s2_per_c=tuple(b_tc_a), accel_scale_tempco_per_c=tuple(s_tc_a))
    ramp = 0.5
    p = Mpu6050Params.ideal(temperature_c=20.0, temperature_ramp_c_per_s=ramp)
    n = 40_000  # 40 s: 20 C -> 40 C
    t = np.arange(n) / 1000.0
    xg, xa = np.array([100.0, -50.0, 20.0]) * DEG, np.array([G0, 0.5 * G0, -2.0 * G0])
    b = Mpu6050(p, seed=0, unit=unit).process_batch(t, np.tile(xg, (n, 1)), np.tile(xa, (n, 1)))
    assert np.allclose(b.temperature_c, 20.0 + ramp * b.t_s, rtol=0, atol=1e-12)
    d_t = (b.temperature_c - 25.0)[:, None]
    for got, x, btc, stc, lsb, tau in ((b.gyro_rad_s, xg, b_tc_g, s_tc_g, p.gyro_lsb_rad_s, 4.8e-3),
                                       (b.accel_m_s2, xa, b_tc_a, s_tc_a, p.accel_lsb_m_s2, 4.9e-3)):
        expected = (1 + stc * d_t) * x + btc * d_t
        lag = np.abs(ramp * (stc * x + btc)) * tau  # a ramp through a unit-DC-gain filter lags by its delay
        assert np.all(np.abs(got - expected) <= QUANT_TOL * lsb + lag + 1e-12)
        assert np.abs(got[-1] - got[0]).max() > 10 * lsb  # the effect is visible


def test_no_temperature_effect_at_reference_temperature():
    unit = Mpu6050Unit(gyro_bias_tempco_rad_s_per_c=(1e-3, 1e-3, 1e-3), accel_scale_tempco_per_c=(1e-3,) * 3)
    p = Mpu6050Params.ideal()
    b = Mpu6050(p, unit=unit).process_batch(*_still(200, up_m_s2=G0))
    assert np.all(b.gyro_counts == 0) and np.all(b.accel_counts[:, 0] == 4096)


def test_bias_properties_match_batch_parts():
    s = Mpu6050(Mpu6050Params(temperature_ramp_c_per_s=0.1), seed=9)
    b = s.process_batch(*_still(999))  # the last internal sample (998) is an output sample
    assert np.allclose(s.gyro_bias_rad_s, b.gyro_bias_rad_s[-1], rtol=0, atol=1e-12)
    assert np.allclose(s.accel_bias_m_s2, b.accel_bias_m_s2[-1], rtol=0, atol=1e-12)
    assert s.temperature_c == pytest.approx(25.0 + 0.1 * 0.998)


# ---------------------------------------------------------------- determinism, chunking

def _feed(p, seed, chunks, n):
    rng = np.random.default_rng(0)
    t = np.arange(n) / p.input_rate_hz
    g = rng.normal(0, 0.5, (n, 3))
    a = rng.normal(0, 5.0, (n, 3))
    s = Mpu6050(p, seed)
    out, i = [], 0
    for c in chunks:
        out.append(s.process_batch(t[i:i + c], g[i:i + c], a[i:i + c]))
        i += c
    assert i == n
    return ImuBatch(*(np.concatenate([getattr(o, f) for o in out]) for f in ImuBatch._fields))


def _random_chunks(n, seed, hi):
    rng, out = np.random.default_rng(seed), []
    while n > 0:
        c = min(n, int(rng.integers(0, hi)))
        out.append(c)
        n -= c
    return out


@pytest.mark.parametrize("params", [Mpu6050Params(), Mpu6050Params(temperature_ramp_c_per_s=0.2, smplrt_div=4),
                                    Mpu6050Params(dlpf_cfg=0, input_rate_hz=16000.0, smplrt_div=3),
                                    Mpu6050Params(dlpf_cfg=6, input_rate_hz=3000.0, smplrt_div=0)],
                         ids=["default", "ramp-div4", "cfg0-16k", "cfg6-3k"])
def test_chunking_is_bit_identical(params):
    n = 6000
    whole = _feed(params, 21, [n], n)
    for cs in (_random_chunks(n, 1, 60), _random_chunks(n, 2, 4), [50] * (n // 50)):
        part = _feed(params, 21, cs, n)
        for f in ImuBatch._fields:
            assert np.array_equal(getattr(whole, f), getattr(part, f)), f


def test_same_seed_bit_identical_other_seed_differs():
    p, n = Mpu6050Params(), 2000
    a, b, c = _feed(p, 3, [n], n), _feed(p, 3, [n], n), _feed(p, 4, [n], n)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a.gyro_rad_s, c.gyro_rad_s)


def test_cfg0_accel_repeats_latest_1khz_sample():
    """Above 1 kHz the accelerometer value repeats (datasheet); it has no digital filter (delay 0)."""
    p = Mpu6050Params.ideal(dlpf_cfg=0, smplrt_div=1, input_rate_hz=8000.0)  # 4 kHz output
    n = 800
    t = np.arange(n) / 8000.0
    a = np.zeros((n, 3))
    a[:, 2] = np.round(np.arange(n) * 0.37) * p.accel_lsb_m_s2  # distinct exact values
    b = Mpu6050(p).process_batch(t, np.zeros((n, 3)), a)
    src = np.floor(b.t_s * 1000.0 + 1e-9).astype(int) * 8  # input index of the latest 1 kHz sample
    assert np.array_equal(b.accel_m_s2[:, 2], a[src, 2])


# ---------------------------------------------------------------- validation

@pytest.mark.parametrize("kw,msg", [
    ({"gyro_fs_dps": 300}, "Mpu6050Params.gyro_fs_dps = 300 is not allowed; expected one of 250, 500, 1000, 2000"),
    ({"accel_fs_g": 3}, "Mpu6050Params.accel_fs_g = 3 is not allowed; expected one of 2, 4, 8, 16"),
    ({"dlpf_cfg": 7}, "Mpu6050Params.dlpf_cfg = 7 is not allowed; expected one of 0, 1, 2, 3, 4, 5, 6"),
    ({"smplrt_div": 256}, "Mpu6050Params.smplrt_div = 256 is not allowed"),
    ({"input_rate_hz": 1500.0}, "Mpu6050Params.input_rate_hz = 1500.0 is not allowed; expected a whole multiple "
                                "of the 1000 Hz internal rate"),
    ({"dlpf_cfg": 0}, "Mpu6050Params.input_rate_hz = 1000.0 is not allowed; expected a whole multiple of the 8000"),
    ({"gyro_noise_density_dps_rthz": -1.0}, "Mpu6050Params.gyro_noise_density_dps_rthz = -1.0 is not allowed"),
    ({"accel_bias_std_mg": math.nan}, "Mpu6050Params.accel_bias_std_mg = nan is not allowed"),
    ({"gyro_scale_error_std": 0.5}, "Mpu6050Params.gyro_scale_error_std = 0.5 is not allowed"),
    ({"temperature_c": 100.0}, "Mpu6050Params.temperature_c = 100.0 is not allowed; expected a finite number in "
                               "[-40.0, 85.0]"),
])
def test_params_validation_messages(kw, msg):
    with pytest.raises(ValueError) as e:
        Mpu6050Params(**kw)
    assert msg in str(e.value)


def test_unit_and_seed_validation():
    with pytest.raises(ValueError, match=r"Mpu6050Unit.gyro_cross_axis = .* zero diagonal"):
        Mpu6050Unit(gyro_cross_axis=((0.1, 0, 0), (0, 0, 0), (0, 0, 0)))
    with pytest.raises(ValueError, match=r"Mpu6050Unit.accel_scale_error = .* 3 finite numbers"):
        Mpu6050Unit(accel_scale_error=(0.0, 0.0))
    with pytest.raises(ValueError, match=r"Mpu6050.seed = -1 is not allowed"):
        Mpu6050(seed=-1)


@pytest.mark.parametrize("compiled", [False, True])      # True: the value tests compiled (imu_compiled.inputs_ok)
def test_process_rejects_bad_input_without_advancing_state(compiled):
    p = Mpu6050Params()
    s, ref = Mpu6050(p, seed=1, compiled=compiled), Mpu6050(p, seed=1, compiled=compiled)
    t, g, a = _still(100)
    s.process(t[:50], g[:50], a[:50])
    ref.process(t[:50], g[:50], a[:50])
    bad = g[50:].copy()
    bad[7, 1] = math.nan
    with pytest.raises(ValueError, match="gyro_true_rad_s contains NaN"):
        s.process(t[50:], bad, a[50:])
    with pytest.raises(ValueError, match="t_s contains NaN"):
        s.process(np.full(50, math.nan), g[50:], a[50:])
    huge = a[50:].copy()
    huge[49, 2] = -1e300                         # the last sample, last axis
    with pytest.raises(ValueError, match="accel_true_m_s2 contains NaN, inf or"):
        s.process(t[50:], g[50:], huge)
    late = t[50:].copy()
    late[-1] += 0.5 / p.input_rate_hz            # one spacing off, at the end
    with pytest.raises(ValueError, match="spacing"):
        s.process(late, g[50:], a[50:])
    with pytest.raises(ValueError, match="accel_true_m_s2 has shape"):
        s.process(t[50:], g[50:], a[50:, :2])
    with pytest.raises(ValueError, match="spacing"):
        s.process(t[50:] * 1.5, g[50:], a[50:])
    with pytest.raises(ValueError, match="does not continue"):
        s.process(t[50:] + 0.01, g[50:], a[50:])
    got, want = s.process(t[50:], g[50:], a[50:]), ref.process(t[50:], g[50:], a[50:])
    assert all(np.array_equal(x, y) for x, y in zip(got, want))
    empty = s.process(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)))
    assert empty[0].shape == (0,) and empty[1].shape == (0, 3)


# ---------------------------------------------------------------- FIFO

def test_fifo_holds_85_frames_and_drops_oldest():
    assert Mpu6050Fifo.CAPACITY_FRAMES == 85  # 1024 bytes / 12 bytes per gyro + accel frame
    f = Mpu6050Fifo()
    t = np.arange(100) * 0.002
    f.push(t, np.tile(t[:, None], 3), np.tile(-t[:, None], 3))
    assert len(f) == 85 and f.frames_lost == 15 and f.overflowed
    tt, gg, aa = f.read()
    assert np.array_equal(tt, t[15:]) and np.array_equal(gg[:, 0], t[15:]) and len(f) == 0 and not f.overflowed


def test_fifo_never_overflows_at_500hz_read_at_20hz():
    s, f = Mpu6050(seed=0), Mpu6050Fifo()
    total = 0
    for k in range(40):
        t, g, a = _still(50)
        f.push(*s.process(t + 0.05 * k, g, a))
        total += f.read()[0].shape[0]
    assert f.frames_lost == 0 and total == 1000


def test_outputs_do_not_alias_the_input_buffers():
    """The twin refills one buffer every tick; earlier outputs must not change with it."""
    s = Mpu6050(seed=0)
    t, g, a = _still(50)
    t_out, go, ao = s.process(t, g, a)
    keep = (t_out.copy(), go.copy(), ao.copy())
    t += 0.05
    g += 1.0
    a += 1.0
    assert all(np.array_equal(x, y) for x, y in zip((t_out, go, ao), keep))

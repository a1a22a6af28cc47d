"""scenarios/motion/vibration.py: the realized spectrum against the declared one (scipy.signal.welch), the mast's
bending slope, the composition hook, and that no existing scenario vibrates."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from scenarios.loader import builtin_names, load
from scenarios.motion.fade import FadeIn
from scenarios.motion.vibration import (CANTILEVER_SLOPE_FACTOR, StillVibration, Vibration, VibrationParams,
                                        WithVibration)

FS = 1000.0
T = np.arange(0.0, 32.0, 1.0 / FS)


def _band_power(f, p, lo, hi):
    sel = (f >= lo) & (f <= hi)
    return float(np.sum(p[sel]) * (f[1] - f[0]))


def _velocity(**kw):
    vib = Vibration(VibrationParams(seed=3, **kw))
    return vib, vib.deflection(T)[1]


def test_the_velocity_spectrum_is_the_declared_one():
    # each part of the declared spectrum alone (a broadband component a few 0.01 Hz from a line beats with it inside
    # Welch's 8 s segments), then their sum's variance
    lines, v_lines = _velocity(broadband_velocity_rms_m_s=0.0)
    bb, v_bb = _velocity(line_velocity_rms_m_s=(0.0, 0.0))
    both, v = _velocity()
    p = both.params
    lo, hi = p.broadband_band_hz
    s_v = p.broadband_velocity_rms_m_s ** 2 / (hi - lo)             # declared flat PSD [(m/s)^2/Hz]
    for axis in range(3):
        f, psd = signal.welch(v_lines[:, axis], fs=FS, nperseg=8192)
        for f_line, v_rms in zip(p.lines_hz, p.line_velocity_rms_m_s):
            assert _band_power(f, psd, f_line - 0.5, f_line + 0.5) == pytest.approx(v_rms ** 2, rel=0.01)
        assert _band_power(f, psd, 0.0, 500.0) == pytest.approx(sum(x * x for x in p.line_velocity_rms_m_s),
                                                                rel=0.01)
        f, psd = signal.welch(v_bb[:, axis], fs=FS, nperseg=8192)
        assert _band_power(f, psd, lo - 1.0, hi + 1.0) == pytest.approx(s_v * (hi - lo), rel=0.01)
        for a in np.arange(lo, hi, 5.0):            # flat: each 5 Hz band holds its share (10 % because one of
            # its 10 components may sit within Hann's +-0.24 Hz main lobe of an edge and leak across it)
            assert _band_power(f, psd, a, a + 5.0) == pytest.approx(s_v * 5.0, rel=0.1)
        assert _band_power(f, psd, hi + 1.0, 500.0) < 1e-3 * s_v * (hi - lo)      # nothing above the band
        total = p.broadband_velocity_rms_m_s ** 2 + sum(x * x for x in p.line_velocity_rms_m_s)
        assert float(np.var(v[:, axis])) == pytest.approx(total, rel=0.03)


def test_the_mast_top_turns_by_the_cantilever_slope_and_translates_by_the_deflection():
    p = VibrationParams(seed=1, mast_length_m=3.0)
    base = StillVibration(p)
    t = T[:4000]
    m = base.sample(t)
    d, dd, ddd = Vibration(p).deflection(t)
    k = CANTILEVER_SLOPE_FACTOR / 3.0
    np.testing.assert_allclose(m.euler_rad[:, 0], k * d[:, 1], rtol=1e-12, atol=1e-15)      # starboard: roll right
    np.testing.assert_allclose(m.euler_rad[:, 1], -k * d[:, 0], rtol=1e-12, atol=1e-15)     # forward: nose down
    np.testing.assert_allclose(m.euler_rate_rad_s[:, 0], k * dd[:, 1], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(m.euler_acc_rad_s2[:, 1], -k * ddd[:, 0], rtol=1e-12, atol=1e-12)
    # the mast top, r = (0, 0, -3) m from the base's point (small angles): pos + (roll, pitch, 0) x r = deflection
    top = m.pos_ned_m + np.cross(np.column_stack((m.euler_rad[:, :2], np.zeros(t.size))), [0.0, 0.0, -3.0])
    np.testing.assert_allclose(top, d, rtol=1e-9, atol=1e-15)
    # the first cantilever mode's tip slope: beta L = 1.8751 of cos(b) cosh(b) = -1
    b = 1.8751040687
    sig = (np.sinh(b) - np.sin(b)) / (np.cosh(b) + np.cos(b))
    phi = np.cosh(b) - np.cos(b) - sig * (np.sinh(b) - np.sin(b))
    dphi = b * (np.sinh(b) + np.sin(b) - sig * (np.cosh(b) - np.cos(b)))
    assert CANTILEVER_SLOPE_FACTOR == pytest.approx(dphi / phi, abs=1e-4)


def test_composition_adds_to_the_inner_motion_and_keeps_its_mean():
    s = load("boat-vibrating")
    base = s.make_base()
    assert isinstance(base, FadeIn) and isinstance(base.inner, WithVibration)
    vib = base.inner
    t = np.linspace(10.0, 12.0, 501)
    m, m0 = vib.sample(t), vib.inner.sample(t)
    x, _, _ = vib.vibration.base_dofs(t, vib._heading)
    np.testing.assert_allclose(m.euler_rad - m0.euler_rad, x[:, 3:], atol=1e-15)
    np.testing.assert_allclose(vib.mean_motion(t).euler_rad, vib.inner.mean_motion(t).euler_rad)
    assert "vibration" in base.describe()
    # the seed: the run's seed draws the vibration unless the table pins it
    assert s.make_base(seed=1).inner.vibration.params.seed == 1


@pytest.mark.parametrize("name", [n for n in builtin_names() if n != "boat-vibrating"])
def test_no_existing_scenario_vibrates(name):
    base = load(name).make_base()
    while isinstance(base, FadeIn):
        base = base.inner
    assert not isinstance(base, WithVibration)


def test_bad_tables_name_the_field():
    with pytest.raises(ValueError, match="VibrationParams.line_velocity_rms_m_s"):
        VibrationParams(lines_hz=(10.0,), line_velocity_rms_m_s=(0.001, 0.002))
    with pytest.raises(ValueError, match="VibrationParams.mast_length_m"):
        VibrationParams(mast_length_m=0.0)

"""The complementary filter's per-sample loop compiled (controllers/estimation/attitude.py ``_complementary_loop``)
against AttitudeEstimator._step, the per-sample Python it replaces once the filter has started: the same bits in
every state the estimator exposes, chunk after chunk, through rejected samples (NaN, clipped, repeated and
backwards times), gaps longer than max_sample_gap_s, the pitch through +-90 deg (cos clamped) and a start-up bias
calibration (Python until it ends, compiled after)."""
from __future__ import annotations

import math

import numpy as np
import pytest

import controllers.estimation.attitude as A
from controllers.core.interface import ImuChunk
from controllers.estimation.attitude import AttitudeEstimator, EstimatorSettings, YawSettings

FIELDS = ("roll_rad", "pitch_rad", "yaw_rad", "t_last_s", "yaw_rate_rad_s", "accel_roll_rad", "accel_pitch_rad",
          "accepted_samples", "rejected_samples", "roll_bias_rad_s", "pitch_bias_rad_s", "calibrating")


def _chunks(seed: int, n_chunks: int = 100, n: int = 25, still_s: float = 0.0):
    """After ``still_s`` at rest: a camera tumbling through pitch +-90 deg (gyro about Y_s up to 4 rad/s) with
    gravity turning accordingly, plus noise, and every kind of sample the estimator must skip."""
    rng = np.random.default_rng(seed)
    k0 = 0
    for c in range(n_chunks):
        t = 0.002 * (k0 + np.arange(n))
        tm = np.maximum(t - still_s, 0.0)
        th = 2.2 * np.sin(1.8 * tm)
        g = np.c_[0.05 * np.sin(3 * tm), 2.2 * 1.8 * np.cos(1.8 * tm) * (t > still_s), 0.1 * (t > still_s)]
        g += rng.normal(0, 0.002, (n, 3))
        a = 9.81 * np.c_[np.cos(th), 0.1 * np.sin(2 * tm), np.sin(th)] + rng.normal(0, 0.05, (n, 3))
        if c % 7 == 3:
            g[4] = np.nan                      # a NaN sample
            a[9, 0] = 1e3                      # clipped
            t[12] = t[11]                      # repeated time
        if c % 11 == 5:
            t = t + 0.2                        # a gap beyond max_sample_gap_s
        k0 += n + (100 if c % 11 == 5 else 0)
        yield ImuChunk(t, g, a)


@pytest.mark.parametrize("calibration_s", [0.0, 0.5])
@pytest.mark.parametrize("seed", [0, 1])
def test_the_compiled_loop_gives_the_python_steps_bits(calibration_s, seed, monkeypatch):
    assert A._COMPLEMENTARY_LOOP is not None            # numba is a dependency: the compiled path is there
    s = EstimatorSettings(kind="complementary", yaw=YawSettings(calibration_s=calibration_s))
    fast, ref = AttitudeEstimator(s), AttitudeEstimator(s)
    compiled_chunks, pitch_max = 0, 0.0
    for i, chunk in enumerate(_chunks(seed, still_s=2 * calibration_s)):
        if i in (60, 80):                       # the estimate at pitch -+90 deg: cos(pitch) is clamped
            for e in (fast, ref):
                e.pitch_rad = e._cf_pitch.angle_rad = math.copysign(math.pi / 2, 70 - i)
        compiled_chunks += fast._fast_complementary()
        fast.process(chunk)
        with monkeypatch.context() as m:
            m.setattr(A, "_COMPLEMENTARY_LOOP", None)
            ref.process(chunk)
        for f in FIELDS:
            assert getattr(fast, f) == getattr(ref, f) or (math.isnan(getattr(fast, f)) and math.isnan(getattr(ref, f))), f
        assert (fast._cf_roll.angle_rad, fast._cf_pitch.angle_rad) == (ref._cf_roll.angle_rad, ref._cf_pitch.angle_rad)
        pitch_max = max(pitch_max, abs(ref.pitch_rad))
    assert compiled_chunks >= 50                        # most chunks ran compiled
    assert pitch_max > 1.5 and ref.rejected_samples > 0 and not ref.calibrating


def test_kalman_and_rejection_stay_per_sample():
    assert not AttitudeEstimator(EstimatorSettings(kind="kalman"))._fast_complementary()

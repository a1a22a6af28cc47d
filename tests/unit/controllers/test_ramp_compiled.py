"""The compiled ramp evaluation (numba, controllers/models/tmc4361a.py ``_eval_ahead``) against the numpy path it
replaces: the same (x, v, a) bit for bit, tick after tick, for velocity and positioning ramps with replans at random
times (the twin's drives and predictive's chip model call it every tick)."""
from __future__ import annotations

import numpy as np
import pytest

import controllers.models.tmc4361a as T

LIMITS = T.RampLimits(vmax_rad_s=12.0, amax_rad_s2=40.0, dmax_rad_s2=30.0, bow1_rad_s3=900.0, bow2_rad_s3=600.0,
                      bow3_rad_s3=700.0, bow4_rad_s3=500.0)


def _trace(gen_cls, targets, dt, n, monkeypatch, compiled: bool):
    with monkeypatch.context() as mp:
        if not compiled:
            mp.setattr(T, "_eval_ahead", None)
        g = gen_cls(LIMITS, x0=0.3)
        out = []
        for tgt, m in zip(targets, n):
            if gen_cls is T.VelocityRampGenerator:
                g.set_target(tgt)
            else:
                g.set_target_position(tgt)
            out.append(np.concatenate(g.sample_ahead(dt, int(m))))
            out.append(np.array([g.x, g.v, g.a, g.t]))
        return np.concatenate(out)


@pytest.mark.parametrize("gen_cls", [T.VelocityRampGenerator, T.PositionRampGenerator])
def test_compiled_ramp_matches_the_numpy_path_bit_for_bit(gen_cls, monkeypatch):
    if T._eval_ahead is None:
        pytest.skip("numba not available (or PTZ_TWIN_KERNEL=python): only the numpy path exists")
    rng = np.random.default_rng(7)
    scale = 14.0 if gen_cls is T.VelocityRampGenerator else 3.0
    targets = rng.uniform(-scale, scale, 300)
    targets[::7] = targets[::7 - 1][: len(targets[::7])]       # repeated targets: the profile is kept
    n = rng.integers(1, 60, 300)
    a = _trace(gen_cls, targets, 1e-3, n, monkeypatch, compiled=True)
    b = _trace(gen_cls, targets, 1e-3, n, monkeypatch, compiled=False)
    assert a.shape == b.shape and np.array_equal(a, b)
    assert np.ptp(a) > 1.0                                      # the ramps moved (not a trivial comparison)

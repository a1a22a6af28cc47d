"""A time's base motion never depends on the other times of the call: the loop samples the trajectory for a block
of ticks at once (twin/loop/parts.py BaseServoPart), which must give the numbers of tick-by-tick sampling. Every
built-in scenario, bare and behind the power-on still phase (twin/run.py StillFirst), at the start, across the
end of the fade-in and later; bit for bit."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from scenarios.loader import load
from twin.run import StillFirst

FIELDS = ("pos_ned_m", "vel_ned_m_s", "acc_ned_m_s2", "euler_rad", "euler_rate_rad_s", "euler_acc_rad_s2")
H, NODES, N_TICK, TICKS = 1e-3, np.arange(0, 51, 5), 50, 12
SCENARIOS = sorted(p.stem for p in (Path(__file__).resolve().parents[3] / "scenarios").glob("*.toml"))


@pytest.mark.parametrize("name", SCENARIOS)
def test_block_sampling_equals_tick_by_tick(name):
    base = load(name).make_base()
    for traj in (base, StillFirst(base, 24.2)):
        settle = float(getattr(traj, "settle_s", 0.0))
        for t0 in sorted({0.0, max(settle - 0.3, 0.0), 33.3}):
            s0 = int(round(t0 / H / N_TICK)) * N_TICK
            ticks = (s0 + N_TICK * np.arange(TICKS)) * H
            block = traj.sample((ticks[:, None] + H * NODES[None, :]).ravel())
            for j in range(TICKS):
                one = traj.sample(ticks[j] + H * NODES)
                for f in FIELDS:
                    assert np.array_equal(getattr(block, f)[j * len(NODES):(j + 1) * len(NODES)], getattr(one, f)), \
                        (name, type(traj).__name__, t0, j, f)

"""Several ticks per compiled call (Twin._run_open_loop, twin/loop/kernel.py ``ticks``) against tick by tick.

A controller that declares its command independent of its inputs (``constant_command``: the hold baseline) runs in
blocks of BaseServoPart.BLOCK_TICKS ticks: the MPU-6050 model on a block's samples at once, the drives' plans for
all its ticks at once, the base feed-forward in the compiled loop. The physics must not move: the same run tick by
tick (the same controller without the declaration) gives the same bits in every recorded column, the IMU stream, the
final MuJoCo state and the drives' and sensors' state, on a boat whose tilt stepper loses steps (electrical model),
the ideal drive, and a constant non-zero command (both ramps accelerate and cruise across block boundaries), over a
run that is not a whole number of blocks and a second run continuing the first.
"""
from __future__ import annotations

import numpy as np
import pytest

import twin.loop.kernel as K
import twin.run as tr
from controllers.core.interface import Command, HoldController
from scenarios.loader import load
from twin.loop.twin import SimulationUnstableError, Twin

from test_kernel_equivalence import _same   # noqa: E402  (this folder's sibling: the table comparison)

LOSING = {"model.drive.tilt.stepper.holding_torque_nm": 0.005, "model.drive.tilt.stepper.electrical": True}


class TickByTickHold(HoldController):
    constant_command = None


class Slew(HoldController):
    """Both axes commanded at a constant rate (the ramps accelerate, then cruise)."""
    constant_command = Command(0.1, -0.05)

    def step(self, imu, encoders, t_s):
        return Command(0.1, -0.05)


class TickBySlew(Slew):
    constant_command = None


def _run(controller, overrides, seed=2):
    s = load("boat")
    tw = Twin(tr.twin_config(s, overrides), s.make_base(), seed=seed)
    recs = [tw.run(controller, 1.55), tw.run(controller, 0.8)]   # 31 ticks (a block and 11), then 16 more
    return tw, recs


@pytest.mark.parametrize("overrides", [LOSING, {"model.drive.pan.stepper.ideal": True},
                                       {"model.drive.command_latency_s": 0.05}, {"model.drive.command_latency_s": 0.0}],
                         ids=["losing-steps", "ideal-pan", "arrives-at-the-tick-end", "no-latency"])
@pytest.mark.parametrize("blocks,ticks", [(HoldController, TickByTickHold), (Slew, TickBySlew)], ids=["hold", "slew"])
def test_blocks_give_the_same_run_as_tick_by_tick(overrides, blocks, ticks, monkeypatch):
    calls = []
    real = K.ticks
    monkeypatch.setattr(K, "ticks", lambda *a: calls.append(a[3]) or real(*a))
    fast, fast_recs = _run(blocks(), overrides)
    assert calls[:3] == [20, 11, 16]                     # the blocks ran: 20 + 11 ticks, then 16
    n_calls = len(calls)
    ref, ref_recs = _run(ticks(), overrides)
    assert len(calls) == n_calls                         # ... and the reference went tick by tick
    if overrides is LOSING:
        assert ref.lost_steps()["tilt"] > 0              # the slip branch ran
    for a, b in zip(fast_recs, ref_recs):
        for name in ("ticks", "fine", "imu", "diagnostics"):
            _same(getattr(a, name), getattr(b, name), name)
    for v in ("qpos", "qvel", "qacc", "ctrl", "qfrc_applied", "sensordata", "qacc_warmstart"):
        assert np.array_equal(getattr(fast.d, v), getattr(ref.d, v)), v
    assert fast.d.time == ref.d.time and fast.step_index == ref.step_index and fast.tick_index == ref.tick_index
    for axis in ("pan", "tilt"):
        p, q = fast.drives[axis], ref.drives[axis]
        assert (p.lost_steps, p.slip_offset_rad, p.phase_currents_a, p.last_target_rad_s) == \
               (q.lost_steps, q.slip_offset_rad, q.phase_currents_a, q.last_target_rad_s)
        assert (p.ramp.x, p.ramp.v, p.ramp.a, p.ramp.t) == (q.ramp.x, q.ramp.v, q.ramp.a, q.ramp.t)
        assert list(p._pending) == list(q._pending)
    assert fast.encoder_part.latest == ref.encoder_part.latest
    # what the next tick reads: the last tick's samples waited, as tick by tick
    a, b = fast.observe(), ref.observe()
    for x, y in zip((a[0].t_s, a[0].gyro_rad_s, a[0].accel_m_s2), (b[0].t_s, b[0].gyro_rad_s, b[0].accel_m_s2)):
        assert len(x) > 0 and np.array_equal(x, y)
    assert a[1:] == b[1:]


def test_a_slew_in_blocks_moves_the_ramps_across_block_boundaries():
    tw, (rec, _) = _run(Slew(), {})
    v = rec.ticks["pan_ramp_rate_rad_s"]
    assert v[0] < v[25] and v[-1] > 0.0                  # the ramp accelerated through the first block's end


def test_an_unstable_run_in_blocks_stops_with_the_twins_error():
    # The belt 10^5 x stiffer than the default (tests/integration/test_twin_loop.py): the hold controller in blocks.
    s = load("still")
    tw = Twin(tr.twin_config(s, {"model.gimbal.pan_belt_stiffness_nm_rad": 5e5}), s.make_base())
    with pytest.raises(SimulationUnstableError, match="unstable near t = "):
        tw.run(HoldController(), 2.0)


def test_the_feed_forward_product_is_the_same_compiled_and_close_to_blas():
    """BaseDrive.feedforward sums M_bb qdd in a fixed order (numpy elementwise), the compiled loop in the same order:
    the same bits; numpy's BLAS product (another order, fused multiply-adds) within a few roundings."""
    s = load("boat")
    tw = Twin(tr.twin_config(s, {}), s.make_base(), seed=1)
    tw.run(HoldController(), 0.3)
    rng = np.random.default_rng(0)
    qd, qdd = rng.normal(size=(50, 6)), rng.normal(size=(50, 6)) * 3.0
    bd = tw.base
    a = bd.feedforward(qd, qdd)
    b = np.empty_like(a)
    K.base_feedforward(bd.mass_matrix(), int(bd.dofs[0]), tw.d.qfrc_bias, qd, qdd, bd.kv, b, 0, len(qd))
    assert np.array_equal(a, b)
    M = tw.mass_matrix()[np.ix_(bd.dofs, bd.dofs)]
    blas = qdd @ M.T + tw.d.qfrc_bias[bd.dofs] + qd * bd.kv
    assert np.allclose(a, blas, rtol=1e-13, atol=1e-12 * np.abs(blas).max())
    assert not np.allclose(a, blas - 1e-9 * np.abs(blas).max(), rtol=0, atol=1e-10 * np.abs(blas).max())


def test_an_observe_before_the_run_is_not_read_twice():
    """The caller looked at the tick's inputs before handing the loop to run(): the same run as tick by tick."""
    outs = []
    for c in (HoldController(), TickByTickHold()):
        s = load("boat")
        tw = Twin(tr.twin_config(s, {}), s.make_base(), seed=5)
        tw.run(c, 0.3)
        tw.observe()
        outs.append(tw.run(c, 0.6).imu)
    _same(outs[0], outs[1], "imu")

"""The loop as a scheduler (twin/loop/): a caller-owned loop, reset, the MCU part, the period rules, declared signals.

Oracles: a second way of running the same physics (run() vs observe/advance, a fresh twin vs reset(), an MCU part
that only forwards the MCPU's message vs the thesis' direct path) must give the same numbers, bit for bit where
the arithmetic is the same.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from controllers.core.interface import Command, HoldController
from controllers.core.validation import ParameterError
from controllers.registry import ControllerContext, make, names
from scenarios.motion.base import StillBase
from scenarios.motion.shaker import ShakerMotion
from twin.loop.twin import Twin, TwinConfig
from twin.plant.model import ModelConfig
from twin.plant.params import LoopParams
import twin.run as tr


def _shaker():
    return ShakerMotion.from_dict({})


class _Sine:
    """A v1 controller: pan/tilt velocity sines (no feedback), so runs differ only through the plant."""

    name = "sine"

    def step(self, imu, enc, t_s):
        return Command(0.4 * math.sin(2 * math.pi * 0.7 * t_s), 0.3 * math.cos(2 * math.pi * 1.1 * t_s),
                       {"n_imu": float(len(imu))})


def test_a_caller_owned_loop_gives_the_recorded_run_bit_for_bit():
    a = Twin(TwinConfig(), _shaker(), seed=4)
    rec = a.run(_Sine(), 1.0)
    b = Twin(TwinConfig(), _shaker(), seed=4)
    ctrl, pan, cmds = _Sine(), [], []
    for _ in range(rec.n):
        imu, enc, t_s = b.observe()
        assert b.observe()[0] is imu                           # idempotent within a tick
        cmd = ctrl.step(imu, enc, t_s)
        pan.append(enc.pan_rad)
        cmds.append(cmd.pan_rate_rad_s)
        b.advance(cmd)
    np.testing.assert_array_equal(rec.ticks["pan_encoder_rad"], pan)
    np.testing.assert_array_equal(rec.ticks["pan_cmd_rad_s"], cmds)
    np.testing.assert_array_equal(a.d.qpos, b.d.qpos)


def test_reset_gives_the_power_on_state_of_a_fresh_twin():
    fresh = Twin(TwinConfig(), _shaker(), seed=2)
    r1 = fresh.run(_Sine(), 0.5)
    used = Twin(TwinConfig(), _shaker(), seed=9)
    used.run(_Sine(), 0.7)
    used.reset(seed=2)
    r2 = used.run(_Sine(), 0.5)
    for k in ("pan_rad", "tilt_rad", "pan_encoder_rad", "cam_quat_ned_wxyz"):
        np.testing.assert_array_equal(r1.ticks[k], r2.ticks[k])
    np.testing.assert_array_equal(r1.imu["accel_m_s2"], r2.imu["accel_m_s2"])
    with pytest.raises(ValueError, match="seed"):
        used.reset(seed=-1)


class _Forward:
    """An MCU part that writes the latest MCPU message to the TMC4361A unchanged (what the thesis' MCU does)."""

    def __init__(self, period_s):
        self.period_s = period_s
        self.calls = 0

    def reset(self, seed=None):
        self.calls = 0

    def step(self, enc, message, t_s):
        self.calls += 1
        return Command(0.0, 0.0) if message is None else Command(message.pan_rate_rad_s, message.tilt_rate_rad_s)


class _WithMcu(_Sine):
    def __init__(self, mcu):
        self.mcu = mcu


def test_a_forwarding_mcu_at_the_physics_rate_reproduces_the_direct_i2c_path():
    """With the MCU polling every step, the message reaches the TMC4361A at the same step as the I2C latency
    delivers it on the direct path: the runs agree (the ramp is planned in 1-step pieces instead of one block)."""
    loop = LoopParams(encoder_dt_s=0.001)
    cfg = TwinConfig(model=ModelConfig(loop=loop))
    direct = Twin(cfg, _shaker(), seed=1).run(_Sine(), 1.0)
    mcu = _Forward(0.001)
    via_mcu = Twin(cfg, _shaker(), seed=1).run(_WithMcu(mcu), 1.0)
    assert mcu.calls == 1000
    assert via_mcu.placement["mcu_part"] and via_mcu.placement["mcu_period_s"] == pytest.approx(0.001)
    assert not direct.placement["mcu_part"]
    for k in ("pan_rad", "tilt_rad", "pan_encoder_rad", "tilt_rotor_rad"):
        np.testing.assert_allclose(via_mcu.ticks[k], direct.ticks[k], rtol=0, atol=1e-9)
    # the target column: the VMAX in effect at the tick instant (MCU) vs after this tick's latency (direct)
    np.testing.assert_array_equal(via_mcu.ticks["pan_target_rad_s"][1:], direct.ticks["pan_target_rad_s"][:-1])


def test_an_mcu_at_the_tick_rate_sees_the_message_one_tick_late():
    """Polling at 20 Hz, the MCU finds the message that left at t_i (arriving at t_i + latency) only at t_i+1:
    the drive's target then lags the MCPU's command by exactly one tick."""
    rec = Twin(TwinConfig(model=ModelConfig(loop=LoopParams(encoder_dt_s=0.05))), StillBase(), seed=0).run(
        _WithMcu(_Forward(0.05)), 0.5)
    cmd, target = rec.ticks["pan_cmd_rad_s"], rec.ticks["pan_target_rad_s"]
    np.testing.assert_array_equal(target[2:], cmd[1:-1])


@pytest.mark.parametrize("overrides, match", [
    ({"model.loop.controller_dt_s": 0.002}, "truth_dt_s"),            # issue 10: was NaN warnings + a traceback
    ({"model.loop.controller_dt_s": 0.02}, "controller.pan_pid.h_s"),  # the PIDs run at 50 ms
])
def test_period_combinations_that_cannot_work_are_refused_naming_the_key(overrides, match):
    with pytest.raises(ParameterError, match=match):
        tr.run("shakespear", "thesis", duration_s=1.0, overrides=overrides, baseline=False)


def test_a_faster_loop_runs_when_the_periods_agree():
    r = tr.run("shakespear", "thesis", duration_s=2.0, baseline=False, overrides={
        "model.loop.controller_dt_s": 0.01, "controller.pan_pid.h_s": 0.01, "controller.tilt_pid.h_s": 0.01,
        "controller.pan_pid.gains.tt_s": 0.05, "controller.tilt_pid.gains.tt_s": 0.05})
    assert r.metrics["placement"]["mcpu_period_s"] == pytest.approx(0.01)
    assert len(r.ticks["t_s"]) == 200 and np.isfinite(r.ticks["pan_rad"]).all()


@pytest.mark.parametrize("mcu_period_s, match", [(0.003, "divides"), (0.0005, "whole number")])
def test_mcu_periods_that_cannot_work_are_refused(mcu_period_s, match):
    with pytest.raises(ParameterError, match=match):
        Twin(TwinConfig(), StillBase()).run(_WithMcu(_Forward(mcu_period_s)), 0.1)


def _ctx(name="pid-joint"):
    from twin.drives.stepper import ramp_limits
    from twin.plant.params import DriveParams
    d = DriveParams()
    return ControllerContext(desired_euler_rad=(0.0, -0.1, 0.0), scenario="t",
                             reference_fn=(lambda t: (0.1, -0.2)) if name == "pid-joint" else None,
                             drive_limits={a: ramp_limits(getattr(d, a)) for a in ("pan", "tilt")})


@pytest.mark.parametrize("name", names())
def test_every_registered_controller_declares_exactly_the_signals_it_publishes(name):
    r = tr.run("shakespear" if name != "pid-joint" else "step-pan-5", name, duration_s=4.0, baseline=False)
    if name == "oracle":                     # built only inside a run (it reads the twin's truth)
        from twin.oracle import PreviewOracle
        assert set(r.diagnostics) == set(PreviewOracle.signals)
        return
    ctrl = make(name, _ctx(name))
    assert set(r.diagnostics) == set(ctrl.signals)
    assert ctrl.period_s == pytest.approx(0.05) and ctrl.mcu is None


def test_an_undeclared_signal_is_refused():
    class Liar(_Sine):
        signals = ("other",)
        period_s = 0.05
        mcu = None

        def reset(self, seed=None):
            pass
    with pytest.raises(ParameterError, match="undeclared signals"):
        Twin(TwinConfig(), StillBase()).run(Liar(), 0.2)


def test_unknown_controller_names_list_the_registered_ones():
    with pytest.raises(ParameterError, match="available: thesis, thesis-complementary"):
        make("thesis-x", _ctx())
    assert names()[:2] == ["thesis", "thesis-complementary"] and "hold" in names()
    assert isinstance(make("hold", replace(_ctx(), period_s=0.01)), HoldController)


def test_a_latency_between_physics_steps_is_refused_naming_the_key():
    """0.0085 s would run as 8 ms (1 ms physics step) without a word: refused instead (issue 13, bad input)."""
    import twin.run as tr
    from controllers.core.validation import ParameterError
    with pytest.raises(ParameterError, match=r"model\.drive\.command_latency_s = 0\.0085"):
        tr.run("boat", "hold", duration_s=1.0, baseline=False, overrides={"model.drive.command_latency_s": 0.0085})

"""The compiled per-step kernel (twin/loop/kernel.py) against the Python reference (TwinConfig(kernel="python")).

The physics must not move: with the same seed both paths give the same run bit for bit (every recorded column, the
IMU stream, the drives' slip bookkeeping and phase currents, the final MuJoCo state), on runs that exercise every
branch of the kernel: a boat whose tilt stepper loses steps (holding torque cut to 5 mN m, so the load angle passes pi) on
the electrical model, the ideal drive, and a controller with an MCU part (the kernel called per MCU period).
"""
from __future__ import annotations

import numpy as np
import pytest

import twin.run as tr
from controllers.core.interface import Command, HoldController
from controllers.core.validation import ParameterError
from scenarios.loader import load
from twin.loop.twin import Twin, TwinConfig

#: a boat whose tilt stepper slips (holding torque 0.005 instead of 0.196 N m) on the electrical model (eqs 6.1-6.3);
#: pan on the load-angle model
LOSING = {"model.drive.tilt.stepper.holding_torque_nm": 0.005, "model.drive.tilt.stepper.electrical": True}


def _same(a: dict, b: dict, what: str) -> None:
    assert a.keys() == b.keys(), what
    for k in a:
        x, y = np.asarray(a[k]), np.asarray(b[k])
        assert x.shape == y.shape, f"{what}[{k}]"
        assert np.array_equal(x, y, equal_nan=True), f"{what}[{k}] differs by {np.nanmax(np.abs(x - y))}"


def _both(scenario, duration_s, overrides, controller="thesis", seed=2):
    return [tr.run(scenario, controller=controller, duration_s=duration_s, seed=seed, baseline=False,
                   overrides={**overrides, "kernel": k}) for k in ("python", "numba")]


def test_a_boat_that_loses_steps_runs_bit_identically_on_both_kernels():
    ref, fast = _both("boat", 6.0, LOSING)
    assert ref.ticks["tilt_lost_steps"][-1] > 0          # the slip branch ran
    for name in ("ticks", "fine", "imu", "diagnostics"):
        _same(getattr(ref, name), getattr(fast, name), name)
    assert ref.metrics["los_error_deg"] == fast.metrics["los_error_deg"]


@pytest.mark.parametrize("overrides", [{"model.drive.pan.stepper.ideal": True},
                                       {"model.drive.tilt.stepper.electrical": True}])
def test_the_drive_variants_and_the_final_state_agree(overrides):
    s = load("boat")
    twins = []
    for k in ("python", "numba"):
        cfg = tr.twin_config(s, {**overrides, "kernel": k})
        tw = Twin(cfg, s.make_base(), seed=4)
        rec = tw.run(HoldController(), 1.5)
        twins.append((tw, rec))
    (a, ra), (b, rb) = twins
    _same(ra.ticks, rb.ticks, "ticks")
    _same(ra.imu, rb.imu, "imu")
    for v in ("qpos", "qvel", "qacc", "ctrl", "sensordata", "qacc_warmstart"):
        assert np.array_equal(getattr(a.d, v), getattr(b.d, v)), v
    assert a.d.time == b.d.time
    assert a.encoder_part.latest == b.encoder_part.latest        # angles and the time of the last encoder instant
    for axis in ("pan", "tilt"):
        da, db = a.drives[axis], b.drives[axis]
        assert (da.slip_offset_rad, da.lost_steps, da.phase_currents_a) == \
               (db.slip_offset_rad, db.lost_steps, db.phase_currents_a)
        assert da._prev_cmd_rad == db._prev_cmd_rad and da._prev_rotor_rad == db._prev_rotor_rad


class _Sweep:
    """An MCPU part commanding a slow pan sweep, with an MCU part at 5 ms that forwards it with a gain."""

    name, period_s, signals = "sweep", 0.05, ()

    class _Mcu:
        period_s = 0.005

        def reset(self, seed=None):
            pass

        def step(self, encoders, message, t_s):
            u = 0.0 if message is None else message.pan_rate_rad_s
            return Command(1.5 * u - 0.2 * encoders.pan_rad, 0.3 * np.sin(4.0 * t_s))

    mcu = _Mcu()

    def reset(self, seed=None):
        pass

    def step(self, imu, encoders, t_s):
        return Command(0.4 * np.sin(2.0 * t_s), 0.0)


def test_the_mcu_path_calls_the_kernel_per_mcu_period_and_agrees():
    s = load("boat")
    recs = [Twin(tr.twin_config(s, {"kernel": k}), s.make_base(), seed=1).run(_Sweep(), 1.0)
            for k in ("python", "numba")]
    assert np.nanmax(np.abs(recs[0].ticks["pan_target_rad_s"])) > 0.05      # the MCU's commands moved the drive
    _same(recs[0].ticks, recs[1].ticks, "ticks")
    _same(recs[0].fine, recs[1].fine, "fine")


def test_an_unknown_kernel_is_refused_with_the_allowed_names():
    with pytest.raises(ParameterError, match=r"TwinConfig.kernel = 'fortran' is not allowed; expected one of numba"):
        TwinConfig(kernel="fortran")

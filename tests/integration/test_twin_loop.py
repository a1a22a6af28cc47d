"""The loop and the model as a whole: scenes compile, base tracking, determinism, identification, bad input."""
from __future__ import annotations

import math
import warnings

import mujoco
import numpy as np
import pytest

import models
from controllers.core.interface import HoldController
from scenarios.motion.base import BaseMotion, BaseTrajectory, StillBase
from scenarios.motion.boat import BoatMotion
from twin.thesis.identify import identify
from twin.plant.model import ModelConfig, MountParams
from twin.plant.params import AxisDriveParams, GimbalParams, LoopParams, StepperParams
from twin.loop.twin import SimulationUnstableError, Twin, TwinConfig
from controllers.core.validation import ParameterError

DEG = math.pi / 180
BASE_POS_TOL_M = 1e-4      # issue 2: RMS base pose error on the boat motion
BASE_ANG_TOL_RAD = 1e-4
ID_REL_TOL = 0.15          # issue 2: identification within +-15 % of Fig. 6.5


def _no_warnings(m, d) -> None:
    assert all(int(w.number) == 0 for w in d.warning), [int(w.number) for w in d.warning]


@pytest.mark.parametrize("path", sorted(str(p.relative_to(models.ROOT)) for p in models.ROOT.rglob("*.xml")
                                        if "scene" in p.name or p.parent.name == "robot_arm"))
def test_every_scene_file_compiles_and_steps_1s_without_warnings(path):
    m = mujoco.MjModel.from_xml_path(str(models.path(path)))
    d = mujoco.MjData(m)
    mujoco.mj_step(m, d, int(round(1.0 / m.opt.timestep)))
    _no_warnings(m, d)
    assert np.isfinite(d.qpos).all()


@pytest.mark.parametrize("decoupled", [False, True])
def test_assembled_scenes_compile_and_step_1s_without_warnings(decoupled):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        twin = Twin(TwinConfig(model=ModelConfig(decoupled=decoupled)), StillBase())
        twin.run(HoldController(), 1.0)
    _no_warnings(twin.m, twin.d)


def test_base_follows_the_boat_motion_physically():
    boat = BoatMotion.from_dict({"sea_state": 5, "wave_heading_deg": 60, "seed": 3})
    twin = Twin(TwinConfig(model=ModelConfig(mount=MountParams(lever_arm_frd_m=(1.0, 0.0, -3.0)))), boat, seed=3)
    rec = twin.run(HoldController(), 20.0)
    T = rec.ticks
    truth = boat.sample(T["t_s"])
    pos_err = T["base_pos_ned_m"] - truth.pos_ned_m
    ang_err = T["base_euler_rad"] - truth.euler_rad
    ang_err[:, 2] = (ang_err[:, 2] + math.pi) % (2 * math.pi) - math.pi
    assert np.sqrt(np.mean(pos_err ** 2)) < BASE_POS_TOL_M
    assert np.sqrt(np.mean(ang_err ** 2)) < BASE_ANG_TOL_RAD
    # ... and it really moves: RMS roll of a sea state 5 quartering sea is well above 0.5 deg.
    assert np.sqrt(np.mean(truth.euler_rad[:, 0] ** 2)) > 0.5 * DEG


def test_gyro_sees_the_boat_motion():
    """The IMU is not blind to the base (a mocap base would read ~0 here)."""
    boat = BoatMotion.from_dict({"sea_state": 4, "wave_heading_deg": 90, "seed": 1})
    twin = Twin(TwinConfig(), boat, seed=1)
    rec = twin.run(HoldController(), 10.0)
    gyro = rec.imu["gyro_rad_s"]
    w = boat.sample(rec.imu["t_s"]).omega_frd_rad_s()          # camera held still: body rates = base rates
    w_sensor = np.stack([-w[:, 2], w[:, 1], w[:, 0]], 1)        # FRD -> sensor (X_s = -z_b, Z_s = x_b)
    rms = np.sqrt(np.mean(w_sensor ** 2))
    assert rms > 0.01
    # 500 Hz MPU output vs truth: DLPF delay, bias and noise keep them apart by < 20 % of the signal.
    assert np.sqrt(np.mean((gyro - w_sensor) ** 2)) < 0.2 * rms


def test_same_seed_gives_identical_results_and_another_seed_differs():
    def run(seed):
        boat = BoatMotion.from_dict({"sea_state": 4, "wave_heading_deg": 90, "seed": seed})
        rec = Twin(TwinConfig(), boat, seed=seed).run(HoldController(), 2.0)
        return rec
    a, b, c = run(7), run(7), run(8)
    for k in ("cam_quat_ned_wxyz", "pan_encoder_rad", "base_pos_ned_m"):
        np.testing.assert_array_equal(a.ticks[k], b.ticks[k])
    np.testing.assert_array_equal(a.imu["gyro_rad_s"], b.imu["gyro_rad_s"])
    assert not np.array_equal(a.imu["gyro_rad_s"], c.imu["gyro_rad_s"])


def test_a_second_run_continues_from_the_current_state_with_rows_from_zero_and_the_true_time():
    """Twin.run twice (1 s, then 1 s) is one 2 s run of the same seed: the second recorder's rows start at 0, its
    time column carries on at 1 s, its IMU stream starts where the first one's ended (no sample twice, none lost)."""
    def twin():
        return Twin(TwinConfig(), BoatMotion.from_dict({"sea_state": 4, "wave_heading_deg": 60, "seed": 2}), seed=2)
    whole = twin().run(HoldController(), 2.0)
    tw = twin()
    first, second = tw.run(HoldController(), 1.0), tw.run(HoldController(), 1.0)
    assert second.ticks["t_s"].size == 20 and second.ticks["t_s"][0] == pytest.approx(1.0, abs=1e-12)
    assert second.fine["t_s"][0] == pytest.approx(1.0, abs=1e-12)
    for tab in ("ticks", "fine", "imu"):
        for k, v in getattr(whole, tab).items():
            np.testing.assert_array_equal(np.concatenate((getattr(first, tab)[k], getattr(second, tab)[k])), v,
                                          err_msg=f"{tab}[{k!r}]")


@pytest.mark.parametrize("axis", ["pan", "tilt"])
def test_identification_reproduces_fig_6_5(axis):
    """Fig. 6.5 identified the drive with the profile both axes shared on the bench; the default tilt is the
    fitted camera's (slower: a = 23 rad/s, twin/thesis/tilt_fit.py), so tilt is identified with the ideal-tilt
    preset, the profile equal to pan's."""
    cfg = None
    if axis == "tilt":
        from controllers.core.overrides import apply_overrides
        cfg = apply_overrides(TwinConfig(), {"model.drive.preset": "ideal-tilt"})
    r = identify(axis, config=cfg)
    assert r.a_rad_s == pytest.approx(35.0, rel=ID_REL_TOL)
    assert r.delay_s == pytest.approx(0.025, rel=ID_REL_TOL)
    assert r.residual_rel < 0.05            # the first-order model describes the S-ramp response well


@pytest.mark.parametrize("make, field", [
    (lambda: GimbalParams(camera_mass_kg=-1.0), "GimbalParams.camera_mass_kg"),
    (lambda: GimbalParams(pan_ratio=0.0), "GimbalParams.pan_ratio"),
    (lambda: GimbalParams(tilt_min_rad=0.3, tilt_max_rad=-1.0), "GimbalParams.tilt_min_rad/tilt_max_rad"),
    (lambda: LoopParams(controller_dt_s=0.0505), "LoopParams.controller_dt_s"),
    (lambda: LoopParams(physics_dt_s=0.002), "LoopParams.physics_dt_s"),
    (lambda: StepperParams(full_steps_per_rev=201), "StepperParams.full_steps_per_rev"),
    (lambda: AxisDriveParams(vmax_rad_s=float("nan")), "AxisDriveParams.vmax_rad_s"),
    (lambda: MountParams(lever_arm_frd_m=(0, 0)), "MountParams.lever_arm_frd_m"),
])
def test_invalid_parameters_name_the_field_and_value(make, field):
    with pytest.raises(ParameterError) as e:
        make()
    assert field in str(e.value) and "expected" in str(e.value)


class NanBase(BaseTrajectory):
    name = "nan"

    def sample(self, t_s):
        t = np.atleast_1d(np.asarray(t_s, float))
        z = np.zeros((len(t), 3))
        m = BaseMotion.__new__(BaseMotion)          # bypass BaseMotion's own check: a buggy trajectory
        for k, v in dict(t_s=t, pos_ned_m=z + np.nan, vel_ned_m_s=z, acc_ned_m_s2=z, euler_rad=z,
                         euler_rate_rad_s=z, euler_acc_rad_s2=z).items():
            object.__setattr__(m, k, v)
        return m

    def describe(self):
        return {}


def test_nan_in_a_trajectory_is_a_clear_error():
    with pytest.raises(ValueError, match="non-finite position"):
        Twin(TwinConfig(), NanBase())


def test_an_unstable_simulation_stops_with_an_error_not_nan():
    # A belt 10^5 x stiffer than the default is far beyond the explicit spring's stability at 1 ms.
    cfg = TwinConfig(model=ModelConfig(gimbal=GimbalParams(pan_belt_stiffness_nm_rad=5e5)))
    with pytest.raises(SimulationUnstableError, match="unstable"):
        Twin(cfg, StillBase()).run(HoldController(), 2.0)


def test_bad_duration_and_initial_tilt_are_rejected():
    twin = Twin(TwinConfig(), StillBase())
    with pytest.raises(ValueError, match="duration_s"):
        twin.run(HoldController(), float("nan"))
    with pytest.raises(ValueError, match="initial_tilt_rad"):
        Twin(TwinConfig(initial_tilt_rad=0.5), StillBase())

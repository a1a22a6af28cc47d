"""The oracle (twin/oracle.py): its pieces against independent oracles, and what it reaches on the twin.

- joint angles from an optical axis vs the twin's own forward kinematics (MuJoCo, any chassis attitude);
- the ramp inversion vs the TMC4361A generator simulated step by step (VelocityRampGenerator, controllers/models/tmc4361a.py);
- the stability bound dv_max vs the ramp planner's own durations;
- a step on a still base converges (no limit cycle), without lost steps;
- nothing in controllers/ reads the truth handed to the oracle.
"""
from __future__ import annotations

import math
import pathlib
from dataclasses import replace

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import twin.run as tr
from scenarios.loader import load
from scenarios.motion.base import StillBase
from controllers.models.tmc4361a import RampLimits, VelocityRampGenerator, plan_velocity_ramp
from twin.loop.twin import Twin, TwinConfig
from controllers.models.ramp_inversion import RampModel, max_rate_step, root_near
from controllers.pointing.axis import pan_tilt_from_axis
from twin.plant.params import DriveParams

DEG = math.pi / 180


def _limits(axis="tilt"):
    p = getattr(DriveParams(), axis)
    return RampLimits(p.vmax_rad_s, p.amax_rad_s2, p.dmax_rad_s2, p.bow1_rad_s3, p.bow2_rad_s3, p.bow3_rad_s3,
                      p.bow4_rad_s3)


@pytest.mark.parametrize("pan_deg, tilt_deg", [(0, 0), (35, -20), (-120, 15), (170, -85), (90, -45)])
def test_joint_angles_for_an_axis_invert_the_twins_kinematics(pan_deg, tilt_deg):
    """pan*/tilt* of the axis in the chassis (controllers/pointing/axis.py, what predictive and the oracle use)
    against the twin's own kinematics."""
    tw = Twin(TwinConfig(initial_pan_rad=pan_deg * DEG, initial_tilt_rad=tilt_deg * DEG), StillBase())
    mujoco.mj_kinematics(tw.m, tw.d)
    R_c = tw.body_R_ned_from_frd("chassis")[None]
    axis = tw.body_R_ned_from_frd("tilt")[:, 0][None]          # the camera's optical axis (FRD x) in NED
    pan, tilt = (np.array([v]) for v in pan_tilt_from_axis(R_c[0].T @ axis[0]))
    q = tw.d.qpos
    assert math.remainder(pan[0] - q[tw.qadr["pan"]], 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    assert tilt[0] == pytest.approx(q[tw.qadr["tilt"]], abs=1e-9)
    # a rolled/pitched chassis: the same joint angles point the axis R_c Rz(pan) Ry(tilt) x
    R_c = Rotation.from_euler("ZYX", [0.4, 0.25, -0.3]).as_matrix()[None]
    a = (R_c[0] @ Rotation.from_euler("z", pan_deg * DEG).as_matrix()
         @ Rotation.from_euler("y", tilt_deg * DEG).as_matrix())[:, 0]
    pan, tilt = (np.array([v]) for v in pan_tilt_from_axis(R_c[0].T @ a))
    if abs(tilt_deg) < 89:
        assert math.remainder(pan[0] - pan_deg * DEG, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    assert tilt[0] == pytest.approx(tilt_deg * DEG, abs=1e-12)


@pytest.mark.parametrize("v0, a0, goal", [(0.0, 0.0, 0.002), (0.3, 1.5, 0.02), (-0.2, -3.0, -0.015),
                                           (0.1, 0.0, 0.004)])
def test_the_ramp_inversion_lands_where_the_generator_really_goes(v0, a0, goal):
    L, T, h = _limits(), 0.05, 1e-3
    gen = VelocityRampGenerator(L, x0=0.0, v0=v0, a0=a0)

    st = RampModel.from_generator(gen)
    v, ok = root_near(lambda v: st.state_after(v, T)[0] - goal, v0, L.vmax_rad_s)
    assert ok
    gen.set_target(v)
    x, _, _ = gen.sample_ahead(h, int(round(T / h)))         # the generator stepped at the physics rate
    assert x[-1] == pytest.approx(goal, abs=1e-9)


def test_the_rate_step_bound_is_what_the_ramp_completes_in_half_an_interval():
    L = _limits()
    dv = max_rate_step(L, 0.025)
    worst = lambda d: max(plan_velocity_ramp(0.0, 0.0, d, L).duration_s,  # noqa: E731
                          plan_velocity_ramp(d, 0.0, 0.0, L).duration_s)
    assert worst(dv) <= 0.025 < worst(dv * 1.001)


@pytest.mark.parametrize("step_deg", [0.5, 7.5])
def test_a_step_on_a_still_base_converges_without_a_limit_cycle(step_deg):
    """The one-interval inversion alone falls into a limit cycle through the soft falling bows (the run loses
    hundreds of steps); with the rate-step bound and the braking curve it settles."""
    # boat-abeam starts at pan 90 deg, on its desired axis (yaw relative to the vessel: 90 deg = starboard)
    s = replace(load("boat-abeam"), base={"kind": "still"}, desired_euler_rad=(0.0, (-5 - step_deg) * DEG, 90 * DEG))
    r = tr.run(s, "oracle", duration_s=4.0, seed=0, baseline=False)
    T, D = r.ticks, r.diagnostics
    late = T["t_s"] > 2.0
    assert np.abs(T["tilt_rad"] - D["tilt_ref_rad"])[late].max() < 0.005 * DEG
    assert r.metrics["tilt"]["lost_steps"] == 0


def test_no_controller_module_reads_the_truth():
    root = pathlib.Path(__file__).resolve().parents[2] / "controllers"
    readers = [p.name for p in root.rglob("*.py") if "ctx.truth" in p.read_text() or ".truth." in p.read_text()]
    assert readers == []


def test_the_oracle_is_refused_where_it_cannot_run():
    with pytest.raises(Exception, match="joint experiment"):
        tr.run("step-pan-5", "oracle", duration_s=1.0)

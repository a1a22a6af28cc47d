"""ptz_twin/Stabilize-v0 (twin/gym): Gymnasium's own checker, seeding, the action contract, the reward's terms
against the geometry of a tilt move, and the env as the twin's tick -- the thesis stack through the env moves the
camera bit for bit as twin.run.run does.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import replace

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import twin.gym  # noqa: F401  (registers ptz_twin/Stabilize-v0)
import twin.run as tr
from controllers.core.validation import ParameterError
from scenarios.loader import ScenarioError
from twin.evaluation.metrics import jitter_rad
from twin.gym import ENV_ID, StabilizeEnv, action_from_command, inputs_from_observation


def _rollout(env, actions, seed):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rewards = []
    for a in actions:
        obs, r, term, trunc, _ = env.step(a)
        out.append(obs)
        rewards.append(r)
    return out, rewards


def _same(a, b) -> bool:
    return all(a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a) for a, b in zip(a, b))


def test_gymnasium_make_and_check_env():
    env = gymnasium.make(ENV_ID, scenario="boat", duration_s=1.0)
    assert isinstance(env.unwrapped, StabilizeEnv)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*symmetric and normalized space.*")
        check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=0)
    assert obs in env.observation_space and info["seed"] == 0
    env.close()


def test_render_is_the_camera_view_and_leaves_the_simulation_alone():
    actions = [np.array([0.3, -0.2])] * 6
    plain, _ = _rollout(StabilizeEnv("boat", duration_s=1.0), actions, seed=4)
    env = StabilizeEnv("boat", duration_s=1.0, render_mode="rgb_array", render_size=(64, 48))
    obs, _ = env.reset(seed=4)
    seen = [obs]
    first = env.render()
    for a in actions:
        seen.append(env.step(a)[0])
        last = env.render()
    env.close()
    assert first.shape == (48, 64, 3) and first.dtype == np.uint8 and first.std() > 1.0
    assert np.abs(last.astype(int) - first).mean() > 0.5      # the camera panned and tilted: the view moved
    assert _same(plain, seen)


def test_same_seed_same_actions_identical_observations_and_reset_reseeds_everything():
    env_a = StabilizeEnv("boat", duration_s=1.0)
    env_b = StabilizeEnv("boat", duration_s=1.0)
    env_b.reset(seed=9)
    for _ in range(5):
        env_b.step(np.array([1.0, -1.0]))                    # a used env, reset with the seed, starts afresh
    env_a.action_space.seed(1)
    actions = [env_a.action_space.sample() for _ in range(8)]
    obs_a, r_a = _rollout(env_a, actions, seed=3)
    obs_b, r_b = _rollout(env_b, actions, seed=3)
    assert _same(obs_a, obs_b) and r_a == r_b
    obs_c, _ = _rollout(env_b, actions, seed=4)
    assert not np.array_equal(obs_a[2]["imu_gyro_rad_s"], obs_c[2]["imu_gyro_rad_s"])   # the IMU's own noise
    # the base trajectory is redrawn too: the sea of seed k, as scenario.make_base draws it for run(seed=k)
    t = np.linspace(9.0, 20.0, 12)
    ref = replace(env_b.scenario, seed=4).make_base().sample(t)
    got = env_b.twin.base_trajectory.sample(t)
    assert np.array_equal(got.euler_rad, ref.euler_rad) and np.array_equal(got.pos_ned_m, ref.pos_ned_m)
    other = replace(env_b.scenario, seed=3).make_base().sample(t)
    assert not np.array_equal(got.euler_rad, other.euler_rad)


def test_reset_without_seed_starts_at_the_scenarios_seed_then_draws_new_ones():
    env = StabilizeEnv("boat", duration_s=0.5, seed=7)
    assert env.reset()[1]["seed"] == 7
    s2, s3 = env.reset()[1]["seed"], env.reset()[1]["seed"]
    env2 = StabilizeEnv("boat", duration_s=0.5, seed=7)
    assert [env2.reset()[1]["seed"] for _ in range(3)] == [7, s2, s3] and s2 != s3


def test_out_of_bounds_action_is_clipped_and_bad_actions_are_refused():
    env = StabilizeEnv("boat", duration_s=1.0)
    hi = env.action_space.high
    drive = env._setup.config.model.drive                 # the TMC4361A's VMAX of each axis (model.drive.*)
    assert hi.tolist() == [drive.pan.vmax_rad_s, drive.tilt.vmax_rad_s] and env.action_space.low.tolist() == [-x for x in hi]
    obs_big, _ = _rollout(env, [np.array([100.0, -100.0])] * 4, seed=2)
    env.reset(seed=2)
    assert env.step(np.array([100.0, -100.0]))[4]["action_clipped"] is True
    assert env.step(np.array([0.1, -0.1]))[4]["action_clipped"] is False
    obs_lim, _ = _rollout(env, [np.array([hi[0], -hi[1]])] * 4, seed=2)
    assert _same(obs_big, obs_lim)
    for bad in (np.array([np.nan, 0.0]), np.array([np.inf, 0.0]), np.zeros(3), 0.5):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)


def test_imu_chunk_reduction_keeps_the_newest_samples():
    full = StabilizeEnv("boat", duration_s=1.0)
    small = StabilizeEnv("boat", duration_s=1.0, max_imu_samples=10)
    a = [np.array([0.2, 0.1])] * 3
    of, _ = _rollout(full, a, seed=1)
    os_, _ = _rollout(small, a, seed=1)
    assert int(of[0]["imu_count"]) == 0 and int(of[1]["imu_count"]) == 25       # 500 Hz x 50 ms, thesis 8.4
    assert int(os_[1]["imu_count"]) == 10
    for k in ("imu_t_s", "imu_gyro_rad_s", "imu_accel_m_s2"):
        assert np.array_equal(os_[2][k][:10], of[2][k][15:25])
        assert not np.any(of[2][k][25:])                                          # zero padding
    assert np.array_equal(of[3]["encoders_rad"], os_[3]["encoders_rad"])
    imu, enc, t_s = inputs_from_observation(of[2])
    assert len(imu) == 25 and t_s == pytest.approx(0.1) and imu.t_s[-1] < t_s and enc.t_s <= t_s


def test_tilt_move_on_a_still_base_reward_terms_follow_the_geometry():
    """The boat scenario starts still: a pure tilt move of dq turns the optical axis by dq (image motion = path
    length >= dq) and changes the LOS error from e0 to |dq +- e0| (the camera's yaw is the desired one)."""
    env = StabilizeEnv("boat", duration_s=2.0, reward={"los_per_rad": 1.0, "image_motion_per_rad": 2.0})
    env.reset(seed=0)
    tw = env.twin
    qa = tw.qadr["tilt"]
    q0 = float(tw.d.qpos[qa])
    motion, infos, rewards = 0.0, [], []
    for i in range(20):                                   # 0.5 s at 0.2 rad/s, then rest
        _, r, _, _, info = env.step(np.array([0.0, 0.2 if i < 10 else 0.0]))
        motion += info["image_motion_rad"]
        infos.append(info)
        rewards.append(r)
    dq = float(tw.d.qpos[qa]) - q0
    assert dq == pytest.approx(0.1, rel=0.02)
    assert dq <= motion <= 1.01 * dq
    e0, e1 = infos[0]["truth"]["los_error_rad"][0], infos[-1]["truth"]["los_error_rad"][-1]
    assert min(abs(e1 - (dq + e0)), abs(e1 - (dq - e0))) < 2e-5
    for info, r in zip(infos, rewards):
        assert info["los_error_rad"] == pytest.approx(info["truth"]["los_error_rad"].mean(), rel=1e-12)
        assert r == pytest.approx(-(info["los_error_rad"] + 2.0 * info["image_motion_rad"]), rel=1e-12)
        assert info["command_rad_s"] in (0.0, pytest.approx(0.2))


def test_episode_truncates_at_the_duration():
    env = StabilizeEnv("boat", duration_s=0.5)
    env.reset(seed=0)
    flags = [env.step(np.zeros(2))[2:4] for _ in range(10)]
    assert flags[-1] == (False, True) and all(f == (False, False) for f in flags[:-1])
    assert env.twin.t_s == pytest.approx(0.5)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2))


def test_unstable_physics_terminates_with_a_reason_and_no_nan():
    env = StabilizeEnv("boat", duration_s=2.0, overrides={"model.gimbal.pan_belt_stiffness_nm_rad": 1e9})
    obs0, _ = env.reset(seed=0)
    obs, r, term, trunc, info = env.step(np.array([1.0, 0.0]))
    assert term and not trunc and "unstable" in info["unstable"]
    assert obs in env.observation_space and all(np.all(np.isfinite(v)) for v in obs.values())
    assert r == pytest.approx(-math.pi * env.n_ticks)    # worse than any rest of the episode could be
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2))


def test_bad_arguments_are_named():
    with pytest.raises(ScenarioError, match="unknown scenario 'no-such-sea'.*boat"):
        gymnasium.make(ENV_ID, scenario="no-such-sea")
    with pytest.raises(ParameterError, match="RewardWeights.los_rad"):
        StabilizeEnv("boat", duration_s=1.0, reward={"los_rad": 1.0})
    with pytest.raises(ParameterError, match="RewardWeights.los_per_rad = -1"):
        StabilizeEnv("boat", duration_s=1.0, reward={"los_per_rad": -1.0})
    with pytest.raises(ValueError, match="duration_s"):
        StabilizeEnv("boat", duration_s=float("nan"))
    with pytest.raises(ParameterError, match="model.drive.tilt.mode = 'position'.*'velocity'"):
        StabilizeEnv("boat", duration_s=1.0, overrides={"model.drive.tilt.mode": "position"})


def test_thesis_policy_through_the_env_is_twin_run():
    """The env is the twin's tick, not a second loop: the thesis stack fed from the observations moves the
    encoders bit for bit as run(..., controller="thesis"), and the truth in info gives run's LOS metrics."""
    D, seed = 11.0, 2                     # boat: 8 s still start + fade-in, then the 2 s transient
    wts = {"los_per_rad": 1.0, "roll_per_rad": 0.5, "image_motion_per_rad": 2.0, "command_per_rad_s": 0.01}
    env = StabilizeEnv("boat", duration_s=D, reward=wts)
    env.reset(seed=5)
    for _ in range(3):
        env.step(env.action_space.sample())
    obs, _ = env.reset(seed=seed)
    ctrl = env.make_controller("thesis")
    enc, los, roll, t, hv, done = [], [], [], [], [], False
    while not done:
        enc.append(obs["encoders_rad"])
        action = action_from_command(ctrl.step(*inputs_from_observation(obs)))
        obs, r, term, trunc, info = env.step(action)
        done = term or trunc
        tr_ = info["truth"]
        assert info["roll_error_rad"] == pytest.approx(np.abs(tr_["roll_error_rad"]).mean(), rel=1e-12, abs=1e-15)
        assert info["command_rad_s"] == pytest.approx(math.hypot(*action), rel=1e-12, abs=1e-15)
        assert r == pytest.approx(-sum(wts[k] * info[n] for k, n in (
            ("los_per_rad", "los_error_rad"), ("roll_per_rad", "roll_error_rad"),
            ("image_motion_per_rad", "image_motion_rad"), ("command_per_rad_s", "command_rad_s"))), rel=1e-12)
        los.append(info["truth"]["los_error_rad"])
        roll.append(info["truth"]["roll_error_rad"])
        t.append(info["truth"]["t_s"])
        hv.append(info["truth"]["pointing_error_hv_rad"])
    assert not term
    res = tr.run("boat", controller="thesis", duration_s=D, seed=seed, baseline=False)
    ticks = res.ticks
    assert np.array_equal(np.array(enc), np.stack([ticks["pan_encoder_rad"], ticks["tilt_encoder_rad"]], axis=1))
    t, los, roll, hv = np.concatenate(t), np.concatenate(los), np.concatenate(roll), np.concatenate(hv)
    assert np.array_equal(t, res.fine["t_s"])
    w = t >= t[0] + res.metrics["transient_s"]
    assert w.sum() > 100
    assert math.degrees(math.sqrt(np.mean(los[w] ** 2))) == pytest.approx(res.metrics["los_error_deg"]["rms"],
                                                                          rel=1e-12)
    assert math.degrees(math.sqrt(np.mean(roll[w] ** 2))) == pytest.approx(res.metrics["roll_error_deg"]["rms"],
                                                                           rel=1e-12)
    jit, _ = jitter_rad(hv[w])
    assert math.degrees(math.sqrt(np.mean(jit ** 2))) == pytest.approx(res.metrics["los_jitter_deg"]["rms"],
                                                                       rel=1e-12)


def test_docs_example_runs_and_gives_the_stated_figures(capsys):
    """docs/gym.md's example (random, thesis and hold policies for 10 s of the boat) as written."""
    import re
    from pathlib import Path
    doc = (Path(__file__).resolve().parents[2] / "docs" / "gym.md").read_text()
    block = next(b for b in re.findall(r"```python\n(.*?)```", doc, re.S) if "make_controller" in b)
    exec(compile(block, "docs/gym.md", "exec"), {})
    out = capsys.readouterr().out
    stated = re.search(r"Output \(seed 1\):\n\n```\n(.*?)```", doc, re.S).group(1)
    got = dict(re.findall(r"(\w[\w ]*?): +LOS error ([\d.]+) deg rms", out))
    want = dict(re.findall(r"(\w[\w ]*?): +LOS error ([\d.]+) deg rms", stated))
    assert got.keys() == want.keys() == {"random policy", "thesis policy", "hold still"}
    for k in want:
        assert float(got[k]) == pytest.approx(float(want[k]), abs=0.011), k


def test_truth_conversions_match_the_recorders_scipy_chain():
    """The env's closed forms against the recorder's scipy path (twin/plant/frames.py): desired attitude from
    ZYX Euler angles, and the half turn about x that takes MuJoCo's world quaternion to NED/FRD."""
    from scipy.spatial.transform import Rotation
    from twin.gym.env import _quat_wxyz_from_euler
    from twin.plant import frames
    rng = np.random.default_rng(0)
    e = rng.uniform(-3.0, 3.0, (64, 3)) * np.array([1.0, 0.5, 1.0])
    R = Rotation.from_quat(_quat_wxyz_from_euler(e), scalar_first=True).as_matrix()
    assert np.abs(R - frames.R_ned_from_frd_from_euler(e)).max() < 1e-14
    q_world = Rotation.random(64, random_state=1).as_quat(scalar_first=True)
    R_ned = frames.R_ned_from_frd(Rotation.from_quat(q_world, scalar_first=True).as_matrix())
    R_env = Rotation.from_quat(q_world * np.array([1.0, 1.0, -1.0, -1.0]), scalar_first=True).as_matrix()
    assert np.abs(R_env - R_ned).max() < 1e-14

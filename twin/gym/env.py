"""``ptz_twin/Stabilize-v0``: the twin's controller tick as a Gymnasium environment (docs/gym.md).

The environment is the loop the twin already lets a caller own (twin/loop/twin.py): ``reset`` is
:meth:`Twin.reset`, ``step(action)`` is one :meth:`Twin.advance` with the action as the MCPU's velocity command,
and the observation is :meth:`Twin.observe` -- what the MCPU has at the tick -- packed into fixed-size arrays. The
twin is built exactly as :func:`twin.run.run` builds it (:func:`twin.run.setup_twin`), so the thesis stack driven
through this environment moves the camera bit for bit as ``twin.run.run(..., controller="thesis")`` does
(tests/integration/test_gym_env.py).

Observation (a ``Dict``, every array float64 so no value is rounded on the way):

* ``t_s`` (1,): the tick's time [s], in [0, episode length].
* ``imu_t_s`` (N,), ``imu_gyro_rad_s`` (N, 3), ``imu_accel_m_s2`` (N, 3), ``imu_count`` (Discrete(N + 1)): the
  MPU-6050 FIFO samples read at this tick (controllers/core/interface.py ``ImuChunk``, sensor frame of thesis
  sec. 4.1), oldest first in rows 0 .. count-1, rows count .. N-1 zero. N (``max_imu_samples``) defaults to twice
  the samples one tick holds (500 Hz x 0.05 s = 25, thesis sec. 8.4): the FIFO gives 25 a tick (0 at t = 0). A
  longer chunk keeps its newest N samples and ``info["imu_samples_dropped"]`` counts the rest. Bounds: the
  16-bit registers' range, [-32768, 32767] LSB (RM-MPU-6000A; FS_SEL / AFS_SEL of ``imu.*``).
* ``encoders_rad`` (2,): the latest (pan, tilt) encoder reading (``EncoderReading``), in [-pi, pi] (one turn of
  the absolute encoders; pan wraps to [-pi, pi), eq. 3.1, tilt stays within its stops, eq. 3.2);
  ``encoder_t_s`` (1,): when it was sampled [s].

:func:`inputs_from_observation` turns an observation back into the controller interface's
``(ImuChunk, EncoderReading, t_s)``, exactly (no sample dropped), so any registered controller can be the policy.

Action: ``Box(2,)`` float64, the (pan, tilt) axis rate commands [rad/s] of the velocity-mode TMC4361A (the thesis'
interface, sec. 3.4), bounded by each axis' VMAX (``model.drive.*.vmax_rad_s``, twin.drives.stepper.ramp_limits).
An action outside the box is clipped to it (the TMC4361A clamps VMAX the same way, so clipping changes nothing the
drive would not) and ``info["action_clipped"]`` says so; a non-finite action or one of another shape raises
ValueError. Controllers with an MCU part or position mode cannot be expressed as this action.

Reward: ``-(w . terms)`` per tick, the terms measured on the ground truth the twin sampled during the tick (the
200 Hz ``truth_dt_s`` samples the run's ``fine`` table and twin/evaluation/metrics.py use; the camera's optical
axis against the desired one, whose yaw is relative to the start-up heading like the run's):

* ``los_error_rad``: mean angle between the true and the desired optical axis (metrics.los_error_rad);
* ``roll_error_rad``: mean |twist about the desired optical axis| (metrics.roll_error_rad);
* ``image_motion_rad``: the angle the optical axis turned over the tick (sum over consecutive truth samples, the
  gap from the previous tick's last sample included): image-centre motion / focal length;
* ``command_rad_s``: the 2-norm of the (clipped) action, an effort penalty.

The weights (:class:`RewardWeights`, default LOS only) are the ``reward`` argument. ``info`` carries every term and
the tick's truth samples (``info["truth"]``: ``t_s``, ``los_error_rad``, ``roll_error_rad``,
``pointing_error_hv_rad``). The truth of a tick's end is sampled at the start of the next tick, so a tick's reward
sees the command of that tick only after the I2C latency (8 ms of the 50 ms).

Episodes: truncated after the scenario's duration (``duration_s`` overrides it); terminated when the physics goes
unstable (``SimulationUnstableError``): ``info["unstable"]`` holds the message, the observation is the last finite
one and the reward is the worst the remaining ticks could have earned (every term at its bound), so ending an
episode early never pays. Nothing NaN leaves the environment.

Seeding: ``reset(seed=k)`` redraws everything random from k, as ``run(..., seed=k)`` does: the base trajectory
(the sea, ``scenario.make_base``), the IMU's errors and noise and the encoders' noise (``Twin.reset``), and the
environment's ``np_random``. ``reset()`` without a seed uses the scenario's seed at the first reset and a seed
drawn from ``np_random`` afterwards (``info["seed"]``). Same seed and same actions give identical observations.

``render_mode="rgb_array"`` returns the camera module's view (the ``view`` camera of models/q6155e) of the current
state, rendered from a scratch copy of the state so rendering never touches the simulation.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Mapping

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from controllers.core.interface import Command, EncoderReading, ImuChunk
from controllers.core.validation import bad
from scenarios.loader import Scenario
from twin.drives.stepper import ramp_limits
from twin.evaluation.metrics import (angle_between_rad, los_error_rad, optical_axis_from_quat,
                                     pointing_error_image_plane_rad, roll_error_rad)
from twin.loop.twin import SimulationUnstableError
from twin.plant.model import GIMBAL_PREFIX
from twin.sensors.imu_params import COUNTS_MAX, COUNTS_MIN

ENV_ID = "ptz_twin/Stabilize-v0"
#: samples the observation holds per controller tick, as a multiple of what one tick's FIFO read delivers
#: (assumption: 2x leaves room for a late tick without ever dropping a sample at the nominal rates).
IMU_ROWS_PER_TICK_SAMPLES = 2


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward's terms: reward = -(los * los_error_rad + roll * roll_error_rad + image_motion *
    image_motion_rad + command * command_rad_s). Units: 1/rad (1/(rad/s) for command). Default: the LOS error only
    (assumption: the thesis' figure of merit, sec. 9, is the line-of-sight error)."""

    los_per_rad: float = 1.0
    roll_per_rad: float = 0.0
    image_motion_per_rad: float = 0.0
    command_per_rad_s: float = 0.0

    def __post_init__(self) -> None:
        for k, v in asdict(self).items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 0.0):
                raise bad("RewardWeights", k, v, "a finite number >= 0")

    @classmethod
    def of(cls, reward: "RewardWeights | Mapping[str, float] | None") -> "RewardWeights":
        if reward is None:
            return cls()
        if isinstance(reward, cls):
            return reward
        if isinstance(reward, Mapping):
            unknown = sorted(set(reward) - set(cls.__dataclass_fields__))
            if unknown:
                raise bad("RewardWeights", unknown[0], reward[unknown[0]],
                          "one of " + ", ".join(cls.__dataclass_fields__))
            return cls(**reward)
        raise bad("StabilizeEnv", "reward", reward, "a RewardWeights, a mapping of its fields, or None")


def inputs_from_observation(obs: Mapping[str, np.ndarray]) -> tuple[ImuChunk, EncoderReading, float]:
    """The controller interface's ``(ImuChunk, EncoderReading, t_s)`` of an observation (exact, float64)."""
    n = int(obs["imu_count"])
    imu = ImuChunk(np.array(obs["imu_t_s"][:n]), np.array(obs["imu_gyro_rad_s"][:n]),
                   np.array(obs["imu_accel_m_s2"][:n]))
    enc = obs["encoders_rad"]
    return imu, EncoderReading(float(enc[0]), float(enc[1]), float(obs["encoder_t_s"][0])), float(obs["t_s"][0])


def action_from_command(cmd: Command) -> np.ndarray:
    """The action of a controller's :class:`Command` (its pan and tilt rates)."""
    return np.array([cmd.pan_rate_rad_s, cmd.tilt_rate_rad_s], dtype=np.float64)


class StabilizeEnv(gym.Env):
    """One scenario's twin, one controller tick per step (module docstring; docs/gym.md)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, scenario: Scenario | str | Path = "boat", *, duration_s: float | None = None,
                 seed: int | None = None, overrides: Mapping[str, Any] | None = None,
                 reward: RewardWeights | Mapping[str, float] | None = None, max_imu_samples: int | None = None,
                 render_mode: str | None = None, render_size: tuple[int, int] = (320, 240)):
        from twin.run import resolve_scenario, setup_twin   # twin.run imports the registry: keep import-time small
        s = resolve_scenario(scenario, duration_s=duration_s, seed=seed, overrides=dict(overrides or {}))
        self.reward_weights = RewardWeights.of(reward)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise bad("StabilizeEnv", "render_mode", render_mode, "None or 'rgb_array'")
        self.render_mode, self.render_size = render_mode, (int(render_size[0]), int(render_size[1]))
        self._setup = setup_twin(s)
        self.scenario = s
        tw = self.twin = self._setup.twin
        cfg = self._setup.config
        self.tick_s = tw.n_tick * tw.h
        self.n_ticks = int(round(s.duration_s / self.tick_s))          # as Twin.run counts them
        self.episode_s = (self.n_ticks * tw.n_tick) * tw.h             # = Twin.t_s after the last tick
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.tick_s}
        nominal = math.ceil(cfg.imu.output_rate_hz * self.tick_s - 1e-9)
        n = IMU_ROWS_PER_TICK_SAMPLES * nominal if max_imu_samples is None else max_imu_samples
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise bad("StabilizeEnv", "max_imu_samples", max_imu_samples, "an integer >= 1")
        self.max_imu_samples = int(n)
        self.drive_limits = {a: ramp_limits(getattr(cfg.model.drive, a)) for a in ("pan", "tilt")}
        for a in ("pan", "tilt"):
            if getattr(cfg.model.drive, a).mode != "velocity":
                raise bad("StabilizeEnv", f"model.drive.{a}.mode", getattr(cfg.model.drive, a).mode,
                          "'velocity' (the action is a rate command)")
        vmax = np.array([self.drive_limits["pan"].vmax_rad_s, self.drive_limits["tilt"].vmax_rad_s])
        self.action_space = spaces.Box(-vmax, vmax, shape=(2,), dtype=np.float64)
        g_hi, a_hi = cfg.imu.gyro_lsb_rad_s, cfg.imu.accel_lsb_m_s2
        T = self.episode_s
        self.observation_space = spaces.Dict({
            "t_s": spaces.Box(0.0, T, shape=(1,), dtype=np.float64),
            "imu_t_s": spaces.Box(0.0, T, shape=(n,), dtype=np.float64),
            "imu_gyro_rad_s": spaces.Box(COUNTS_MIN * g_hi, COUNTS_MAX * g_hi, shape=(n, 3), dtype=np.float64),
            "imu_accel_m_s2": spaces.Box(COUNTS_MIN * a_hi, COUNTS_MAX * a_hi, shape=(n, 3), dtype=np.float64),
            "imu_count": spaces.Discrete(n + 1),
            "encoders_rad": spaces.Box(-math.pi, math.pi, shape=(2,), dtype=np.float64),
            "encoder_t_s": spaces.Box(0.0, T, shape=(1,), dtype=np.float64),
        })
        n_truth = tw.n_tick // tw.n_truth
        self._worst_tick = (math.pi * (self.reward_weights.los_per_rad + self.reward_weights.roll_per_rad)
                            + math.pi * n_truth * self.reward_weights.image_motion_per_rad
                            + float(np.hypot(*vmax)) * self.reward_weights.command_per_rad_s)
        self.desired_fn = self._setup.desired_fn
        self._episode_seed: int | None = None
        self._done = True
        self._obs: dict[str, np.ndarray] | None = None
        self._prev_axis: np.ndarray | None = None
        self._renderer = self._scratch = None

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is None and self._episode_seed is None:
            seed = self.scenario.seed            # first reset: the scenario's own seed (a run's default)
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
                raise ValueError(f"seed = {seed!r} is not allowed; expected an integer >= 0")
            super().reset(seed=int(seed))
            ep_seed = int(seed)
        else:
            super().reset()
            ep_seed = int(self.np_random.integers(0, 2 ** 31 - 1))
        if options:
            raise bad("StabilizeEnv.reset", "options", options, "None (configure the environment in make())")
        from twin.run import _truth_desired_fn
        s = replace(self.scenario, seed=ep_seed)
        self.twin.base_trajectory = self._base = s.make_base()   # the sea of this seed, as run(seed=...) draws it
        self.twin.reset(ep_seed)
        self.desired_fn = _truth_desired_fn(s, self._base)
        self._episode_seed, self._done, self._prev_axis = ep_seed, False, None
        obs, dropped = self._observe()
        return obs, {"t_s": self.twin.t_s, "seed": ep_seed, "imu_samples_dropped": dropped}

    def step(self, action):
        if self._done:
            raise RuntimeError("StabilizeEnv.step: the episode is over (truncated or terminated); call reset()")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (2,) or not np.all(np.isfinite(a)):
            raise ValueError(f"action = {action!r} is not allowed; expected 2 finite (pan, tilt) rates [rad/s] "
                             f"within +-{self.action_space.high.tolist()}")
        clipped = np.clip(a, self.action_space.low, self.action_space.high)
        was_clipped = bool(np.any(clipped != a))
        tw = self.twin
        tick = tw.tick_index
        try:
            tw.advance(Command(float(clipped[0]), float(clipped[1])))
        except SimulationUnstableError as e:
            self._done = True
            reward = -self._worst_tick * (self.n_ticks - tick)
            return self._obs, float(reward), True, False, {"t_s": tw.t_s, "unstable": str(e),
                                                          "action_clipped": was_clipped}
        terms, truth = self._truth_terms(clipped)
        w = self.reward_weights
        reward = -(w.los_per_rad * terms["los_error_rad"] + w.roll_per_rad * terms["roll_error_rad"]
                   + w.image_motion_per_rad * terms["image_motion_rad"] + w.command_per_rad_s * terms["command_rad_s"])
        obs, dropped = self._observe()
        truncated = tw.tick_index >= self.n_ticks
        self._done = truncated
        info = {"t_s": tw.t_s, **terms, "truth": truth, "action_clipped": was_clipped,
                "imu_samples_dropped": dropped, "lost_steps": tw.lost_steps()}
        return obs, float(reward), False, bool(truncated), info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        m, d = self.twin.m, self.twin.d
        if self._renderer is None:
            w, h = self.render_size
            self._renderer = mujoco.Renderer(m, height=h, width=w)
            self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
            self._scratch = mujoco.MjData(m)
        sd = self._scratch
        sd.qpos[:], sd.qvel[:], sd.time = d.qpos, d.qvel, d.time
        sd.mocap_pos[:], sd.mocap_quat[:] = d.mocap_pos, d.mocap_quat
        mujoco.mj_kinematics(m, sd)
        mujoco.mj_camlight(m, sd)
        self._renderer.update_scene(sd, camera=GIMBAL_PREFIX + "view")
        return self._renderer.render().copy()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = self._scratch = None

    # ------------------------------------------------------------------ helpers
    def make_controller(self, name: str = "thesis"):
        """The registered controller ``name`` configured as :func:`twin.run.run` configures it for this scenario
        (its ``controller.*`` overrides, the loop's period, the drive's limits and latency). Build it after
        :meth:`reset`: the oracle reads this episode's truth."""
        from twin.oracle import OracleTruth
        from twin.run import make_controller
        s, cfg = self.scenario, self._setup.config
        truth = OracleTruth(self.twin, self._base, self.desired_fn) if self._episode_seed is not None else None
        return make_controller(name, replace(s, seed=self._episode_seed if self._episode_seed is not None else s.seed),
                               self._setup.controller_overrides,
                               s.experiment.desired_euler if s.experiment else None,
                               period_s=cfg.model.loop.controller_dt_s, truth=truth, drive=cfg.model.drive)

    def _observe(self) -> tuple[dict[str, np.ndarray], int]:
        imu, enc, t_s = self.twin.observe()
        n, k = self.max_imu_samples, len(imu)
        keep = min(k, n)
        it, ig, ia = np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3))
        it[:keep], ig[:keep], ia[:keep] = imu.t_s[k - keep:], imu.gyro_rad_s[k - keep:], imu.accel_m_s2[k - keep:]
        obs = {"t_s": np.array([t_s]), "imu_t_s": it, "imu_gyro_rad_s": ig, "imu_accel_m_s2": ia,
               "imu_count": np.int64(keep), "encoders_rad": np.array([enc.pan_rad, enc.tilt_rad]),
               "encoder_t_s": np.array([enc.t_s])}
        self._obs = obs
        return obs, k - keep

    def _truth_terms(self, action: np.ndarray) -> tuple[dict[str, float], dict[str, np.ndarray]]:
        """The tick's reward terms from the truth samples the kernel took during it (TruthPart), in NED like the
        run's ``fine`` table (twin/loop/recorder.py), by closed forms instead of scipy (a third of a tick's cost)."""
        tp = self.twin.truth
        j, cam = tp.j, list(tp.FINE_BODIES).index("tilt")
        t = tp.t[:j].copy()
        # frames.R_ned_from_frd is D R D with D = diag(1, -1, -1), the half turn about x: on the quaternion,
        # q_x q q_x* = (w, x, -y, -z).
        q_cam = tp.quat[:j, cam] * np.array([1.0, 1.0, -1.0, -1.0])
        q_des = _quat_wxyz_from_euler(np.array([self.desired_fn(float(x)) for x in t], dtype=float).reshape(-1, 3))
        los, roll = los_error_rad(q_cam, q_des), roll_error_rad(q_cam, q_des)
        axes = optical_axis_from_quat(q_cam)
        path = axes if self._prev_axis is None else np.vstack((self._prev_axis, axes))
        motion = float(angle_between_rad(path[:-1], path[1:]).sum()) if len(path) > 1 else 0.0
        self._prev_axis = axes[-1:].copy()
        terms = {"los_error_rad": float(los.mean()), "roll_error_rad": float(np.abs(roll).mean()),
                 "image_motion_rad": motion, "command_rad_s": float(np.hypot(*action))}
        truth = {"t_s": t, "los_error_rad": los, "roll_error_rad": roll,
                 "pointing_error_hv_rad": pointing_error_image_plane_rad(q_cam, q_des)}
        return terms, truth


def _quat_wxyz_from_euler(e: np.ndarray) -> np.ndarray:
    """(N, 4) wxyz of aerospace ZYX (roll, pitch, yaw) rows, q = q_z(yaw) q_y(pitch) q_x(roll) (eq. 4.4-4.5), the
    rotation frames.R_ned_from_frd_from_euler builds."""
    h = 0.5 * e
    cr, cp, cy = np.cos(h).T
    sr, sp, sy = np.sin(h).T
    return np.stack((cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy), axis=1)

"""Speed of ptz_twin/Stabilize-v0 (twin/gym), not a test: env steps per second on the boat scenario.

1. random actions through ``gymnasium.make`` (with Gymnasium's default wrappers): steps/s and real-time factor;
2. the thesis stack as the policy (observation -> controller -> action);
3. the same ticks as bare ``Twin.observe`` / ``Twin.advance`` (no env): the wrapper's overhead per step.
Run: .venv/bin/python bench/bench_gym.py [--quick]
"""
from __future__ import annotations

import sys
import time

import gymnasium
import numpy as np

import twin.gym  # noqa: F401  (registers ptz_twin/Stabilize-v0)
from controllers.core.interface import Command
from twin.gym import ENV_ID, action_from_command, inputs_from_observation

QUICK = "--quick" in sys.argv
DUR = 10.0 if QUICK else 60.0


def episode(env, policy) -> tuple[int, float]:
    obs, _ = env.reset(seed=0)
    n, done = 0, False
    t0 = time.perf_counter()
    while not done:
        obs, _, term, trunc, _ = env.step(policy(obs))
        n += 1
        done = term or trunc
    return n, time.perf_counter() - t0


def main() -> None:
    env = gymnasium.make(ENV_ID, scenario="boat", duration_s=DUR)
    env.action_space.seed(0)
    n, wall = episode(env, lambda obs: env.action_space.sample())
    rand_sps = n / wall
    print(f"[1] ptz_twin/Stabilize-v0, random actions, {DUR:.0f} s boat: {rand_sps:7.1f} env steps/s "
          f"({rand_sps * env.unwrapped.tick_s:5.1f}x real time)")

    env.reset(seed=0)
    ctrl = env.unwrapped.make_controller("thesis")
    n, wall = episode(env, lambda obs: action_from_command(ctrl.step(*inputs_from_observation(obs))))
    print(f"[2] thesis stack as the policy:                {n / wall:7.1f} env steps/s "
          f"({n / wall * env.unwrapped.tick_s:5.1f}x real time)")

    tw = env.unwrapped.twin
    tw.reset(0)
    rng = np.random.default_rng(0)
    hi = env.action_space.high
    t0 = time.perf_counter()
    for _ in range(n):
        tw.observe()
        a = rng.uniform(-hi, hi)
        tw.advance(Command(float(a[0]), float(a[1])))
    bare = n / (time.perf_counter() - t0)
    print(f"[3] bare Twin.observe/advance, random rates:   {bare:7.1f} ticks/s | env/bare = {rand_sps / bare:.2f}")
    env.close()


if __name__ == "__main__":
    main()

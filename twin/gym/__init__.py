"""Gymnasium environment of the twin: ``import twin.gym`` registers ``ptz_twin/Stabilize-v0`` (docs/gym.md).

    import gymnasium, twin.gym
    env = gymnasium.make("ptz_twin/Stabilize-v0", scenario="boat", duration_s=10)
    obs, info = env.reset(seed=1)

or without the import: ``gymnasium.make("twin.gym:ptz_twin/Stabilize-v0", ...)`` (Gymnasium imports the module
named before the colon). Gymnasium >= 1.0 has no plugin entry point any more (``gymnasium.envs`` entry points
were read by 0.26 - 0.29 only), so registration is on import.
"""
from __future__ import annotations

import gymnasium

from twin.gym.env import (ENV_ID, RewardWeights, StabilizeEnv, action_from_command,  # noqa: F401
                          inputs_from_observation)

__all__ = ["ENV_ID", "RewardWeights", "StabilizeEnv", "action_from_command", "inputs_from_observation"]

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="twin.gym.env:StabilizeEnv")

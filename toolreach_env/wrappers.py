"""Gymnasium wrappers of the ToolReach env, chiefly the normalised vector observation for RL.

The observation transforms themselves live in :mod:`toolreach_env.observation` (imported
here too, their home of old).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from toolreach_env.observation import VECTOR_OBS_LAYOUT, VECTOR_OBS_SIZE, vector_observation

__all__ = ["VECTOR_OBS_LAYOUT", "VECTOR_OBS_SIZE", "VectorObservation", "vector_observation"]


class VectorObservation(gym.ObservationWrapper):
    """Turn a dict-observation ToolReach env into the 35-value vector one (``obs_mode="vector"``)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        config = env.unwrapped.config  # type: ignore[attr-defined]
        self._half = config.half_width
        self._max_joint_speed = config.max_joint_speed
        self.observation_space = spaces.Box(-1.0, 1.0, (VECTOR_OBS_SIZE,), np.float32)

    def observation(self, observation: dict[str, Any]) -> np.ndarray:
        return vector_observation(observation, self._half, self._max_joint_speed)

"""Observation transforms and wrappers, chiefly the normalised vector observation for RL."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from toolreach_env.conditions import MAX_SPEED

VECTOR_OBS_SIZE = 35
VECTOR_OBS_LAYOUT = (
    ("sin joint_angles", 4),
    ("cos joint_angles", 4),
    ("joint_velocities / max_joint_speed", 4),
    ("link_positions / D", 8),
    ("tool (origin, tip) / D", 4),
    ("ball / D", 2),
    ("tool_velocity / 20", 2),
    ("ball_velocity / 20", 2),
    ("(tool origin - hand) / D", 2),
    ("(ball - tool tip) / D", 2),
    ("touch", 1),
)
_SPEED_SCALE = MAX_SPEED  # px/step


def vector_observation(obs: dict[str, np.ndarray], half_width: float, max_joint_speed: float) -> np.ndarray:
    """Flatten a dict observation into 35 float32 values clipped to [-1, 1].

    ``D`` is the arena half-width; the layout is ``VECTOR_OBS_LAYOUT``. Works on a single
    observation or on a batch (a leading axis on every array).
    """
    ja = obs["joint_angles"]
    lead = ja.shape[:-1]
    hand = obs["link_positions"][..., -1, :]
    parts = [
        np.sin(ja),
        np.cos(ja),
        obs["joint_velocities"] / max_joint_speed,
        obs["link_positions"].reshape(*lead, 8) / half_width,
        obs["tool"].reshape(*lead, 4) / half_width,
        obs["ball"] / half_width,
        obs["tool_velocity"] / _SPEED_SCALE,
        obs["ball_velocity"] / _SPEED_SCALE,
        (obs["tool"][..., 0, :] - hand) / half_width,
        (obs["ball"] - obs["tool"][..., 1, :]) / half_width,
        obs["touch"],
    ]
    return np.clip(np.concatenate(parts, axis=-1), -1.0, 1.0).astype(np.float32)


class VectorObservation(gym.ObservationWrapper):
    """Turn a dict-observation ToolReach env into the 35-value vector one (``obs_mode="vector"``)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        base = env.unwrapped
        self._half = base._half
        self._max_joint_speed = base.max_joint_speed
        self.observation_space = spaces.Box(-1.0, 1.0, (VECTOR_OBS_SIZE,), np.float32)

    def observation(self, observation: dict[str, Any]) -> np.ndarray:
        return vector_observation(observation, self._half, self._max_joint_speed)

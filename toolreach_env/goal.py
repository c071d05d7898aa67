"""The goal-conditioned ToolReach task, for hindsight experience replay (HER).

:class:`ToolReachGoalEnv` is the ToolReach world behind the observation layout of
goal-conditioned tasks (gymnasium-robotics' Fetch tasks use the same one): a ``Dict`` with

* ``observation``: the 35-value vector observation (:func:`toolreach_env.wrappers.vector_observation`),
* ``achieved_goal``: ``(tip_x / D, tip_y / D, touch)``, where the tool's tip is and whether the
  tool is held,
* ``desired_goal``: ``(ball_x / D, ball_y / D, 1)``, the ball, with the tool held,

``D`` being the arena half-width (650 px). The reward is a function of the two goals alone
(:meth:`ToolReachGoalEnv.compute_reward`, vectorised over any leading axes), so a replay
buffer can recompute it for relabelled goals. ``reward_mode="sparse"`` (the default of
``toolreach/ToolReachGoal-v0``): 0 when the goal is reached (the tool held and the tip within
``SUCCESS_DISTANCE`` = 100 px of the goal point), else -1. ``reward_mode="dense"``
(``toolreach/ToolReachGoalDense-v0``): minus the tip-goal distance in units of D minus one
if the grasp state differs from the goal's.

The registered ids use the ``static`` condition by default, so that the desired goal is
fixed within an episode as hindsight relabelling assumes; ``condition=...`` gives the
moving ones (the desired goal then moves with the ball). Episodes are truncated after 3000
steps and never terminate.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from toolreach_env.conditions import SUCCESS_DISTANCE
from toolreach_env.env import REWARD_MODES, ToolReachEnv, _check_choice
from toolreach_env.wrappers import VECTOR_OBS_SIZE, vector_observation

__all__ = ["GOAL_SIZE", "ToolReachGoalEnv"]

GOAL_SIZE = 3
"""Entries of a goal: tip (or ball) x and y over the arena half-width, and the grasp flag."""


class ToolReachGoalEnv(gym.Env):
    """ToolReach with ``observation`` / ``achieved_goal`` / ``desired_goal`` observations.

    Args:
        condition: as :class:`~toolreach_env.ToolReachEnv` (default ``"static"``).
        reward_mode: ``"sparse"`` (0 at the goal, else -1) or ``"dense"`` (minus the distance).
        **kwargs: every other :class:`~toolreach_env.ToolReachEnv` argument (speeds, noise,
            geometry, ``render_mode``); ``obs_mode`` is set here.
    """

    metadata = ToolReachEnv.metadata

    def __init__(self, condition: str = "static", *, reward_mode: str = "sparse", **kwargs: Any) -> None:
        if "obs_mode" in kwargs:
            raise ValueError("obs_mode is invalid here: the goal env's observation is always the goal dict")
        self.reward_mode = _check_choice("reward_mode", reward_mode, REWARD_MODES)
        self._env = ToolReachEnv(condition, obs_mode="dict", **kwargs)
        self.render_mode = self._env.render_mode
        self._half = self._env._half
        self.distance_threshold = SUCCESS_DISTANCE / self._half
        """The goal counts as reached within this tip-goal distance (units of the half-width)."""
        goal = spaces.Box(np.array([-1, -1, 0], np.float32), np.ones(GOAL_SIZE, np.float32), dtype=np.float32)
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(-1.0, 1.0, (VECTOR_OBS_SIZE,), np.float32),
                "achieved_goal": goal,
                "desired_goal": goal,
            }
        )
        self.action_space = self._env.action_space

    @property
    def condition(self) -> str:
        return self._env.condition

    def _goal_obs(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        touch = obs["touch"]
        achieved = np.concatenate([obs["tool"][1] / self._half, touch])
        desired = np.concatenate([obs["ball"] / self._half, np.ones(1)])
        return {
            "observation": vector_observation(obs, self._half, self._env.max_joint_speed),
            "achieved_goal": np.clip(achieved, -1.0, 1.0).astype(np.float32),
            "desired_goal": np.clip(desired, -1.0, 1.0).astype(np.float32),
        }

    def _reached(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        achieved, desired = np.asarray(achieved_goal), np.asarray(desired_goal)
        distance = np.linalg.norm(achieved[..., :2] - desired[..., :2], axis=-1)
        same_grasp = np.abs(achieved[..., 2] - desired[..., 2]) < 0.5
        return same_grasp & (distance < self.distance_threshold)

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        """The reward of reaching ``achieved_goal`` when ``desired_goal`` was asked for.

        Vectorised: goals of shape ``(..., 3)`` give rewards of shape ``(...)`` (a float for
        single goals). ``info`` is not used (the reward depends on the goals alone).
        """
        achieved, desired = np.asarray(achieved_goal, np.float64), np.asarray(desired_goal, np.float64)
        if self.reward_mode == "sparse":
            reward = self._reached(achieved, desired).astype(np.float64) - 1.0
        else:
            distance = np.linalg.norm(achieved[..., :2] - desired[..., :2], axis=-1)
            reward = -distance - (np.abs(achieved[..., 2] - desired[..., 2]) >= 0.5)
        return reward if reward.ndim else float(reward)

    def compute_terminated(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any
    ) -> np.ndarray:
        """Always False (a tracking task: reaching the goal does not end the episode)."""
        shape = np.asarray(achieved_goal).shape[:-1]
        return np.zeros(shape, bool) if shape else False

    def compute_truncated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        """Always False: truncation is the ``TimeLimit`` of the registered ids."""
        shape = np.asarray(achieved_goal).shape[:-1]
        return np.zeros(shape, bool) if shape else False

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        obs, info = self._env.reset(seed=seed, options=options)
        goal_obs = self._goal_obs(obs)
        info["is_success"] = bool(self._reached(goal_obs["achieved_goal"], goal_obs["desired_goal"]))
        return goal_obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        obs, _, _, _, info = self._env.step(action)
        goal_obs = self._goal_obs(obs)
        achieved, desired = goal_obs["achieved_goal"], goal_obs["desired_goal"]
        info["is_success"] = bool(self._reached(achieved, desired))
        reward = float(self.compute_reward(achieved, desired, info))
        terminated = bool(self.compute_terminated(achieved, desired, info))
        truncated = bool(self.compute_truncated(achieved, desired, info))
        return goal_obs, reward, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        return self._env.render()

    def close(self) -> None:
        self._env.close()

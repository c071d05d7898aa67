"""The goal-conditioned ToolReach task, for hindsight experience replay (HER).

:class:`ToolReachGoalEnv` is the ToolReach world behind the observation layout of
goal-conditioned tasks (gymnasium-robotics' Fetch tasks use the same one): a ``Dict`` with

* ``observation``: what the agent sees of itself and the tool, without the goal: the
  :data:`GOAL_FREE_OBS_SIZE` = 29 entries of the vector observation
  (:func:`toolreach_env.observation.vector_observation`) that do not depend on the ball
  (:data:`GOAL_FREE_LAYOUT`; the ``-v1`` ids). The ``-v0`` ids keep the whole 35-value vector,
  which holds the ball, its velocity and ball - tip: the goal leaks into the observation, so a
  relabelled goal contradicts it (kept so that results obtained with ``-v0`` reproduce).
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
fixed within an episode as hindsight relabelling assumes. A moving goal is not supported
by the ``-v1`` ids (``goal_in_observation=False``): a relabelled goal is a point the tip
passed, the same in a transition's observation and in its next one (stable-baselines3's
``HerReplayBuffer`` relabels both with one achieved goal), so relabelling can only stand for
a goal that stands still; the conditions that move the ball are refused, ``moving_tool``
(the ball still) is accepted. For the same reason the ball's velocity is not in the
observation (nor in the goal): with the ball still it is always zero, and a relabelled goal
has none. The ``-v0`` ids accept every condition (the desired goal then moves with the
ball). Episodes are truncated after 3000 steps and never terminate; ``info`` is the
ToolReach env's (``is_success``: the episode's success by the benchmark's rule,
:mod:`toolreach_env.success`; ``success_now``: this step's), except that the ``-v0`` ids
keep their per-step ``is_success``, the goal reached.
Every goal ``-v1`` id is also in the world where the walls stop a held tool
(``held_tool_walls=True``), as every other ``-v1`` id; the goal ``-v1`` ids are new in this
development version and unreleased, and their ``-v0`` keeps the world of the other ``-v0`` ids.

:class:`ToolReachGoalVectorEnv` is the batched form (the ids' ``vector_entry_point``): the
same observations, rewards and ``compute_reward`` on :class:`~toolreach_env.vector.ToolReachVectorEnv`.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from toolreach_env.conditions import MAX_EPISODE_STEPS, SUCCESS_DISTANCE, moving
from toolreach_env.config import REWARD_MODES, check_choice
from toolreach_env.env import ToolReachEnv
from toolreach_env.observation import VECTOR_OBS_LAYOUT, VECTOR_OBS_SIZE, vector_observation
from toolreach_env.vector import ToolReachVectorEnv

__all__ = [
    "GOAL_FREE_LAYOUT",
    "GOAL_FREE_OBS_SIZE",
    "GOAL_SIZE",
    "ToolReachGoalEnv",
    "ToolReachGoalVectorEnv",
    "goal_observation",
]

GOAL_SIZE = 3
"""Entries of a goal: tip (or ball) x and y over the arena half-width, and the grasp flag."""
GOAL_FREE_LAYOUT = tuple((name, size) for name, size in VECTOR_OBS_LAYOUT if "ball" not in name)
"""The ``-v1`` observation: the vector observation's entries but the ball, its velocity and ball - tip."""
GOAL_FREE_OBS_SIZE = sum(size for _, size in GOAL_FREE_LAYOUT)


def _goal_free_entries() -> np.ndarray:
    entries: list[int] = []
    start = 0
    for name, size in VECTOR_OBS_LAYOUT:
        if "ball" not in name:
            entries.extend(range(start, start + size))
        start += size
    return np.array(entries)


_GOAL_FREE = _goal_free_entries()
"""The entries of the 35-value vector that :data:`GOAL_FREE_LAYOUT` keeps, in order."""


def goal_observation(
    obs: dict[str, np.ndarray], half_width: float, max_joint_speed: float, goal_in_observation: bool = True
) -> dict[str, np.ndarray]:
    """The goal dict of a ToolReach dict observation (one, or a batch with a leading axis).

    ``goal_in_observation``: True (the ``-v0`` ids) keeps the 35-value vector as
    ``observation``; False (the ``-v1`` ids) keeps its :data:`GOAL_FREE_OBS_SIZE` entries
    that do not depend on the ball.
    """
    touch = obs["touch"]
    achieved = np.concatenate([obs["tool"][..., 1, :] / half_width, touch], axis=-1)
    desired = np.concatenate([obs["ball"] / half_width, np.ones(touch.shape)], axis=-1)
    vector = vector_observation(obs, half_width, max_joint_speed)
    return {
        "observation": vector if goal_in_observation else vector[..., _GOAL_FREE],
        "achieved_goal": np.clip(achieved, -1.0, 1.0).astype(np.float32),
        "desired_goal": np.clip(desired, -1.0, 1.0).astype(np.float32),
    }


def _goal_space(goal_in_observation: bool) -> spaces.Dict:
    goal = spaces.Box(np.array([-1, -1, 0], np.float32), np.ones(GOAL_SIZE, np.float32), dtype=np.float32)
    size = VECTOR_OBS_SIZE if goal_in_observation else GOAL_FREE_OBS_SIZE
    return spaces.Dict(
        {
            "observation": spaces.Box(-1.0, 1.0, (size,), np.float32),
            "achieved_goal": goal,
            "desired_goal": goal,
        }
    )


class GoalReward:
    """The goal-conditioned reward, a function of the goals alone (shared by the single and the batched env).

    Attributes:
        reward_mode: ``"sparse"`` (0 at the goal, else -1) or ``"dense"`` (minus the distance).
        distance_threshold: the goal counts as reached within this tip-goal distance (units
            of the half-width).
    """

    reward_mode: str
    distance_threshold: float

    def _reached(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        achieved, desired = np.asarray(achieved_goal), np.asarray(desired_goal)
        distance = np.linalg.norm(achieved[..., :2] - desired[..., :2], axis=-1)
        same_grasp = np.abs(achieved[..., 2] - desired[..., 2]) < 0.5
        reached: np.ndarray = same_grasp & (distance < self.distance_threshold)
        return reached

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> Any:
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

    def compute_terminated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> Any:
        """Always False (a tracking task: reaching the goal does not end the episode)."""
        shape = np.asarray(achieved_goal).shape[:-1]
        return np.zeros(shape, bool) if shape else False

    def compute_truncated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> Any:
        """Always False: truncation is the ``TimeLimit`` of the registered ids."""
        shape = np.asarray(achieved_goal).shape[:-1]
        return np.zeros(shape, bool) if shape else False


def _check_kwargs(reward_mode: str, kwargs: dict[str, Any], condition: str, goal_in_observation: bool) -> str:
    if "obs_mode" in kwargs:
        raise ValueError("obs_mode is invalid here: the goal env's observation is always the goal dict")
    if not goal_in_observation and moving(condition)[1]:
        raise ValueError(
            f"condition={condition!r} is invalid with goal_in_observation=False (the -v1 ids): hindsight"
            " relabelling needs a goal that stands still; expected 'static' or 'moving_tool'"
        )
    return check_choice("reward_mode", reward_mode, REWARD_MODES)


class ToolReachGoalEnv(GoalReward, gym.Env):
    """ToolReach with ``observation`` / ``achieved_goal`` / ``desired_goal`` observations.

    Args:
        condition: as :class:`~toolreach_env.ToolReachEnv` (default ``"static"``); with
            ``goal_in_observation=False``, ``"static"`` or ``"moving_tool"`` (a still goal).
        reward_mode: ``"sparse"`` (0 at the goal, else -1) or ``"dense"`` (minus the distance).
        goal_in_observation: False (the ``-v1`` ids): ``observation`` holds nothing of the
            ball (:data:`GOAL_FREE_LAYOUT`); True (the default, and the ``-v0`` ids): the
            35-value vector, ball included, so the goal leaks into the observation (kept so
            that ``-v0`` results reproduce).
        **kwargs: every other :class:`~toolreach_env.ToolReachEnv` argument (speeds, noise,
            geometry, ``render_mode``); ``obs_mode`` is set here.
    """

    metadata = ToolReachEnv.metadata

    def __init__(
        self,
        condition: str = "static",
        *,
        reward_mode: str = "sparse",
        goal_in_observation: bool = True,
        **kwargs: Any,
    ) -> None:
        self.reward_mode = _check_kwargs(reward_mode, kwargs, condition, goal_in_observation)
        self._env = ToolReachEnv(condition, obs_mode="dict", **kwargs)
        self.render_mode = self._env.render_mode
        self._half = self._env.config.half_width
        self._goal_in_observation = goal_in_observation
        self.distance_threshold = SUCCESS_DISTANCE / self._half
        self.observation_space = _goal_space(goal_in_observation)
        self.action_space = self._env.action_space

    @property
    def condition(self) -> str:
        return self._env.condition

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        obs, info = self._env.reset(seed=seed, options=options)
        goal_obs = goal_observation(obs, self._half, self._env.max_joint_speed, self._goal_in_observation)
        if self._goal_in_observation:  # -v0: the goal reached, this step
            info["is_success"] = bool(self._reached(goal_obs["achieved_goal"], goal_obs["desired_goal"]))
        return goal_obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, _, _, _, info = self._env.step(action)
        goal_obs = goal_observation(obs, self._half, self._env.max_joint_speed, self._goal_in_observation)
        achieved, desired = goal_obs["achieved_goal"], goal_obs["desired_goal"]
        if self._goal_in_observation:
            info["is_success"] = bool(self._reached(achieved, desired))
        reward = float(self.compute_reward(achieved, desired, info))
        terminated = bool(self.compute_terminated(achieved, desired, info))
        truncated = bool(self.compute_truncated(achieved, desired, info))
        return goal_obs, reward, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        return self._env.render()

    def close(self) -> None:
        self._env.close()


class ToolReachGoalVectorEnv(GoalReward, VectorEnv):
    """``num_envs`` goal-conditioned ToolReach envs as one batch (the goal ids' ``vector_entry_point``).

    Sub-env ``i`` plays the episode of a :class:`ToolReachGoalEnv` seeded as
    :class:`~toolreach_env.vector.ToolReachVectorEnv` seeds it, truncated after
    ``max_episode_steps``: the same goal observations, rewards, ``compute_reward`` and
    ``info``, plus ``condition``. A finished sub-env is
    reset within the step (its last goal observation in ``info["final_obs"]``) unless
    ``autoreset_mode`` is ``DISABLED``.

    Args:
        num_envs: sub-envs.
        condition: as :class:`ToolReachGoalEnv` (default ``"static"``).
        reward_mode: ``"sparse"`` or ``"dense"``.
        goal_in_observation: as :class:`ToolReachGoalEnv` (False: the ``-v1`` ids).
        max_episode_steps: truncation (default :data:`~toolreach_env.conditions.MAX_EPISODE_STEPS`).
        autoreset_mode: as :class:`~toolreach_env.vector.ToolReachVectorEnv`.
        **kwargs: every other :class:`~toolreach_env.ToolReachEnv` argument but ``obs_mode``
            and ``render_mode``.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int,
        condition: str = "static",
        *,
        reward_mode: str = "sparse",
        goal_in_observation: bool = True,
        max_episode_steps: int | None = MAX_EPISODE_STEPS,
        autoreset_mode: AutoresetMode | str = AutoresetMode.SAME_STEP,
        **kwargs: Any,
    ) -> None:
        self.reward_mode = _check_kwargs(reward_mode, kwargs, condition, goal_in_observation)
        self._vec = ToolReachVectorEnv(
            num_envs,
            condition=condition,
            max_episode_steps=max_episode_steps,
            autoreset_mode=autoreset_mode,
            obs_mode="dict",
            **kwargs,
        )
        self.num_envs = self._vec.num_envs
        self.metadata = self._vec.metadata
        self._half = self._vec.config.half_width
        self._goal_in_observation = goal_in_observation
        self.distance_threshold = SUCCESS_DISTANCE / self._half
        self.single_observation_space = _goal_space(goal_in_observation)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.single_action_space = self._vec.single_action_space
        self.action_space = self._vec.action_space

    def _goals(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return goal_observation(obs, self._half, self._vec.config.max_joint_speed, self._goal_in_observation)

    def reset(self, *, seed: Any = None, options: Any = None) -> tuple[Any, dict[str, Any]]:
        obs, info = self._vec.reset(seed=seed, options=options)
        goals = self._goals(obs)
        if self._goal_in_observation:  # -v0: the goal reached, this step
            info["is_success"] = self._reached(goals["achieved_goal"], goals["desired_goal"])
        return goals, info

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        obs, _, terminated, truncated, info = self._vec.step(actions)
        goals = self._goals(obs)
        achieved, desired = goals["achieved_goal"], goals["desired_goal"]
        reward = np.asarray(self.compute_reward(achieved, desired, info), dtype=np.float64)
        if self._goal_in_observation:
            info["is_success"] = self._reached(achieved, desired)
        if "final_obs" in info:
            # a reset sub-env's reward (and -v0's success) are those of its last step, not of the new start
            for i in np.flatnonzero(info["_final_obs"]).tolist():
                final = self._goals(info["final_obs"][i])
                last_achieved, last_desired = final["achieved_goal"], final["desired_goal"]
                reward[i] = self.compute_reward(last_achieved, last_desired, None)
                if self._goal_in_observation:
                    info["final_info"][i]["is_success"] = bool(self._reached(last_achieved, last_desired))
                info["final_obs"][i] = final
        return goals, reward, terminated, truncated, info

    def close_extras(self, **kwargs: Any) -> None:
        self._vec.close()

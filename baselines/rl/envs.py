"""The training env: ToolReach with a condition drawn anew at each reset, and its vec-env stack.

One model is trained for the whole benchmark: each episode draws its condition from the
``conditions`` hyperparameter (by default the paper's three) and the env draws a moving
object's speed uniformly in [0, 8] px/step, so the same model is evaluated on every
condition. :func:`make_training_vec_env` builds what the algorithm steps: a
``SubprocVecEnv`` (``torch.set_num_threads(1)`` in every worker) or, for one env, an
in-process ``DummyVecEnv``, wrapped in ``VecMonitor``; :mod:`baselines.rl.train` adds
``VecNormalize`` on top.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym

from toolreach_env.conditions import BENCHMARK_CONDITIONS
from toolreach_env.env import ToolReachEnv

__all__ = ["ENV_ID", "MixedConditionEnv", "make_training_env", "make_training_vec_env"]

ENV_ID = "ToolReachMixed-v0"
"""The name of the training env (:class:`MixedConditionEnv`): the section of each hyperparameter file."""


class MixedConditionEnv(gym.Env):
    """A ToolReach env (vector observation) whose condition is drawn anew at each reset.

    One ``ToolReachEnv`` per condition is kept; ``reset`` picks one uniformly with
    ``self.np_random`` and hands it a seed drawn from the same generator the first time,
    so a seeded env replays exactly. Observation and action spaces are ToolReach's.
    ``info["condition"]`` names the episode's condition.

    Args:
        conditions: conditions to draw from (default the paper's three).
        env_kwargs: extra ``ToolReachEnv`` arguments.
    """

    metadata = ToolReachEnv.metadata

    def __init__(
        self, conditions: Sequence[str] = BENCHMARK_CONDITIONS, env_kwargs: Mapping[str, Any] | None = None
    ) -> None:
        kwargs = dict(env_kwargs or {})
        self._conditions = tuple(conditions)
        self._envs = [ToolReachEnv(condition=c, obs_mode="vector", **kwargs) for c in self._conditions]
        self._seeded = [False] * len(self._envs)
        self._active = 0
        self.observation_space = self._envs[0].observation_space
        self.action_space = self._envs[0].action_space

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        if seed is not None:
            self._seeded = [False] * len(self._envs)
        self._active = int(self.np_random.integers(len(self._envs)))
        sub_seed = None
        if not self._seeded[self._active]:
            sub_seed = int(self.np_random.integers(2**31))
            self._seeded[self._active] = True
        obs, info = self._envs[self._active].reset(seed=sub_seed, options=options)
        return obs, {**info, "condition": self._conditions[self._active]}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        return self._envs[self._active].step(action)

    def close(self) -> None:
        for env in self._envs:
            env.close()


def make_training_env(
    conditions: Sequence[str], env_kwargs: Mapping[str, Any], max_episode_steps: int
) -> gym.Env:
    """One training env, built in its (fresh) worker process: one torch thread per process."""
    import torch

    torch.set_num_threads(1)
    env = MixedConditionEnv(tuple(conditions), dict(env_kwargs))
    return gym.wrappers.TimeLimit(env, max_episode_steps=max_episode_steps)


def make_training_vec_env(
    n_envs: int, conditions: Sequence[str], env_kwargs: Mapping[str, Any], max_episode_steps: int
) -> Any:
    """``VecMonitor`` over ``n_envs`` training envs (``SubprocVecEnv``, or ``DummyVecEnv`` for one)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    make = functools.partial(make_training_env, tuple(conditions), dict(env_kwargs), max_episode_steps)
    if n_envs == 1:
        venv = DummyVecEnv([make])
    else:
        venv = SubprocVecEnv([make] * n_envs, start_method="spawn")
    return VecMonitor(venv)

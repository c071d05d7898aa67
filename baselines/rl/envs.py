"""The training env: ToolReach with a condition drawn anew at each reset, and its vec-env stack.

One model is trained for the whole benchmark: each episode draws its condition from the
``conditions`` hyperparameter (by default the paper's three) and, with ``speed_levels``
(default 9), a moving object's speed like the benchmark's protocol does, an integer
uniform in 0..8 px/step (0 included: the object then starts within reach, as in the
protocol's speed-0 trials), so the same model is evaluated on every condition. A training
variant (the evaluation is unchanged: it always runs the protocol's trials) may shorten
the training episodes (``max_episode_steps``: the time-limit truncation is flagged as
``TimeLimit.truncated``, so SB3 bootstraps it rather than treating it as an end) and
oversample speed 0 (``speed_zero_fraction``: that fraction of the episodes at speed 0, the
others uniform over 1..8); the defaults are the protocol's 3000 steps and uniform levels. Training
episodes are drawn from generators seeded through :func:`training_seed`, a stream of its
own, disjoint from the benchmark's trial seeds. :func:`make_training_vec_env` (or
:func:`training_vec_env`, from a hyperparameter section) builds what the algorithm steps:
the batched in-process env (:class:`~baselines.rl.batched.BatchedVecEnv`, the default), or
a ``SubprocVecEnv`` (``torch.set_num_threads(1)`` in every worker; for one env an
in-process ``DummyVecEnv``), wrapped in ``VecMonitor``; :mod:`baselines.rl.train` adds
``VecNormalize`` on top.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from toolreach_env.conditions import BENCHMARK_CONDITIONS
from toolreach_env.env import ToolReachEnv
from toolreach_env.vector import check_zero_fraction, draw_speed_level, speed_options

__all__ = [
    "ENV_ID",
    "VEC_ENVS",
    "MixedConditionEnv",
    "make_training_env",
    "make_training_vec_env",
    "training_seed",
    "training_vec_env",
]

ENV_ID = "ToolReachMixed-v0"
"""The name of the training env (:class:`MixedConditionEnv`): the section of each hyperparameter file."""
VEC_ENVS = ("batched", "subproc")
"""The vectorised envs training can step: one process for all scenes, or one worker each."""
_TRAINING_STREAM = 0x7261696E  # the spawn key of training seeds (the benchmark's keys are condition indices)


def training_seed(seed: int) -> int:
    """The env seed of training seed ``seed``: a ``SeedSequence`` stream no benchmark trial draws from."""
    return int(np.random.SeedSequence(seed, spawn_key=(_TRAINING_STREAM,)).generate_state(1)[0])


class MixedConditionEnv(gym.Env):
    """A ToolReach env (vector observation) whose condition is drawn anew at each reset.

    One ``ToolReachEnv`` per condition is kept; ``reset`` picks one uniformly with
    ``self.np_random`` and hands it a seed drawn from the same generator the first time,
    so a seeded env replays exactly. Observation and action spaces are ToolReach's.
    ``info["condition"]`` names the episode's condition.

    Args:
        conditions: conditions to draw from (default the paper's three).
        env_kwargs: extra ``ToolReachEnv`` arguments.
        speed_levels: if set, each episode's moving objects move at an integer speed
            uniform in ``0 .. speed_levels - 1`` px/step (the protocol's levels), drawn by
            the condition's env; None leaves the env's own speed draw.
        speed_zero_fraction: with ``speed_levels``, the fraction of episodes at speed 0,
            the others uniform over ``1 .. speed_levels - 1``; None: all levels equally likely.

    Raises:
        ValueError: ``speed_zero_fraction`` outside [0, 1], or without ``speed_levels``.
    """

    metadata = ToolReachEnv.metadata

    def __init__(
        self,
        conditions: Sequence[str] = BENCHMARK_CONDITIONS,
        env_kwargs: Mapping[str, Any] | None = None,
        speed_levels: int | None = None,
        speed_zero_fraction: float | None = None,
    ) -> None:
        kwargs = dict(env_kwargs or {})
        self._speed_levels = speed_levels
        self._zero_fraction = check_zero_fraction(speed_zero_fraction, speed_levels)
        self._conditions = tuple(conditions)
        self._envs = [ToolReachEnv(condition=c, obs_mode="vector", **kwargs) for c in self._conditions]
        self._seeded = [False] * len(self._envs)
        self._active = 0
        self.observation_space = self._envs[0].observation_space
        self.action_space = self._envs[0].action_space

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=None if seed is None else training_seed(seed))
        if seed is not None:
            self._seeded = [False] * len(self._envs)
        self._active = int(self.np_random.integers(len(self._envs)))
        sub_seed = None
        if not self._seeded[self._active]:
            sub_seed = int(self.np_random.integers(2**31))
            self._seeded[self._active] = True
        env, condition = self._envs[self._active], self._conditions[self._active]
        if self._speed_levels is not None and not options:
            if sub_seed is not None:
                gym.Env.reset(env, seed=sub_seed)
                sub_seed = None
            level = draw_speed_level(env.np_random, self._speed_levels, self._zero_fraction)
            options = speed_options(condition, level)
        obs, info = env.reset(seed=sub_seed, options=options)
        return obs, {**info, "condition": condition}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        return self._envs[self._active].step(action)

    def close(self) -> None:
        for env in self._envs:
            env.close()


def make_training_env(
    conditions: Sequence[str],
    env_kwargs: Mapping[str, Any],
    max_episode_steps: int,
    speed_levels: int | None = None,
    speed_zero_fraction: float | None = None,
) -> gym.Env:
    """One training env, built in its (fresh) worker process: one torch thread per process."""
    import torch

    torch.set_num_threads(1)
    env = MixedConditionEnv(tuple(conditions), dict(env_kwargs), speed_levels, speed_zero_fraction)
    return gym.wrappers.TimeLimit(env, max_episode_steps=max_episode_steps)


def _make_in_worker(*args: Any) -> gym.Env:
    """:func:`make_training_env` in a ``SubprocVecEnv`` worker, which ignores SIGINT and SIGTERM.

    The learner stops at its next rollout start and steps its workers until then (a Ctrl-C
    reaches the whole process group); a worker ends when the learner closes its pipe, or dies.
    """
    import signal

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    return make_training_env(*args)


def make_training_vec_env(
    n_envs: int,
    conditions: Sequence[str],
    env_kwargs: Mapping[str, Any],
    max_episode_steps: int,
    speed_levels: int | None = None,
    vec_env: str = "batched",
    speed_zero_fraction: float | None = None,
) -> Any:
    """``VecMonitor`` over ``n_envs`` training envs: batched in one process, or ``SubprocVecEnv`` workers.

    Episodes are truncated after ``max_episode_steps`` env steps, flagged in the step's
    info as ``TimeLimit.truncated`` (with ``terminal_observation``), which SB3 bootstraps.

    Raises:
        ValueError: ``vec_env`` is not one of :data:`VEC_ENVS`, or a bad ``speed_zero_fraction``.
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    if vec_env == "batched":
        from baselines.rl.batched import BatchedVecEnv

        batched = BatchedVecEnv(
            n_envs,
            tuple(conditions),
            dict(env_kwargs),
            max_episode_steps,
            speed_levels,
            training_seed,
            speed_zero_fraction,
        )
        return VecMonitor(batched)
    if vec_env != "subproc":
        raise ValueError(f"vec_env={vec_env!r} is invalid: expected one of {', '.join(VEC_ENVS)}")
    args = (tuple(conditions), dict(env_kwargs), max_episode_steps, speed_levels, speed_zero_fraction)
    if n_envs == 1:
        return VecMonitor(DummyVecEnv([functools.partial(make_training_env, *args)]))
    in_worker = functools.partial(_make_in_worker, *args)
    return VecMonitor(SubprocVecEnv([in_worker] * n_envs, start_method="spawn"))


def training_vec_env(hyperparams: Mapping[str, Any]) -> Any:
    """:func:`make_training_vec_env` as a hyperparameter section (:mod:`baselines.rl.hyperparams`) describes it."""
    return make_training_vec_env(
        hyperparams["n_envs"],
        hyperparams["conditions"],
        hyperparams["env_kwargs"],
        hyperparams["max_episode_steps"],
        hyperparams["speed_levels"],
        hyperparams["vec_env"],
        hyperparams.get("speed_zero_fraction"),
    )

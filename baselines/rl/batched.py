"""stable-baselines3's ``VecEnv`` over the batched ToolReach env (:mod:`toolreach_env.vector`).

One process steps every training scene at once, so the learner no longer waits on worker
pipes: SB3's semantics are kept (a finished sub-env is reset within the step, its last
observation in ``info["terminal_observation"]``, ``TimeLimit.truncated`` set on
truncation; ``seed()`` applies at the next ``reset()``), so ``VecMonitor`` and
``VecNormalize`` stack on it as on a ``SubprocVecEnv``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from toolreach_env import MAX_EPISODE_STEPS
from toolreach_env.vector import ToolReachVectorEnv

__all__ = ["BatchedVecEnv"]


class BatchedVecEnv(VecEnv):
    """``n_envs`` ToolReach scenes (vector observation) as one SB3 ``VecEnv``.

    Args:
        n_envs: sub-envs.
        conditions: conditions each episode draws from, uniformly.
        env_kwargs: extra ``ToolReachEnv`` arguments (``obs_mode`` is always ``"vector"``).
        max_episode_steps: env steps per episode (default the protocol's trial length).
        speed_levels: the protocol's speed levels drawn per episode (None: the env's own draw).
        seed_transform: ``seed(s)`` seeds sub-env ``i`` with ``seed_transform(s + i)``
            (training passes :func:`~baselines.rl.envs.training_seed`, as its subprocess
            workers' :class:`~baselines.rl.envs.MixedConditionEnv` applies it).
        speed_zero_fraction: with ``speed_levels``, the fraction of episodes at speed 0
            (the others uniform over the other levels); None: every level equally likely.
    """

    def __init__(
        self,
        n_envs: int,
        conditions: Sequence[str],
        env_kwargs: dict[str, Any] | None = None,
        max_episode_steps: int = MAX_EPISODE_STEPS,
        speed_levels: int | None = None,
        seed_transform: Callable[[int], int] | None = None,
        speed_zero_fraction: float | None = None,
    ) -> None:
        kwargs = {k: v for k, v in dict(env_kwargs or {}).items() if k != "obs_mode"}
        self.venv = ToolReachVectorEnv(
            n_envs,
            tuple(conditions),
            max_episode_steps=max_episode_steps,
            speed_levels=speed_levels,
            speed_zero_fraction=speed_zero_fraction,
            mix_single=True,
            obs_mode="vector",
            **kwargs,
        )
        super().__init__(n_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self._actions: np.ndarray | None = None
        self._seed_transform = seed_transform

    def reset(self) -> np.ndarray:
        seeds = None
        if not all(s is None for s in self._seeds):
            transform = self._seed_transform or int
            seeds = [None if s is None else transform(s) for s in self._seeds]
        options = self._options if any(self._options) else None
        obs: np.ndarray
        obs, _ = self.venv.reset(seed=seeds, options=options)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> Any:
        assert self._actions is not None, "step_async() first"
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        self._actions = None
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        done = terminated | truncated
        if done.any():
            for i in np.flatnonzero(done).tolist():
                infos[i]["terminal_observation"] = info["final_obs"][i]
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                final = info["final_info"][i]
                infos[i]["is_success"] = bool(final["is_success"])  # the episode's, by the benchmark's rule
                infos[i]["condition"] = str(final["condition"])
        return obs, reward.astype(np.float32), done, infos

    def close(self) -> None:
        self.venv.close()

    # The batched env has no per-sub-env objects to address: attributes are the vector env's.
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.venv, attr_name)] * len(list(self._get_indices(indices)))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result] * len(list(self._get_indices(indices)))

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False] * len(list(self._get_indices(indices)))

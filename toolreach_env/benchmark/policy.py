"""What the benchmark drives: the Policy protocol, and helpers every agent shares.

A policy acts for a batch of envs at once. It is built by a factory with the signature
``make_policy(batch_size, env_kwargs, **options) -> Policy``; :mod:`toolreach_env.benchmark.
agents` finds factories by name.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = [
    "Policy",
    "PolicyFactory",
    "SeedablePolicy",
    "scale_to_action",
    "stack_observations",
]


@runtime_checkable
class Policy(Protocol):
    """What the runner drives: one object acting for a batch of ``B`` envs at once.

    Attributes:
        obs_mode: ``"dict"`` or ``"vector"``, the env observation mode the policy needs.

    ``reset(obs)`` is called once per batch of trials with the stacked first observations
    (a dict of arrays with a leading axis ``B``, as ``gym.make_vec`` gives them, or an array
    ``(B, n)`` for ``"vector"``); ``act(obs)`` is called once per env step and returns
    ``(B, 4)`` actions in ``[-1, 1]``.
    """

    obs_mode: str

    def reset(self, obs: Any) -> None:
        """Start a new batch of episodes from their first observations."""

    def act(self, obs: Any) -> np.ndarray:
        """Return ``(B, 4)`` actions for the batched observation ``obs``."""


@runtime_checkable
class SeedablePolicy(Policy, Protocol):
    """A policy with its own randomness may also implement ``seed``.

    The runner calls ``seed(seeds)`` before each ``reset`` with one integer per trial of the
    batch (derived from the trial specification), so that a stochastic policy gives the same
    result for a trial whatever batch or worker the trial ran in.
    """

    def seed(self, seeds: Sequence[int]) -> None:
        """Seed the per-trial random streams of the next batch."""


PolicyFactory = Callable[..., Policy]
"""``make_policy(batch_size: int, env_kwargs: dict, **options) -> Policy``."""


def stack_observations(observations: Sequence[Any]) -> Any:
    """Stack per-env observations into one batched observation (leading axis ``B``).

    Dict observations become a dict of stacked arrays (the layout of ``gym.make_vec``);
    array observations become one ``(B, ...)`` array.
    """
    if not observations:
        raise ValueError("stack_observations needs at least one observation")
    first = observations[0]
    if isinstance(first, Mapping):
        return {key: np.array([o[key] for o in observations]) for key in first}
    return np.array(list(observations))


def scale_to_action(joint_velocity: np.ndarray, max_joint_speed: float) -> np.ndarray:
    """Map desired joint velocities (rad/step, ``(B, 4)``) to actions in ``[-1, 1]``.

    Each row is scaled down as a whole when any joint would exceed the speed limit, so the
    direction of the joint-space motion is kept (unlike element-wise clipping).
    """
    action = np.asarray(joint_velocity, dtype=np.float64) / max_joint_speed
    peak = np.max(np.abs(action), axis=-1, keepdims=True)
    action = action / np.maximum(peak, 1.0)
    return action.astype(np.float32)

"""What the benchmark drives: the Policy protocol, its optional hooks, and helpers every agent shares.

A policy acts for a batch of envs at once. It is built by a factory with the signature
``make_policy(batch_size, env_kwargs, **options) -> Policy``; :mod:`toolreach_env.benchmark.
agents` finds factories by name and turns any of them into one
:class:`~toolreach_env.benchmark.agents.Agent`.

Besides ``reset`` and ``act`` (:class:`Policy`), a policy may implement optional hooks, each a
runtime-checkable protocol the episode loop tests with ``isinstance``:

* :class:`ObservationModePolicy` (``obs_mode``): the env observation it needs, ``"dict"`` or
  ``"vector"``; a policy without it gets :data:`DEFAULT_OBS_MODE` (``"dict"``);
* :class:`SeedablePolicy` (``seed(seeds)``): one seed per trial before each batch starts;
* :class:`SummarizingPolicy` (``episode_summary()``): one dict per trial after its last step,
  stored in the trial's record as ``agent_summary``;
* :class:`OverlayPolicy` (``overlay(index)``): what ``toolreach video`` draws over a trial.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = [
    "DEFAULT_OBS_MODE",
    "OBS_MODES",
    "ObservationModePolicy",
    "OverlayPolicy",
    "Policy",
    "PolicyFactory",
    "SeedablePolicy",
    "SummarizingPolicy",
    "obs_mode_of",
    "scale_to_action",
    "stack_observations",
]

OBS_MODES = ("dict", "vector")
"""The env observation modes a policy may ask for."""
DEFAULT_OBS_MODE = "dict"
"""What a policy without ``obs_mode`` gets: the dict observation (every policy can read it)."""


@runtime_checkable
class Policy(Protocol):
    """What the runner drives: one object acting for a batch of ``B`` envs at once.

    ``reset(obs)`` is called once per batch of trials with the batched first observations
    (a dict of arrays with a leading axis ``B``, as ``gym.make_vec`` gives them, or an array
    ``(B, n)`` for ``"vector"``); ``act(obs)`` is called once per env step and returns
    ``(B, 4)`` actions in ``[-1, 1]``.
    """

    def reset(self, obs: Any) -> None:
        """Start a new batch of episodes from their first observations."""

    def act(self, obs: Any) -> np.ndarray:
        """Return ``(B, 4)`` actions for the batched observation ``obs``."""


@runtime_checkable
class ObservationModePolicy(Protocol):
    """A policy that names the env observation it needs.

    Attributes:
        obs_mode: ``"dict"`` or ``"vector"`` (:data:`OBS_MODES`).
    """

    obs_mode: str


@runtime_checkable
class SeedablePolicy(Policy, Protocol):
    """A policy with its own randomness implements ``seed``.

    The runner calls ``seed(seeds)`` before each ``reset`` with one integer per trial of the
    batch (derived from the trial specification), so that a stochastic policy gives the same
    result for a trial whatever batch or worker the trial ran in.
    """

    def seed(self, seeds: Sequence[int]) -> None:
        """Seed the per-trial random streams of the next batch."""


@runtime_checkable
class SummarizingPolicy(Protocol):
    """A policy that describes its own end state per trial (e.g. a belief)."""

    def episode_summary(self) -> Sequence[Mapping[str, Any]]:
        """One JSON-serialisable dict per trial of the batch, read after the last step."""


@runtime_checkable
class OverlayPolicy(Protocol):
    """A policy that shows something of itself over a filmed trial.

    The dict of ``overlay(index)`` (``index`` = the trial's row in its batch) may hold
    ``"arms"``: ``(label, joints (k, 2) px, (r, g, b))`` tuples, drawn translucently;
    ``"markers"``: ``(label, point (2,) px, (r, g, b))`` rings; ``"text"``: a short status line.
    """

    def overlay(self, index: int) -> Mapping[str, Any]:
        """What to draw over trial ``index`` of the batch now (read only)."""


PolicyFactory = Callable[..., Policy]
"""``make_policy(batch_size: int, env_kwargs: dict, **options) -> Policy``."""


def obs_mode_of(policy: object) -> str:
    """The observation mode ``policy`` needs: its ``obs_mode``, else :data:`DEFAULT_OBS_MODE`.

    Raises:
        ValueError: ``obs_mode`` is not one of :data:`OBS_MODES`.
    """
    mode = policy.obs_mode if isinstance(policy, ObservationModePolicy) else DEFAULT_OBS_MODE
    if mode not in OBS_MODES:
        raise ValueError(
            f"obs_mode={mode!r} of the policy is invalid: expected one of {', '.join(OBS_MODES)}"
        )
    return mode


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
    result: np.ndarray = action.astype(np.float32)
    return result

"""The Policy protocol, the agent registry and helpers shared by agents.

The runner drives any object that follows :class:`Policy`. Agents are found by name in
:data:`AGENTS`, which maps a short name to ``"module:factory"``; the module is imported only
when the agent is asked for (:func:`load_factory`), so importing ``toolreach_env`` never
imports agent code. A ``"module:factory"`` string that is not a registered name is accepted
too, which is how you plug in your own policy without editing the registry.

A factory has the signature ``make_policy(batch_size, env_kwargs, **options) -> Policy``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping, Sequence
from types import MappingProxyType
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = [
    "AGENTS",
    "AgentNotFoundError",
    "Policy",
    "PolicyFactory",
    "SeedablePolicy",
    "AGENT_SOURCES",
    "agent_available",
    "agent_source",
    "load_factory",
    "resolve_agent",
    "scale_to_action",
    "stack_observations",
]

AGENTS: Mapping[str, str] = MappingProxyType(
    {
        "random": "baselines.random_policy:make_policy",
        "oracle": "baselines.oracle:make_policy",
        "aif": "aif_agent.adapter:make_policy",
        "ppo": "baselines.ppo:make_policy",
    }
)
"""Registered agents: name -> ``"module:factory"`` (read-only)."""

AGENT_SOURCES: Mapping[str, str] = MappingProxyType({"aif": "aif_agent"})
"""Code whose change changes an agent's results, where it is more than the factory's own
module (a package name means all of its files). Hashed into a run's configuration."""


class AgentNotFoundError(ValueError):
    """An agent name or ``"module:factory"`` string that cannot be loaded."""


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


def agent_source(agent: str) -> str:
    """The module or package whose sources determine ``agent``'s behaviour."""
    return AGENT_SOURCES.get(agent, resolve_agent(agent).partition(":")[0])


def resolve_agent(agent: str) -> str:
    """Return the ``"module:factory"`` string of ``agent`` (a registered name or the spec itself).

    Raises:
        AgentNotFoundError: ``agent`` is neither a registered name nor ``"module:factory"``.
    """
    if agent in AGENTS:
        return AGENTS[agent]
    module, sep, attr = agent.partition(":")
    if sep and module and attr:
        return agent
    known = ", ".join(sorted(AGENTS))
    raise AgentNotFoundError(
        f"unknown agent {agent!r}: use one of {known} or a 'module:factory' string"
    )


def load_factory(agent: str) -> PolicyFactory:
    """Import and return the policy factory of ``agent`` (a name or ``"module:factory"``).

    Raises:
        AgentNotFoundError: the name is unknown, its module cannot be imported, or the module
            has no such callable. The message says which.
    """
    spec = resolve_agent(agent)
    module_name, _, attr = spec.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name is not None and module_name.startswith(exc.name):
            raise AgentNotFoundError(
                f"agent {agent!r} is not available: module {module_name!r} is not installed"
                " or not written yet"
            ) from exc
        raise AgentNotFoundError(
            f"agent {agent!r} could not be loaded: {module_name!r} needs missing module"
            f" {exc.name!r}"
        ) from exc
    factory = getattr(module, attr, None)
    if not callable(factory):
        raise AgentNotFoundError(f"agent {agent!r}: {module_name!r} has no callable {attr!r}")
    return factory


def agent_available(agent: str) -> bool:
    """True if :func:`load_factory` would succeed for ``agent``."""
    try:
        load_factory(agent)
    except AgentNotFoundError:
        return False
    return True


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

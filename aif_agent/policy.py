"""The agent as a benchmark policy: ``make_policy`` (registered as ``aif``), the
:class:`AIFPolicy` wrapper and the belief overlay that ``toolreach video`` draws.

The policy protocol is that of docs/interfaces.md (``obs_mode``, ``reset``, ``act``); the
env's geometry keyword arguments set the matching :class:`~aif_agent.config.AgentConfig`
fields, and the agent's options override the others. Actions come back as float32 in
[-1, 1] (the agent's joint-velocity command divided by ``max_joint_speed`` and clipped,
:func:`aif_agent.agent.motor_command`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields, replace
from typing import Any

import numpy as np

from toolreach_env.benchmark.agents import describe

from . import discrete
from .agent import AIFAgent
from .config import AgentConfig
from .presets import PAPER
from .state import ARM, BALL, HAND_LEVEL, TOOL

__all__ = ["AIFPolicy", "belief_overlay", "config_from_env_kwargs", "make_paper_policy", "make_policy"]


def config_from_env_kwargs(
    env_kwargs: Mapping[str, Any] | None, base: AgentConfig | None = None, **overrides: Any
) -> AgentConfig:
    """An :class:`AgentConfig` (``base``, default the tuned one) whose geometry matches the
    env's constructor kwargs, with ``overrides``.

    Raises ``ValueError`` naming any override that is not an ``AgentConfig`` field.
    """
    env_kwargs = env_kwargs or {}
    geo: dict[str, Any] = {}
    if env_kwargs.get("link_lengths") is not None:
        geo["link_lengths"] = tuple(float(x) for x in env_kwargs["link_lengths"])
    if env_kwargs.get("tool_length") is not None:
        geo["tool_length"] = float(env_kwargs["tool_length"])
    if env_kwargs.get("max_joint_speed") is not None:
        geo["max_joint_speed"] = float(env_kwargs["max_joint_speed"])
    names = {f.name for f in fields(AgentConfig)}
    unknown = set(overrides) - names
    if unknown:
        raise ValueError(f"unknown AgentConfig option(s): {sorted(unknown)}")
    return replace(base or AgentConfig(), **geo, **overrides)


class AIFPolicy:
    """Policy protocol wrapper (docs/interfaces.md): ``obs_mode``, ``reset``, ``act``."""

    obs_mode = "dict"

    def __init__(self, batch_size: int, config: AgentConfig) -> None:
        self.agent = AIFAgent(config, batch_size)

    def reset(self, obs: Mapping[str, Any]) -> None:
        """Start a batch of trials."""
        self.agent.reset(obs)

    def act(self, obs: Mapping[str, Any]) -> np.ndarray:
        """``(batch, 4)`` float32 actions in [-1, 1]."""
        return self.agent.act(obs).astype(np.float32)

    def trace(self) -> dict[str, np.ndarray]:
        """The agent's beliefs, errors and discrete variables (:meth:`AIFAgent.trace`)."""
        return self.agent.trace()

    def episode_summary(self) -> list[dict[str, Any]]:
        """Per trial of the batch, the discrete posterior at the end of the episode: the most
        probable state's name and its probability (stored in the benchmark's trial records)."""
        st = self.agent.state
        if st is None:
            return []
        best = np.argmax(st.s, axis=1)
        return [
            {"discrete_state": discrete.state_name(int(k)), "p": round(float(st.s[i, k]), 4)}
            for i, k in enumerate(best)
        ]

    def overlay(self, index: int) -> dict[str, Any]:
        """What ``toolreach video`` draws over trial ``index`` of the batch (read only).

        ``arms``: the potential configurations for the tool and the ball (joints from the
        base through the extrinsic beliefs of levels 1-5 of those pathways, px);
        ``markers``: the arm entity's belief of its hand; ``text``: the most probable
        discrete state and next discrete action, short for the video's status line (e.g.
        ``"at tool/grasped -> ball"``, the next action being stay, tool or ball).
        """
        st = self.agent.state
        if st is None:
            return {}
        p_action = discrete.action_probabilities(st.q_pi[index], self.agent.params.model.policies)
        action = discrete.ACTION_NAMES[int(np.argmax(p_action))].removeprefix("to_")
        text = f"{discrete.state_name(int(np.argmax(st.s[index]))).replace(' / ', '/')} -> {action}"
        return belief_overlay(st.mu_ext[index], self.agent.config.arm_length, text)


TOOL_GHOST = (230, 140, 0)
BALL_GHOST = (40, 160, 70)
HAND_BELIEF = (40, 90, 220)


def belief_overlay(mu_ext: np.ndarray, arm_length: float, text: str = "") -> dict[str, Any]:
    """Overlay dict (arms, markers, text) from one trial's ``mu_ext`` ``(L, E, 3)``.

    Shared by :meth:`AIFPolicy.overlay` and the figures drawn from recorded traces.
    """
    base = np.zeros((1, 2))
    arms = [
        (label, np.vstack((base, mu_ext[:, e, :2] * arm_length)), color)
        for label, e, color in (
            ("tool configuration", TOOL, TOOL_GHOST),
            ("ball configuration", BALL, BALL_GHOST),
        )
    ]
    hand = mu_ext[HAND_LEVEL, ARM, :2] * arm_length
    return {"arms": arms, "markers": [("hand belief", hand, HAND_BELIEF)], "text": text}


@describe(sources=("aif_agent",), demo_priority=10, options=AgentConfig)
def make_policy(batch_size: int, env_kwargs: Mapping[str, Any] | None = None, **options: Any) -> AIFPolicy:
    """Factory for the runner: ``options`` override :class:`AgentConfig` fields."""
    return AIFPolicy(batch_size, config_from_env_kwargs(env_kwargs, **options))


@describe(sources=("aif_agent",), demo_priority=1, options=PAPER)
def make_paper_policy(
    batch_size: int, env_kwargs: Mapping[str, Any] | None = None, **options: Any
) -> AIFPolicy:
    """Factory of the paper preset (:data:`aif_agent.presets.PAPER`, agent ``aif-paper``):
    ``options`` override its fields."""
    return AIFPolicy(batch_size, config_from_env_kwargs(env_kwargs, PAPER, **options))

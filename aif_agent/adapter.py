"""Adapter between ToolReach's dict observations and the agent's normalised inputs.

The only module that knows the env's observation format (docs/interfaces.md). It does not
import ``toolreach_env``: the format is plain arrays. Observations may be single
(unbatched) or batched with a leading axis as from ``gym.make_vec``.

* angles / 180 deg (so pi rad -> 1), lengths and positions / arm length (500 px);
* the agent's joint-velocity command (rad per env step) -> env action in [-1, 1] by
  dividing by ``max_joint_speed`` and clipping (done in :func:`aif_agent.agent.step`).
"""

from __future__ import annotations

from dataclasses import fields, replace
from typing import Any

import numpy as np

from toolreach_env.benchmark.agents import describe

from .agent import N_ENTITY, N_LEVEL, AIFAgent, Inputs
from .config import AgentConfig

OBS_SHAPES: dict[str, tuple[int, ...]] = {
    "joint_angles": (4,),
    "joint_velocities": (4,),
    "link_positions": (4, 2),
    "tool": (2, 2),
    "tool_velocity": (2,),
    "ball": (2,),
    "ball_velocity": (2,),
    "touch": (1,),
}


def _get(obs: dict, key: str, batch_size: int) -> np.ndarray:
    if key not in obs:
        raise ValueError(f"observation is missing key {key!r} (expected shape "
                         f"(batch, {', '.join(map(str, OBS_SHAPES[key]))}))")
    arr = np.asarray(obs[key], dtype=np.float64)
    shape = OBS_SHAPES[key]
    if arr.shape == shape and batch_size == 1:
        arr = arr[None]
    if arr.shape != (batch_size,) + shape:
        raise ValueError(f"observation {key!r} has shape {arr.shape}, expected "
                         f"{(batch_size,) + shape} (batch_size={batch_size})")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"observation {key!r} contains NaN or inf")
    return arr


def observation_to_inputs(obs: dict, cfg: AgentConfig, batch_size: int) -> Inputs:
    """Env dict observation -> normalised :class:`aif_agent.agent.Inputs`.

    Raises ``ValueError`` naming the key and the expected shape on a missing key, a wrong
    shape or a non-finite value.
    """
    scale = cfg.arm_length
    q = _get(obs, "joint_angles", batch_size) / np.pi
    dq = _get(obs, "joint_velocities", batch_size) / np.pi
    links = _get(obs, "link_positions", batch_size) / scale
    tool = _get(obs, "tool", batch_size) / scale
    tool_v = _get(obs, "tool_velocity", batch_size) / scale
    ball = _get(obs, "ball", batch_size) / scale
    ball_v = _get(obs, "ball_velocity", batch_size) / scale
    touch = _get(obs, "touch", batch_size)[:, 0]
    y_vis = np.zeros((batch_size, N_LEVEL, N_ENTITY, 2))
    y_vis[:, :4, 0] = links
    y_vis[:, 3, 1] = tool[:, 0]
    y_vis[:, 4, 1] = tool[:, 1]
    y_vis[:, 4, 2] = ball
    y_vis1 = np.zeros_like(y_vis)
    vis1_mask = np.zeros((batch_size, N_LEVEL, N_ENTITY))
    free = touch < 0.5
    y_vis1[:, 4, 2] = ball_v
    vis1_mask[:, 4, 2] = 1.0
    # the free tool translates without spinning: origin and tip share its velocity
    y_vis1[:, 3, 1] = tool_v
    y_vis1[:, 4, 1] = tool_v
    vis1_mask[:, 3, 1] = free
    vis1_mask[:, 4, 1] = free
    return Inputs(q, dq, y_vis, y_vis1, vis1_mask, (touch > 0.5).astype(float))


def config_from_env_kwargs(env_kwargs: dict | None, **overrides: Any) -> AgentConfig:
    """An :class:`AgentConfig` whose geometry matches the env's constructor kwargs."""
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
    return replace(AgentConfig(), **geo, **overrides)


class AIFPolicy:
    """Policy protocol wrapper (docs/interfaces.md): ``obs_mode``, ``reset``, ``act``."""

    obs_mode = "dict"

    def __init__(self, batch_size: int, config: AgentConfig) -> None:
        self.agent = AIFAgent(config, batch_size)

    def reset(self, obs: dict) -> None:
        """Start a batch of trials."""
        self.agent.reset(obs)

    def act(self, obs: dict) -> np.ndarray:
        """``(batch, 4)`` float32 actions in [-1, 1]."""
        return self.agent.act(obs).astype(np.float32)

    def trace(self) -> dict[str, np.ndarray]:
        """The agent's trace (SPEC 2.3)."""
        return self.agent.trace()

    def overlay(self, index: int) -> dict[str, Any]:
        """What ``toolreach video`` draws over trial ``index`` of the batch (read only).

        ``arms``: the potential configurations for the tool and the ball (joints from the
        base through the extrinsic beliefs of levels 1-5 of those pathways, px);
        ``markers``: the arm entity's belief of its hand; ``text``: the most probable
        discrete state and next discrete action, short for the video's status line (e.g.
        ``"at tool/grasped -> ball"``, the next action being stay, tool or ball).
        """
        from .discrete import ACTION_NAMES
        from .recorder import state_name

        st = self.agent.state
        if st is None:
            return {}
        first = self.agent.params.model.policies[:, 0]
        p_action = [st.q_pi[index, first == u].sum() for u in range(len(ACTION_NAMES))]
        action = ACTION_NAMES[int(np.argmax(p_action))].removeprefix("to_")
        text = f"{state_name(int(np.argmax(st.s[index]))).replace(' / ', '/')} -> {action}"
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
        for label, e, color in (("tool configuration", 1, TOOL_GHOST), ("ball configuration", 2, BALL_GHOST))
    ]
    hand = mu_ext[3, 0, :2] * arm_length
    return {"arms": arms, "markers": [("hand belief", hand, HAND_BELIEF)], "text": text}


@describe(sources=("aif_agent",), demo_priority=10)
def make_policy(batch_size: int, env_kwargs: dict | None = None, **options: Any) -> AIFPolicy:
    """Factory for the runner: ``options`` override :class:`AgentConfig` fields."""
    return AIFPolicy(batch_size, config_from_env_kwargs(env_kwargs, **options))

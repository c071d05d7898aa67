"""The env's dict observations as the agent's normalised inputs.

The only module that knows the env's observation format (docs/interfaces.md); the format is
plain arrays, so nothing of ``toolreach_env`` is imported. Observations may be single
(unbatched, for ``batch_size=1``) or batched with a leading axis as from ``gym.make_vec``.
Angles are divided by 180 deg (so pi rad -> 1), lengths and positions by the arm length
(500 px by default). Each observed position is placed at its level and entity: the arm's link
ends at levels 1-4 of the arm, the tool origin at level 4 and the tip at level 5 of the tool
pathway, the ball at level 5 of the ball pathway.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

from .config import AgentConfig
from .state import ARM, BALL, HAND_LEVEL, N_ENTITY, N_JOINT, N_LEVEL, TOOL, VIRTUAL_LEVEL

__all__ = ["OBS_SHAPES", "Inputs", "link_end_velocities", "observation_to_inputs"]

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
"""Shape of each observation key for one trial (the batch axis comes first)."""


class Inputs(NamedTuple):
    """Normalised observations (angles / 180 deg, lengths / arm length).

    y_prop ``(B, 4)`` joint angles; y_prop1 ``(B, 4)`` joint velocities per env step; y_vis
    ``(B, L, E, 2)`` observed positions placed at their level/entity; y_vis1 same for
    velocities per env step; vis1_mask ``(B, L, E)`` which velocities are observed, as a
    weight on ``pi_vel_obs`` (1 for the objects, ``pi_vis_arm / pi_vis_obj`` for the arm's
    link ends with ``observe_arm_velocity``, 0 where none is observed); touch ``(B,)`` 1
    while the tool is held.
    """

    y_prop: np.ndarray
    y_prop1: np.ndarray
    y_vis: np.ndarray
    y_vis1: np.ndarray
    vis1_mask: np.ndarray
    touch: np.ndarray


def _get(obs: Mapping[str, Any], key: str, batch_size: int) -> np.ndarray:
    if key not in obs:
        raise ValueError(
            f"observation is missing key {key!r} (expected shape "
            f"(batch, {', '.join(map(str, OBS_SHAPES[key]))}))"
        )
    arr = np.asarray(obs[key], dtype=np.float64)
    shape = OBS_SHAPES[key]
    if arr.shape == shape and batch_size == 1:
        arr = arr[None]
    if arr.shape != (batch_size,) + shape:
        raise ValueError(
            f"observation {key!r} has shape {arr.shape}, expected "
            f"{(batch_size,) + shape} (batch_size={batch_size})"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"observation {key!r} contains NaN or inf")
    return arr


def observation_to_inputs(obs: Mapping[str, Any], cfg: AgentConfig, batch_size: int) -> Inputs:
    """Env dict observation -> normalised :class:`Inputs`.

    Raises ``ValueError`` naming the key and the expected shape on a missing key, a wrong
    shape or a non-finite value.
    """
    scale = cfg.arm_length
    angles, spins = _get(obs, "joint_angles", batch_size), _get(obs, "joint_velocities", batch_size)
    q, dq = angles / np.pi, spins / np.pi
    links = _get(obs, "link_positions", batch_size) / scale
    tool = _get(obs, "tool", batch_size) / scale
    tool_v = _get(obs, "tool_velocity", batch_size) / scale
    ball = _get(obs, "ball", batch_size) / scale
    ball_v = _get(obs, "ball_velocity", batch_size) / scale
    touch = _get(obs, "touch", batch_size)[:, 0]
    y_vis = np.zeros((batch_size, N_LEVEL, N_ENTITY, 2))
    y_vis[:, :N_JOINT, ARM] = links
    y_vis[:, HAND_LEVEL, TOOL] = tool[:, 0]
    y_vis[:, VIRTUAL_LEVEL, TOOL] = tool[:, 1]
    y_vis[:, VIRTUAL_LEVEL, BALL] = ball
    y_vis1 = np.zeros_like(y_vis)
    vis1_mask = np.zeros((batch_size, N_LEVEL, N_ENTITY))
    free = touch < 0.5
    y_vis1[:, VIRTUAL_LEVEL, BALL] = ball_v
    vis1_mask[:, VIRTUAL_LEVEL, BALL] = 1.0
    # the free tool translates without spinning: origin and tip share its velocity
    y_vis1[:, HAND_LEVEL, TOOL] = tool_v
    y_vis1[:, VIRTUAL_LEVEL, TOOL] = tool_v
    vis1_mask[:, HAND_LEVEL, TOOL] = free
    vis1_mask[:, VIRTUAL_LEVEL, TOOL] = free
    if cfg.observe_arm_velocity and cfg.pi_vis_obj > 0:
        y_vis1[:, :N_JOINT, ARM] = link_end_velocities(angles, spins, cfg.link_lengths) / scale
        vis1_mask[:, :N_JOINT, ARM] = cfg.pi_vis_arm / cfg.pi_vis_obj
    return Inputs(q, dq, y_vis, y_vis1, vis1_mask, (touch > 0.5).astype(float))


def link_end_velocities(
    joint_angles: np.ndarray, joint_velocities: np.ndarray, link_lengths: tuple[float, ...]
) -> np.ndarray:
    """Velocities ``(B, 4, 2)`` of the link ends (px/step) from relative joint angles ``(B, 4)``
    (rad) and relative joint velocities ``(B, 4)`` (rad/step): link ``k`` at absolute angle
    ``phi_k`` turning at ``w_k`` moves every end beyond it by ``l_k w_k (-sin phi_k, cos phi_k)``."""
    phi = np.cumsum(joint_angles, axis=-1)
    w = np.cumsum(joint_velocities, axis=-1)
    lw = np.asarray(link_lengths) * w
    return np.cumsum(np.stack((-lw * np.sin(phi), lw * np.cos(phi)), axis=-1), axis=-2)

"""The ``oracle`` baseline: a scripted controller with the true state.

Damped least-squares (DLS) inverse kinematics on the dict observation, batched with NumPy:

1. Until the tool is held, the hand tracks the tool origin. A secondary task, projected into
   the null space of the hand's Jacobian, turns the last link toward the tool's direction, so
   that the grasped tool extends the last link (the longest reach afterwards). While that
   alignment is poor the hand aims at a stand-off point behind the origin on the tool's axis,
   and comes in once aligned (or after ``patience`` steps of waiting there); once it has
   started to come in it keeps going.
2. Once the tool is held (``touch``), the tool tip tracks the ball.

Both phases track moving targets: each step asks for the displacement
``gain * (target - effector) + target_velocity``, i.e. it feeds the target's velocity
forward, and scales the whole joint-velocity vector down when a joint would exceed
``max_joint_speed`` (so the direction of motion is kept).

For a planar chain the Jacobian column of joint ``i`` for an effector at ``p`` is the
perpendicular of ``p - joint_i``; the joints are the base and the first three link ends.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from toolreach_env.benchmark.agents import describe
from toolreach_env.benchmark.policy import scale_to_action
from toolreach_env.conditions import DEFAULT_GEOMETRY
from toolreach_env.config import check_int, check_non_negative, check_positive
from toolreach_env.planar import wrap_angle

__all__ = ["OracleConfig", "OraclePolicy", "dls_step", "make_policy", "planar_jacobian"]


@dataclass(frozen=True)
class OracleConfig:
    """Gains of the oracle.

    Attributes:
        gain: fraction of the position error asked for per step (1 = dead-beat).
        damping: DLS damping (px per rad); larger is steadier near singularities.
        align_gain: null-space gain turning the last link toward the tool's direction.
        standoff: distance (px) behind the tool origin the hand waits at while unaligned.
        align_tolerance: orientation error (rad) below which the hand goes in.
        patience: steps waiting at the stand-off point before going in anyway.

    Raises:
        ValueError: a gain that is not a finite number (gain and align_tolerance > 0, the
            others >= 0; patience an integer >= 0), naming it.
    """

    gain: float = 0.7
    damping: float = 25.0
    align_gain: float = 0.3
    standoff: float = 45.0
    align_tolerance: float = 0.25
    patience: int = 40

    def __post_init__(self) -> None:
        for name in ("gain", "align_tolerance"):
            check_positive(name, getattr(self, name))
        for name in ("damping", "align_gain", "standoff"):
            check_non_negative(name, getattr(self, name))
        check_int("patience", self.patience, 0, 10**9)


def planar_jacobian(joints: np.ndarray, effector: np.ndarray) -> np.ndarray:
    """``(B, 2, n)`` Jacobian of ``effector`` ``(B, 2)`` w.r.t. relative joint angles.

    ``joints`` ``(B, n, 2)`` are the joint positions (base first). Column ``i`` is the
    effector's offset from joint ``i`` turned by +90 degrees.
    """
    offset = effector[:, None, :] - joints
    return np.stack([-offset[..., 1], offset[..., 0]], axis=1)


def dls_step(
    jacobian: np.ndarray, error: np.ndarray, damping: float, secondary: np.ndarray | None = None
) -> np.ndarray:
    """Damped least-squares joint step for a 2-D task, plus a null-space secondary motion.

    Returns ``dtheta = J^+ error + (I - J^+ J) secondary`` ``(B, n)`` with the damped
    pseudo-inverse ``J^+ = J^T (J J^T + damping^2 I)^-1`` (the 2 x 2 inverse in closed form).
    ``jacobian`` is ``(B, 2, n)``, ``error`` ``(B, 2)``, ``secondary`` ``(B, n)``.
    """
    j0, j1 = jacobian[:, 0], jacobian[:, 1]
    a = np.einsum("bi,bi->b", j0, j0) + damping**2
    b = np.einsum("bi,bi->b", j0, j1)
    c = np.einsum("bi,bi->b", j1, j1) + damping**2
    det = a * c - b * b

    def pinv(vector: np.ndarray) -> np.ndarray:
        y0 = (c * vector[:, 0] - b * vector[:, 1]) / det
        y1 = (a * vector[:, 1] - b * vector[:, 0]) / det
        combined: np.ndarray = j0 * y0[:, None] + j1 * y1[:, None]
        return combined

    dtheta = pinv(error)
    if secondary is not None:
        task = np.stack([np.einsum("bi,bi->b", j0, secondary), np.einsum("bi,bi->b", j1, secondary)], 1)
        dtheta = dtheta + secondary - pinv(task)
    return dtheta


class OraclePolicy:
    """True-state DLS controller for a batch of ToolReach envs (``obs_mode="dict"``).

    Args:
        batch_size: number of envs acted for at once.
        max_joint_speed: the env's ``max_joint_speed`` (rad per step), to scale actions.
        config: the controller's gains.
    """

    obs_mode = "dict"

    def __init__(
        self,
        batch_size: int,
        max_joint_speed: float = DEFAULT_GEOMETRY.max_joint_speed,
        config: OracleConfig | None = None,
    ) -> None:
        self.batch_size = batch_size
        self.max_joint_speed = float(max_joint_speed)
        self.config = config or OracleConfig()
        self._waited = np.zeros(batch_size, dtype=np.int64)
        self._committed = np.zeros(batch_size, dtype=bool)

    def reset(self, obs: Mapping[str, np.ndarray]) -> None:
        """Start a new batch of trials."""
        self._waited = np.zeros(len(obs["touch"]), dtype=np.int64)
        self._committed = np.zeros(len(obs["touch"]), dtype=bool)

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """``(B, 4)`` actions from the batched dict observation."""
        cfg = self.config
        links = np.asarray(obs["link_positions"], dtype=np.float64)
        tool = np.asarray(obs["tool"], dtype=np.float64)
        held = np.asarray(obs["touch"])[:, 0] > 0.5
        batch = links.shape[0]
        joints = np.concatenate([np.zeros((batch, 1, 2)), links[:, :-1]], axis=1)
        hand, origin, tip = links[:, -1], tool[:, 0], tool[:, 1]

        # Phase 1: hand to the tool origin, last link aligned with the tool.
        axis = tip - origin
        tool_angle = np.arctan2(axis[:, 1], axis[:, 0])
        last = hand - links[:, -2]
        align_error = wrap_angle(tool_angle - np.arctan2(last[:, 1], last[:, 0]))
        aligned = np.abs(align_error) < cfg.align_tolerance
        unit = axis / np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-9)
        standoff_point = origin - cfg.standoff * unit
        near_standoff = np.linalg.norm(hand - standoff_point, axis=1) < 0.5 * cfg.standoff
        self._waited = np.where(near_standoff & ~held, self._waited + 1, 0)
        self._committed |= aligned | (self._waited > cfg.patience)
        go_in = self._committed
        hand_target = np.where(go_in[:, None], origin, standoff_point)
        tool_velocity = np.asarray(obs["tool_velocity"], dtype=np.float64)
        error = cfg.gain * (hand_target - hand) + tool_velocity
        secondary = np.repeat(cfg.align_gain * align_error[:, None], 4, axis=1)
        dtheta_hand = dls_step(planar_jacobian(joints, hand), error, cfg.damping, secondary)

        # Phase 2: tool tip to the ball.
        ball = np.asarray(obs["ball"], dtype=np.float64)
        ball_velocity = np.asarray(obs["ball_velocity"], dtype=np.float64)
        error = cfg.gain * (ball - tip) + ball_velocity
        dtheta_tip = dls_step(planar_jacobian(joints, tip), error, cfg.damping)

        dtheta = np.where(held[:, None], dtheta_tip, dtheta_hand)
        return scale_to_action(dtheta, self.max_joint_speed)


@describe(options=OracleConfig)
def make_policy(batch_size: int, env_kwargs: Mapping[str, Any], **options: Any) -> OraclePolicy:
    """Registry factory of the ``oracle`` agent; ``options`` override :class:`OracleConfig`."""
    config = OracleConfig(**options)
    return OraclePolicy(
        batch_size, float(env_kwargs.get("max_joint_speed", DEFAULT_GEOMETRY.max_joint_speed)), config
    )

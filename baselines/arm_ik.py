"""Closed-form inverse kinematics of the 4-link arm, over a sample of its two redundant angles.

A planar 4-link arm reaching a point has two degrees of freedom to spare. Fixing them as
the absolute directions of the last two segments (the *end segment*, from the wrist to the
effector, and link 3) leaves a 2-link problem for links 1 and 2, solved in closed form with
both elbow branches. Sampling the two directions gives a set of exact solutions, among which
a planner picks (e.g. the one nearest in time to the arm's present configuration).

The end segment is the last link itself (effector: the hand) or, once a tool is held, the
rigid segment from the wrist to the tool's tip (``end_length`` and ``end_offset``, its
direction relative to the last link). Angles are rad; relative joint angles as the env's
``joint_angles`` (joint 1 against the x axis); lengths px.
"""

from __future__ import annotations

import numpy as np

from toolreach_env.planar import wrap_angle

__all__ = ["chebyshev_steps", "forward_ends", "joint_changes", "solve_configurations", "stretched_toward"]


def forward_ends(relative: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """``(..., 4, 2)`` link ends of relative joint angles ``(..., 4)`` (base at the origin)."""
    absolute = np.cumsum(relative, axis=-1)
    steps = np.stack([np.cos(absolute), np.sin(absolute)], axis=-1) * lengths[:, None]
    ends: np.ndarray = np.cumsum(steps, axis=-2)
    return ends


def solve_configurations(
    target: np.ndarray,
    end_directions: np.ndarray,
    third_directions: np.ndarray,
    lengths: np.ndarray,
    end_length: np.ndarray,
    end_offset: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Relative joint angles ``(B, 2K, 4)`` putting the effector on ``target``, and their validity ``(B, 2K)``.

    Args:
        target: ``(B, 2)`` or ``(B, K, 2)`` effector positions, px.
        end_directions: ``(B, K)`` absolute directions of the end segment, rad.
        third_directions: ``(B, K)`` absolute directions of link 3, rad.
        lengths: ``(4,)`` link lengths, px (the fourth is replaced by the end segment).
        end_length: ``(B,)`` length of the end segment, px.
        end_offset: ``(B,)`` direction of the end segment relative to link 4, rad.

    The first K solutions bend the elbow one way, the last K the other; an invalid one (the
    elbow point out of links 1 and 2's reach) holds finite angles that must not be used.
    Angles are not wrapped (compare them through :func:`~toolreach_env.planar.wrap_angle`).
    """
    if target.ndim == 2:
        target = target[:, None, :]
    l1, l2, l3 = (float(x) for x in lengths[:3])
    wrist = target - end_length[:, None, None] * _unit(end_directions)
    elbow = wrist - l3 * _unit(third_directions)
    d2 = np.einsum("bki,bki->bk", elbow, elbow)
    cos2 = (d2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    valid = np.abs(cos2) <= 1.0
    bend = np.arccos(np.clip(cos2, -1.0, 1.0))
    base = np.arctan2(elbow[..., 1], elbow[..., 0])
    solutions = []
    for q2 in (bend, -bend):
        a1 = base - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
        a2 = a1 + q2
        a4 = end_directions - end_offset[:, None]
        relative = np.stack([a1, q2, third_directions - a2, a4 - third_directions], axis=-1)
        solutions.append(relative)
    return np.concatenate(solutions, axis=1), np.concatenate([valid, valid], axis=1)


def stretched_toward(target: np.ndarray, end_offset: np.ndarray) -> np.ndarray:
    """``(B, 4)`` relative angles of the arm stretched toward ``target`` ``(B, 2)`` (end segment in line).

    The configuration whose effector comes nearest to a target beyond the arm's reach.
    """
    direction = np.arctan2(target[:, 1], target[:, 0])
    zeros = np.zeros_like(direction)
    stretched: np.ndarray = wrap_angle(np.stack([direction, zeros, zeros, -end_offset], axis=-1))
    return stretched


def chebyshev_steps(current: np.ndarray, candidates: np.ndarray, max_joint_speed: float) -> np.ndarray:
    """``(B, K)`` steps the arm needs from ``current`` ``(B, 4)`` to each of ``candidates`` ``(B, K, 4)``.

    Every joint moves at most ``max_joint_speed`` rad per step, all at once, so the time is
    the largest joint change (wrapped: joints turn freely) over the speed.
    """
    steps: np.ndarray = joint_changes(current, candidates).max(axis=-1) / max_joint_speed
    return steps


def joint_changes(current: np.ndarray, candidates: np.ndarray) -> np.ndarray:
    """``(B, K, 4)`` absolute joint turns (rad, the shorter way round) from ``current`` to ``candidates``."""
    difference = candidates - current[:, None, :]
    change: np.ndarray = np.abs(difference - _TURN * np.rint(difference / _TURN))
    return change


_TURN = 2.0 * np.pi


def _unit(angles: np.ndarray) -> np.ndarray:
    return np.stack([np.cos(angles), np.sin(angles)], axis=-1)

"""Planar geometry shared by the world and by agents: the arm's forward kinematics, angle wrapping."""

from __future__ import annotations

import math
from typing import overload

import numpy as np

__all__ = ["forward_kinematics", "wrap_angle"]


def forward_kinematics(joint_angles: np.ndarray, link_lengths: np.ndarray) -> np.ndarray:
    """``(n, 2)`` end of each link for relative joint angles (rad) and link lengths (px)."""
    absolute = np.cumsum(joint_angles)
    steps = np.stack([np.cos(absolute), np.sin(absolute)], axis=-1) * np.asarray(link_lengths)[:, None]
    return np.cumsum(steps, axis=0)


@overload
def wrap_angle(angle: float, half_turn: float = math.pi) -> float: ...
@overload
def wrap_angle(angle: np.ndarray, half_turn: float = math.pi) -> np.ndarray: ...
def wrap_angle(angle: float | np.ndarray, half_turn: float = math.pi) -> float | np.ndarray:
    """Wrap angles to ``[-half_turn, half_turn)``; ``half_turn`` is 180 degrees in their unit.

    The one implementation of the wrap: Python floats and NumPy arrays alike (the same
    expression, so a float and an array element give the same bits).
    """
    return (angle + half_turn) % (2.0 * half_turn) - half_turn

"""The task's conditions and the world's default geometry: the one place each is written.

Everything else (the env's constructor, the physics scene, the benchmark's trial layouts,
the agents' body models) reads its defaults from here, so changing the arm or the arena
is one edit.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

__all__ = [
    "BENCHMARK_CONDITIONS",
    "BENCHMARK_SPEED_RANGE",
    "CONDITIONS",
    "DEFAULT_GEOMETRY",
    "MAX_EPISODE_STEPS",
    "MAX_SPEED",
    "MOVING",
    "SUCCESS_DISTANCE",
    "Geometry",
    "moving",
]

CONDITIONS: tuple[str, ...] = ("static", "moving_tool", "moving_ball", "moving_both")
"""Every condition; a condition's index is part of each benchmark trial's seed."""
BENCHMARK_CONDITIONS: tuple[str, ...] = ("moving_tool", "moving_ball", "moving_both")
"""The paper's three conditions (``static`` is a sanity condition)."""
MOVING = MappingProxyType(
    {
        "static": (False, False),
        "moving_tool": (True, False),
        "moving_ball": (False, True),
        "moving_both": (True, True),
    }
)
"""condition -> (tool moves, ball moves)."""

MAX_SPEED = 20.0
"""px/step: the largest object speed the env accepts."""
BENCHMARK_SPEED_RANGE = (0.0, 8.0)
"""px/step: the paper's speeds; an env drawing its own speed draws it uniformly from here."""
SUCCESS_DISTANCE = 100.0
"""px: the tip-ball distance that counts as the task done."""
MAX_EPISODE_STEPS = 3000
"""Env steps of an episode of the registered ids (and of the batched env by default)."""


def moving(condition: str) -> tuple[bool, bool]:
    """``(tool moves, ball moves)`` in ``condition``.

    Raises:
        ValueError: ``condition`` is not one of :data:`CONDITIONS`.
    """
    try:
        return MOVING[condition]
    except KeyError:
        raise ValueError(
            f"condition={condition!r} is invalid: expected one of {', '.join(CONDITIONS)}"
        ) from None


@dataclass(frozen=True)
class Geometry:
    """The body and the arena (lengths in px, angles in degrees, speeds per env step).

    Attributes:
        link_lengths: the four arm links, base first (the paper's arm: 500 px in all).
        tool_length: the tool stick, origin to tip.
        ball_radius: the ball.
        arena_size: side of the square arena; the arm's base sits at its centre.
        start_angles: relative joint angles at reset, degrees, or ``"random"`` (uniform per reset).
        grasp_radius: hand-to-origin distance at which the tool sticks to the hand.
        max_joint_speed: rad per env step at action 1.
    """

    link_lengths: tuple[float, ...] = (100.0, 140.0, 180.0, 80.0)
    tool_length: float = 150.0
    ball_radius: float = 24.0
    arena_size: float = 1300.0
    start_angles: tuple[float, ...] | str = (-40.0, 0.0, 0.0, 0.0)
    grasp_radius: float = 15.0
    max_joint_speed: float = 0.05


DEFAULT_GEOMETRY = Geometry()
"""The geometry of the paper's task."""

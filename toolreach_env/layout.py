"""Start layouts: where the tool and the ball begin an episode (the env's Starting State).

:func:`sample_start` is the one implementation of the placement rules; the env draws its
own episodes with it and the benchmark draws its trials with it, so both agree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from toolreach_env.conditions import BENCHMARK_SPEED_RANGE, moving
from toolreach_env.planar import forward_kinematics

__all__ = ["MAX_DRAWS", "MIN_TOOL_START_RADIUS", "StartState", "sample_start"]

MIN_TOOL_START_RADIUS = 100.0
"""px: a static tool's origin starts at least this far from the base (so an arm must exceed it / 0.9)."""
MAX_DRAWS = 10_000
"""Draws per object before :func:`sample_start` gives up. Every geometry the env accepts
keeps at least about 30 % of the draws, so this is reached only for geometries it refuses."""


@dataclass(frozen=True)
class StartState:
    """Everything that fixes an episode's start (what ``reset(options=...)`` can set)."""

    start_angles: np.ndarray  # (n,) rad, relative
    tool_pos: np.ndarray  # (2,) px, tool origin
    tool_angle: float  # rad
    tool_direction: float  # rad
    tool_speed: float  # px/step
    ball_pos: np.ndarray  # (2,) px
    ball_direction: float  # rad
    ball_speed: float  # px/step


def _no_room(
    obj: str, condition: str, links: np.ndarray, tool_length: float, arena_size: float
) -> ValueError:
    return ValueError(
        f"no start position for the {obj} in {MAX_DRAWS} draws ({condition}, link_lengths="
        f"{[float(x) for x in links]}, tool_length={tool_length:g}, arena_size={arena_size:g}): the geometry"
        " leaves no room for it; use an arena of at least twice the reach of arm and tool"
    )


def sample_start(
    rng: np.random.Generator,
    *,
    condition: str,
    start_angles: np.ndarray,
    link_lengths: np.ndarray,
    tool_length: float,
    ball_radius: float,
    arena_size: float,
    tool_speed: float | None = None,
    ball_speed: float | None = None,
) -> StartState:
    """Draw a start state by the task's placement rules.

    A moving object starts uniformly in the arena (its whole extent inside, a margin of its
    radius from the walls); a static one (speed 0, whatever the condition) where the task is
    possible: the tool origin within 0.9 x arm length of the base and over 100 px from it, the
    ball within 0.9 x (arm + tool).
    Neither starts within 60 px of the hand. Tool angle and directions are uniform; a speed of
    None is drawn uniformly in [0, 8] px/step for a moving object (0 for a static one).

    Raises:
        ValueError: no admissible position in :data:`MAX_DRAWS` draws (a geometry the env
            refuses, e.g. an arena smaller than twice the reach).
    """
    tool_moving, ball_moving = moving(condition)
    arm = float(np.sum(link_lengths))
    hand = forward_kinematics(start_angles, link_lengths)[-1]
    half = arena_size / 2.0

    def speed(moving: bool, given: float | None) -> float:
        if not moving:
            return 0.0
        return float(rng.uniform(*BENCHMARK_SPEED_RANGE)) if given is None else float(given)

    t_speed, b_speed = speed(tool_moving, tool_speed), speed(ball_moving, ball_speed)
    margin = 4.0  # px: the tool's collision radius plus a little
    for _ in range(MAX_DRAWS):
        angle = float(rng.uniform(-math.pi, math.pi))
        if t_speed > 0.0:
            origin = rng.uniform(-half + margin, half - margin, size=2)
        else:
            r = math.sqrt(rng.uniform(MIN_TOOL_START_RADIUS**2, (0.9 * arm) ** 2))
            a = rng.uniform(-math.pi, math.pi)
            origin = np.array([r * math.cos(a), r * math.sin(a)])
        tip = origin + tool_length * np.array([math.cos(angle), math.sin(angle)])
        inside = np.all(np.abs(origin) <= half - margin) and np.all(np.abs(tip) <= half - margin)
        if inside and np.hypot(*(origin - hand)) > 60.0:
            break
    else:
        raise _no_room("tool", condition, link_lengths, tool_length, arena_size)
    for _ in range(MAX_DRAWS):
        if b_speed > 0.0:
            ball = rng.uniform(-half + ball_radius, half - ball_radius, size=2)
        else:
            r = math.sqrt(rng.uniform(0.0, (0.9 * (arm + tool_length)) ** 2))
            a = rng.uniform(-math.pi, math.pi)
            ball = np.array([r * math.cos(a), r * math.sin(a)])
        if np.all(np.abs(ball) <= half - ball_radius) and np.hypot(*(ball - hand)) > 60.0:
            break
    else:
        raise _no_room("ball", condition, link_lengths, tool_length, arena_size)
    return StartState(
        start_angles=np.asarray(start_angles, dtype=float),
        tool_pos=origin,
        tool_angle=angle,
        tool_direction=float(rng.uniform(-math.pi, math.pi)),
        tool_speed=t_speed,
        ball_pos=ball,
        ball_direction=float(rng.uniform(-math.pi, math.pi)),
        ball_speed=b_speed,
    )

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

__all__ = [
    "MAX_DRAWS",
    "MIN_HAND_CLEARANCE",
    "MIN_TOOL_START_RADIUS",
    "START_LAYOUTS",
    "StartState",
    "sample_start",
]

MIN_TOOL_START_RADIUS = 100.0
"""px: a static tool's origin starts at least this far from the base (so an arm must exceed it / 0.9)."""
MIN_HAND_CLEARANCE = 60.0
"""px: the tool's origin and the ball's centre start more than this far from the hand."""
MAX_DRAWS = 10_000
"""Draws per object before :func:`sample_start` gives up. Every geometry the env accepts
keeps at least about 30 % of the draws, so this is reached only for geometries it refuses."""
START_LAYOUTS: tuple[str, ...] = ("reachable", "arena")
"""Where objects start (:func:`sample_start`'s ``layout``; the env's ``start_layout``).
``"reachable"`` (the default): an object that does not move starts where the task is
possible. ``"arena"``: every object starts uniformly in the arena whatever its speed, as the
paper describes its trials ("we randomly sampled tool and ball positions" in an arena twice
the reach, so that objects "were out of reach for a significant period"); a static object
may then start, and stay, out of reach."""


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
    layout: str = "reachable",
    speed_scale: float = 1.0,
) -> StartState:
    """Draw a start state by the task's placement rules.

    A moving object starts uniformly in the arena (its whole extent inside, a margin of its
    radius from the walls); a static one (speed 0, whatever the condition) where the task is
    possible: the tool origin within 0.9 x arm length of the base and over 100 px from it, the
    ball within 0.9 x (arm + tool). With ``layout="arena"`` (:data:`START_LAYOUTS`) a static
    object starts as a moving one does, anywhere in the arena, so it may be out of reach.
    Neither starts within 60 px of the hand. Tool angle and directions are uniform; a speed of
    None is drawn uniformly in [0, 8] for a moving object (0 for a static one). The given or
    drawn speed times ``speed_scale`` is the object's speed in px/step (1: the speeds are
    px/step; see the env's ``speed_scale``); the layout's draws do not depend on it.
    The draws from ``rng`` come in this order: the speeds, the tool, the ball, the directions.

    Raises:
        ValueError: no admissible position in :data:`MAX_DRAWS` draws (a geometry the env
            refuses, e.g. an arena smaller than twice the reach).
    """
    tool_moving, ball_moving = moving(condition)
    hand = forward_kinematics(start_angles, link_lengths)[-1]
    t_speed = _speed(rng, tool_moving, tool_speed) * speed_scale
    b_speed = _speed(rng, ball_moving, ball_speed) * speed_scale
    anywhere = _anywhere(layout)
    place = _Placement(rng, hand, float(np.sum(link_lengths)), tool_length, arena_size / 2.0)
    tool = place.tool(anywhere=anywhere or t_speed > 0.0)
    if tool is None:
        raise _no_room("tool", condition, link_lengths, tool_length, arena_size)
    ball = place.ball(ball_radius, anywhere=anywhere or b_speed > 0.0)
    if ball is None:
        raise _no_room("ball", condition, link_lengths, tool_length, arena_size)
    origin, angle = tool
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


def _anywhere(layout: str) -> bool:
    """Whether ``layout`` starts every object anywhere in the arena (ValueError for an unknown one)."""
    if layout not in START_LAYOUTS:
        raise ValueError(f"layout={layout!r} is invalid: expected one of {', '.join(START_LAYOUTS)}")
    return layout == "arena"


def _speed(rng: np.random.Generator, moves: bool, given: float | None) -> float:
    """An object's speed before ``speed_scale``: 0 if it does not move, else ``given`` or a uniform draw."""
    if not moves:
        return 0.0
    return float(rng.uniform(*BENCHMARK_SPEED_RANGE)) if given is None else float(given)


@dataclass(frozen=True)
class _Placement:
    """Rejection sampling of the tool's and the ball's start positions (px, the base at the origin)."""

    rng: np.random.Generator
    hand: np.ndarray
    arm: float
    tool_length: float
    half: float

    def _in_disc(self, low: float, high: float) -> np.ndarray:
        """Uniform in the annulus of radii ``low``..``high`` around the base."""
        r = math.sqrt(self.rng.uniform(low**2, high**2))
        a = self.rng.uniform(-math.pi, math.pi)
        return np.array([r * math.cos(a), r * math.sin(a)])

    def tool(self, anywhere: bool) -> tuple[np.ndarray, float] | None:
        """(origin, angle) of the tool, None if no draw is admissible: ``anywhere`` in the arena, or within reach."""
        margin = 4.0  # px: the tool's collision radius plus a little
        half = self.half
        for _ in range(MAX_DRAWS):
            angle = float(self.rng.uniform(-math.pi, math.pi))
            if anywhere:
                origin = self.rng.uniform(-half + margin, half - margin, size=2)
            else:
                origin = self._in_disc(MIN_TOOL_START_RADIUS, 0.9 * self.arm)
            tip = origin + self.tool_length * np.array([math.cos(angle), math.sin(angle)])
            inside = np.all(np.abs(origin) <= half - margin) and np.all(np.abs(tip) <= half - margin)
            if inside and np.hypot(*(origin - self.hand)) > MIN_HAND_CLEARANCE:
                return origin, angle
        return None

    def ball(self, radius: float, anywhere: bool) -> np.ndarray | None:
        """The ball's centre, None if no draw is admissible: ``anywhere`` in the arena, or within reach of the tip."""
        half = self.half
        for _ in range(MAX_DRAWS):
            if anywhere:
                ball = self.rng.uniform(-half + radius, half - radius, size=2)
            else:
                ball = self._in_disc(0.0, 0.9 * (self.arm + self.tool_length))
            if np.all(np.abs(ball) <= half - radius) and np.hypot(*(ball - self.hand)) > MIN_HAND_CLEARANCE:
                return ball
        return None

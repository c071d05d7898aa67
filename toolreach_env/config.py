"""The env's configuration: one validated, frozen record read by the env, the scene and the batch.

:class:`EnvConfig` holds the keyword arguments of :class:`~toolreach_env.env.ToolReachEnv`
(in their units: px, degrees, px/step, rad/step) beside the scene's solver settings. Its
geometry fields are :class:`~toolreach_env.conditions.Geometry`'s (inherited, so they are
written once). The constructor checks every field, each check one short function below,
and stores the normalised values (floats, tuples); a bad value raises one ``ValueError``
naming the argument and the accepted values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from toolreach_env.conditions import CONDITIONS, MAX_SPEED, Geometry, moving
from toolreach_env.layout import MIN_HAND_CLEARANCE, MIN_TOOL_START_RADIUS, START_LAYOUTS

__all__ = [
    "DEFAULT_FRAME_SKIP",
    "OBS_MODES",
    "STEP_DT",
    "REWARD_MODES",
    "VELOCITY_NOISE_MODES",
    "EnvConfig",
    "check_bool",
    "check_choice",
    "check_speed",
    "check_vector",
]

DEFAULT_FRAME_SKIP = 5
"""pymunk substeps per env step: the fewest that keep the joints together (see :mod:`toolreach_env.physics`)."""
STEP_DT = 1.0 / 60.0
"""Seconds of simulated time per env step."""
REWARD_MODES = ("dense", "sparse")
OBS_MODES = ("dict", "vector")
VELOCITY_NOISE_MODES = ("exact", "finite_difference")
"""``velocity_noise``: observed velocities exact, or noised as one-step differences of noised readings."""
MAX_ARENA_SIZE = 100_000.0
"""px: the largest arena the env accepts."""


def _is_bool(value: Any) -> bool:
    return isinstance(value, bool | np.bool_)


def _as_float(value: Any) -> float:
    """``value`` as a float, NaN for anything that is not a number (bools and strings included)."""
    try:
        return float("nan") if _is_bool(value) or isinstance(value, str | bytes) else float(value)
    except (TypeError, ValueError):
        return float("nan")


def check_speed(name: str, value: Any, allow_none: bool = True) -> float | None:
    """A speed in [0, MAX_SPEED] px/step (or None, when allowed)."""
    if value is None and allow_none:
        return None
    v = _as_float(value)
    if not (0.0 <= v <= MAX_SPEED):
        accepted = f"a float in [0, {MAX_SPEED:g}] px/step" + (" or None" if allow_none else "")
        raise ValueError(f"{name}={value!r} is invalid: expected {accepted}")
    return v


def check_positive(name: str, value: Any) -> float:
    """A finite float > 0."""
    v = _as_float(value)
    if not (v > 0.0 and math.isfinite(v)):
        raise ValueError(f"{name}={value!r} is invalid: expected a finite float > 0")
    return v


def check_non_negative(name: str, value: Any) -> float:
    """A finite float >= 0."""
    v = _as_float(value)
    if not (math.isfinite(v) and v >= 0.0):
        raise ValueError(f"{name}={value!r} is invalid: expected a finite float >= 0")
    return v


def check_vector(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    """Finite numbers of ``shape`` as a float64 array."""
    try:
        raw = np.asarray(value)
        if raw.dtype.kind not in "iuf":  # strings, bools, ragged lists
            raise TypeError(raw.dtype)
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}={value!r} is invalid: expected finite numbers of shape {shape}") from None
    if arr.shape != shape or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}={value!r} is invalid: expected finite values of shape {shape}")
    return arr


def check_choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    """One of ``choices``."""
    if value not in choices:
        raise ValueError(f"{name}={value!r} is invalid: expected one of {', '.join(choices)}")
    return str(value)


def check_int(name: str, value: Any, low: int, high: int) -> int:
    """An int in [low, high] (bools refused)."""
    if _is_bool(value) or not isinstance(value, int | np.integer) or not low <= value <= high:
        raise ValueError(f"{name}={value!r} is invalid: expected an int in [{low}, {high}]")
    return int(value)


def check_bool(name: str, value: Any) -> bool:
    """True or False (numpy's bools included; 0, 1 and strings refused)."""
    if not _is_bool(value):
        raise ValueError(f"{name}={value!r} is invalid: expected True or False")
    return bool(value)


def _object_speed(obj: str, value: Any, condition: str, obj_moves: bool) -> float | None:
    speed = check_speed(f"{obj}_speed", value)
    if not obj_moves and speed not in (None, 0.0):
        raise ValueError(
            f"{obj}_speed={value!r} is invalid: condition={condition!r} keeps the {obj} static (expected None or 0)"
        )
    return speed


def _link_lengths(value: Any) -> tuple[float, ...]:
    try:
        links = check_vector("link_lengths", value, (4,))
    except ValueError:
        links = np.full(4, np.nan)
    if not np.all(links > 0):
        raise ValueError(f"link_lengths={value!r} is invalid: expected 4 finite floats > 0 (px)")
    if 0.9 * links.sum() <= MIN_TOOL_START_RADIUS:
        raise ValueError(
            f"link_lengths={value!r} is invalid: the arm ({links.sum():g} px) must be longer than"
            f" {MIN_TOOL_START_RADIUS / 0.9:.1f} px: a static tool starts {MIN_TOOL_START_RADIUS:g} px to"
            " 0.9 x arm length from the base"
        )
    return tuple(float(x) for x in links)


def _start_angles(value: Any) -> tuple[float, ...] | str:
    if isinstance(value, str):
        if value != "random":
            raise ValueError(f"start_angles={value!r} is invalid: expected 4 floats (degrees) or 'random'")
        return value
    return tuple(float(a) for a in check_vector("start_angles", value, (4,)))


def _grasp_radius(value: Any) -> float:
    radius = check_positive("grasp_radius", value)
    # Every start puts the tool's origin more than MIN_HAND_CLEARANCE from the hand: a larger
    # radius would grasp the tool before the arm has moved, and the task would be no reach.
    if radius > MIN_HAND_CLEARANCE:
        raise ValueError(
            f"grasp_radius={value!r} is invalid: expected a float in (0, {MIN_HAND_CLEARANCE:g}] px (the tool"
            f" starts more than {MIN_HAND_CLEARANCE:g} px from the hand; a larger radius could grasp it before the arm moves)"
        )
    return radius


def _max_joint_speed(value: Any) -> float:
    speed = check_positive("max_joint_speed", value)
    if speed > 0.5:
        raise ValueError(f"max_joint_speed={value!r} is invalid: expected a float in (0, 0.5] rad/step")
    return speed


def _arena_size(value: Any, links: tuple[float, ...], tool_length: float) -> float:
    size = check_positive("arena_size", value)
    reach = np.sum(links) + tool_length
    # The base is the arena's centre: the walls are half the side away, so the stretched
    # arm with the tool stays inside only if the half-width is at least the reach.
    if size < 2.0 * reach or size > MAX_ARENA_SIZE:
        raise ValueError(
            f"arena_size={value!r} is invalid: expected a float in [{2.0 * reach:g}, {MAX_ARENA_SIZE:g}] px"
            f" (at least twice the reach of arm and tool, {reach:g} px, as the arm's base is the arena's centre)"
        )
    return size


def _joint_limits(value: Any) -> tuple[tuple[float, float], ...] | None:
    if value is None:
        return None
    limits = check_vector("joint_limits", value, (4, 2))
    if np.any(limits[:, 0] >= limits[:, 1]):
        raise ValueError(f"joint_limits={value!r} is invalid: expected (lo, hi) pairs with lo < hi")
    return tuple((float(lo), float(hi)) for lo, hi in limits)


def _speed_scale(value: Any) -> float:
    scale = _as_float(value)
    if not 0.0 < scale <= 1.0:
        raise ValueError(
            f"speed_scale={value!r} is invalid: expected a float in (0, 1] (px/step per unit of speed)"
        )
    return scale


@dataclass(frozen=True, kw_only=True)
class EnvConfig(Geometry):
    """Every setting of a ToolReach env (lengths px, angles degrees, speeds per env step).

    Attributes (besides :class:`~toolreach_env.conditions.Geometry`'s):
        condition: ``static``, ``moving_tool``, ``moving_ball`` or ``moving_both``.
        tool_speed, ball_speed: px/step in [0, 20] (times ``speed_scale``), or None for a
            uniform draw in [0, 8] at each reset; 0 or None for an object the condition
            keeps static.
        frame_skip: pymunk substeps per env step, in [1, 100].
        vision_noise_std: px, on the observed positions.
        proprio_noise_std: rad, on the observed joint angles.
        reward_mode: ``dense`` or ``sparse``.
        obs_mode: ``dict`` or ``vector``.
        joint_limits: relative joint limits, (lo, hi) degrees per joint, or None.
        render_size: side of a rendered frame, px, in [64, 4096].
        step_dt: simulated seconds per env step.
        motor_max_force: the joint motors' force cap.
        solver_iterations: pymunk's solver iterations per substep.
        pivot_error_bias: joint error left after 1 s (pymunk's default: 0.9**60).
        velocity_noise: ``exact`` (velocities carry no noise) or ``finite_difference`` (each
            observed velocity gets Gaussian noise of sqrt(2) x the std of the reading it is
            the rate of: ``vision_noise_std`` for the tool and ball, ``proprio_noise_std``
            for the joints; see :func:`toolreach_env.observation.add_sensor_noise`).
        start_layout: ``reachable`` or ``arena`` (:data:`toolreach_env.layout.START_LAYOUTS`).
        speed_scale: px/step per unit of the speeds given or drawn, in (0, 1]; 1/6 reads them
            as px/s of a world that advances 1/6 s per step.
        start_radians: ``start_angles`` in rad, None when they are ``"random"`` (derived).
        held_tool_walls: whether the walls stop a held tool (the ``-v1`` world); False, the
            ``-v0`` world, lets it pass through them as the arm does.
        joint_limit_radians: ``joint_limits`` in rad (derived).

    Raises:
        ValueError: a field out of its range, naming it and the accepted values.
    """

    condition: str = "moving_both"
    tool_speed: float | None = None
    ball_speed: float | None = None
    frame_skip: int = DEFAULT_FRAME_SKIP
    vision_noise_std: float = 0.0
    proprio_noise_std: float = 0.0
    reward_mode: str = "dense"
    obs_mode: str = "dict"
    joint_limits: tuple[tuple[float, float], ...] | None = None
    render_size: int = 650
    held_tool_walls: bool = False
    step_dt: float = STEP_DT
    motor_max_force: float = 5.0e7
    solver_iterations: int = 30
    pivot_error_bias: float = 1e-6
    velocity_noise: str = "exact"
    start_layout: str = "reachable"
    speed_scale: float = 1.0
    start_radians: tuple[float, ...] | None = field(init=False, repr=False, compare=False)
    joint_limit_radians: tuple[tuple[float, float], ...] | None = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name, value in self._checked().items():
            object.__setattr__(self, name, value)
        start = self.start_angles
        limits = self.joint_limits
        object.__setattr__(
            self, "start_radians", None if isinstance(start, str) else tuple(np.deg2rad(start).tolist())
        )
        object.__setattr__(
            self,
            "joint_limit_radians",
            None if limits is None else tuple((float(lo), float(hi)) for lo, hi in np.deg2rad(limits)),
        )

    def _checked(self) -> dict[str, Any]:
        """Every field checked and normalised, in the order the env lists its arguments."""
        checked: dict[str, Any] = {"condition": check_choice("condition", self.condition, CONDITIONS)}
        tool_moves, ball_moves = moving(checked["condition"])
        checked["tool_speed"] = _object_speed("tool", self.tool_speed, self.condition, tool_moves)
        checked["ball_speed"] = _object_speed("ball", self.ball_speed, self.condition, ball_moves)
        checked["tool_length"] = check_positive("tool_length", self.tool_length)
        checked["link_lengths"] = _link_lengths(self.link_lengths)
        checked["start_angles"] = _start_angles(self.start_angles)
        checked["grasp_radius"] = _grasp_radius(self.grasp_radius)
        checked["max_joint_speed"] = _max_joint_speed(self.max_joint_speed)
        checked["arena_size"] = _arena_size(self.arena_size, checked["link_lengths"], checked["tool_length"])
        checked["frame_skip"] = check_int("frame_skip", self.frame_skip, 1, 100)
        for name in ("vision_noise_std", "proprio_noise_std"):
            checked[name] = check_non_negative(name, getattr(self, name))
        checked["reward_mode"] = check_choice("reward_mode", self.reward_mode, REWARD_MODES)
        checked["obs_mode"] = check_choice("obs_mode", self.obs_mode, OBS_MODES)
        checked["joint_limits"] = _joint_limits(self.joint_limits)
        checked["render_size"] = check_int("render_size", self.render_size, 64, 4096)
        checked["held_tool_walls"] = check_bool("held_tool_walls", self.held_tool_walls)
        for name in ("ball_radius", "step_dt", "motor_max_force", "pivot_error_bias"):
            checked[name] = check_positive(name, getattr(self, name))
        checked["solver_iterations"] = check_int("solver_iterations", self.solver_iterations, 1, 10_000)
        checked["velocity_noise"] = check_choice("velocity_noise", self.velocity_noise, VELOCITY_NOISE_MODES)
        checked["start_layout"] = check_choice("start_layout", self.start_layout, START_LAYOUTS)
        checked["speed_scale"] = _speed_scale(self.speed_scale)
        return checked

    @property
    def half_width(self) -> float:
        """Half the arena's side, px: the distance from the base to each wall."""
        return self.arena_size / 2.0

    @property
    def moving(self) -> tuple[bool, bool]:
        """``(tool moves, ball moves)`` in this condition."""
        return moving(self.condition)

    @property
    def noisy(self) -> bool:
        """Whether observations carry sensor noise."""
        return self.vision_noise_std > 0.0 or self.proprio_noise_std > 0.0

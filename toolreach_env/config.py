"""The env's configuration: one frozen record of every setting, read by the env, the scene and the batch.

:class:`EnvConfig` holds the keyword arguments of :class:`~toolreach_env.env.ToolReachEnv`
(in their units: px, degrees, px/step, rad/step) beside the solver settings of the scene.
Its geometry fields are those of :class:`~toolreach_env.conditions.Geometry` (inherited, so
they are written once); the radian forms the physics uses are derived from them here.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from toolreach_env.conditions import Geometry
from toolreach_env.physics import DEFAULT_FRAME_SKIP, STEP_DT

__all__ = ["EnvConfig"]


@dataclass(frozen=True, kw_only=True)
class EnvConfig(Geometry):
    """Every setting of a ToolReach env (lengths px, angles degrees, speeds per env step).

    Attributes (besides :class:`~toolreach_env.conditions.Geometry`'s):
        condition: ``static``, ``moving_tool``, ``moving_ball`` or ``moving_both``.
        tool_speed, ball_speed: px/step, or None for a uniform draw in [0, 8] at each reset.
        frame_skip: pymunk substeps per env step.
        vision_noise_std: px, on the observed positions.
        proprio_noise_std: rad, on the observed joint angles.
        reward_mode: ``dense`` or ``sparse``.
        obs_mode: ``dict`` or ``vector``.
        joint_limits: relative joint limits, (lo, hi) degrees per joint, or None.
        render_size: side of a rendered frame, px.
        step_dt: simulated seconds per env step.
        motor_max_force: the joint motors' force cap.
        solver_iterations: pymunk's solver iterations per substep.
        pivot_error_bias: joint error left after 1 s (pymunk's default: 0.9**60).
        start_radians: ``start_angles`` in rad, None when they are ``"random"`` (derived).
        joint_limit_radians: ``joint_limits`` in rad (derived).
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
    step_dt: float = STEP_DT
    motor_max_force: float = 5.0e7
    solver_iterations: int = 30
    pivot_error_bias: float = 1e-6
    start_radians: tuple[float, ...] | None = field(init=False, repr=False, compare=False)
    joint_limit_radians: tuple[tuple[float, float], ...] | None = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        start = None if isinstance(self.start_angles, str) else tuple(np.deg2rad(self.start_angles).tolist())
        limits = None
        if self.joint_limits is not None:
            limits = tuple((float(lo), float(hi)) for lo, hi in np.deg2rad(self.joint_limits))
        object.__setattr__(self, "start_radians", start)
        object.__setattr__(self, "joint_limit_radians", limits)

    @property
    def half_width(self) -> float:
        """Half the arena's side, px: the distance from the base to each wall."""
        return self.arena_size / 2.0

"""The pymunk scene of ToolReach: a velocity-controlled 4-link arm, a free tool, a ball, walls.

Units are pixels and env steps: the scene converts to pymunk's seconds internally
(one env step lasts ``step_dt`` seconds and is split into ``frame_skip`` substeps).
Coordinates have their origin at the arm base, the arena centre, with x right and y up.

Bodies
------
- Links: dynamic bodies joined by ``PivotJoint`` s, each driven by a ``SimpleMotor`` with a
  finite ``max_force`` (a velocity-controlled servo). Links have no collision shapes: the arm
  passes through everything, as in the paper.
- Tool: a dynamic segment with infinite moment (it never spins) that bounces elastically off
  the walls; its body position is the tool *origin*, its angle points origin -> tip.
- Ball: a dynamic circle with infinite moment, elastic bounces off the walls.
- Walls: four thick static segments whose inner faces are the arena border.
Tool and ball collide with the walls only. Elastic impacts in pymunk gain or lose a little
energy through position correction, so after each env step the free objects' speeds are
restored to their nominal values; a guard reflects an object that ever got outside.

Grasp
-----
When the hand (end of the last link) comes within ``grasp_radius`` of the tool origin, checked
after every substep, the tool is removed from the pymunk space and thereafter rides rigidly on
the last link at the relative pose it had at that instant (its points are stored in the link's
local frame, so the attachment is exact, with zero drift). A held tool passes through walls,
like the arm.

Substeps (``frame_skip``)
-------------------------
Chosen as the smallest count for which the pivot-joint drift (the distance
between a link's end computed from its own body and the next link's joint) stays under 0.5 px
over 3000 steps at full joint speed. Each link's motor drives its absolute angular velocity
(the cumulative sum of the commanded relative ones) against the static body, which converges
far better in pymunk's iterative solver than a chain of motors between neighbours.
Measured with ``scripts/bench_env.py --drift`` (30 solver iterations, joints at
+-max_joint_speed with alternating signs, flipped every 100 steps, 3000 steps; speed error
over steps more than 10 steps after a flip):

=========== =============== ======================
frame_skip  max drift (px)  steady joint-speed err
=========== =============== ======================
1           3.55            11.6 %
2           1.77            0.98 %
3           1.26            0.12 %
4           0.60            0.014 %
5           0.39            0.009 %
=========== =============== ======================

so ``DEFAULT_FRAME_SKIP = 5``. After a full reversal of all joints the commanded speed is
reached within a few steps (the motors' finite force cap).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pymunk
import pymunk.batch

from toolreach_env.conditions import DEFAULT_GEOMETRY

if TYPE_CHECKING:
    from toolreach_env.layout import StartState

DEFAULT_FRAME_SKIP = 5
STEP_DT = 1.0 / 60.0  # seconds of simulated time per env step

_WALL, _TOOL, _BALL = 0b001, 0b010, 0b100
_WALL_THICKNESS = 40.0
_LINK_DENSITY = 0.01  # kg per px of link: the motors' load
_FIELDS = (
    pymunk.batch.BodyFields.ANGLE
    | pymunk.batch.BodyFields.POSITION
    | pymunk.batch.BodyFields.VELOCITY
    | pymunk.batch.BodyFields.ANGULAR_VELOCITY
)
_HAND_TRAVEL_SAFETY = 1.5  # x the hand-travel bound sum|w| * reach, for skipping substep grasp checks


@dataclass(frozen=True)
class SceneConfig:
    """Geometry and solver settings of a scene (lengths in px, time in env steps)."""

    link_lengths: tuple[float, ...] = DEFAULT_GEOMETRY.link_lengths
    tool_length: float = DEFAULT_GEOMETRY.tool_length
    ball_radius: float = DEFAULT_GEOMETRY.ball_radius
    arena_size: float = DEFAULT_GEOMETRY.arena_size
    grasp_radius: float = DEFAULT_GEOMETRY.grasp_radius
    frame_skip: int = DEFAULT_FRAME_SKIP
    step_dt: float = STEP_DT
    motor_max_force: float = 5.0e7
    solver_iterations: int = 30
    pivot_error_bias: float = 1e-6  # joint error left after 1 s (pymunk's default: 0.9**60)
    joint_limits: tuple[tuple[float, float], ...] | None = None  # rad, relative, per joint


def add_walls(space: pymunk.Space, config: SceneConfig) -> None:
    """The arena's four walls: thick static segments whose inner faces are the border."""
    h = config.arena_size / 2.0
    r = _WALL_THICKNESS / 2.0
    o = h + r
    corners = [(-o, -o), (o, -o), (o, o), (-o, o)]
    for a, b in zip(corners, corners[1:] + corners[:1], strict=True):
        wall = pymunk.Segment(space.static_body, a, b, r)
        wall.elasticity, wall.friction = 1.0, 0.0
        wall.filter = pymunk.ShapeFilter(categories=_WALL)
        space.add(wall)


class Scene:
    """One episode's pymunk world.

    Args:
        config: geometry and solver settings.
        start_angles: (n_links,) relative joint angles, rad.
        tool_pos: tool origin, px.
        tool_angle: direction origin -> tip, rad.
        tool_velocity: px/step.
        ball_pos: px.
        ball_velocity: px/step.
        space: build the scene's bodies into this space (shared with other scenes, walls
            added once by :func:`add_walls`) instead of a new one of its own; such a scene
            is stepped and read by the owner of the space (``toolreach_env.vector``).
    """

    def __init__(
        self,
        config: SceneConfig,
        start_angles: np.ndarray,
        tool_pos: np.ndarray,
        tool_angle: float,
        tool_velocity: np.ndarray,
        ball_pos: np.ndarray,
        ball_velocity: np.ndarray,
        space: pymunk.Space | None = None,
    ) -> None:
        self.config = config
        self._n = len(config.link_lengths)
        if self._n != 4:
            raise ValueError(f"link_lengths={config.link_lengths!r} is invalid: expected 4 lengths (px)")
        self._sub_dt = config.step_dt / config.frame_skip
        self._to_px_step = config.step_dt  # px/s -> px/step
        self.shared = space is not None
        if space is None:
            space = pymunk.Space()
            space.iterations = config.solver_iterations
            add_walls(space, config)
        self.space = space
        self.objects: list = []  # everything this scene added to the space (detach removes them)

        # Arm: link i's body origin is its joint, its angle the link's absolute angle.
        self.links: list[pymunk.Body] = []
        self.motors: list[pymunk.SimpleMotor] = []
        parent = space.static_body
        joint = pymunk.Vec2d(0.0, 0.0)
        absolute = 0.0
        for i, length in enumerate(config.link_lengths):
            mass = _LINK_DENSITY * length
            body = pymunk.Body(mass, mass * length * length / 12.0)  # uniform rod
            body.center_of_gravity = (length / 2.0, 0.0)
            absolute += float(start_angles[i])
            body.angle = absolute  # before the position: pymunk rotates about the centre of gravity
            body.position = joint
            pivot = pymunk.PivotJoint(parent, body, joint)
            pivot.error_bias = config.pivot_error_bias
            motor = pymunk.SimpleMotor(space.static_body, body, 0.0)
            motor.max_force = config.motor_max_force
            space.add(body, pivot, motor)
            self.objects += [body, pivot, motor]
            if config.joint_limits is not None:
                lo, hi = config.joint_limits[i]
                limit = pymunk.RotaryLimitJoint(parent, body, lo, hi)
                space.add(limit)
                self.objects.append(limit)
            self.links.append(body)
            self.motors.append(motor)
            parent = body
            joint = body.local_to_world((length, 0.0))
        self._hand_local = pymunk.Vec2d(config.link_lengths[-1], 0.0)
        # the rate property's setter, bound per motor: skips pymunk's generic __setattr__ hook
        self._set_rates = [functools.partial(pymunk.SimpleMotor.rate.fset, m) for m in self.motors]

        # Tool: body origin = tool origin; never rotates (infinite moment).
        self.tool_body = pymunk.Body(1.0, float("inf"))
        self.tool_body.position = tuple(map(float, tool_pos))
        self.tool_body.angle = float(tool_angle)
        self.tool_body.velocity = tuple(float(v) / config.step_dt for v in tool_velocity)
        tool_shape = pymunk.Segment(self.tool_body, (0.0, 0.0), (config.tool_length, 0.0), 2.0)
        tool_shape.elasticity, tool_shape.friction = 1.0, 0.0
        tool_shape.filter = pymunk.ShapeFilter(categories=_TOOL, mask=_WALL)
        space.add(self.tool_body, tool_shape)
        self.objects += [self.tool_body, tool_shape]
        self._tool_shape = tool_shape
        self._tool_speed = float(np.hypot(*tool_velocity)) / config.step_dt  # px/s

        self.ball_body = pymunk.Body(1.0, float("inf"))
        self.ball_body.position = tuple(map(float, ball_pos))
        self.ball_body.velocity = tuple(float(v) / config.step_dt for v in ball_velocity)
        ball_shape = pymunk.Circle(self.ball_body, config.ball_radius)
        ball_shape.elasticity, ball_shape.friction = 1.0, 0.0
        ball_shape.filter = pymunk.ShapeFilter(categories=_BALL, mask=_WALL)
        space.add(self.ball_body, ball_shape)
        self.objects += [self.ball_body, ball_shape]
        self._ball_speed = float(np.hypot(*ball_velocity)) / config.step_dt

        self.grasped = False
        self.grasp_substep = -1
        self._tool_local: tuple[pymunk.Vec2d, pymunk.Vec2d] | None = None
        self._tool_local_np = np.zeros((2, 2))
        self._substeps = 0
        self._lengths_list = [float(x) for x in config.link_lengths]
        self._reach = sum(self._lengths_list)
        self._cmd_spin = 0.0  # sum of |commanded absolute link speeds|, rad/step
        # a body farther than this from every wall cannot have touched one during the last step
        self._wall_margin = (
            config.ball_radius + 2.0 * (self._ball_speed + self._tool_speed) * config.step_dt + 5.0
        )
        self._buffer = pymunk.batch.Buffer()
        self.state = [] if self.shared else self._read()  # a shared space's owner sets it

    def detach(self) -> None:
        """Remove this scene's bodies, joints and shapes from its (shared) space."""
        present = [
            obj for obj in self.objects if obj not in (self.tool_body, self._tool_shape) or not self.grasped
        ]
        self.space.remove(*present)
        self.objects = []

    # ------------------------------------------------------------------ control and time
    def set_joint_velocities(self, rel_velocity: list[float]) -> None:
        """Command the relative angular velocity of each joint, rad/step.

        With joint limits, a command that would drive a joint past its limit within this step
        is reduced to reach the limit exactly (the motors drive absolute link speeds, so they
        must agree with the limits instead of fighting them).
        """
        if self.config.joint_limits is not None:
            st = self.state
            rel = [st[0], st[1] - st[0], st[2] - st[1], st[3] - st[2]]
            rel_velocity = [
                min(max(w, lo - q), hi - q)
                for w, q, (lo, hi) in zip(rel_velocity, rel, self.config.joint_limits, strict=True)
            ]
        inv = 1.0 / self.config.step_dt
        absolute = 0.0
        spin = 0.0
        for set_rate, w in zip(self._set_rates, rel_velocity, strict=True):
            absolute += w
            spin += abs(absolute)
            # pymunk's SimpleMotor drives w_b - w_a towards -rate.
            set_rate(-absolute * inv)
        self._cmd_spin = spin

    def step(self) -> None:
        """Advance one env step (``frame_skip`` substeps), grasping on contact; refresh ``state``."""
        if self.shared:
            raise RuntimeError("a scene in a shared space is stepped by the space's owner")
        cfg = self.config
        check = False
        if not self.grasped:
            # Substep grasp checks only when contact is possible within this step.
            st = self.state
            d = math.hypot(st[14] - st[16], st[15] - st[17])
            spin = max(self._cmd_spin, abs(st[4]) + abs(st[5]) + abs(st[6]) + abs(st[7]))
            travel = _HAND_TRAVEL_SAFETY * spin * self._reach
            travel += 2.0 * self._tool_speed * cfg.step_dt + 1.0
            check = d <= cfg.grasp_radius + travel
        if check:
            hand_body, hand_local = self.links[-1], self._hand_local
            r2 = cfg.grasp_radius**2
            for _ in range(cfg.frame_skip):
                self.space.step(self._sub_dt)
                self._substeps += 1
                if not self.grasped:
                    d = hand_body.local_to_world(hand_local) - self.tool_body.position
                    if d.x * d.x + d.y * d.y <= r2:
                        self._attach_tool()
        else:
            step, dt = self.space.step, self._sub_dt
            for _ in range(cfg.frame_skip):
                step(dt)
            self._substeps += cfg.frame_skip
        self.state = self._read()
        if self._keep_objects_nominal():
            self.state = self._read()

    def _attach_tool(self) -> None:
        link = self.links[-1]
        origin = self.tool_body.position
        tip = self.tool_body.local_to_world((self.config.tool_length, 0.0))
        self._tool_local = (link.world_to_local(origin), link.world_to_local(tip))
        self._tool_local_np = np.array(self._tool_local)
        self.space.remove(self.tool_body, self._tool_shape)
        self.grasped = True
        self.grasp_substep = self._substeps

    def _keep_objects_nominal(self) -> bool:
        """Restore nominal speeds after impacts; reflect anything that got outside.

        Returns whether a body was changed (the cached ``state`` is then stale).
        """
        st, cfg = self.state, self.config
        h, k = cfg.arena_size / 2.0, cfg.step_dt
        # Impacts (and escapes) happen only near a wall: skip the checks elsewhere.
        clear = h - self._wall_margin
        if abs(st[22]) < clear and abs(st[23]) < clear:
            if self.grasped or max(abs(st[16]), abs(st[17]), abs(st[18]), abs(st[19])) < clear:
                return False
        changed = False
        objects = [(self.ball_body, self._ball_speed, 22, 22, cfg.ball_radius, 24)]
        if not self.grasped:
            objects.append((self.tool_body, self._tool_speed, 16, 18, 0.0, 20))
        for body, speed, i0, i1, radius, iv in objects:
            n = math.hypot(st[iv], st[iv + 1]) / k
            if speed > 0.0 and n > 0.0 and abs(n - speed) > 1e-9 * speed:
                body.velocity = body.velocity * (speed / n)
                changed = True
            shift = [0.0, 0.0]
            for ax in (0, 1):
                lo = min(st[i0 + ax], st[i1 + ax]) - radius
                hi = max(st[i0 + ax], st[i1 + ax]) + radius
                shift[ax] = max(-h - lo, 0.0) - max(hi - h, 0.0)
            if shift[0] != 0.0 or shift[1] != 0.0:
                vx, vy = body.velocity
                if shift[0] != 0.0:
                    vx = math.copysign(vx, shift[0])
                if shift[1] != 0.0:
                    vy = math.copysign(vy, shift[1])
                body.position = body.position + (2.0 * shift[0], 2.0 * shift[1])
                body.velocity = (vx, vy)
                changed = True
        return changed

    def _read(self) -> list[float]:
        """All bodies in one batched pymunk call -> the flat ``state`` list.

        Layout (26 floats): link angles (0:4, absolute, unwrapped, rad), link angular
        velocities (4:8, rad/step), link ends (8:16, px, x/y pairs; 14:16 is the hand), tool
        origin and tip (16:20), tool-origin velocity (20:22, px/step), ball (22:24), ball
        velocity (24:26). Plain floats: for 6 bodies Python arithmetic beats NumPy's overhead.
        """
        buf = self._buffer
        buf.clear()
        pymunk.batch.get_space_bodies(self.space, _FIELDS, buf)
        v = memoryview(buf.float_buf()).cast("d").tolist()  # rows of angle, x, y, vx, vy, w
        k = self.config.step_dt
        cos, sin = math.cos, math.sin
        l0, l1, l2, l3 = self._lengths_list
        a0, a1, a2, a3 = v[0], v[6], v[12], v[18]
        ang = [a0, a1, a2, a3]
        spin = [v[5] * k, v[11] * k, v[17] * k, v[23] * k]
        ends = [
            v[1] + l0 * cos(a0),
            v[2] + l0 * sin(a0),
            v[7] + l1 * cos(a1),
            v[8] + l1 * sin(a1),
            v[13] + l2 * cos(a2),
            v[14] + l2 * sin(a2),
            v[19] + l3 * cos(a3),
            v[20] + l3 * sin(a3),
        ]
        last = 6 * (self._n - 1)
        if self.grasped:
            a, x, y, vx, vy, w = v[last : last + 6]
            c, s = math.cos(a), math.sin(a)
            (ox, oy), (tx, ty) = self._tool_local
            tool = [x + c * ox - s * oy, y + s * ox + c * oy, x + c * tx - s * ty, y + s * tx + c * ty]
            half = 0.5 * self._lengths_list[-1]
            rx, ry = tool[0] - (x + half * c), tool[1] - (y + half * s)  # from the centre of gravity
            tool_vel = [(vx - w * ry) * k, (vy + w * rx) * k]
            b = 6 * self._n
        else:
            t = 6 * self._n
            a, x, y = v[t], v[t + 1], v[t + 2]
            tl = self.config.tool_length
            tool = [x, y, x + tl * math.cos(a), y + tl * math.sin(a)]
            tool_vel = [v[t + 3] * k, v[t + 4] * k]
            b = t + 6
        return ang + spin + ends + tool + tool_vel + [v[b + 1], v[b + 2], v[b + 3] * k, v[b + 4] * k]

    # ------------------------------------------------------------------ state
    # Views of the cached ``state`` (refreshed by every ``step``; layout in ``_read``).
    def link_angles(self) -> np.ndarray:
        """(n_links,) absolute link angles, rad (unwrapped)."""
        return np.array(self.state[0:4])

    def link_positions(self) -> np.ndarray:
        """(n_links, 2) end point of each link, px (the last row is the hand)."""
        return np.array(self.state[8:16]).reshape(4, 2)

    def tool_points(self) -> np.ndarray:
        """(2, 2) tool origin and tip, px."""
        return np.array(self.state[16:20]).reshape(2, 2)

    def ball(self) -> np.ndarray:
        return np.array(self.state[22:24])

    def joint_positions(self) -> np.ndarray:
        """(n_links, 2) position of each link's joint (its body origin), px, read from pymunk."""
        return np.array([b.position for b in self.links])

    def joint_drift(self) -> float:
        """Largest distance between a link's end and the next link's joint, px."""
        ends = self.link_positions()[:-1]
        joints = self.joint_positions()[1:]
        first = float(np.hypot(*self.links[0].position))  # base pivot
        return max(first, float(np.max(np.hypot(*(ends - joints).T))))


def scene_from_start(config: SceneConfig, start: StartState, space: pymunk.Space | None = None) -> Scene:
    """The scene of a start state (directions and speeds to velocities), what ``ToolReachEnv.reset`` and the batched env build."""
    return Scene(
        config,
        start_angles=start.start_angles,
        tool_pos=start.tool_pos,
        tool_angle=start.tool_angle,
        tool_velocity=start.tool_speed
        * np.array([math.cos(start.tool_direction), math.sin(start.tool_direction)]),
        ball_pos=start.ball_pos,
        ball_velocity=start.ball_speed
        * np.array([math.cos(start.ball_direction), math.sin(start.ball_direction)]),
        space=space,
    )

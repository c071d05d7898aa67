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
local frame, so the attachment is exact, with zero drift). In the ``-v0`` world (the default,
``held_tool_walls=False``) a held tool passes through walls, like the arm. With
``held_tool_walls=True`` (the ``-v1`` ids) the walls stop a held tool (the arm itself
passes through them): a joint command that would carry either end of the held
tool past a wall within the step is scaled down, every joint by one factor, until the tool
just reaches the wall (:func:`held_tool_scale`). The motors follow a changed command within
a few steps, not at once, so a tool swung at a wall can still end a step beyond it: it is
then slid back to the wall in the grip (``scripts/soak_arena.py`` measures the slides: up to
about 30 px over an episode of full-force pushes at the default joint speed, 70 px at 0.5
rad/step; ``results/soak_arena.json``). The grasp offset (up to ``grasp_radius``) is part of
the rule, so the held tool stays inside for every grasp.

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

so ``DEFAULT_FRAME_SKIP = 5`` (in :mod:`toolreach_env.config`). After a full reversal of all
joints the commanded speed is reached within a few steps (the motors' finite force cap).
"""

from __future__ import annotations

import math
import struct
import types
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import pymunk
import pymunk.batch

from toolreach_env.config import EnvConfig

if TYPE_CHECKING:
    from toolreach_env.layout import StartState

__all__ = [
    "ANGLES",
    "BALL",
    "BALL_VELOCITY",
    "HAND",
    "LINK_ENDS",
    "SPINS",
    "STATE_SIZE",
    "TOOL_ORIGIN",
    "TOOL_POINTS",
    "TOOL_TIP",
    "TOOL_VELOCITY",
    "Scene",
    "add_walls",
    "grasp_check_needed",
    "held_tool_scale",
    "scene_from_start",
]

# The layout of a scene's ``state``: 26 floats, in this order (``Scene._read`` builds it).
ANGLES = slice(0, 4)
"""Absolute link angles, rad (unwrapped)."""
SPINS = slice(4, 8)
"""Absolute link angular velocities, rad/step."""
LINK_ENDS = slice(8, 16)
"""End of each link, px, as x/y pairs (the last pair is the hand)."""
HAND = slice(14, 16)
"""The hand (the last link's end), px."""
TOOL_POINTS = slice(16, 20)
"""Tool origin and tip, px, as x/y pairs."""
TOOL_ORIGIN = slice(16, 18)
TOOL_TIP = slice(18, 20)
TOOL_VELOCITY = slice(20, 22)
"""Velocity of the tool origin, px/step."""
BALL = slice(22, 24)
BALL_VELOCITY = slice(24, 26)
"""px/step."""
STATE_SIZE = 26

_WALL, _TOOL, _BALL = 0b001, 0b010, 0b100
_WALL_THICKNESS = 40.0
_LINK_DENSITY = 0.01  # kg per px of link: the motors' load
_FIELDS = (
    pymunk.batch.BodyFields.ANGLE
    | pymunk.batch.BodyFields.POSITION
    | pymunk.batch.BodyFields.VELOCITY
    | pymunk.batch.BodyFields.ANGULAR_VELOCITY
)
_FREE_ROWS = struct.Struct("36d")  # the batch read of 6 bodies: 4 links, the tool, the ball
_HELD_ROWS = struct.Struct("30d")  # a held tool has left the space
_HAND_AND_ORIGIN = slice(HAND.start, TOOL_ORIGIN.stop)  # adjacent in the layout: one slice reads both
_HAND_TRAVEL_SAFETY = 1.5  # x the hand-travel bound sum|w| * reach, for skipping substep grasp checks


def add_walls(space: pymunk.Space, config: EnvConfig) -> None:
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


def _inward_shift(a: float, b: float, radius: float, half: float) -> float:
    """Along one axis, how far the extent ``[min(a, b) - radius, max(a, b) + radius]`` lies outside ``[-half, half]``, signed inwards."""
    return max(-half - (min(a, b) - radius), 0.0) - max((max(a, b) + radius) - half, 0.0)


def _held_excess(points: Sequence[float], half: float) -> float:
    """px: how far the farther of the points ``(x0, y0, x1, y1, ...)`` lies beyond its nearest wall (<= 0 inside)."""
    return max(abs(v) for v in points) - half


def held_tool_scale(
    state: Sequence[float],
    tool_in_hand: tuple[tuple[float, float], tuple[float, float]],
    absolute: Sequence[float],
    lengths: Sequence[float],
    half: float,
) -> float:
    """The factor in [0, 1] on a step's absolute link speeds that keeps a held tool inside the walls.

    ``state`` is the scene's 26 floats, ``tool_in_hand`` the held tool's origin and tip in the
    last link's frame (px), ``absolute`` the commanded absolute link speeds (rad/step),
    ``lengths`` the links (px), ``half`` the arena's half-width (px). The held tool's ends
    after the step are predicted from the joints' rotations; 1.0 when they stay inside (or
    the tool is too far from every wall to reach one in a step), else the largest factor
    found by bisection that brings them no farther out than they are now: the walls stop the
    tool, and with it the arm.
    """
    now = state[TOOL_POINTS]
    spin = sum(abs(a) for a in absolute)
    extent = max(math.hypot(*tool_in_hand[0]), math.hypot(*tool_in_hand[1]))
    if _held_excess(now, half) + spin * (sum(lengths) + extent) < 0.0:  # an arc is longer than its chord
        return 1.0
    angles = state[ANGLES]
    allowed = max(_held_excess(now, half), 0.0)

    def excess(scale: float) -> float:
        dx = dy = 0.0
        for length, a, w in zip(lengths[:-1], angles[:-1], absolute[:-1], strict=True):
            dx += length * (math.cos(a + scale * w) - math.cos(a))
            dy += length * (math.sin(a + scale * w) - math.sin(a))
        a3, b3 = angles[-1], angles[-1] + scale * absolute[-1]
        c0, s0, c1, s1 = math.cos(a3), math.sin(a3), math.cos(b3), math.sin(b3)
        moved = []
        for (px, py), x, y in zip(tool_in_hand, now[0::2], now[1::2], strict=True):
            moved += [x + dx + (c1 - c0) * px - (s1 - s0) * py, y + dy + (s1 - s0) * px + (c1 - c0) * py]
        return _held_excess(moved, half)

    if excess(1.0) <= allowed:
        return 1.0
    low, high = 0.0, 1.0
    for _ in range(40):  # to 1e-12 of the step
        mid = 0.5 * (low + high)
        low, high = (mid, high) if excess(mid) <= allowed else (low, mid)
    return low


def grasp_check_needed(
    hand_to_origin: Any, spin: Any, reach: Any, tool_speed: Any, config: EnvConfig, slack: float = 1.0
) -> Any:
    """Whether the hand may reach the tool origin within the next step (floats or arrays).

    ``spin`` bounds the links' summed absolute angular speed (rad/step) and ``tool_speed`` is
    the free tool's speed (px/s), so the hand and the origin close in by at most
    ``1.5 x spin x reach`` plus the tool's travel. Only then are the substeps checked for
    contact. ``slack`` > 1 widens the test (for callers whose distances may differ in the
    last bit).
    """
    travel = _HAND_TRAVEL_SAFETY * spin * reach
    travel = travel + (2.0 * tool_speed * config.step_dt + 1.0)
    return hand_to_origin <= (config.grasp_radius + travel) * slack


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
            is stepped and read by the owner of the space (:mod:`toolreach_env.vector`),
            which keeps ``state`` current.

    Attributes:
        state: the 26-float state (layout: :data:`ANGLES` ... :data:`BALL_VELOCITY`),
            refreshed by :meth:`step`.
        grasped: whether the tool rides on the hand.
        links, motors, tool_body, ball_body: the pymunk bodies and the joint motors.
        objects: everything this scene added to the space.
        reach: the arm's length, px.
        tool_nominal_speed, ball_nominal_speed: the free objects' speeds, px/s.
        wall_margin: px: a body farther than this from every wall cannot have touched
            one during the last step.
        commanded_spin: sum of |commanded absolute link speeds|, rad/step.
        tool_in_hand: the held tool's origin and tip in the last link's frame, px
            (``((0, 0), (0, 0))`` before the grasp).
        rate_setters: per motor, the setter of its ``rate``.
    """

    def __init__(
        self,
        config: EnvConfig,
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
        # read every step: kept as plain attributes
        self._frame_skip = config.frame_skip
        self._step_dt = config.step_dt
        self._tool_length = config.tool_length
        self._limits = config.joint_limit_radians
        self._half_width = config.arena_size / 2.0
        self._per_second = 1.0 / config.step_dt  # rad/step -> rad/s
        self._grasp_radius_squared = config.grasp_radius**2
        self._held_tool_walls = config.held_tool_walls
        self.shared = space is not None
        if space is None:
            space = pymunk.Space()
            space.iterations = config.solver_iterations
            add_walls(space, config)
        self.space = space
        self.objects: list[Any] = []  # everything this scene added to the space (detach removes them)
        self._add_arm(start_angles)
        self.tool_body, self._tool_shape = self._add_free_body(
            lambda body: pymunk.Segment(body, (0.0, 0.0), (config.tool_length, 0.0), 2.0),
            _TOOL,
            tool_pos,
            tool_velocity,
            angle=float(tool_angle),
        )
        self.ball_body, _ = self._add_free_body(
            lambda body: pymunk.Circle(body, config.ball_radius), _BALL, ball_pos, ball_velocity
        )
        self.tool_nominal_speed = float(np.hypot(*tool_velocity)) / config.step_dt  # px/s
        self.ball_nominal_speed = float(np.hypot(*ball_velocity)) / config.step_dt
        self.grasped = False
        self.tool_in_hand = ((0.0, 0.0), (0.0, 0.0))
        self._lengths_list = [float(x) for x in config.link_lengths]
        self.reach = sum(self._lengths_list)
        self.commanded_spin = 0.0
        self.wall_margin = (
            config.ball_radius
            + 2.0 * (self.ball_nominal_speed + self.tool_nominal_speed) * config.step_dt
            + 5.0
        )
        self._clear = config.arena_size / 2.0 - self.wall_margin  # px from the centre: no wall within reach
        self._buffer = pymunk.batch.Buffer()
        self.state: list[float] = [] if self.shared else self._read()

    def _add_arm(self, start_angles: Sequence[float] | np.ndarray) -> None:
        """Links (body origin at the joint, angle the absolute link angle), pivots, motors, limits."""
        config, space = self.config, self.space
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
            if config.joint_limit_radians is not None:
                lo, hi = config.joint_limit_radians[i]
                limit = pymunk.RotaryLimitJoint(parent, body, lo, hi)
                space.add(limit)
                self.objects.append(limit)
            self.links.append(body)
            self.motors.append(motor)
            parent = body
            joint = body.local_to_world((length, 0.0))
        self._hand_local = pymunk.Vec2d(config.link_lengths[-1], 0.0)
        # the rate property's setter, bound per motor: skips pymunk's generic __setattr__ hook
        self.rate_setters: list[Callable[[float], None]] = [
            types.MethodType(pymunk.SimpleMotor.rate.fset, m)  # type: ignore[attr-defined]
            for m in self.motors
        ]

    def _add_free_body(
        self,
        make_shape: Callable[[pymunk.Body], pymunk.Shape],
        category: int,
        position: np.ndarray,
        velocity: np.ndarray,
        angle: float | None = None,
    ) -> tuple[pymunk.Body, pymunk.Shape]:
        """A body of infinite moment (it never spins) that bounces elastically off the walls only."""
        body = pymunk.Body(1.0, float("inf"))
        x, y = position
        body.position = (float(x), float(y))
        if angle is not None:
            body.angle = angle
        vx, vy = velocity
        body.velocity = (float(vx) / self.config.step_dt, float(vy) / self.config.step_dt)
        shape = make_shape(body)
        shape.elasticity, shape.friction = 1.0, 0.0
        shape.filter = pymunk.ShapeFilter(categories=category, mask=_WALL)
        self.space.add(body, shape)
        self.objects += [body, shape]
        return body, shape

    def detach(self) -> None:
        """Remove this scene's bodies, joints and shapes from its (shared) space."""
        present = [
            obj for obj in self.objects if obj not in (self.tool_body, self._tool_shape) or not self.grasped
        ]
        self.space.remove(*present)
        self.objects = []

    # ------------------------------------------------------------------ control and time
    def set_joint_velocities(self, rel_velocity: Sequence[float]) -> None:
        """Command the relative angular velocity of each joint, rad/step.

        With joint limits, a command that would drive a joint past its limit within this step
        is reduced to reach the limit exactly (the motors drive absolute link speeds, so they
        must agree with the limits instead of fighting them).
        """
        limits = self._limits
        if limits is not None:
            a0, a1, a2, a3 = self.state[ANGLES]
            rel = [a0, a1 - a0, a2 - a1, a3 - a2]
            rel_velocity = [
                min(max(w, lo - q), hi - q) for w, q, (lo, hi) in zip(rel_velocity, rel, limits, strict=True)
            ]
        w0, w1, w2, w3 = rel_velocity
        # absolute link speeds: the running sum of the relative ones, from 0.0 as a loop would
        a0 = 0.0 + w0
        a1 = a0 + w1
        a2 = a1 + w2
        a3 = a2 + w3
        if self.grasped and self._held_tool_walls:
            scale = held_tool_scale(
                self.state, self.tool_in_hand, (a0, a1, a2, a3), self._lengths_list, self._half_width
            )
            if scale < 1.0:
                a0, a1, a2, a3 = a0 * scale, a1 * scale, a2 * scale, a3 * scale
        inv = self._per_second
        set0, set1, set2, set3 = self.rate_setters
        # pymunk's SimpleMotor drives w_b - w_a towards -rate.
        set0(-a0 * inv)
        set1(-a1 * inv)
        set2(-a2 * inv)
        set3(-a3 * inv)
        self.commanded_spin = 0.0 + abs(a0) + abs(a1) + abs(a2) + abs(a3)

    def step(self) -> None:
        """Advance one env step (``frame_skip`` substeps), grasping on contact; refresh ``state``."""
        if self.shared:
            raise RuntimeError("a scene in a shared space is stepped by the space's owner")
        step, dt = self.space.step, self._sub_dt
        if not self.grasped and self._grasp_possible():
            for _ in range(self._frame_skip):
                step(dt)
                if not self.grasped:
                    self.try_grasp()
        else:
            for _ in range(self._frame_skip):
                step(dt)
        self.state = self._read()
        if self.keep_objects_nominal():
            self.state = self._read()

    def _grasp_possible(self) -> bool:
        """Whether the hand may reach the free tool's origin within the next step (:func:`grasp_check_needed`)."""
        st = self.state
        hx, hy, ox, oy = st[_HAND_AND_ORIGIN]
        w0, w1, w2, w3 = st[SPINS]
        spin = max(self.commanded_spin, abs(w0) + abs(w1) + abs(w2) + abs(w3))
        possible: bool = grasp_check_needed(
            math.hypot(hx - ox, hy - oy), spin, self.reach, self.tool_nominal_speed, self.config
        )
        return possible

    def try_grasp(self) -> bool:
        """Grasp the tool if the hand is within ``grasp_radius`` of its origin now (between substeps)."""
        d = self.links[-1].local_to_world(self._hand_local) - self.tool_body.position
        if d.x * d.x + d.y * d.y <= self._grasp_radius_squared:
            self.attach_tool()
            return True
        return False

    def attach_tool(self) -> None:
        """Fix the tool to the last link at its present relative pose and take it out of the space."""
        link = self.links[-1]
        origin = self.tool_body.position
        tip = self.tool_body.local_to_world((self.config.tool_length, 0.0))
        self.tool_in_hand = (link.world_to_local(origin), link.world_to_local(tip))
        self.space.remove(self.tool_body, self._tool_shape)
        self.grasped = True

    def keep_objects_nominal(self) -> bool:
        """Restore nominal speeds after impacts; reflect anything that got outside.

        Reads ``state``; returns whether a body was changed (``state`` is then stale).
        """
        st = self.state
        held = self.grasped and self._held_tool_walls and self._hold_inside()
        # Impacts (and escapes) happen only near a wall: skip the checks elsewhere.
        clear = self._clear
        bx, by = st[BALL]
        if -clear < bx < clear and -clear < by < clear:
            if self.grasped:
                return held
            ox, oy, tx, ty = st[TOOL_POINTS]
            if -clear < ox < clear and -clear < oy < clear and -clear < tx < clear and -clear < ty < clear:
                return False
        ball = st[BALL]
        changed = self._restore(
            self.ball_body, self.ball_nominal_speed, ball, ball, self.config.ball_radius, st[BALL_VELOCITY]
        )
        if not self.grasped:
            changed |= self._restore(
                self.tool_body, self.tool_nominal_speed, st[TOOL_ORIGIN], st[TOOL_TIP], 0.0, st[TOOL_VELOCITY]
            )
        return changed | held

    def _hold_inside(self) -> bool:
        """Slide a held tool that ended the step beyond a wall back onto it, in the grip.

        :func:`held_tool_scale` stops the arm at the wall as the commanded rotations predict
        it; what the motors' lag behind a changed command carries beyond it, or a tool grasped
        while it touched a wall, is moved inside here. Returns whether the grip changed.
        """
        ox, oy, tx, ty = self.state[TOOL_POINTS]
        h = self._half_width
        if max(abs(ox), abs(oy), abs(tx), abs(ty)) <= h:
            return False
        sx, sy = _inward_shift(ox, tx, 0.0, h), _inward_shift(oy, ty, 0.0, h)
        a = self.state[ANGLES][3]
        c, s = math.cos(a), math.sin(a)
        lx, ly = c * sx + s * sy, c * sy - s * sx  # the world shift in the last link's frame
        (px, py), (qx, qy) = self.tool_in_hand
        self.tool_in_hand = ((px + lx, py + ly), (qx + lx, qy + ly))
        return True

    def _restore(
        self,
        body: pymunk.Body,
        speed: float,
        end_a: Sequence[float],
        end_b: Sequence[float],
        radius: float,
        velocity: Sequence[float],
    ) -> bool:
        """One free body: its nominal ``speed`` (px/s) back, and reflected into the arena if its
        extent (the segment ``end_a``-``end_b`` widened by ``radius``) got outside."""
        h = self._half_width
        changed = False
        n = math.hypot(velocity[0], velocity[1]) / self._step_dt
        if speed > 0.0 and n > 0.0 and abs(n - speed) > 1e-9 * speed:
            body.velocity = body.velocity * (speed / n)
            changed = True
        ax, ay = end_a
        bx, by = end_b
        shift_x, shift_y = _inward_shift(ax, bx, radius, h), _inward_shift(ay, by, radius, h)
        if shift_x != 0.0 or shift_y != 0.0:
            vx, vy = body.velocity
            if shift_x != 0.0:
                vx = math.copysign(vx, shift_x)
            if shift_y != 0.0:
                vy = math.copysign(vy, shift_y)
            body.position = body.position + (2.0 * shift_x, 2.0 * shift_y)
            body.velocity = (vx, vy)
            changed = True
        return changed

    def _read(self) -> list[float]:
        """All bodies in one batched pymunk call -> the flat ``state`` list.

        In the layout of :data:`ANGLES` ... :data:`BALL_VELOCITY` (26 floats): link angles
        and angular velocities, link ends, tool origin and tip, the tool origin's velocity,
        ball, ball velocity. Plain floats: for 6 bodies Python arithmetic beats NumPy's overhead,
        and rows unpacked to names with one list written out beat indexing (this runs every step).
        """
        buf = self._buffer
        buf.clear()
        pymunk.batch.get_space_bodies(self.space, _FIELDS, buf)
        grasped = self.grasped
        # a row of (angle, x, y, vx, vy, w) per body in the space's order: links 0-3, the free tool, the ball
        rows = (_HELD_ROWS if grasped else _FREE_ROWS).unpack_from(buf.float_buf())
        # fmt: off
        (a0, x0, y0, _, _, w0,
         a1, x1, y1, _, _, w1,
         a2, x2, y2, _, _, w2,
         a3, x3, y3, vx3, vy3, w3) = rows[:24]
        # fmt: on
        k = self._step_dt
        cos, sin = math.cos, math.sin
        if grasped:  # the held tool has left the space: the ball's row follows the links'
            ox, oy, tx, ty, tvx, tvy = self._held_tool(a3, x3, y3, vx3, vy3, w3)
            _, xb, yb, vxb, vyb, _ = rows[24:]
        else:
            at, ox, oy, vxt, vyt, _, _, xb, yb, vxb, vyb, _ = rows[24:]
            tl = self._tool_length
            tx, ty, tvx, tvy = ox + tl * cos(at), oy + tl * sin(at), vxt * k, vyt * k
        l0, l1, l2, l3 = self._lengths_list
        # fmt: off
        return [
            a0, a1, a2, a3, w0 * k, w1 * k, w2 * k, w3 * k,
            x0 + l0 * cos(a0), y0 + l0 * sin(a0), x1 + l1 * cos(a1), y1 + l1 * sin(a1),
            x2 + l2 * cos(a2), y2 + l2 * sin(a2), x3 + l3 * cos(a3), y3 + l3 * sin(a3),
            ox, oy, tx, ty, tvx, tvy, xb, yb, vxb * k, vyb * k,
        ]
        # fmt: on

    def _held_tool(self, a: float, x: float, y: float, vx: float, vy: float, w: float) -> tuple[float, ...]:
        """A held tool's origin and tip (px) and the origin's velocity (px/step), from the last link's row."""
        k = self._step_dt
        c, s = math.cos(a), math.sin(a)
        (ox, oy), (tx, ty) = self.tool_in_hand
        tool = (x + c * ox - s * oy, y + s * ox + c * oy, x + c * tx - s * ty, y + s * tx + c * ty)
        half = 0.5 * self._lengths_list[-1]
        rx, ry = tool[0] - (x + half * c), tool[1] - (y + half * s)  # from the centre of gravity
        return (*tool, (vx - w * ry) * k, (vy + w * rx) * k)

    # ------------------------------------------------------------------ state
    # Views of the cached ``state`` (refreshed by every ``step``).
    def link_angles(self) -> np.ndarray:
        """(n_links,) absolute link angles, rad (unwrapped)."""
        return np.array(self.state[ANGLES])

    def link_positions(self) -> np.ndarray:
        """(n_links, 2) end point of each link, px (the last row is the hand)."""
        return np.array(self.state[LINK_ENDS]).reshape(4, 2)

    def tool_points(self) -> np.ndarray:
        """(2, 2) tool origin and tip, px."""
        return np.array(self.state[TOOL_POINTS]).reshape(2, 2)

    def ball(self) -> np.ndarray:
        """(2,) ball centre, px."""
        return np.array(self.state[BALL])

    def joint_positions(self) -> np.ndarray:
        """(n_links, 2) position of each link's joint (its body origin), px, read from pymunk."""
        return np.array([b.position for b in self.links])

    def joint_drift(self) -> float:
        """Largest distance between a link's end and the next link's joint, px."""
        ends = self.link_positions()[:-1]
        joints = self.joint_positions()[1:]
        first = float(np.hypot(*self.links[0].position))  # base pivot
        return max(first, float(np.max(np.hypot(*(ends - joints).T))))


def scene_from_start(config: EnvConfig, start: StartState, space: pymunk.Space | None = None) -> Scene:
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

"""The ``planner`` agent: a privileged planner meant as the benchmark's ceiling.

It reads the true state (the dict observation of an env without sensor noise) and knows the
world's rules: the free tool and ball move at constant speed and bounce elastically off the
walls, the tool sticks to the hand at the pose of contact, and every joint turns at most
``max_joint_speed`` rad per step. Each step it picks a target *configuration* of the arm
(all four joint angles) and moves every joint straight toward it, as fast as the limit
allows (:func:`~toolreach_env.benchmark.policy.scale_to_action`, shared with the oracle):

1. Before the grasp (:mod:`baselines.grasp_plan`): the earliest meeting of hand and tool
   origin, predicted from the tool's true velocity with its bounces, in a configuration
   whose last link points along the tool (or within ``max_grip`` of it): the grip is not
   reversed, so the tool extends the arm. The hand waits a little behind the meeting point
   on that line and closes in along it, so that the origin meets it ahead of the hand (a
   tool moving forward along its own axis is met head-on instead); a hand that would touch
   the origin with the last link turned away backs off. The meeting is re-planned every few
   steps, and a plan still on schedule is kept. A reversed grip is planned only when nothing
   else meets the tool ``reversed_penalty`` steps as soon.
2. Once the tool is held: the configuration that puts the tool tip on the ball's position
   one step ahead (its true velocity and bounces), nearest in time to the present one;
   beyond the arm's reach, the arm stretched toward the ball (the nearest the tip can get).

Configurations come from closed-form inverse kinematics over samples of the arm's two
redundant angles (:mod:`baselines.arm_ik`), so there is no Jacobian to get stuck at a
singularity, and there is no patience limit: the planner waits for a moving tool as long as
it takes. The ``oracle`` (:mod:`baselines.oracle`) stays as it is, so that its committed
results reproduce.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from baselines.arm_ik import joint_changes, solve_configurations, stretched_toward
from baselines.grasp_plan import GraspProblem, plan_grasps, subset
from baselines.prediction import fold, predict_positions, tool_bounds
from toolreach_env.benchmark.agents import describe
from toolreach_env.benchmark.policy import scale_to_action
from toolreach_env.conditions import DEFAULT_GEOMETRY, MAX_EPISODE_STEPS
from toolreach_env.config import check_int, check_non_negative, check_positive
from toolreach_env.planar import wrap_angle

__all__ = ["PlannerConfig", "PlannerPolicy", "make_policy"]


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of the planner.

    Attributes:
        gain: fraction of the configuration error asked for per step (1: dead-beat).
        max_grip: largest grip angle planned, degrees (< 90: not reversed). Larger ones, up
            to 180, only as ``reversed_penalty`` says (e.g. a static tool pointing at the base
            from the edge of the arm's reach, which no other grip reaches).
        grip_step: spacing of the planned grip angles, degrees (0, +-step, ... up to max_grip).
        grip_weight: steps of a later meeting worth one radian less grip angle, when the ball
            moves (the tool in line with the arm reaches farthest).
        grip_weight_static_ball: the same when the ball is at rest (within reach anyway).
        speed_margin: fraction of the joint speed the meeting plan counts on, in (0, 1].
        reversed_penalty: steps sooner a reversed grip must meet the tool to be planned
            instead of one that is not reversed.
        replan_every: steps between re-plans of the meeting (more while it is far off).
        third_samples: sampled directions of link 3 per planned configuration.
        horizon: latest meeting searched, steps ahead.

    Raises:
        ValueError: a value out of its range, naming it and the accepted values.
    """

    gain: float = 1.0
    max_grip: float = 80.0
    grip_step: float = 10.0
    grip_weight: float = 30.0
    grip_weight_static_ball: float = 8.0
    speed_margin: float = 0.9
    reversed_penalty: int = 300
    replan_every: int = 5
    third_samples: int = 18
    horizon: int = MAX_EPISODE_STEPS

    def __post_init__(self) -> None:
        check_positive("gain", self.gain)
        if not 0.0 <= check_non_negative("max_grip", self.max_grip) < 90.0:
            raise ValueError(f"max_grip={self.max_grip!r} is invalid: expected a float in [0, 90) degrees")
        check_positive("grip_step", self.grip_step)
        check_non_negative("grip_weight", self.grip_weight)
        check_non_negative("grip_weight_static_ball", self.grip_weight_static_ball)
        if not 0.0 < check_positive("speed_margin", self.speed_margin) <= 1.0:
            raise ValueError(f"speed_margin={self.speed_margin!r} is invalid: expected a float in (0, 1]")
        check_int("reversed_penalty", self.reversed_penalty, 0, 100_000)
        check_int("replan_every", self.replan_every, 1, 10_000)
        check_int("third_samples", self.third_samples, 4, 360)
        check_int("horizon", self.horizon, 1, 100_000)

    def grip_angles(self) -> np.ndarray:
        """``(G,)`` planned grip angles, rad: 0 first, then +-grip_step, ... up to max_grip."""
        return _symmetric(0.0, self.max_grip, self.grip_step)

    def reversed_grip_angles(self) -> np.ndarray:
        """``(G,)`` the grip angles beyond ``max_grip``, rad: the last resort, up to 180 degrees."""
        return _symmetric(self.max_grip, 180.0, self.grip_step)


def _symmetric(low: float, high: float, step: float) -> np.ndarray:
    """Angles in (low, high] degrees at ``step`` from 0, both signs (0 itself when ``low`` is 0), rad."""
    steps = np.arange(0.0, high + 1e-9, step)
    steps = steps[(steps > low + 1e-9) & (steps < 180.0 - 1e-9)]
    both: list[np.ndarray] = [np.zeros(1)] if low == 0.0 else []
    both.append(np.ravel(np.stack([steps, -steps], 1)))
    if high >= 180.0:
        both.append(np.full(1, 180.0))
    angles: np.ndarray = np.deg2rad(np.concatenate(both))
    return angles


@dataclass(frozen=True)
class _Observed:
    """The parts of the dict observation the planner reads, in float64 (``B`` envs)."""

    joints: np.ndarray  # (B, 4) relative joint angles, rad
    links: np.ndarray  # (B, 4, 2) link ends, px
    tool: np.ndarray  # (B, 2, 2) origin and tip, px
    tool_velocity: np.ndarray  # (B, 2) px/step
    ball: np.ndarray  # (B, 2) px
    ball_velocity: np.ndarray  # (B, 2) px/step
    held: np.ndarray  # (B,) bool

    @classmethod
    def of(cls, obs: Mapping[str, np.ndarray]) -> _Observed:
        def f64(key: str) -> np.ndarray:
            return np.asarray(obs[key], dtype=np.float64)

        held = np.asarray(obs["touch"])[:, 0] > 0.5
        return cls(
            f64("joint_angles"), f64("link_positions"), f64("tool"), f64("tool_velocity"),
            f64("ball"), f64("ball_velocity"), held,
        )  # fmt: skip

    def rows(self, mask: np.ndarray) -> _Observed:
        """The envs of ``mask`` only."""
        return _Observed(*(getattr(self, name)[mask] for name in self.__dataclass_fields__))


def _nearest(
    current: np.ndarray, configs: np.ndarray, valid: np.ndarray, speed: float
) -> tuple[np.ndarray, np.ndarray]:
    """The valid configuration of least time from ``current`` (ties: least total motion) and whether one exists."""
    change = joint_changes(current, configs)
    cost = np.where(valid, change.max(axis=-1) + 0.1 * change.sum(axis=-1), np.inf) / speed
    best = np.argmin(cost, axis=1)
    rows = np.arange(current.shape[0])
    return configs[rows, best], np.isfinite(cost[rows, best])


def _grid(centre_a: np.ndarray, centre_b: np.ndarray, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(B, n^2)`` pairs of directions around ``(centre_a, centre_b)`` ``(B,)`` at ``offsets`` ``(n,)``."""
    da, db = np.meshgrid(offsets, offsets, indexing="ij")
    return centre_a[:, None] + da.ravel()[None], centre_b[:, None] + db.ravel()[None]


# rad: the sampled directions near the present ones, fine near zero (small corrections
# near the edge of links 1 and 2's reach, where a coarse step makes the arm chatter)
_LOCAL = np.array([-0.3, -0.1, -0.03, -0.01, 0.0, 0.01, 0.03, 0.1, 0.3])
_ANCHOR = np.array([-0.05, 0.0, 0.05])  # rad: near the straight line to the target
_GLOBAL = np.linspace(-math.pi, math.pi, 8, endpoint=False)  # rad: all round
_GLOBAL_EVERY = 8  # steps between searches all round while a nearby solution exists
_NEAR = 50.0  # px: a tip this near the ball follows it through the nearby solutions
_STANDOFF = 40.0  # px behind the tool origin, on the last link's line, the hand waits at
_APPROACH_STEP = 12.0  # px per step the hand then closes in
_ON_LINE = 8.0  # px: a hand this near its aim point is on the line of approach
_FORWARD = 2.0  # px/step along its own axis: a tool this fast forward is met head-on, not from behind
_DODGE = 40.0  # px: a hand this near an origin it would grasp reversed backs off this far
_SWITCH = 10.0  # steps a new meeting plan must gain over one still on schedule


def _pairs(spec: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """The direction pairs of several :func:`_grid` s side by side, ``(B, K)`` each."""
    grids = [_grid(a, b, offsets) for a, b, offsets in spec]
    return np.concatenate([g[0] for g in grids], 1), np.concatenate([g[1] for g in grids], 1)


def _faster(current: np.ndarray, first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """``(B,)`` whether configuration ``first`` is reached sooner than ``second`` from ``current``."""
    a = joint_changes(current, first[:, None, :])[:, 0]
    b = joint_changes(current, second[:, None, :])[:, 0]
    faster: np.ndarray = a.max(axis=-1) + 0.1 * a.sum(axis=-1) < b.max(axis=-1) + 0.1 * b.sum(axis=-1)
    return faster


class PlannerPolicy:
    """The privileged planner for a batch of ToolReach envs (``obs_mode="dict"``).

    Args:
        batch_size: number of envs acted for at once.
        lengths: ``(4,)`` link lengths, px.
        half_width: the arena's half side, px.
        ball_radius: px.
        max_joint_speed: rad per step at action 1.
        config: the planner's settings.
    """

    obs_mode = "dict"

    def __init__(
        self,
        batch_size: int,
        lengths: np.ndarray,
        half_width: float,
        ball_radius: float,
        max_joint_speed: float,
        config: PlannerConfig | None = None,
    ) -> None:
        self.batch_size = check_int("batch_size", batch_size, 1, 10**6)
        self.lengths = np.asarray(lengths, dtype=np.float64)
        self.half_width = float(half_width)
        self.ball_radius = float(ball_radius)
        self.max_joint_speed = float(max_joint_speed)
        self.config = config or PlannerConfig()
        self._grips = self.config.grip_angles()
        self._reversed_grips = self.config.reversed_grip_angles()
        self._thirds = np.linspace(-math.pi, math.pi, self.config.third_samples, endpoint=False)
        self._start(batch_size)

    def _start(self, batch: int) -> None:
        self._t = 0
        self._meet = np.full(batch, np.inf)  # step of the planned meeting with the tool origin
        self._planned_at = np.full(batch, -np.inf)
        self._last_direction = np.zeros(batch)  # the last link's direction at the meeting, rad
        self._gap = np.full(batch, _STANDOFF)  # px: how far behind the origin the hand aims
        self._on_schedule = np.zeros(batch, dtype=bool)  # the hand can be at the meeting in time

    def reset(self, obs: Mapping[str, np.ndarray]) -> None:
        """Start a new batch of trials (forget every plan)."""
        self._start(len(obs["touch"]))

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """``(B, 4)`` actions from the batched dict observation."""
        seen = _Observed.of(obs)
        target = seen.joints.copy()
        free = ~seen.held
        if free.any():
            target[free] = self._grasp_targets(seen.rows(free), free)
        if seen.held.any():
            target[seen.held] = self._track_targets(seen.rows(seen.held))
        self._t += 1
        dtheta = self.config.gain * wrap_angle(target - seen.joints)
        return scale_to_action(dtheta, self.max_joint_speed)

    def _grasp_targets(self, seen: _Observed, mask: np.ndarray) -> np.ndarray:
        """``(R, 4)`` target configurations of the envs ``mask`` whose tool is not held yet."""
        rows = np.flatnonzero(mask)
        origin, axis = seen.tool[:, 0], seen.tool[:, 1] - seen.tool[:, 0]
        low, high = tool_bounds(axis, self.half_width)
        direction = np.arctan2(axis[:, 1], axis[:, 0])
        # re-plan every few steps, less often while the meeting is far off
        interval = np.clip((self._meet[rows] - self._t) / 4.0, self.config.replan_every, 50.0)
        at_rest = ~np.any(seen.tool_velocity, axis=1) & np.isfinite(self._meet[rows])
        # a tool at rest: one plan; none while the hand closes in
        due = ((self._t - self._planned_at[rows]) >= interval) & ~at_rest & (self._gap[rows] >= _STANDOFF)
        if due.any():
            cfg = self.config
            weight = np.where(
                np.any(seen.ball_velocity[due], axis=1), cfg.grip_weight, cfg.grip_weight_static_ball
            )
            forward = (seen.tool_velocity[due] * axis[due]).sum(axis=1) > _FORWARD * np.hypot(*axis[due].T)
            self._plan(rows[due], weight, GraspProblem(
                seen.joints[due], origin[due], seen.tool_velocity[due], low[due], high[due],
                direction[due], self.lengths, self.max_joint_speed, np.where(forward, 0.0, _STANDOFF),
            ))  # fmt: skip
        remaining = np.maximum(self._meet[rows] - self._t, 1.0)
        remaining = np.where(np.isfinite(remaining), remaining, 1.0)
        meeting = predict_positions(origin, seen.tool_velocity, remaining[:, None], low, high)[:, 0]
        soon = predict_positions(origin, seen.tool_velocity, np.ones((rows.size, 1)), low, high)[:, 0]
        point = self._approach_point(seen, rows, meeting, soon, remaining <= 1.0)
        best, found = self._hand_configurations(seen, rows, point, self._last_direction[rows])
        dodge = self._dodge(seen, rows, soon, direction)
        if not found.all():  # no room behind the origin: straight to it
            direct, found_direct = self._hand_configurations(seen, rows, meeting, self._last_direction[rows])
            best = np.where(found[:, None], best, direct)
            found |= found_direct
        needed = joint_changes(seen.joints, best[:, None, :])[:, 0].max(axis=1) / self.max_joint_speed
        self._on_schedule[rows] = found & (needed <= np.maximum(self._meet[rows] - self._t, 1.0) + 2.0)
        fallback = stretched_toward(point, np.zeros(rows.size))
        chosen: np.ndarray = np.where(found[:, None], best, fallback)
        return np.where(np.isnan(dodge), chosen, dodge)

    def _dodge(
        self,
        seen: _Observed,
        rows: np.ndarray,
        soon: np.ndarray,
        tool_direction: np.ndarray,
    ) -> np.ndarray:
        """``(R, 4)`` a configuration taking the hand away from an origin it would grasp reversed, else NaN.

        The tool sticks wherever the hand touches its origin: a hand passing near the origin
        with the last link turned away from the tool (by more than 90 degrees), when the plan
        is a grip that is not reversed, backs off along the line from the origin instead,
        keeping the last link's direction.
        """
        hand = seen.links[:, 3]
        away = hand - soon
        distance = np.hypot(away[:, 0], away[:, 1])
        last = np.cumsum(seen.joints, axis=1)[:, 3]
        planned = np.abs(wrap_angle(tool_direction - self._last_direction[rows])) <= 0.5 * math.pi
        danger = (distance < _DODGE) & (np.abs(wrap_angle(tool_direction - last)) > 0.5 * math.pi) & planned
        dodge = np.full((rows.size, 4), np.nan)
        if danger.any():
            step = away[danger] / np.maximum(distance[danger], 1e-9)[:, None]
            point = hand[danger] + _DODGE * step
            configs, ok = self._hand_configurations(seen.rows(danger), rows[danger], point, last[danger])
            dodge[np.flatnonzero(danger)[ok]] = configs[ok]
        return dodge

    def _approach_point(
        self, seen: _Observed, rows: np.ndarray, meeting: np.ndarray, soon: np.ndarray, late: np.ndarray
    ) -> np.ndarray:
        """``(R, 2)`` where the hand goes: behind the tool origin on the last link's line, then along it.

        The hand waits :data:`_STANDOFF` px behind the origin's meeting point, the last link
        pointing at it; once there (the origin arriving), it closes in along that line
        :data:`_APPROACH_STEP` px per step, so that the origin meets the hand ahead of it: the
        held tool then lengthens the arm by nearly the grasp radius. A tool moving forward
        along its own axis would outrun a hand behind it: the hand waits on the meeting point
        itself, and once the meeting is due, aims at the origin.
        """
        direction = self._last_direction[rows]
        unit = np.stack([np.cos(direction), np.sin(direction)], 1)
        relative = seen.links[:, 3] - seen.tool[:, 0]
        behind = -(relative * unit).sum(axis=1)  # px behind the origin along the line
        across = np.abs(relative[:, 0] * unit[:, 1] - relative[:, 1] * unit[:, 0])
        turned = np.abs(wrap_angle(np.cumsum(seen.joints, axis=1)[:, 3] - direction))
        speed = np.hypot(*seen.tool_velocity.T)
        on_line = (
            (across < _ON_LINE + speed) & (behind > -5.0) & (behind < _STANDOFF + _ON_LINE) & (turned < 0.15)
        )
        gap = self._gap[rows]
        closer = np.maximum(np.minimum(gap, behind) - _APPROACH_STEP, -5.0)
        gap = np.where(on_line, closer, np.where(across > 3 * _ON_LINE, _STANDOFF, gap))
        self._gap[rows] = gap
        forward = (seen.tool_velocity * unit).sum(axis=1) > _FORWARD
        gap = np.where(forward, 0.0, gap)
        approaching = np.where(forward, late, gap < _STANDOFF)
        aim: np.ndarray = np.where(approaching[:, None], soon, meeting) - gap[:, None] * unit
        return aim

    def _hand_configurations(
        self, seen: _Observed, rows: np.ndarray, point: np.ndarray, direction: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The nearest configurations with the hand on ``point`` ``(R, 2)`` and the last link at ``direction`` ``(R,)``."""
        third = np.cumsum(seen.joints, axis=1)[:, 2]
        thirds = np.concatenate(
            [np.broadcast_to(self._thirds, (rows.size, self._thirds.size)), third[:, None] + _LOCAL[None]], 1
        )
        last = np.broadcast_to(direction[:, None], thirds.shape)
        configs, valid = solve_configurations(
            point, last, thirds, self.lengths, np.full(rows.size, self.lengths[3]), np.zeros(rows.size)
        )
        return _nearest(seen.joints, configs, valid, self.max_joint_speed)

    def _plan(self, rows: np.ndarray, weight: np.ndarray, problem: GraspProblem) -> None:
        """Plan the meeting of the envs ``rows`` anew (:func:`~baselines.grasp_plan.plan_grasps`).

        Grips that are not reversed come first; a reversed one only if it meets the tool
        ``reversed_penalty`` steps sooner (or nothing else meets it). A plan still on
        schedule is kept unless the new one is better by :data:`_SWITCH` steps: switching the
        grip while the hand waits for the tool would lose the meeting.
        """
        cfg = self.config
        penalty = float(cfg.reversed_penalty)
        grip = np.abs(wrap_angle(problem.tool_direction - self._last_direction[rows]))
        kept = self._meet[rows] - self._t + weight * grip + penalty * (grip > 0.5 * math.pi)
        incumbent = np.where(self._on_schedule[rows], kept, np.inf)
        search = functools.partial(
            plan_grasps, thirds=self._thirds, speed_margin=cfg.speed_margin, horizon=cfg.horizon
        )
        plan = search(problem, grips=self._grips, grip_weight=weight)
        tau, direction, score = plan.tau.copy(), plan.last_direction.copy(), plan.score.copy()
        late = ~(tau <= penalty) & (self._reversed_grips.size > 0)
        if late.any():
            # a reversed grip shortens the arm the more the farther it turns: always weigh it fully
            heavy = np.maximum(weight[late], cfg.grip_weight)
            other = search(subset(problem, late), grips=self._reversed_grips, grip_weight=heavy)
            sooner = other.score + penalty < score[late]
            where = np.flatnonzero(late)[sooner]
            tau[where], direction[where] = other.tau[sooner], other.last_direction[sooner]
            score[where] = other.score[sooner] + penalty
        better = score + _SWITCH < incumbent
        self._meet[rows[better]] = self._t + tau[better]
        self._last_direction[rows[better]] = direction[better]
        self._planned_at[rows] = self._t

    def _track_targets(self, seen: _Observed) -> np.ndarray:
        """``(R, 4)`` target configurations of envs holding the tool: its tip on the ball one step ahead."""
        wrist, hand, tip = seen.links[:, 2], seen.links[:, 3], seen.tool[:, 1]
        last = np.arctan2(hand[:, 1] - wrist[:, 1], hand[:, 0] - wrist[:, 0])
        segment = tip - wrist  # the rigid end segment: last link and tool together
        end_length = np.hypot(segment[:, 0], segment[:, 1])
        end_direction = np.arctan2(segment[:, 1], segment[:, 0])
        end_offset = wrap_angle(end_direction - last)
        edge = self.half_width - self.ball_radius
        ball = fold(seen.ball + seen.ball_velocity, -edge, edge)
        toward = np.arctan2(ball[:, 1], ball[:, 0])
        third = np.cumsum(seen.joints, axis=1)[:, 2]
        ends, thirds = _pairs([(end_direction, third, _LOCAL), (toward, toward, _ANCHOR)])
        configs, valid = solve_configurations(ball, ends, thirds, self.lengths, end_length, end_offset)
        best, found = _nearest(seen.joints, configs, valid, self.max_joint_speed)
        # all round too: now and then, while the tip is still far off, and wherever no nearby solution exists
        far = np.hypot(*(tip - ball).T) > _NEAR
        wide = ~found | far if self._t % _GLOBAL_EVERY else np.ones_like(found)
        if wide.any():
            zero = np.zeros(int(wide.sum()))
            ends, thirds = _pairs([(zero, zero, _GLOBAL)])
            configs, valid = solve_configurations(
                ball[wide], ends, thirds, self.lengths, end_length[wide], end_offset[wide]
            )
            others, found_wide = _nearest(seen.joints[wide], configs, valid, self.max_joint_speed)
            pick = found_wide & (~found[wide] | _faster(seen.joints[wide], others, best[wide]))
            best[np.flatnonzero(wide)[pick]] = others[pick]
            found[wide] |= found_wide
        reach = self.lengths[:3].sum() + end_length
        inside = found & (np.hypot(ball[:, 0], ball[:, 1]) < reach - 1.0)
        chosen: np.ndarray = np.where(inside[:, None], best, stretched_toward(ball, end_offset))
        return chosen


@describe(
    options=PlannerConfig,
    # every module whose code the planner's actions depend on (hashed into each run's configuration)
    sources=("baselines.planner", "baselines.grasp_plan", "baselines.arm_ik", "baselines.prediction"),
)
def make_policy(batch_size: int, env_kwargs: Mapping[str, Any], **options: Any) -> PlannerPolicy:
    """Registry factory of the ``planner`` agent; ``options`` override :class:`PlannerConfig`.

    Raises:
        ValueError: a bad option (naming it), or ``joint_limits`` in ``env_kwargs`` (the
            planner turns every joint freely).
    """
    config = PlannerConfig(**options)
    if env_kwargs.get("joint_limits") is not None:
        raise ValueError(
            f"joint_limits={env_kwargs['joint_limits']!r} is not supported by the planner: expected None"
            " (it turns every joint freely)"
        )
    geometry = DEFAULT_GEOMETRY
    return PlannerPolicy(
        batch_size,
        np.asarray(env_kwargs.get("link_lengths", geometry.link_lengths), dtype=np.float64),
        float(env_kwargs.get("arena_size", geometry.arena_size)) / 2.0,
        float(env_kwargs.get("ball_radius", geometry.ball_radius)),
        float(env_kwargs.get("max_joint_speed", geometry.max_joint_speed)),
        config,
    )

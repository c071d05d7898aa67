"""Planning the grasp: when and in which arm configuration the hand meets the tool's origin.

The tool sticks to the hand at the relative pose of the moment of contact, so the grip is
the last link's direction at contact. A grip that is not reversed lets the tool extend the
last link: the planner asks for the last link to point along the tool (grip angle 0) or
within a few offsets of it, never past 90 degrees. For each candidate meeting time ``tau``
(env steps from now) the tool's origin will be at its predicted position (bounces
included, :mod:`baselines.prediction`); every sampled configuration with the hand there and
the last link at a candidate grip (:mod:`baselines.arm_ik`) is feasible if the arm can move
into it in ``tau`` steps at ``speed_margin`` x its joint speed. The plan is the feasible
candidate of least ``tau + grip_weight x |grip angle|``: the earliest meeting, traded
against the grip's quality.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from baselines.arm_ik import chebyshev_steps, solve_configurations
from baselines.prediction import predict_positions

__all__ = ["GraspPlan", "GraspProblem", "meeting_times", "plan_grasps", "subset"]


def meeting_times(horizon: int) -> np.ndarray:
    """Candidate meeting times, steps: every step at first, sparser later (up to ``horizon``)."""
    parts = [
        np.arange(1, 41),
        np.arange(42, 121, 2),
        np.arange(124, 301, 4),
        np.arange(310, horizon + 10, 10),
    ]
    times: np.ndarray = np.concatenate(parts).astype(np.float64)
    return times[times <= max(horizon, 1)]


@dataclass(frozen=True)
class GraspProblem:
    """What a grasp plan starts from, for ``B`` envs.

    Attributes:
        joints: ``(B, 4)`` relative joint angles now, rad.
        origin, velocity: ``(B, 2)`` the tool origin now (px) and its velocity (px/step).
        low, high: ``(B, 2)`` bounds of the origin on each axis (its bounces).
        tool_direction: ``(B,)`` absolute direction origin to tip, rad.
        lengths: ``(4,)`` link lengths, px.
        max_joint_speed: rad per step.
        standoff: ``(B,)`` px behind the origin, on the last link's line, where the hand is to
            be at the meeting time (it closes in from there).
    """

    joints: np.ndarray
    origin: np.ndarray
    velocity: np.ndarray
    low: np.ndarray
    high: np.ndarray
    tool_direction: np.ndarray
    lengths: np.ndarray
    max_joint_speed: float
    standoff: np.ndarray


@dataclass(frozen=True)
class GraspPlan:
    """The chosen meeting per env: ``tau`` steps from now (inf: none found), the last link's direction ``(B,)`` rad.

    ``score`` is ``tau + grip_weight x |grip angle|`` (steps), what the plan minimised.
    """

    tau: np.ndarray
    last_direction: np.ndarray
    score: np.ndarray


def _candidates(
    problem: GraspProblem, times: np.ndarray, grips: np.ndarray, thirds: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Steps needed and validity ``(B, C, G, 2S)`` of every candidate for meeting times ``times`` ``(B, C)``."""
    b, c = times.shape
    g, s = grips.size, thirds.size
    where = predict_positions(problem.origin, problem.velocity, times, problem.low, problem.high)
    last = problem.tool_direction[:, None, None] - grips[None, None, :]  # (B, 1, G)
    behind = problem.standoff[:, None, None, None] * np.stack([np.cos(last), np.sin(last)], -1)
    target = np.broadcast_to((where[:, :, None, :] - behind)[:, :, :, None, :], (b, c, g, s, 2)).reshape(
        b, -1, 2
    )
    last = np.broadcast_to(last[..., None], (b, c, g, s)).reshape(b, -1)
    third = np.broadcast_to(thirds[None, None, None, :], (b, c, g, s)).reshape(b, -1)
    lengths = problem.lengths
    configs, valid = solve_configurations(target, last, third, lengths, np.full(b, lengths[3]), np.zeros(b))
    steps = chebyshev_steps(problem.joints, configs, problem.max_joint_speed)
    shape = (b, 2, c, g, s)  # the solver puts the two elbow branches first
    steps = np.moveaxis(steps.reshape(shape), 1, -2).reshape(b, c, g, 2 * s)
    valid = np.moveaxis(valid.reshape(shape), 1, -2).reshape(b, c, g, 2 * s)
    return steps, valid


def _reachable_times(problem: GraspProblem, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """Per env, the meeting times at which the origin is within the hand's reach, earliest first.

    Returns ``(B, T)`` times (the reachable ones first, in order) and their count ``(B,)``.
    """
    times = meeting_times(horizon)
    where = predict_positions(problem.origin, problem.velocity, times, problem.low, problem.high)
    reachable = np.hypot(where[..., 0], where[..., 1]) <= problem.lengths.sum() - 0.5
    order = np.argsort(~reachable, axis=1, kind="stable")
    return times[order], reachable.sum(axis=1)


def plan_grasps(
    problem: GraspProblem,
    *,
    grips: np.ndarray,
    thirds: np.ndarray,
    grip_weight: np.ndarray,
    speed_margin: float,
    horizon: int,
    chunk: int = 16,
) -> GraspPlan:
    """The earliest good meeting of hand and tool origin for every env (:class:`GraspPlan`).

    Each env's meeting times with its origin in reach are searched chunk by chunk, earliest
    first; once an env has a feasible one, one more chunk is searched (a better grip a little
    later may win) and the env is done. ``grips`` ``(G,)`` are the grip angles tried (rad),
    ``thirds`` ``(S,)`` the sampled directions of link 3, ``grip_weight`` ``(B,)`` the steps
    each env trades for a radian of grip angle.
    """
    b = problem.joints.shape[0]
    best, tau = np.full(b, np.inf), np.full(b, np.inf)
    direction = problem.tool_direction.copy()
    extra = np.zeros(b, dtype=np.int64)
    times, counts = _reachable_times(problem, horizon)
    for start in range(0, times.shape[1], chunk):
        open_ = (extra < 2) & (counts > start)
        if not open_.any():
            break
        rows = np.flatnonzero(open_)
        block = times[rows, start : start + chunk]
        steps, valid = _candidates(subset(problem, rows), block, grips, thirds)
        in_reach = (start + np.arange(block.shape[1]))[None, :] < counts[rows, None]
        feasible = valid & (steps <= speed_margin * block[:, :, None, None]) & in_reach[:, :, None, None]
        score = (
            block[:, :, None, None] + grip_weight[rows, None, None, None] * np.abs(grips)[None, None, :, None]
        )
        score = np.where(feasible, score, np.inf).reshape(rows.size, -1)
        flat = np.argmin(score, axis=1)
        found = score[np.arange(rows.size), flat]
        better = found < best[rows]
        c_index, g_index, _ = np.unravel_index(flat, (block.shape[1], grips.size, 2 * thirds.size))
        chosen = rows[better]
        best[chosen] = found[better]
        tau[chosen] = block[better, c_index[better]]
        direction[chosen] = problem.tool_direction[chosen] - grips[g_index[better]]
        extra[rows] += np.isfinite(best[rows]).astype(np.int64)
    return GraspPlan(tau, direction, best)


def subset(problem: GraspProblem, rows: np.ndarray) -> GraspProblem:
    """The problem of the envs ``rows`` (a mask or indices) only."""
    return GraspProblem(
        problem.joints[rows],
        problem.origin[rows],
        problem.velocity[rows],
        problem.low[rows],
        problem.high[rows],
        problem.tool_direction[rows],
        problem.lengths,
        problem.max_joint_speed,
        problem.standoff[rows],
    )

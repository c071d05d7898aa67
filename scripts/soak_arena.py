"""Soak the arena rule: nothing the physics moves ever gets outside the walls.

    python scripts/soak_arena.py                        # 10^6 env steps, writes results/soak_arena.json
    python scripts/soak_arena.py --steps 20000 --out /tmp/soak.json

It soaks the world of the ``-v1`` ids, where the walls stop a held tool
(``held_tool_walls=True``; in the ``-v0`` world a held tool passes through them by design).
Batched scenes (:class:`toolreach_env.vector.BatchedScenes`, which step every sub-env the way
the single env does) run in each of eight configurations: ``grasp_radius`` at its default
(15 px) and at its maximum (60 px), ``max_joint_speed`` at its default (0.05 rad/step) and
at its maximum (0.5 rad/step), without and with joint limits, all in the smallest arena the
default arm accepts (1300 px, the default). Every episode moves the ball at full speed
(20 px/step) and either starts the tool in the hand's grasp at 0.999 x ``grasp_radius``
(a grasp at the edge of the radius; half of these with the tool pointing along the last
link, where a held tool reaches farthest) or sends it across the arena at full speed.
Actions come in stretches of 10-100 steps: held full-speed commands (every joint at +-1:
sweeps and full-force pushes into the walls), a stretch of the arm towards a wall, or
uniform noise. After every step it checks that the arm's joints and link ends, the tool's
two ends and its point nearest the hand (held or free) and the ball's whole disc are inside
the arena, and keeps the largest excursion beyond each wall.

Prints a table per configuration and exits 1 if any check failed; writes the table as JSON
(atomically). The numbers in docs/safety.md come from one run of this script.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from toolreach_env.benchmark import files  # noqa: E402
from toolreach_env.benchmark.progress import progress  # noqa: E402
from toolreach_env.conditions import MAX_SPEED  # noqa: E402
from toolreach_env.config import EnvConfig  # noqa: E402
from toolreach_env.layout import MIN_HAND_CLEARANCE, StartState  # noqa: E402
from toolreach_env.physics import BALL, HAND, LINK_ENDS, TOOL_POINTS  # noqa: E402
from toolreach_env.planar import forward_kinematics  # noqa: E402
from toolreach_env.vector import BatchedScenes  # noqa: E402

TOLERANCE = 1e-6
"""px: an excursion up to this is rounding, not a wall crossing."""
WALLS = ("left", "right", "bottom", "top")
PARTS = ("arm", "held tool", "free tool", "ball")
EDGE = 0.999
"""Fraction of ``grasp_radius`` at which an edge-grasp episode puts the tool's origin."""


@dataclass(frozen=True)
class Setting:
    """One configuration of the soak."""

    grasp_radius: float
    max_joint_speed: float
    joint_limits: bool

    @property
    def name(self) -> str:
        limits = "limits" if self.joint_limits else "no limits"
        return f"grasp {self.grasp_radius:g} px, {self.max_joint_speed:g} rad/step, {limits}"

    def config(self) -> EnvConfig:
        limits = ((-150.0, 150.0),) * 4 if self.joint_limits else None
        return EnvConfig(
            condition="moving_both",
            grasp_radius=self.grasp_radius,
            max_joint_speed=self.max_joint_speed,
            joint_limits=limits,
            held_tool_walls=True,
        )


SETTINGS = tuple(
    Setting(radius, speed, limits)
    for radius in (15.0, MIN_HAND_CLEARANCE)
    for speed in (0.05, 0.5)
    for limits in (False, True)
)
"""Default and largest ``grasp_radius`` x default and largest joint speed x joint limits or none."""


def excursions(state: np.ndarray, grasped: np.ndarray, half: float, ball_radius: float) -> np.ndarray:
    """``(4 parts, 4 walls)`` px: how far each part of ``n`` scenes got beyond each wall (<= 0: inside).

    ``state`` is the ``(n, 26)`` scene states, ``grasped`` ``(n,)``; parts as :data:`PARTS`
    (the arm: its base, joints and hand; a tool: both ends and its point nearest the hand;
    the ball: its disc), walls as :data:`WALLS`.
    """
    n = len(state)
    ends = state[:, LINK_ENDS].reshape(n, 4, 2)
    arm = np.concatenate([np.zeros((n, 1, 2)), ends], axis=1)
    tool = state[:, TOOL_POINTS].reshape(n, 2, 2)
    hand = state[:, HAND]
    axis = tool[:, 1] - tool[:, 0]
    along = np.einsum("ij,ij->i", hand - tool[:, 0], axis) / np.maximum(
        np.einsum("ij,ij->i", axis, axis), 1e-12
    )
    nearest = tool[:, 0] + np.clip(along, 0.0, 1.0)[:, None] * axis
    tool = np.concatenate([tool, nearest[:, None]], axis=1)
    ball = state[:, BALL][:, None]
    out = np.full((len(PARTS), len(WALLS)), -np.inf)
    for p, (points, radius, rows) in enumerate(
        [
            (arm, 0.0, slice(None)),
            (tool, 0.0, grasped),
            (tool, 0.0, ~grasped),
            (ball, ball_radius, slice(None)),
        ]
    ):
        chosen = points[rows]
        if chosen.size == 0:
            continue
        # left: -x - half, right: x - half, bottom: -y - half, top: y - half (each widened by the radius)
        beyond = np.stack([-chosen[..., 0], chosen[..., 0], -chosen[..., 1], chosen[..., 1]], axis=-1)
        out[p] = beyond.max(axis=(0, 1)) + radius - half
    return out


def _inside(points: np.ndarray, half: float, margin: float) -> bool:
    return bool(np.all(np.abs(points) <= half - margin))


def _start(rng: np.random.Generator, config: EnvConfig, edge_grasp: bool) -> StartState:
    """An episode's start: the ball at full speed; the tool at the edge of the grasp or crossing at full speed."""
    half, r = config.half_width, config.grasp_radius
    lengths = np.asarray(config.link_lengths)
    limit = 150.0 if config.joint_limits is not None else 180.0
    while True:
        angles = rng.uniform(-math.radians(limit), math.radians(limit), size=4)
        hand = forward_kinematics(angles, lengths)[-1]
        last = float(np.sum(angles))
        if edge_grasp:
            direction = last if rng.random() < 0.5 else float(rng.uniform(-math.pi, math.pi))
            origin = hand + EDGE * r * np.array([math.cos(direction), math.sin(direction)])
            tool_angle = direction if rng.random() < 0.5 else float(rng.uniform(-math.pi, math.pi))
            speed = 0.0
        else:
            origin = rng.uniform(-half + 4.0, half - 4.0, size=2)
            tool_angle, speed = float(rng.uniform(-math.pi, math.pi)), MAX_SPEED
        tip = origin + config.tool_length * np.array([math.cos(tool_angle), math.sin(tool_angle)])
        if _inside(np.vstack([origin, tip]), half, 4.0) and (edge_grasp or np.hypot(*(origin - hand)) > r):
            break
    ball = rng.uniform(-half + config.ball_radius, half - config.ball_radius, size=2)
    return StartState(
        start_angles=angles,
        tool_pos=origin,
        tool_angle=tool_angle,
        tool_direction=float(rng.uniform(-math.pi, math.pi)),
        tool_speed=speed,
        ball_pos=ball,
        ball_direction=float(rng.uniform(-math.pi, math.pi)),
        ball_speed=MAX_SPEED,
    )


def _stretch(rng: np.random.Generator, state: np.ndarray) -> np.ndarray:
    """A stretch's action: full-speed commands, straightening the arm towards a wall, or noise."""
    kind = rng.integers(3)
    if kind == 0:
        return rng.choice([-1.0, 1.0], size=4)
    if kind == 1:  # relative angles towards 0 (a straight arm) at full speed, the base swinging
        relative = np.diff(np.concatenate([[0.0], state[:4]]))
        return np.concatenate([[rng.choice([-1.0, 1.0])], -np.sign(relative[1:])])
    return np.full(4, np.nan)  # noise, drawn every step


class _Soak:
    """One configuration's scenes, episodes, actions and running maxima."""

    def __init__(self, setting: Setting, n: int, rng: np.random.Generator) -> None:
        self.config = setting.config()
        self.rng, self.n = rng, n
        self.scenes = BatchedScenes(self.config, n)
        self.left = np.zeros(n, dtype=int)  # steps left in each episode
        self.hold = np.zeros(n, dtype=int)  # steps left in each stretch of actions
        self.actions = np.zeros((n, 4))
        self.grips: list[Any] = [None] * n  # each held tool's grip at its grasp
        self.stats: dict[str, Any] = {
            "setting": setting.name,
            "steps": 0,
            "episodes": 0,
            "grasps": 0,
            "largest_grasp_offset_px": 0.0,
            "largest_grip_slide_px": 0.0,
            "violations": 0,
            "max_excursion_px": {part: dict.fromkeys(WALLS, -math.inf) for part in PARTS},
        }
        for i in range(n):
            self._new_episode(i)
        self.scenes.refresh()

    def _new_episode(self, i: int) -> None:
        self._close_grip(i)
        self.scenes.replace(i, _start(self.rng, self.config, edge_grasp=bool(i % 2 == 0)))
        self.left[i] = int(self.rng.integers(200, 3001))
        self.hold[i] = 0
        self.stats["episodes"] += 1

    def _close_grip(self, i: int) -> None:
        """The grip's slide since the grasp, of an episode that ends."""
        if self.grips[i] is not None:
            (a, b), (c, d) = self.grips[i], self.scenes.scenes[i].tool_in_hand[0]
            slide = math.hypot(c - a, d - b)
            self.stats["largest_grip_slide_px"] = max(self.stats["largest_grip_slide_px"], slide)
        self.grips[i] = None

    def _act(self) -> np.ndarray:
        for i in np.flatnonzero(self.hold <= 0).tolist():
            self.actions[i] = _stretch(self.rng, self.scenes.state[i])
            self.hold[i] = int(self.rng.integers(10, 101))
        noise = np.isnan(self.actions[:, 0])
        action = np.where(noise[:, None], self.rng.uniform(-1.0, 1.0, size=(self.n, 4)), self.actions)
        return action * self.config.max_joint_speed

    def step(self) -> None:
        """One step of every scene, checked; episodes that end are replaced."""
        scenes = self.scenes
        before = scenes.grasped.copy()
        scenes.set_joint_velocities(self._act())
        scenes.step()
        self._check(before)
        self.hold -= 1
        self.left -= 1
        ended = np.flatnonzero(self.left <= 0).tolist()
        for i in ended:
            self._new_episode(i)
        if ended:
            scenes.refresh()
        self.stats["steps"] += self.n

    def _check(self, before: np.ndarray) -> None:
        scenes, stats = self.scenes, self.stats
        for i in np.flatnonzero(scenes.grasped & ~before).tolist():
            grip = scenes.scenes[i].tool_in_hand[0]
            self.grips[i] = (float(grip[0]), float(grip[1]))
            offset = math.hypot(grip[0] - self.config.link_lengths[-1], grip[1])
            stats["grasps"] += 1
            stats["largest_grasp_offset_px"] = max(stats["largest_grasp_offset_px"], offset)
        half, radius = self.config.half_width, self.config.ball_radius
        worst = excursions(scenes.state, scenes.grasped, half, radius)
        maxima = stats["max_excursion_px"]
        for p, part in enumerate(PARTS):
            for w, wall in enumerate(WALLS):
                maxima[part][wall] = max(maxima[part][wall], float(worst[p, w]))
        if worst.max() > TOLERANCE:  # count the scenes that crossed
            rows = [
                excursions(scenes.state[i : i + 1], scenes.grasped[i : i + 1], half, radius)
                for i in range(self.n)
            ]
            stats["violations"] += sum(float(r.max()) > TOLERANCE for r in rows)

    def finish(self) -> dict[str, Any]:
        for i in range(self.n):
            self._close_grip(i)
        return self.stats


def soak(total_steps: int, seed: int, batch: int = 50, show_progress: bool = True) -> list[dict[str, Any]]:
    """``total_steps`` env steps split evenly over :data:`SETTINGS`; per setting its counts and maxima."""
    rng = np.random.default_rng(seed)
    per_setting = max(1, total_steps // (len(SETTINGS) * batch))
    results = []
    with progress(per_setting * batch * len(SETTINGS), desc="soak arena", enabled=show_progress) as bar:
        for setting in SETTINGS:
            run = _Soak(setting, batch, rng)
            for _ in range(per_setting):
                run.step()
                bar.update(batch)
            results.append(run.finish())
    return results


def _table(results: list[dict[str, Any]]) -> str:
    lines = [
        "| configuration | steps | grasps | largest grasp offset (px) | largest grip slide (px) | "
        + " | ".join(f"max beyond {wall} (px)" for wall in WALLS)
        + " | violations |",
        "|---|---:|---:|---:|---:|" + "---:|" * len(WALLS) + "---:|",
    ]
    for s in results:
        beyond = [max(s["max_excursion_px"][part][wall] for part in PARTS) for wall in WALLS]
        lines.append(
            f"| {s['setting']} | {s['steps']} | {s['grasps']} | {s['largest_grasp_offset_px']:.2f} |"
            f" {s['largest_grip_slide_px']:.2g} | "
            + " | ".join(f"{b:.3g}" for b in beyond)
            + f" | {s['violations']} |"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(allow_abbrev=False, description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=1_000_000, help="env steps in all (default 10^6)")
    parser.add_argument("--seed", type=int, default=0, help="seed of everything drawn (default 0)")
    parser.add_argument("--batch", type=int, default=50, help="scenes stepped together (default 50)")
    parser.add_argument(
        "--out", type=Path, default=ROOT / "results" / "soak_arena.json", help="the JSON table"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress lines")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    results = soak(args.steps, args.seed, args.batch, not args.no_progress)
    wall = time.perf_counter() - start
    total = sum(s["steps"] for s in results)
    violations = sum(s["violations"] for s in results)
    print(_table(results))
    print(
        f"\n{total} steps in {wall:.0f} s: "
        + ("nothing outside the arena" if not violations else f"{violations} STEPS OUTSIDE THE ARENA")
    )
    files.write_json(
        args.out,
        {
            "steps": total,
            "seed": args.seed,
            "batch": args.batch,
            "tolerance_px": TOLERANCE,
            "wall_s": wall,
            "configurations": results,
        },
    )
    return 1 if violations else 0


if __name__ == "__main__":
    sys.exit(main())

"""Soak the env: many random steps in every condition, fast objects, sensor noise, checked each step.

    python scripts/soak.py                      # 10^6 env steps (a few minutes on one core)
    python scripts/soak.py --steps 20000        # a quick look
    python scripts/soak.py --json results/soak.json

Episodes run in all four conditions, round-robin, with the objects' speeds drawn uniformly
in [0, 20] px/step (the env's maximum), vision noise in [0, 5] px, proprioceptive noise in
[0, 0.05] rad, random start angles, dict and vector observations, a random arena between
the smallest the env accepts and 2000 px, and random episode lengths of 200-3000 steps.
Actions alternate between uniform noise and held full-speed commands (the arm swings the
tool at its fastest). After every step it checks

* no NaN or inf in the observation, the reward or the info distances;
* nothing outside the arena: the arm's joints, both tool points and the ball (its whole disc);
* the observation inside ``env.observation_space``.

It prints a table per condition and exits 1 if any check failed. Not a timed test: the
numbers in docs/safety.md come from one run of this script.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from toolreach_env.benchmark import files  # noqa: E402
from toolreach_env.conditions import CONDITIONS, DEFAULT_GEOMETRY, MAX_SPEED, moving  # noqa: E402
from toolreach_env.env import ToolReachEnv  # noqa: E402

TOLERANCE = 1e-6
"""px: slack of the arena check (float32 rounding is not a wall crossing)."""


def _finite(obs: object) -> bool:
    values = obs.values() if isinstance(obs, dict) else [obs]
    return all(bool(np.all(np.isfinite(v))) for v in values)


def _new_stats() -> dict[str, dict[str, float]]:
    return {
        c: {
            "steps": 0,
            "episodes": 0,
            "grasps": 0,
            "max_speed": 0.0,
            "max_vision_noise": 0.0,
            "nan": 0,
            "outside_arena": 0,
            "outside_space": 0,
            "min_wall_gap": math.inf,
        }
        for c in CONDITIONS
    }


def _random_env(rng: np.random.Generator, condition: str, episode: int, smallest: float) -> ToolReachEnv:
    """An env of ``condition`` with random speeds, noise and arena (vector observations every fifth episode)."""
    tool_moves, ball_moves = moving(condition)
    return ToolReachEnv(
        condition,
        tool_speed=float(rng.uniform(0, MAX_SPEED)) if tool_moves else None,
        ball_speed=float(rng.uniform(0, MAX_SPEED)) if ball_moves else None,
        vision_noise_std=float(rng.uniform(0, 5)),
        proprio_noise_std=float(rng.uniform(0, 0.05)),
        arena_size=float(rng.uniform(smallest, 2000.0)),
        start_angles="random",
        obs_mode="vector" if episode % 5 == 0 else "dict",
    )


def _check_step(env: ToolReachEnv, s: dict[str, float], obs: object, reward: float, info: dict) -> None:
    """Count this step's failures in ``s``: NaN or inf, anything outside the arena or the observation space."""
    half, radius = env.config.half_width, env.config.ball_radius
    scene = env.scene_state()
    points = np.vstack([scene["joints"], scene["tool"]])
    gap = min(half - float(np.abs(points).max()), half - radius - float(np.abs(scene["ball"]).max()))
    s["min_wall_gap"] = min(s["min_wall_gap"], gap)
    s["outside_arena"] += gap < -TOLERANCE
    s["nan"] += not (
        _finite(obs)
        and math.isfinite(reward)
        and math.isfinite(info["tip_to_ball"])
        and math.isfinite(info["hand_to_origin"])
    )
    s["outside_space"] += not env.observation_space.contains(obs)


def soak(total_steps: int, seed: int, smallest_arena: float | None = None) -> dict[str, dict[str, float]]:
    """Run ``total_steps`` env steps; return per-condition counts of steps, episodes and failures.

    Arenas are drawn in ``[smallest_arena, 2000]`` px (default: twice the reach, the
    smallest the env accepts).
    """
    rng = np.random.default_rng(seed)
    reach = sum(DEFAULT_GEOMETRY.link_lengths) + DEFAULT_GEOMETRY.tool_length
    smallest = 2 * reach if smallest_arena is None else smallest_arena
    stats = _new_stats()
    done, episode = 0, 0
    while done < total_steps:
        condition = CONDITIONS[episode % len(CONDITIONS)]
        episode += 1
        env = _random_env(rng, condition, episode, smallest)
        config = env.config
        length = min(int(rng.integers(200, 3001)), total_steps - done)
        env.reset(seed=int(rng.integers(2**31)))
        s = stats[condition]
        s["episodes"] += 1
        s["max_speed"] = max(s["max_speed"], config.tool_speed or 0.0, config.ball_speed or 0.0)
        s["max_vision_noise"] = max(s["max_vision_noise"], config.vision_noise_std)
        action = rng.uniform(-1, 1, size=4)
        grasped = False
        for t in range(length):
            if t % 50 == 0:  # hold a full-speed command for a while, or jitter
                action = rng.choice([-1.0, 1.0], size=4) if rng.random() < 0.5 else None
            obs, reward, _, _, info = env.step(action if action is not None else rng.uniform(-1, 1, size=4))
            _check_step(env, s, obs, reward, info)
            grasped = grasped or info["grasped"]
        s["grasps"] += grasped
        s["steps"] += length
        done += length
        env.close()
    return stats


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(allow_abbrev=False, description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=1_000_000, help="env steps in all (default 10^6)")
    parser.add_argument("--seed", type=int, default=0, help="seed of everything drawn (default 0)")
    parser.add_argument("--json", type=Path, help="also write the table as JSON here")
    parser.add_argument(
        "--smallest-arena",
        type=float,
        help="px (default: twice the reach; smaller ones only on code that accepts them)",
    )
    args = parser.parse_args(argv)
    start = time.perf_counter()
    stats = soak(args.steps, args.seed, args.smallest_arena)
    wall = time.perf_counter() - start
    print(
        "| condition | steps | episodes | grasped | max speed (px/step) | max vision noise (px) | NaN/inf |"
        " outside arena | outside observation_space | closest to a wall (px) |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for condition, s in stats.items():
        print(
            f"| {condition} | {s['steps']} | {s['episodes']} | {s['grasps']} | {s['max_speed']:.2f} |"
            f" {s['max_vision_noise']:.2f} | {s['nan']} | {s['outside_arena']} | {s['outside_space']} |"
            f" {s['min_wall_gap']:.2f} |"
        )
    failures = sum(s["nan"] + s["outside_arena"] + s["outside_space"] for s in stats.values())
    total = sum(s["steps"] for s in stats.values())
    print(
        f"\n{total} steps in {wall:.0f} s ({total / wall:,.0f} steps/s with the checks): "
        + ("every check passed" if not failures else f"{failures} FAILED CHECKS")
    )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        files.write_atomic(
            args.json,
            json.dumps({"steps": total, "seed": args.seed, "wall_s": wall, "conditions": stats}, indent=2),
        )
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())

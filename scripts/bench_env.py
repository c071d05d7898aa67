"""Env step throughput beside bare pymunk stepping of the same scene, in one run.

    python scripts/bench_env.py [--steps 20000] [--out results/bench_env.json]
    python scripts/bench_env.py --drift     # joint drift and speed tracking per frame_skip

Prints a table and writes JSON. "bare pymunk" is ``space.step`` called ``frame_skip`` times per
env step on the very scene the env builds (same bodies, joints, motors, substeps), with the
motor rates held fixed: the floor any env on this physics can reach. The measurements take
turns in rounds (``--rounds``) and each keeps its fastest, so the ratios hold on a shared
machine.
"""

from __future__ import annotations

import argparse
import itertools
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from toolreach_env import ToolReachEnv  # noqa: E402
from toolreach_env.benchmark.files import write_json  # noqa: E402
from toolreach_env.config import EnvConfig  # noqa: E402
from toolreach_env.physics import Scene  # noqa: E402


def _stepper(**kwargs: object) -> tuple[ToolReachEnv, Callable[[int], None]]:
    """An env (objects moving, never grasped) and a function stepping it ``n`` times with random actions."""
    env = ToolReachEnv(condition="moving_both", tool_speed=4.0, ball_speed=4.0, grasp_radius=1e-9, **kwargs)
    env.reset(seed=0)
    # the rows made beforehand: the loop times env.step, not the indexing of an action array
    actions = list(np.random.default_rng(0).uniform(-1, 1, size=(1000, 4)).astype(np.float32))
    step = env.step

    def run(n: int) -> None:
        for action in itertools.islice(itertools.cycle(actions), n):
            step(action)

    def run_and_render(n: int) -> None:
        for action in itertools.islice(itertools.cycle(actions), n):
            step(action)
            env.render()

    return env, run_and_render if env.render_mode == "rgb_array" else run


def _bare_stepper() -> Callable[[int], None]:
    """``space.step`` ``frame_skip`` times per env step on the env's own scene, motors running."""
    env = ToolReachEnv(condition="moving_both", tool_speed=4.0, ball_speed=4.0, grasp_radius=1e-9)
    env.reset(seed=0)
    env.step(np.full(4, 0.5, dtype=np.float32))  # motors running
    scene = env.unwrapped.scene
    assert scene is not None
    space, substeps = scene.space, scene.config.frame_skip
    sub_dt = scene.config.step_dt / substeps

    def run(n: int) -> None:
        for _ in range(n):
            for _ in range(substeps):
                space.step(sub_dt)

    return run


def bench_throughput(steps: int, rounds: int = 5) -> dict[str, dict[str, float]]:
    """Steps per second of each measurement and its ratio to bare pymunk.

    Times are this process's CPU time (other processes' load does not count). The
    measurements take turns in ``rounds`` rounds of ``steps // rounds`` steps each (a
    tenth of that with rendering), and each keeps its fastest round: on a shared machine
    a burst of load (caches, frequency) then slows one round of every measurement, not
    one measurement's whole run, so the ratios hold.
    """
    chunk = max(steps // rounds, 1)
    envs: list[ToolReachEnv] = []
    runners: dict[str, tuple[Callable[[int], None], int]] = {
        "bare pymunk (same scene, same substeps)": (_bare_stepper(), chunk)
    }
    for name, kwargs, n in (
        ("env.step, dict obs", {}, chunk),
        ("env.step, vector obs", {"obs_mode": "vector"}, chunk),
        ("env.step + render, dict obs (rgb_array)", {"render_mode": "rgb_array"}, max(chunk // 10, 40)),
        (
            "env.step + render, vector obs (rgb_array)",
            {"obs_mode": "vector", "render_mode": "rgb_array"},
            max(chunk // 10, 40),
        ),
    ):
        env, run = _stepper(**kwargs)
        envs.append(env)
        runners[name] = (run, n)
    best = dict.fromkeys(runners, 0.0)
    for _ in range(rounds):
        for name, (run, n) in runners.items():
            t0 = time.process_time()
            run(n)
            best[name] = max(best[name], n / (time.process_time() - t0))
    for env in envs:
        env.close()
    bare = best["bare pymunk (same scene, same substeps)"]
    return {name: {"steps_per_s": rate, "ratio_to_bare": rate / bare} for name, rate in best.items()}


def bench_drift(steps: int = 3000) -> dict:
    """Max joint drift (px) and steady joint-speed error per frame_skip (see physics.py)."""
    out = {}
    for frame_skip in (1, 2, 3, 4, 5, 6):
        scene = Scene(
            EnvConfig(frame_skip=frame_skip),
            np.deg2rad([-40.0, 0, 0, 0]),
            np.array([600.0, 600.0]),
            0.0,
            np.zeros(2),
            np.array([-600.0, -600.0]),
            np.zeros(2),
        )
        prev = scene.link_angles()
        drift = err = 0.0
        sign = 1.0
        for k in range(steps):
            if k % 100 == 0:
                sign = -sign
            cmd = np.array([1.0, -1.0, 1.0, -1.0]) * sign * 0.05
            scene.set_joint_velocities(cmd)
            scene.step()
            angles = scene.link_angles()
            moved = np.diff(angles - prev, prepend=0.0)
            prev = angles
            if k % 100 > 10:
                err = max(err, float(np.max(np.abs(moved - cmd)) / 0.05))
            drift = max(drift, scene.joint_drift())
        out[frame_skip] = {"max_drift_px": drift, "steady_speed_error_pct": 100 * err}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter, allow_abbrev=False
    )
    parser.add_argument(
        "--steps", type=int, default=20000, help="env steps per measurement (over all rounds)"
    )
    parser.add_argument("--rounds", type=int, default=5, help="rounds the measurements take turns in")
    parser.add_argument("--out", type=Path, default=Path("results/bench_env.json"))
    parser.add_argument("--drift", action="store_true", help="measure joint drift per frame_skip instead")
    args = parser.parse_args()
    if args.steps <= 0:
        parser.error(f"--steps={args.steps} is invalid: expected an int > 0")
    if args.rounds <= 0:
        parser.error(f"--rounds={args.rounds} is invalid: expected an int > 0")
    meta = {"python": platform.python_version(), "machine": platform.machine(), "cpus": os.cpu_count()}
    if args.drift:
        table = bench_drift()
        print(f"{'frame_skip':>10} {'max drift (px)':>15} {'speed err (%)':>14}")
        for fs, row in table.items():
            print(f"{fs:>10} {row['max_drift_px']:>15.3f} {row['steady_speed_error_pct']:>14.4f}")
        result = {"drift": table, **meta}
        out = args.out.with_name("bench_env_drift.json") if args.out.name == "bench_env.json" else args.out
    else:
        table = bench_throughput(args.steps, args.rounds)
        print(f"{'measurement':<44} {'steps/s':>10} {'x bare':>8}")
        for name, row in table.items():
            print(f"{name:<44} {row['steps_per_s']:>10.0f} {row['ratio_to_bare']:>8.2f}")
        result = {"throughput": table, "steps": args.steps, "rounds": args.rounds, **meta}
        out = args.out
    write_json(out, result)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()

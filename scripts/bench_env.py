"""Env step throughput beside bare pymunk stepping of the same scene, in one run.

    python scripts/bench_env.py [--steps 20000] [--out results/bench_env.json]
    python scripts/bench_env.py --drift     # joint drift and speed tracking per frame_skip

Prints a table and writes JSON. "bare pymunk" is ``space.step`` called ``frame_skip`` times per
env step on the very scene the env builds (same bodies, joints, motors, substeps), with the
motor rates held fixed: the floor any env on this physics can reach.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from toolreach_env import ToolReachEnv  # noqa: E402
from toolreach_env.physics import Scene, SceneConfig  # noqa: E402


def _env_rate(steps: int, **kwargs) -> float:
    env = ToolReachEnv(condition="moving_both", tool_speed=4.0, ball_speed=4.0, grasp_radius=1e-9, **kwargs)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(steps, 4)).astype(np.float32)
    render = env.render_mode == "rgb_array"
    t0 = time.perf_counter()
    for a in actions:
        env.step(a)
        if render:
            env.render()
    dt = time.perf_counter() - t0
    env.close()
    return steps / dt


def _bare_rate(steps: int) -> float:
    env = ToolReachEnv(condition="moving_both", tool_speed=4.0, ball_speed=4.0, grasp_radius=1e-9)
    env.reset(seed=0)
    env.step(np.full(4, 0.5, dtype=np.float32))  # motors running
    scene = env.unwrapped._scene
    space, substeps = scene.space, scene.config.frame_skip
    sub_dt = scene.config.step_dt / substeps
    t0 = time.perf_counter()
    for _ in range(steps):
        for _ in range(substeps):
            space.step(sub_dt)
    return steps / (time.perf_counter() - t0)


def bench_throughput(steps: int) -> dict:
    rows = {
        "bare pymunk (same scene, same substeps)": _bare_rate(steps),
        "env.step, dict obs": _env_rate(steps),
        "env.step, vector obs": _env_rate(steps, obs_mode="vector"),
        "env.step + render, dict obs (rgb_array)": _env_rate(max(steps // 10, 200), render_mode="rgb_array"),
        "env.step + render, vector obs (rgb_array)": _env_rate(
            max(steps // 10, 200), obs_mode="vector", render_mode="rgb_array"
        ),
    }
    bare = rows["bare pymunk (same scene, same substeps)"]
    return {name: {"steps_per_s": rate, "ratio_to_bare": rate / bare} for name, rate in rows.items()}


def bench_drift(steps: int = 3000) -> dict:
    """Max joint drift (px) and steady joint-speed error per frame_skip (see physics.py)."""
    out = {}
    for frame_skip in (1, 2, 3, 4, 5, 6):
        scene = Scene(
            SceneConfig(frame_skip=frame_skip),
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
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--steps", type=int, default=20000, help="env steps per measurement")
    parser.add_argument("--out", type=Path, default=Path("results/bench_env.json"))
    parser.add_argument("--drift", action="store_true", help="measure joint drift per frame_skip instead")
    args = parser.parse_args()
    if args.steps <= 0:
        parser.error(f"--steps={args.steps} is invalid: expected an int > 0")
    meta = {"python": platform.python_version(), "machine": platform.machine(), "cpus": os.cpu_count()}
    if args.drift:
        table = bench_drift()
        print(f"{'frame_skip':>10} {'max drift (px)':>15} {'speed err (%)':>14}")
        for fs, row in table.items():
            print(f"{fs:>10} {row['max_drift_px']:>15.3f} {row['steady_speed_error_pct']:>14.4f}")
        result = {"drift": table, **meta}
        out = args.out.with_name("bench_env_drift.json") if args.out.name == "bench_env.json" else args.out
    else:
        table = bench_throughput(args.steps)
        print(f"{'measurement':<44} {'steps/s':>10} {'x bare':>8}")
        for name, row in table.items():
            print(f"{name:<44} {row['steps_per_s']:>10.0f} {row['ratio_to_bare']:>8.2f}")
        result = {"throughput": table, "steps": args.steps, **meta}
        out = args.out
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()

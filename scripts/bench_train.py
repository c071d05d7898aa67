"""Training throughput of the batched in-process env against subprocess workers, side by side in one run.

    python scripts/bench_train.py [--steps 40960] [--rounds 2] [--out results/bench_train.json]

Two measurements, each interleaved round by round so that a busy machine slows both alike:

1. **PPO training**: stable-baselines3 PPO with ``hyperparams/ppo.yml`` (evaluation and
   checkpoints off) learning ``--steps`` env steps on (a) the previous setup, 4
   ``SubprocVecEnv`` workers with 512-step rollouts each, and (b) the batched env with 32
   scenes and 64-step rollouts (the same 2048-step rollout, minibatches and epochs, so the
   learner does the same work per env step). Env steps per second of ``model.learn``'s wall
   time (process start-up excluded: one rollout is learnt before the clock starts).
2. **Env stepping**: the batched vector-observation env (32 scenes, random actions, mixed
   conditions) against bare pymunk of the same 32 scenes (the batch's own starts,
   ``ToolReachVectorEnv.episode_start``; each scene in its own space, as ``ToolReachEnv``
   builds it, ``space.step`` called ``frame_skip`` times per env step with the motors
   running), and the single env's ``step`` for reference. Only public API of the world:
   the batch's ``config`` and ``episode_start``, ``physics.scene_from_start``.

Prints a table and writes JSON. Ratios measured in one run are what to quote (the machine may
be shared); the absolute rates move with the load.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from baselines.rl.hyperparams import algo_kwargs, normalize_kwargs, read_hyperparameters  # noqa: E402
from toolreach_env import ToolReachEnv  # noqa: E402
from toolreach_env.benchmark.files import write_json  # noqa: E402
from toolreach_env.conditions import BENCHMARK_CONDITIONS  # noqa: E402
from toolreach_env.physics import scene_from_start  # noqa: E402
from toolreach_env.vector import ToolReachVectorEnv  # noqa: E402

SPEED_LEVELS = 9
"""The protocol's speed levels (0..8 px/step), as training draws them."""
BARE = "bare pymunk (same scenes)"

SETUPS: dict[str, dict[str, Any]] = {
    "subproc (4 workers, n_steps 512)": {"vec_env": "subproc", "n_envs": 4, "n_steps": 512},
    "batched (32 scenes, n_steps 64)": {"vec_env": "batched", "n_envs": 32, "n_steps": 64},
}


def _ppo(overrides: dict[str, Any]) -> Any:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from baselines.rl.envs import training_vec_env

    torch.set_num_threads(1)
    hp = read_hyperparameters("ppo", overrides={**overrides, "eval_freq": 0})
    venv = VecNormalize(training_vec_env(hp), **normalize_kwargs(hp))
    return PPO(env=venv, seed=0, device="cpu", verbose=0, **algo_kwargs(hp))


def bench_training(steps: int, rounds: int) -> dict[str, Any]:
    models = {name: _ppo(cfg) for name, cfg in SETUPS.items()}
    for model in models.values():
        model.learn(2048, reset_num_timesteps=False)  # warm-up: workers started, buffers allocated
    rates: dict[str, list[float]] = {name: [] for name in models}
    for _ in range(rounds):
        for name, model in models.items():
            before = model.num_timesteps
            t0 = time.perf_counter()
            model.learn(steps, reset_num_timesteps=False)
            rates[name].append((model.num_timesteps - before) / (time.perf_counter() - t0))
    for model in models.values():
        model.get_env().close()
    base = next(iter(SETUPS))
    out = {}
    for name, values in rates.items():
        ratios = [v / b for v, b in zip(values, rates[base], strict=True)]
        out[name] = {
            "steps_per_s": statistics.median(values),
            "rounds": values,
            "ratio_to_subproc": statistics.median(ratios),
        }
    return out


def _vector_env(n_envs: int) -> ToolReachVectorEnv:
    return ToolReachVectorEnv(
        n_envs, BENCHMARK_CONDITIONS, obs_mode="vector", speed_levels=SPEED_LEVELS, mix_single=True
    )


def _env_rate(n_envs: int, steps: int) -> float:
    vec = _vector_env(n_envs)
    vec.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(steps, n_envs, 4)).astype(np.float32)
    t0 = time.perf_counter()
    for a in actions:
        vec.step(a)
    rate = n_envs * steps / (time.perf_counter() - t0)
    vec.close()
    return rate


def _bare_rate(n_envs: int, steps: int) -> float:
    vec = _vector_env(n_envs)
    vec.reset(seed=0)
    config = vec.config  # the batch's settings and its own starts: the same scenes, each in its own space
    scenes = [scene_from_start(config, vec.episode_start(i)) for i in range(n_envs)]
    vec.close()
    for scene in scenes:
        scene.set_joint_velocities([0.5 * 0.05] * 4)  # motors running
    spaces = [scene.space for scene in scenes]
    substeps, sub_dt = config.frame_skip, config.step_dt / config.frame_skip
    t0 = time.perf_counter()
    for _ in range(steps):
        for space in spaces:
            for _ in range(substeps):
                space.step(sub_dt)
    return n_envs * steps / (time.perf_counter() - t0)


def _single_rate(steps: int) -> float:
    env = ToolReachEnv(condition="moving_both", obs_mode="vector")
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(steps, 4)).astype(np.float32)
    t0 = time.perf_counter()
    for a in actions:
        env.step(a)
    return steps / (time.perf_counter() - t0)


def bench_stepping(n_envs: int, steps: int, rounds: int) -> dict[str, Any]:
    rows: dict[str, list[float]] = {
        BARE: [],
        "batched env, vector obs": [],
        "single env.step, vector obs": [],
    }
    for _ in range(rounds):
        rows[BARE].append(_bare_rate(n_envs, steps))
        rows["batched env, vector obs"].append(_env_rate(n_envs, steps))
        rows["single env.step, vector obs"].append(_single_rate(n_envs * steps // 4))
    bare = rows[BARE]
    return {
        name: {
            "scene_steps_per_s": statistics.median(values),
            "rounds": values,
            "ratio_to_bare": statistics.median([v / b for v, b in zip(values, bare, strict=True)]),
        }
        for name, values in rows.items()
    }


def main() -> None:
    parser = argparse.ArgumentParser(allow_abbrev=False, description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--steps", type=int, default=40960, help="PPO env steps per setup and round")
    parser.add_argument("--rounds", type=int, default=2, help="interleaved rounds of each measurement")
    parser.add_argument("--env-steps", type=int, default=500, help="batch steps per stepping round")
    parser.add_argument("--out", type=Path, default=Path("results/bench_train.json"))
    args = parser.parse_args()
    stepping = bench_stepping(32, args.env_steps, max(args.rounds, 3))
    training = bench_training(args.steps, args.rounds)
    print(f"PPO training ({args.steps} env steps x {args.rounds} rounds, interleaved)")
    print(f"| {'setup':34s} | env steps/s | x subproc |")
    print(f"|{'-' * 36}|-------------|-----------|")
    for name, row in training.items():
        print(f"| {name:34s} | {row['steps_per_s']:11.0f} | {row['ratio_to_subproc']:9.2f} |")
    print(f"\nEnv stepping (32 scenes, {args.env_steps} steps x {max(args.rounds, 3)} rounds, interleaved)")
    print(f"| {'what':34s} | scene steps/s | x bare |")
    print(f"|{'-' * 36}|---------------|--------|")
    for name, row in stepping.items():
        print(f"| {name:34s} | {row['scene_steps_per_s']:13.0f} | {row['ratio_to_bare']:6.2f} |")
    result = {
        "training": training,
        "stepping": stepping,
        "settings": {
            "ppo_steps": args.steps,
            "rounds": args.rounds,
            "env_steps": args.env_steps,
            "n_scenes": 32,
        },
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "load_avg": os.getloadavg()},
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_json(args.out, result)
    print(f"\n-> {args.out}")


if __name__ == "__main__":
    main()

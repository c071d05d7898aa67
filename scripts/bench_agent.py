"""Benchmark the AIF agent: time per step at batch 1, 16 and 150.

Two measurements per batch size: the agent alone (``act`` on a fixed batched observation)
and agent + env (steps of the benchmark's episode loop over ``batch`` trials at 4 px/step). Both wall-clock and
process CPU time are reported, because the machine may be shared (wall time then includes
waiting for a core). Prints a table and writes JSON.

    .venv/bin/python scripts/bench_agent.py --json results/bench_agent.json
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aif_agent import AgentConfig, make_policy  # noqa: E402
from toolreach_env import ToolReachEnv  # noqa: E402
from toolreach_env.benchmark import files  # noqa: E402
from toolreach_env.benchmark.episode import play_episodes  # noqa: E402
from toolreach_env.benchmark.policy import stack_observations  # noqa: E402
from toolreach_env.benchmark.protocol import ProtocolConfig, make_trial  # noqa: E402


def _timed(fn, n: int) -> tuple[float, float]:
    w0, c0 = time.perf_counter(), time.process_time()
    for _ in range(n):
        fn()
    return (time.perf_counter() - w0) / n, (time.process_time() - c0) / n


def bench(batch: int, steps: int, warmup: int = 20) -> dict:
    # trials at 4 px/step (tool and ball), laid out by the protocol, seeds nobody tunes on
    protocol = ProtocolConfig(conditions=("moving_both",), n_trials=9 * batch, n_steps=steps, seed=100)
    specs = [make_trial(protocol, "moving_both", 4 + 9 * k) for k in range(batch)]
    envs = [ToolReachEnv(condition="moving_both") for _ in range(batch)]
    obs = stack_observations(
        [env.reset(seed=s.seed, options=s.reset_options())[0] for env, s in zip(envs, specs, strict=True)]
    )
    policy = make_policy(batch, {})
    policy.reset(obs)
    for _ in range(warmup):
        policy.act(obs)
    agent_wall, agent_cpu = _timed(lambda: policy.act(obs), steps)

    episode = play_episodes(policy, envs, specs, steps, label="aif")
    both_wall, both_cpu = _timed(lambda: next(episode), steps)
    for env in envs:
        env.close()
    return {
        "batch": batch,
        "steps": steps,
        "agent_ms_per_step_wall": agent_wall * 1e3,
        "agent_ms_per_step_cpu": agent_cpu * 1e3,
        "agent_us_per_trial_step_wall": agent_wall / batch * 1e6,
        "agent_us_per_trial_step_cpu": agent_cpu / batch * 1e6,
        "agent_env_ms_per_step_wall": both_wall * 1e3,
        "agent_env_ms_per_step_cpu": both_cpu * 1e3,
        "agent_env_us_per_trial_step_cpu": both_cpu / batch * 1e6,
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(allow_abbrev=False, description=__doc__.splitlines()[0])
    ap.add_argument("--batches", nargs="+", type=int, default=[1, 16, 150])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--json", default="results/bench_agent.json")
    args = ap.parse_args(argv)
    rows = [bench(b, args.steps) for b in args.batches]
    head = f"{'batch':>6} | {'agent ms/step':>22} | {'agent us/trial-step':>22} | {'agent+env ms/step':>22}"
    print(head + "\n" + "-" * len(head))
    print(f"{'':>6} | {'wall':>10} {'cpu':>11} | {'wall':>10} {'cpu':>11} | {'wall':>10} {'cpu':>11}")
    for r in rows:
        print(
            f"{r['batch']:>6} | {r['agent_ms_per_step_wall']:>10.3f} "
            f"{r['agent_ms_per_step_cpu']:>11.3f} | {r['agent_us_per_trial_step_wall']:>10.1f} "
            f"{r['agent_us_per_trial_step_cpu']:>11.1f} | "
            f"{r['agent_env_ms_per_step_wall']:>10.3f} {r['agent_env_ms_per_step_cpu']:>11.3f}"
        )
    out = {
        "config": {k: v for k, v in AgentConfig().__dict__.items()},
        "python": platform.python_version(),
        "numpy": np.__version__,
        "machine": platform.machine(),
        "results": rows,
    }
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        files.write_atomic(args.json, json.dumps(out, indent=1, default=str))
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()

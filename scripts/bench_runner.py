"""Time the full protocol through the runner against bare env stepping of the same trials.

Measures, on the same trials (default: 3 conditions x 150 trials x 3000 steps):

* ``bare``: one process, ``ToolReachEnv.step`` with zero actions, nothing else;
* ``runner-null (1 process)``: the runner with a policy that returns zeros (the runner's own
  cost: batching observations, info bookkeeping, metrics, files);
* ``runner-oracle (1 process)``: the same with the ``oracle`` agent;
* ``runner-oracle (N workers)``: what a user runs (``toolreach evaluate --agent oracle``).

Wall time and CPU time (this process plus its workers) are reported. The overhead is the
CPU time over the bare CPU time, minus one (CPU time depends less than wall time on how
busy the machine's cores are with other work). Usage::

    .venv/bin/python scripts/bench_runner.py                  # full protocol (a few minutes)
    .venv/bin/python scripts/bench_runner.py --trials 18 --steps 1000   # quick look
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from toolreach_env.env import ToolReachEnv  # noqa: E402
from toolreach_env.protocol import DEFAULT_CONDITIONS, ProtocolConfig, make_trials  # noqa: E402
from toolreach_env.runner import RunConfig, run  # noqa: E402


class NullPolicy:
    """Zero actions: measures the runner without any agent cost."""

    obs_mode = "dict"

    def __init__(self, batch_size: int) -> None:
        self._zeros = np.zeros((batch_size, 4), dtype=np.float32)

    def reset(self, obs: Any) -> None:
        """Nothing to reset."""

    def act(self, obs: Any) -> np.ndarray:
        """``(B, 4)`` zeros."""
        return self._zeros[: len(obs["touch"])]


def make_null_policy(batch_size: int, env_kwargs: dict, **options: Any) -> NullPolicy:
    """Factory of :class:`NullPolicy` (registered by module path for the workers)."""
    return NullPolicy(batch_size)


def _cpu_seconds() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def bare_stepping(protocol: ProtocolConfig) -> dict[str, float]:
    """Step one env per trial with zero actions in this process."""
    zero = np.zeros(4, dtype=np.float32)
    envs = {c: ToolReachEnv(condition=c, **protocol.env_kwargs_dict) for c in protocol.conditions}
    wall, cpu = time.perf_counter(), _cpu_seconds()
    for spec in make_trials(protocol):
        env = envs[spec.condition]
        env.reset(seed=spec.seed, options=spec.reset_options())
        for _ in range(protocol.n_steps):
            env.step(zero)
    return {"wall_s": time.perf_counter() - wall, "cpu_s": _cpu_seconds() - cpu}


def runner_time(protocol: ProtocolConfig, agent: str, workers: int) -> dict[str, Any]:
    """Run ``agent`` through the runner (a fresh temporary run directory)."""
    config = RunConfig(protocol=protocol, agent=agent, workers=workers, progress=False)
    with tempfile.TemporaryDirectory() as out:
        wall, cpu = time.perf_counter(), _cpu_seconds()
        result = run(config, Path(out) / "run")
        timing: dict[str, Any] = {"wall_s": time.perf_counter() - wall, "cpu_s": _cpu_seconds() - cpu}
    timing["accuracy"] = {c: block["overall"]["accuracy"] for c, block in result.summary.items()}
    return timing


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print a table, write JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=150)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("results/bench_runner.json"))
    args = parser.parse_args(argv)
    protocol = ProtocolConfig(conditions=DEFAULT_CONDITIONS, n_trials=args.trials, n_steps=args.steps)
    trial_steps = len(protocol.conditions) * protocol.n_trials * protocol.n_steps
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    null_agent = "bench_runner:make_null_policy"

    rows = {
        "bare (1 process)": bare_stepping(protocol),
        "runner-null (1 process)": runner_time(protocol, null_agent, 1),
        "runner-oracle (1 process)": runner_time(protocol, "oracle", 1),
        f"runner-oracle ({args.workers} workers)": runner_time(protocol, "oracle", args.workers),
    }
    bare = rows["bare (1 process)"]
    print(f"{len(protocol.conditions)} conditions x {protocol.n_trials} trials x {protocol.n_steps} steps"
          f" = {trial_steps:,} trial-steps, {os.cpu_count()} cores")
    print("| run | wall (s) | CPU (s) | trial-steps/s (wall) | CPU overhead vs bare |")
    print("|---|---:|---:|---:|---:|")
    for name, row in rows.items():
        row["steps_per_s"] = trial_steps / row["wall_s"]
        row["cpu_overhead"] = row["cpu_s"] / bare["cpu_s"] - 1.0
        print(f"| {name} | {row['wall_s']:.1f} | {row['cpu_s']:.1f} | {row['steps_per_s']:,.0f} |"
              f" {100 * row['cpu_overhead']:+.1f} % |")
    oracle = rows[f"runner-oracle ({args.workers} workers)"]
    print(f"oracle accuracy: {json.dumps(oracle['accuracy'])}")
    report = {
        "protocol": protocol.to_dict(),
        "workers": args.workers,
        "cpu_count": os.cpu_count(),
        "trial_steps": trial_steps,
        "rows": rows,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"written: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

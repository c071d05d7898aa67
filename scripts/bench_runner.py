"""Time the full protocol through the runner against bare env stepping of the same trials.

Measures, on the same trials (default: 3 conditions x 150 trials x 3000 steps):

* ``bare``: one process, ``ToolReachEnv.step`` with zero actions, nothing else;
* ``runner-null``: the runner in the same process with a policy that returns zeros (the
  runner's own cost: batching observations, info bookkeeping, metrics);
* ``runner-oracle``: the same with the ``oracle`` agent (runner plus the agent's cost);
* the full protocol through ``run`` with ``oracle`` on ``--workers`` processes (what
  ``toolreach evaluate --agent oracle`` does), wall and CPU time.

The three in-process measurements alternate batch by batch and count CPU time, so that
other work on the machine affects them alike; the overhead is CPU time over bare CPU time,
minus one. Usage::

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

from toolreach_env.benchmark.protocol import DEFAULT_CONDITIONS, ProtocolConfig, make_trials  # noqa: E402
from toolreach_env.benchmark.runner import RunConfig, run, run_trials  # noqa: E402
from toolreach_env.env import ToolReachEnv  # noqa: E402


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


def bare_stepping(specs: list, protocol: ProtocolConfig, envs: dict) -> float:
    """CPU seconds of stepping one env per trial with zero actions in this process."""
    zero = np.zeros(4, dtype=np.float32)
    cpu = time.process_time()
    for spec in specs:
        env = envs[spec.condition]
        env.reset(seed=spec.seed, options=spec.reset_options())
        for _ in range(protocol.n_steps):
            env.step(zero)
    return time.process_time() - cpu


def interleaved_overhead(protocol: ProtocolConfig, agents: dict[str, str], batch: int) -> dict[str, float]:
    """CPU seconds of bare stepping and of the in-process runner, batch by batch, alternating.

    Alternating batches expose both to the same load from other work on the machine, which
    makes their ratio far steadier than two long runs one after the other.
    """
    envs = {c: ToolReachEnv(condition=c, **protocol.env_kwargs_dict) for c in protocol.conditions}
    totals = {"bare": 0.0, **{name: 0.0 for name in agents}}
    specs = make_trials(protocol)
    for start in range(0, len(specs), batch):
        chunk = specs[start : start + batch]
        for condition in dict.fromkeys(s.condition for s in chunk):
            group = [s for s in chunk if s.condition == condition]
            totals["bare"] += bare_stepping(group, protocol, envs)
            for name, agent in agents.items():
                config = RunConfig(protocol=protocol, agent=agent, batch_size=len(group), progress=False)
                cpu = time.process_time()
                run_trials(config, group)
                totals[name] += time.process_time() - cpu
    return totals


def runner_time(protocol: ProtocolConfig, agent: str, workers: int) -> dict[str, Any]:
    """Run ``agent`` through :func:`run` (a fresh temporary run directory), wall and CPU."""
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
    parser.add_argument("--batch", type=int, default=75, help="trials per alternating batch")
    parser.add_argument("--out", type=Path, default=Path("results/bench_runner.json"))
    args = parser.parse_args(argv)
    protocol = ProtocolConfig(conditions=DEFAULT_CONDITIONS, n_trials=args.trials, n_steps=args.steps)
    trial_steps = len(protocol.conditions) * protocol.n_trials * protocol.n_steps
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    null_agent = "bench_runner:make_null_policy"

    load_before = os.getloadavg()
    cpu = interleaved_overhead(protocol, {"runner-null": null_agent, "runner-oracle": "oracle"}, args.batch)
    full = runner_time(protocol, "oracle", args.workers)
    load_after = os.getloadavg()
    bare_rate = trial_steps / cpu["bare"]
    print(
        f"{len(protocol.conditions)} conditions x {protocol.n_trials} trials x {protocol.n_steps} steps"
        f" = {trial_steps:,} trial-steps; {os.cpu_count()} cores; load average"
        f" {load_before[0]:.1f} -> {load_after[0]:.1f}"
    )
    print(
        f"| in one process, batches of {args.batch}, alternating | CPU (s) | trial-steps per CPU-s | overhead vs bare |"
    )
    print("|---|---:|---:|---:|")
    for name, seconds in cpu.items():
        print(
            f"| {name} | {seconds:.1f} | {trial_steps / seconds:,.0f} | {100 * (seconds / cpu['bare'] - 1):+.1f} % |"
        )
    print(
        f"full protocol, `toolreach evaluate --agent oracle --workers {args.workers}`:"
        f" {full['wall_s']:.1f} s wall, {full['cpu_s']:.1f} s CPU"
        f" ({100 * (full['cpu_s'] / cpu['bare'] - 1):+.1f} % CPU vs bare, incl. worker start-up and plots);"
        f" bare single-process env: {bare_rate:,.0f} steps per CPU-s"
    )
    print(f"oracle accuracy: {json.dumps(full['accuracy'])}")
    report = {
        "protocol": protocol.to_dict(),
        "workers": args.workers,
        "cpu_count": os.cpu_count(),
        "load_average": [load_before[0], load_after[0]],
        "trial_steps": trial_steps,
        "interleaved_cpu_s": cpu,
        "overhead": {name: cpu[name] / cpu["bare"] - 1 for name in cpu if name != "bare"},
        "bare_steps_per_cpu_s": bare_rate,
        "full_run_oracle": full,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"written: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

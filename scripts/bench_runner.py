"""Time the full protocol through the runner against bare env stepping, and against another checkout.

Measures, on the same trials (default: 3 conditions x 150 trials x 3000 steps):

* ``bare``: one process, ``ToolReachEnv.step`` with zero actions, nothing else;
* ``runner-null``: the runner in the same process with a policy that returns zeros (the
  runner's own cost: the episode loop's batched env, info bookkeeping, metrics);
* ``runner-oracle``: the same with the ``oracle`` agent (runner plus the agent's cost);
* the full protocol through ``run`` with ``oracle`` on ``--workers`` processes (what
  ``toolreach evaluate --agent oracle`` does), wall and CPU time.

The three in-process measurements alternate batch by batch and count CPU time, so that
other work on the machine affects them alike; the overhead is CPU time over bare CPU time,
minus one.

``--baseline-tree DIR`` times code before and after a change in one run: the full protocol
as ``toolreach evaluate --agent AGENT --workers N`` in a subprocess, once with this
checkout's code and once with ``DIR``'s (its ``PYTHONPATH`` and working directory), for
``--pairs`` pairs alternating which goes first, for each of ``--agents``; the wall and CPU
time of each (worker processes included), their medians, the ratio new / old, and whether
both wrote the same records. Usage::

    .venv/bin/python scripts/bench_runner.py                  # full protocol (a few minutes)
    .venv/bin/python scripts/bench_runner.py --trials 18 --steps 1000   # quick look
    .venv/bin/python scripts/bench_runner.py --baseline-tree ../old --pairs 3 --agents oracle aif \
        --skip-overhead --out results/bench_runner_vs_old.json
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from toolreach_env import MAX_EPISODE_STEPS  # noqa: E402
from toolreach_env.benchmark import files  # noqa: E402
from toolreach_env.benchmark.protocol import (  # noqa: E402
    DEFAULT_CONDITIONS,
    DEFAULT_N_TRIALS,
    ProtocolConfig,
    make_trials,
    records_equal,
)
from toolreach_env.benchmark.rundir import TRIALS_FILE, load_records  # noqa: E402
from toolreach_env.benchmark.runner import RunConfig, run, run_trials  # noqa: E402
from toolreach_env.env import ToolReachEnv  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
"""This checkout: the "new" code of ``--baseline-tree``."""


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


def timed_evaluate(
    tree: Path, agent: str, protocol: ProtocolConfig, workers: int, out: Path, pycache: Path
) -> dict[str, Any]:
    """``toolreach evaluate`` of ``protocol`` with ``tree``'s code in a subprocess: wall and CPU seconds.

    The subprocess imports ``toolreach_env`` from ``tree`` (its working directory and
    ``PYTHONPATH``); the CPU time counts its worker processes too (they are waited for).
    Byte code goes to ``pycache`` (``PYTHONPYCACHEPREFIX``), so nothing is written into the
    trees and both start from compiled code once warm.
    """
    env = {
        **os.environ,
        "PYTHONPATH": str(tree),
        "PYTHONPYCACHEPREFIX": str(pycache),
        "SDL_VIDEODRIVER": "dummy",
    }
    command = [sys.executable, "-m", "toolreach_env.cli", "evaluate", "--agent", agent, "--out", str(out)]
    command += ["--conditions", *protocol.conditions, "--trials", str(protocol.n_trials)]
    command += ["--steps", str(protocol.n_steps), "--workers", str(workers), "--no-progress"]
    before, wall = _children_cpu(), time.perf_counter()
    subprocess.run(command, cwd=tree, env=env, check=True, stdout=subprocess.DEVNULL)
    return {"wall_s": time.perf_counter() - wall, "cpu_s": _children_cpu() - before}


def _children_cpu() -> float:
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return children.ru_utime + children.ru_stime


def compare_trees(
    baseline: Path, agents: list[str], protocol: ProtocolConfig, workers: int, pairs: int
) -> dict[str, Any]:
    """The full protocol with this checkout's and ``baseline``'s code, ``pairs`` times each, alternating."""
    trees = {"new": ROOT, "old": baseline.resolve()}
    report: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="bench-runner-pycache-") as cache:
        pycache = {code: Path(cache) / code for code in trees}
        for agent in agents:
            report[agent] = _compare_agent(trees, pycache, agent, protocol, workers, pairs)
    return report


def _compare_agent(
    trees: dict[str, Path],
    pycache: dict[str, Path],
    agent: str,
    protocol: ProtocolConfig,
    workers: int,
    pairs: int,
) -> dict[str, Any]:
    """:func:`compare_trees` for one agent: a warm-up of each tree, then ``pairs`` timed pairs."""
    warm_up = ProtocolConfig(conditions=protocol.conditions[:1], n_trials=1, n_steps=1)
    with tempfile.TemporaryDirectory() as tmp:  # compiles each tree's code, untimed
        for code, tree in trees.items():
            timed_evaluate(tree, agent, warm_up, 1, Path(tmp) / code, pycache[code])
    times: dict[str, list[dict[str, float]]] = {"old": [], "new": []}
    same = True
    for pair in range(pairs):
        order = ("old", "new") if pair % 2 == 0 else ("new", "old")
        with tempfile.TemporaryDirectory() as tmp:
            for code in order:
                out = Path(tmp) / code
                times[code].append(timed_evaluate(trees[code], agent, protocol, workers, out, pycache[code]))
            old, new = (load_records(Path(tmp) / code / TRIALS_FILE) for code in ("old", "new"))
            same &= records_equal(old, new)
    medians = {
        code: {k: statistics.median(t[k] for t in runs) for k in ("wall_s", "cpu_s")}
        for code, runs in times.items()
    }
    return {
        "runs": times,
        "median": medians,
        "wall_ratio_new_over_old": medians["new"]["wall_s"] / medians["old"]["wall_s"],
        "cpu_ratio_new_over_old": medians["new"]["cpu_s"] / medians["old"]["cpu_s"],
        "same_records": same,
    }


def print_comparison(report: dict[str, Any], baseline: Path, workers: int, pairs: int) -> None:
    """The table of :func:`compare_trees`."""
    print(
        f"full protocol, `toolreach evaluate --workers {workers}`, {pairs} pairs alternating; old = {baseline}"
    )
    print(
        "| agent | old wall (s) | new wall (s) | new / old wall | old CPU (s) | new CPU (s) | new / old CPU | same records |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---|")
    for agent, row in report.items():
        old, new = row["median"]["old"], row["median"]["new"]
        print(
            f"| {agent} | {old['wall_s']:.1f} | {new['wall_s']:.1f} | {row['wall_ratio_new_over_old']:.3f} |"
            f" {old['cpu_s']:.1f} | {new['cpu_s']:.1f} | {row['cpu_ratio_new_over_old']:.3f} |"
            f" {'yes' if row['same_records'] else 'NO'} |"
        )


def overhead(protocol: ProtocolConfig, workers: int, batch: int) -> dict[str, Any]:
    """The in-process overhead measurements and the full oracle run of this checkout (printed)."""
    trial_steps = len(protocol.conditions) * protocol.n_trials * protocol.n_steps
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    null_agent = "bench_runner:make_null_policy"
    cpu = interleaved_overhead(protocol, {"runner-null": null_agent, "runner-oracle": "oracle"}, batch)
    full = runner_time(protocol, "oracle", workers)
    bare_rate = trial_steps / cpu["bare"]
    print(
        f"| in one process, batches of {batch}, alternating | CPU (s) | trial-steps per CPU-s | overhead vs bare |"
    )
    print("|---|---:|---:|---:|")
    for name, seconds in cpu.items():
        print(
            f"| {name} | {seconds:.1f} | {trial_steps / seconds:,.0f} | {100 * (seconds / cpu['bare'] - 1):+.1f} % |"
        )
    print(
        f"full protocol, `toolreach evaluate --agent oracle --workers {workers}`:"
        f" {full['wall_s']:.1f} s wall, {full['cpu_s']:.1f} s CPU"
        f" ({100 * (full['cpu_s'] / cpu['bare'] - 1):+.1f} % CPU vs bare, incl. worker start-up and plots);"
        f" bare single-process env: {bare_rate:,.0f} steps per CPU-s"
    )
    print(f"oracle accuracy: {json.dumps(full['accuracy'])}")
    return {
        "interleaved_cpu_s": cpu,
        "overhead": {name: cpu[name] / cpu["bare"] - 1 for name in cpu if name != "bare"},
        "bare_steps_per_cpu_s": bare_rate,
        "full_run_oracle": full,
    }


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print tables, write JSON."""
    parser = argparse.ArgumentParser(allow_abbrev=False, description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=DEFAULT_N_TRIALS)
    parser.add_argument("--steps", type=int, default=MAX_EPISODE_STEPS)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--batch", type=int, default=75, help="trials per alternating batch")
    parser.add_argument("--baseline-tree", type=Path, help="a checkout of the code to compare with")
    parser.add_argument("--pairs", type=int, default=3, help="old/new pairs of full runs (--baseline-tree)")
    parser.add_argument("--agents", nargs="+", default=["oracle"], help="agents of --baseline-tree's runs")
    parser.add_argument("--skip-overhead", action="store_true", help="only the --baseline-tree comparison")
    parser.add_argument("--out", type=Path, default=Path("results/bench_runner.json"))
    args = parser.parse_args(argv)
    if args.skip_overhead and args.baseline_tree is None:
        parser.error("--skip-overhead needs --baseline-tree (nothing would be measured)")
    protocol = ProtocolConfig(conditions=DEFAULT_CONDITIONS, n_trials=args.trials, n_steps=args.steps)
    trial_steps = len(protocol.conditions) * protocol.n_trials * protocol.n_steps
    load_before = os.getloadavg()
    print(
        f"{len(protocol.conditions)} conditions x {protocol.n_trials} trials x {protocol.n_steps} steps"
        f" = {trial_steps:,} trial-steps; {os.cpu_count()} cores"
    )
    report: dict[str, Any] = {
        "protocol": protocol.to_dict(),
        "workers": args.workers,
        "cpu_count": os.cpu_count(),
        "trial_steps": trial_steps,
    }
    if not args.skip_overhead:
        report.update(overhead(protocol, args.workers, args.batch))
    if args.baseline_tree is not None:
        comparison = compare_trees(args.baseline_tree, args.agents, protocol, args.workers, args.pairs)
        print_comparison(comparison, args.baseline_tree, args.workers, args.pairs)
        report["baseline_tree"] = str(args.baseline_tree.resolve())
        report["versus_baseline"] = comparison
    load_after = os.getloadavg()
    report["load_average"] = [load_before[0], load_after[0]]
    print(f"load average {load_before[0]:.1f} -> {load_after[0]:.1f}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    files.write_json(args.out, report)
    print(f"written: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

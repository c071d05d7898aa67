"""The cost of the Ray backend against the local one, measured side by side in one run.

Measures on this machine:

* start-up: ``ray.init`` of a local instance of ``--cpus`` CPUs (127.0.0.1, no dashboard),
  then the first task's round trip (a worker process starting and importing);
* per-task overhead: the round trip of an empty task once workers are warm (sequential);
* the fixed cost of a run: the same protocol cut to 2 trials x 1 step per condition, on
  each backend (``--fixed-pairs`` alternating pairs): what a run costs beyond its trials;
* the full protocol (default 3 conditions x 150 trials x 3000 steps) with the ``oracle``:
  ``toolreach evaluate --workers N`` against ``toolreach evaluate --backend ray --ray-cpus
  N``, each the wall time of the whole process, start to exit (imports, Ray's start and
  shutdown, writing the run directory). The runs
  alternate (local, ray, ray, local, ...) so that other work on a shared machine weighs on
  both alike; the ratio is total ray time over total local time. The per-trial records of
  the two backends are compared too (they must be identical).

Usage::

    .venv/bin/python scripts/bench_ray.py                           # full protocol, 2 pairs
    .venv/bin/python scripts/bench_ray.py --trials 18 --steps 1000  # quick look
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from toolreach_env.benchmark import files  # noqa: E402
from toolreach_env.benchmark.protocol import DEFAULT_CONDITIONS, ProtocolConfig, records_equal  # noqa: E402
from toolreach_env.benchmark.ray_backend import SHUTDOWN_THREAD, ray_session  # noqa: E402
from toolreach_env.benchmark.rundir import load_records  # noqa: E402


def _noop(x: int) -> int:
    return x


def ray_costs(cpus: int, round_trips: int) -> dict[str, float]:
    """Seconds of Ray's start, of the first task and (mean) of a warm empty task."""
    began = time.perf_counter()
    with ray_session(None, cpus) as ray:
        started = time.perf_counter()
        task = ray.remote(_noop)
        ray.get(task.remote(0))
        first = time.perf_counter()
        for i in range(20):  # warm every worker
            ray.get([task.remote(i) for _ in range(cpus)])
        t0 = time.perf_counter()
        for i in range(round_trips):
            ray.get(task.remote(i))
        per_task = (time.perf_counter() - t0) / round_trips
        closing = time.perf_counter()
    for thread in threading.enumerate():  # the shutdown goes on in a thread: wait for it
        if thread.name == SHUTDOWN_THREAD:
            thread.join()
    return {
        "init_s": started - began,
        "first_task_s": first - started,
        "task_round_trip_ms": 1000 * per_task,
        "shutdown_s": time.perf_counter() - closing,
    }


def protocol_run(protocol: ProtocolConfig, backend: str, cpus: int) -> tuple[float, list[dict[str, Any]]]:
    """Wall seconds of one ``toolreach evaluate`` process, start to exit, and its records.

    A whole process, so that everything a user waits for counts (imports, Ray's start and
    its shutdown, which ends in a thread after the run returns).
    """
    backend_args = (
        ["--workers", str(cpus)] if backend == "local" else ["--backend", "ray", "--ray-cpus", str(cpus)]
    )
    args = [sys.executable, "-m", "toolreach_env.cli", "evaluate", "--agent", "oracle", "--no-progress",
            "--conditions", *protocol.conditions, "--trials", str(protocol.n_trials), "--steps", str(protocol.n_steps),
            "--seed", str(protocol.seed), *backend_args]  # fmt: skip
    with tempfile.TemporaryDirectory() as out:
        began = time.perf_counter()
        subprocess.run([*args, "--out", str(Path(out) / "run")], check=True, stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - began
        records = load_records(Path(out) / "run" / "trials.jsonl")
    return wall, records


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print the tables, write JSON."""
    parser = argparse.ArgumentParser(allow_abbrev=False, description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=150)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--cpus", type=int, default=2, help="local workers = Ray CPUs (default 2)")
    parser.add_argument("--pairs", type=int, default=2, help="local/ray pairs of full runs (default 2)")
    parser.add_argument("--round-trips", type=int, default=200)
    parser.add_argument(
        "--fixed-pairs", type=int, default=3, help="local/ray pairs of 1-step runs (default 3)"
    )
    parser.add_argument("--fixed-only", action="store_true", help="skip the full protocol runs")
    parser.add_argument("--out", type=Path, default=Path("results/bench_ray.json"))
    args = parser.parse_args(argv)
    protocol = ProtocolConfig(conditions=DEFAULT_CONDITIONS, n_trials=args.trials, n_steps=args.steps)

    load_before = os.getloadavg()
    costs = ray_costs(args.cpus, args.round_trips)
    tiny = dataclasses.replace(protocol, n_trials=2, n_steps=1)
    fixed: dict[str, list[float]] = {"local": [], "ray": []}
    for i in range(args.fixed_pairs):
        for backend in ("local", "ray") if i % 2 == 0 else ("ray", "local"):
            fixed[backend].append(protocol_run(tiny, backend, args.cpus)[0])
    pairs = 0 if args.fixed_only else args.pairs
    order = [b for i in range(pairs) for b in (("local", "ray") if i % 2 == 0 else ("ray", "local"))]
    walls: dict[str, list[float]] = {"local": [], "ray": []}
    records: dict[str, list[dict[str, Any]]] = {}
    for backend in order:
        wall, recs = protocol_run(protocol, backend, args.cpus)
        walls[backend].append(wall)
        records.setdefault(backend, recs)
        print(f"  {backend:5s} {wall:7.1f} s", file=sys.stderr, flush=True)
    load_after = os.getloadavg()
    identical = records_equal(records["local"], records["ray"]) if records else None
    ratio = sum(walls["ray"]) / sum(walls["local"]) if pairs else None
    fixed_mean = {backend: sum(v) / len(v) for backend, v in fixed.items() if v}
    trials = len(protocol.conditions) * protocol.n_trials

    print(
        f"{len(protocol.conditions)} conditions x {protocol.n_trials} trials x {protocol.n_steps} steps, oracle,"
        f" {args.cpus} CPUs; {os.cpu_count()} cores, shared machine (load average"
        f" {load_before[0]:.1f} -> {load_after[0]:.1f}); runs in the order {', '.join(order)}"
    )
    print("| Ray cost | value |\n|---|---:|")
    print(f"| start a local instance (ray.init) | {costs['init_s']:.2f} s |")
    print(f"| first task (worker start) | {costs['first_task_s']:.2f} s |")
    print(f"| empty task round trip, warm | {costs['task_round_trip_ms']:.2f} ms |")
    print(f"| shutdown | {costs['shutdown_s']:.2f} s |")
    for backend, mean in fixed_mean.items():
        runs = ", ".join(f"{v:.1f}" for v in fixed[backend])
        print(
            f"| fixed cost of a run, {backend} (2 trials x 1 step per condition; {runs} s) | {mean:.2f} s |"
        )
    if len(fixed_mean) == 2:
        print(f"| fixed cost, ray - local | {fixed_mean['ray'] - fixed_mean['local']:+.2f} s |")
    if not pairs:
        return 0
    print("\n| backend | runs | wall (s) each | mean wall (s) | trials/s |\n|---|---:|---:|---:|---:|")
    for backend, values in walls.items():
        mean = sum(values) / len(values)
        print(
            f"| {backend} | {len(values)} | {', '.join(f'{v:.1f}' for v in values)} | {mean:.1f} | {trials / mean:.1f} |"
        )
    print(f"\nray / local wall time: {ratio:.3f}x; per-trial records identical: {identical}")
    report = {
        "protocol": protocol.to_dict(),
        "agent": "oracle",
        "cpus": args.cpus,
        "cpu_count": os.cpu_count(),
        "shared_machine": True,
        "load_average": [load_before[0], load_after[0]],
        "ray_costs": costs,
        "fixed_cost_s": fixed,
        "order": order,
        "wall_s": walls,
        "ray_over_local": ratio,
        "records_identical": identical,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    files.write_json(args.out, report)
    print(f"written: {args.out}")
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())

"""Rerun committed run directories on the current code and check every per-trial record.

    python scripts/reproduce_runs.py                          # every run under results/comparison/runs
    python scripts/reproduce_runs.py --only oracle random     # some of them
    python scripts/reproduce_runs.py --runs DIR --out runs/reproduce

Each run directory's ``config.json`` gives the protocol, the agent and its options; the
run is repeated into ``OUT/<name>/`` (resumable) and its records are compared with the
committed ``trials.jsonl``, trial by trial, to the last digit. The code digests in the
configuration are expected to differ (that is the point); nothing else may. Prints a table
and exits 1 if any record differs.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from toolreach_env.benchmark.protocol import ProtocolConfig, records_equal  # noqa: E402
from toolreach_env.benchmark.rundir import CONFIG_FILE, TRIALS_FILE, load_records  # noqa: E402
from toolreach_env.benchmark.runner import RunConfig, run  # noqa: E402


def reproduce(run_dir: Path, out: Path, workers: int | None) -> tuple[int, int, float]:
    """Rerun ``run_dir`` into ``out``; return (records, differing records, wall seconds)."""
    stored = json.loads((run_dir / CONFIG_FILE).read_text())
    committed = load_records(run_dir / TRIALS_FILE)
    options = dict(stored.get("agent_options", {}))
    model = options.get("model")
    if model and not Path(model).is_file() and "models/" in model:  # committed on another machine
        options["model"] = str(ROOT / model[model.index("models/") :])
    config = RunConfig(
        agent=stored["agent"],
        protocol=ProtocolConfig.from_dict(stored["protocol"]),
        agent_options=tuple(options.items()),
        workers=workers,
        progress=False,
    )
    start = time.perf_counter()
    result = run(config, out, resume=True)
    wall = time.perf_counter() - start
    if records_equal(committed, result.records):
        return len(committed), 0, wall
    fresh = {(r["condition"], r["trial"]): r for r in result.records}
    differing = sum(fresh.get((r["condition"], r["trial"])) != r for r in committed)
    return len(committed), max(differing, 1), wall


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=Path, default=ROOT / "results" / "comparison" / "runs")
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / "reproduce")
    parser.add_argument("--only", nargs="+", help="names of the run directories to rerun")
    parser.add_argument("--workers", type=int, help="worker processes (default: the cores)")
    args = parser.parse_args(argv)
    names = args.only or sorted(p.name for p in args.runs.iterdir() if (p / CONFIG_FILE).is_file())
    print("| run | records | differing | wall (s) |\n|---|---:|---:|---:|")
    failed = False
    for name in names:
        n, differing, wall = reproduce(args.runs / name, args.out / name, args.workers)
        failed |= differing > 0
        print(f"| {name} | {n} | {differing} | {wall:.0f} |", flush=True)
    print("every record reproduced" if not failed else "SOME RECORDS DIFFER")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

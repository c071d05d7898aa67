"""Rerun committed run directories on the current code and check every per-trial record.

    python scripts/reproduce_runs.py                          # every run under results/comparison/runs
    python scripts/reproduce_runs.py --only oracle random     # some of them
    python scripts/reproduce_runs.py --runs DIR [DIR ...] --out runs/reproduce
    python scripts/reproduce_runs.py --all --first 6           # a quick look: 6 trials per condition of every run

Each run directory's ``config.json`` gives the protocol, the agent and its options; the
run is repeated into ``OUT/<name>/`` (resumable) and its records are compared with the
committed ``trials.jsonl``, trial by trial, to the last digit. The code digests in the
configuration are expected to differ (that is the point); nothing else may. Prints a table
and exits 1 if any record differs. ``--first N`` reruns only the trials ``0 .. N-1`` of each
condition in this process (trials are laid out independently of each other, so they are the
same trials) and writes nothing.

Floating-point kernels differ between processors (NumPy's and torch's SIMD paths for
``sin``, ``exp`` or matrix products on AVX-512 and on AVX2 round differently in the last
bit, and a trial amplifies that), so committed records reproduce exactly only on a machine
of the kind that made them. To check that a code change changes no result on any machine,
run both codes here: ``--dump FILE`` writes the fresh records (each with its run's name),
and ``--against FILE`` compares with such a file instead of the committed records::

    (cd ../old-checkout && python scripts/reproduce_runs.py --all --first 9 --dump /tmp/old.jsonl)
    python scripts/reproduce_runs.py --all --first 9 --against /tmp/old.jsonl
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

from toolreach_env.benchmark import files  # noqa: E402
from toolreach_env.benchmark.protocol import ProtocolConfig, make_trials, records_equal  # noqa: E402
from toolreach_env.benchmark.rundir import CONFIG_FILE, TRIALS_FILE, load_records  # noqa: E402
from toolreach_env.benchmark.runner import RunConfig, run, run_trials  # noqa: E402

COMMITTED = (
    ROOT / "results" / "comparison" / "runs",
    ROOT / "results" / "comparison" / "runs-fresh",
    ROOT / "results" / "ablation" / "runs",
)
"""Every folder of committed run directories (``--all``)."""


def reproduce(
    run_dir: Path, out: Path, workers: int | None, first: int | None = None, reference: list | None = None
) -> tuple[int, int, float, list]:
    """Rerun ``run_dir`` into ``out`` (or its first trials in memory).

    Returns (records compared, differing records, wall seconds, the fresh records); the
    reference is ``reference`` if given, else the committed ``trials.jsonl``.
    """
    stored = json.loads((run_dir / CONFIG_FILE).read_text())
    committed = load_records(run_dir / TRIALS_FILE) if reference is None else reference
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
    if first is None:
        fresh_records = list(run(config, out, resume=True).records)
    else:
        specs = [spec for spec in make_trials(config.protocol) if spec.index < first]
        fresh_records = run_trials(config, specs)
        keys = {spec.key for spec in specs}
        committed = [r for r in committed if (r["condition"], r["trial"]) in keys]
    wall = time.perf_counter() - start
    if records_equal(committed, fresh_records):
        return len(committed), 0, wall, fresh_records
    fresh = {(r["condition"], r["trial"]): r for r in fresh_records}
    differing = sum(fresh.get((r["condition"], r["trial"])) != r for r in committed)
    return len(committed), max(differing, 1), wall, fresh_records


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(allow_abbrev=False, description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--runs", type=Path, nargs="+", default=[COMMITTED[0]], help="folders of run directories"
    )
    parser.add_argument(
        "--all",
        action="store_true",
        help="every committed folder of runs (comparison, fresh seeds, ablation)",
    )
    parser.add_argument(
        "--first", type=int, metavar="N", help="only trials 0..N-1 of each condition, in memory"
    )
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / "reproduce")
    parser.add_argument("--only", nargs="+", help="names of the run directories to rerun")
    parser.add_argument("--workers", type=int, help="worker processes (default: the cores)")
    parser.add_argument(
        "--dump", type=Path, metavar="FILE", help="write the fresh records (JSON lines) to FILE"
    )
    parser.add_argument("--against", type=Path, metavar="FILE", help="compare with records a --dump wrote")
    args = parser.parse_args(argv)
    folders = list(COMMITTED) if args.all else args.runs
    runs = [
        run_dir
        for folder in folders
        for run_dir in sorted(folder.iterdir())
        if (run_dir / CONFIG_FILE).is_file() and (args.only is None or run_dir.name in args.only)
    ]
    against: dict[str, list] = {}
    if args.against is not None:
        for line in args.against.read_text().splitlines():
            row = json.loads(line)
            against.setdefault(row.pop("run"), []).append(row)
    dumped = []
    print("| run | records | differing | wall (s) |\n|---|---:|---:|---:|")
    failed = False
    for run_dir in runs:
        name = f"{run_dir.parent.name}/{run_dir.name}"
        reference = against.get(name, []) if args.against is not None else None
        n, differing, wall, fresh = reproduce(run_dir, args.out / name, args.workers, args.first, reference)
        dumped += [{"run": name, **record} for record in fresh]
        failed |= differing > 0
        print(f"| {name} | {n} | {differing} | {wall:.0f} |", flush=True)
    if args.dump is not None:
        files.write_atomic(args.dump, "".join(json.dumps(row) + "\n" for row in dumped))
    print("every record reproduced" if not failed else "SOME RECORDS DIFFER")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

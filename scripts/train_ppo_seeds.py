"""Train the PPO baseline for several seeds, each in ``models/ppo/seed<K>/``, under ``nice``.

    python scripts/train_ppo_seeds.py                        # seeds 0 1 2, 2,000,000 steps each
    python scripts/train_ppo_seeds.py --seeds 0 1 2 --parallel 3 --timesteps 2000000

Each seed is one ``toolreach train-ppo`` process (``nice -n 19``, so other work keeps the
cores); ``--parallel`` of them run at once. A seed whose directory already holds a run is
resumed from its newest checkpoint (or its final model), so rerunning this command after an
interruption, or with a larger ``--timesteps``, continues where training stopped. Logs go
to ``models/ppo/train_seed<K>.log``.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from baselines.rl.train import latest_checkpoint  # noqa: E402


def command(seed: int, timesteps: int, out: Path, extra: Sequence[str], resume: bool) -> list[str]:
    """The ``toolreach train-ppo`` command line of one seed (run through ``nice -n 19``)."""
    args = [
        "nice", "-n", "19", sys.executable, "-m", "toolreach_env.benchmark.cli", "train-ppo",
        "--seed", str(seed), "--timesteps", str(timesteps), "--out", str(out),
    ]  # fmt: skip
    if resume:
        args.append("--resume")
    return args + list(extra)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--timesteps", type=int, default=2_000_000, help="env steps per seed (default 2000000)")
    parser.add_argument("--parallel", type=int, default=3, help="seeds trained at once (default 3)")
    parser.add_argument("--root", type=Path, default=ROOT / "models" / "ppo")
    parser.add_argument("extra", nargs="*", help="more train-ppo arguments after --, e.g. -- --set n_envs=2")
    args = parser.parse_args(argv)
    pending = list(args.seeds)
    running: list[tuple[int, subprocess.Popen[bytes], float]] = []
    failed = []
    while pending or running:
        while pending and len(running) < args.parallel:
            seed = pending.pop(0)
            out = args.root / f"seed{seed}"
            resume = latest_checkpoint(out) is not None
            args.root.mkdir(parents=True, exist_ok=True)
            log = (args.root / f"train_seed{seed}.log").open("ab")
            cmd = command(seed, args.timesteps, out, args.extra, resume)
            print(f"seed {seed}: {' '.join(cmd)}", flush=True)
            running.append((seed, subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT), time.time()))
        time.sleep(5)
        for item in list(running):
            seed, proc, began = item
            if proc.poll() is not None:
                running.remove(item)
                print(f"seed {seed}: exit {proc.returncode} after {time.time() - began:.0f} s", flush=True)
                if proc.returncode:
                    failed.append(seed)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

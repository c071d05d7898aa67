"""Train an RL baseline for several seeds, each in ``models/<algo>/seed<K>/``, under ``nice``.

    python scripts/train_seeds.py --algo ppo                  # seeds 0 1 2, the file's n_timesteps (10M)
    python scripts/train_seeds.py --algo sac --seeds 0 1 2 --parallel 3 --timesteps 1000000

Each seed is one ``toolreach train --algo ALGO`` process (``nice -n 10``, so other work keeps
the cores); ``--parallel`` of them run at once. A seed whose directory already holds a run
is resumed (``--resume``: from its newest complete state), so rerunning this command after
an interruption, or with a larger ``--timesteps``, continues where training stopped. Logs go
to ``runs/rl-logs/<algo>-seed<K>.log``.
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


def command(
    algo: str, seed: int, timesteps: int | None, out: Path, extra: Sequence[str], resume: bool
) -> list[str]:
    """The ``toolreach train`` command line of one seed (run through ``nice -n 10``)."""
    args = [
        "nice", "-n", "10", sys.executable, "-m", "toolreach_env.benchmark.cli", "train", "--algo", algo,
        "--seed", str(seed), "--out", str(out),
    ]  # fmt: skip
    if timesteps is not None:
        args += ["--timesteps", str(timesteps)]
    if resume:
        args.append("--resume")
    return args + list(extra)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(allow_abbrev=False, description=__doc__.split("\n\n")[0])
    parser.add_argument("--algo", choices=("ppo", "sac"), default="ppo")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--timesteps", type=int, help="env steps per seed (default: n_timesteps of the file)")
    parser.add_argument("--parallel", type=int, default=3, help="seeds trained at once (default 3)")
    parser.add_argument("--root", type=Path, help="default models/<algo>")
    parser.add_argument("extra", nargs="*", help="more `train` arguments after --, e.g. -- --set n_envs=8")
    args = parser.parse_args(argv)
    args.root = args.root or ROOT / "models" / args.algo
    logs = ROOT / "runs" / "rl-logs"
    pending = list(args.seeds)
    running: list[tuple[int, subprocess.Popen[bytes], float]] = []
    failed = []
    while pending or running:
        while pending and len(running) < args.parallel:
            seed = pending.pop(0)
            out = args.root / f"seed{seed}"
            resume = out.is_dir() and any(out.iterdir())
            logs.mkdir(parents=True, exist_ok=True)
            log = (logs / f"{args.algo}-seed{seed}.log").open("ab")
            cmd = command(args.algo, seed, args.timesteps, out, args.extra, resume)
            print(f"seed {seed}: {' '.join(cmd)}", flush=True)
            running.append(
                (seed, subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT), time.time())
            )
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

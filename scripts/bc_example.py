"""Behaviour cloning on a ToolReach Minari dataset, then its evaluation through the benchmark.

Make a dataset of the oracle, train the clone on it, evaluate the clone::

    toolreach dataset --agent oracle --episodes 100 --out datasets
    .venv/bin/python scripts/bc_example.py --datasets datasets --out models/bc-oracle.pt
    toolreach evaluate --agent baselines.bc:make_policy --model models/bc-oracle.pt --seed 100

The script loads the dataset with Minari (``MINARI_DATASETS_PATH`` set to ``--datasets``),
trains :mod:`baselines.bc`'s MLP on the episodes that meet the benchmark's success rule,
writes the model, and prints the ``toolreach evaluate`` command that runs it.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description="Train a behaviour-cloning policy on a ToolReach Minari dataset."
    )
    parser.add_argument(
        "--datasets", type=Path, required=True, help="the Minari datasets root (`toolreach dataset --out`)"
    )
    parser.add_argument(
        "--name", default="toolreach/oracle-v0", help="the dataset's id (default toolreach/oracle-v0)"
    )
    parser.add_argument("--out", type=Path, required=True, help="the model file to write (.pt)")
    parser.add_argument("--epochs", type=int, default=20, help="passes over the transitions (default 20)")
    parser.add_argument("--all-episodes", action="store_true", help="train on failed episodes too")
    args = parser.parse_args(argv)

    os.environ["MINARI_DATASETS_PATH"] = str(args.datasets)
    import minari

    from baselines.bc import BCConfig, save_model, train

    try:
        dataset = minari.load_dataset(args.name)
    except FileNotFoundError as exc:
        parser.error(str(exc))
    model = train(dataset, BCConfig(epochs=args.epochs, successful_only=not args.all_episodes))
    path = save_model(model, args.out)
    print(
        f"wrote {path}: trained on {model['transitions']} transitions, final mean squared error {model['loss']:.4f}"
    )
    print(f"evaluate it: toolreach evaluate --agent baselines.bc:make_policy --model {path} --seed 100")
    return 0


if __name__ == "__main__":
    sys.exit(main())

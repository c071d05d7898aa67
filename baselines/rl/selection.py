"""Checkpoint selection on tuning seeds: which saved state of a run the comparison evaluates.

A run's score on the comparison seed must not choose the model that is scored on it. So
every intact saved state of a run directory (each kept checkpoint and the final model) is
evaluated on a fixed set of tuning trials (base seed >= 100, the benchmark's seeds are
0-9; by default 9 trials per condition, one per speed level, 3000 steps: the protocol's
trials on another seed) and ranked by :func:`~baselines.rl.tune.tuning_score` (success,
then pick rate, then final error); the best (a tie: the later state) is copied, with its
statistics, to ``RUN/best/model.zip`` and evaluated on the comparison seed like any model::

    python -m baselines.rl.selection RUN [--seed 100] [--trials 9] [--steps 3000]
    toolreach evaluate --agent sac --model RUN/best/model.zip --seed 0 ...

``RUN/selection.json`` lists every candidate (env steps, file, sha256, the evaluation, the
score) and the one chosen; a candidate already evaluated there with the same file and
trials is not evaluated again (a rerun after more training evaluates the new states only).
For a choice among many states train with a larger ``keep_checkpoints`` (each SAC or PPO
checkpoint is a few MB; the replay buffer is kept for the newest only).
"""

from __future__ import annotations

import argparse
import shutil
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from baselines.rl.policy import load_model, stats_path
from baselines.rl.saving import (
    CHECKPOINT_DIR,
    DIGESTS_KEY,
    MODEL_FILE,
    checkpoint_problem,
    checkpoints,
    file_sha256,
    final_model_intact,
    read_state,
)
from baselines.rl.search import FIRST_TUNING_SEED
from toolreach_env.benchmark.errors import RunError
from toolreach_env.benchmark.files import atomic_path, write_json

__all__ = ["BEST_DIR", "SELECTION_FILE", "Selection", "candidates", "main", "select_checkpoint"]

BEST_DIR = "best"
SELECTION_FILE = "selection.json"


@dataclass(frozen=True)
class Selection:
    """The outcome of :func:`select_checkpoint`.

    Attributes:
        best: ``RUN/best/model.zip``, the chosen state's copy (statistics beside it).
        steps: the chosen state's env steps.
        score: its tuning score.
        rows: every candidate, oldest first (as in ``selection.json``).
    """

    best: Path
    steps: int
    score: float
    rows: list[dict[str, Any]]


def candidates(run: Path) -> list[tuple[int, Path]]:
    """``(env steps, path)`` of ``run``'s intact saved states, oldest first; the final model replaces a checkpoint of its step count."""
    recorded = read_state(run).get(DIGESTS_KEY)
    found = {
        steps: path
        for steps, path in checkpoints(run / CHECKPOINT_DIR)
        if checkpoint_problem(path, recorded if isinstance(recorded, Mapping) else None) is None
    }
    final = final_model_intact(run)
    if final is not None:
        found[final] = run / MODEL_FILE
    return sorted(found.items())


def _run_settings(run: Path) -> tuple[str, Mapping[str, Any]]:
    """The run's algorithm and hyperparameters (its ``config.yaml``)."""
    import yaml

    config_path = run / "config.yaml"
    if not config_path.is_file():
        raise RunError(f"run={str(run)!r} holds no training run (no config.yaml)")
    config = yaml.safe_load(config_path.read_text()) or {}
    return str(config["algo"]), config["hyperparams"]


def _evaluate(path: Path, algo: str, hp: Mapping[str, Any], trials: Mapping[str, int]) -> dict[str, Any]:
    from baselines.rl.callbacks import evaluate_on_trials

    model, normalizer = load_model(path, algo)
    return evaluate_on_trials(
        model,
        normalizer,
        hp["conditions"],
        hp["env_kwargs"],
        trials["n_trials"],
        trials["n_steps"],
        trials["seed"],
    )


def select_checkpoint(
    run_dir: str | Path,
    *,
    seed: int = FIRST_TUNING_SEED,
    n_trials: int = 9,
    n_steps: int = 3000,
    log: Callable[[str], None] | None = None,
) -> Selection:
    """Evaluate ``run_dir``'s saved states on tuning trials and publish the best as ``best/model.zip``.

    Raises:
        RunError: ``seed`` below :data:`~baselines.rl.search.FIRST_TUNING_SEED` (a
            comparison seed), or a run without config or saved states.
    """
    from baselines.rl.tune import tuning_score

    if seed < FIRST_TUNING_SEED:
        raise RunError(f"seed={seed} is a comparison seed: select on a tuning seed (>= {FIRST_TUNING_SEED})")
    run = Path(run_dir)
    algo, hp = _run_settings(run)
    states = candidates(run)
    if not states:
        raise RunError(f"run={str(run)!r} has no intact saved state to select from")
    trials = {"seed": seed, "n_trials": n_trials, "n_steps": n_steps}
    done = _previous(run, trials)
    rows: list[dict[str, Any]] = []
    for steps, path in states:
        digest = file_sha256(path)
        result = done.get(digest)
        if result is None:
            result = _evaluate(path, algo, hp, trials)
        rows.append({"steps": steps, "file": str(path.relative_to(run)), "sha256": digest, "evaluation": result,
                     "score": tuning_score(result)})  # fmt: skip
        (log or _stderr)(f"select: {path.name} at {steps} env steps: score {rows[-1]['score']:.4f}")
        write_json(run / SELECTION_FILE, {"trials": trials, "candidates": rows, "chosen": None})
    chosen = max(rows, key=lambda row: (row["score"], row["steps"]))
    best = _publish(run, run / chosen["file"])
    write_json(run / SELECTION_FILE, {"trials": trials, "candidates": rows, "chosen": chosen["steps"]})
    return Selection(best, int(chosen["steps"]), float(chosen["score"]), rows)


def _previous(run: Path, trials: Mapping[str, int]) -> dict[str, dict[str, Any]]:
    """Evaluations of an earlier selection on the same trials, by model sha256."""
    import json

    path = run / SELECTION_FILE
    try:
        stored = json.loads(path.read_text()) if path.is_file() else {}
    except (json.JSONDecodeError, UnicodeDecodeError):
        return {}
    if not isinstance(stored, dict) or stored.get("trials") != dict(trials):
        return {}
    return {row["sha256"]: row["evaluation"] for row in stored.get("candidates", [])}


def _publish(run: Path, source: Path) -> Path:
    """Copy ``source`` and its statistics to ``run/best/model.zip`` (the model first)."""
    best = run / BEST_DIR / MODEL_FILE
    best.parent.mkdir(exist_ok=True)
    for copy_from, copy_to in ((source, best), (stats_path(source), stats_path(best))):
        with atomic_path(copy_to) as tmp:
            shutil.copyfile(copy_from, tmp)
    return best


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    """``python -m baselines.rl.selection RUN``: select and print the chosen state."""
    parser = argparse.ArgumentParser(
        prog="python -m baselines.rl.selection", description=(__doc__ or "").splitlines()[0]
    )
    parser.add_argument("run", type=Path, help="a training run directory")
    parser.add_argument(
        "--seed", type=int, default=FIRST_TUNING_SEED, help="base seed of the tuning trials (>= 100)"
    )
    parser.add_argument(
        "--trials", type=int, default=9, help="trials per condition (default 9, one per speed)"
    )
    parser.add_argument("--steps", type=int, default=3000, help="env steps per trial (default 3000)")
    args = parser.parse_args(argv)
    try:
        chosen = select_checkpoint(args.run, seed=args.seed, n_trials=args.trials, n_steps=args.steps)
    except RunError as exc:
        print(f"selection: error: {exc}", file=sys.stderr)
        return 2
    print(f"chosen: {chosen.steps} env steps, score {chosen.score:.4f} -> {chosen.best}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""A small Optuna search of PPO or SAC hyperparameters, at a reduced budget, on tuning trials only.

    python scripts/tune_rl.py --algo ppo [--trials 8] [--timesteps 60000] [--eval-every 20000]

rl-baselines3-zoo's way: a TPE sampler proposes settings, each trial trains from
``hyperparams/<algo>.yml`` with them for ``--timesteps`` env steps and is evaluated every
``--eval-every`` steps on a fixed set of protocol trials with base seed 100 (the tuning
trials: never the benchmark's base seeds 0-9, nor the training evaluation's 1000); a median
pruner stops trials whose evaluation falls below the median of earlier trials at the same
step. The score is the evaluation success (fraction of trials succeeding) plus a tenth of
the pick rate, minus the mean final tip-ball error / 10,000 px: success decides, the pick
rate and then the error only break ties (at a small budget most trials succeed nowhere; the
error alone cannot tell policies apart before a grasp, since a free tool's tip moves on its
own). The study lives in ``runs/tune/<algo>.db`` (SQLite), so an interrupted search resumes;
the table goes to ``results/tuning/<algo>.md`` and ``.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

TUNING_SEED = 100
"""Base seed of the tuning trials (the benchmark uses 0-9, the training evaluation 1000)."""


def sample(trial: Any, algo: str) -> dict[str, Any]:
    """Overrides of ``hyperparams/<algo>.yml`` for one trial."""
    if algo == "ppo":
        return {
            "learning_rate": trial.suggest_float("learning_rate", 3e-5, 1e-3, log=True),
            "gamma": trial.suggest_categorical("gamma", [0.9, 0.95, 0.98, 0.99]),
            "gae_lambda": trial.suggest_categorical("gae_lambda", [0.9, 0.95, 1.0]),
            "n_epochs": trial.suggest_categorical("n_epochs", [3, 5, 10]),
            "batch_size": trial.suggest_categorical("batch_size", [64, 128, 256]),
            "clip_range": trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3]),
            "ent_coef": trial.suggest_float("ent_coef", 1e-8, 1e-2, log=True),
            "policy_kwargs.net_arch": {
                "small": {"pi": [64, 64], "vf": [64, 64]},
                "medium": {"pi": [128, 128], "vf": [128, 128]},
            }[trial.suggest_categorical("net_arch", ["small", "medium"])],
        }
    return {
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 1.5e-3, log=True),
        "gamma": trial.suggest_categorical("gamma", [0.9, 0.95, 0.98]),
        "tau": trial.suggest_categorical("tau", [0.005, 0.02, 0.05]),
        "batch_size": trial.suggest_categorical("batch_size", [128, 256]),
        "gradient_steps": trial.suggest_categorical("gradient_steps", [2, 4]),
        "policy_kwargs.net_arch": {"small": [128, 128], "medium": [256, 256]}[
            trial.suggest_categorical("net_arch", ["small", "medium"])
        ],
    }


def objective(trial: Any, args: argparse.Namespace) -> float:
    import optuna
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    from baselines.rl.callbacks import evaluate_on_trials
    from baselines.rl.hyperparams import read_hyperparameters
    from baselines.rl.policy import ObsNormalizer
    from baselines.rl.train import build_model

    torch.set_num_threads(1)
    overrides = {**sample(trial, args.algo), "eval_freq": 0}
    if args.algo == "sac":
        overrides["learning_starts"] = min(10_000, args.timesteps // 4)
        overrides["buffer_size"] = max(args.timesteps, 10_000)
    hp = read_hyperparameters(args.algo, overrides=overrides)
    model = build_model(args.algo, hp, seed=trial.number)

    class Evaluate(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.next = args.eval_every
            self.last: dict[str, Any] = {}

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            if self.model.num_timesteps < self.next:
                return
            self.next += args.eval_every
            result = evaluate_on_trials(
                self.model,
                ObsNormalizer.from_vec_normalize(self.model.get_env()),
                hp["conditions"],
                hp["env_kwargs"],
                args.eval_trials,
                args.eval_steps,
                TUNING_SEED,
            )
            self.last = result
            score = _score(result)
            trial.report(score, int(self.model.num_timesteps))
            trial.set_user_attr("success", result["success"])
            trial.set_user_attr("error", result["error"])
            trial.set_user_attr("picked", result["picked"])
            trial.set_user_attr("steps", int(self.model.num_timesteps))
            if trial.should_prune():
                raise optuna.TrialPruned()

    evaluate = Evaluate()
    began = time.perf_counter()
    try:
        model.learn(args.timesteps, callback=evaluate)
    finally:
        model.get_env().close()
        trial.set_user_attr("wall_s", round(time.perf_counter() - began, 1))
    return _score(evaluate.last)


def _score(result: dict[str, Any]) -> float:
    return result["success"] + 0.1 * result["picked"] - result["error"] / 10_000.0


def table(study: Any) -> str:
    rows = [
        "| # | state | steps | success | picked | final error (px) | score | settings |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for t in sorted(study.trials, key=lambda t: t.number):
        a = t.user_attrs
        score = (
            f"{t.value:.4f}"
            if t.value is not None
            else (f"{max(t.intermediate_values.values()):.4f}" if t.intermediate_values else "-")
        )
        settings = ", ".join(
            f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in t.params.items()
        )
        rows.append(
            f"| {t.number} | {t.state.name.lower()} | {a.get('steps', '-')} | {a.get('success', float('nan')):.3f} |"
            f" {a.get('picked', float('nan')):.3f} |"
            f" {a.get('error', float('nan')):.0f} | {score} | {settings} |"
        )
    return "\n".join(rows)


def main() -> None:
    import optuna

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", choices=("ppo", "sac"), required=True)
    parser.add_argument(
        "--trials",
        type=int,
        default=8,
        help="Optuna trials in all (a resumed study counts its finished ones)",
    )
    parser.add_argument("--timesteps", type=int, default=60_000, help="env steps per trial")
    parser.add_argument(
        "--eval-every", type=int, default=20_000, help="env steps between evaluations (pruning points)"
    )
    parser.add_argument(
        "--eval-trials", type=int, default=3, help="tuning trials per condition per evaluation"
    )
    parser.add_argument("--eval-steps", type=int, default=1000, help="env steps per tuning trial")
    parser.add_argument("--db", type=Path, default=None, help="study storage (default runs/tune/<algo>.db)")
    parser.add_argument("--out", type=Path, default=Path("results/tuning"))
    args = parser.parse_args()
    db = args.db or Path("runs/tune") / f"{args.algo}.db"
    db.parent.mkdir(parents=True, exist_ok=True)
    study = optuna.create_study(
        study_name=f"toolreach-{args.algo}",
        storage=f"sqlite:///{db}",
        load_if_exists=True,
        direction="maximize",
        sampler=optuna.samplers.TPESampler(seed=0, n_startup_trials=4),
        pruner=optuna.pruners.MedianPruner(n_startup_trials=3, n_warmup_steps=args.eval_every),
    )
    done = sum(
        t.state in (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED) for t in study.trials
    )
    if done < args.trials:
        study.optimize(lambda t: objective(t, args), n_trials=args.trials - done, catch=(ValueError,))
    text = table(study)
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    best = study.best_trial if any(t.value is not None for t in study.trials) else None
    summary = {
        "algo": args.algo,
        "budget": {k: getattr(args, k) for k in ("timesteps", "eval_every", "eval_trials", "eval_steps")},
        "tuning_seed": TUNING_SEED,
        "best": {"number": best.number, "params": best.params, "value": best.value} if best else None,
        "trials": [
            {"number": t.number, "state": t.state.name, "params": t.params, "value": t.value, **t.user_attrs}
            for t in study.trials
        ],
    }
    for name, content in (
        (f"{args.algo}.md", text + "\n"),
        (f"{args.algo}.json", json.dumps(summary, indent=2) + "\n"),
    ):
        tmp = args.out / f".{name}.tmp"
        tmp.write_text(content)
        tmp.replace(args.out / name)


if __name__ == "__main__":
    main()

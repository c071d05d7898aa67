"""The ``toolreach train-<algo>`` subcommands (today ``train-ppo``).

Registered through the ``toolreach.commands`` entry points of ``pyproject.toml``. Importing
this module imports neither torch nor stable-baselines3: the ``toolreach`` command loads it
on every call.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from baselines.rl.algos import hyperparams_path
from toolreach_env.benchmark.arguments import add_key_values, non_negative_int, positive_int
from toolreach_env.benchmark.errors import RunError

__all__ = ["add_train", "add_train_ppo"]


def _hyperparameter_value(raw: str) -> Any:
    """A ``--set`` value, read as JSON or YAML (imported only when the option is used)."""
    from baselines.rl.hyperparams import parse_value

    return parse_value(raw)


def add_train(commands: Any, algo: str) -> None:
    """Add ``toolreach train-<algo>``."""
    name = algo.upper()
    parser = commands.add_parser(
        f"train-{algo}",
        help=f"train the {name} baseline (stable-baselines3)",
        description=(
            f"Train the {name} baseline (stable-baselines3) on the vector observation with the"
            " dense reward; the model, its normalisation statistics, checkpoints, logs and the"
            f" full config go to --out. Evaluate it with `toolreach evaluate --agent {algo}"
            " --model OUT/model.zip`."
        ),
    )
    parser.add_argument(
        "--timesteps",
        type=positive_int,
        help="env-step budget (default: n_timesteps of the hyperparameter file)",
    )
    parser.add_argument("--seed", type=non_negative_int, default=0, help="seed (default 0)")
    parser.add_argument("--out", type=Path, help=f"run directory (default models/{algo}/seed<SEED>)")
    parser.add_argument(
        "--config",
        type=Path,
        help=f"hyperparameter file (default baselines/rl/hyperparams/{hyperparams_path(algo).name})",
    )
    add_key_values(
        parser,
        "--set",
        "override one hyperparameter, e.g. --set n_envs=2 --set policy_kwargs.net_arch=[64,64] (repeatable)",
        parse=_hyperparameter_value,
    )
    parser.add_argument("--resume", action="store_true", help="continue from the newest checkpoint in --out")
    parser.add_argument("--progress", action="store_true", help="show a progress bar")
    parser.add_argument("--verbose", type=int, default=0, help="SB3 verbosity (default 0)")
    parser.set_defaults(handler=_train, algo=algo)


def add_train_ppo(commands: Any) -> None:
    """Add ``toolreach train-ppo``."""
    add_train(commands, "ppo")


def _train(args: argparse.Namespace) -> int:
    try:
        import stable_baselines3  # noqa: F401
    except ModuleNotFoundError:
        raise RunError(
            'stable-baselines3 is not installed; install the rl extra: pip install -e ".[rl]"'
        ) from None
    from baselines.rl.hyperparams import read_hyperparameters
    from baselines.rl.train import train

    hyperparams = read_hyperparameters(args.algo, args.config, dict(args.set))
    out = args.out or Path("models") / args.algo / f"seed{args.seed}"
    result = train(
        args.algo,
        hyperparams,
        out,
        args.timesteps,
        args.seed,
        resume=args.resume,
        progress=args.progress,
        verbose=args.verbose,
    )
    print(
        f"trained {result.num_timesteps} env steps ({result.session_steps} now, "
        f"{result.steps_per_second:.0f} steps/s) -> {result.model_path}"
    )
    return 0

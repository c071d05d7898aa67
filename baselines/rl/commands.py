"""The ``toolreach train`` subcommand (and its alias ``train-ppo``).

Registered through the ``toolreach.commands`` entry points of ``pyproject.toml``. Importing
this module imports neither torch nor stable-baselines3: the ``toolreach`` command loads it
on every call.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from baselines.rl.algos import ALGOS
from baselines.rl.envs import VEC_ENVS
from toolreach_env.benchmark.arguments import add_key_values, non_negative_int, positive_int
from toolreach_env.benchmark.errors import RunError, install_hint

__all__ = ["add_train", "add_train_command", "add_train_ppo"]

EXIT_INTERRUPTED = 130


def _hyperparameter_value(raw: str) -> Any:
    """A ``--set`` value, read as JSON or YAML (imported only when the option is used)."""
    from baselines.rl.hyperparams import parse_value

    return parse_value(raw)


def add_train(commands: Any, name: str = "train", algo: str | None = None) -> None:
    """Add ``toolreach <name>``: ``--algo`` chooses the algorithm unless ``algo`` fixes it."""
    what = algo.upper() if algo else "an RL baseline"
    parser = commands.add_parser(
        name,
        help=f"train {what} (stable-baselines3)" + (" (alias of `train --algo ppo`)" if algo else ""),
        description=(
            f"Train {what} (stable-baselines3) on the vector observation with the dense reward;"
            " the model, its normalisation statistics, checkpoints, curves, TensorBoard logs and"
            " the full config go to --out. Evaluate it with `toolreach evaluate --agent ALGO"
            " --model OUT/model.zip`."
        ),
    )
    if algo is None:
        parser.add_argument(
            "--algo",
            choices=tuple(ALGOS),
            default="ppo",
            help=f"one of {', '.join(ALGOS)} (default ppo)",
        )
    _add_run_options(parser)
    _add_ray_options(parser)
    _add_setting_options(parser)
    _add_session_options(parser)
    parser.set_defaults(handler=_train, **({"algo": algo} if algo else {}))


def _add_run_options(parser: argparse.ArgumentParser) -> None:
    """What is trained where: budget, seed, run directory."""
    parser.add_argument(
        "--timesteps",
        type=positive_int,
        help="total env-step budget (default: n_timesteps of the hyperparameter file)",
    )
    parser.add_argument("--seed", type=non_negative_int, default=0, help="seed (default 0)")
    parser.add_argument(
        "--out",
        type=Path,
        help="run directory (default models/ALGO/seed<SEED>; with --backend ray models/tune-ALGO)",
    )


def _add_ray_options(parser: argparse.ArgumentParser) -> None:
    """``--backend ray``: each seed a Ray Tune trial."""
    parser.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="local (this process) or ray: each of --seeds is a Ray Tune trial (the ray extra; as `toolreach tune-rl`)",
    )
    parser.add_argument(
        "--seeds",
        type=non_negative_int,
        nargs="+",
        help="with --backend ray: the training seeds (default: --seed)",
    )
    parser.add_argument(
        "--address", help="with --backend ray: the cluster's head, HOST:PORT (default: a local Ray instance)"
    )
    parser.add_argument(
        "--ray-cpus",
        type=positive_int,
        metavar="N",
        help="with --backend ray: CPUs of the local Ray instance",
    )


def _add_setting_options(parser: argparse.ArgumentParser) -> None:
    """The hyperparameters: a file, single overrides, the vectorised env."""
    parser.add_argument(
        "--config", type=Path, help="hyperparameter file (default baselines/rl/hyperparams/ALGO.yml)"
    )
    add_key_values(
        parser,
        "--set",
        "override one hyperparameter, e.g. --set n_envs=8 --set policy_kwargs.net_arch=[64,64] (repeatable)",
        parse=_hyperparameter_value,
    )
    parser.add_argument(
        "--vec-env",
        choices=VEC_ENVS,
        help="batched (every scene in this process) or subproc (one worker process each); default: the file's vec_env",
    )


def _add_session_options(parser: argparse.ArgumentParser) -> None:
    """How this call runs: resume, progress output, SB3's verbosity."""
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue from the newest complete state in --out (a run stopped before its first checkpoint starts over)",
    )
    parser.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress output (default: a bar on a TTY, else a line a minute)",
    )
    parser.add_argument(
        "--progress", action="store_true", help=argparse.SUPPRESS
    )  # the old flag: now the default
    parser.add_argument("--verbose", type=int, default=0, help="SB3 verbosity (default 0)")


def add_train_command(commands: Any) -> None:
    """Add ``toolreach train``."""
    add_train(commands)


def add_train_ppo(commands: Any) -> None:
    """Add ``toolreach train-ppo`` (``train --algo ppo``)."""
    add_train(commands, "train-ppo", "ppo")


def _train(args: argparse.Namespace) -> int:
    try:
        import stable_baselines3  # noqa: F401
    except ModuleNotFoundError:
        raise RunError(f"stable-baselines3 is not installed; {install_hint('rl')}") from None
    from baselines.rl.hyperparams import read_hyperparameters
    from baselines.rl.train import OutDirError, TrainingInterrupted, train

    overrides = dict(args.set)
    if args.vec_env is not None:
        overrides["vec_env"] = args.vec_env
    if args.backend == "ray":
        from baselines.rl.tune import run_training_trials

        args.seeds = args.seeds or [args.seed]
        return run_training_trials(args, overrides)
    if args.seeds is not None or args.address is not None or args.ray_cpus is not None:
        raise RunError(
            "--seeds, --address and --ray-cpus need --backend ray (one local training has one --seed)"
        )
    hyperparams = read_hyperparameters(args.algo, args.config, overrides)
    out = args.out or Path("models") / args.algo / f"seed{args.seed}"
    try:
        result = train(
            args.algo,
            hyperparams,
            out,
            args.timesteps,
            args.seed,
            resume=args.resume,
            progress=not args.no_progress,
            verbose=args.verbose,
            log=(lambda line: None) if args.no_progress else None,
        )
    except TrainingInterrupted as exc:
        print(f"toolreach: {exc}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OutDirError as exc:  # the API's out_dir= and resume=True, in this command's words
        raise RunError(exc.worded(f"--out {exc.out}", "--out", "--resume")) from None
    print(
        f"trained {result.num_timesteps} env steps ({result.session_steps} now, "
        f"{result.steps_per_second:.0f} steps/s) -> {result.model_path}"
    )
    return 0

"""Training seeds and hyperparameter searches of the RL baselines on Ray Tune.

``toolreach tune-rl --algo ppo --seeds 0 1 2`` trains one run per seed, each a Tune trial
that reserves the CPUs of its ``n_envs`` environment processes; ``--grid KEY=V1,V2`` and
``--search KEY=DIST:ARGS`` (with ``--samples``) vary hyperparameters (the keys of ``--set``,
e.g. ``learning_rate`` or ``policy_kwargs.net_arch``). Each trial calls
:func:`baselines.rl.train.train` into ``OUT/<point>/seed<N>`` (an ordinary training run
directory) and reports every protocol evaluation of ``eval.jsonl`` to Tune as ``success``
at ``steps``, so ASHA or median stopping (``--scheduler``) can end poor trials early.
``--resume`` continues the Tune experiment, and each unfinished trial continues from its
newest checkpoint.

The trials write their run directories where they run: on a cluster of several machines
``OUT`` must be on a shared file system (or use one machine).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from toolreach_env.benchmark.arguments import add_key_values, non_negative_int, positive_int
from toolreach_env.benchmark.errors import RunError, RunInterrupted

__all__ = ["SCHEDULERS", "add_tune_rl", "train_trial", "tune_training"]

SCHEDULERS = ("fifo", "asha", "median")
"""Trial schedulers: run every trial to its budget, ASHA, or median stopping."""
POLL_SECONDS = 1.0
"""How often a trial looks for new evaluation lines."""


def _point_name(params: Mapping[str, Any]) -> str:
    from toolreach_env.benchmark.sweep import point_name

    return point_name(params) if params else "default"


def train_trial(
    config: dict[str, Any],
    *,
    algo: str,
    hyperparams_file: str | None,
    overrides: Mapping[str, Any],
    names: Sequence[str],
    out: str,
    timesteps: int | None,
) -> None:  # pragma: no cover - runs as a Tune trial
    """One Tune trial: :func:`~baselines.rl.train.train` one seed, reporting its evaluations.

    Training runs in a thread; this one reads ``eval.jsonl`` as it grows and reports each
    line to Tune (``success``, ``steps``), then the final step count.
    """
    from ray import tune

    from baselines.rl.hyperparams import read_hyperparameters
    from baselines.rl.train import EVAL_FILE, latest_checkpoint, train

    params = {name: config[name] for name in names}
    seed = int(config["seed"])
    hyperparams = read_hyperparameters(algo, hyperparams_file, {**overrides, **params})
    run_dir = Path(out) / _point_name(params) / f"seed{seed}"
    resume = run_dir.is_dir() and latest_checkpoint(run_dir) is not None
    if run_dir.is_dir() and not resume:
        shutil.rmtree(run_dir)  # this trial's own earlier attempt, which saved nothing to resume from
    outcome: dict[str, Any] = {}

    def work() -> None:
        try:
            outcome["result"] = train(algo, hyperparams, run_dir, timesteps, seed, resume=resume)
        except BaseException as exc:  # noqa: BLE001 - re-raised in the trial's thread
            outcome["error"] = exc

    thread = threading.Thread(target=work, daemon=True)
    thread.start()
    eval_path, reported, last = run_dir / EVAL_FILE, 0, None
    while True:
        finished = not thread.is_alive()
        lines = eval_path.read_text().splitlines() if eval_path.is_file() else []
        for line in lines[reported:]:
            try:
                last = json.loads(line)
            except json.JSONDecodeError:
                break  # a line being written: read it next time
            reported += 1
            tune.report({"success": last["success"], "steps": last["steps"], "seed": seed})
        if finished:
            break
        time.sleep(POLL_SECONDS)
    if "error" in outcome:
        raise outcome["error"]
    result = outcome["result"]
    if last is None or last["steps"] != result.num_timesteps:
        success = math.nan if last is None else last["success"]
        tune.report(
            {"success": success, "steps": result.num_timesteps, "seed": seed, "model": str(result.model_path)}
        )


def _scheduler(name: str, timesteps: int, grace: int) -> Any:
    from ray.tune.schedulers import ASHAScheduler, FIFOScheduler, MedianStoppingRule

    if name == "asha":
        return ASHAScheduler(time_attr="steps", max_t=timesteps, grace_period=max(1, grace))
    if name == "median":
        return MedianStoppingRule(time_attr="steps", grace_period=max(1, grace), min_samples_required=2)
    return FIFOScheduler()


def tune_training(
    algo: str,
    out: str | os.PathLike[str],
    *,
    seeds: Sequence[int],
    timesteps: int | None = None,
    hyperparams_file: str | os.PathLike[str] | None = None,
    overrides: Mapping[str, Any] | None = None,
    grid: Sequence[tuple[str, Sequence[Any]]] = (),
    search: Sequence[tuple[str, Sequence[Any]]] = (),
    samples: int = 8,
    scheduler: str = "fifo",
    address: str | None = None,
    ray_cpus: int | None = None,
    resume: bool = False,
) -> list[dict[str, Any]]:
    """Train ``algo`` for every seed (and hyperparameter point) as Ray Tune trials into ``out``.

    Returns one dict per trial (params, seed, steps, last evaluation success, run
    directory), best first.

    Raises:
        RunError: bad input (the hyperparameters are checked before anything runs), Ray
            missing, an existing experiment without ``resume``, or a failed trial.
    """
    from baselines.rl.hyperparams import read_hyperparameters
    from toolreach_env.benchmark.ray_backend import ray_session, require_ray
    from toolreach_env.benchmark.sweep import check_distribution, quiet_tune, search_space

    require_ray(address, what="toolreach tune-rl")
    if scheduler not in SCHEDULERS:
        raise RunError(f"scheduler={scheduler!r} is invalid: expected one of {', '.join(SCHEDULERS)}")
    if grid and search:
        raise RunError("give --grid or --search options, not both")
    if search and len(seeds) != 1:
        raise RunError("a --search trains each sampled point on one seed: give one --seeds value")
    if len(set(seeds)) != len(seeds) or not seeds:
        raise RunError(f"--seeds must be distinct, got {' '.join(map(str, seeds))}")
    overrides = dict(overrides or {})
    for name, dist in search:
        check_distribution(name, dist)
    names = [name for name, _ in [*grid, *search]]
    # every hyperparameter value must be accepted before any trial starts
    points = [{name: values[0] for name, values in grid}] + [
        {name: v} for name, values in grid for v in values
    ]
    if search:
        points = [{name: args[0] for name, (_, *args) in search}]
    for point in points:
        hyperparams = read_hyperparameters(algo, hyperparams_file, {**overrides, **point})
    out = Path(out).resolve()  # Tune runs each trial in a folder of its own
    experiment = out / "tune" / "train"
    if experiment.exists() and not resume:
        raise RunError(
            f"{out} already holds a Tune experiment; pass --resume to continue it or choose another --out"
        )
    from ray import tune

    cpus = max(1, int(hyperparams["n_envs"]))
    trainable = tune.with_resources(
        tune.with_parameters(
            train_trial,
            algo=algo,
            hyperparams_file=None if hyperparams_file is None else str(Path(hyperparams_file).resolve()),
            overrides=overrides,
            names=names,
            out=str(out),
            timesteps=timesteps,
        ),  # fmt: skip
        {"cpu": cpus},
    )
    budget = timesteps or int(hyperparams["n_timesteps"])
    grace = int(hyperparams["eval_freq"]) or budget
    with ray_session(address, ray_cpus or os.cpu_count(), worker_logs=False):
        if resume and tune.Tuner.can_restore(experiment):
            tuner = tune.Tuner.restore(
                str(experiment), trainable, resume_unfinished=True, restart_errored=True
            )
        else:
            space = {
                "seed": tune.grid_search(list(seeds)) if not search else seeds[0],
                **search_space(grid, search),
            }
            search_alg = None
            if search:
                import optuna
                from ray.tune.search.optuna import OptunaSearch

                optuna.logging.set_verbosity(optuna.logging.WARNING)
                search_alg = OptunaSearch(sampler=optuna.samplers.TPESampler(seed=seeds[0]))
            tuner = tune.Tuner(
                trainable,
                param_space=space,
                tune_config=tune.TuneConfig(
                    metric="success",
                    mode="max",
                    search_alg=search_alg,
                    scheduler=_scheduler(scheduler, budget, grace),
                    num_samples=samples if search else 1,
                ),
                run_config=tune.RunConfig(
                    name="train", storage_path=str(out / "tune"), verbose=0, callbacks=[_progress_callback()]
                ),
            )
        with quiet_tune():
            results = tuner.fit()
    if results.num_terminated + results.num_errors < len(results):  # Tune stopped on SIGINT
        raise RunInterrupted("the training trials were interrupted; continue with --resume")
    rows = []
    for result in results:
        if result.error is not None:
            cause = getattr(result.error, "cause", None) or result.error
            raise RunError(
                f"a training trial failed ({type(cause).__name__}): {cause}; fix it and continue with --resume"
            )
        params = {name: result.config[name] for name in names}
        seed = int(result.config["seed"])
        metrics = result.metrics or {}
        rows.append(
            {
                "params": params,
                "seed": seed,
                "steps": metrics.get("steps"),
                "success": metrics.get("success"),
                "run": str(out / _point_name(params) / f"seed{seed}"),
            }
        )
    rows.sort(
        key=lambda r: (
            -(r["success"] if r["success"] is not None and r["success"] == r["success"] else -1.0),
            r["run"],
        )
    )
    return rows


def _progress_callback() -> Any:
    from ray import tune

    class ReportLines(tune.Callback):
        """One line per evaluation report on stderr."""

        def on_trial_result(
            self, iteration: int, trials: list, trial: Any, result: dict, **info: Any
        ) -> None:
            shown = ", ".join(f"{k}={v}" for k, v in sorted(trial.config.items()))
            print(
                f"tune-rl: {shown}: {result['steps']} steps, success {result['success']:.3f}", file=sys.stderr
            )

    return ReportLines()


def add_tune_rl(commands: Any) -> None:
    """Add ``toolreach tune-rl``."""
    from baselines.rl.algos import ALGOS
    from toolreach_env.benchmark.sweep import parse_grid, parse_search

    parser = commands.add_parser(
        "tune-rl",
        help="train RL baseline seeds or search hyperparameters on Ray Tune (needs the ray extra)",
        description=(
            "Train an RL baseline for several seeds, over a hyperparameter grid (--grid) or an"
            " Optuna search (--search, --samples), as Ray Tune trials: each trial is a training"
            " run directory OUT/<point>/seed<N>, reserves n_envs CPUs, and reports its protocol"
            " evaluations (success) to Tune, so --scheduler asha or median stops poor trials early."
        ),
    )
    parser.add_argument("--algo", choices=tuple(ALGOS), default="ppo", help="algorithm (default ppo)")
    parser.add_argument(
        "--seeds", type=non_negative_int, nargs="+", default=[0], help="training seeds (default 0)"
    )
    parser.add_argument(
        "--timesteps", type=positive_int, help="env-step budget per trial (default: the file's n_timesteps)"
    )
    parser.add_argument("--config", type=Path, help="hyperparameter file (default: the committed one)")
    add_key_values(
        parser, "--set", "fix one hyperparameter for every trial (repeatable)", parse=_hyperparameter_value
    )
    parser.add_argument("--grid", type=parse_grid, action="append", default=[], metavar="KEY=V1,V2,...",
                        help="a hyperparameter and its values; every combination x every seed is a trial")  # fmt: skip
    parser.add_argument("--search", type=parse_search, action="append", default=[], metavar="KEY=DIST:ARGS",
                        help="a hyperparameter Optuna draws: uniform/loguniform/int:LOW:HIGH or choice:A,B")  # fmt: skip
    parser.add_argument("--samples", type=positive_int, default=8, help="points of a --search (default 8)")
    parser.add_argument(
        "--scheduler", choices=SCHEDULERS, default="fifo", help="trial scheduler (default fifo)"
    )
    parser.add_argument("--address", help="the Ray cluster's head, HOST:PORT (default: a local Ray instance)")
    parser.add_argument(
        "--ray-cpus",
        type=positive_int,
        metavar="N",
        help="CPUs of the local Ray instance (default: all cores)",
    )
    parser.add_argument("--out", type=Path, help="experiment directory (default models/tune-<algo>)")
    parser.add_argument("--resume", action="store_true", help="continue the experiment in --out")
    parser.set_defaults(handler=_tune_rl)


def _hyperparameter_value(raw: str) -> Any:
    """A ``--set`` value, read as JSON or YAML (the parser is imported only when the option is used)."""
    from baselines.rl.hyperparams import parse_value

    return parse_value(raw)


def _tune_rl(args: argparse.Namespace) -> int:
    return run_training_trials(args, overrides=dict(args.set))


def run_training_trials(args: argparse.Namespace, overrides: Mapping[str, Any]) -> int:
    """Run ``tune-rl`` (or ``train --backend ray``) from parsed arguments; print the trials' table.

    ``args`` holds ``algo``, ``seeds``, ``timesteps``, ``config``, ``address``, ``ray_cpus``,
    ``out`` and ``resume``; ``grid``, ``search``, ``samples`` and ``scheduler`` are optional
    (one trial per seed without them).
    """
    try:
        import stable_baselines3  # noqa: F401
    except ModuleNotFoundError:
        raise RunError(
            'stable-baselines3 is not installed; install the rl extra: pip install -e ".[rl]"'
        ) from None
    out = args.out or Path("models") / f"tune-{args.algo}"
    rows = tune_training(
        args.algo, out, seeds=args.seeds, timesteps=args.timesteps, hyperparams_file=args.config,
        overrides=overrides, grid=getattr(args, "grid", ()), search=getattr(args, "search", ()),
        samples=getattr(args, "samples", 8), scheduler=getattr(args, "scheduler", "fifo"),
        address=args.address, ray_cpus=args.ray_cpus, resume=args.resume,
    )  # fmt: skip
    names = list(rows[0]["params"]) if rows else []
    print("| " + " | ".join([*names, "seed", "env steps", "last evaluation success", "run"]) + " |")
    print("|" + "---:|" * (len(names) + 4))
    for row in rows:
        success = (
            "-" if row["success"] is None or row["success"] != row["success"] else f"{row['success']:.3f}"
        )
        run_dir = Path(out) / Path(row["run"]).relative_to(Path(out).resolve())  # as the user named --out
        cells = [
            *(str(row["params"][n]) for n in names),
            str(row["seed"]),
            str(row["steps"]),
            success,
            str(run_dir),
        ]
        print("| " + " | ".join(cells) + " |")
    print(
        f"\nexperiment: {Path(out)}/tune/train (evaluate a model with `toolreach evaluate --agent {args.algo} --model RUN/model.zip`)"
    )
    return 0

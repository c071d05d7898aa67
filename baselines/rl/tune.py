"""Training seeds and hyperparameter searches of the RL baselines on Ray Tune.

``toolreach tune-rl --algo ppo --seeds 0 1 2`` trains one run per seed, each a Tune trial
that reserves the CPUs it trains on (one, or ``n_envs`` with ``vec_env: subproc``, a
process per scene); ``--grid KEY=V1,V2`` and
``--search KEY=DIST:ARGS`` (with ``--samples``) vary hyperparameters (the keys of ``--set``,
e.g. ``learning_rate`` or ``policy_kwargs.net_arch``); ``--space FILE`` runs a search declared
in a file (:mod:`baselines.rl.search`: algorithm, tuning seeds, budget, fixed and varied
hyperparameters; ``baselines/rl/search/<algo>.yml`` are the committed ones). Each trial calls
:func:`baselines.rl.train.train` into ``OUT/<point>/seed<N>`` (an ordinary training run
directory) and reports every protocol evaluation of ``eval.jsonl`` to Tune (``success``,
``score``) at ``steps``, so ASHA or median stopping (``--scheduler``) can end poor trials
early; ``--objective`` names the value that ranks them. ``--resume`` continues the Tune
experiment, and each unfinished trial continues from its newest checkpoint. The trials'
table is printed and written to ``OUT/results.md`` and ``OUT/results.json``.

Tune itself is driven by :mod:`toolreach_env.benchmark.tuning`, as ``toolreach sweep`` is.
The trials write their run directories where they run: on a cluster of several machines
``OUT`` must be on a shared file system (or use one machine).
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import shutil
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from toolreach_env.benchmark.arguments import (
    add_key_values,
    add_ray_arguments,
    non_negative_int,
    positive_int,
)
from toolreach_env.benchmark.errors import RunError, install_hint
from toolreach_env.benchmark.files import write_atomic, write_json
from toolreach_env.benchmark.search_space import SearchSpace, describe, parse_grid, parse_search, point_name
from toolreach_env.benchmark.tuning import SCHEDULERS, Scheduler, TrialOutcome, TuneSpec, run_tune

__all__ = [
    "OBJECTIVES",
    "SCHEDULERS",
    "TrainingTrials",
    "add_tune_rl",
    "run_training_trials",
    "train_trial",
    "tune_training",
    "tuning_score",
]

OBJECTIVES = ("success", "score")
"""What ranks the trials: the evaluation's success, or :func:`tuning_score`."""
POLL_SECONDS = 1.0
"""How often a trial looks for new evaluation lines."""
TUNE_FOLDER = Path("tune") / "train"
"""Ray Tune's state, in the experiment directory."""
TABLE_FILE = "results.md"
RESULTS_FILE = "results.json"


def tuning_score(evaluation: Mapping[str, Any]) -> float:
    """Success, then the pick rate, then the final tip-ball error (px): ``success + picked/10 - error/10^4``.

    At a small budget most trials succeed nowhere: the pick rate tells them apart, and the
    error breaks the remaining ties (alone it cannot, before a grasp: a free tool's tip moves
    on its own).
    """
    return float(evaluation["success"] + 0.1 * evaluation["picked"] - evaluation["error"] / 10_000.0)


def _run_dir(out: Path, params: Mapping[str, Any], seed: int) -> Path:
    """``OUT/<point>/seed<N>`` (``OUT/default/seed<N>`` without varied hyperparameters)."""
    return out / (point_name(params) if params else "default") / f"seed{seed}"


def _metrics(evaluation: Mapping[str, Any] | None, seed: int, steps: int) -> dict[str, Any]:
    """What a trial reports to Tune of an evaluation (NaN without one)."""
    if evaluation is None:
        return {"success": math.nan, "score": math.nan, "steps": steps, "seed": seed}
    return {"success": evaluation["success"], "score": tuning_score(evaluation), "steps": steps, "seed": seed}


def _train_in_thread(
    algo: str, hyperparams: Mapping[str, Any], run_dir: Path, timesteps: int | None, seed: int
) -> tuple[threading.Thread, dict[str, Any]]:  # pragma: no cover - runs in a Tune trial
    """Start training in a thread; the dict gets its ``result`` or ``error`` when it ends.

    Continues from the run's newest checkpoint if it has one; an earlier attempt of this
    trial that saved nothing to continue from is removed first.
    """
    from baselines.rl.train import latest_checkpoint, train

    resume = run_dir.is_dir() and latest_checkpoint(run_dir) is not None
    if run_dir.is_dir() and not resume:
        shutil.rmtree(run_dir)
    outcome: dict[str, Any] = {}

    def work() -> None:
        try:
            outcome["result"] = train(algo, hyperparams, run_dir, timesteps, seed, resume=resume)
        except BaseException as exc:  # noqa: BLE001 - re-raised in the trial's thread
            outcome["error"] = exc

    thread = threading.Thread(target=work, daemon=True)
    thread.start()
    return thread, outcome


def _evaluations(path: Path, running: Callable[[], bool]) -> Iterator[dict[str, Any]]:  # pragma: no cover
    """Each new complete line of ``path`` while ``running()``, and those written until it stopped."""
    reported = 0
    while True:
        finished = not running()
        lines = path.read_text().splitlines() if path.is_file() else []
        for line in lines[reported:]:
            try:
                evaluation = json.loads(line)
            except json.JSONDecodeError:
                break  # a line being written: read it next time
            reported += 1
            yield evaluation
        if finished:
            return
        time.sleep(POLL_SECONDS)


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
    line to Tune (``success``, ``score``, ``steps``), then the final step count.
    """
    from ray import tune

    from baselines.rl.hyperparams import read_hyperparameters
    from baselines.rl.train import EVAL_FILE

    params = {name: config[name] for name in names}
    seed = int(config["seed"])
    hyperparams = read_hyperparameters(algo, hyperparams_file, {**overrides, **params})
    run_dir = _run_dir(Path(out), params, seed)
    thread, outcome = _train_in_thread(algo, hyperparams, run_dir, timesteps, seed)
    last = None
    for last in _evaluations(run_dir / EVAL_FILE, thread.is_alive):
        tune.report(_metrics(last, seed, last["steps"]))
    if "error" in outcome:
        raise outcome["error"]
    result = outcome["result"]
    if last is None or last["steps"] != result.num_timesteps:
        tune.report({**_metrics(last, seed, result.num_timesteps), "model": str(result.model_path)})


@dataclass(frozen=True)
class TrainingTrials:
    """What ``tune-rl`` trains: every seed at every point of a hyperparameter space.

    Attributes:
        algo: a key of :data:`~baselines.rl.algos.ALGOS`.
        out: the experiment directory (absolute: Tune runs each trial in a folder of its own).
        seeds: training seeds (one for a search: each sampled point trains once).
        space: the hyperparameters varied (the seeds are not among them).
        timesteps: env-step budget per trial (None: the file's ``n_timesteps``).
        hyperparams_file: the hyperparameter file (absolute; None: the committed one).
        overrides: hyperparameters fixed for every trial (``--set``).
        scheduler: one of :data:`SCHEDULERS`.
        objective: one of :data:`OBJECTIVES`.

    Raises:
        RunError: seeds that are not distinct, several seeds for a search, the seed among
            the varied hyperparameters, an unknown scheduler or objective.
    """

    algo: str
    out: Path
    seeds: tuple[int, ...]
    space: SearchSpace
    timesteps: int | None = None
    hyperparams_file: str | None = None
    overrides: Mapping[str, Any] = field(default_factory=dict)
    scheduler: str = "fifo"
    objective: str = "success"

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            raise RunError(
                f"objective={self.objective!r} is invalid: expected one of {', '.join(OBJECTIVES)}"
            )
        Scheduler(self.scheduler)  # its name is checked here, before anything runs
        if self.space.search and len(self.seeds) != 1:
            raise RunError("a --search trains each sampled point on one seed: give one --seeds value")
        if len(set(self.seeds)) != len(self.seeds) or not self.seeds:
            raise RunError(f"--seeds must be distinct, got {' '.join(map(str, self.seeds))}")
        if "seed" in self.space.names:
            raise RunError("the seed is not a hyperparameter to vary: give --seeds")

    @property
    def folder(self) -> Path:
        """Ray Tune's state."""
        return self.out / TUNE_FOLDER

    def checked_hyperparameters(self) -> dict[str, Any]:
        """The hyperparameters of the space's first point, after every value was accepted.

        Raises:
            HyperparameterError: a value the algorithm or the training refuses.
        """
        from baselines.rl.hyperparams import read_hyperparameters

        file, overrides = self.hyperparams_file, self.overrides
        checked = [
            read_hyperparameters(self.algo, file, {**overrides, **p}) for p in self.space.probe_points()
        ]
        return checked[0]

    def tune_spec(self, hyperparams: Mapping[str, Any]) -> TuneSpec:
        """The Tune experiment: one :func:`train_trial` per seed and point.

        ``hyperparams`` (of the first point) decide the CPUs a trial reserves, the budget
        and the schedulers' grace period (one evaluation).
        """
        budget = self.timesteps or int(hyperparams["n_timesteps"])
        # a process per scene with subproc; batched steps every scene in the learner's process
        cpus = max(1, int(hyperparams["n_envs"])) if hyperparams["vec_env"] == "subproc" else 1
        parameters = {
            "algo": self.algo, "hyperparams_file": self.hyperparams_file, "overrides": dict(self.overrides),
            "names": self.space.names, "out": str(self.out), "timesteps": self.timesteps,
        }  # fmt: skip
        return TuneSpec(
            trainable=train_trial, parameters=parameters, space=self._with_seeds(), metric=self.objective,
            folder=self.folder, resources={"cpu": cpus},
            scheduler=Scheduler(self.scheduler, "steps", max_t=budget, grace=int(hyperparams["eval_freq"]) or budget),
            sampler_seed=self.seeds[0], progress=functools.partial(_report_line, objective=self.objective),
            interrupted="the training trials were interrupted", trial_noun="training trial",
        )  # fmt: skip

    def _with_seeds(self) -> SearchSpace:
        """The space with the seed of every trial: a grid over the seeds, or a search's one seed."""
        if self.space.search:
            return SearchSpace(
                search=self.space.search, samples=self.space.samples, fixed=(("seed", self.seeds[0]),)
            )
        return SearchSpace(grid=(("seed", self.seeds), *self.space.grid))

    def rows(self, outcomes: Sequence[TrialOutcome]) -> list[dict[str, Any]]:
        """One row per trial (params, seed, steps, success, score, run directory), best objective first."""
        rows = []
        for outcome in outcomes:
            params = {name: outcome.config[name] for name in self.space.names}
            seed = int(outcome.config["seed"])
            row = {key: outcome.metrics.get(key) for key in ("steps", "success", "score")}
            rows.append({"params": params, "seed": seed, **row, "run": str(_run_dir(self.out, params, seed))})

        def rank(row: Mapping[str, Any]) -> tuple[bool, float, str]:
            value = row[self.objective]
            unscored = value is None or math.isnan(value)
            return unscored, 0.0 if unscored else -float(value), str(row["run"])

        return sorted(rows, key=rank)


def _report_line(
    reports: int, config: Mapping[str, Any], result: Mapping[str, Any], *, objective: str
) -> str:
    """The progress line of one evaluation report."""
    line = f"tune-rl: {describe(dict(sorted(config.items())))}: {result['steps']} steps, success {result['success']:.3f}"
    return line + (f", score {result['score']:.4f}" if objective == "score" else "")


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
    objective: str = "success",
    address: str | None = None,
    ray_cpus: int | None = None,
    resume: bool = False,
) -> list[dict[str, Any]]:
    """Train ``algo`` for every seed (and hyperparameter point) as Ray Tune trials into ``out``.

    Returns one dict per trial (params, seed, steps, the last evaluation's success and
    score, run directory), best ``objective`` first.

    Raises:
        RunError: bad input (the hyperparameters are checked before anything runs), Ray
            missing, an existing experiment without ``resume``, or a failed trial.
        RunInterrupted: SIGINT or SIGTERM; continue with ``resume``.
    """
    from toolreach_env.benchmark.ray_backend import ray_session, require_ray

    require_ray(address, what="toolreach tune-rl")
    space = SearchSpace(
        grid=tuple((name, tuple(values)) for name, values in grid),
        search=tuple((name, tuple(dist)) for name, dist in search),
        samples=samples,
    )
    trials = TrainingTrials(
        algo=algo, out=Path(out).resolve(), seeds=tuple(seeds), space=space, timesteps=timesteps,
        hyperparams_file=None if hyperparams_file is None else str(Path(hyperparams_file).resolve()),
        overrides=dict(overrides or {}), scheduler=scheduler, objective=objective,
    )  # fmt: skip
    hyperparams = trials.checked_hyperparameters()
    if trials.folder.exists() and not resume:
        raise RunError(
            f"{trials.out} already holds a Tune experiment; pass --resume to continue it or choose another --out"
        )
    with ray_session(address, ray_cpus or os.cpu_count(), worker_logs=False):
        outcomes = run_tune(trials.tune_spec(hyperparams), resume=resume)
    return trials.rows(outcomes)


def add_tune_rl(commands: Any) -> None:
    """Add ``toolreach tune-rl``."""
    from baselines.rl.algos import ALGOS

    parser = commands.add_parser(
        "tune-rl",
        help="train RL baseline seeds or search hyperparameters on Ray Tune (needs the ray extra)",
        description=(
            "Train an RL baseline for several seeds, over a hyperparameter grid (--grid) or an"
            " Optuna search (--search, --samples), as Ray Tune trials: each trial is a training"
            " run directory OUT/<point>/seed<N>, reserves the CPUs it trains on (n_envs with vec_env"
            " subproc, else one) and reports its protocol evaluations (success, score) to Tune, so"
            " --scheduler asha or median stops poor trials early."
        ),
    )
    parser.add_argument(
        "--space",
        type=Path,
        help="a declared search (e.g. baselines/rl/search/sac.yml): its algo, seeds, timesteps, samples,"
        " objective, scheduler, set and search; options given here win over the file's",
    )
    parser.add_argument("--algo", choices=tuple(ALGOS), help="algorithm (the --space file's, else ppo)")
    parser.add_argument(
        "--seeds", type=non_negative_int, nargs="+", help="training seeds (the --space file's, else 0)"
    )
    parser.add_argument(
        "--timesteps",
        type=positive_int,
        help="env-step budget per trial (the --space file's, else the hyperparameter file's n_timesteps)",
    )
    parser.add_argument("--config", type=Path, help="hyperparameter file (default: the committed one)")
    add_key_values(
        parser, "--set", "fix one hyperparameter for every trial (repeatable)", parse=_hyperparameter_value
    )
    _add_search_arguments(parser)
    add_ray_arguments(parser)
    parser.add_argument("--out", type=Path, help="experiment directory (default models/tune-<algo>)")
    parser.add_argument("--resume", action="store_true", help="continue the experiment in --out")
    parser.set_defaults(handler=_tune_rl)


def _add_search_arguments(parser: argparse.ArgumentParser) -> None:
    """The points (--grid, --search, --samples), what ranks them and what stops them early."""
    parser.add_argument("--grid", type=parse_grid, action="append", default=[], metavar="KEY=V1,V2,...",
                        help="a hyperparameter and its values; every combination x every seed is a trial")  # fmt: skip
    parser.add_argument("--search", type=parse_search, action="append", default=[], metavar="KEY=DIST:ARGS",
                        help="a hyperparameter Optuna draws: uniform/loguniform/int:LOW:HIGH or choice:A,B")  # fmt: skip
    parser.add_argument(
        "--samples", type=positive_int, help="points of a --search (the --space file's, else 8)"
    )
    parser.add_argument(
        "--objective", choices=OBJECTIVES,
        help="what ranks the trials: the evaluation's success, or score = success + picked/10 - error/10000 (the --space file's, else success)",
    )  # fmt: skip
    parser.add_argument(
        "--scheduler", choices=SCHEDULERS, help="trial scheduler (the --space file's, else fifo)"
    )


def _hyperparameter_value(raw: str) -> Any:
    """A ``--set`` value, read as JSON or YAML (the parser is imported only when the option is used)."""
    from baselines.rl.hyperparams import parse_value

    return parse_value(raw)


_TUNE_DEFAULTS = {"algo": "ppo", "seeds": [0], "samples": 8, "objective": "success", "scheduler": "fifo"}


def _tune_rl(args: argparse.Namespace) -> int:
    overrides: dict[str, Any] = {}
    if args.space is not None:
        overrides = _from_search_file(args)
    for key, value in _TUNE_DEFAULTS.items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    return run_training_trials(args, overrides={**overrides, **dict(args.set)})


def _from_search_file(args: argparse.Namespace) -> dict[str, Any]:
    """Fill ``args`` from the ``--space`` file where the command line left them unset; its fixed hyperparameters."""
    from baselines.rl.search import read_search_file

    if args.grid or args.search:
        raise RunError("--space declares the search: give no --grid or --search with it")
    declared = read_search_file(args.space)
    if args.algo is not None and args.algo != declared.algo:
        raise RunError(f"--algo {args.algo}: the --space file {args.space} searches {declared.algo}")
    args.search = list(declared.space.search)
    for key in ("algo", "seeds", "timesteps", "samples", "objective", "scheduler"):
        if getattr(args, key) is None:
            setattr(args, key, list(declared.seeds) if key == "seeds" else getattr(declared, key))
    return dict(declared.overrides)


def _trials_table(rows: Sequence[Mapping[str, Any]], out: Path, objective: str = "success") -> str:
    """Markdown table of the trials, best first; run directories shown under ``out`` as the user named it."""
    names = list(rows[0]["params"]) if rows else []
    scores = ["score"] if objective == "score" else []
    header = [*names, "seed", "env steps", "last evaluation success", *scores, "run"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---:|" * len(header)]
    for row in rows:
        shown = [_number(row["success"], ".3f"), *(_number(row["score"], ".4f") for _ in scores)]
        run_dir = out / Path(row["run"]).relative_to(out.resolve())
        cells = [
            *(str(row["params"][n]) for n in names),
            str(row["seed"]),
            str(row["steps"]),
            *shown,
            str(run_dir),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _number(value: float | None, form: str) -> str:
    return "-" if value is None or math.isnan(value) else format(value, form)


def run_training_trials(args: argparse.Namespace, overrides: Mapping[str, Any]) -> int:
    """Run ``tune-rl`` (or ``train --backend ray``) from parsed arguments; print and write the trials' table.

    ``args`` holds ``algo``, ``seeds``, ``timesteps``, ``config``, ``address``, ``ray_cpus``,
    ``out`` and ``resume``; ``grid``, ``search``, ``samples``, ``objective`` and
    ``scheduler`` are optional (one trial per seed without them).
    """
    try:
        import stable_baselines3  # noqa: F401
    except ModuleNotFoundError:
        raise RunError(f"stable-baselines3 is not installed; {install_hint('rl')}") from None
    out = Path(args.out or Path("models") / f"tune-{args.algo}")
    objective = getattr(args, "objective", "success")
    rows = tune_training(
        args.algo, out, seeds=args.seeds, timesteps=args.timesteps, hyperparams_file=args.config,
        overrides=overrides, grid=getattr(args, "grid", ()), search=getattr(args, "search", ()),
        samples=getattr(args, "samples", 8), scheduler=getattr(args, "scheduler", "fifo"), objective=objective,
        address=args.address, ray_cpus=args.ray_cpus, resume=args.resume,
    )  # fmt: skip
    table = _trials_table(rows, out, objective)
    write_atomic(out / TABLE_FILE, table)
    write_json(out / RESULTS_FILE, {"algo": args.algo, "objective": objective, "trials": rows})
    print(table, end="")
    print(
        f"\nexperiment: {out}/tune/train; table: {out}/{TABLE_FILE}"
        f" (evaluate a model with `toolreach evaluate --agent {args.algo} --model RUN/model.zip`)"
    )
    return 0

"""Parameter sweeps: a grid or an Optuna search over an agent's options, on Ray Tune.

``toolreach sweep --agent aif --grid lambda_int=0.1,0.2 --grid pi_grasp_axis=0.1,0.5
--trials 45 --out runs/sweep1`` evaluates every point of the grid through the benchmark
protocol; ``--search KEY=uniform:LOW:HIGH`` (also ``loguniform``, ``int``, ``choice``) with
``--samples N`` lets Ray Tune's ``OptunaSearch`` choose the points instead. A point is an
ordinary run directory (``OUT/points/<name>``, so ``toolreach compare`` reads it, and a
finished point is reused, never recomputed); its objective is the protocol's accuracy
averaged over the conditions, or a named metric (``--objective``). The best ``--confirm``
points are then rerun on another base seed (``OUT/confirm/<name>``) so that the choice is not
fitted to one set of trials. ``OUT/sweep.md`` and ``OUT/sweep.png`` show every point; ``OUT/
results.json`` holds the numbers; ``--resume`` continues an interrupted sweep.

Each point's trials run as Ray tasks on the whole cluster (the Ray backend); the Tune trial
that drives a point reserves no CPU and stays on the driver's node, so that every run
directory is written on the driver's disk (no shared file system is needed).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import hashlib
import json
import math
import os
import re
import sys
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from toolreach_env.benchmark.arguments import (
    add_key_values,
    add_protocol_arguments,
    conditions,
    non_negative_int,
    positive_int,
)
from toolreach_env.benchmark.errors import RunError, RunInterrupted
from toolreach_env.benchmark.protocol import ProtocolConfig
from toolreach_env.benchmark.rundir import load_run, write_atomic
from toolreach_env.benchmark.runner import RunConfig, run, validate

__all__ = [
    "DISTRIBUTIONS",
    "METRICS",
    "SPEC_FILE",
    "SweepResult",
    "SweepSpec",
    "add_sweep",
    "check_distribution",
    "objective_value",
    "parse_search",
    "parse_grid",
    "point_name",
    "quiet_tune",
    "run_sweep",
    "search_space",
]

SPEC_FILE = "sweep.json"
RESULTS_FILE = "results.json"
TABLE_FILE = "sweep.md"
PLOT_FILE = "sweep.png"
METRICS = {"accuracy": "max", "pick_rate": "max", "time_mean": "min", "error_mean": "min"}
"""Per-condition summary metrics an objective can name, with the direction that is better."""
DISTRIBUTIONS = ("uniform", "loguniform", "int", "choice")
"""How ``--search KEY=DIST:...`` draws a value."""
REPORT_SEEDS = range(10)
"""The benchmark's report seeds: choices should not be made on them."""


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep evaluates.

    Attributes:
        agent: agent name or ``"module:factory"``.
        protocol: the protocol of every point (its seed is the search's base seed).
        fixed_options: agent options common to every point.
        grid: ``(option, values)`` pairs: every combination is a point (a grid sweep).
        search: ``(option, (distribution, *arguments))`` pairs for Optuna (a search).
        samples: points Optuna evaluates.
        objective: ``METRIC`` (mean over the conditions) or ``CONDITION.METRIC``.
        mode: ``"max"`` or ``"min"``; None = the metric's better direction.
        confirm: best points rerun on ``confirm_seed``.
        confirm_seed: base seed of the reruns (default: the protocol's seed + 1000).
    """

    agent: str
    protocol: ProtocolConfig
    fixed_options: tuple[tuple[str, Any], ...] = ()
    grid: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    search: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    samples: int = 10
    objective: str = "accuracy"
    mode: str | None = None
    confirm: int = 3
    confirm_seed: int | None = None

    def __post_init__(self) -> None:
        if bool(self.grid) == bool(self.search):
            raise RunError("give either --grid or --search options (one kind, at least one option)")
        names = [name for name, _ in self.grid + self.search]
        if len(set(names)) != len(names):
            raise RunError(
                f"an option is swept twice: {', '.join(sorted(n for n in names if names.count(n) > 1))}"
            )
        clash = sorted(set(names) & {name for name, _ in self.fixed_options})
        if clash:
            raise RunError(f"option {clash[0]!r} is both swept and fixed (--agent-option)")
        for name, values in self.grid:
            if not values:
                raise RunError(f"--grid {name}= has no values")
        for name, dist in self.search:
            check_distribution(name, dist)
        metric = self.objective.rpartition(".")[2]
        if metric not in METRICS:
            raise RunError(
                f"--objective {self.objective!r}: expected [CONDITION.]METRIC, METRIC one of {', '.join(METRICS)}"
            )
        condition = self.objective.rpartition(".")[0]
        if condition and condition not in self.protocol.conditions:
            raise RunError(f"--objective {self.objective!r}: condition {condition!r} is not in the protocol")
        if self.mode not in (None, "max", "min"):
            raise RunError(f"mode={self.mode!r} is invalid: expected max or min")
        for name in ("samples", "confirm"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < (1 if name == "samples" else 0):
                raise RunError(
                    f"{name} must be a {'positive' if name == 'samples' else 'non-negative'} integer, got {value!r}"
                )
        object.__setattr__(self, "mode", self.mode or METRICS[metric])
        if self.confirm_seed is None:
            object.__setattr__(self, "confirm_seed", self.protocol.seed + 1000)

    @property
    def options(self) -> list[str]:
        """The swept option names, in order."""
        return [name for name, _ in self.grid + self.search]

    def to_dict(self) -> dict[str, Any]:
        """JSON form (what ``OUT/sweep.json`` holds and ``--resume`` compares)."""
        return json.loads(
            json.dumps(
                {
                    "agent": self.agent,
                    "protocol": self.protocol.to_dict(),
                    "fixed_options": dict(self.fixed_options),
                    "grid": dict(self.grid),
                    "search": dict(self.search),
                    "samples": self.samples if self.search else None,
                    "objective": self.objective,
                    "mode": self.mode,
                    "confirm": self.confirm,
                    "confirm_seed": self.confirm_seed,
                }
            )
        )


@dataclass(frozen=True)
class SweepResult:
    """A finished sweep: every point (best first) and the reruns of the best."""

    out: Path
    points: tuple[dict[str, Any], ...]
    best: dict[str, Any]


def check_distribution(name: str, dist: Sequence[Any]) -> None:
    kind, args = dist[0], dist[1:]
    if kind not in DISTRIBUTIONS:
        raise RunError(
            f"--search {name}={kind}:...: unknown distribution; use one of {', '.join(DISTRIBUTIONS)}"
        )
    if kind == "choice":
        if not args:
            raise RunError(f"--search {name}=choice: give the values, e.g. choice:a,b")
        return
    if len(args) != 2 or not all(isinstance(a, int | float) and not isinstance(a, bool) for a in args):
        raise RunError(f"--search {name}={kind}:LOW:HIGH needs two numbers, got {':'.join(map(str, args))!r}")
    low, high = args
    if not low < high or (kind == "loguniform" and low <= 0):
        raise RunError(
            f"--search {name}={kind}:{low}:{high}: need {'0 < ' if kind == 'loguniform' else ''}LOW < HIGH"
        )
    if kind == "int" and not all(float(a).is_integer() for a in args):
        raise RunError(f"--search {name}=int:{low}:{high}: LOW and HIGH must be integers")


def _value(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def parse_grid(text: str) -> tuple[str, tuple[Any, ...]]:
    """argparse type of ``--grid KEY=V1,V2,...`` (each value read as JSON, else a string)."""
    key, sep, raw = text.partition("=")
    if not sep or not key or not raw:
        raise argparse.ArgumentTypeError(f"expected KEY=V1,V2,..., got {text!r}")
    return key, tuple(_value(v) for v in raw.split(","))


def parse_search(text: str) -> tuple[str, tuple[Any, ...]]:
    """argparse type of ``--search KEY=DIST:ARGS`` (``uniform:0.1:0.5``, ``choice:a,b``)."""
    key, sep, raw = text.partition("=")
    kind, _, rest = raw.partition(":")
    if not sep or not key or not kind:
        raise argparse.ArgumentTypeError(
            f"expected KEY=DIST:ARGS (DIST one of {', '.join(DISTRIBUTIONS)}), got {text!r}"
        )
    parts = rest.split(",") if kind == "choice" else rest.split(":")
    return key, (kind, *(_value(p) for p in parts if p != ""))


def point_name(params: Mapping[str, Any]) -> str:
    """A readable, unique folder name of a point: ``key=value,...-<hash>``."""
    text = json.dumps(dict(sorted(params.items())), sort_keys=True)
    readable = ",".join(f"{k}={_short(v)}" for k, v in sorted(params.items()))
    readable = re.sub(r"[^A-Za-z0-9_.,=+-]", "_", readable)[:80]
    return f"{readable}-{hashlib.sha256(text.encode()).hexdigest()[:8]}"


def _short(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def objective_value(summary: Mapping[str, Any], objective: str) -> float | None:
    """The objective of a run's summary: one condition's metric, or its mean over conditions."""
    condition, _, metric = objective.rpartition(".")
    blocks = [summary[condition]] if condition else list(summary.values())
    values = [b["overall"][metric] for b in blocks]
    if any(v is None for v in values) or not values:
        return None
    return float(sum(values) / len(values))


def _point_config(
    spec: SweepSpec, params: Mapping[str, Any], seed: int, backend: dict[str, Any]
) -> RunConfig:
    protocol = dataclasses.replace(spec.protocol, seed=seed)
    options = {**dict(spec.fixed_options), **dict(params)}
    return RunConfig(
        agent=spec.agent, protocol=protocol, agent_options=tuple(options.items()), progress=False, **backend
    )


def _evaluate_point(
    params: dict[str, Any], *, spec: SweepSpec, out: str
) -> None:  # pragma: no cover - a Tune trial
    """The Tune trial of one point: run (or reuse) its run directory, report the objective."""
    from ray import tune

    params = {name: params[name] for name in spec.options}
    config = _point_config(spec, params, spec.protocol.seed, {"backend": "ray"})
    result = run(config, Path(out) / "points" / point_name(params), resume=True)
    value = objective_value(result.summary, spec.objective)
    worst = -math.inf if spec.mode == "max" else math.inf
    tune.report({"objective": worst if value is None else value, "new_trials": result.new_trials})


def search_space(
    grid: Sequence[tuple[str, Sequence[Any]]], search: Sequence[tuple[str, Sequence[Any]]]
) -> dict[str, Any]:
    """Ray Tune's parameter space of ``--grid`` (grid searches) or ``--search`` (distributions) options."""
    from ray import tune

    if grid:
        return {name: tune.grid_search(list(values)) for name, values in grid}
    space: dict[str, Any] = {}
    for name, (kind, *args) in search:
        if kind == "uniform":
            space[name] = tune.uniform(*args)
        elif kind == "loguniform":
            space[name] = tune.loguniform(*args)
        elif kind == "int":
            space[name] = tune.randint(int(args[0]), int(args[1]) + 1)  # HIGH included
        else:
            space[name] = tune.choice(list(args))
    return space


@contextlib.contextmanager
def quiet_tune() -> Iterator[None]:
    """Silence Ray Tune's own console reports (its configuration box, its tables) for a block.

    Tune's newer console output prints its box whatever the verbosity; its classic
    reporter honours ``verbose=0``. Progress lines come from our callbacks instead.
    """
    previous = os.environ.get("RAY_AIR_NEW_OUTPUT")
    os.environ["RAY_AIR_NEW_OUTPUT"] = "0"
    try:
        yield
    finally:
        if previous is None:
            os.environ.pop("RAY_AIR_NEW_OUTPUT", None)
        else:
            os.environ["RAY_AIR_NEW_OUTPUT"] = previous


def _write_atomic(path: Path, text: str) -> None:
    write_atomic(path, text.encode())


def _check_out(out: Path, spec: SweepSpec, resume: bool) -> None:
    path = out / SPEC_FILE
    if out.exists() and not out.is_dir():
        raise RunError(f"--out {out} exists and is not a directory")
    if path.is_file():
        stored = json.loads(path.read_text())
        if stored != spec.to_dict():
            differing = sorted(
                k for k in set(stored) | set(spec.to_dict()) if stored.get(k) != spec.to_dict().get(k)
            )
            raise RunError(
                f"{out} holds another sweep (differs in: {', '.join(differing)}); choose another --out"
            )
        if not resume:
            raise RunError(
                f"{out} already holds this sweep; pass --resume to continue it or choose another --out"
            )
    elif out.is_dir() and any(out.iterdir()):
        raise RunError(f"--out {out} holds files but no {SPEC_FILE}; choose another --out")


def _progress_callback(total: int | None) -> Any:
    from ray import tune

    class PointLines(tune.Callback):
        """One line per finished point on stderr (Tune's own table is switched off)."""

        def __init__(self) -> None:
            self.done = 0

        def on_trial_result(
            self, iteration: int, trials: list, trial: Any, result: dict, **info: Any
        ) -> None:
            self.done += 1
            shown = ", ".join(f"{k}={_short(v)}" for k, v in sorted(trial.config.items()))
            status = "reused" if result.get("new_trials") == 0 else "ran"
            of = f"/{total}" if total else ""
            print(
                f"sweep: point {self.done}{of} {shown}: objective {result['objective']:.4g} ({status})",
                file=sys.stderr,
            )

    return PointLines()


def _tune(spec: SweepSpec, out: Path, resume: bool, max_concurrent: int) -> None:
    import ray
    from ray import tune

    node = f"node:{ray.util.get_node_ip_address()}"
    # the trial only drives the point: no CPU of its own, on the driver's node (its disk)
    trainable = tune.with_resources(
        tune.with_parameters(_evaluate_point, spec=spec, out=str(out)),
        {"cpu": 0, "custom_resources": {node: 0.001}},
    )
    storage = str((out / "tune").resolve())
    experiment = Path(storage) / "search"
    if resume and tune.Tuner.can_restore(experiment):
        tuner = tune.Tuner.restore(str(experiment), trainable, resume_unfinished=True, restart_errored=True)
    else:
        total = math.prod(len(v) for _, v in spec.grid) if spec.grid else spec.samples
        search_alg = None
        if spec.search:
            import optuna
            from ray.tune.search.optuna import OptunaSearch

            optuna.logging.set_verbosity(optuna.logging.WARNING)  # not a line per study
            sampler = optuna.samplers.TPESampler(seed=spec.protocol.seed)
            search_alg = OptunaSearch(metric="objective", mode=spec.mode, sampler=sampler)
        tuner = tune.Tuner(
            trainable,
            param_space=search_space(spec.grid, spec.search),
            tune_config=tune.TuneConfig(
                metric="objective",
                mode=spec.mode,
                search_alg=search_alg,
                num_samples=1 if spec.grid else spec.samples,
                max_concurrent_trials=max_concurrent,
            ),
            run_config=tune.RunConfig(
                name="search",
                storage_path=storage,
                verbose=0,
                callbacks=[_progress_callback(total)],
                failure_config=tune.FailureConfig(fail_fast=True),
            ),
        )
    with quiet_tune():
        results = tuner.fit()
    if results.num_terminated + results.num_errors < len(results):  # Tune stopped on SIGINT
        raise RunInterrupted("the sweep was interrupted; finished points are kept, continue with --resume")
    errors = [r.error for r in results if r.error is not None]
    if errors:
        cause = getattr(errors[0], "cause", None) or errors[0]
        raise RunError(
            f"a sweep point failed ({type(cause).__name__}): {cause}; fix it and continue with --resume"
        )


def _validate_points(spec: SweepSpec) -> None:
    """Fail on a bad agent, model or option value before anything runs.

    Builds the agent with every grid value (the other options at their first value), or
    with each search distribution's low end / first choice.
    """
    if spec.grid:
        first = {name: values[0] for name, values in spec.grid}
        trials = [{**first, name: value} for name, values in spec.grid for value in values]
    else:
        trials = [{name: args[0] for name, (kind, *args) in spec.search}]
    for params in trials:
        config = _point_config(spec, params, spec.protocol.seed, {})
        config.fingerprint()
        validate(config)


def _evaluated_points(spec: SweepSpec, out: Path) -> list[dict[str, Any]]:
    """Every finished point on disk, with its objective, best first."""
    points = []
    folder = out / "points"
    for directory in sorted(folder.iterdir()) if folder.is_dir() else []:
        config_path = directory / "config.json"
        if not (directory / "summary.json").is_file() or not config_path.is_file():
            continue
        config, summary = load_run(directory)
        options = config["agent_options"]
        params = {name: options[name] for name in spec.options}
        value = objective_value(summary, spec.objective)
        points.append({"params": params, "objective": value, "run": str(directory), "summary": summary})
    sign = -1.0 if spec.mode == "max" else 1.0
    points.sort(
        key=lambda p: (p["objective"] is None, sign * (p["objective"] or 0.0), point_name(p["params"]))
    )
    return points


def run_sweep(
    spec: SweepSpec,
    out: str | os.PathLike[str],
    *,
    resume: bool = False,
    address: str | None = None,
    ray_cpus: int | None = None,
    max_concurrent: int = 2,
) -> SweepResult:
    """Evaluate the points of ``spec`` into ``out``, rerun the best, write the table and figure.

    Args:
        spec: the sweep.
        out: sweep directory.
        resume: continue a sweep in ``out`` (finished points are reused).
        address: Ray cluster (None: a local Ray instance of ``ray_cpus`` CPUs).
        ray_cpus: CPUs of the local instance.
        max_concurrent: points evaluated at once (each spreads its trials over the cluster).

    Raises:
        RunError: bad input, Ray missing, another sweep in ``out``, or a point failed.
    """
    from toolreach_env.benchmark.ray_backend import ray_session, require_ray

    # Tune runs each trial in a folder of its own: every path it is given must be absolute
    out = Path(out).resolve()
    if "model" in dict(spec.fixed_options):
        options = {
            **dict(spec.fixed_options),
            "model": str(Path(dict(spec.fixed_options)["model"]).resolve()),
        }
        spec = dataclasses.replace(spec, fixed_options=tuple(sorted(options.items())))
    require_ray(address, what="toolreach sweep")
    _check_out(out, spec, resume)
    _validate_points(spec)
    out.mkdir(parents=True, exist_ok=True)
    _write_atomic(out / SPEC_FILE, json.dumps(spec.to_dict(), indent=2) + "\n")
    # the workers' output off the terminal: Tune's shutdown of its trial actors is noisy
    with ray_session(address, ray_cpus or os.cpu_count(), agent=spec.agent, worker_logs=False):
        _tune(spec, out, resume, max_concurrent)
        points = _evaluated_points(spec, out)
        if not points:
            raise RunError("the sweep finished without any evaluated point")
        for point in points[: spec.confirm]:
            config = _point_config(spec, point["params"], spec.confirm_seed, {"backend": "ray"})
            rerun = run(config, out / "confirm" / point_name(point["params"]), resume=True)
            point["confirm_objective"] = objective_value(rerun.summary, spec.objective)
            point["confirm_run"] = str(rerun.out)
    _write_reports(spec, out, points)
    return SweepResult(out=out, points=tuple(points), best=points[0])


def sweep_table(spec: SweepSpec, points: Sequence[Mapping[str, Any]]) -> str:
    """Markdown table of the points, best first."""
    seed, confirm = spec.protocol.seed, spec.confirm_seed
    header = ["rank", *spec.options, f"{spec.objective} (seed {seed})", f"rerun (seed {confirm})", "run"]
    lines = [
        f"### sweep of {spec.agent}: {len(points)} points, objective {spec.objective} ({spec.mode}),"
        f" {spec.protocol.n_trials} trials x {spec.protocol.n_steps} steps per condition",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---:|" * len(header),
    ]
    for rank, point in enumerate(points, start=1):
        confirmed = point.get("confirm_objective")
        cells = [
            str(rank),
            *(_short(point["params"][name]) for name in spec.options),
            "-" if point["objective"] is None else f"{point['objective']:.4g}",
            "" if "confirm_objective" not in point else ("-" if confirmed is None else f"{confirmed:.4g}"),
            Path(point["run"]).name,
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot_sweep(spec: SweepSpec, points: Sequence[Mapping[str, Any]], path: Path) -> None:
    """One panel per swept option: the objective of every point against the option's value."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = spec.options
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.4), squeeze=False)
    for ax, name in zip(axes[0], names, strict=True):
        values = [p["params"][name] for p in points]
        numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
        labels = sorted({json.dumps(v) for v in values})
        xs = values if numeric else [labels.index(json.dumps(v)) for v in values]
        ys = [math.nan if p["objective"] is None else p["objective"] for p in points]
        ax.scatter(xs, ys, color="tab:blue", label=f"seed {spec.protocol.seed}", zorder=2)
        confirmed = [
            (x, p["confirm_objective"])
            for x, p in zip(xs, points, strict=True)
            if p.get("confirm_objective") is not None
        ]
        if confirmed:
            ax.scatter(
                *zip(*confirmed, strict=True),
                marker="x",
                color="tab:red",
                label=f"rerun, seed {spec.confirm_seed}",
                zorder=3,
            )
        if not numeric:
            ax.set_xticks(range(len(labels)), [json.loads(label) for label in labels])
        elif any(kind == "loguniform" for n, (kind, *_) in spec.search if n == name):
            ax.set_xscale("log")
        ax.set_xlabel(name)
        ax.set_ylabel(spec.objective)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize="small")
    fig.suptitle(f"sweep of {spec.agent} ({spec.protocol.n_trials} trials per condition)")
    fig.tight_layout()
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


def _write_reports(spec: SweepSpec, out: Path, points: Sequence[Mapping[str, Any]]) -> None:
    _write_atomic(out / TABLE_FILE, sweep_table(spec, points))
    slim = [{k: v for k, v in p.items() if k != "summary"} for p in points]
    _write_atomic(out / RESULTS_FILE, json.dumps({"sweep": spec.to_dict(), "points": slim}, indent=2) + "\n")
    plot_sweep(spec, points, out / PLOT_FILE)


def add_sweep(commands: Any) -> None:
    """Add ``toolreach sweep``."""
    parser = commands.add_parser(
        "sweep",
        help="a grid or Optuna search over an agent's options, on Ray Tune (needs the ray extra)",
        description=(
            "Evaluate an agent's options over a grid (--grid) or let Optuna choose the points"
            " (--search, --samples); each point is a run directory in OUT/points, the best"
            " --confirm points are rerun on --confirm-seed, and OUT/sweep.md and OUT/sweep.png"
            " show them all. Runs on a local Ray instance or the cluster at --address."
        ),
    )
    parser.add_argument("--agent", required=True, help="agent name or 'module:factory'")
    parser.add_argument(
        "--grid", type=parse_grid, action="append", default=[], metavar="KEY=V1,V2,...",
        help="an option and its values (JSON each); every combination is a point; repeatable",
    )  # fmt: skip
    parser.add_argument(
        "--search", type=parse_search, action="append", default=[], metavar="KEY=DIST:ARGS",
        help="an option Optuna draws: uniform:LOW:HIGH, loguniform:LOW:HIGH, int:LOW:HIGH or choice:A,B; repeatable",
    )  # fmt: skip
    parser.add_argument("--samples", type=positive_int, default=10, help="points of a --search (default 10)")
    parser.add_argument(
        "--objective", default="accuracy",
        help=f"[CONDITION.]METRIC to optimise, METRIC one of {', '.join(METRICS)}; the mean over conditions without CONDITION (default accuracy)",
    )  # fmt: skip
    parser.add_argument(
        "--mode", choices=("max", "min"), help="maximise or minimise (default: the metric's better way)"
    )
    parser.add_argument(
        "--confirm", type=non_negative_int, default=3, help="best points rerun on --confirm-seed (default 3)"
    )
    parser.add_argument(
        "--confirm-seed", type=non_negative_int, help="base seed of the reruns (default: --seed + 1000)"
    )
    add_protocol_arguments(parser, trials=45, steps=3000)
    parser.set_defaults(seed=100)
    parser.add_argument("--model", type=Path, help="model file, for agents that need one")
    add_key_values(parser, "--agent-option", "option common to every point (JSON value), repeatable")
    parser.add_argument("--address", help="the Ray cluster's head, HOST:PORT (default: a local Ray instance)")
    parser.add_argument(
        "--ray-cpus",
        type=positive_int,
        metavar="N",
        help="CPUs of the local Ray instance (default: all cores)",
    )
    parser.add_argument(
        "--max-concurrent", type=positive_int, default=2, help="points evaluated at once (default 2)"
    )
    parser.add_argument("--out", type=Path, required=True, help="sweep directory")
    parser.add_argument("--resume", action="store_true", help="continue the sweep in --out")
    parser.set_defaults(handler=_sweep)


def _sweep(args: argparse.Namespace) -> int:
    if args.workers is not None or args.batch_size is not None:
        raise RunError("--workers and --batch-size do not apply to a sweep: its trials run as Ray tasks")
    options = dict(args.agent_option)
    if args.model is not None:
        options["model"] = str(args.model)
    try:
        protocol = ProtocolConfig.create(
            env_kwargs=dict(args.env), conditions=conditions(args.conditions), n_trials=args.trials,
            n_steps=args.steps, seed=args.seed,
        )  # fmt: skip
    except ValueError as exc:
        raise RunError(str(exc)) from exc
    spec = SweepSpec(
        agent=args.agent, protocol=protocol, fixed_options=tuple(sorted(options.items())), grid=tuple(args.grid),
        search=tuple(args.search), samples=args.samples, objective=args.objective, mode=args.mode,
        confirm=args.confirm, confirm_seed=args.confirm_seed,
    )  # fmt: skip
    for name, seed in (("--seed", spec.protocol.seed), ("--confirm-seed", spec.confirm_seed)):
        if seed in REPORT_SEEDS:
            print(
                f"toolreach: warning: {name} {seed} is one of the benchmark's report seeds 0-9; tune on 100+",
                file=sys.stderr,
            )
    result = run_sweep(spec, args.out, resume=args.resume, address=args.address, ray_cpus=args.ray_cpus,
                       max_concurrent=args.max_concurrent)  # fmt: skip
    print(sweep_table(spec, result.points), end="")
    best = ", ".join(f"{k}={_short(v)}" for k, v in result.best["params"].items())
    print(f"\nbest: {best}; written: {args.out}/{TABLE_FILE}, {PLOT_FILE}, {RESULTS_FILE}")
    return 0

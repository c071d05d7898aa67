"""A parameter sweep's run: every point evaluated through the benchmark protocol, the best rerun.

:func:`run_sweep` checks the sweep directory and every option value, then drives one Ray Tune
trial per point (:mod:`~toolreach_env.benchmark.tuning`). A point is an ordinary run
directory ``OUT/points/<name>`` (``toolreach compare`` reads it; a finished point is reused,
never recomputed); its trials run as Ray tasks on the whole cluster (the Ray backend), and
the Tune trial that drives it reserves no CPU and stays on the driver's node, so every run
directory is written on the driver's disk. The best ``confirm`` points are then rerun on
another base seed (``OUT/confirm/<name>``), so that the choice is not fitted to one set of
trials; the report (:mod:`~toolreach_env.benchmark.sweep_report`) is written last.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from toolreach_env.benchmark.errors import RunError
from toolreach_env.benchmark.files import write_json
from toolreach_env.benchmark.rundir import load_run
from toolreach_env.benchmark.runner import RunConfig, run, validate
from toolreach_env.benchmark.search_space import describe, point_name
from toolreach_env.benchmark.sweep_report import write_reports
from toolreach_env.benchmark.sweep_spec import SweepPoint, SweepSpec, objective_value
from toolreach_env.benchmark.tuning import TuneSpec, driver_node_resources, run_tune

__all__ = ["SPEC_FILE", "SweepResult", "evaluated_points", "run_sweep"]

SPEC_FILE = "sweep.json"
"""The sweep's :meth:`~toolreach_env.benchmark.sweep_spec.SweepSpec.to_dict`, in its directory."""
TUNE_FOLDER = Path("tune") / "search"
"""Ray Tune's state, in the sweep directory."""


@dataclass(frozen=True)
class SweepResult:
    """A finished sweep: every point (best first) and the reruns of the best."""

    out: Path
    points: tuple[SweepPoint, ...]
    best: SweepPoint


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
    worst = -math.inf if spec.direction == "max" else math.inf
    tune.report({"objective": worst if value is None else value, "new_trials": result.new_trials})


def _point_line(reports: int, config: Mapping[str, Any], result: Mapping[str, Any], *, total: int) -> str:
    """The progress line of a finished point (a point reports once)."""
    status = "reused" if result.get("new_trials") == 0 else "ran"
    shown = describe(dict(sorted(config.items())))
    return f"sweep: point {reports}/{total} {shown}: objective {result['objective']:.4g} ({status})"


def _check_out(out: Path, spec: SweepSpec, resume: bool) -> None:
    """``out`` is new, empty, or holds this very sweep (and ``resume`` is given)."""
    path = out / SPEC_FILE
    if out.exists() and not out.is_dir():
        raise RunError(f"--out {out} exists and is not a directory")
    if path.is_file():
        stored, wanted = json.loads(path.read_text()), spec.to_dict()
        if stored != wanted:
            differing = sorted(k for k in set(stored) | set(wanted) if stored.get(k) != wanted.get(k))
            raise RunError(
                f"{out} holds another sweep (differs in: {', '.join(differing)}); choose another --out"
            )
        if not resume:
            raise RunError(
                f"{out} already holds this sweep; pass --resume to continue it or choose another --out"
            )
    elif out.is_dir() and any(out.iterdir()):
        raise RunError(f"--out {out} holds files but no {SPEC_FILE}; choose another --out")


def _validate_points(spec: SweepSpec) -> None:
    """Fail on a bad agent, model or option value before anything runs (see ``SearchSpace.probe_points``)."""
    for params in spec.space.probe_points():
        config = _point_config(spec, params, spec.protocol.seed, {})
        config.fingerprint()
        validate(config)


def evaluated_points(spec: SweepSpec, out: Path) -> list[SweepPoint]:
    """Every finished point on disk, with its objective, best first (unscored points last)."""
    points = []
    folder = out / "points"
    for directory in sorted(folder.iterdir()) if folder.is_dir() else []:
        if not (directory / "summary.json").is_file() or not (directory / "config.json").is_file():
            continue
        config, summary = load_run(directory)
        params = {name: config["agent_options"][name] for name in spec.options}
        value = objective_value(summary, spec.objective)
        points.append(SweepPoint(params=params, objective=value, run=str(directory), summary=summary))
    sign = -1.0 if spec.direction == "max" else 1.0
    points.sort(key=lambda p: (p.objective is None, sign * (p.objective or 0.0), point_name(p.params)))
    return points


def _confirmed(spec: SweepSpec, out: Path, point: SweepPoint) -> SweepPoint:
    """``point`` with its rerun on the sweep's confirm seed (``OUT/confirm/<name>``, reused if finished)."""
    config = _point_config(spec, point.params, spec.rerun_seed, {"backend": "ray"})
    rerun = run(config, out / "confirm" / point_name(point.params), resume=True)
    return dataclasses.replace(
        point, confirm_objective=objective_value(rerun.summary, spec.objective), confirm_run=str(rerun.out)
    )


def _tune_points(spec: SweepSpec, out: Path, resume: bool, max_concurrent: int) -> None:
    """One Tune trial per point, pinned to the driver's node and reserving no CPU."""
    run_tune(
        TuneSpec(
            trainable=_evaluate_point,
            parameters={"spec": spec, "out": str(out)},
            space=spec.space,
            metric="objective",
            mode=spec.direction,
            folder=out / TUNE_FOLDER,
            resources=driver_node_resources(),
            max_concurrent=max_concurrent,
            sampler_seed=spec.protocol.seed,
            progress=functools.partial(_point_line, total=spec.space.size),
            interrupted="the sweep was interrupted",
            trial_noun="sweep point",
        ),
        resume=resume,
    )


def _absolute_model(spec: SweepSpec) -> SweepSpec:
    """``spec`` with its ``model`` option (if any) an absolute path: Tune runs each trial in a folder of its own."""
    options = dict(spec.fixed_options)
    if "model" not in options:
        return spec
    options["model"] = str(Path(options["model"]).resolve())
    return dataclasses.replace(spec, fixed_options=tuple(sorted(options.items())))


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
        RunInterrupted: SIGINT or SIGTERM; finished points are kept for ``resume``.
    """
    from toolreach_env.benchmark.ray_backend import ray_session, require_ray

    out = Path(out).resolve()
    spec = _absolute_model(spec)
    require_ray(address, what="toolreach sweep")
    _check_out(out, spec, resume)
    _validate_points(spec)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / SPEC_FILE, spec.to_dict())
    # the workers' output off the terminal: Tune's shutdown of its trial actors is noisy
    with ray_session(address, ray_cpus or os.cpu_count(), agent=spec.agent, worker_logs=False):
        _tune_points(spec, out, resume, max_concurrent)
        points = evaluated_points(spec, out)
        if not points:
            raise RunError("the sweep finished without any evaluated point")
        best = [_confirmed(spec, out, point) for point in points[: spec.confirm]]
        points[: spec.confirm] = best
    write_reports(spec, out, points)
    return SweepResult(out=out, points=tuple(points), best=points[0])

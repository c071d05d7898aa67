"""The one driver of Ray Tune: ``toolreach sweep`` and ``toolreach tune-rl`` both run through it.

A :class:`TuneSpec` says what to run: a trainable function and its fixed parameters, a
:class:`~toolreach_env.benchmark.search_space.SearchSpace` (a grid, or distributions that
Optuna's TPE sampler draws from, seeded), the metric Tune reads from each report and its
better direction, the resources each trial reserves, a :class:`Scheduler` that may stop poor
trials early, the concurrency, the folder of Tune's state and a progress line per report.
:func:`run_tune` builds the ``Tuner`` (or restores it from that folder, continuing the
unfinished trials and rerunning the failed ones), runs it with Tune's own console output
off, and turns an interruption or a failed trial into one
:class:`~toolreach_env.benchmark.errors.RunInterrupted` or
:class:`~toolreach_env.benchmark.errors.RunError` line.

A failed trial does not stop the others: Tune's ``fail_fast`` cannot be resumed (Ray 2.61
keeps the experiment's "a trial failed" flag in its saved state, so a restored experiment
stops at once and never reruns the failed trial), and the trials are checked before a
search starts anyway (``SearchSpace.probe_points``).

It runs inside a Ray session the caller holds
(:func:`~toolreach_env.benchmark.ray_backend.ray_session`): the caller also decides what
else uses the session (a sweep's reruns).
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from toolreach_env.benchmark.errors import RunError, RunInterrupted
from toolreach_env.benchmark.search_space import SearchSpace

__all__ = [
    "SCHEDULERS",
    "ProgressLine",
    "Scheduler",
    "TrialOutcome",
    "TuneSpec",
    "driver_node_resources",
    "run_tune",
]

SCHEDULERS = ("fifo", "asha", "median")
"""Trial schedulers: every trial to its budget, ASHA, or median stopping."""

ProgressLine = Callable[[int, Mapping[str, Any], Mapping[str, Any]], str]
"""``line(reports, config, result)``: the stderr line of a trial's report (``reports``: reports so far, from 1)."""


@dataclass(frozen=True)
class Scheduler:
    """When Tune stops a trial early.

    Attributes:
        kind: ``"fifo"`` (never), ``"asha"`` or ``"median"`` (median stopping).
        time_attr: the reported value that measures a trial's progress (e.g. env steps).
        max_t: ASHA's budget in ``time_attr`` units.
        grace: no trial is stopped before this much ``time_attr``.
    """

    kind: str = "fifo"
    time_attr: str = "steps"
    max_t: int = 1
    grace: int = 1

    def __post_init__(self) -> None:
        if self.kind not in SCHEDULERS:
            raise RunError(f"scheduler={self.kind!r} is invalid: expected one of {', '.join(SCHEDULERS)}")

    def build(self) -> Any:
        """Tune's scheduler object."""
        from ray.tune.schedulers import ASHAScheduler, FIFOScheduler, MedianStoppingRule

        grace = max(1, self.grace)
        if self.kind == "asha":
            return ASHAScheduler(time_attr=self.time_attr, max_t=self.max_t, grace_period=grace)
        if self.kind == "median":
            return MedianStoppingRule(time_attr=self.time_attr, grace_period=grace, min_samples_required=2)
        return FIFOScheduler()  # type: ignore[no-untyped-call]


@dataclass(frozen=True)
class TuneSpec:
    """One Ray Tune experiment.

    Attributes:
        trainable: ``fn(config, **parameters)``, run once per trial; ``config`` holds the
            point's values; it reports with ``ray.tune.report``.
        parameters: fixed keyword arguments of ``trainable`` (shipped once, not per trial).
        space: the points.
        metric: the reported value that ranks trials; ``mode``: ``"max"`` or ``"min"``.
        folder: Tune's state (absolute; its parent is Tune's storage path, its name the
            experiment's); an existing one is restored with ``resume``.
        resources: what each trial reserves (Tune's resource dict).
        scheduler: early stopping.
        max_concurrent: trials at once (0: as many as the resources allow).
        sampler_seed: seed of Optuna's TPE sampler (a search only).
        progress: the stderr line of each report (None: no lines).
        interrupted: the message of an interruption (the command adds how to continue).
        trial_noun: what a trial is to the user, for the message of a failed one.
    """

    trainable: Callable[..., None]
    space: SearchSpace
    metric: str
    folder: Path
    mode: str = "max"
    parameters: Mapping[str, Any] = field(default_factory=dict)
    resources: Mapping[str, Any] = field(default_factory=lambda: {"cpu": 1})
    scheduler: Scheduler = Scheduler()
    max_concurrent: int = 0
    sampler_seed: int = 0
    progress: ProgressLine | None = None
    interrupted: str = "the trials were interrupted"
    trial_noun: str = "trial"

    def __post_init__(self) -> None:
        if self.mode not in ("max", "min"):
            raise RunError(f"mode={self.mode!r} is invalid: expected max or min")
        if not self.folder.is_absolute():  # Tune runs each trial in a folder of its own
            raise RunError(f"Tune's folder must be an absolute path, got {self.folder}")


@dataclass(frozen=True)
class TrialOutcome:
    """A finished trial: its point (``config``) and its last report (``metrics``)."""

    config: dict[str, Any]
    metrics: dict[str, Any]


def driver_node_resources() -> dict[str, Any]:
    """Resources of a trial that only drives work elsewhere: no CPU, on this (the driver's) node.

    Its files are then written on the driver's disk. Call it inside the Ray session.
    """
    import ray

    node = f"node:{ray.util.get_node_ip_address()}"  # type: ignore[no-untyped-call]
    return {"cpu": 0, "custom_resources": {node: 0.001}}


def run_tune(spec: TuneSpec, *, resume: bool = False) -> list[TrialOutcome]:
    """Run (or, with ``resume``, continue) the experiment of ``spec``; every trial's outcome.

    Raises:
        RunInterrupted: Tune stopped on SIGINT, Ctrl-C (its state is saved for ``resume``).
        RunError: a trial failed (its exception's type and message in one line).
    """
    with _quiet_console():
        results = _tuner(spec, resume).fit()
    outcomes = [results[i] for i in range(len(results))]
    failed = [r for r in outcomes if r.error is not None]
    # Tune stops on SIGINT without an error; the trials it stopped count as terminated, those
    # it had not created yet are missing; a finished trial's last report (or one stopped by
    # the scheduler) is marked done
    done = [r for r in outcomes if r.error is None and (r.metrics or {}).get("done")]
    if len(done) + len(failed) < spec.space.size:
        raise RunInterrupted(spec.interrupted)
    if failed:
        cause = getattr(failed[0].error, "cause", None) or failed[0].error
        raise RunError(
            f"a {spec.trial_noun} failed ({type(cause).__name__}): {cause}; fix it and continue with --resume"
        )
    return [TrialOutcome(dict(r.config or {}), dict(r.metrics or {})) for r in outcomes]


def _tuner(spec: TuneSpec, resume: bool) -> Any:
    """A new Tuner for ``spec``, or the one stored in its folder (``resume``)."""
    from ray import tune

    trainable = tune.with_resources(
        tune.with_parameters(spec.trainable, **spec.parameters), dict(spec.resources)
    )
    if resume and tune.Tuner.can_restore(spec.folder):
        return tune.Tuner.restore(str(spec.folder), trainable, resume_unfinished=True, restart_errored=True)
    return tune.Tuner(
        trainable,
        param_space=_param_space(spec.space),
        tune_config=tune.TuneConfig(
            metric=spec.metric,
            mode=spec.mode,
            search_alg=_optuna(spec.sampler_seed) if spec.space.search else None,
            scheduler=spec.scheduler.build(),
            num_samples=spec.space.samples if spec.space.search else 1,
            max_concurrent_trials=spec.max_concurrent or None,
        ),
        run_config=tune.RunConfig(
            name=spec.folder.name,
            storage_path=str(spec.folder.parent),
            verbose=0,
            callbacks=[] if spec.progress is None else [_progress_callback(spec.progress)],
        ),
    )


def _param_space(space: SearchSpace) -> dict[str, Any]:
    """Tune's parameter space: grid searches, or the distributions Optuna draws from."""
    from ray import tune

    params: dict[str, Any] = dict(space.fixed)
    for name, values in space.grid:
        params[name] = tune.grid_search(list(values))
    for name, (kind, *args) in space.search:
        if kind == "uniform":
            params[name] = tune.uniform(*args)
        elif kind == "loguniform":
            params[name] = tune.loguniform(*args)
        elif kind == "int":
            params[name] = tune.randint(int(args[0]), int(args[1]) + 1)  # HIGH included
        else:
            params[name] = tune.choice(list(args))
    return params


def _optuna(seed: int) -> Any:
    """Ray Tune's Optuna searcher with a seeded TPE sampler (the same points for the same seed)."""
    import optuna
    from ray.tune.search.optuna import OptunaSearch

    optuna.logging.set_verbosity(optuna.logging.WARNING)  # not a line per study
    return OptunaSearch(sampler=optuna.samplers.TPESampler(seed=seed))


def _progress_callback(line: ProgressLine) -> Any:
    from ray import tune

    class ProgressLines(tune.Callback):
        """One stderr line per report (Tune's own tables are off)."""

        def __init__(self) -> None:
            self.reports = 0

        def on_trial_result(
            self, iteration: int, trials: list[Any], trial: Any, result: dict[str, Any], **info: Any
        ) -> None:
            self.reports += 1
            print(line(self.reports, trial.config, result), file=sys.stderr)

    return ProgressLines()


@contextlib.contextmanager
def _quiet_console() -> Iterator[None]:
    """Silence Ray Tune's own console reports (its configuration box, its tables) for a block.

    Tune's newer console output prints its box whatever the verbosity; its classic
    reporter honours ``verbose=0``. Progress lines come from :attr:`TuneSpec.progress`.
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

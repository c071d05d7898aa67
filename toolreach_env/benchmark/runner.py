"""Run any policy through the benchmark protocol, in batches, on a backend, into a run directory.

:func:`run` is the whole job: it lays out the trials of a
:class:`~toolreach_env.benchmark.protocol.ProtocolConfig`, splits them into batches of
``batch_size`` envs that one policy instance drives together (one ``act`` call per env step
for the whole batch), runs the batches on a backend (this process, or ``workers`` local
processes), appends one JSON line per finished trial to the run directory as each batch
finishes, and at the end writes the summary, its table and its plot
(:mod:`toolreach_env.benchmark.rundir` describes the directory).

Results do not depend on ``workers`` or ``batch_size`` for policies that treat the trials
of a batch independently (stochastic policies get per-trial seeds through the optional
``seed`` hook of :class:`~toolreach_env.benchmark.policy.SeedablePolicy`).
"""

from __future__ import annotations

import contextlib
import functools
import inspect
import json
import math
import os
import pickle
import sys
import time
import types
import typing
from collections.abc import Generator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, cast

from toolreach_env.benchmark import rundir
from toolreach_env.benchmark.agents import Agent, AgentLike, load_agent
from toolreach_env.benchmark.backends import Records, run_local, run_serial
from toolreach_env.benchmark.episode import DEFAULT_ENV, BatchRunner, make_env_batch, play_episodes
from toolreach_env.benchmark.errors import RunError, RunInterrupted
from toolreach_env.benchmark.files import raise_on_signals
from toolreach_env.benchmark.memory import BYTES_PER_ENV, available_memory, max_batch_size
from toolreach_env.benchmark.policy import PolicyFactory, obs_mode_of
from toolreach_env.benchmark.progress import progress
from toolreach_env.benchmark.protocol import ProtocolConfig, TrialSpec, make_trial, make_trials
from toolreach_env.benchmark.provenance import code_digests, file_sha256
from toolreach_env.benchmark.stats import summarize
from toolreach_env.conditions import CONDITIONS

__all__ = [
    "BACKENDS",
    "DEFAULT_ENV",
    "MAX_AUTO_BATCH",
    "RunConfig",
    "RunError",
    "RunInterrupted",
    "RunResult",
    "check_agent",
    "check_picklable",
    "run",
    "run_trials",
    "validate",
]

MAX_AUTO_BATCH = 100
"""Upper bound of the automatic batch size."""
BACKENDS = ("local", "ray")
"""Where batches run: local processes, or Ray tasks (the ``ray`` extra)."""


def usable_cores() -> int:
    """The CPU cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


@dataclass(frozen=True)
class RunConfig:
    """How to run one agent through a protocol.

    Attributes:
        agent: a registered agent name, a ``"module:factory"`` string, a factory callable or
            an :class:`~toolreach_env.benchmark.agents.Agent`; resolved once, when the config
            is made, into the Agent this field then holds (:attr:`resolved_agent`). With
            ``workers > 1`` the factory must be picklable (a module-level function or class,
            or a ``functools.partial`` of one).
        protocol: the trials and metrics (what is measured).
        agent_options: keyword options for the factory as ``(name, value)`` pairs (e.g.
            ``(("model", "models/ppo.zip"),)``); a ``model`` path must exist.
        batch_size: envs per policy instance; None picks one that balances the workers.
        workers: worker processes; None = the number of CPU cores; 1 runs in-process.
        env: the env as ``"module:attribute"``: the default is the ToolReach world, stepped
            as one batched env per batch; another env class runs as a batch of single envs.
        progress: report progress on stderr (:mod:`~toolreach_env.benchmark.progress`: a bar
            on a terminal, plain periodic lines otherwise).
        backend: ``"local"`` (this process or ``workers`` local processes) or ``"ray"``
            (Ray tasks; :mod:`toolreach_env.benchmark.ray_backend`).
        address: the Ray cluster to run on (``host:port``); None starts a local Ray instance.
        ray_cpus: CPUs of that local instance, or at most this many tasks at once on a
            cluster (default: ``workers`` / the cluster's CPUs).

    Raises:
        RunError: a bad value; AgentNotFoundError (a RunError) for an agent that cannot be loaded.
    """

    agent: AgentLike
    protocol: ProtocolConfig = field(default_factory=ProtocolConfig)
    agent_options: tuple[tuple[str, Any], ...] = ()
    batch_size: int | None = None
    workers: int | None = None
    env: str = DEFAULT_ENV
    progress: bool = True
    backend: str = "local"
    address: str | None = None
    ray_cpus: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "agent_options", tuple(sorted(self.agent_options)))
        for name in ("batch_size", "workers", "ray_cpus"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value <= 0):
                raise RunError(f"{name} must be a positive integer, got {value!r}")
        if self.backend not in BACKENDS:
            raise RunError(f"backend={self.backend!r} is invalid: expected one of {', '.join(BACKENDS)}")
        if self.backend != "ray" and (self.address is not None or self.ray_cpus is not None):
            raise RunError("address and ray_cpus need backend='ray' (--backend ray)")
        object.__setattr__(self, "agent", load_agent(self.agent))
        self._check_batch_memory()

    def _check_batch_memory(self) -> None:
        """Refuse a batch size whose batches (one per worker) do not fit in the memory."""
        if self.batch_size is None:
            return  # the automatic size is at most MAX_AUTO_BATCH
        workers = 1 if self.backend == "ray" else self.n_workers()  # a Ray node: one task's batch
        memory = available_memory()
        cap = max_batch_size(workers, memory) if memory is not None else None
        if cap is not None and memory is not None and self.batch_size > cap:
            need = self.batch_size * workers * BYTES_PER_ENV / 2**20
            per = f"{workers} workers x " if workers > 1 else ""
            raise RunError(
                f"batch_size={self.batch_size} needs about {need:.0f} MB ({per}{self.batch_size} envs x"
                f" {BYTES_PER_ENV / 2**20:.1f} MB), more than half of the {memory / 2**20:.0f} MB of memory"
                f" this process may use: use batch_size {cap} or fewer (or fewer workers)"
            )

    @property
    def resolved_agent(self) -> Agent:
        """The agent, resolved (what ``agent`` holds once the config is made)."""
        return cast(Agent, self.agent)

    @property
    def label(self) -> str:
        """The agent's name in records, messages and plots."""
        return self.resolved_agent.label

    @property
    def options(self) -> dict[str, Any]:
        """The factory options as a dict."""
        return dict(self.agent_options)

    def n_workers(self) -> int:
        """The number of worker processes this run uses: ``workers``, at most the usable cores.

        Each worker holds its own envs and policy instances; more workers than cores only
        add memory (a worker per batch of the default protocol would be 450 processes).
        """
        return min(self.workers or usable_cores(), usable_cores())

    def fingerprint(self) -> dict[str, Any]:
        """Everything that determines the results (not workers, batch size, progress or backend).

        Plain JSON: ``protocol``, ``agent`` (the label), ``agent_factory`` (the importable
        ``"module:attr"``, else the label), ``agent_options``, ``env``, ``model_sha256`` and
        ``model_companions_sha256`` with a model, and ``code`` (the digests of
        :func:`~toolreach_env.benchmark.provenance.code_digests`).

        Raises:
            RunError: the model file is missing or the options do not fit the factory.
        """
        agent = check_agent(self)
        options = {}
        for key, value in self.agent_options:
            options[key] = str(value) if isinstance(value, os.PathLike) else value
        data: dict[str, Any] = {
            "protocol": self.protocol.to_dict(),
            "agent": agent.label,
            "agent_factory": agent.spec or agent.label,
            "agent_options": options,
            "env": self.env,
        }
        if "model" in options:
            data["model_sha256"] = file_sha256(Path(options["model"]))
            companions = agent.info.model_files(Path(options["model"]))[1:]
            if companions:  # files read with the model (e.g. its normalisation statistics)
                data["model_companions_sha256"] = {
                    Path(f).name: file_sha256(Path(f)) if Path(f).is_file() else None for f in companions
                }
        data["code"] = code_digests(agent, self.env)
        plain: dict[str, Any] = json.loads(json.dumps(data))  # tuples -> lists: equal to the stored JSON
        return plain

    def batch_runner(self, **kwargs: Any) -> BatchRunner:
        """A :class:`BatchRunner` for this run's protocol and agent (``kwargs``: ``stop_check``)."""
        return BatchRunner(self.protocol, self.resolved_agent, self.options, self.env, **kwargs)


@dataclass(frozen=True)
class RunResult:
    """What a finished run leaves: its directory, every record and the summary."""

    out: Path
    records: tuple[dict[str, Any], ...]
    summary: dict[str, Any]
    wall_time: float
    new_trials: int


def run_trials(config: RunConfig, specs: Sequence[TrialSpec]) -> list[dict[str, Any]]:
    """Run ``specs`` in this process, in batches of ``config.batch_size`` (no files written).

    The simplest way to evaluate a policy from Python; :func:`run` adds workers, files,
    resuming and summaries.
    """
    runner = config.batch_runner()
    try:
        return [
            record
            for batch in _batches(specs, config.batch_size or MAX_AUTO_BATCH, 1)
            for record in runner.run_batch(batch)
        ]
    finally:
        runner.close()


def _batches(specs: Sequence[TrialSpec], batch_size: int | None, workers: int) -> list[list[TrialSpec]]:
    """Split ``specs`` into batches of one condition each.

    With ``batch_size`` None, each condition is cut into a multiple of ``workers`` batches of
    at most :data:`MAX_AUTO_BATCH` trials, so that the workers finish together.
    """
    batches: list[list[TrialSpec]] = []
    for condition in CONDITIONS:
        group = [s for s in specs if s.condition == condition]
        if not group:
            continue
        if batch_size is None:
            n_batches = workers * math.ceil(len(group) / (workers * MAX_AUTO_BATCH))
            size = math.ceil(len(group) / n_batches)
        else:
            size = batch_size
        batches += [group[i : i + size] for i in range(0, len(group), size)]
    return batches


def check_agent(config: RunConfig) -> Agent:
    """The run's agent, after checking its ``model`` option (given when needed, a file) and options.

    Raises:
        RunError: the model is missing, or an option is unknown or of the wrong type.
    """
    agent, options = config.resolved_agent, config.options
    if agent.info.requires_model and "model" not in options:
        raise RunError(f"agent {agent.label!r} needs --model PATH (a trained model file)")
    if "model" in options and not Path(options["model"]).is_file():
        raise RunError(f"model file {options['model']} does not exist")
    _check_options(agent.label, agent.factory, options)
    return agent


def check_picklable(config: RunConfig) -> None:
    """Fail unless the agent can be sent to the run's worker processes (with more than one).

    Raises:
        RunError: ``workers > 1`` with a factory that cannot be pickled (a lambda, a closure).
    """
    workers = config.n_workers()
    if config.backend != "local" or workers == 1:
        return  # in-process, or Ray (which cloudpickles functions by value)
    try:
        pickle.dumps(config.resolved_agent)
    except (pickle.PicklingError, AttributeError, TypeError) as exc:
        raise RunError(
            f"agent {config.label!r} cannot be sent to {workers} worker processes ({exc}): use a factory"
            " defined at the top level of a module (or a functools.partial of one), or workers=1"
        ) from None


_TYPE_NAMES = MappingProxyType(
    {bool: "true or false", int: "an integer", float: "a finite number", str: "a string"}
)


def _simple_types(hint: Any) -> tuple[type, ...] | None:
    """The plain types (bool, int, float, str, None) a hint allows, or None if it allows others."""
    if hint in _TYPE_NAMES:
        return (hint,)
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        allowed = tuple(type(None) if a is type(None) else a for a in typing.get_args(hint))
        if all(a in _TYPE_NAMES or a is type(None) for a in allowed):
            return allowed
    return None


def _matches(value: Any, allowed: tuple[type, ...]) -> bool:
    for kind in allowed:
        if kind is type(None) and value is None:
            return True
        if kind is bool and isinstance(value, bool):
            return True
        if kind is int and isinstance(value, int) and not isinstance(value, bool):
            return True
        if (
            kind is float
            and isinstance(value, int | float)
            and not isinstance(value, bool)
            and math.isfinite(value)
        ):
            return True
        if kind is str and isinstance(value, str):
            return True
    return False


def _check_options(agent: str, factory: PolicyFactory, options: Mapping[str, Any]) -> None:
    """Check the options against the factory's signature: known names, values of the annotated type.

    Only plain annotations (bool, int, float, str, optionally None) are checked; a factory
    taking ``**options`` checks the names it passes on itself.
    """
    try:
        parameters = list(inspect.signature(factory).parameters.values())[2:]  # batch_size, env_kwargs
        hints = typing.get_type_hints(factory)
    except (TypeError, ValueError, NameError):
        return
    named = {p.name: p for p in parameters if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
    open_ended = any(p.kind is p.VAR_KEYWORD for p in parameters)
    for key, value in options.items():
        if key not in named:
            if open_ended:
                continue
            accepted = ", ".join(named) or "none"
            raise RunError(f"agent {agent!r} has no option {key!r}: its options are {accepted}")
        allowed = _simple_types(hints.get(key))
        if allowed is not None and not _matches(value, allowed):
            expected = " or ".join("null" if a is type(None) else _TYPE_NAMES[a] for a in allowed)
            raise RunError(
                f"agent option {key}={value!r} is invalid for agent {agent!r}: expected {expected}"
            )


def validate(config: RunConfig) -> None:
    """Fail early, with one clear message, on what would make the run fail later.

    Checks the agent (:func:`check_agent`, :func:`check_picklable`), that env and policy can
    be built with the protocol's env arguments, and that the policy takes one step of the
    first trial (bad option values often show only then).

    Raises:
        RunError: with the message to show the user.
    """
    agent, options = check_agent(config), config.options
    check_picklable(config)
    condition = config.protocol.conditions[0]
    env_kwargs = config.protocol.env_kwargs_dict
    try:
        policy = agent.make(1, {"condition": condition, **env_kwargs}, **options)
        obs_mode = obs_mode_of(policy)
    except (TypeError, ValueError, OSError) as exc:
        raise RunError(f"agent {agent.label!r} could not be created: {exc}") from exc
    try:
        batch = make_env_batch(config.env, condition, 1, obs_mode, env_kwargs)
    except (TypeError, ValueError) as exc:
        raise RunError(f"the env rejected its arguments: {exc}") from exc
    try:
        spec = make_trial(config.protocol, condition, 0)
        for _ in play_episodes(policy, batch, [spec], 1, label=agent.label):
            pass
    except (TypeError, ValueError, ArithmeticError) as exc:
        given = ", ".join(f"{k}={v!r}" for k, v in options.items() if k != "model") or "no options"
        raise RunError(
            f"agent {agent.label!r} ({given}) failed on its first step: {type(exc).__name__}: {exc}"
        ) from exc
    finally:
        batch.close()


def run(config: RunConfig, out: str | os.PathLike[str], *, resume: bool = False) -> RunResult:
    """Run ``config`` into the directory ``out`` and summarise it.

    Args:
        config: agent, protocol, workers and batch size.
        out: run directory (created); holds ``config.json``, ``trials.jsonl``,
            ``summary.json``, ``summary.md`` and ``scores.png``.
        resume: continue a run in ``out`` with the same configuration, rerunning only the
            trials not written yet. Without it, ``out`` must hold no results.

    Raises:
        RunError: bad configuration or a run directory of another configuration / with
            results (nothing is written then).
        RunInterrupted: SIGTERM or SIGINT; the finished trials are on disk.
    """
    start = time.perf_counter()
    out = Path(out)
    fingerprint = config.fingerprint()
    validate(config)
    if config.backend == "ray":
        from toolreach_env.benchmark.ray_backend import require_ray

        require_ray(config.address)
    try:
        specs = make_trials(config.protocol)
    except ValueError as exc:
        raise RunError(str(exc)) from None
    workers = _note_workers(config)
    # The lock comes before the first look at the directory: two runs of one --out never
    # both read it as it was and then both write the missing trials.
    with rundir.locked(out) as held:
        records = _existing_records(out, fingerprint, resume, {spec.key: spec for spec in specs})
        done = {(r["condition"], r["trial"]) for r in records}
        pending = [spec for spec in specs if spec.key not in done]
        shown = progress(
            len(specs), initial=len(done), unit="trial", desc=config.label, enabled=config.progress
        )
        stream = contextlib.closing(_record_stream(config, fingerprint, pending, workers))
        with raise_on_signals(_interrupted), shown as bar, stream as batches:
            for number, batch_records in enumerate(batches):
                if number == 0:  # config.json only beside results: a failed start leaves none
                    rundir.write_config(held.checked(), fingerprint)
                rundir.append_records(held.checked(), batch_records)
                records += batch_records
                bar.update(len(batch_records))
        summary = summarize(records)
        rundir.write_outputs(held.checked(), fingerprint, summary, config.label)
    return RunResult(
        out=out,
        records=tuple(records),
        summary=summary,
        wall_time=time.perf_counter() - start,
        new_trials=len(pending),
    )


def _interrupted(signum: int) -> RunInterrupted:
    return RunInterrupted(f"interrupted by signal {signum}")


def _note_workers(config: RunConfig) -> int:
    """The run's worker count, with a note on stderr when it is fewer than asked for."""
    workers = config.n_workers()
    if config.workers is not None and workers < config.workers:
        print(
            f"toolreach: note: {workers} worker processes instead of {config.workers}: this machine"
            f" has {workers} usable cores, more workers would only add memory",
            file=sys.stderr,
        )
    return workers


def _existing_records(
    out: Path, fingerprint: Mapping[str, Any], resume: bool, by_key: Mapping[tuple[str, int], TrialSpec]
) -> list[dict[str, Any]]:
    """The records already in ``out``, checked against the run's configuration and trials.

    Raises:
        RunError: as :func:`~toolreach_env.benchmark.rundir.check_run_dir`, or a record of a
            trial outside the protocol or laid out differently.
    """
    existing = rundir.check_run_dir(out, fingerprint, resume)
    for record in existing:
        key = (record["condition"], record["trial"])
        if key not in by_key:
            raise RunError(f"{out}/{rundir.TRIALS_FILE} holds a trial {key} outside this protocol")
        if record["spec"] != by_key[key].to_dict():
            raise RunError(
                f"{out}/{rundir.TRIALS_FILE} holds trial {key} laid out differently from this protocol's:"
                " the directory mixes runs; choose another --out"
            )
    return existing


def _record_stream(
    config: RunConfig, fingerprint: Mapping[str, Any], pending: Sequence[TrialSpec], workers: int
) -> Generator[Records, None, None]:
    """The records of the ``pending`` trials, batch by batch as the run's backend finishes them.

    Closing it closes the backend's stream (stops the workers, cancels the Ray tasks).
    """
    if config.backend == "ray":
        from toolreach_env.benchmark.ray_backend import run_ray

        yield from run_ray(config, fingerprint, functools.partial(_batches, pending, config.batch_size))
        return
    batches = _batches(pending, config.batch_size, workers)
    if workers == 1 or len(batches) <= 1:
        yield from run_serial(config.batch_runner, batches)
    else:
        yield from run_local(config.batch_runner, batches, workers)

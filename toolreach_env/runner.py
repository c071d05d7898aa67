"""Run any policy through the benchmark protocol, in batches and worker processes.

:func:`run` is the whole job: it lays out the trials of a :class:`~toolreach_env.protocol.
ProtocolConfig`, splits them into batches of ``batch_size`` envs that one policy instance
drives together (one ``act`` call per env step for the whole batch), spreads the batches over
``workers`` processes, appends one JSON line per finished trial to ``trials.jsonl`` (flushed
as each batch finishes), and at the end writes ``summary.json``, ``summary.md`` and
``scores.png`` into the run directory.

A run directory remembers its configuration in ``config.json``. :func:`run` refuses to
write into a directory that holds results of another configuration, or any results at all
unless ``resume=True``; resuming reruns only the trials not yet written (a torn last line,
left by a killed process, is dropped and its trial rerun).

Results do not depend on ``workers`` or ``batch_size`` for policies that treat the trials
of a batch independently (stochastic policies get per-trial seeds through the optional
``seed`` hook of :class:`~toolreach_env.policy.SeedablePolicy`).
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import importlib
import importlib.util
import json
import math
import multiprocessing as mp
import os
import queue
import signal
import sys
import time
import traceback
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from toolreach_env.policy import (
    AgentNotFoundError,
    Policy,
    PolicyFactory,
    agent_source,
    load_factory,
    resolve_agent,
    stack_observations,
)
from toolreach_env.protocol import (
    CONDITIONS,
    ProtocolConfig,
    TrialSpec,
    make_record,
    make_trials,
    summarize,
    summary_markdown,
    trial_metrics,
)

__all__ = [
    "DEFAULT_ENV",
    "RunConfig",
    "RunError",
    "RunInterrupted",
    "RunResult",
    "check_agent",
    "load_records",
    "load_run",
    "plot_scores",
    "run",
    "run_trials",
    "validate",
]

DEFAULT_ENV = "toolreach_env.env:ToolReachEnv"
"""The env class the runner builds, as ``"module:attribute"``."""
CONFIG_FILE = "config.json"
TRIALS_FILE = "trials.jsonl"
SUMMARY_FILE = "summary.json"
TABLE_FILE = "summary.md"
PLOT_FILE = "scores.png"
MAX_AUTO_BATCH = 100
"""Upper bound of the automatic batch size."""
MODEL_AGENTS = frozenset({"ppo"})
"""Registered agents that cannot run without ``model``."""


class RunError(ValueError):
    """A run that cannot start: bad configuration, or a run directory it must not touch."""


class RunInterrupted(RuntimeError):
    """The run was stopped by SIGTERM or SIGINT; finished trials are on disk."""


@dataclass(frozen=True)
class RunConfig:
    """How to run one agent through a protocol.

    Attributes:
        protocol: the trials and metrics (what is measured).
        agent: a registered agent name or ``"module:factory"``.
        agent_options: keyword options for the factory as ``(name, value)`` pairs (e.g.
            ``(("model", "models/ppo.zip"),)``); a ``model`` path must exist.
        batch_size: envs per policy instance; None picks one that balances the workers.
        workers: worker processes; None = the number of CPU cores; 1 runs in-process.
        env: the env class as ``"module:attribute"``.
        progress: show a tqdm progress bar on stderr (when it is a terminal).
    """

    protocol: ProtocolConfig = field(default_factory=ProtocolConfig)
    agent: str = "oracle"
    agent_options: tuple[tuple[str, Any], ...] = ()
    batch_size: int | None = None
    workers: int | None = None
    env: str = DEFAULT_ENV
    progress: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "agent_options", tuple(sorted(self.agent_options)))
        for name in ("batch_size", "workers"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, int) or value <= 0):
                raise RunError(f"{name} must be a positive integer, got {value!r}")

    @property
    def options(self) -> dict[str, Any]:
        """The factory options as a dict."""
        return dict(self.agent_options)

    def n_workers(self) -> int:
        """The number of worker processes this run uses."""
        return self.workers or os.cpu_count() or 1

    def fingerprint(self) -> dict[str, Any]:
        """Everything that determines the results (not workers, batch size or progress).

        Raises:
            RunError: the agent is unknown or cannot be loaded, or its model file is missing.
        """
        check_agent(self)
        options = {}
        for key, value in self.agent_options:
            options[key] = str(value) if isinstance(value, os.PathLike) else value
        data: dict[str, Any] = {
            "protocol": self.protocol.to_dict(),
            "agent": self.agent,
            "agent_factory": resolve_agent(self.agent),
            "agent_options": options,
            "env": self.env,
        }
        if "model" in options:
            data["model_sha256"] = _sha256(Path(options["model"]))
        data["code"] = {
            "env": _source_digest(self.env.partition(":")[0].split(".")[0], ENV_SOURCES),
            "agent": _source_digest(agent_source(self.agent)),
        }
        return json.loads(json.dumps(data))  # tuples -> lists: compares equal to the stored JSON


@dataclass(frozen=True)
class RunResult:
    """What a finished run leaves: its directory, every record and the summary."""

    out: Path
    records: tuple[dict[str, Any], ...]
    summary: dict[str, Any]
    wall_time: float
    new_trials: int


ENV_SOURCES = ("env.py", "physics.py", "wrappers.py", "protocol.py")
"""Files of the env's package whose code determines results (hashed into the config)."""


def _source_digest(module_name: str, names: Sequence[str] | None = None) -> str | None:
    """sha256 of the Python sources of ``module_name``: every file of a package, or one module.

    ``names`` limits a package to those files. None when the sources cannot be found. Part
    of a run's configuration, so that results of changed code are not mixed with old ones.
    """
    try:
        spec = importlib.util.find_spec(module_name)
    except (ImportError, ValueError):
        return None
    if spec is None:
        return None
    if spec.submodule_search_locations:
        root = Path(next(iter(spec.submodule_search_locations)))
        files = sorted(root.rglob("*.py")) if names is None else [root / n for n in names]
    elif spec.origin and spec.origin.endswith(".py"):
        root, files = Path(spec.origin).parent, [Path(spec.origin)]
    else:
        return None
    digest = hashlib.sha256()
    for path in files:
        if path.is_file():
            digest.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def _import_attribute(spec: str) -> Any:
    module_name, _, attr = spec.partition(":")
    return getattr(importlib.import_module(module_name), attr)


# --------------------------------------------------------------------------------------------
# Stepping a batch


@dataclass
class _BatchRunner:
    """Runs batches of one condition: a cache of envs and policy instances (one process)."""

    config: RunConfig
    stop_check: Callable[[], bool] = lambda: False
    _factory: Any = None
    _env_cls: Any = None
    _policies: dict[tuple[str, int], Policy] = field(default_factory=dict)
    _envs: dict[str, list[Any]] = field(default_factory=dict)

    def _env_kwargs(self, condition: str) -> dict[str, Any]:
        return {"condition": condition, **self.config.protocol.env_kwargs_dict}

    def _policy(self, condition: str, size: int) -> Policy:
        key = (condition, size)
        if key not in self._policies:
            if self._factory is None:
                self._factory = load_factory(self.config.agent)
            self._policies[key] = self._factory(
                size, self._env_kwargs(condition), **self.config.options
            )
        return self._policies[key]

    def _env_list(self, condition: str, size: int, obs_mode: str) -> list[Any]:
        if self._env_cls is None:
            self._env_cls = _import_attribute(self.config.env)
        envs = self._envs.setdefault(condition, [])
        while len(envs) < size:
            envs.append(self._env_cls(obs_mode=obs_mode, **self._env_kwargs(condition)))
        return envs[:size]

    def close(self) -> None:
        """Close every cached env."""
        for envs in self._envs.values():
            for env in envs:
                env.close()
        self._envs.clear()

    def run_batch(self, specs: Sequence[TrialSpec]) -> list[dict[str, Any]]:
        """Run the trials ``specs`` (one condition) together; return their records."""
        condition = specs[0].condition
        if any(s.condition != condition for s in specs):
            raise ValueError("a batch must hold trials of one condition")
        protocol = self.config.protocol
        size, n_steps = len(specs), protocol.n_steps
        policy = self._policy(condition, size)
        envs = self._env_list(condition, size, getattr(policy, "obs_mode", "dict"))
        first = [
            env.reset(seed=spec.seed, options=spec.reset_options())[0]
            for env, spec in zip(envs, specs, strict=True)
        ]
        obs = stack_observations(first)
        seed = getattr(policy, "seed", None)
        if callable(seed):
            seed([spec.seed for spec in specs])
        policy.reset(obs)
        tip_to_ball = np.empty((n_steps, size), dtype=np.float64)
        grasped = np.empty((n_steps, size), dtype=bool)
        keys = list(obs) if isinstance(obs, dict) else None
        for t in range(n_steps):
            actions = np.asarray(policy.act(obs))
            if actions.shape != (size, 4):
                raise ValueError(
                    f"policy {self.config.agent!r} returned actions of shape {actions.shape},"
                    f" expected {(size, 4)}"
                )
            step_obs, distances, held = [], [], []
            for env, action in zip(envs, actions, strict=True):
                o, _, _, _, info = env.step(action)
                step_obs.append(o)
                distances.append(info["tip_to_ball"])
                held.append(info["grasped"])
            tip_to_ball[t] = distances
            grasped[t] = held
            if keys is not None:
                obs = {key: np.array([o[key] for o in step_obs]) for key in keys}
            else:
                obs = np.array(step_obs)
            if t % 256 == 255 and self.stop_check():
                raise RunInterrupted("stopped")
        records = []
        for i, spec in enumerate(specs):
            metrics = trial_metrics(
                tip_to_ball[:, i],
                grasped[:, i],
                success_distance=protocol.success_distance,
                final_window=protocol.final_window,
                curve_bins=protocol.curve_bins,
            )
            records.append(make_record(spec, metrics))
        return records


@dataclass(frozen=True)
class TrialStep:
    """One step of :func:`play_trial`: the step index, the env after it, its info."""

    t: int
    env: Any
    policy: Policy
    spec: TrialSpec
    info: dict[str, Any]


def play_trial(
    agent: str,
    condition: str,
    trial: int,
    *,
    n_trials: int = 150,
    steps: int = 3000,
    seed: int = 0,
    env_kwargs: Mapping[str, Any] | None = None,
    agent_options: Mapping[str, Any] | None = None,
    progress: bool = False,
    desc: str | None = None,
) -> Iterator[TrialStep]:
    """Run one benchmark trial with a batch-of-one policy, yielding after every step.

    The trial is ``trial`` of ``condition`` in the protocol of ``n_trials`` trials and base
    ``seed``, laid out exactly as :func:`run` lays it out; videos and traces use this loop.

    Raises:
        ValueError: unknown condition, ``trial`` outside ``[0, n_trials)``, ``steps <= 0``.
        AgentNotFoundError: unknown agent.
    """
    from toolreach_env.protocol import CONDITIONS as ALL_CONDITIONS
    from toolreach_env.protocol import ProtocolConfig, make_trial

    if condition not in ALL_CONDITIONS:
        raise ValueError(f"condition={condition!r} is invalid: expected one of {', '.join(ALL_CONDITIONS)}")
    if not 0 <= trial < n_trials:
        raise ValueError(f"trial={trial} is out of range: expected an index in [0, {n_trials - 1}]")
    if steps <= 0:
        raise ValueError(f"steps={steps} is invalid: expected a positive integer")
    env_kwargs = dict(env_kwargs or {})
    protocol = ProtocolConfig.create(env_kwargs, conditions=(condition,), n_trials=n_trials, n_steps=steps, seed=seed)
    spec = make_trial(protocol, condition, trial)
    kwargs = {"condition": condition, **env_kwargs}
    policy = load_factory(agent)(1, kwargs, **dict(agent_options or {}))
    env_cls = _import_attribute(DEFAULT_ENV)
    env = env_cls(obs_mode=getattr(policy, "obs_mode", "dict"), **kwargs)
    from tqdm import tqdm

    try:
        obs, _ = env.reset(seed=spec.seed, options=spec.reset_options())
        seeder = getattr(policy, "seed", None)
        if callable(seeder):
            seeder([spec.seed])
        policy.reset(stack_observations([obs]))
        label = desc or f"{agent} {condition} #{trial}"
        for t in tqdm(range(steps), desc=label, disable=not progress, unit="step"):
            action = np.asarray(policy.act(stack_observations([obs])))[0]
            obs, _, _, _, info = env.step(action)
            yield TrialStep(t, env, policy, spec, info)
    finally:
        env.close()


def run_trials(config: RunConfig, specs: Sequence[TrialSpec]) -> list[dict[str, Any]]:
    """Run ``specs`` in this process, in batches of ``config.batch_size`` (no files written).

    The simplest way to evaluate a policy from Python; :func:`run` adds workers, files,
    resuming and summaries.
    """
    runner = _BatchRunner(config)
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


# --------------------------------------------------------------------------------------------
# Worker processes


def _worker_main(
    config: RunConfig, jobs: Any, results: Any, parent_pid: int
) -> None:  # pragma: no cover - runs in a child process
    """Loop of one worker process: take batches, send back records (or the error)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    runner = _BatchRunner(config, stop_check=lambda: os.getppid() != parent_pid)
    try:
        while True:
            try:
                job = jobs.get(timeout=1.0)
            except queue.Empty:
                if os.getppid() != parent_pid:
                    return
                continue
            if job is None:
                return
            try:
                results.put(("ok", runner.run_batch(job)))
            except RunInterrupted:
                return
            except BaseException:
                results.put(("error", traceback.format_exc()))
                return
    finally:
        runner.close()


def _run_parallel(
    config: RunConfig, batches: list[list[TrialSpec]], workers: int
) -> Iterator[list[dict[str, Any]]]:
    """Yield the records of each batch as worker processes finish them."""
    context = mp.get_context("spawn")
    jobs, results = context.Queue(), context.Queue()
    for batch in batches:
        jobs.put(batch)
    n_procs = min(workers, len(batches))
    for _ in range(n_procs):
        jobs.put(None)
    procs = [
        context.Process(
            target=_worker_main, args=(config, jobs, results, os.getpid()), daemon=True
        )
        for _ in range(n_procs)
    ]
    for proc in procs:
        proc.start()
    try:
        remaining = len(batches)
        while remaining:
            try:
                status, payload = results.get(timeout=0.5)
            except queue.Empty:
                if not any(proc.is_alive() for proc in procs):
                    raise RuntimeError("every worker process exited before the run finished") from None
                continue
            if status == "error":
                raise RuntimeError(f"a worker failed:\n{payload}")
            remaining -= 1
            yield payload
    finally:
        for proc in procs:
            if proc.is_alive():
                proc.terminate()
        for proc in procs:
            proc.join(timeout=5)
        jobs.cancel_join_thread()
        results.cancel_join_thread()


def _run_serial(config: RunConfig, batches: list[list[TrialSpec]]) -> Iterator[list[dict[str, Any]]]:
    runner = _BatchRunner(config)
    try:
        for batch in batches:
            yield runner.run_batch(batch)
    finally:
        runner.close()


@contextlib.contextmanager
def _signals_raise() -> Iterator[None]:
    """Turn SIGTERM (and SIGINT) into :class:`RunInterrupted` while the run goes on."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise RunInterrupted(f"interrupted by signal {signum}")

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


# --------------------------------------------------------------------------------------------
# Run directory


def load_records(path: Path, *, repair: bool = False) -> list[dict[str, Any]]:
    """Read the records of ``trials.jsonl``.

    A last line that is incomplete (no newline) or not valid JSON - what a killed writer can
    leave - is dropped; with ``repair=True`` the file is truncated to the good lines so that
    the trial is rerun. An invalid line elsewhere raises :class:`RunError`.
    """
    if not path.exists():
        return []
    data = path.read_bytes()
    lines = data.split(b"\n")
    records, good_end, offset = [], 0, 0
    for number, line in enumerate(lines, start=1):
        end = offset + len(line) + 1
        is_last = number == len(lines) or (number == len(lines) - 1 and lines[-1] == b"")
        complete = number < len(lines)
        if line.strip():
            try:
                record = json.loads(line) if complete else None
            except json.JSONDecodeError:
                record = None
            if record is None:
                if not is_last:
                    raise RunError(f"{path}: line {number} is not valid JSON; the file is damaged")
                print(
                    f"toolreach: {path}: dropped a torn last line (that trial will be rerun)",
                    file=sys.stderr,
                )
                break
            records.append(record)
        good_end = min(end, len(data))
        offset = end
    if repair and good_end < len(data):
        with path.open("r+b") as handle:
            handle.truncate(good_end)
    return records


def _check_run_dir(out: Path, config: RunConfig, resume: bool) -> list[dict[str, Any]]:
    """Validate ``out`` for ``config``; return the records already there (resume)."""
    config_path, trials_path = out / CONFIG_FILE, out / TRIALS_FILE
    if out.exists() and not out.is_dir():
        raise RunError(f"--out {out} exists and is not a directory")
    fingerprint = config.fingerprint()
    if config_path.exists():
        try:
            stored = json.loads(config_path.read_text())
        except json.JSONDecodeError as exc:
            raise RunError(f"{config_path} is not valid JSON: {exc}") from exc
        if stored != fingerprint:
            names = {"code.agent": "the agent's code", "code.env": "the env's code"}
            differing = sorted(names.get(d, d) for d in _differences(stored, fingerprint))
            raise RunError(
                f"{out} holds results of a different configuration (differs in: "
                f"{', '.join(differing) or 'format'}); choose another --out"
            )
    elif trials_path.exists() and trials_path.stat().st_size:
        raise RunError(f"{out} holds results without a {CONFIG_FILE}; choose another --out")
    existing = load_records(trials_path, repair=resume)
    if existing and not resume:
        raise RunError(
            f"{out} already holds {len(existing)} trial results; pass --resume to continue it"
            " or choose another --out"
        )
    return existing


def _differences(a: Any, b: Any, path: str = "") -> Iterator[str]:
    """Dotted paths (``protocol.`` dropped) where two JSON values differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in set(a) | set(b):
            yield from _differences(a.get(key), b.get(key), f"{path}.{key}" if path else key)
    elif a != b:
        yield path.removeprefix("protocol.")


def check_agent(config: RunConfig) -> PolicyFactory:
    """The agent's factory, after checking its ``model`` option (given when needed, a file).

    Raises:
        RunError: the agent is unknown or cannot be imported, or the model is missing.
    """
    options = config.options
    try:
        factory = load_factory(config.agent)
    except AgentNotFoundError as exc:
        raise RunError(str(exc)) from exc
    if config.agent in MODEL_AGENTS and "model" not in options:
        raise RunError(f"agent {config.agent!r} needs --model PATH (a trained model file)")
    if "model" in options and not Path(options["model"]).is_file():
        raise RunError(f"model file {options['model']} does not exist")
    return factory


def validate(config: RunConfig) -> None:
    """Fail early, with one clear message, on what would make the run fail later.

    Checks the agent (:func:`check_agent`) and that env and policy can be built with the
    protocol's env arguments.

    Raises:
        RunError: with the message to show the user.
    """
    options = config.options
    factory = check_agent(config)
    condition = config.protocol.conditions[0]
    env_kwargs = {"condition": condition, **config.protocol.env_kwargs_dict}
    try:
        policy = factory(1, env_kwargs, **options)
    except (TypeError, ValueError, OSError) as exc:
        raise RunError(f"agent {config.agent!r} could not be created: {exc}") from exc
    try:
        env = _import_attribute(config.env)(
            obs_mode=getattr(policy, "obs_mode", "dict"), **env_kwargs
        )
    except (TypeError, ValueError) as exc:
        raise RunError(f"the env rejected its arguments: {exc}") from exc
    env.close()


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[Any]:
    """Open ``path`` for appending under an exclusive lock (one writer per run directory)."""
    with path.open("ab") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as exc:
            raise RunError(f"another run is writing to {path.parent}") from exc
        yield handle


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
    existing = _check_run_dir(out, config, resume)
    validate(config)
    specs = make_trials(config.protocol)
    by_key = {spec.key: spec for spec in specs}
    done: set[tuple[str, int]] = set()
    for record in existing:
        key = (record.get("condition"), record.get("trial"))
        if key not in by_key:
            raise RunError(f"{out}/{TRIALS_FILE} holds a trial {key} outside this protocol")
        if key in done:
            raise RunError(f"{out}/{TRIALS_FILE} holds trial {key} twice; the file is damaged")
        done.add(key)
    pending = [spec for spec in specs if spec.key not in done]
    out.mkdir(parents=True, exist_ok=True)
    (out / CONFIG_FILE).write_text(json.dumps(fingerprint, indent=2) + "\n")
    records = list(existing)
    workers = config.n_workers()
    batches = _batches(pending, config.batch_size, workers)
    from tqdm.auto import tqdm

    with (
        _locked(out / TRIALS_FILE) as handle,
        _signals_raise(),
        tqdm(
            total=len(specs),
            initial=len(done),
            unit="trial",
            desc=f"{config.agent}",
            disable=None if config.progress else True,
            dynamic_ncols=True,
        ) as bar,
    ):
        stream = (
            _run_serial(config, batches)
            if workers == 1 or len(batches) <= 1
            else _run_parallel(config, batches, workers)
        )
        try:
            for batch_records in stream:
                handle.write(
                    b"".join(json.dumps(r).encode() + b"\n" for r in batch_records)
                )
                handle.flush()
                os.fsync(handle.fileno())
                records += batch_records
                bar.update(len(batch_records))
        finally:
            close = getattr(stream, "close", None)
            if close is not None:
                close()
    summary = summarize(records)
    _write_outputs(out, fingerprint, summary, config.agent)
    return RunResult(
        out=out,
        records=tuple(records),
        summary=summary,
        wall_time=time.perf_counter() - start,
        new_trials=len(pending),
    )


def _write_outputs(out: Path, fingerprint: Mapping[str, Any], summary: Mapping[str, Any], label: str) -> None:
    (out / SUMMARY_FILE).write_text(
        json.dumps({"config": fingerprint, "summary": summary}, indent=2) + "\n"
    )
    protocol = fingerprint["protocol"]
    title = (
        f"{label}: {protocol['n_trials']} trials x {protocol['n_steps']} steps per condition,"
        f" seed {protocol['seed']}"
    )
    (out / TABLE_FILE).write_text(summary_markdown(summary, title=title))
    plot_scores({label: summary}, out / PLOT_FILE)


def load_run(out: str | os.PathLike[str]) -> tuple[dict[str, Any], dict[str, Any]]:
    """The stored configuration and the summary (recomputed from ``trials.jsonl``) of a run.

    Raises:
        RunError: ``out`` is not a run directory.
    """
    out = Path(out)
    if not (out / CONFIG_FILE).is_file():
        raise RunError(f"{out} is not a run directory (no {CONFIG_FILE})")
    config = json.loads((out / CONFIG_FILE).read_text())
    records = load_records(out / TRIALS_FILE)
    if not records:
        raise RunError(f"{out} holds no trial results")
    return config, summarize(records)


# --------------------------------------------------------------------------------------------
# Plots

_METRICS = (
    ("accuracy", "accuracy_ci", "accuracy (%)", 100.0),
    ("time_mean", "time_ci", "time (steps)", 1.0),
    ("error_mean", "error_ci", "error (px)", 1.0),
)


def _series(block: Mapping[str, Any], key: str, ci_key: str, scale: float) -> tuple[np.ndarray, ...]:
    speeds, values, low, high = [], [], [], []
    for speed, stats in block["by_speed"].items():
        value = stats[key]
        speeds.append(float(speed))
        values.append(np.nan if value is None else scale * value)
        low.append(np.nan if stats[ci_key][0] is None else scale * stats[ci_key][0])
        high.append(np.nan if stats[ci_key][1] is None else scale * stats[ci_key][1])
    return tuple(np.asarray(v, dtype=float) for v in (speeds, values, low, high))


def _set_limits(ax: Any, key: str, peak: float) -> None:
    """Accuracy on 0-100 %; time and error up to a little over the highest mean.

    The intervals of a few trials per speed can be far wider than the data; they are drawn
    but do not set the scale.
    """
    if key == "accuracy":
        ax.set_ylim(-3, 103)
    elif np.isfinite(peak) and peak > 0:
        ax.set_ylim(0, 1.3 * peak)


def plot_scores(summaries: Mapping[str, Mapping[str, Any]], path: str | os.PathLike[str]) -> None:
    """Accuracy, time and error against speed (the paper's score figure) as a PNG.

    One run: three panels, one line per condition. Several runs (``label -> summary``): a
    grid of metric rows by condition columns, one line per run. Shaded bands: 95 % intervals.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    conditions = [c for c in CONDITIONS if any(c in s for s in summaries.values())]
    single = len(summaries) == 1
    if single:
        fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), squeeze=False)
        (summary,) = summaries.values()
        for column, (key, ci_key, label, scale) in enumerate(_METRICS):
            ax = axes[0, column]
            peak = 0.0
            for condition in conditions:
                speeds, values, low, high = _series(summary[condition], key, ci_key, scale)
                (line,) = ax.plot(speeds, values, marker="o", label=condition)
                ax.fill_between(speeds, low, high, color=line.get_color(), alpha=0.2)
                peak = np.nanmax([peak, *values]) if column else peak
            _set_limits(ax, key, peak)
            ax.set_xlabel("speed (px/step)")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
        axes[0, 0].legend(fontsize="small")
        fig.suptitle(next(iter(summaries)))
    else:
        fig, axes = plt.subplots(
            3, len(conditions), figsize=(4.2 * len(conditions), 9), squeeze=False, sharex=True
        )
        handles: dict[str, Any] = {}
        for column, condition in enumerate(conditions):
            for row, (key, ci_key, label, scale) in enumerate(_METRICS):
                ax = axes[row, column]
                peak = 0.0
                for name, summary in summaries.items():
                    if condition not in summary:
                        continue
                    speeds, values, low, high = _series(summary[condition], key, ci_key, scale)
                    color = f"C{list(summaries).index(name)}"
                    (line,) = ax.plot(speeds, values, marker="o", label=name, color=color)
                    ax.fill_between(speeds, low, high, color=color, alpha=0.2)
                    handles.setdefault(name, line)
                    peak = np.nanmax([peak, *values])
                _set_limits(ax, key, peak)
                ax.grid(alpha=0.3)
                if column == 0:
                    ax.set_ylabel(label)
                if row == 0:
                    ax.set_title(condition)
                if row == 2:
                    ax.set_xlabel("speed (px/step)")
        fig.legend(list(handles.values()), list(handles), loc="upper center", ncol=len(handles))
        fig.tight_layout(rect=(0, 0, 1, 0.96))
    if single:
        fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

"""The Ray backend: batches of trials as Ray tasks, on this machine or on a cluster.

``toolreach evaluate --backend ray`` runs each batch of trials as one Ray task that calls
the same :class:`~toolreach_env.benchmark.episode.BatchRunner` as the local backend; the
driver appends each batch's records to the run directory as its task returns, so resuming,
summaries and plots do not change. Ray is imported only here, and only when this backend is
asked for (the ``ray`` extra: ``pip install -e ".[ray]"``).

What reaches a task without a shared file system:

* the code: every node must run the same env and agent code (the same image or install);
  each task compares the digests of its node's code with the run's and fails loudly
  otherwise (:class:`CodeMismatchError`);
* model files: the ``model`` option's file and its companions
  (:attr:`~toolreach_env.benchmark.agents.AgentInfo.model_files`) travel as bytes through
  Ray's object store and are written to a temporary directory on the worker;
* the agent itself: the run's :class:`~toolreach_env.benchmark.agents.Agent` travels
  (cloudpickled) with its config; a factory whose module lives in the working directory
  (not installed) has its module or package copied into a staging directory that Ray ships
  as the tasks' runtime environment (``working_dir``).

The run directory stays on the driver's machine: only the driver writes it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import importlib.util
import os
import shutil
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from toolreach_env.benchmark.agents import Agent, AgentLike, load_agent
from toolreach_env.benchmark.errors import RunError, RunInterrupted, install_hint
from toolreach_env.benchmark.files import keep_signal_handlers
from toolreach_env.benchmark.protocol import TrialSpec
from toolreach_env.benchmark.provenance import changed_code, code_digests

__all__ = [
    "EXTRA_HINT",
    "CodeMismatchError",
    "check_node_code",
    "ray_session",
    "require_ray",
    "run_ray",
    "stage_user_code",
]

EXTRA_HINT = install_hint("ray")
"""How to get Ray, as error messages say it."""
TASK_RETRIES = 3
"""Times Ray reruns a batch whose worker process or node died (a Python error is not retried)."""

SHUTDOWN_THREAD = "toolreach-ray-shutdown"
"""Name of the thread that stops a local Ray instance after a run."""
CONNECT_TIMEOUT = 5.0
"""Seconds to wait for the head's port to answer before a run starts."""

Records = list[dict[str, Any]]
RunConfig = Any
"""A :class:`~toolreach_env.benchmark.runner.RunConfig` (the runner imports this module, not
the other way round)."""


class CodeMismatchError(RunError):
    """A Ray node runs other env or agent code than the driver (its results would differ)."""


def require_ray(address: str | None = None, *, what: str = "--backend ray") -> Any:
    """The ``ray`` module, after checking that a cluster listens at ``address`` (``HOST:PORT``).

    Called before a run writes anything, so that a missing Ray or a wrong address leaves no
    trace (Ray itself would retry a dead address for minutes).

    Raises:
        RunError: Ray is not installed (the message names ``what`` needs it and the
            extra), or nothing answers at ``address``.
    """
    if importlib.util.find_spec("ray") is None:
        raise RunError(f"{what} needs Ray, which is not installed; {EXTRA_HINT}")
    if address and "://" not in address and address != "auto":
        host, sep, port = address.rpartition(":")
        if not sep or not host or not port.isdigit():
            raise RunError(f"--address {address!r} is invalid: expected HOST:PORT of the Ray head")
        import socket

        try:
            socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT).close()
        except OSError as exc:
            raise RunError(
                f"--address {address}: no Ray head answers there ({exc.strerror or exc})"
            ) from None
    import ray

    return ray


@contextlib.contextmanager
def ray_session(
    address: str | None = None,
    num_cpus: int | None = None,
    *,
    agent: AgentLike | None = None,
    worker_logs: bool = True,
) -> Iterator[Any]:
    """Ray, connected: to the cluster at ``address``, or to a new local instance of ``num_cpus``.

    ``agent``: an agent whose code lives in the working directory is shipped to the workers
    as the job's ``working_dir`` (:func:`stage_user_code`; Ray takes local folders only for
    a whole job). ``worker_logs=False`` keeps the workers' output off the driver's terminal
    (their errors still reach it as exceptions). Already connected (e.g. inside a Ray Tune
    trial): that connection, and its runtime environment, is used and left open. Otherwise
    the connection (and a local instance started here) ends with the block. The local
    instance is given 127.0.0.1 as its node address (Ray's servers still listen on every
    interface: Ray has no setting against it), has no dashboard, and its workers run at the
    driver's priority. The driver's SIGTERM and SIGINT handlers are kept (``ray.init``
    replaces them), so an interrupted run still stops cleanly.

    Raises:
        RunError: Ray is missing, or no cluster answers at ``address``.
    """
    ray = require_ray()
    for thread in threading.enumerate():
        if thread.name == SHUTDOWN_THREAD and thread is not threading.current_thread():
            thread.join()
    if ray.is_initialized():
        yield ray
        return
    _connect(ray, address, num_cpus, load_agent(agent) if agent is not None else None, worker_logs)
    try:
        yield ray
    finally:
        if address:
            ray.shutdown()  # only disconnects
        else:
            # Stopping a local instance takes over a second (each Ray process gets its time to
            # exit): it goes on in a thread while the run writes its summary and plot. Python
            # waits for the thread before it exits; the next session waits for it first.
            threading.Thread(target=ray.shutdown, name=SHUTDOWN_THREAD).start()


def _connect(
    ray: Any, address: str | None, num_cpus: int | None, agent: Agent | None, worker_logs: bool
) -> None:
    """``ray.init`` as :func:`ray_session` describes it (the driver's signal handlers kept).

    Raises:
        RunError: no cluster answers at ``address``.
    """
    import logging

    options: dict[str, Any] = {
        "include_dashboard": False,
        "logging_level": logging.WARNING,
        "log_to_driver": worker_logs,
    }
    with tempfile.TemporaryDirectory(prefix="toolreach-ray-") as staging, keep_signal_handlers():
        staged = stage_user_code(agent, Path(staging) / "code") if agent is not None else None
        if staged is not None:
            options["runtime_env"] = {"working_dir": str(staged)}
        try:
            if address:
                ray.init(address=address, **options)
            else:
                # "local": never attach to some other Ray instance found on the machine. Ray lowers
                # its workers' priority (nice 15) by default: on a busy machine they would then lose
                # to every other process, unlike the local backend's workers. Metrics need Ray's
                # dashboard extra, which is not installed; without them the raylet does not wait
                # for a metrics agent (about 0.8 s of every start).
                ray.init(
                    address="local",
                    num_cpus=num_cpus,
                    _node_ip_address="127.0.0.1",
                    _system_config={"worker_niceness": 0, "enable_metrics_collection": False},
                    **options,
                )
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise RunError(f"--address {address}: could not connect to a Ray cluster ({exc})") from None
        # leaving the block removes the staging folder: ray.init has uploaded it


def check_node_code(agent: Agent, env: str, expected: Mapping[str, Any]) -> None:
    """Fail unless this process runs the env and agent code of ``expected`` (a run's ``code``).

    Raises:
        CodeMismatchError: naming the node, what differs and both digests.
    """
    actual = code_digests(agent, env)
    differing = [name for name in ("env", "agent") if actual.get(name) != expected.get(name)]
    if differing:
        import socket

        detail = "; ".join(
            f"{name} code: driver {str(expected.get(name))[:12]}, node {str(actual.get(name))[:12]}"
            for name in differing
        )
        changed = [name for name in changed_code(expected, actual) or [] if name.endswith(".py")]
        if changed:
            detail += f"; modules that differ: {', '.join(changed)}"
        raise CodeMismatchError(
            f"Ray node {socket.gethostname()} runs other code than the driver ({detail}): install the"
            " same version of toolreach and the agent on every node (the same image)"
        )


def _model_payload(config: RunConfig, fingerprint: Mapping[str, Any]) -> dict[str, bytes] | None:
    """The bytes of the model file and its companions, by path relative to the model's folder."""
    if "model" not in config.options:
        return None
    model = Path(config.options["model"])
    files = config.resolved_agent.info.model_files(model)
    payload: dict[str, bytes] = {}
    for path in files:
        path = Path(path)
        try:
            name = path.resolve().relative_to(model.resolve().parent).as_posix()
        except ValueError:
            raise RunError(f"model file {path} is not in the folder of --model {model}") from None
        if not path.is_file():
            raise RunError(f"model file {path} (needed with --model {model}) does not exist")
        payload[name] = path.read_bytes()
    expected = fingerprint.get("model_sha256")
    if expected and hashlib.sha256(payload[model.name]).hexdigest() != expected:
        raise RunError(f"model file {model} changed since the run started")
    return payload


def _write_models(payload: Mapping[str, bytes], model_name: str) -> tuple[Path, Path]:
    """Write the model files into a new temporary directory; ``(directory, model path)``."""
    folder = Path(tempfile.mkdtemp(prefix="toolreach-model-"))
    for name, data in payload.items():
        target = folder / name
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)
    return folder, folder / model_name


def _run_batch(
    config: RunConfig, code: Mapping[str, Any], model_refs: Sequence[Any], batch: Sequence[TrialSpec]
) -> Records:  # pragma: no cover - runs in a Ray worker
    """A Ray task: check this node's code, put the models on its disk, run one batch."""
    check_node_code(config.resolved_agent, config.env, code)
    folder = None
    try:
        if model_refs:
            import ray

            payload = ray.get(model_refs[0])
            folder, path = _write_models(payload, Path(config.options["model"]).name)
            options = {**config.options, "model": str(path)}
            config = dataclasses.replace(config, agent_options=tuple(options.items()))
        runner = config.batch_runner()
        try:
            records: Records = runner.run_batch(batch)
            return records
        finally:
            runner.close()
    finally:
        if folder is not None:
            shutil.rmtree(folder, ignore_errors=True)


def stage_user_code(agent: Agent, into: Path) -> Path | None:
    """Copy the top-level module or package of an agent's factory that lives in the working
    directory into ``into`` (to ship as Ray's ``working_dir``); None if there is none.

    Registered agents and modules installed elsewhere are expected on every node already.
    """
    if agent.registered:
        return None
    top = agent.module.split(".")[0]
    spec = importlib.util.find_spec(top)
    if spec is None or spec.origin in (None, "built-in", "frozen"):
        return None
    if spec.submodule_search_locations:
        source = Path(next(iter(spec.submodule_search_locations)))
    else:
        source = Path(spec.origin)
    cwd = Path(os.getcwd()).resolve()
    if cwd not in source.resolve().parents or Path(sys.prefix).resolve() in source.resolve().parents:
        return None
    into.mkdir(parents=True, exist_ok=True)
    if source.is_dir():
        shutil.copytree(source, into / source.name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    else:
        shutil.copy2(source, into / source.name)
    return into


def run_ray(
    config: RunConfig,
    fingerprint: Mapping[str, Any],
    make_batches: Callable[[int], list[list[TrialSpec]]],
) -> Iterator[Records]:
    """Yield the records of each batch as its Ray task finishes.

    Connects (:func:`ray_session` with ``config.address`` / ``config.ray_cpus``), cuts the
    trials with ``make_batches(cpus)`` for the CPUs it may use (``config.ray_cpus``, else
    the cluster's), and keeps at most that many tasks running. Closing the generator
    (interrupt, error) cancels the tasks still running.

    Raises:
        CodeMismatchError: a node runs other code.
        RuntimeError: a task failed (its traceback is in the message).
    """
    if not make_batches(1):  # nothing left to run: no need to start Ray
        return
    local_cpus = config.ray_cpus or config.n_workers()
    with ray_session(config.address, local_cpus, agent=config.resolved_agent) as ray:
        cpus = config.ray_cpus or max(1, int(ray.cluster_resources().get("CPU", 1)))
        batches = make_batches(cpus)
        # "DEFAULT": the tasks may use the whole cluster, also when a sweep's Tune trial (which
        # holds a placement group of its own) submits them
        task = ray.remote(_run_batch).options(
            num_cpus=1, max_retries=TASK_RETRIES, retry_exceptions=False, scheduling_strategy="DEFAULT"
        )
        payload = _model_payload(config, fingerprint)
        model_refs = [ray.put(payload)] if payload is not None else []
        code_ref = fingerprint["code"]
        config_ref = ray.put(config)
        queue = list(reversed(batches))
        running: list[Any] = []
        try:
            while queue or running:
                while queue and len(running) < cpus:
                    running.append(task.remote(config_ref, code_ref, model_refs, queue.pop()))
                try:
                    ready, running = ray.wait(running, num_returns=1, timeout=0.5)
                except SystemError as exc:  # a signal handler raised inside Ray's C++ wait
                    if isinstance(exc.__cause__, RunInterrupted):
                        raise exc.__cause__ from None
                    raise
                for ref in ready:
                    yield _result(ray, ref)
        finally:
            for ref in running:
                ray.cancel(ref, force=True)


def _result(ray: Any, ref: Any) -> Records:
    """The records of a finished task, or its error as the driver should see it."""
    try:
        records: Records = ray.get(ref)
        return records
    except ray.exceptions.RayTaskError as exc:
        cause = getattr(exc, "cause", None)
        if isinstance(cause, CodeMismatchError):
            raise CodeMismatchError(str(cause)) from None
        raise RuntimeError(f"a Ray task failed:\n{exc}") from None

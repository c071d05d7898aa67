"""Where batches of trials run: in this process, or in local worker processes.

A backend takes batches of :class:`~toolreach_env.benchmark.protocol.TrialSpec` and yields
each batch's records as it finishes (in any order); the runner appends them to the run
directory. ``make_runner(stop_check=...)`` builds the
:class:`~toolreach_env.benchmark.episode.BatchRunner` that runs the batches; it must be
picklable for worker processes (e.g. ``RunConfig.batch_runner``, which carries the run's
:class:`~toolreach_env.benchmark.agents.Agent`: the runner checks it with
:func:`~toolreach_env.benchmark.runner.check_picklable` before any worker starts).
"""

from __future__ import annotations

import ast
import contextlib
import multiprocessing as mp
import multiprocessing.connection as mp_connection
import os
import signal
import sys
import traceback
from collections.abc import Callable, Iterator
from typing import Any

from toolreach_env.benchmark.episode import BatchRunner
from toolreach_env.benchmark.errors import RunError, RunInterrupted
from toolreach_env.benchmark.protocol import TrialSpec

__all__ = ["Records", "check_main_guard", "run_local", "run_serial"]

RunnerFactory = Callable[..., BatchRunner]
Records = list[dict[str, Any]]


def run_serial(make_runner: RunnerFactory, batches: list[list[TrialSpec]]) -> Iterator[Records]:
    """Run the batches one after the other in this process."""
    runner = make_runner()
    try:
        for batch in batches:
            yield runner.run_batch(batch)
    finally:
        runner.close()


def _worker_main(
    make_runner: RunnerFactory, conn: Any, parent_pid: int
) -> None:  # pragma: no cover - runs in a child process
    """Loop of one worker process: receive batches on its own pipe, send back records (or the error)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    runner = make_runner(stop_check=lambda: os.getppid() != parent_pid)
    try:
        while True:
            try:
                job = conn.recv()
            except (EOFError, OSError):  # the parent is gone
                return
            if job is None:
                return
            try:
                sent = _send(conn, ("ok", runner.run_batch(job)))
            except RunInterrupted:
                return
            except BaseException as exc:  # of the batch, or records that do not pickle
                _send(conn, ("error", f"{type(exc).__name__}: {exc}", traceback.format_exc()))
                return
            if not sent:
                return
    finally:
        runner.close()


def _send(conn: Any, message: tuple[Any, ...]) -> bool:  # pragma: no cover - runs in a child process
    """Send ``message`` to the parent; False, quietly, if the parent is gone (killed: a broken pipe)."""
    try:
        conn.send(message)
    except OSError:
        return False
    return True


def _has_main_guard(source: str) -> bool:
    """True if ``source`` has a top-level ``if __name__ == "__main__":``."""
    for node in ast.parse(source).body:
        if isinstance(node, ast.If) and isinstance(node.test, ast.Compare):
            names = [node.test.left, *node.test.comparators]
            if any(isinstance(n, ast.Name) and n.id == "__name__" for n in names) and any(
                isinstance(n, ast.Constant) and n.value == "__main__" for n in names
            ):
                return True
    return False


def check_main_guard(workers: int) -> None:
    """Refuse to spawn workers from a script without an ``if __name__ == "__main__":`` guard.

    Spawned workers import the main script again; without the guard each would run the
    script's top-level code (and this run) once more and die, so the run would end in
    "every worker process exited" with the reason buried in the workers' tracebacks.

    Raises:
        RunError: the main module is a ``.py`` file whose top level has no such guard.
    """
    path = getattr(sys.modules.get("__main__"), "__file__", None)
    if not path or not str(path).endswith(".py") or not os.path.isfile(path):
        return  # an interactive session, `python -c`, a notebook or a frozen entry point
    try:
        with open(path, encoding="utf-8") as handle:
            guarded = _has_main_guard(handle.read())
    except (OSError, SyntaxError, UnicodeDecodeError):
        return
    if not guarded:
        raise RunError(
            f"workers={workers} starts worker processes that re-import {path}: put its top-level"
            ' code under `if __name__ == "__main__":` (or use workers=1)'
        )


def _batch_name(batch: list[TrialSpec]) -> str:
    return f"{batch[0].condition} trials {batch[0].index}-{batch[-1].index}"


class _Workers:
    """``n`` spawned worker processes, each with its own pipe, and the batch each one runs."""

    def __init__(self) -> None:
        self.procs: list[Any] = []
        self.conns: list[Any] = []
        self.running: dict[int, list[TrialSpec]] = {}

    def start(self, make_runner: RunnerFactory, n: int) -> None:
        """Spawn ``n`` workers, each building its runner with ``make_runner``."""
        context = mp.get_context("spawn")
        for _ in range(n):
            parent_end, child_end = context.Pipe()
            proc = context.Process(
                target=_worker_main, args=(make_runner, child_end, os.getpid()), daemon=True
            )
            proc.start()
            child_end.close()  # so that the worker's death is an EOF here
            self.procs.append(proc)
            self.conns.append(parent_end)

    def give(self, i: int, batch: list[TrialSpec]) -> None:
        """Send worker ``i`` its next batch."""
        self.running[i] = batch
        try:
            self.conns[i].send(batch)
        except OSError:
            raise self.dead(i) from None

    def finished(self) -> Iterator[tuple[int, Records]]:
        """Wait for the next workers to answer; yield ``(worker, records)`` of each.

        Raises:
            RunError: a worker died or its batch raised.
        """
        running = list(self.running)
        ready = mp_connection.wait(
            [self.conns[i] for i in running] + [self.procs[i].sentinel for i in running]
        )
        for i in running:
            if self.conns[i] not in ready and self.procs[i].sentinel not in ready:
                continue
            try:
                message = self.conns[i].recv() if self.conns[i].poll() else None
            except (EOFError, OSError):
                message = None
            if message is None:
                raise self.dead(i)
            if message[0] == "error":
                raise RunError(
                    f"the policy or env failed on {_batch_name(self.running[i])} in a worker process:"
                    f" {message[1]} (rerun with --workers 1 for the traceback); the finished trials are kept"
                )
            yield i, message[1]

    def retire(self, i: int) -> None:
        """Worker ``i`` has no more work: tell it to exit."""
        del self.running[i]
        with contextlib.suppress(OSError):
            self.conns[i].send(None)

    def dead(self, i: int) -> RunError:
        """The error of worker ``i`` gone (killed, out of memory) while running its batch."""
        self.procs[i].join(timeout=5)
        code = self.procs[i].exitcode
        how = f"was killed by signal {-code}" if code is not None and code < 0 else f"exited (code {code})"
        return RunError(
            f"worker process {self.procs[i].pid} {how} while running {_batch_name(self.running[i])};"
            " the finished trials are kept: rerun with --resume"
        )

    def stop(self) -> None:
        """Terminate the workers still alive and close the pipes."""
        for proc in self.procs:
            if proc.is_alive():
                proc.terminate()
        for proc in self.procs:
            proc.join(timeout=5)
        for conn in self.conns:
            conn.close()


def run_local(make_runner: RunnerFactory, batches: list[list[TrialSpec]], workers: int) -> Iterator[Records]:
    """Yield the records of each batch as ``workers`` spawned processes finish them.

    Each worker has its own pipe and gets its next batch only when it has sent the last
    one back, so a worker that dies (killed, out of memory) holds no lock the others need
    and is noticed at once.

    Raises:
        RunError: a worker died or its batch raised (the finished batches were yielded), or
            the main script lacks an ``if __name__ == "__main__":`` guard (:func:`check_main_guard`).
    """
    check_main_guard(workers)
    todo = list(reversed(batches))
    pool = _Workers()
    try:
        pool.start(make_runner, min(workers, len(batches)))
        for i in range(len(pool.procs)):
            pool.give(i, todo.pop())
        while pool.running:
            for i, records in pool.finished():
                yield records
                if todo:
                    pool.give(i, todo.pop())
                else:
                    pool.retire(i)
    finally:
        pool.stop()

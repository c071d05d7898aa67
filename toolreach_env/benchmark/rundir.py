"""Run directories: what a run leaves on disk, how it is checked, resumed and read back.

A run directory holds

* ``config.json``: the run's fingerprint (protocol, agent, options, code digests), written
  when its first trial results are;
* ``trials.jsonl``: one JSON record per finished trial, appended as trials finish;
* ``summary.md``, ``scores.png`` and, last, ``summary.json``: written when the run completes.

Every file but ``trials.jsonl`` is written atomically (a temporary file, flushed to the
disk, renamed over the old one: :mod:`toolreach_env.benchmark.files`), so a killed run or a full disk leaves either the old file
or the new one, never a part. ``trials.jsonl`` only grows, one whole batch of lines per
write; a write that fails is cut back to the lines before it, and a torn last line (what
a killed process can leave) is dropped on resume and its trial rerun.

One run at a time: a run holds the directory's exclusive lock (:func:`locked`) from before
it reads the directory until it has written its summary, and checks before each write that
the path still names the directory it locked (:meth:`LockedDir.checked`: a run renamed while
it runs stops rather than write into a new directory of the old name). A directory holding
results of another configuration (another protocol, agent, option or code: the changed
modules are named) is never written into; a damaged one (a line that is not a trial record
or one whose values are ill-typed or contradict each other, :mod:`~toolreach_env.benchmark.records`;
a trial stored twice; an unreadable ``config.json`` beside results) is refused with a
message that says how to repair it, never used silently.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shlex
import sys
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from toolreach_env.benchmark import files
from toolreach_env.benchmark.errors import RunError
from toolreach_env.benchmark.files import (
    DirectoryLocked,
    append_jsonl,
    directory_lock,
    remove_stale_temporaries,
    write_json,
)
from toolreach_env.benchmark.provenance import changed_code
from toolreach_env.benchmark.records import record_problem
from toolreach_env.benchmark.report import plot_scores, summary_markdown
from toolreach_env.benchmark.stats import summarize
from toolreach_env.conditions import CONDITIONS

__all__ = [
    "CONFIG_FILE",
    "PLOT_FILE",
    "RECORD_KEYS",
    "SUMMARY_FILE",
    "TABLE_FILE",
    "TRIALS_FILE",
    "LockedDir",
    "RunContents",
    "append_records",
    "check_run_dir",
    "load_records",
    "load_run",
    "locked",
    "read_run",
    "write_config",
    "write_outputs",
]

CONFIG_FILE = "config.json"
TRIALS_FILE = "trials.jsonl"
SUMMARY_FILE = "summary.json"
TABLE_FILE = "summary.md"
PLOT_FILE = "scores.png"
RECORD_KEYS = ("condition", "trial", "speed", "picked", "success", "time", "error", "spec")
"""Keys every trial record holds (what the statistics read)."""
_CONFIG_KEYS = ("protocol", "agent", "agent_options", "env", "code")


def _write_error(path: Path, exc: OSError, kept: str) -> RunError:
    """The one-line error of a failed write (full disk, read-only or missing directory)."""
    reason = os.strerror(exc.errno) if exc.errno else str(exc)
    hint = {
        errno.ENOSPC: "free some space",
        errno.EDQUOT: "free some space",
        errno.EROFS: "the file system is read-only: choose an --out on a writable disk",
        errno.EACCES: "choose an --out you may write to",
        errno.EPERM: "choose an --out you may write to",
    }.get(exc.errno or 0, "fix the cause")
    return RunError(f"cannot write {path}: {reason}; {kept}; {hint} and rerun with --resume")


def _damaged(path: Path, number: int, what: str) -> RunError:
    return RunError(
        f"{path}: line {number} {what}; the file is damaged: delete that line"
        f" (sed -i '{number}d' {shlex.quote(str(path))}) and rerun with --resume to recompute its trial"
    )


def _check_record(path: Path, number: int, record: Any) -> dict[str, Any]:
    if not isinstance(record, dict):
        raise _damaged(path, number, f"is a JSON {type(record).__name__}, not a trial record")
    missing = [key for key in RECORD_KEYS if key not in record]
    if missing:
        raise _damaged(path, number, f"is not a trial record (no {', '.join(missing)})")
    trial = record["trial"]
    if (
        record["condition"] not in CONDITIONS
        or isinstance(trial, bool)
        or not isinstance(trial, int)
        or trial < 0
    ):
        raise _damaged(path, number, f"names no trial (condition {record['condition']!r}, trial {trial!r})")
    problem = record_problem(record)
    if problem is not None:
        raise _damaged(path, number, f"is not a valid trial record ({problem})")
    return record


def load_records(path: Path, *, repair: bool = False) -> list[dict[str, Any]]:
    """Read the records of ``trials.jsonl``, checking that each line is one trial's record.

    A last line that is incomplete (no newline) or not valid JSON - what a killed writer can
    leave - is dropped; with ``repair=True`` the file is truncated to the good lines so that
    the trial is rerun.

    Raises:
        RunError: a line before the last that is not a trial record, or a trial stored
            twice (the message says how to repair the file).
    """
    if not path.exists():
        return []
    data = path.read_bytes()
    lines = data.split(b"\n")
    records, good_end, offset = [], 0, 0
    seen: dict[tuple[str, int], tuple[int, dict[str, Any]]] = {}
    for number, line in enumerate(lines, start=1):
        end = offset + len(line) + 1
        is_last = number == len(lines) or (number == len(lines) - 1 and lines[-1] == b"")
        complete = number < len(lines)
        if line.strip():
            try:
                record = json.loads(line) if complete else None
            except (json.JSONDecodeError, UnicodeDecodeError):
                record = None
            if record is None:
                if not is_last:
                    raise _damaged(path, number, "is not valid JSON")
                print(
                    f"toolreach: {path}: dropped a torn last line (that trial will be rerun)", file=sys.stderr
                )
                break
            record = _check_record(path, number, record)
            key = (record["condition"], record["trial"])
            if key in seen:
                first, other = seen[key]
                same = "identical" if other == record else "different results"
                raise RunError(
                    f"{path} holds trial {key} twice (lines {first} and {number}, {same}); the file is"
                    f" damaged: delete line {number} (sed -i '{number}d' {shlex.quote(str(path))})"
                    + ("" if other == record else f" and line {first}, then rerun with --resume")
                )
            seen[key] = (number, record)
            records.append(record)
        good_end = min(end, len(data))
        offset = end
    if repair and good_end < len(data):
        with path.open("r+b") as handle:
            handle.truncate(good_end)
            os.fsync(handle.fileno())
    return records


def _differences(a: Any, b: Any, path: str = "") -> Iterator[str]:
    """Dotted paths (``protocol.`` dropped) where two JSON values differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in set(a) | set(b):
            yield from _differences(a.get(key), b.get(key), f"{path}.{key}" if path else key)
    elif a != b:
        yield path.removeprefix("protocol.")


def _read_config(path: Path) -> dict[str, Any]:
    """The stored fingerprint; :class:`RunError` (with the reason) if it is unreadable."""
    try:
        stored = json.loads(path.read_bytes())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise RunError(f"{path} is damaged (not valid JSON: {exc})") from None
    if not isinstance(stored, dict) or any(key not in stored for key in _CONFIG_KEYS):
        raise RunError(f"{path} is damaged (not a run configuration)")
    if not isinstance(stored["protocol"], dict):
        raise RunError(f"{path} is damaged (its protocol is not an object)")
    return stored


def _other_configuration(out: Path, stored: Mapping[str, Any], fingerprint: Mapping[str, Any]) -> RunError:
    """The refusal of results of another configuration, naming what differs (the changed
    modules by path when the code changed)."""
    changed = changed_code(stored.get("code") or {}, fingerprint["code"])
    if changed is None:
        return RunError(
            f"{out} holds results of a different configuration (made by an older toolreach, whose"
            " code digests cannot be checked against this code); choose another --out"
        )
    other = {key: value for key, value in stored.items() if key != "code"}
    differing = sorted(_differences(other, {k: v for k, v in fingerprint.items() if k != "code"}))
    if changed and changed[0] not in ("the env's code", "the agent's code"):
        differing.append(f"the code of {', '.join(changed)}, changed since the run started")
    else:
        differing += changed
    return RunError(
        f"{out} holds results of a different configuration (differs in: "
        f"{'; '.join(differing) or 'format'}); choose another --out"
    )


def check_run_dir(out: Path, fingerprint: Mapping[str, Any], resume: bool) -> list[dict[str, Any]]:
    """Check that ``out`` may take the run of ``fingerprint``; return the records already there.

    Call it holding the directory's lock (:func:`locked`). A directory without results
    (no trial record yet) may take any configuration: its ``config.json``, even a damaged
    one, is replaced when the first results are written.

    Raises:
        RunError: ``out`` is not a directory, is damaged, holds results of another
            configuration, or holds results and ``resume`` is False.
    """
    config_path, trials_path = out / CONFIG_FILE, out / TRIALS_FILE
    if out.exists() and not out.is_dir():
        raise RunError(f"--out {out} exists and is not a directory")
    existing = load_records(trials_path, repair=resume)
    if not existing:
        return []
    if not config_path.exists():
        raise RunError(
            f"{out} holds {len(existing)} trial results without a {CONFIG_FILE}: their configuration is"
            " unknown; choose another --out"
        )
    try:
        stored = _read_config(config_path)
    except RunError as exc:
        raise RunError(
            f"{exc}; the {len(existing)} trial results beside it cannot be checked against this run:"
            f" restore {CONFIG_FILE} from a copy, or choose another --out"
        ) from None
    if stored != fingerprint:
        raise _other_configuration(out, stored, fingerprint)
    if not resume:
        raise RunError(
            f"{out} already holds {len(existing)} trial results; pass --resume to continue it or choose another --out"
        )
    return existing


def write_config(out: Path, fingerprint: Mapping[str, Any]) -> None:
    """Store the run's fingerprint in ``out`` (atomically).

    Raises:
        RunError: the file cannot be written (full or read-only disk).
    """
    path = out / CONFIG_FILE
    try:
        write_json(path, fingerprint)
    except OSError as exc:
        raise _write_error(path, exc, "no trial result was lost") from None


@dataclass(frozen=True)
class LockedDir:
    """A run directory whose lock this process holds: its path and the locked descriptor."""

    path: Path
    fd: int

    def checked(self) -> Path:
        """The path, after checking that it still names the locked directory (call it before
        each write: a run renamed while it runs must not write into a new directory of the
        old name).

        Raises:
            RunError: the directory was moved, replaced or deleted; the message says where
                the run's results are now.
        """
        if files.names_descriptor(self.path, self.fd):
            return self.path
        now = files.descriptor_path(self.fd)
        where = f"its results are in {now}" if now else "its directory was deleted"
        raise RunError(
            f"the run directory {self.path} was moved or replaced while the run was writing it ({where}):"
            f" the run stopped, writing nothing under {self.path}"
            + (f"; continue it with --out {now} --resume" if now else "")
        )


def _dangling(out: Path) -> RunError | None:
    if out.is_symlink() and not out.exists():
        return RunError(
            f"--out {out} is a symbolic link to {os.readlink(out)}, which does not exist: create that"
            " directory or choose another --out"
        )
    if out.exists() and not out.is_dir():
        return RunError(f"--out {out} exists and is not a directory")
    return None


@contextlib.contextmanager
def locked(out: Path) -> Iterator[LockedDir]:
    """Hold the exclusive lock of the run directory ``out`` (created if missing).

    The lock is the directory's own (``flock`` on it, no lock file); the system releases it
    when the process ends, however it ends. A directory this call created and left empty
    is removed again, so a run refused before its first result leaves nothing behind.
    Writers check :meth:`LockedDir.checked` before each write.

    Raises:
        RunError: another process holds the lock, or ``out`` cannot be created.
    """
    problem = _dangling(out)
    if problem is not None:
        raise problem
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RunError(
            f"cannot create the run directory {out}: {os.strerror(exc.errno or 0) or exc}"
        ) from None
    with contextlib.ExitStack() as held:
        try:
            fd = held.enter_context(directory_lock(out))
        except DirectoryLocked:
            raise RunError(
                f"another run is using {out} (it holds the directory's lock): wait until it ends or choose another --out"
            ) from None
        remove_stale_temporaries(out)  # of a killed writer: no live one while we hold the lock
        try:
            yield LockedDir(out, fd)
        finally:
            if created and files.names_descriptor(out, fd):
                with contextlib.suppress(OSError):
                    out.rmdir()  # only if empty


def append_records(out: Path, records: list[dict[str, Any]]) -> None:
    """Append ``records`` to ``out/trials.jsonl`` in one write, flushed to the disk
    (:func:`~toolreach_env.benchmark.files.append_jsonl`: a failed write is cut back).

    Raises:
        RunError: the records cannot be written (the trials written before are kept).
    """
    path = out / TRIALS_FILE
    try:
        append_jsonl(path, records)
    except OSError as exc:
        raise _write_error(path, exc, "the trials written before are kept") from None


def write_outputs(out: Path, fingerprint: Mapping[str, Any], summary: Mapping[str, Any], label: str) -> None:
    """Write ``summary.md``, ``scores.png`` and, last, ``summary.json`` of a finished run (atomically).

    Raises:
        RunError: a file cannot be written (every trial is kept; a resume writes them).
    """
    protocol = fingerprint["protocol"]
    title = f"{label}: {protocol['n_trials']} trials x {protocol['n_steps']} steps per condition, seed {protocol['seed']}"
    path = out / TABLE_FILE
    try:
        files.write_atomic(path, summary_markdown(summary, title=title))
        path = out / PLOT_FILE
        plot_scores({label: summary}, path)
        path = out / SUMMARY_FILE
        write_json(path, {"config": fingerprint, "summary": summary})
    except OSError as exc:
        raise _write_error(path, exc, "every trial result is kept") from None


@dataclass(frozen=True)
class RunContents:
    """What a run directory holds, checked.

    Attributes:
        config: the stored fingerprint.
        records: every trial record (each trial once).
        expected: trials the protocol has (conditions x trials per condition).
    """

    config: dict[str, Any]
    records: tuple[dict[str, Any], ...]
    expected: int

    @property
    def complete(self) -> bool:
        """Every trial of the protocol has its record."""
        return len(self.records) == self.expected


def read_run(out: str | os.PathLike[str]) -> RunContents:
    """The checked configuration and records of the run directory ``out`` (read only).

    Raises:
        RunError: ``out`` is not a run directory, holds no results, or is damaged (an
            unreadable ``config.json``, a line that is not a trial record, a trial twice, a
            trial outside the protocol); the message says how to repair it.
    """
    out = Path(out)
    if not (out / CONFIG_FILE).is_file():
        raise RunError(f"{out} is not a run directory (no {CONFIG_FILE})")
    try:
        config = _read_config(out / CONFIG_FILE)
    except RunError as exc:
        raise RunError(
            f"{exc}: its results cannot be attributed to a configuration; restore it from a copy"
        ) from None
    protocol = config["protocol"]
    try:
        conditions = [str(c) for c in protocol["conditions"]]
        n_trials = int(protocol["n_trials"])
    except (KeyError, TypeError, ValueError):
        raise RunError(
            f"{out / CONFIG_FILE} is damaged (its protocol has no conditions or n_trials)"
        ) from None
    records = load_records(out / TRIALS_FILE)
    if not records:
        raise RunError(f"{out} holds no trial results")
    for record in records:
        if record["condition"] not in conditions or record["trial"] >= n_trials:
            key = (record["condition"], record["trial"])
            raise RunError(
                f"{out / TRIALS_FILE} holds trial {key}, outside the protocol of its {CONFIG_FILE}: the"
                " directory mixes runs; choose the right one"
            )
    return RunContents(config=config, records=tuple(records), expected=len(conditions) * n_trials)


def load_run(out: str | os.PathLike[str]) -> tuple[dict[str, Any], dict[str, Any]]:
    """The stored configuration and the summary (recomputed from ``trials.jsonl``) of a run.

    Raises:
        RunError: as :func:`read_run`.
    """
    contents = read_run(out)
    return contents.config, summarize(contents.records)

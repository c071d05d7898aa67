"""Run directories: what a run leaves on disk, how it is checked, resumed and read back.

A run directory holds

* ``config.json``: the run's fingerprint (protocol, agent, options, code digests);
* ``trials.jsonl``: one JSON record per finished trial, appended as trials finish;
* ``summary.json``, ``summary.md``, ``scores.png``: written when the run completes.

A directory holding results of another configuration is never written into; resuming
reruns only the trials not yet written (a torn last line, left by a killed process, is
dropped and its trial rerun).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import sys
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from toolreach_env.benchmark.errors import RunError
from toolreach_env.benchmark.report import plot_scores, summary_markdown
from toolreach_env.benchmark.stats import summarize

__all__ = [
    "CONFIG_FILE",
    "PLOT_FILE",
    "SUMMARY_FILE",
    "TABLE_FILE",
    "TRIALS_FILE",
    "append_records",
    "check_run_dir",
    "load_records",
    "load_run",
    "locked",
    "write_config",
    "write_outputs",
]

CONFIG_FILE = "config.json"
TRIALS_FILE = "trials.jsonl"
SUMMARY_FILE = "summary.json"
TABLE_FILE = "summary.md"
PLOT_FILE = "scores.png"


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
                print(f"toolreach: {path}: dropped a torn last line (that trial will be rerun)", file=sys.stderr)
                break
            records.append(record)
        good_end = min(end, len(data))
        offset = end
    if repair and good_end < len(data):
        with path.open("r+b") as handle:
            handle.truncate(good_end)
    return records


def _differences(a: Any, b: Any, path: str = "") -> Iterator[str]:
    """Dotted paths (``protocol.`` dropped) where two JSON values differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in set(a) | set(b):
            yield from _differences(a.get(key), b.get(key), f"{path}.{key}" if path else key)
    elif a != b:
        yield path.removeprefix("protocol.")


def check_run_dir(out: Path, fingerprint: Mapping[str, Any], resume: bool) -> list[dict[str, Any]]:
    """Check that ``out`` may take the run of ``fingerprint``; return the records already there.

    Raises:
        RunError: ``out`` is not a directory, holds results of another configuration, or
            holds results and ``resume`` is False.
    """
    config_path, trials_path = out / CONFIG_FILE, out / TRIALS_FILE
    if out.exists() and not out.is_dir():
        raise RunError(f"--out {out} exists and is not a directory")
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
            f"{out} already holds {len(existing)} trial results; pass --resume to continue it or choose another --out"
        )
    return existing


def write_config(out: Path, fingerprint: Mapping[str, Any]) -> None:
    """Create ``out`` and store the run's fingerprint in it."""
    out.mkdir(parents=True, exist_ok=True)
    (out / CONFIG_FILE).write_text(json.dumps(fingerprint, indent=2) + "\n")


@contextlib.contextmanager
def locked(out: Path) -> Iterator[Any]:
    """Open ``out/trials.jsonl`` for appending under an exclusive lock (one writer per directory)."""
    path = out / TRIALS_FILE
    with path.open("ab") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as exc:
            raise RunError(f"another run is writing to {path.parent}") from exc
        yield handle


def append_records(handle: Any, records: list[dict[str, Any]]) -> None:
    """Append ``records`` to an open ``trials.jsonl`` and flush them to the disk."""
    handle.write(b"".join(json.dumps(r).encode() + b"\n" for r in records))
    handle.flush()
    os.fsync(handle.fileno())


def write_outputs(out: Path, fingerprint: Mapping[str, Any], summary: Mapping[str, Any], label: str) -> None:
    """Write ``summary.json``, ``summary.md`` and ``scores.png`` of a finished run."""
    (out / SUMMARY_FILE).write_text(json.dumps({"config": fingerprint, "summary": summary}, indent=2) + "\n")
    protocol = fingerprint["protocol"]
    title = f"{label}: {protocol['n_trials']} trials x {protocol['n_steps']} steps per condition, seed {protocol['seed']}"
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

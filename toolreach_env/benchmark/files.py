"""File primitives every writer of the project shares: atomic replacement, JSON-lines
appends, directory locks and signal handling.

* :func:`atomic_path` / :func:`write_atomic`: a file is replaced by a complete new one or
  not at all (a temporary file beside it, flushed to the disk, renamed over it, the folder
  flushed too), so a kill or a full disk leaves either the old file or the new one.
* :func:`append_jsonl`: records appended as whole lines in one write, flushed to the disk;
  a write that fails is cut back, so the file keeps whole lines only.
* :func:`directory_lock`: the exclusive ``flock`` of a directory itself (no lock file); the
  system releases it however the holder ends. :func:`names_descriptor` tells whether a path
  still names the locked directory (a renamed one does not).
* :func:`raise_on_signals`, :func:`shield_signals`, :func:`keep_signal_handlers`: SIGINT and
  SIGTERM turned into an exception for a block, held off while a save completes, or
  protected from a library that installs its own handlers. Handlers can be set only in the
  main thread: elsewhere (a Ray Tune trial's thread) the first two do nothing, and whoever
  owns the process stops it.

Errors are the operating system's (``OSError``); each caller says in its own words what
was kept and what to do.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import signal
import threading
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

__all__ = [
    "INTERRUPT_SIGNALS",
    "TMP_MARK",
    "DirectoryLocked",
    "append_jsonl",
    "atomic_path",
    "descriptor_path",
    "directory_lock",
    "fsync_dir",
    "keep_signal_handlers",
    "names_descriptor",
    "raise_on_signals",
    "remove_stale_temporaries",
    "shield_signals",
    "write_atomic",
    "write_json",
]

INTERRUPT_SIGNALS = (signal.SIGINT, signal.SIGTERM)
"""What stops a run: Ctrl-C and ``kill``."""
TMP_MARK = ".tmp-"
"""Part of every temporary name :func:`atomic_path` makes (``.<stem>.tmp-<pid><suffix>``)."""


class DirectoryLocked(RuntimeError):
    """Another process holds the directory's lock."""


def fsync_dir(directory: Path) -> None:
    """Flush a directory's entries (a rename or a new file in it) to the disk."""
    fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary path beside ``path`` to write; on success it is synced and renamed onto ``path``.

    The temporary name keeps ``path``'s suffix, so writers that choose the format from it
    (matplotlib, imageio) or append a missing one (stable-baselines3's ``.zip``) write
    exactly that file. On an error the temporary file is removed and ``path`` is left as
    it was.
    """
    target = Path(path)
    tmp = target.with_name(f".{target.stem}{TMP_MARK}{os.getpid()}{target.suffix}")
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, target)
        fsync_dir(target.parent)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def write_atomic(path: str | os.PathLike[str], data: bytes | str) -> None:
    """Replace ``path`` by ``data`` (text is UTF-8) atomically."""
    raw = data.encode() if isinstance(data, str) else data
    with atomic_path(path) as tmp, tmp.open("wb") as handle:
        handle.write(raw)


def write_json(path: str | os.PathLike[str], value: Any, *, indent: int | None = 2) -> None:
    """Replace ``path`` by ``value`` as JSON (one trailing newline) atomically."""
    write_atomic(path, json.dumps(value, indent=indent) + "\n")


def append_jsonl(path: str | os.PathLike[str], records: Iterable[Mapping[str, Any]]) -> None:
    """Append ``records`` to ``path`` as JSON lines, in one write, flushed to the disk.

    A write that fails (a full disk) is cut back to the file's size before it, so the file
    holds whole lines only; a kill during the write can leave a torn last line, which the
    readers of such files drop. A new file's folder entry is flushed too.

    Raises:
        OSError: the file cannot be opened or written (nothing of this call stays in it).
    """
    target = Path(path)
    data = b"".join(json.dumps(dict(r)).encode() + b"\n" for r in records)
    created = not target.exists()
    fd = os.open(target, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        start = os.fstat(fd).st_size
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view) :]
            os.fsync(fd)
            if created:
                fsync_dir(target.parent)
        except OSError:
            with contextlib.suppress(OSError):
                os.ftruncate(fd, start)
                os.fsync(fd)
            raise
    finally:
        os.close(fd)


def remove_stale_temporaries(directory: Path) -> None:
    """Remove what killed writers of :func:`atomic_path` left in ``directory``.

    Call it holding the directory's lock: no live writer can own one then.
    """
    for leftover in directory.glob(f".*{TMP_MARK}*"):
        with contextlib.suppress(OSError):
            leftover.unlink()


@contextlib.contextmanager
def directory_lock(directory: str | os.PathLike[str]) -> Iterator[int]:
    """Hold the exclusive ``flock`` of ``directory`` (which must exist) for the block.

    Yields the directory's open descriptor. The lock belongs to the open file, so the
    system releases it when the holder ends, however it ends.

    Raises:
        DirectoryLocked: another process (or another open of it) holds the lock.
        OSError: the directory cannot be opened.
    """
    fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise DirectoryLocked(str(directory)) from None
        yield fd
    finally:
        os.close(fd)


def names_descriptor(path: str | os.PathLike[str], fd: int) -> bool:
    """True if ``path`` names the file (or directory) open as ``fd``: same device and inode."""
    try:
        named = os.stat(path)
    except OSError:
        return False
    held = os.fstat(fd)
    return (named.st_dev, named.st_ino) == (held.st_dev, held.st_ino)


def descriptor_path(fd: int) -> str | None:
    """Where the directory open as ``fd`` is now (Linux; None elsewhere or if it was deleted)."""
    try:
        now = os.readlink(f"/proc/self/fd/{fd}")
    except OSError:
        return None
    return None if now.endswith(" (deleted)") else now


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def raise_on_signals(make_error: Callable[[int], BaseException]) -> Iterator[None]:
    """Raise ``make_error(signum)`` on SIGINT or SIGTERM inside the block; restore the handlers after.

    An explicit handler for both, because a background job inherits SIGINT ignored and
    SIGTERM's default would kill the process with nothing saved. Outside the main thread
    nothing is changed.
    """
    if not _in_main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise make_error(signum)

    previous = {sig: signal.signal(sig, handler) for sig in INTERRUPT_SIGNALS}
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


@contextlib.contextmanager
def shield_signals() -> Iterator[list[int]]:
    """Hold off SIGINT and SIGTERM while the block runs (a save that must complete).

    Yields the list of the signals that arrived meanwhile, for the caller to act on once
    the block is done. Outside the main thread nothing is changed (the list stays empty).
    """
    caught: list[int] = []
    if not _in_main_thread():
        yield caught
        return
    previous = {
        sig: signal.signal(sig, lambda signum, frame: caught.append(signum)) for sig in INTERRUPT_SIGNALS
    }
    try:
        yield caught
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


@contextlib.contextmanager
def keep_signal_handlers() -> Iterator[None]:
    """Restore the SIGINT and SIGTERM handlers after the block (for libraries that set their own)."""
    if not _in_main_thread():
        yield
        return
    saved = {sig: signal.getsignal(sig) for sig in INTERRUPT_SIGNALS}
    try:
        yield
    finally:
        for sig, handler in saved.items():
            if handler is not None:
                signal.signal(sig, handler)

"""How much memory a run may use, and how many envs a batch may hold within it.

Each env of a batch costs about :data:`BYTES_PER_ENV` (its pymunk space, observations and the
per-step distances the loop keeps for the trial's metrics), and every worker process holds a
whole batch. A batch that does not fit is refused before it starts: past the limit a process
fails inside a C allocation (pymunk, NumPy), which can end it with no message at all.
"""

from __future__ import annotations

import os
import resource
from pathlib import Path

__all__ = ["BYTES_PER_ENV", "available_memory", "max_batch_size"]

BYTES_PER_ENV = 300_000
"""Memory of one env of a batch, bytes: a bound, not a measure (the resident memory of batches
of 5 to 400 envs grew by about 0.1 MB per env for the oracle over 3000 steps and 0.06 MB for
the active-inference agent over 100 steps; the rest is room for an agent's own state per env)."""
_USABLE_SHARE = 0.5
"""The part of the available memory the batches may take (the rest: the interpreter,
libraries, the agent's models, other programs)."""


def _meminfo_available() -> int | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _cgroup_available() -> int | None:
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if limit == "max":
            return None
        return max(0, int(limit) - int(Path("/sys/fs/cgroup/memory.current").read_text()))
    except (OSError, ValueError):
        return None


def _rlimit_available() -> int | None:
    """Room left under the address-space limit (``ulimit -v``), if there is one."""
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft == resource.RLIM_INFINITY:
        return None
    try:
        used = int(Path("/proc/self/statm").read_text().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        used = 0
    return max(0, soft - used)


def available_memory() -> int | None:
    """Bytes this process may still allocate: the least of the system's available memory, its
    control group's room and its address-space limit; None if none of them is known."""
    known = [m for m in (_meminfo_available(), _cgroup_available(), _rlimit_available()) if m is not None]
    return min(known) if known else None


def max_batch_size(workers: int, memory: int | None = None) -> int | None:
    """The most envs per batch that ``workers`` processes, each with one batch, fit in half of
    ``memory`` (default: :func:`available_memory`); None if the memory is unknown."""
    memory = available_memory() if memory is None else memory
    if memory is None:
        return None
    return max(1, int(memory * _USABLE_SHARE) // (BYTES_PER_ENV * max(1, workers)))

"""Helpers of tests/test_faults.py: policies that misbehave on cue, and a ``toolreach`` that dies at a stage.

``python tests/fault_tools.py STAGE ARGS...`` runs ``toolreach ARGS...`` after arranging
for the process to kill itself with SIGKILL at ``STAGE``:

* ``first-batch``: as the first batch of trials starts (nothing written yet);
* ``mid-run``: as the third batch starts (two batches on disk);
* ``torn-append``: while appending the second batch (a third of its bytes written);
* ``config``: while writing config.json (half of the temporary file written);
* ``summary``: while writing summary.json (half of the temporary file written).
"""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np


class ZeroPolicy:
    """Holds still: actions 0 (deterministic, fast)."""

    obs_mode = "dict"

    def __init__(self, batch_size: int) -> None:
        self.batch_size = batch_size

    def reset(self, obs: Any) -> None:
        pass

    def act(self, obs: Any) -> np.ndarray:
        return np.zeros((self.batch_size, 4), dtype=np.float32)


class HeldPolicy(ZeroPolicy):
    """Blocks in its first ``act`` of a real batch (size > 1) while the file ``hold`` exists.

    It touches ``hold + ".started"`` first, so a test knows the run holds its directory.
    """

    def __init__(self, batch_size: int, hold: str) -> None:
        super().__init__(batch_size)
        self.hold = hold

    def act(self, obs: Any) -> np.ndarray:
        if self.batch_size > 1 and os.path.exists(self.hold):
            Path(self.hold + ".started").touch()
            while os.path.exists(self.hold):
                time.sleep(0.05)
        return super().act(obs)


def make_held_policy(batch_size: int, env_kwargs: Any, hold: str = "") -> HeldPolicy:
    """:class:`HeldPolicy` factory (option ``hold``: the path of the file that holds it)."""
    return HeldPolicy(batch_size, hold)


def make_slow_start_policy(batch_size: int, env_kwargs: Any, **options: Any) -> ZeroPolicy:
    """A policy whose batch-of-one instance (the runner's validation) takes 3 s to build."""
    if batch_size == 1:
        time.sleep(3.0)
    return ZeroPolicy(batch_size)


def _die() -> None:
    sys.stdout.flush()
    sys.stderr.flush()
    os.kill(os.getpid(), signal.SIGKILL)


def _arrange(stage: str) -> None:
    from toolreach_env.benchmark import files, rundir
    from toolreach_env.benchmark.episode import BatchRunner

    calls = {"batch": 0, "append": 0}
    run_batch, append, write_atomic = BatchRunner.run_batch, rundir.append_records, files.write_atomic

    def dying_batch(self: BatchRunner, specs: Any) -> Any:
        calls["batch"] += 1
        if (stage == "first-batch" and calls["batch"] == 1) or (stage == "mid-run" and calls["batch"] == 3):
            _die()
        return run_batch(self, specs)

    def torn_append(out: Any, records: list) -> None:
        calls["append"] += 1
        if calls["append"] == 2:
            import json

            data = b"".join(json.dumps(r).encode() + b"\n" for r in records)
            with (out / rundir.TRIALS_FILE).open("ab") as handle:
                handle.write(data[: len(data) // 3])  # inside the batch's first line
                handle.flush()
                os.fsync(handle.fileno())
            _die()
        append(out, records)

    def dying_write(path: Any, data: bytes | str) -> None:
        path = Path(path)
        if path.name == f"{stage}.json":
            raw = data.encode() if isinstance(data, str) else data
            tmp = path.with_name(f".{path.stem}{files.TMP_MARK}{os.getpid()}{path.suffix}")
            tmp.write_bytes(raw[: len(raw) // 2])
            _die()
        write_atomic(path, data)

    if stage in ("first-batch", "mid-run"):
        BatchRunner.run_batch = dying_batch
    elif stage == "torn-append":
        rundir.append_records = torn_append
    elif stage in ("config", "summary"):
        files.write_atomic = dying_write  # what files.write_json, and so every JSON file of a run, calls
    else:
        raise SystemExit(f"unknown stage {stage!r}")


if __name__ == "__main__":
    _arrange(sys.argv[1])
    from toolreach_env.benchmark.cli import main

    sys.exit(main(sys.argv[2:]))

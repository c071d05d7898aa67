"""Evaluate your own policy on the ToolReach benchmark through the Python API.

A policy is any object with ``reset(obs)`` and ``act(obs) -> (B, 4)`` acting for a batch of
envs at once (and optionally ``obs_mode``, ``"dict"`` when absent), made by a factory
``make_policy(batch_size, env_kwargs, **options)``. The runner takes the factory itself or
its ``"module:function"`` name; by name, the same policy also runs from the command line::

    cd scripts && toolreach evaluate --agent evaluate_own_policy:make_policy --trials 18

Run this file to evaluate it in-process on a small protocol, then through the full runner
(run directory, worker processes, resumable JSONL, summary table and plot)::

    .venv/bin/python scripts/evaluate_own_policy.py
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import numpy as np

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from toolreach_env.benchmark.protocol import ProtocolConfig, make_trials  # noqa: E402
from toolreach_env.benchmark.report import summary_markdown  # noqa: E402
from toolreach_env.benchmark.runner import RunConfig, run, run_trials  # noqa: E402
from toolreach_env.benchmark.stats import summarize  # noqa: E402


class JacobianTransposePolicy:
    """A simple controller: Jacobian-transpose steps of the hand to the tool, then tip to ball.

    Uses the dict observation (batched: every array has a leading axis ``B``).
    """

    obs_mode = "dict"

    def __init__(self, gain: float = 2e-4) -> None:
        self.gain = gain

    def reset(self, obs: Mapping[str, np.ndarray]) -> None:
        """No memory between steps."""

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """``(B, 4)`` actions in [-1, 1]."""
        links = obs["link_positions"]  # (B, 4, 2), link ends, last = hand
        joints = np.concatenate([np.zeros_like(links[:, :1]), links[:, :-1]], axis=1)
        held = obs["touch"][:, 0] > 0.5
        effector = np.where(held[:, None], obs["tool"][:, 1], links[:, -1])  # tip or hand
        target = np.where(held[:, None], obs["ball"], obs["tool"][:, 0])  # ball or tool origin
        offset = effector[:, None, :] - joints  # (B, 4, 2)
        columns = np.stack([-offset[..., 1], offset[..., 0]], axis=-1)  # d effector / d angle_i
        step = np.einsum("bij,bj->bi", columns, target - effector)
        return np.clip(self.gain * step, -1.0, 1.0).astype(np.float32)


def make_policy(batch_size: int, env_kwargs: Mapping[str, Any], **options: Any) -> JacobianTransposePolicy:
    """The factory the runner calls (once per batch size and condition, in each worker)."""
    return JacobianTransposePolicy(**options)


def main() -> None:
    """Evaluate in-process, then through the runner into runs/own-policy."""
    protocol = ProtocolConfig(conditions=("static", "moving_ball"), n_trials=9, n_steps=1000)

    # 1. In-process, no files: a list of per-trial records; the factory itself is the agent.
    records = run_trials(RunConfig(protocol=protocol, agent=make_policy), make_trials(protocol))
    print(summary_markdown(summarize(records), by_speed=False))

    # 2. The full runner: resumable run directory with summary.json, summary.md, scores.png.
    # By name, the run directory records an agent any process can import (and resume).
    config = RunConfig(protocol=protocol, agent="evaluate_own_policy:make_policy", workers=1)
    result = run(config, "runs/own-policy", resume=True)
    print(f"{len(result.records)} trials in {result.out}/ ({result.new_trials} new)")


if __name__ == "__main__":
    main()

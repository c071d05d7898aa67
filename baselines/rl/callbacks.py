"""What training logs at rollout ends: the learning curve, protocol evaluations, checkpoints.

In stable-baselines3's callback style: :class:`LearningCurve` appends a line to
``curve.jsonl`` after every rollout; :class:`AtRolloutEnd` triggers its child callback at
the first rollout end at or past each multiple of ``every`` env steps (so a resumed run
keeps the same cadence), with :class:`ProtocolEvaluation` (``eval.jsonl`` and TensorBoard)
or :class:`RotatingCheckpoints` (SB3's ``CheckpointCallback`` keeping the newest few) as
the child.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EventCallback

from baselines.rl.policy import ObsNormalizer, stats_path
from toolreach_env.conditions import CONDITIONS

__all__ = [
    "CHECKPOINT_PREFIX",
    "AtRolloutEnd",
    "LearningCurve",
    "ProtocolEvaluation",
    "RotatingCheckpoints",
    "append_jsonl",
    "checkpoints",
    "evaluate_on_trials",
]

CHECKPOINT_PREFIX = "model"
"""Checkpoints are ``<dir>/model_<N>_steps.zip`` with ``model_vecnormalize_<N>_steps.pkl``."""


def append_jsonl(path: Path, record: Mapping[str, Any]) -> None:
    """Append ``record`` as one JSON line."""
    with path.open("a") as handle:
        handle.write(json.dumps(record) + "\n")


class LearningCurve(BaseCallback):
    """After every rollout, one line ``{steps, ep_return_mean, episodes, time}`` in ``path``.

    ``ep_return_mean`` is the mean return of the episodes in the model's episode-info buffer
    (None before the first episode ends).
    """

    def __init__(self, path: Path) -> None:
        super().__init__()
        self.path = path

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        returns = [float(info["r"]) for info in self.model.ep_info_buffer]
        row = {
            "steps": int(self.model.num_timesteps),
            "ep_return_mean": float(np.mean(returns)) if returns else None,
            "episodes": len(returns),
            "time": time.time(),
        }
        append_jsonl(self.path, row)


class AtRolloutEnd(EventCallback):
    """Trigger ``callback`` at the first rollout end at or past each multiple of ``every`` env steps."""

    def __init__(self, every: int, callback: BaseCallback) -> None:
        super().__init__(callback)
        self.every = every
        self._next = every

    def _init_callback(self) -> None:
        self._next = (self.model.num_timesteps // self.every + 1) * self.every

    def _on_rollout_end(self) -> None:
        steps = int(self.model.num_timesteps)
        if steps >= self._next:
            self._next = (steps // self.every + 1) * self.every
            self._on_event()


class RotatingCheckpoints(CheckpointCallback):
    """SB3's ``CheckpointCallback`` (model and VecNormalize statistics) keeping the newest ``keep``.

    Saves at each call (``save_freq=1``): meant as the child of :class:`AtRolloutEnd`.
    """

    def __init__(self, save_path: Path, keep: int) -> None:
        super().__init__(
            save_freq=1, save_path=str(save_path), name_prefix=CHECKPOINT_PREFIX, save_vecnormalize=True
        )
        self.keep = keep

    def _on_step(self) -> bool:
        super()._on_step()
        for _, old in checkpoints(Path(self.save_path))[: -self.keep]:
            old.unlink(missing_ok=True)
            stats_path(old).unlink(missing_ok=True)
        return True


def checkpoints(folder: Path) -> list[tuple[int, Path]]:
    """``(env steps, path)`` of the checkpoints in ``folder`` that have their statistics, oldest first."""
    found = []
    for path in folder.glob(f"{CHECKPOINT_PREFIX}_*_steps.zip"):
        try:
            steps = int(path.name.removeprefix(f"{CHECKPOINT_PREFIX}_").removesuffix("_steps.zip"))
        except ValueError:
            continue
        if stats_path(path).is_file():
            found.append((steps, path))
    return sorted(found)


def evaluate_on_trials(
    model: Any,
    normalizer: ObsNormalizer | None,
    conditions: Sequence[str],
    env_kwargs: Mapping[str, Any],
    n_trials: int,
    n_steps: int,
    seed: int,
) -> dict[str, Any]:
    """Success, pick rate and final error of ``model`` on a fixed set of protocol trials, overall and per condition."""
    from toolreach_env.benchmark.protocol import ProtocolConfig, make_trials
    from toolreach_env.benchmark.runner import RunConfig, run_trials
    from toolreach_env.benchmark.stats import summarize

    protocol = ProtocolConfig.create(
        env_kwargs=dict(env_kwargs),
        conditions=tuple(c for c in CONDITIONS if c in conditions),
        n_trials=n_trials,
        n_steps=n_steps,
        seed=seed,
    )
    run_config = RunConfig(
        protocol=protocol,
        agent="baselines.rl.policy:make_policy",
        agent_options=(("model", (model, normalizer)),),
        batch_size=n_trials,
        workers=1,
        progress=False,
    )
    records = run_trials(run_config, make_trials(protocol))
    result: dict[str, Any] = {
        "success": float(np.mean([r["success"] for r in records])),
        "picked": float(np.mean([r["picked"] for r in records])),
        "error": float(np.mean([r["error"] for r in records])),
    }
    for condition, block in summarize(records).items():
        result[f"success_{condition}"] = block["overall"]["accuracy"]
        result[f"picked_{condition}"] = block["overall"]["pick_rate"]
    return result


class ProtocolEvaluation(BaseCallback):
    """At each call, :func:`evaluate_on_trials` with the live model: one line in ``path``, ``eval/*`` in TensorBoard.

    Meant as the child of :class:`AtRolloutEnd`. The observations are normalised with the
    training env's current statistics.
    """

    def __init__(
        self,
        path: Path,
        conditions: Sequence[str],
        env_kwargs: Mapping[str, Any],
        n_trials: int,
        n_steps: int,
        seed: int,
    ) -> None:
        super().__init__()
        self.path = path
        self.trials = {
            "conditions": tuple(conditions),
            "env_kwargs": dict(env_kwargs),
            "n_trials": n_trials,
            "n_steps": n_steps,
            "seed": seed,
        }

    def _on_step(self) -> bool:
        normalizer = ObsNormalizer.from_vec_normalize(self.model.get_env())
        result = evaluate_on_trials(self.model, normalizer, **self.trials)
        for key, value in result.items():
            if value is not None:
                self.logger.record(f"eval/{key}", value)
        append_jsonl(self.path, {"steps": int(self.model.num_timesteps), **result})
        return True

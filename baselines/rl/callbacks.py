"""What training logs at rollout ends: the learning curve, protocol evaluations, checkpoints, progress.

In stable-baselines3's callback style: :class:`AtRolloutEnd` triggers its child callback at
the first rollout end at or past each multiple of ``every`` env steps (so a resumed run
keeps the same cadence), with :class:`LearningCurve` (``curve.jsonl``) or
:class:`ProtocolEvaluation` (``eval.jsonl`` and TensorBoard) as the child;
:class:`AtRolloutStart` does the same at the next rollout start (after the update), for
:class:`RotatingCheckpoints` (atomic checkpoints, the newest few kept);
:class:`StopWhenAsked` ends training at a rollout start once a signal was caught;
:class:`ProgressReport` shows a bar on a TTY and plain periodic lines otherwise.
"""

from __future__ import annotations

import functools
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EventCallback

from baselines.rl.policy import ObsNormalizer, policy_from_model
from baselines.rl.saving import CHECKPOINT_PREFIX, checkpoints, save_checkpoint
from toolreach_env.benchmark import files
from toolreach_env.conditions import CONDITIONS

__all__ = [
    "CHECKPOINT_PREFIX",
    "AtRolloutEnd",
    "AtRolloutStart",
    "LearningCurve",
    "ProgressReport",
    "ProtocolEvaluation",
    "RotatingCheckpoints",
    "StopRequested",
    "StopWhenAsked",
    "checkpoints",
    "evaluate_on_trials",
]


class LearningCurve(BaseCallback):
    """At each call, one line ``{steps, ep_return_mean, episodes, time}`` in ``path``.

    Meant as the child of :class:`AtRolloutEnd`. ``ep_return_mean`` is the mean return of the
    episodes in the model's episode-info buffer (None before the first episode ends).
    """

    def __init__(self, path: Path) -> None:
        super().__init__()
        self.path = path

    def _on_step(self) -> bool:
        returns = [float(info["r"]) for info in self.model.ep_info_buffer or ()]
        row = {
            "steps": int(self.model.num_timesteps),
            "ep_return_mean": float(np.mean(returns)) if returns else None,
            "episodes": len(returns),
            "time": time.time(),
        }
        files.append_jsonl(self.path, [row])
        return True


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


class AtRolloutStart(AtRolloutEnd):
    """Trigger ``callback`` at the first rollout start at or past each multiple of ``every`` env steps.

    The same steps as :class:`AtRolloutEnd`, but after the update that follows the rollout:
    the state the next rollout starts from, which a resumed run continues exactly (a state
    saved at a rollout end would skip that update on resuming).
    """

    def _on_rollout_end(self) -> None:
        pass

    def _on_rollout_start(self) -> None:
        super()._on_rollout_end()


class StopRequested(Exception):
    """Raised by :class:`StopWhenAsked` to end ``model.learn`` at a rollout start."""


class StopWhenAsked(BaseCallback):
    """End training at the first rollout start after ``requests`` became non-empty (the signals caught).

    A rollout start is the one point where the algorithm's state is whole: the last update
    done, its transitions stored, the step count theirs. Stopping there, the saved state
    is the one an uninterrupted run continues from.
    """

    def __init__(self, requests: Sequence[int]) -> None:
        super().__init__()
        self.requests = requests

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        if self.requests:
            raise StopRequested(f"signal {self.requests[0]}")


class RotatingCheckpoints(BaseCallback):
    """At each call, a checkpoint (:func:`~baselines.rl.saving.save_model`: atomic, model before statistics); keep the newest ``keep``.

    Files: ``<dir>/model_<N>_steps.zip``, ``model_vecnormalize_<N>_steps.pkl`` and, with
    ``replay_buffer``, ``model_replay_buffer_<N>_steps.pkl`` (only the newest checkpoint
    keeps its buffer: it is large). ``on_saved(N)`` runs after each. Meant as the child of
    :class:`AtRolloutStart`.
    """

    def __init__(
        self,
        save_path: Path,
        keep: int,
        replay_buffer: bool = False,
        on_saved: Callable[[int], None] | None = None,
    ) -> None:
        super().__init__()
        self.save_path = Path(save_path)
        self.keep = keep
        self.replay_buffer = replay_buffer
        self.on_saved = on_saved

    def _on_step(self) -> bool:
        steps = int(self.model.num_timesteps)
        save_checkpoint(self.model, self.save_path, self.keep, self.replay_buffer)
        if self.on_saved is not None:
            self.on_saved(steps)
        return True


def evaluate_on_trials(
    model: Any,
    normalizer: ObsNormalizer | None,
    conditions: Sequence[str],
    env_kwargs: Mapping[str, Any],
    n_trials: int,
    n_steps: int,
    seed: int,
) -> dict[str, Any]:
    """Success, pick rate and final error of ``model`` on a fixed set of protocol trials, overall and per condition.

    The in-memory model runs as the agent itself (a partial of
    :func:`~baselines.rl.policy.policy_from_model`), in this process.
    """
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
        agent=functools.partial(policy_from_model, network=model, normalizer=normalizer),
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
    training env's current statistics. A signal during the evaluation (the runner's own
    handler turns it into ``RunInterrupted``) abandons it, no line written, and is appended
    to ``stop_requests`` (the list :class:`StopWhenAsked` watches): training stops at the
    next rollout start.
    """

    def __init__(
        self,
        path: Path,
        conditions: Sequence[str],
        env_kwargs: Mapping[str, Any],
        n_trials: int,
        n_steps: int,
        seed: int,
        stop_requests: list[int] | None = None,
    ) -> None:
        super().__init__()
        self.path = path
        self.stop_requests = stop_requests
        self.trials: dict[str, Any] = {
            "conditions": tuple(conditions),
            "env_kwargs": dict(env_kwargs),
            "n_trials": n_trials,
            "n_steps": n_steps,
            "seed": seed,
        }

    def _on_step(self) -> bool:
        from toolreach_env.benchmark.errors import RunInterrupted

        normalizer = ObsNormalizer.from_vec_normalize(self.model.get_env())
        try:
            result = evaluate_on_trials(self.model, normalizer, **self.trials)
        except RunInterrupted:
            if self.stop_requests is None:
                raise
            self.stop_requests.append(0)  # the signal's number is the runner's to report
            return True
        for key, value in result.items():
            if value is not None:
                self.logger.record(f"eval/{key}", value)
        files.append_jsonl(self.path, [{"steps": int(self.model.num_timesteps), **result}])
        return True


class ProgressReport(BaseCallback):
    """With ``progress``: a bar on a TTY, else one plain line every ``every`` seconds through ``log``; else silent."""

    def __init__(
        self, total: int, progress: bool, log: Callable[[str], None] | None = None, every: float = 60.0
    ) -> None:
        super().__init__()
        self.total = total
        self.enabled = progress
        self.bar = progress and sys.stderr.isatty()
        self.log = log or (lambda line: print(line, file=sys.stderr, flush=True))
        self.every = every
        self._pbar: Any = None

    def _on_training_start(self) -> None:
        self._start_steps = int(self.model.num_timesteps)
        self._start = self._last = time.perf_counter()
        if self.bar:
            from tqdm import tqdm

            self._pbar = tqdm(
                total=self.total, initial=self._start_steps, unit="step", unit_scale=True, dynamic_ncols=True
            )
        elif self.enabled:
            self.log(f"training: {self._start_steps}/{self.total} env steps")

    def _on_step(self) -> bool:
        steps = int(self.model.num_timesteps)
        if self._pbar is not None:
            self._pbar.update(steps - self._pbar.n)
            return True
        now = time.perf_counter()
        if self.enabled and now - self._last >= self.every:
            self._last = now
            rate = (steps - self._start_steps) / max(now - self._start, 1e-9)
            left = (self.total - steps) / rate if rate > 0 else float("inf")
            self.log(
                f"training: {steps}/{self.total} env steps ({100 * steps / self.total:.1f} %),"
                f" {rate:.0f} steps/s, ~{left / 60:.0f} min left"
            )
        return True

    def _on_training_end(self) -> None:
        if self._pbar is not None:
            self._pbar.close()

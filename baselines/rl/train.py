"""Training an RL baseline into a run directory, and resuming it.

:func:`train` builds the algorithm on ``VecNormalize(VecMonitor(...))`` of the
mixed-condition training env (:mod:`baselines.rl.envs`: batched in one process by default,
or subprocess workers) from a hyperparameter section (:mod:`baselines.rl.hyperparams`) and
learns for the step budget, with the callbacks of :mod:`baselines.rl.callbacks`. A run
directory holds::

    train.lock                           held (flock) by the one process training here
    config.yaml                          algorithm, seed, hyperparameters, system info
    model.zip                            the final model
    model.vecnormalize.pkl               its VecNormalize statistics
    checkpoints/model_<N>_steps.zip      checkpoints, each with model_vecnormalize_<N>_steps.pkl
                                         (and, for SAC, model_replay_buffer_<N>_steps.pkl);
                                         the newest few are kept
    curve.jsonl                          training episodes: env steps, mean return
    eval.jsonl                           one line per evaluation: env steps, success per condition
    tb/session_<k>/                      TensorBoard event files (SB3's logger, one per session)
    train_state.json                     num_timesteps, the sha256 of the saved model and
                                         statistics, wall time and throughput of each session

Safety. The lock is taken before anything in the directory is read, so two trainings never
share one. Every file is written atomically (a temporary file, fsync, rename), a model
before its statistics, and ``train_state.json`` last, naming the sha256 of the model and
statistics it describes: a final model counts only if its files have those digests, a
checkpoint only if its statistics (written after it) exist. ``resume=True`` continues from
the newest complete state (the final model or a checkpoint), or starts over when a run was
stopped before its first checkpoint; model, optimiser, step count and normalisation
statistics (and SAC's replay buffer, when saved) are restored, the envs start fresh
episodes. An interruption (Ctrl-C, SIGTERM) saves a checkpoint of the current state first.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from baselines.rl.algos import algo_class
from baselines.rl.envs import ENV_ID, make_training_vec_env
from baselines.rl.hyperparams import (
    HyperparameterError,
    algo_kwargs,
    check_non_negative_int,
    check_positive_int,
    normalize_kwargs,
)
from baselines.rl.policy import replay_buffer_path, stats_path
from baselines.rl.saving import (
    CHECKPOINT_DIR,
    MODEL_FILE,
    STATE_FILE,
    latest_checkpoint,
    publish_final,
    read_state,
    save_model,
    write_state,
)
from toolreach_env.benchmark.errors import RunError
from toolreach_env.benchmark.files import (
    DirectoryLocked,
    directory_lock,
    raise_on_signals,
    shield_signals,
    write_atomic,
)

__all__ = [
    "CHECKPOINT_DIR",
    "CONFIG_FILE",
    "CURVE_FILE",
    "EVAL_FILE",
    "LOCK_FILE",
    "MODEL_FILE",
    "STATE_FILE",
    "TrainResult",
    "TrainingInterrupted",
    "build_model",
    "latest_checkpoint",
    "save_model",
    "train",
]

CONFIG_FILE = "config.yaml"
CURVE_FILE = "curve.jsonl"
EVAL_FILE = "eval.jsonl"
LOCK_FILE = "train.lock"
TB_DIR = "tb"
TB_LOG_NAME = "session"
_RESUME_KEYS = ("algo", "env", "seed", "hyperparams")
_FREE_ON_RESUME = ("n_timesteps", "vec_env")  # may change between sessions


class TrainingInterrupted(RuntimeError):
    """Training stopped by Ctrl-C or SIGTERM; its state was saved first (the message says where)."""


@dataclass(frozen=True)
class TrainResult:
    """What :func:`train` leaves.

    Attributes:
        out_dir: the run directory.
        model_path: the final model (statistics at :func:`~baselines.rl.policy.stats_path`).
        num_timesteps: env steps trained in total (whole rollouts, so >= the budget).
        session_steps: env steps trained in this call.
        wall_time: seconds spent in this call.
        steps_per_second: ``session_steps / wall_time`` (including evaluations).
    """

    out_dir: Path
    model_path: Path
    num_timesteps: int
    session_steps: int
    wall_time: float
    steps_per_second: float


@contextlib.contextmanager
def training_lock(out: Path) -> Iterator[None]:
    """Hold the lock of run directory ``out`` for the block; another holder is a clear error.

    The lock is the directory's own (:func:`~toolreach_env.benchmark.files.directory_lock`);
    ``train.lock`` only names its holder (``pid N``) for the message the next one gets.
    """
    with contextlib.ExitStack() as held:
        try:
            held.enter_context(directory_lock(out))
        except DirectoryLocked:
            raise RunError(
                f"out_dir={str(out)!r} is being trained by {_lock_holder(out)}; wait for it to finish"
                " or choose another out_dir"
            ) from None
        write_atomic(out / LOCK_FILE, f"pid {os.getpid()}")
        yield


def _lock_holder(out: Path) -> str:
    try:
        return (out / LOCK_FILE).read_text().strip() or "another process"
    except OSError:
        return "another process"


def _vec_env(hyperparams: Mapping[str, Any]) -> Any:
    return make_training_vec_env(
        hyperparams["n_envs"],
        hyperparams["conditions"],
        hyperparams["env_kwargs"],
        hyperparams["max_episode_steps"],
        hyperparams["speed_levels"],
        hyperparams["vec_env"],
    )


def build_model(
    algo: str,
    hyperparams: Mapping[str, Any],
    seed: int = 0,
    *,
    verbose: int = 0,
    tensorboard_log: str | None = None,
) -> Any:
    """A fresh model of ``algo`` on a new ``VecNormalize(VecMonitor(...))`` of the training env.

    The caller owns the env (``model.get_env().close()``); :func:`train` uses this.

    Raises:
        HyperparameterError: SB3 rejected a value (the env is closed then).
    """
    from stable_baselines3.common.vec_env import VecNormalize

    kwargs = algo_kwargs(hyperparams)
    venv = VecNormalize(_vec_env(hyperparams), **normalize_kwargs(hyperparams))
    cls = algo_class(algo)
    try:
        return cls(
            env=venv, seed=seed, device="cpu", verbose=verbose, tensorboard_log=tensorboard_log, **kwargs
        )
    except (AssertionError, TypeError, ValueError) as exc:
        venv.close()
        raise HyperparameterError(
            f"stable_baselines3 {cls.__name__} rejected the hyperparameters: {exc}"
        ) from exc


def _load_checkpoint(
    algo: str,
    hyperparams: Mapping[str, Any],
    path: Path,
    seed: int,
    steps_done: int,
    *,
    verbose: int,
    tensorboard_log: str,
) -> Any:
    from stable_baselines3.common.vec_env import VecNormalize

    venv = VecNormalize.load(str(stats_path(path)), _vec_env(hyperparams))
    venv.training = True
    venv.norm_reward = normalize_kwargs(hyperparams).get("norm_reward", True)
    try:
        model = algo_class(algo).load(
            path, env=venv, device="cpu", verbose=verbose, tensorboard_log=tensorboard_log
        )
    except Exception:
        venv.close()
        raise
    buffer = replay_buffer_path(path)
    if hasattr(model, "load_replay_buffer"):
        if buffer.is_file():
            model.load_replay_buffer(buffer)
        else:
            # no saved buffer: refill it for learning_starts steps before updates resume
            model.learning_starts = int(model.num_timesteps) + int(model.learning_starts)
    model.set_random_seed(seed + 7919 * (steps_done // 1000 + 1))  # fresh episodes
    return model


def _system_info() -> dict[str, str]:
    import pymunk
    from stable_baselines3.common.utils import get_system_info

    info = {**get_system_info(print_info=False)[0], "pymunk": pymunk.version}
    return {key: str(value) for key, value in info.items()}


def _read_yaml(path: Path) -> dict[str, Any]:
    import yaml

    return yaml.safe_load(path.read_text()) or {}


def _write_yaml(path: Path, data: Mapping[str, Any]) -> None:
    import yaml

    write_atomic(path, yaml.safe_dump(dict(data), sort_keys=False))


def _truncate_jsonl(path: Path, max_steps: int) -> None:
    """Drop lines logged after ``max_steps`` (a resumed run redoes them)."""
    if not path.exists():
        return
    kept = []
    for line in path.read_text().splitlines():
        try:
            if json.loads(line)["steps"] <= max_steps:
                kept.append(line)
        except (json.JSONDecodeError, KeyError, TypeError):
            continue
    write_atomic(path, "".join(line + "\n" for line in kept))


def _callbacks(hyperparams: Mapping[str, Any], out: Path, on_checkpoint: Callable[[int], None]) -> Any:
    from stable_baselines3.common.callbacks import CallbackList

    from baselines.rl.callbacks import AtRolloutEnd, LearningCurve, ProtocolEvaluation, RotatingCheckpoints

    callbacks = [AtRolloutEnd(hyperparams.get("curve_freq", 10_000), LearningCurve(out / CURVE_FILE))]
    if hyperparams["eval_freq"]:
        evaluation = ProtocolEvaluation(
            out / EVAL_FILE,
            hyperparams["conditions"],
            hyperparams["env_kwargs"],
            hyperparams["eval_trials"],
            hyperparams["eval_steps"],
            hyperparams["eval_seed"],
        )
        callbacks.append(AtRolloutEnd(hyperparams["eval_freq"], evaluation))
    saving = RotatingCheckpoints(
        out / CHECKPOINT_DIR,
        hyperparams["keep_checkpoints"],
        hyperparams["save_replay_buffer"],
        on_checkpoint,
    )
    callbacks.append(AtRolloutEnd(hyperparams["checkpoint_freq"], saving))
    return CallbackList(callbacks)


def _check_resumable(out: Path, record: Mapping[str, Any]) -> None:
    config_path = out / CONFIG_FILE
    if not config_path.is_file():
        raise HyperparameterError(f"resume: out_dir={str(out)!r} holds no training run (no {CONFIG_FILE})")
    try:
        stored = _read_yaml(config_path)
    except Exception as exc:  # noqa: BLE001 - a damaged file of any kind
        raise HyperparameterError(
            f"resume: {config_path} is damaged ({type(exc).__name__}); restore it from the run's"
            " command line or train into another out_dir"
        ) from None
    if not isinstance(stored, Mapping):
        raise HyperparameterError(f"resume: {config_path} is damaged (not a mapping)")
    if "hyperparams" not in stored:
        raise HyperparameterError(
            f"resume: out_dir={str(out)!r} was written by an older version of the RL baselines (its"
            f" {CONFIG_FILE} has 'train' and 'ppo' sections) and cannot be resumed; its model still"
            " evaluates, or train a new run"
        )

    def comparable(data: Mapping[str, Any]) -> Any:
        subset = {k: data.get(k) for k in _RESUME_KEYS}
        subset["hyperparams"] = {
            k: v for k, v in dict(subset["hyperparams"] or {}).items() if k not in _FREE_ON_RESUME
        }
        return json.loads(json.dumps(subset))

    if comparable(stored) != comparable(record):
        raise HyperparameterError(
            f"resume: out_dir={str(out)!r} was trained with another config or seed; resume with"
            " the same ones or choose another out_dir"
        )


def train(
    algo: str,
    hyperparams: Mapping[str, Any],
    out_dir: str | os.PathLike[str],
    timesteps: int | None = None,
    seed: int = 0,
    *,
    resume: bool = False,
    progress: bool = False,
    verbose: int = 0,
    log: Callable[[str], None] | None = None,
) -> TrainResult:
    """Train ``algo`` into ``out_dir`` up to ``timesteps`` env steps in total.

    Args:
        algo: a key of :data:`~baselines.rl.algos.ALGOS`.
        hyperparams: a section from :func:`~baselines.rl.hyperparams.read_hyperparameters`.
        out_dir: run directory (created). Without ``resume`` it must not hold a run.
        timesteps: total env-step budget (> 0; default ``hyperparams["n_timesteps"]``);
            training stops at the first whole rollout at or past it.
        seed: seed of the algorithm and of the training envs.
        resume: continue from the newest complete state in ``out_dir`` (same algorithm,
            hyperparameters and seed required; the budget and ``vec_env`` may change); a
            run stopped before its first checkpoint starts over.
        progress: a progress bar on a TTY, else plain periodic lines (through ``log``).
        verbose: SB3 verbosity (0 silent, 1 rollout tables).
        log: where progress lines go (default stderr).

    Raises:
        HyperparameterError: non-positive ``timesteps``, a bad seed or value, a run
            directory that holds another run (without ``resume``) or a different
            configuration; nothing is written then.
        RunError: another process trains in ``out_dir``.
        TrainingInterrupted: Ctrl-C or SIGTERM; a checkpoint of the current state was saved.
    """
    timesteps = hyperparams["n_timesteps"] if timesteps is None else timesteps
    check_positive_int("timesteps", timesteps)
    check_non_negative_int("seed", seed)
    out = Path(out_dir)
    record = {
        "algo": algo,
        "env": ENV_ID,
        "seed": seed,
        "hyperparams": {**hyperparams, "n_timesteps": timesteps},
    }
    if out.exists() and not out.is_dir():
        raise HyperparameterError(f"out_dir={str(out)!r} exists and is not a directory")
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        with training_lock(out):
            return _train_locked(
                algo, hyperparams, out, timesteps, seed, record, resume, progress, verbose, log
            )
    finally:
        if created and {p.name for p in out.iterdir()} <= {LOCK_FILE}:
            shutil.rmtree(out, ignore_errors=True)  # refused before writing: leave nothing behind


def _train_locked(
    algo: str,
    hyperparams: Mapping[str, Any],
    out: Path,
    timesteps: int,
    seed: int,
    record: Mapping[str, Any],
    resume: bool,
    progress: bool,
    verbose: int,
    log: Callable[[str], None] | None,
) -> TrainResult:
    import torch

    if not resume and any(p.name != LOCK_FILE for p in out.iterdir()):
        raise HyperparameterError(
            f"out_dir={str(out)!r} already holds files (a training run?); pass resume=True"
            " (--resume) to continue it, or choose another out_dir"
        )
    checkpoint = latest_checkpoint(out) if resume else None
    if resume and (checkpoint is not None or (out / CONFIG_FILE).is_file()):
        # (a run stopped before writing its config has nothing to check against: it starts over)
        _check_resumable(out, record)
        if checkpoint is not None and checkpoint[0] >= timesteps:
            steps, path = checkpoint
            if path != out / MODEL_FILE:  # the final model is missing or damaged: publish the checkpoint
                publish_final(out, path, None, {"num_timesteps": steps, "budget": timesteps})
            return TrainResult(out, out / MODEL_FILE, steps, 0, 0.0, float("nan"))
    torch.set_num_threads(1)
    tensorboard_log = str(out / TB_DIR)
    if checkpoint is not None:
        steps_done, path = checkpoint
        model = _load_checkpoint(
            algo, hyperparams, path, seed, steps_done, verbose=verbose, tensorboard_log=tensorboard_log
        )
    else:
        model = build_model(algo, hyperparams, seed, verbose=verbose, tensorboard_log=tensorboard_log)
    venv = model.get_env()
    from baselines.rl.callbacks import ProgressReport

    try:
        _write_yaml(
            out / CONFIG_FILE, {**record, "system_info": _system_info(), "command": " ".join(sys.argv)}
        )
        done_before = checkpoint[0] if checkpoint is not None else 0
        for name in (CURVE_FILE, EVAL_FILE):
            _truncate_jsonl(out / name, done_before)
        before = int(model.num_timesteps)
        began = time.perf_counter()

        def on_checkpoint(steps: int) -> None:
            write_state(out, {"checkpoint_timesteps": steps, "budget": timesteps})

        callback = _callbacks(hyperparams, out, on_checkpoint)
        callback.callbacks.append(ProgressReport(timesteps, progress, log))
        interrupted = None
        with raise_on_signals(lambda signum: KeyboardInterrupt()):
            try:
                if timesteps > before:
                    model.learn(
                        total_timesteps=timesteps - before,
                        callback=callback,
                        tb_log_name=TB_LOG_NAME,
                        reset_num_timesteps=False,
                        progress_bar=False,
                    )
            except KeyboardInterrupt:
                interrupted = int(model.num_timesteps)
        wall = time.perf_counter() - began
        done = int(model.num_timesteps) - before
        session = {
            "num_timesteps": int(model.num_timesteps),
            "budget": timesteps,
            "session_steps": done,
            "session_wall_time_s": round(wall, 2),
            "session_steps_per_s": round(done / wall, 1) if wall > 0 else None,
            "finished": time.strftime("%Y-%m-%dT%H:%M:%S"),
        }
        sessions = [*read_state(out).get("sessions", []), session]
        if interrupted is not None:
            with shield_signals():
                path = out / CHECKPOINT_DIR / f"model_{interrupted}_steps.zip"
                path.parent.mkdir(exist_ok=True)
                save_model(model, path, replay_buffer=bool(hyperparams["save_replay_buffer"]))
                # model.zip is always the newest state: it evaluates, and resumes on its own
                publish_final(
                    out, path, None, {**session, "checkpoint_timesteps": interrupted, "sessions": sessions}
                )
            raise TrainingInterrupted(
                f"training interrupted at {interrupted} of {timesteps} env steps; the state is saved"
                f" ({out / MODEL_FILE} and {path.parent}), continue with --resume (same --out {str(out)!r})"
            )
        with shield_signals():
            publish_final(out, None, model, {**session, "sessions": sessions})
    finally:
        venv.close()
    return TrainResult(
        out, out / MODEL_FILE, int(model.num_timesteps), done, wall, done / wall if wall > 0 else float("nan")
    )


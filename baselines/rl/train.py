"""Training an RL baseline into a run directory, and resuming it.

:func:`train` builds the algorithm on ``VecNormalize(VecMonitor(SubprocVecEnv))`` of the
mixed-condition env (:mod:`baselines.rl.envs`) from a hyperparameter section
(:mod:`baselines.rl.hyperparams`) and learns for the step budget, with the callbacks of
:mod:`baselines.rl.callbacks`. A run directory holds::

    config.yaml                          algorithm, seed, hyperparameters, system info (written first)
    model.zip                            the final model
    model.vecnormalize.pkl               its VecNormalize statistics
    checkpoints/model_<N>_steps.zip      SB3 CheckpointCallback files, each with
                                         model_vecnormalize_<N>_steps.pkl (the newest few kept)
    curve.jsonl                          one line per rollout: env steps, mean episode return
    eval.jsonl                           one line per evaluation: env steps, success per condition
    tb/session_0/                        TensorBoard event files (SB3's logger, one file per session)
    train_state.json                     num_timesteps, wall time and throughput of each session

``resume=True`` continues from the newest checkpoint, or from the final model if that is
newer: model, optimiser state, step count and normalisation statistics are restored; the
envs start fresh episodes.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Mapping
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
from baselines.rl.policy import stats_path

__all__ = [
    "CHECKPOINT_DIR",
    "CONFIG_FILE",
    "CURVE_FILE",
    "EVAL_FILE",
    "MODEL_FILE",
    "STATE_FILE",
    "TrainResult",
    "build_model",
    "latest_checkpoint",
    "save_model",
    "train",
]

MODEL_FILE = "model.zip"
CONFIG_FILE = "config.yaml"
CHECKPOINT_DIR = "checkpoints"
CURVE_FILE = "curve.jsonl"
EVAL_FILE = "eval.jsonl"
STATE_FILE = "train_state.json"
TB_DIR = "tb"
TB_LOG_NAME = "session"
_RESUME_KEYS = ("algo", "env", "seed", "hyperparams")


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


def latest_checkpoint(out_dir: str | os.PathLike[str]) -> tuple[int, Path] | None:
    """``(env steps, path)`` of the newest complete checkpoint in ``out_dir``, or None.

    The final ``model.zip`` counts as a checkpoint at the step count in ``train_state.json``
    (so a finished run, or a copy holding only the final model, can be trained further).
    """
    from baselines.rl.callbacks import checkpoints

    found = checkpoints(Path(out_dir) / CHECKPOINT_DIR)
    final, state = Path(out_dir) / MODEL_FILE, Path(out_dir) / STATE_FILE
    if final.is_file() and stats_path(final).is_file() and state.is_file():
        try:
            found.append((int(json.loads(state.read_text())["num_timesteps"]), final))
        except (json.JSONDecodeError, KeyError, TypeError, ValueError):
            pass
    return max(found) if found else None


def save_model(model: Any, path: str | os.PathLike[str]) -> Path:
    """Save ``model`` and its env's VecNormalize statistics beside it (:func:`~baselines.rl.policy.stats_path`).

    The statistics are written first and each file is replaced atomically, so a reader
    never sees a model without its statistics.
    """
    target = Path(path)
    tmp_stats = stats_path(target).with_suffix(".tmp")
    model.get_vec_normalize_env().save(str(tmp_stats))
    tmp_stats.replace(stats_path(target))
    tmp_model = target.with_name(target.name.removesuffix(".zip") + ".tmp.zip")
    model.save(str(tmp_model))
    tmp_model.replace(target)
    return target


def _vec_env(hyperparams: Mapping[str, Any]) -> Any:
    return make_training_vec_env(
        hyperparams["n_envs"],
        hyperparams["conditions"],
        hyperparams["env_kwargs"],
        hyperparams["max_episode_steps"],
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

    tmp = path.with_suffix(".tmp")
    tmp.write_text(yaml.safe_dump(dict(data), sort_keys=False))
    tmp.replace(path)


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
    path.write_text("".join(line + "\n" for line in kept))


def _callbacks(hyperparams: Mapping[str, Any], out: Path) -> Any:
    from stable_baselines3.common.callbacks import CallbackList

    from baselines.rl.callbacks import AtRolloutEnd, LearningCurve, ProtocolEvaluation, RotatingCheckpoints

    callbacks = [LearningCurve(out / CURVE_FILE)]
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
    saving = RotatingCheckpoints(out / CHECKPOINT_DIR, hyperparams["keep_checkpoints"])
    callbacks.append(AtRolloutEnd(hyperparams["checkpoint_freq"], saving))
    return CallbackList(callbacks)


def _check_resumable(out: Path, record: Mapping[str, Any], checkpoint: tuple[int, Path] | None) -> None:
    config_path = out / CONFIG_FILE
    if not config_path.is_file() or checkpoint is None:
        raise HyperparameterError(f"resume: out_dir={str(out)!r} holds no checkpoint to resume from")
    stored = _read_yaml(config_path)
    if "hyperparams" not in stored:
        raise HyperparameterError(
            f"resume: out_dir={str(out)!r} was written by an older version of the RL baselines (its"
            f" {CONFIG_FILE} has 'train' and 'ppo' sections) and cannot be resumed; its model still"
            " evaluates, or train a new run"
        )

    def comparable(data: Mapping[str, Any]) -> Any:
        subset = {k: data.get(k) for k in _RESUME_KEYS}
        subset["hyperparams"] = {
            k: v for k, v in dict(subset["hyperparams"] or {}).items() if k != "n_timesteps"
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
) -> TrainResult:
    """Train ``algo`` into ``out_dir`` up to ``timesteps`` env steps in total.

    Args:
        algo: a key of :data:`~baselines.rl.algos.ALGOS`.
        hyperparams: a section from :func:`~baselines.rl.hyperparams.read_hyperparameters`.
        out_dir: run directory (created). Without ``resume`` it must not hold a run.
        timesteps: total env-step budget (> 0; default ``hyperparams["n_timesteps"]``);
            training stops at the first whole rollout at or past it.
        seed: seed of the algorithm and of the worker envs (env ``i`` gets ``seed + i``).
        resume: continue from the newest checkpoint in ``out_dir`` (same algorithm,
            hyperparameters and seed required; the budget may grow).
        progress: show SB3's progress bar.
        verbose: SB3 verbosity (0 silent, 1 rollout tables).

    Raises:
        HyperparameterError: non-positive ``timesteps``, a bad seed or value, a run
            directory that holds another run (without ``resume``) or a different
            configuration; nothing is written then.
    """
    import torch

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
    if not resume and out.is_dir() and any(out.iterdir()):
        raise HyperparameterError(
            f"out_dir={str(out)!r} already holds files (a training run?); pass resume=True"
            " (--resume) to continue it, or choose another out_dir"
        )
    checkpoint = latest_checkpoint(out) if out.is_dir() else None
    if resume:
        _check_resumable(out, record, checkpoint)
        if checkpoint is not None and checkpoint[0] >= timesteps:
            # already trained that far: report it and touch nothing
            return TrainResult(out, out / MODEL_FILE, checkpoint[0], 0, 0.0, float("nan"))
    torch.set_num_threads(1)
    tensorboard_log = str(out / TB_DIR)
    if resume and checkpoint is not None:
        steps_done, path = checkpoint
        model = _load_checkpoint(
            algo, hyperparams, path, seed, steps_done, verbose=verbose, tensorboard_log=tensorboard_log
        )
    else:
        model = build_model(algo, hyperparams, seed, verbose=verbose, tensorboard_log=tensorboard_log)
    venv = model.get_env()
    try:
        out.mkdir(parents=True, exist_ok=True)
        _write_yaml(
            out / CONFIG_FILE, {**record, "system_info": _system_info(), "command": " ".join(sys.argv)}
        )
        if resume:
            for name in (CURVE_FILE, EVAL_FILE):
                _truncate_jsonl(out / name, checkpoint[0])
        before = int(model.num_timesteps)
        began = time.perf_counter()
        if timesteps > before:
            model.learn(
                total_timesteps=timesteps - before,
                callback=_callbacks(hyperparams, out),
                tb_log_name=TB_LOG_NAME,
                reset_num_timesteps=False,
                progress_bar=progress,
            )
        wall = time.perf_counter() - began
        model_path = save_model(model, out / MODEL_FILE)
        done = int(model.num_timesteps) - before
        state = {
            "num_timesteps": int(model.num_timesteps),
            "budget": timesteps,
            "session_steps": done,
            "session_wall_time_s": round(wall, 2),
            "session_steps_per_s": round(done / wall, 1) if wall > 0 else None,
            "finished": time.strftime("%Y-%m-%dT%H:%M:%S"),
        }
        previous = json.loads((out / STATE_FILE).read_text()) if (out / STATE_FILE).is_file() else {}
        sessions = [*previous.get("sessions", []), state]
        (out / STATE_FILE).write_text(json.dumps({**state, "sessions": sessions}, indent=2) + "\n")
    finally:
        venv.close()
    return TrainResult(
        out, model_path, int(model.num_timesteps), done, wall, done / wall if wall > 0 else float("nan")
    )

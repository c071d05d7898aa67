"""The ``ppo`` baseline: stable-baselines3 PPO on the vector observation (SPEC 4).

Two halves, both thin over stable-baselines3:

* :func:`train` trains one model: PPO on ``obs_mode="vector"`` with the dense reward, in a
  ``SubprocVecEnv`` (``torch.set_num_threads(1)`` in every process) wrapped in
  ``VecMonitor`` and ``VecNormalize``. It checkpoints every ``checkpoint_freq`` env steps
  (model and normalisation statistics together) and resumes from the latest checkpoint;
  every ``eval_freq`` env steps it runs a small fixed set of protocol trials through the
  runner and logs their success. A run directory holds::

      config.yaml                  the full configuration, versions, seed (written first)
      model.zip                    the final model
      model.vecnormalize.pkl       its VecNormalize statistics
      checkpoints/step_<N>.zip     checkpoints, each with step_<N>.vecnormalize.pkl
      curve.jsonl                  one line per rollout: env steps, mean episode return
      eval.jsonl                   one line per evaluation: env steps, success per condition
      tb/                          TensorBoard event files (one subdirectory per session)
      train_state.json             env steps done, wall time, throughput

* :func:`make_policy` is the runner's factory (``toolreach evaluate --agent ppo --model
  PATH``): it loads ``PATH`` and the statistics beside it (``<PATH stem>.vecnormalize.pkl``)
  and predicts deterministic actions for a whole batch at once.

Training covers the whole benchmark with one model: each episode draws its condition from
``TrainConfig.conditions`` (by default the paper's three) with a moving object's speed
uniform in [0, 8] px/step, so the same model is evaluated on every condition.

Hyperparameters live in ``baselines/ppo_config.yaml`` (:func:`load_config`); see
``docs/ppo.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import pickle
import platform
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from toolreach_env.benchmark.agents import describe
from toolreach_env.conditions import CONDITIONS
from toolreach_env.env import ToolReachEnv
from toolreach_env.wrappers import VECTOR_OBS_SIZE

__all__ = [
    "DEFAULT_CONFIG_PATH",
    "MixedConditionEnv",
    "PPOConfigError",
    "PPOHyperparameters",
    "PPOModelError",
    "PPOPolicy",
    "TrainConfig",
    "TrainResult",
    "build_model",
    "cli_main",
    "latest_checkpoint",
    "load_config",
    "load_model",
    "make_policy",
    "save_model",
    "stats_path",
    "train",
]

DEFAULT_CONFIG_PATH = Path(__file__).with_name("ppo_config.yaml")
"""The committed hyperparameter file."""
MODEL_FILE = "model.zip"
CONFIG_FILE = "config.yaml"
CHECKPOINT_DIR = "checkpoints"
CURVE_FILE = "curve.jsonl"
EVAL_FILE = "eval.jsonl"
STATE_FILE = "train_state.json"
STATS_SUFFIX = ".vecnormalize.pkl"
_BENCHMARK = ("moving_tool", "moving_ball", "moving_both")


class PPOConfigError(ValueError):
    """A bad training configuration or argument; the message names it."""


class PPOModelError(ValueError):
    """A model file that is missing or does not fit the env; the message names it."""


# --------------------------------------------------------------------------------------------
# Configuration


@dataclass(frozen=True)
class PPOHyperparameters:
    """PPO settings (stable-baselines3 names; see its ``PPO`` docstring).

    Attributes:
        learning_rate: Adam step size (default 3e-4).
        lr_schedule: ``"constant"`` or ``"linear"`` (decays to 0 at the end of the run).
        n_steps: env steps per env per rollout (default 1024).
        batch_size: minibatch size in env steps (default 256).
        n_epochs: passes over each rollout (default 10).
        gamma: discount per env step (default 0.99).
        gae_lambda: GAE lambda (default 0.95).
        clip_range: PPO ratio clip (default 0.2).
        ent_coef: entropy bonus weight (default 0).
        vf_coef: value loss weight (default 0.5).
        max_grad_norm: gradient norm clip (default 0.5).
        target_kl: early stop of the epochs at this KL, or None (default).
        net_arch: hidden layer sizes of the (separate) policy and value MLPs.
        activation: ``"tanh"`` or ``"relu"``.
        log_std_init: initial log standard deviation of the Gaussian actions.
        ortho_init: orthogonal initialisation of the layers.
    """

    learning_rate: float = 3e-4
    lr_schedule: str = "linear"
    n_steps: int = 1024
    batch_size: int = 256
    n_epochs: int = 10
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    target_kl: float | None = None
    net_arch: tuple[int, ...] = (128, 128)
    activation: str = "tanh"
    log_std_init: float = -0.5
    ortho_init: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "net_arch", tuple(int(n) for n in self.net_arch))
        for name in ("n_steps", "batch_size", "n_epochs"):
            _positive_int(name, getattr(self, name))
        for name in ("learning_rate", "clip_range", "max_grad_norm"):
            if not float(getattr(self, name)) > 0:
                raise PPOConfigError(f"ppo.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("gamma", "gae_lambda"):
            if not 0.0 < float(getattr(self, name)) <= 1.0:
                raise PPOConfigError(f"ppo.{name} must lie in (0, 1], got {getattr(self, name)!r}")
        if self.lr_schedule not in ("constant", "linear"):
            raise PPOConfigError(f"ppo.lr_schedule must be 'constant' or 'linear', got {self.lr_schedule!r}")
        if self.activation not in ("tanh", "relu"):
            raise PPOConfigError(f"ppo.activation must be 'tanh' or 'relu', got {self.activation!r}")
        if not self.net_arch or min(self.net_arch) <= 0:
            raise PPOConfigError(f"ppo.net_arch must be positive layer sizes, got {self.net_arch!r}")

    def sb3_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for ``stable_baselines3.PPO``."""
        import torch

        rate = float(self.learning_rate)
        learning_rate: Any = rate if self.lr_schedule == "constant" else _LinearSchedule(rate)
        return {
            "learning_rate": learning_rate,
            "n_steps": self.n_steps,
            "batch_size": self.batch_size,
            "n_epochs": self.n_epochs,
            "gamma": self.gamma,
            "gae_lambda": self.gae_lambda,
            "clip_range": self.clip_range,
            "ent_coef": self.ent_coef,
            "vf_coef": self.vf_coef,
            "max_grad_norm": self.max_grad_norm,
            "target_kl": self.target_kl,
            "policy_kwargs": {
                "net_arch": {"pi": list(self.net_arch), "vf": list(self.net_arch)},
                "activation_fn": torch.nn.Tanh if self.activation == "tanh" else torch.nn.ReLU,
                "log_std_init": self.log_std_init,
                "ortho_init": self.ortho_init,
            },
        }


@dataclass(frozen=True)
class _LinearSchedule:
    """Learning rate falling linearly from ``start`` to 0 over the run (picklable)."""

    start: float

    def __call__(self, progress_remaining: float) -> float:
        return self.start * progress_remaining


@dataclass(frozen=True)
class TrainConfig:
    """How a PPO model is trained (everything but the seed and the step budget).

    Attributes:
        conditions: conditions each training episode draws from, uniformly.
        env_kwargs: extra ``ToolReachEnv`` arguments as ``(name, value)`` pairs
            (``obs_mode`` and ``condition`` are set here; ``reward_mode`` must stay dense).
        max_episode_steps: env steps per training episode (default 3000, the trial length).
        n_envs: ``SubprocVecEnv`` worker processes (default 4; 1 = in-process ``DummyVecEnv``).
        norm_obs: normalise observations by running statistics (saved with the model).
        norm_reward: scale rewards by the running return std during training.
        clip_obs: normalised observations are clipped to +-this.
        checkpoint_freq: env steps between checkpoints (rounded up to whole rollouts).
        keep_checkpoints: how many of the newest checkpoints are kept.
        eval_freq: env steps between protocol evaluations; 0 turns them off.
        eval_trials: trials per condition of the fixed evaluation set.
        eval_steps: env steps per evaluation trial.
        eval_seed: base seed of the evaluation trials (the benchmark's default seed is 0).
        ppo: the PPO hyperparameters.
    """

    conditions: tuple[str, ...] = _BENCHMARK
    env_kwargs: tuple[tuple[str, Any], ...] = ()
    max_episode_steps: int = 3000
    n_envs: int = 4
    norm_obs: bool = True
    norm_reward: bool = True
    clip_obs: float = 10.0
    checkpoint_freq: int = 100_000
    keep_checkpoints: int = 2
    eval_freq: int = 250_000
    eval_trials: int = 9
    eval_steps: int = 3000
    eval_seed: int = 1000
    ppo: PPOHyperparameters = field(default_factory=PPOHyperparameters)

    def __post_init__(self) -> None:
        object.__setattr__(self, "conditions", tuple(self.conditions))
        env_kwargs = self.env_kwargs.items() if isinstance(self.env_kwargs, Mapping) else self.env_kwargs
        object.__setattr__(self, "env_kwargs", tuple(sorted((str(k), _freeze(v)) for k, v in env_kwargs)))
        if not self.conditions:
            raise PPOConfigError("train.conditions must name at least one condition")
        for condition in self.conditions:
            if condition not in CONDITIONS:
                raise PPOConfigError(
                    f"train.conditions: unknown condition {condition!r}, use {', '.join(CONDITIONS)}"
                )
        for key, value in self.env_kwargs:
            if key in ("obs_mode", "condition", "render_mode"):
                raise PPOConfigError(f"train.env_kwargs may not set {key!r}: training sets it")
            if key == "reward_mode" and value != "dense":
                raise PPOConfigError("train.env_kwargs: the PPO baseline trains on the dense reward")
        for name in ("max_episode_steps", "n_envs", "checkpoint_freq", "keep_checkpoints", "eval_trials", "eval_steps"):
            _positive_int(f"train.{name}", getattr(self, name))
        _non_negative_int("train.eval_freq", self.eval_freq)
        _non_negative_int("train.eval_seed", self.eval_seed)
        if not float(self.clip_obs) > 0:
            raise PPOConfigError(f"train.clip_obs must be > 0, got {self.clip_obs!r}")
        ToolReachEnv(condition=self.conditions[0], obs_mode="vector", **dict(self.env_kwargs)).close()

    @property
    def env_kwargs_dict(self) -> dict[str, Any]:
        """The extra env arguments as a dict."""
        return dict(self.env_kwargs)

    def to_dict(self) -> dict[str, Any]:
        """A YAML/JSON-serialisable dict in the layout of the config file."""
        train = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "ppo"}
        train["conditions"] = list(self.conditions)
        train["env_kwargs"] = {k: _thaw(v) for k, v in self.env_kwargs}
        ppo = dataclasses.asdict(self.ppo)
        ppo["net_arch"] = list(self.ppo.net_arch)
        return {"train": train, "ppo": ppo}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "config") -> TrainConfig:
        """Build a config from ``{"train": {...}, "ppo": {...}}``; unknown keys are errors."""
        unknown = set(data) - {"train", "ppo"}
        if unknown:
            raise PPOConfigError(f"{source}: unknown section(s) {sorted(unknown)}; use 'train' and 'ppo'")
        train = dict(data.get("train") or {})
        ppo = dict(data.get("ppo") or {})
        _check_keys(train, cls, f"{source}: train", exclude=("ppo",))
        _check_keys(ppo, PPOHyperparameters, f"{source}: ppo")
        try:
            return cls(ppo=PPOHyperparameters(**ppo), **train)
        except (TypeError, ValueError) as exc:
            raise PPOConfigError(f"{source}: {exc}") from exc

    def replace(self, **overrides: Any) -> TrainConfig:
        """A copy with ``train`` fields or ``ppo.<name>`` hyperparameters replaced.

        Raises:
            PPOConfigError: an unknown key.
        """
        data = self.to_dict()
        for key, value in overrides.items():
            section, _, name = key.rpartition(".")
            section = section or ("ppo" if name in data["ppo"] else "train")
            if section not in data or name not in data[section]:
                raise PPOConfigError(
                    f"unknown setting {key!r}: train keys are {', '.join(data['train'])};"
                    f" ppo keys are {', '.join(data['ppo'])}"
                )
            data[section][name] = value
        return TrainConfig.from_dict(data, source="overrides")


def _check_keys(values: Mapping[str, Any], cls: type, where: str, exclude: Sequence[str] = ()) -> None:
    known = [f.name for f in dataclasses.fields(cls) if f.name not in exclude]
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise PPOConfigError(f"{where}: unknown key(s) {unknown}; known keys are {', '.join(known)}")


def _positive_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value <= 0:
        raise PPOConfigError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def _non_negative_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
        raise PPOConfigError(f"{name} must be a non-negative integer, got {value!r}")
    return int(value)


def _freeze(value: Any) -> Any:
    if isinstance(value, list | tuple):
        return tuple(_freeze(v) for v in value)
    return value


def _thaw(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_thaw(v) for v in value]
    return value


def load_config(path: str | os.PathLike[str] | None = None, **overrides: Any) -> TrainConfig:
    """Read a YAML (or JSON) config file, default :data:`DEFAULT_CONFIG_PATH`.

    ``overrides`` replace single settings (``n_envs=2``, ``n_steps=128`` or
    ``**{"ppo.gamma": 0.995}``).

    Raises:
        PPOConfigError: the file is missing or malformed, or holds an unknown key.
    """
    import yaml

    source = Path(path) if path is not None else DEFAULT_CONFIG_PATH
    if not source.is_file():
        raise PPOConfigError(f"config file {source} does not exist")
    try:
        data = yaml.safe_load(source.read_text()) or {}
    except yaml.YAMLError as exc:
        raise PPOConfigError(f"config file {source} is not valid YAML: {exc}") from exc
    if not isinstance(data, Mapping):
        raise PPOConfigError(f"config file {source} must hold a mapping with 'train' and 'ppo'")
    config = TrainConfig.from_dict(data, source=str(source))
    return config.replace(**overrides) if overrides else config


# --------------------------------------------------------------------------------------------
# Training environment


class MixedConditionEnv(gym.Env):
    """A ToolReach env (vector observation) whose condition is drawn anew at each reset.

    One ``ToolReachEnv`` per condition is kept; ``reset`` picks one uniformly with
    ``self.np_random`` and hands it a seed drawn from the same generator the first time,
    so a seeded env replays exactly. Observation and action spaces are ToolReach's.
    ``info["condition"]`` names the episode's condition.

    Args:
        conditions: conditions to draw from (default the paper's three).
        env_kwargs: extra ``ToolReachEnv`` arguments.
    """

    metadata = ToolReachEnv.metadata

    def __init__(
        self, conditions: Sequence[str] = _BENCHMARK, env_kwargs: Mapping[str, Any] | None = None
    ) -> None:
        kwargs = dict(env_kwargs or {})
        self._conditions = tuple(conditions)
        self._envs = [ToolReachEnv(condition=c, obs_mode="vector", **kwargs) for c in self._conditions]
        self._seeded = [False] * len(self._envs)
        self._active = 0
        self.observation_space = self._envs[0].observation_space
        self.action_space = self._envs[0].action_space

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        if seed is not None:
            self._seeded = [False] * len(self._envs)
        self._active = int(self.np_random.integers(len(self._envs)))
        sub_seed = None
        if not self._seeded[self._active]:
            sub_seed = int(self.np_random.integers(2**31))
            self._seeded[self._active] = True
        obs, info = self._envs[self._active].reset(seed=sub_seed, options=options)
        return obs, {**info, "condition": self._conditions[self._active]}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        return self._envs[self._active].step(action)

    def close(self) -> None:
        for env in self._envs:
            env.close()


def _make_training_env(conditions: tuple[str, ...], env_kwargs: dict[str, Any], max_steps: int) -> gym.Env:
    """Build one training env in a (fresh) worker process: one torch thread per process."""
    import torch

    torch.set_num_threads(1)
    return gym.wrappers.TimeLimit(MixedConditionEnv(conditions, env_kwargs), max_episode_steps=max_steps)


def _make_vec_env(config: TrainConfig) -> Any:
    import functools

    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    make = functools.partial(
        _make_training_env, config.conditions, config.env_kwargs_dict, config.max_episode_steps
    )
    if config.n_envs == 1:
        venv = DummyVecEnv([make])
    else:
        venv = SubprocVecEnv([make] * config.n_envs, start_method="spawn")
    return VecMonitor(venv)


# --------------------------------------------------------------------------------------------
# The policy the runner drives


def stats_path(model_path: str | os.PathLike[str]) -> Path:
    """Where the VecNormalize statistics of ``model_path`` live: ``<stem>.vecnormalize.pkl``."""
    path = Path(model_path)
    return path.with_name(path.name.removesuffix(".zip") + STATS_SUFFIX)


@dataclass(frozen=True)
class ObsNormalizer:
    """The observation half of VecNormalize: ``clip((obs - mean) / sqrt(var + eps))``."""

    mean: np.ndarray
    var: np.ndarray
    clip_obs: float
    epsilon: float

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        scaled = (np.asarray(obs, dtype=np.float64) - self.mean) / np.sqrt(self.var + self.epsilon)
        return np.clip(scaled, -self.clip_obs, self.clip_obs).astype(np.float32)

    @classmethod
    def from_vec_normalize(cls, vec_normalize: Any) -> ObsNormalizer | None:
        """The statistics of a ``VecNormalize`` (None if it does not normalise observations)."""
        if not vec_normalize.norm_obs:
            return None
        rms = vec_normalize.obs_rms
        return cls(
            mean=np.array(rms.mean, dtype=np.float64),
            var=np.array(rms.var, dtype=np.float64),
            clip_obs=float(vec_normalize.clip_obs),
            epsilon=float(vec_normalize.epsilon),
        )


class PPOPolicy:
    """A trained PPO model acting for a batch of envs (the runner's ``Policy``).

    Args:
        model: a ``stable_baselines3.PPO`` (only its policy network is used).
        normalizer: the saved observation normalisation, or None.
        batch_size: number of envs acted for at once.
        deterministic: use the mean action (default) rather than sampling.
    """

    obs_mode = "vector"

    def __init__(
        self, model: Any, normalizer: ObsNormalizer | None, batch_size: int, deterministic: bool = True
    ) -> None:
        if batch_size <= 0:
            raise ValueError(f"batch_size must be > 0, got {batch_size}")
        self._model = model
        self._normalizer = normalizer
        self.batch_size = batch_size
        self.deterministic = deterministic

    def reset(self, obs: Any) -> None:
        """Nothing to reset: the policy is feed-forward."""

    def act(self, obs: Any) -> np.ndarray:
        """``(B, 4)`` actions in [-1, 1] for ``(B, 35)`` vector observations."""
        batch = np.asarray(obs, dtype=np.float32)
        if self._normalizer is not None:
            batch = self._normalizer(batch)
        actions, _ = self._model.predict(batch, deterministic=self.deterministic)
        return np.clip(np.asarray(actions, dtype=np.float32), -1.0, 1.0)


def load_model(path: str | os.PathLike[str]) -> tuple[Any, ObsNormalizer | None]:
    """Load a model file and the normalisation statistics beside it.

    Raises:
        PPOModelError: the model or its statistics file is missing, unreadable, or built for
            another observation or action size than ToolReach's ``(35,)`` / ``(4,)``.
    """
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    model_path = Path(path)
    if not model_path.is_file():
        raise PPOModelError(f"model={str(model_path)!r}: the model file does not exist")
    try:
        model = PPO.load(model_path, device="cpu")
    except Exception as exc:  # noqa: BLE001 - SB3 raises many kinds for a bad zip
        raise PPOModelError(f"model={str(model_path)!r}: not a stable-baselines3 PPO model ({exc})") from exc
    obs_shape = getattr(model.observation_space, "shape", None)
    if obs_shape != (VECTOR_OBS_SIZE,):
        raise PPOModelError(
            f"model={str(model_path)!r} expects observations of shape {obs_shape}, but the ToolReach"
            f" vector observation has shape ({VECTOR_OBS_SIZE},): a model of another env or version"
        )
    if getattr(model.action_space, "shape", None) != (4,):
        raise PPOModelError(
            f"model={str(model_path)!r} acts with shape {model.action_space.shape}, ToolReach needs (4,)"
        )
    stats = stats_path(model_path)
    if not stats.is_file():
        raise PPOModelError(
            f"model={str(model_path)!r}: its normalisation statistics {stats} are missing (they are"
            " saved beside the model by train(); copy them together)"
        )
    try:
        with stats.open("rb") as handle:
            vec_normalize = pickle.load(handle)
        normalizer = ObsNormalizer.from_vec_normalize(vec_normalize)
    except Exception as exc:  # noqa: BLE001
        raise PPOModelError(f"{stats}: not a VecNormalize statistics file ({exc})") from exc
    if normalizer is not None and normalizer.mean.shape != (VECTOR_OBS_SIZE,):
        raise PPOModelError(
            f"{stats}: statistics of shape {normalizer.mean.shape}, expected ({VECTOR_OBS_SIZE},)"
        )
    return model, normalizer


@describe(requires_model=True)
def make_policy(
    batch_size: int,
    env_kwargs: Mapping[str, Any],
    *,
    model: str | os.PathLike[str] | tuple[Any, ObsNormalizer | None],
    deterministic: bool = True,
) -> PPOPolicy:
    """Registry factory of the ``ppo`` agent.

    Args:
        batch_size: envs acted for at once.
        env_kwargs: the env arguments of the trials (checked to give the 35-value vector).
        model: path of a ``.zip`` written by :func:`train` (statistics beside it), or an
            in-memory ``(PPO model, normaliser)`` pair (what the training evaluation uses).
        deterministic: mean actions (default True).

    Raises:
        PPOModelError: see :func:`load_model`.
    """
    if isinstance(model, tuple):
        network, normalizer = model
    else:
        network, normalizer = load_model(model)
    kwargs = {k: v for k, v in dict(env_kwargs).items() if k not in ("obs_mode", "render_mode")}
    env = ToolReachEnv(obs_mode="vector", **kwargs)
    try:
        size = env.observation_space.shape
    finally:
        env.close()
    if size != network.observation_space.shape:
        raise PPOModelError(
            f"model expects observations of shape {network.observation_space.shape}, the env gives {size}"
        )
    return PPOPolicy(network, normalizer, batch_size, deterministic=deterministic)


# --------------------------------------------------------------------------------------------
# Training


@dataclass(frozen=True)
class TrainResult:
    """What :func:`train` leaves.

    Attributes:
        out_dir: the run directory.
        model_path: the final model (statistics at :func:`stats_path`).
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
    found = []
    final, state = Path(out_dir) / MODEL_FILE, Path(out_dir) / STATE_FILE
    if final.is_file() and stats_path(final).is_file() and state.is_file():
        try:
            found.append((int(json.loads(state.read_text())["num_timesteps"]), final))
        except (json.JSONDecodeError, KeyError, TypeError, ValueError):
            pass
    for path in (Path(out_dir) / CHECKPOINT_DIR).glob("step_*.zip"):
        try:
            steps = int(path.stem.removeprefix("step_"))
        except ValueError:
            continue
        if stats_path(path).is_file():
            found.append((steps, path))
    return max(found) if found else None


def _versions() -> dict[str, str]:
    import pymunk
    import stable_baselines3
    import torch

    return {
        "python": platform.python_version(),
        "numpy": str(np.__version__),
        "gymnasium": gym.__version__,
        "pymunk": pymunk.version,
        "torch": str(torch.__version__),
        "stable_baselines3": stable_baselines3.__version__,
    }


def _run_record(config: TrainConfig, seed: int, timesteps: int) -> dict[str, Any]:
    return {"seed": seed, "timesteps": timesteps, **config.to_dict()}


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


def _append_jsonl(path: Path, record: Mapping[str, Any]) -> None:
    with path.open("a") as handle:
        handle.write(json.dumps(record) + "\n")


def _evaluate_live(model: Any, normalizer: ObsNormalizer | None, config: TrainConfig) -> dict[str, Any]:
    """Protocol success of the current model on the fixed evaluation trials."""
    from toolreach_env.benchmark.protocol import ProtocolConfig, make_trials
    from toolreach_env.benchmark.runner import RunConfig, run_trials
    from toolreach_env.benchmark.stats import summarize

    conditions = tuple(c for c in CONDITIONS if c in config.conditions)
    protocol = ProtocolConfig.create(
        env_kwargs=config.env_kwargs_dict,
        conditions=conditions,
        n_trials=config.eval_trials,
        n_steps=config.eval_steps,
        seed=config.eval_seed,
    )
    run_config = RunConfig(
        protocol=protocol,
        agent="baselines.ppo:make_policy",
        agent_options=(("model", (model, normalizer)),),
        batch_size=config.eval_trials,
        workers=1,
        progress=False,
    )
    records = run_trials(run_config, make_trials(protocol))
    summary = summarize(records)
    result: dict[str, Any] = {
        "success": float(np.mean([r["success"] for r in records])),
        "picked": float(np.mean([r["picked"] for r in records])),
        "error": float(np.mean([r["error"] for r in records])),
    }
    for condition, block in summary.items():
        result[f"success_{condition}"] = block["overall"]["accuracy"]
        result[f"picked_{condition}"] = block["overall"]["pick_rate"]
    return result


def _make_callback(config: TrainConfig, out_dir: Path, start_steps: int) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    class _Callback(BaseCallback):
        """Checkpoints, learning curve and protocol evaluation, all at rollout ends."""

        def __init__(self) -> None:
            super().__init__()
            self.next_checkpoint = (start_steps // config.checkpoint_freq + 1) * config.checkpoint_freq
            self.next_eval = (
                (start_steps // config.eval_freq + 1) * config.eval_freq if config.eval_freq else math.inf
            )

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            steps = int(self.num_timesteps)
            buffer = list(self.model.ep_info_buffer)
            returns = [float(info["r"]) for info in buffer]
            row = {
                "steps": steps,
                "ep_return_mean": float(np.mean(returns)) if returns else None,
                "episodes": len(returns),
                "time": time.time(),
            }
            _append_jsonl(out_dir / CURVE_FILE, row)
            if steps >= self.next_eval:
                self.next_eval = (steps // config.eval_freq + 1) * config.eval_freq
                self.evaluate(steps)
            if steps >= self.next_checkpoint:
                self.next_checkpoint = (steps // config.checkpoint_freq + 1) * config.checkpoint_freq
                self.checkpoint(steps)

        def evaluate(self, steps: int) -> None:
            venv = self.model.get_env()
            normalizer = ObsNormalizer.from_vec_normalize(venv)
            result = _evaluate_live(self.model, normalizer, config)
            for key, value in result.items():
                if value is not None:
                    self.logger.record(f"eval/{key}", value)
            _append_jsonl(out_dir / EVAL_FILE, {"steps": steps, **result})

        def checkpoint(self, steps: int) -> None:
            folder = out_dir / CHECKPOINT_DIR
            folder.mkdir(exist_ok=True)
            path = folder / f"step_{steps:09d}.zip"
            save_model(self.model, path)
            existing = sorted(folder.glob("step_*.zip"))
            for old in existing[: -config.keep_checkpoints]:
                old.unlink(missing_ok=True)
                stats_path(old).unlink(missing_ok=True)

    return _Callback()


def save_model(model: Any, path: str | os.PathLike[str]) -> Path:
    """Save ``model`` and its env's VecNormalize statistics beside it (:func:`stats_path`).

    The statistics are written first and each file is replaced atomically, so a reader
    never sees a model without its statistics.
    """
    target = Path(path)
    venv = model.get_env()
    tmp_stats = stats_path(target).with_suffix(".tmp")
    venv.save(str(tmp_stats))
    tmp_stats.replace(stats_path(target))
    tmp_model = target.with_name(target.name.removesuffix(".zip") + ".tmp.zip")
    model.save(str(tmp_model))
    tmp_model.replace(target)
    return target


def build_model(config: TrainConfig, seed: int = 0, *, verbose: int = 0) -> Any:
    """A fresh ``PPO`` on a new ``VecNormalize(VecMonitor(SubprocVecEnv))`` for ``config``.

    The caller owns the env (``model.get_env().close()``); :func:`train` uses this.
    """
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    venv = VecNormalize(
        _make_vec_env(config),
        norm_obs=config.norm_obs,
        norm_reward=config.norm_reward,
        clip_obs=config.clip_obs,
        gamma=config.ppo.gamma,
    )
    return PPO("MlpPolicy", venv, seed=seed, device="cpu", verbose=verbose, **config.ppo.sb3_kwargs())


def train(
    config: TrainConfig,
    out_dir: str | os.PathLike[str],
    timesteps: int,
    seed: int = 0,
    *,
    resume: bool = False,
    progress: bool = False,
    verbose: int = 0,
) -> TrainResult:
    """Train PPO into ``out_dir`` for ``timesteps`` env steps in total.

    Args:
        config: environment, vectorisation, logging and PPO settings.
        out_dir: run directory (created). Without ``resume`` it must not hold a run.
        timesteps: total env-step budget (> 0); training stops at the first whole rollout
            at or past it.
        seed: seed of PPO and of the worker envs (env ``i`` gets ``seed + i``).
        resume: continue from the newest checkpoint in ``out_dir`` (same config and seed
            required) up to ``timesteps`` in total; the model, optimiser state, step count
            and normalisation statistics are restored (the envs restart fresh episodes).
        progress: show SB3's progress bar.
        verbose: SB3 verbosity (0 silent, 1 rollout tables).

    Raises:
        PPOConfigError: non-positive ``timesteps``, a bad seed, a run directory that holds
            another run (without ``resume``) or a different configuration (nothing is
            written then).
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import VecNormalize

    timesteps = _positive_int("timesteps", timesteps)
    seed = _non_negative_int("seed", seed)
    out = Path(out_dir)
    record = _run_record(config, seed, timesteps)
    checkpoint = latest_checkpoint(out) if out.is_dir() else None
    config_path = out / CONFIG_FILE
    if out.exists() and not out.is_dir():
        raise PPOConfigError(f"out_dir={str(out)!r} exists and is not a directory")
    if not resume and out.is_dir() and any(out.iterdir()):
        raise PPOConfigError(
            f"out_dir={str(out)!r} already holds files (a training run?); pass resume=True"
            " (--resume) to continue it, or choose another out_dir"
        )
    if resume:
        if not config_path.is_file() or checkpoint is None:
            raise PPOConfigError(f"resume: out_dir={str(out)!r} holds no checkpoint to resume from")
        stored = _read_yaml(config_path)
        stored_run = {k: stored.get(k) for k in ("seed", "train", "ppo")}
        wanted = {k: record[k] for k in ("seed", "train", "ppo")}
        if json.loads(json.dumps(stored_run)) != json.loads(json.dumps(wanted)):
            raise PPOConfigError(
                f"resume: out_dir={str(out)!r} was trained with another config or seed; resume with"
                " the same ones or choose another out_dir"
            )
    if resume and checkpoint is not None and checkpoint[0] >= timesteps:
        # already trained that far: report it and touch nothing
        return TrainResult(
            out_dir=out,
            model_path=out / MODEL_FILE,
            num_timesteps=checkpoint[0],
            session_steps=0,
            wall_time=0.0,
            steps_per_second=float("nan"),
        )
    torch.set_num_threads(1)
    out.mkdir(parents=True, exist_ok=True)
    meta = {**record, "versions": _versions(), "command": " ".join(sys.argv)}
    _write_yaml(config_path, {**meta, "env_id_note": "MixedConditionEnv over ToolReachEnv(obs_mode='vector')"})

    venv: Any = None
    try:
        if resume and checkpoint is not None:
            steps_done, ckpt_path = checkpoint
            venv = VecNormalize.load(str(stats_path(ckpt_path)), _make_vec_env(config))
            venv.training = True
            venv.norm_reward = config.norm_reward
            model = PPO.load(ckpt_path, env=venv, device="cpu", verbose=verbose)
            model.set_random_seed(seed + 7919 * (steps_done // 1000 + 1))  # fresh episodes
            for name in (CURVE_FILE, EVAL_FILE):
                _truncate_jsonl(out / name, steps_done)
        else:
            model = build_model(config, seed, verbose=verbose)
            venv = model.get_env()
        session = len(list((out / "tb").glob("session_*"))) if (out / "tb").is_dir() else 0
        model.set_logger(configure(str(out / "tb" / f"session_{session}"), ["tensorboard"] + (["stdout"] if verbose else [])))
        remaining = timesteps - int(model.num_timesteps)
        began = time.perf_counter()
        before = int(model.num_timesteps)
        if remaining > 0:
            callback = _make_callback(config, out, before)
            model.learn(
                total_timesteps=remaining,
                callback=callback,
                reset_num_timesteps=False,
                progress_bar=progress,
            )
        wall = time.perf_counter() - began
        model_path = out / MODEL_FILE
        save_model(model, model_path)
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
        if venv is not None:
            venv.close()
    return TrainResult(
        out_dir=out,
        model_path=model_path,
        num_timesteps=int(model.num_timesteps),
        session_steps=done,
        wall_time=wall,
        steps_per_second=done / wall if wall > 0 else float("nan"),
    )


# --------------------------------------------------------------------------------------------
# Command line: `toolreach train-ppo ...`


def _parse_value(text: str) -> Any:
    import yaml

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``toolreach train-ppo``."""
    parser = argparse.ArgumentParser(
        prog="toolreach train-ppo",
        description=(
            "Train the PPO baseline (stable-baselines3) on the vector observation with the dense"
            " reward; the model, its normalisation statistics, checkpoints, logs and the full"
            " config go to --out. Evaluate it with `toolreach evaluate --agent ppo --model"
            " OUT/model.zip`."
        ),
    )
    parser.add_argument("--timesteps", type=int, default=2_000_000, help="env-step budget (default 2000000)")
    parser.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    parser.add_argument("--out", type=Path, help="run directory (default models/ppo/seed<SEED>)")
    parser.add_argument(
        "--config", type=Path, default=None, help=f"hyperparameter file (default {DEFAULT_CONFIG_PATH.name})"
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one setting, e.g. --set n_envs=2 --set ppo.n_steps=256 (repeatable)",
    )
    parser.add_argument("--resume", action="store_true", help="continue from the newest checkpoint in --out")
    parser.add_argument("--progress", action="store_true", help="show a progress bar")
    parser.add_argument("--verbose", type=int, default=0, help="SB3 verbosity (default 0)")
    return parser


def cli_main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``toolreach train-ppo``; returns the exit code (2 on bad input)."""
    args = build_parser().parse_args(argv)
    try:
        import stable_baselines3  # noqa: F401
    except ModuleNotFoundError:
        print(
            "toolreach train-ppo: error: stable-baselines3 is not installed; install the rl extra:"
            ' pip install -e ".[rl]"',
            file=sys.stderr,
        )
        return 2
    try:
        overrides = {}
        for item in args.set:
            key, sep, raw = item.partition("=")
            if not sep or not key:
                raise PPOConfigError(f"--set expects KEY=VALUE, got {item!r}")
            overrides[key] = _parse_value(raw)
        config = load_config(args.config, **overrides)
        out = args.out or Path("models") / "ppo" / f"seed{args.seed}"
        result = train(config, out, args.timesteps, args.seed, resume=args.resume, progress=args.progress, verbose=args.verbose)
    except (PPOConfigError, PPOModelError) as exc:
        print(f"toolreach train-ppo: error: {exc}", file=sys.stderr)
        return 2
    print(
        f"trained {result.num_timesteps} env steps ({result.session_steps} now, "
        f"{result.steps_per_second:.0f} steps/s) -> {result.model_path}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(cli_main())

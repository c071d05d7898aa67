"""A trained model as the benchmark's policy: the ``ppo`` and ``sac`` agents.

``toolreach evaluate --agent ppo --model PATH`` loads ``PATH`` and the VecNormalize
statistics saved beside it (:func:`stats_path`), applies them to every observation (no
further updates, no reward normalisation) and predicts deterministic actions for the whole
batch at once. A SAC model trained with sbx (``impl: sbx``, JAX) loads through the same
agent: the file says which implementation saved it (:func:`model_implementation`). Only the
policy network is needed: the training-time schedules stored in
the model file are not unpickled (``custom_objects``), so a model whose schedule class no
longer exists still loads.
"""

from __future__ import annotations

import os
import pickle
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from baselines.rl.algos import algo_class
from toolreach_env.benchmark.agents import describe
from toolreach_env.benchmark.errors import RunError
from toolreach_env.env import ToolReachEnv
from toolreach_env.wrappers import VECTOR_OBS_SIZE

__all__ = [
    "ModelError",
    "ObsNormalizer",
    "RLPolicy",
    "load_model",
    "make_policy",
    "make_sac_policy",
    "model_algo",
    "model_files",
    "model_implementation",
    "policy_from_model",
    "replay_buffer_path",
    "stats_path",
]

STATS_SUFFIX = ".vecnormalize.pkl"
_CHECKPOINT = re.compile(r"(?P<prefix>.+)_(?P<steps>\d+)_steps\.zip")
# Training state that prediction does not need; replaced instead of unpickled on loading.
FORWARD_ROWS = 32
"""Rows of every forward pass: observations are predicted in zero-padded blocks of this many,
so each env's action does not depend on the batch it runs in (torch picks other kernels,
and rounds differently, for other batch shapes)."""
_PREDICTION_ONLY = {"learning_rate": 0.0, "lr_schedule": lambda _: 0.0, "clip_range": lambda _: 0.0}


class ModelError(RunError):
    """A model file that is missing or does not fit the env; the message names it."""


def stats_path(model_path: str | os.PathLike[str]) -> Path:
    """Where the VecNormalize statistics of ``model_path`` live.

    ``<stem>.vecnormalize.pkl`` beside a model, or, for a checkpoint of SB3's
    ``CheckpointCallback`` (``<prefix>_<N>_steps.zip``), ``<prefix>_vecnormalize_<N>_steps.pkl``.
    """
    path = Path(model_path)
    match = _CHECKPOINT.fullmatch(path.name)
    if match:
        return path.with_name(f"{match['prefix']}_vecnormalize_{match['steps']}_steps.pkl")
    return path.with_name(path.name.removesuffix(".zip") + STATS_SUFFIX)


def replay_buffer_path(model_path: str | os.PathLike[str]) -> Path:
    """Where an off-policy model's replay buffer is saved beside ``model_path`` (as :func:`stats_path` names)."""
    path = Path(model_path)
    match = _CHECKPOINT.fullmatch(path.name)
    if match:
        return path.with_name(f"{match['prefix']}_replay_buffer_{match['steps']}_steps.pkl")
    return path.with_name(path.name.removesuffix(".zip") + ".replay_buffer.pkl")


def model_files(model_path: str | os.PathLike[str]) -> tuple[Path, Path]:
    """The files a model path stands for: the model and its normalisation statistics.

    The benchmark hashes the statistics with the model into a run's fingerprint (swapping
    them is another configuration), and the Ray backend ships both to workers that do not
    share the driver's disk.
    """
    return Path(model_path), stats_path(model_path)


def model_algo(path: str | os.PathLike[str]) -> str | None:
    """The algorithm (a key of :data:`~baselines.rl.algos.ALGOS`) a model file was saved by, if readable."""
    found = model_implementation(path)
    return None if found is None else found[0]


def model_implementation(path: str | os.PathLike[str]) -> tuple[str, str] | None:
    """``(algorithm, implementation)`` of a model file (``("sac", "sbx")``), if readable.

    Read from the policy class's module that SB3's file format records (``sbx.sac.policies``).
    """
    import json
    import zipfile

    from baselines.rl.algos import ALGOS, SBX_ALGOS

    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
        module = str(data["policy_class"]["__module__"])
    except Exception:  # noqa: BLE001 - not a readable SB3 file: load_model says so
        return None
    for impl, targets in (("sb3", ALGOS), ("sbx", SBX_ALGOS)):
        for name, target in targets.items():
            package = target.partition(":")[0]
            if module.startswith(f"{package}.{name}."):
                return name, impl
    return None


@dataclass(frozen=True)
class ObsNormalizer:
    """The observation half of VecNormalize: ``clip((obs - mean) / sqrt(var + eps))``."""

    mean: np.ndarray
    var: np.ndarray
    clip_obs: float
    epsilon: float

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        scaled = (np.asarray(obs, dtype=np.float64) - self.mean) / np.sqrt(self.var + self.epsilon)
        clipped: np.ndarray = np.clip(scaled, -self.clip_obs, self.clip_obs).astype(np.float32)
        return clipped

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


class RLPolicy:
    """A trained stable-baselines3 model acting for a batch of envs (the runner's ``Policy``).

    Args:
        model: a stable-baselines3 model (only its policy network is used).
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
        n = len(batch)
        padded = np.zeros((-(-n // FORWARD_ROWS) * FORWARD_ROWS, batch.shape[1]), dtype=np.float32)
        padded[:n] = batch
        blocks = [
            self._model.predict(padded[i : i + FORWARD_ROWS], deterministic=self.deterministic)[0]
            for i in range(0, len(padded), FORWARD_ROWS)
        ]
        return np.clip(np.concatenate(blocks)[:n].astype(np.float32), -1.0, 1.0)


def load_model(path: str | os.PathLike[str], algo: str = "ppo") -> tuple[Any, ObsNormalizer | None]:
    """Load a model file for prediction, and the normalisation statistics beside it.

    Raises:
        ModelError: the model or its statistics file is missing, unreadable, or built for
            another observation or action size than ToolReach's ``(35,)`` / ``(4,)``.
    """
    import torch

    torch.set_num_threads(1)
    model_path = Path(path)
    if not model_path.is_file():
        raise ModelError(f"model={str(model_path)!r}: the model file does not exist")
    saved_by, impl = model_implementation(model_path) or (None, "sb3")
    if saved_by is not None and saved_by != algo:
        raise ModelError(
            f"model={str(model_path)!r} is a {saved_by.upper()} model, not {algo.upper()}:"
            f" evaluate it with --agent {saved_by}"
        )
    _check_saved_together(model_path)
    try:
        cls = algo_class(algo, impl)
    except ValueError as exc:
        raise ModelError(f"model={str(model_path)!r}: {exc}") from None
    try:
        model = cls.load(model_path, device="cpu", custom_objects=_PREDICTION_ONLY)
    except Exception as exc:  # noqa: BLE001 - SB3 raises many kinds for a bad zip
        raise ModelError(
            f"model={str(model_path)!r}: not a {'sbx' if impl == 'sbx' else 'stable-baselines3'} {cls.__name__}"
            f" model ({exc})"
        ) from exc
    obs_shape = getattr(model.observation_space, "shape", None)
    if obs_shape != (VECTOR_OBS_SIZE,):
        raise ModelError(
            f"model={str(model_path)!r} expects observations of shape {obs_shape}, but the ToolReach"
            f" vector observation has shape ({VECTOR_OBS_SIZE},): a model of another env or version"
        )
    if getattr(model.action_space, "shape", None) != (4,):
        raise ModelError(
            f"model={str(model_path)!r} acts with shape {model.action_space.shape}, ToolReach needs (4,)"
        )
    stats = stats_path(model_path)
    if not stats.is_file():
        raise ModelError(
            f"model={str(model_path)!r}: its normalisation statistics {stats} are missing (they are"
            " saved beside the model by training; copy them together)"
        )
    try:
        with stats.open("rb") as handle:
            vec_normalize = pickle.load(handle)
        normalizer = ObsNormalizer.from_vec_normalize(vec_normalize)
    except Exception as exc:  # noqa: BLE001
        raise ModelError(f"{stats}: not a VecNormalize statistics file ({exc})") from exc
    if normalizer is not None and normalizer.mean.shape != (VECTOR_OBS_SIZE,):
        raise ModelError(
            f"{stats}: statistics of shape {normalizer.mean.shape}, expected ({VECTOR_OBS_SIZE},)"
        )
    return model, normalizer


def _check_saved_together(model_path: Path) -> None:
    """A final model whose ``train_state.json`` names other digests was half-saved: refuse it."""
    import hashlib
    import json

    state_path = model_path.with_name("train_state.json")
    if model_path.name != "model.zip" or not state_path.is_file():
        return
    try:
        state = json.loads(state_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        return
    expected = (
        {"model_sha256": model_path, "stats_sha256": stats_path(model_path)}
        if isinstance(state, dict)
        else {}
    )
    for key, path in expected.items():
        if key in state and path.is_file() and hashlib.sha256(path.read_bytes()).hexdigest() != state[key]:
            raise ModelError(
                f"model={str(model_path)!r}: {path.name} is not the file its train_state.json names"
                " (a save was interrupted): run the same `toolreach train ... --resume` to repair it"
            )


# both RL agents: the same code, extra and model files
_describe_rl = describe(
    sources=("baselines.rl.policy", "baselines.rl.algos"),
    requires_model=True,
    requires=("torch", "stable_baselines3"),
    extra="rl",
    model_files=model_files,
)


@_describe_rl
def make_policy(
    batch_size: int,
    env_kwargs: Mapping[str, Any],
    *,
    model: str | os.PathLike[str],
    algo: str = "ppo",
    deterministic: bool = True,
) -> RLPolicy:
    """Registry factory of the ``ppo`` agent.

    Args:
        batch_size: envs acted for at once.
        env_kwargs: the env arguments of the trials (checked to give the 35-value vector).
        model: path of a ``.zip`` written by training (statistics beside it).
        algo: the algorithm of a model file (a key of :data:`baselines.rl.algos.ALGOS`).
        deterministic: mean actions (default True).

    Raises:
        ModelError: see :func:`load_model`.
    """
    network, normalizer = load_model(model, algo)
    return policy_from_model(
        batch_size, env_kwargs, network=network, normalizer=normalizer, deterministic=deterministic
    )


@_describe_rl
def make_sac_policy(
    batch_size: int,
    env_kwargs: Mapping[str, Any],
    *,
    model: str | os.PathLike[str],
    deterministic: bool = True,
) -> RLPolicy:
    """Registry factory of the ``sac`` agent: :func:`make_policy` for a SAC model."""
    return make_policy(batch_size, env_kwargs, model=model, algo="sac", deterministic=deterministic)


def policy_from_model(
    batch_size: int,
    env_kwargs: Mapping[str, Any],
    *,
    network: Any,
    normalizer: ObsNormalizer | None,
    deterministic: bool = True,
) -> RLPolicy:
    """A policy factory for a model in memory (e.g. the one training): bind it with
    ``functools.partial(policy_from_model, network=model, normalizer=...)`` and give the
    partial to the benchmark as the agent.

    Args:
        batch_size: envs acted for at once.
        env_kwargs: the env arguments of the trials (checked to give the model's observation).
        network: a stable-baselines3 model (only its policy network is used).
        normalizer: the observation normalisation it was trained with, or None.
        deterministic: mean actions (default True).

    Raises:
        ModelError: the env's vector observation does not have the model's shape.
    """
    kwargs = {k: v for k, v in dict(env_kwargs).items() if k not in ("obs_mode", "render_mode")}
    env = ToolReachEnv(obs_mode="vector", **kwargs)
    try:
        size = env.observation_space.shape
    finally:
        env.close()
    if size != network.observation_space.shape:
        raise ModelError(
            f"model expects observations of shape {network.observation_space.shape}, the env gives {size}"
        )
    return RLPolicy(network, normalizer, batch_size, deterministic=deterministic)

"""Behaviour cloning from a ToolReach Minari dataset: a small MLP from vector observations to actions.

:func:`train` fits the network to a dataset's ``(observation, action)`` pairs (written by
``toolreach dataset``; by default from the episodes that meet the benchmark's success rule
only) by mean squared error, :func:`save_model` writes it to one file, and
:func:`make_policy` is the agent factory that runs it in the benchmark::

    toolreach evaluate --agent baselines.bc:make_policy --model models/bc-oracle.pt

The policy reads the 35-value vector observation (``obs_mode = "vector"``) and has no
state: the oracle it imitates waits at a stand-off point with a counter the observation
does not show, so the clone may hesitate where the oracle does not. Needs torch (the
``rl`` extra); training also needs minari (the ``data`` extra).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from toolreach_env import __version__
from toolreach_env.benchmark.agents import describe
from toolreach_env.benchmark.errors import RunError
from toolreach_env.benchmark.files import atomic_path
from toolreach_env.benchmark.progress import progress
from toolreach_env.observation import VECTOR_OBS_SIZE

__all__ = [
    "BCConfig",
    "BCModelError",
    "BCPolicy",
    "load_model",
    "make_policy",
    "save_model",
    "train",
    "transitions",
]

MODEL_FORMAT = "toolreach-bc-1"
"""The ``format`` entry of a saved model: what :func:`load_model` accepts."""


class BCModelError(RunError):
    """A model file that is missing or not a behaviour-cloning model; the message names it."""


@dataclass(frozen=True)
class BCConfig:
    """How the clone is trained.

    Attributes:
        hidden: widths of the hidden layers (ReLU); the output layer is tanh (actions in [-1, 1]).
        epochs: passes over the transitions.
        batch_size: transitions per gradient step.
        learning_rate: Adam's step size.
        seed: seeds the initial weights and the shuffling.
        successful_only: train on the episodes that meet the benchmark's success rule only.

    Raises:
        ValueError: a value out of range, naming it.
    """

    hidden: tuple[int, ...] = (256, 256)
    epochs: int = 20
    batch_size: int = 1024
    learning_rate: float = 1e-3
    seed: int = 0
    successful_only: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "hidden", tuple(self.hidden))
        for name in ("epochs", "batch_size"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise ValueError(f"{name}={value!r} is invalid: expected an integer > 0")
        if not self.hidden or any(
            isinstance(h, bool) or not isinstance(h, int) or h <= 0 for h in self.hidden
        ):
            raise ValueError(f"hidden={self.hidden!r} is invalid: expected one or more integers > 0")
        if not self.learning_rate > 0:
            raise ValueError(f"learning_rate={self.learning_rate!r} is invalid: expected a number > 0")


def transitions(dataset: Any, successful_only: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The ``(n, 35)`` observations and ``(n, 4)`` actions of a Minari dataset's episodes.

    Each step's observation is the one the action was chosen on (the episode's
    observations but the last). ``successful_only`` keeps the episodes whose metadata says
    ``success`` (the benchmark's rule, stored by ``toolreach dataset``).

    Raises:
        ValueError: no episode is left, or the observations are not the vector observation.
    """
    indices = list(dataset.episode_indices)
    if successful_only:
        metadata = dataset.storage.get_episode_metadata(indices)
        indices = [i for i, meta in zip(indices, metadata, strict=True) if bool(meta.get("success"))]
    if not indices:
        raise ValueError("the dataset has no episode to learn from (none meets the success rule?)")
    observations, actions = [], []
    for episode in dataset.iterate_episodes(indices):
        observations.append(np.asarray(episode.observations[:-1], dtype=np.float32))
        actions.append(np.asarray(episode.actions, dtype=np.float32))
    obs = np.concatenate(observations)
    if obs.shape[1:] != (VECTOR_OBS_SIZE,):
        raise ValueError(
            f"observations of shape {obs.shape[1:]}: expected the vector observation ({VECTOR_OBS_SIZE},)"
        )
    return obs, np.concatenate(actions)


def _network(hidden: tuple[int, ...], obs: np.ndarray | None = None) -> Any:
    """The MLP: inputs standardised (by ``obs``'s mean and deviation, kept as buffers), ReLU layers, tanh out."""
    import torch

    class Standardize(torch.nn.Module):
        # the vector's entries differ in scale by orders (positions / D, velocities / 20, touch)
        def __init__(self) -> None:
            super().__init__()
            mean = np.zeros(VECTOR_OBS_SIZE) if obs is None else obs.mean(axis=0)
            std = np.ones(VECTOR_OBS_SIZE) if obs is None else np.maximum(obs.std(axis=0), 1e-3)
            self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32))
            self.register_buffer("std", torch.as_tensor(std, dtype=torch.float32))

        def forward(self, x: Any) -> Any:
            return (x - self.mean) / self.std

    layers: list[Any] = [Standardize()]
    width = VECTOR_OBS_SIZE
    for size in hidden:
        layers += [torch.nn.Linear(width, size), torch.nn.ReLU()]
        width = size
    layers += [torch.nn.Linear(width, 4), torch.nn.Tanh()]
    return torch.nn.Sequential(*layers)


def train(dataset: Any, config: BCConfig | None = None, *, show_progress: bool = True) -> dict[str, Any]:
    """Fit the clone to ``dataset`` (a ``MinariDataset`` of ``toolreach dataset``), with one torch thread.

    Returns:
        The model as :func:`save_model` writes it: ``format``, ``hidden``, ``state_dict``,
        the training config, the dataset's id, the episodes and transitions used and the
        final epoch's mean loss.
    """
    import torch

    cfg = config or BCConfig()
    obs, actions = transitions(dataset, cfg.successful_only)
    # one thread: the small network gains nothing from more, and threads sharing busy cores wait on each other
    torch.set_num_threads(1)
    torch.manual_seed(cfg.seed)
    network = _network(cfg.hidden, obs)
    optimiser = torch.optim.Adam(network.parameters(), lr=cfg.learning_rate)
    x, y = torch.from_numpy(obs), torch.from_numpy(actions)
    shuffle = torch.Generator().manual_seed(cfg.seed)
    loss_value = float("nan")
    with progress(cfg.epochs, desc="behaviour cloning", unit="epoch", enabled=show_progress) as bar:
        for _ in range(cfg.epochs):
            total = 0.0
            order: Any = torch.randperm(len(x), generator=shuffle)  # torch's methods are untyped
            for rows in order.split(cfg.batch_size):
                loss: Any = torch.nn.functional.mse_loss(network(x[rows]), y[rows])
                optimiser.zero_grad()
                loss.backward()
                optimiser.step()
                total += loss.item() * len(rows)
            loss_value = total / len(x)
            bar.update(1)
    return {
        "format": MODEL_FORMAT,
        "hidden": list(cfg.hidden),
        "state_dict": network.state_dict(),
        "config": dataclasses.asdict(cfg),
        "dataset_id": str(dataset.id),
        "transitions": len(x),
        "loss": loss_value,
        "toolreach_version": __version__,
    }


def save_model(model: Mapping[str, Any], path: str | os.PathLike[str]) -> Path:
    """Write ``model`` (what :func:`train` returns) to ``path`` atomically; its folder is made."""
    import torch

    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(target) as tmp:
        torch.save(dict(model), tmp)
    return target


def load_model(path: str | os.PathLike[str]) -> Any:
    """The network saved at ``path`` (eval mode, one torch thread).

    Raises:
        BCModelError: the file is missing or is not a model :func:`save_model` wrote.
    """
    import torch

    torch.set_num_threads(1)
    model_path = Path(path)
    if not model_path.is_file():
        raise BCModelError(f"model={str(model_path)!r} does not exist")
    try:
        saved = torch.load(model_path, weights_only=True)
        if not isinstance(saved, dict) or saved.get("format") != MODEL_FORMAT:
            raise ValueError(f"no {MODEL_FORMAT!r} format entry")
        network = _network(tuple(saved["hidden"]))
        network.load_state_dict(saved["state_dict"])
    except Exception as exc:  # noqa: BLE001 - torch raises many kinds for a foreign file
        raise BCModelError(
            f"model={str(model_path)!r}: not a behaviour-cloning model of baselines.bc ({exc})"
        ) from None
    return network.eval()


class BCPolicy:
    """The clone acting for a batch of envs: ``(B, 35)`` vector observations -> ``(B, 4)`` actions."""

    obs_mode = "vector"

    def __init__(self, network: Any, batch_size: int) -> None:
        self.network = network
        self.batch_size = batch_size

    def reset(self, obs: Any) -> None:
        """Nothing to reset: the clone has no state."""

    def act(self, obs: Any) -> np.ndarray:
        """``(B, 4)`` float32 actions in [-1, 1]."""
        import torch

        with torch.no_grad():
            actions = self.network(torch.as_tensor(np.asarray(obs, dtype=np.float32)))
        result: np.ndarray = actions.numpy().astype(np.float32, copy=False)
        return result


@describe(sources=("baselines.bc",), requires_model=True, requires=("torch",), extra="rl")
def make_policy(batch_size: int, env_kwargs: Mapping[str, Any], *, model: str | os.PathLike[str]) -> BCPolicy:
    """Agent factory of the behaviour-cloning policy (``--agent baselines.bc:make_policy --model FILE``).

    Args:
        batch_size: envs acted for at once.
        env_kwargs: the trials' env arguments (the clone reads the vector observation of any).
        model: a file :func:`save_model` wrote.

    Raises:
        BCModelError: see :func:`load_model`.
    """
    return BCPolicy(load_model(model), batch_size)

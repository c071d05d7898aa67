"""The algorithms the RL baselines train: name -> stable-baselines3 class, one YAML each.

Adding an algorithm is one line in :data:`ALGOS` and one file ``hyperparams/<name>.yml``.
An off-policy algorithm may also be trained with sbx, stable-baselines3's JAX port of it
(:data:`SBX_ALGOS`, the training key ``impl: sbx``): the same hyperparameters, run
directory, checkpoints and resume, and a model file the same agent loads.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from types import MappingProxyType
from typing import Any

__all__ = ["ALGOS", "HYPERPARAMS_DIR", "IMPLS", "SBX_ALGOS", "algo_class", "hyperparams_path"]

ALGOS = MappingProxyType({"ppo": "stable_baselines3:PPO", "sac": "stable_baselines3:SAC"})
"""Algorithm name -> ``"module:Class"`` of its stable-baselines3 implementation."""
SBX_ALGOS = MappingProxyType({"sac": "sbx:SAC", "tqc": "sbx:TQC"})
"""Algorithm name -> ``"module:Class"`` of its sbx (JAX) implementation (the ``sbx-rl`` package)."""
IMPLS = ("sb3", "sbx")
"""The implementations an algorithm may be trained with: stable-baselines3 (torch), or sbx (JAX)."""
HYPERPARAMS_DIR = Path(__file__).with_name("hyperparams")
"""Where the committed hyperparameter files live, one ``<name>.yml`` per algorithm."""


def algo_class(algo: str, impl: str = "sb3") -> Any:
    """The class of ``algo`` in implementation ``impl`` (one of :data:`IMPLS`), imported now.

    Raises:
        ValueError: ``algo`` is not one of :data:`ALGOS`, or has no ``impl`` implementation.
    """
    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}: use one of {', '.join(ALGOS)}")
    if impl not in IMPLS:
        raise ValueError(f"impl={impl!r} is invalid: expected one of {', '.join(IMPLS)}")
    targets = ALGOS if impl == "sb3" else SBX_ALGOS
    if algo not in targets:
        with_sbx = [name for name in ALGOS if name in SBX_ALGOS]
        raise ValueError(f"impl=sbx has no {algo.upper()}: use it with {', '.join(with_sbx)}, or impl=sb3")
    module, _, name = targets[algo].partition(":")
    try:
        return getattr(importlib.import_module(module), name)
    except ModuleNotFoundError as exc:
        if impl != "sbx" or exc.name not in ("sbx", "jax", "flax", "optax"):
            raise
        raise ValueError(
            f"impl=sbx needs the sbx-rl package (and JAX): {exc.name} is not installed"
        ) from None


def hyperparams_path(algo: str) -> Path:
    """The committed hyperparameter file of ``algo``: ``hyperparams/<algo>.yml``."""
    return HYPERPARAMS_DIR / f"{algo}.yml"

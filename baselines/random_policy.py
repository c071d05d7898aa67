"""The ``random`` baseline: uniform actions in [-1, 1], one random stream per trial."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["RandomPolicy", "make_policy"]


class RandomPolicy:
    """Uniform random joint velocities.

    Each trial of the batch draws from its own generator, seeded through :meth:`seed` (the
    runner passes one seed per trial), so a trial's actions do not depend on its batch.

    Args:
        batch_size: number of envs acted for at once.
        seed: seed of the streams until :meth:`seed` is called.
    """

    obs_mode = "dict"

    def __init__(self, batch_size: int, seed: int = 0) -> None:
        if batch_size <= 0:
            raise ValueError(f"batch_size must be > 0, got {batch_size}")
        self.batch_size = batch_size
        self.seed([seed * 1_000_003 + i for i in range(batch_size)])

    def seed(self, seeds: Sequence[int]) -> None:
        """One generator per trial, from ``seeds`` (length ``batch_size``)."""
        if len(seeds) != self.batch_size:
            raise ValueError(f"expected {self.batch_size} seeds, got {len(seeds)}")
        self._rngs = [np.random.default_rng([int(s), 0x7A11D0]) for s in seeds]

    def reset(self, obs: Any) -> None:
        """Nothing to reset: the policy has no state besides its generators."""

    def act(self, obs: Any) -> np.ndarray:
        """``(B, 4)`` uniform actions in [-1, 1]."""
        return np.stack([rng.uniform(-1.0, 1.0, size=4) for rng in self._rngs]).astype(np.float32)


def make_policy(batch_size: int, env_kwargs: Mapping[str, Any], seed: int = 0) -> RandomPolicy:
    """Registry factory of the ``random`` agent (``env_kwargs`` is not needed)."""
    return RandomPolicy(batch_size, seed=seed)

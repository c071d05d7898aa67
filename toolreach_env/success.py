"""One meaning of success: the benchmark's rule for an episode, and the envs' running form of it.

An episode (a benchmark trial) is a success when the tool was grasped and the tip-ball
distance averaged over its last :data:`FINAL_WINDOW` steps (all of them if it is shorter) is
below :data:`~toolreach_env.conditions.SUCCESS_DISTANCE` (100 px). The benchmark scores its
trials with :func:`final_error` and :func:`episode_success`; the envs report the same rule in
``info["is_success"]`` on every step, as the success of the episode if it ended there
(:class:`RunningSuccess`, :class:`RunningSuccessBatch`), so the value at an episode's last
step, wherever a ``TimeLimit`` cuts it, is the benchmark's success of that episode: the one
stable-baselines3's ``Monitor`` and ``EvalCallback`` and rl-zoo3 read.

The running form keeps the window's sum up to date (one subtraction and one addition per
step) and decides by it unless the mean is within 10^-6 px of the threshold,
where it computes :func:`final_error` on the window itself: the answer is always the one
:func:`final_error` gives, at a constant cost per step.
"""

from __future__ import annotations

import math

import numpy as np

from toolreach_env.conditions import SUCCESS_DISTANCE

__all__ = ["FINAL_WINDOW", "RunningSuccess", "RunningSuccessBatch", "episode_success", "final_error"]

FINAL_WINDOW = 300
"""Steps at the end of an episode over which the tip-ball distance is averaged (the protocol's default)."""
_EXACT_MARGIN = 1e-6
"""px: a running mean this close to the threshold is recomputed from the window. The running sum
is recomputed exactly (``math.fsum``) each time the window fills anew, so its rounding error is
at most 2 x FINAL_WINDOW roundings of a sum of 300 distances: with distances under 10^5 px
(an arena 50 times the default's), under 1e-8 px on the mean, a hundredth of the margin."""


def final_error(tip_to_ball: np.ndarray, final_window: int = FINAL_WINDOW) -> float:
    """The mean tip-ball distance (px) over the last ``final_window`` steps of a 1-D per-step array."""
    window = tip_to_ball[-min(final_window, tip_to_ball.size) :]
    return float(window.mean())


def episode_success(picked: bool, error: float, success_distance: float = SUCCESS_DISTANCE) -> bool:
    """The rule: the tool was grasped and the final-window error (px) is below ``success_distance``."""
    return picked and error < success_distance


class RunningSuccess:
    """The success of one episode so far, step by step (what ``ToolReachEnv`` reports as ``is_success``).

    :meth:`update` after step ``t`` returns :func:`episode_success` of the first ``t`` steps,
    bit for bit what the benchmark's metrics give for a trial of ``t`` steps.
    """

    __slots__ = ("_count", "_picked", "_sum", "_window")

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Start a new episode (no step yet)."""
        self._window = [0.0] * FINAL_WINDOW
        self._sum = 0.0
        self._count = 0
        self._picked = False

    def update(self, tip_to_ball: float, grasped: bool) -> bool:
        """Add one step's ``info["tip_to_ball"]`` (px) and ``info["grasped"]``; the episode's success so far."""
        window, slot = self._window, self._count % FINAL_WINDOW
        # an unfilled slot holds 0.0, and s - 0.0 is s: the same arithmetic before and after the window fills
        self._sum = self._sum - window[slot] + tip_to_ball
        window[slot] = tip_to_ball
        self._count += 1
        if slot == FINAL_WINDOW - 1:  # the window has just been filled anew: the sum's drift ends here
            self._sum = math.fsum(window)
        self._picked = self._picked or grasped
        if not self._picked:
            return False
        mean = self._sum / min(self._count, FINAL_WINDOW)
        if abs(mean - SUCCESS_DISTANCE) > _EXACT_MARGIN:
            return mean < SUCCESS_DISTANCE
        return episode_success(True, final_error(np.array(self._chronological())))

    def _chronological(self) -> list[float]:
        """The window's distances, oldest first."""
        if self._count < FINAL_WINDOW:
            return self._window[: self._count]
        slot = self._count % FINAL_WINDOW
        return self._window[slot:] + self._window[:slot]


class RunningSuccessBatch:
    """:class:`RunningSuccess` for ``n`` episodes stepped together (the batched env's ``is_success``).

    The same arithmetic per sub-env, so each value is bit for bit the single env's.

    Attributes:
        value: ``(n,)`` bool, each sub-env's success so far (False after :meth:`reset`).
    """

    def __init__(self, n: int) -> None:
        self._window = np.zeros((FINAL_WINDOW, n))
        self._sum = np.zeros(n)
        self._count = np.zeros(n, dtype=np.int64)
        self._picked = np.zeros(n, dtype=bool)
        self._columns = np.arange(n)
        self.value = np.zeros(n, dtype=bool)

    def reset(self, index: int) -> None:
        """Start a new episode in sub-env ``index``."""
        self._window[:, index] = 0.0
        self._sum[index] = 0.0
        self._count[index] = 0
        self._picked[index] = False
        self.value[index] = False

    def update(self, tip_to_ball: np.ndarray, grasped: np.ndarray) -> np.ndarray:
        """Add one step of every sub-env (``(n,)`` px and grasp flags); a copy of the new :attr:`value`."""
        slots = self._count % FINAL_WINDOW
        self._sum = self._sum - self._window[slots, self._columns] + tip_to_ball
        self._window[slots, self._columns] = tip_to_ball
        self._count += 1
        for i in np.flatnonzero(slots == FINAL_WINDOW - 1).tolist():
            self._sum[i] = math.fsum(self._window[:, i].tolist())
        self._picked |= grasped
        mean = self._sum / np.minimum(self._count, FINAL_WINDOW)
        value = self._picked & (mean < SUCCESS_DISTANCE)
        near = self._picked & (np.abs(mean - SUCCESS_DISTANCE) <= _EXACT_MARGIN)
        for i in np.flatnonzero(near).tolist():
            value[i] = episode_success(True, final_error(self._chronological(i)))
        self.value = value
        copy: np.ndarray = value.copy()
        return copy

    def _chronological(self, index: int) -> np.ndarray:
        """Sub-env ``index``'s window of distances, oldest first."""
        count, column = int(self._count[index]), self._window[:, index]
        slot = count % FINAL_WINDOW
        oldest_first: np.ndarray = (
            column[:count].copy() if count < FINAL_WINDOW else np.concatenate([column[slot:], column[:slot]])
        )
        return oldest_first

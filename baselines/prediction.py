"""Where a free body will be: constant velocity with elastic bounces off the arena's walls.

The env keeps the free tool and ball at their nominal speed and bounces them elastically off
the four walls (:mod:`toolreach_env.physics`), so a body's future position is its straight-line
position folded back into the interval its reference point may occupy on each axis: the
reflection of a bounce is a fold of the unfolded line. Positions are px, velocities px/step,
times env steps.
"""

from __future__ import annotations

import numpy as np

__all__ = ["fold", "predict_positions", "tool_bounds"]


def fold(x: np.ndarray, low: np.ndarray | float, high: np.ndarray | float) -> np.ndarray:
    """``x`` reflected into ``[low, high]`` as a point bouncing between the two walls would be.

    All arrays broadcast together; an interval of zero width maps everything to ``low``.
    """
    width = np.maximum(high - low, 1e-9)
    y = np.mod(x - low, 2.0 * width)
    folded: np.ndarray = low + np.where(y > width, 2.0 * width - y, y)
    return folded


def predict_positions(
    position: np.ndarray, velocity: np.ndarray, times: np.ndarray, low: np.ndarray, high: np.ndarray
) -> np.ndarray:
    """``(B, T, 2)`` positions after ``times`` ``(T,)`` or ``(B, T)`` steps.

    ``position`` and ``velocity`` are ``(B, 2)``; ``low`` and ``high`` ``(B, 2)`` bound the
    reference point on each axis (a static body, velocity 0, stays where it is).
    """
    t = np.broadcast_to(np.asarray(times, dtype=np.float64), (position.shape[0], np.shape(times)[-1]))
    straight = position[:, None, :] + velocity[:, None, :] * t[..., None]
    return fold(straight, low[:, None, :], high[:, None, :])


def tool_bounds(
    tool_axis: np.ndarray, half_width: float, radius: float = 2.0
) -> tuple[np.ndarray, np.ndarray]:
    """``(B, 2)`` low and high bounds of a free tool's origin on each axis.

    ``tool_axis`` ``(B, 2)`` is tip minus origin (fixed: the tool never spins); the segment,
    widened by its collision ``radius``, stays inside ``[-half_width, half_width]``.
    """
    low = -half_width + radius - np.minimum(tool_axis, 0.0)
    high = half_width - radius - np.maximum(tool_axis, 0.0)
    return low, high

"""The observation: its flat layout, sensor noise, the dict of arrays and the 35-value vector.

An observation is 27 values in the layout of the scene state (:mod:`toolreach_env.physics`:
:data:`~toolreach_env.physics.ANGLES` ... :data:`~toolreach_env.physics.BALL_VELOCITY`, the
angles and angular velocities made relative, joint by joint) followed by :data:`TOUCH`: the
flat observation, in float32. The batched env builds it as an ``(n, 27)`` array
(:func:`flat_observations`), takes the dict's arrays as views of it (:func:`observation_dict`)
and computes the vector in NumPy calls (:func:`vector_from_flat`). The single env builds it
every step as floats (:func:`flat_observation`) and packs them into float32 once
(:func:`dict_observation`, :func:`vector_of_values`): fewer NumPy calls, the same bits (the
packing rounds as NumPy's cast, and the arithmetic is NumPy's float32 arithmetic;
``tests/test_env_observation.py`` checks both paths against each other).
"""

from __future__ import annotations

import functools
import math
import operator
import struct
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from gymnasium import spaces

from toolreach_env.conditions import MAX_SPEED
from toolreach_env.physics import (
    ANGLES,
    BALL,
    BALL_VELOCITY,
    HAND,
    LINK_ENDS,
    SPINS,
    TOOL_ORIGIN,
    TOOL_POINTS,
    TOOL_TIP,
    TOOL_VELOCITY,
)
from toolreach_env.planar import wrap_angle

if TYPE_CHECKING:
    from toolreach_env.config import EnvConfig

__all__ = [
    "DIFFERENCE_NOISE_FACTOR",
    "FLAT_SIZE",
    "TOUCH",
    "VECTOR_OBS_LAYOUT",
    "VECTOR_OBS_SIZE",
    "add_sensor_noise",
    "dict_observation",
    "flat_observation",
    "flat_observations",
    "observation_dict",
    "observation_space",
    "vector_from_flat",
    "vector_observation",
    "vector_of_values",
]

DIFFERENCE_NOISE_FACTOR = math.sqrt(2.0)
"""A velocity's noise std over its reading's: a one-step difference of two independently noised readings."""
TOUCH = slice(26, 27)
"""1 once the tool is grasped, else 0 (after the scene state's 26 values)."""
FLAT_SIZE = 27
_AS_OBSERVED = slice(LINK_ENDS.start, BALL_VELOCITY.stop)
"""The state's values the observation holds as they are: link ends to ball velocity."""
_SEEN_ARM_AND_TOOL = slice(LINK_ENDS.start, TOOL_POINTS.stop)
"""Link ends and tool points: one draw of vision noise (the ball gets the next one)."""

VECTOR_OBS_SIZE = 35
VECTOR_OBS_LAYOUT = (
    ("sin joint_angles", 4),
    ("cos joint_angles", 4),
    ("joint_velocities / max_joint_speed", 4),
    ("link_positions / D", 8),
    ("tool (origin, tip) / D", 4),
    ("ball / D", 2),
    ("tool_velocity / 20", 2),
    ("ball_velocity / 20", 2),
    ("(tool origin - hand) / D", 2),
    ("(ball - tool tip) / D", 2),
    ("touch", 1),
)
_SPEED_SCALE = MAX_SPEED  # px/step


_DICT_KEYS = (
    "joint_angles",
    "joint_velocities",
    "link_positions",
    "tool",
    "tool_velocity",
    "ball",
    "ball_velocity",
    "touch",
)
"""The dict observation's keys, in the flat layout's order."""


def _indices(*slices: slice) -> np.ndarray:
    return np.concatenate([np.arange(s.start, s.stop) for s in slices])


_NUMERATORS = _indices(SPINS, LINK_ENDS, TOOL_POINTS, BALL, TOOL_VELOCITY, BALL_VELOCITY, TOOL_ORIGIN, BALL)
"""The flat values of the vector's entries 8 to 33, before the division by their scale: 22 scaled
values, then the minuends of the differences tool origin - hand and ball - tool tip."""
_DIFFERENCES = slice(22, 26)
_FROM = _indices(HAND, TOOL_TIP)
"""The subtrahends of the differences."""


def flat_observation(state: Sequence[float], grasped: bool) -> list[float]:
    """The 27 observed values of a scene's 26-float ``state`` (before noise), as floats.

    Joint angles are the links' angles relative to the previous link (the first to the x
    axis), wrapped to [-pi, pi); joint velocities likewise relative; the rest as in ``state``.
    """
    a0, a1, a2, a3 = state[ANGLES]
    w0, w1, w2, w3 = state[SPINS]
    return [
        wrap_angle(a0),
        wrap_angle(a1 - a0),
        wrap_angle(a2 - a1),
        wrap_angle(a3 - a2),
        w0,
        w1 - w0,
        w2 - w1,
        w3 - w2,
        *state[_AS_OBSERVED],
        1.0 if grasped else 0.0,
    ]


def flat_observations(states: np.ndarray, grasped: np.ndarray) -> np.ndarray:
    """:func:`flat_observation` of a batch: ``(n, 26)`` scene states -> ``(n, 27)`` float64, the same values."""
    flat = np.empty((len(states), FLAT_SIZE))
    a, w = states[:, ANGLES], states[:, SPINS]
    joint_angles, joint_velocities = flat[:, ANGLES], flat[:, SPINS]
    joint_angles[:, 0] = wrap_angle(a[:, 0])
    joint_angles[:, 1:] = wrap_angle(a[:, 1:] - a[:, :-1])
    joint_velocities[:, 0] = w[:, 0]
    joint_velocities[:, 1:] = w[:, 1:] - w[:, :-1]
    flat[:, _AS_OBSERVED] = states[:, _AS_OBSERVED]
    flat[:, TOUCH.start] = grasped
    return flat


def add_sensor_noise(
    values: np.ndarray,
    rng: np.random.Generator,
    vision_noise_std: float,
    proprio_noise_std: float,
    noisy_velocities: bool = False,
) -> None:
    """Add Gaussian noise in place to one flat float64 observation ``(27,)``.

    Joint angles get ``proprio_noise_std`` (rad); link ends, tool and ball ``vision_noise_std``
    (px), drawn in this order from ``rng``. Touch stays exact, and so do the velocities
    unless ``noisy_velocities`` (the env's ``velocity_noise="finite_difference"``): then,
    after those draws (one generator: later steps' position noise differs from the draws
    without it, while the world and each draw's distribution stay the same), the joint
    velocities get ``sqrt(2) proprio_noise_std`` (rad/step) and the tool's and the ball's
    velocities ``sqrt(2) vision_noise_std`` (px/step), in this order: the std of a one-step
    difference of two readings with independent noise, the estimate an agent could make
    from the noised angles and positions alone.
    """
    if proprio_noise_std > 0.0:
        values[ANGLES] += rng.normal(0.0, proprio_noise_std, size=4)
    if vision_noise_std > 0.0:
        values[_SEEN_ARM_AND_TOOL] += rng.normal(0.0, vision_noise_std, size=12)
        values[BALL] += rng.normal(0.0, vision_noise_std, size=2)
    if noisy_velocities:
        _add_velocity_noise(values, rng, vision_noise_std, proprio_noise_std)


def _add_velocity_noise(
    values: np.ndarray, rng: np.random.Generator, vision_noise_std: float, proprio_noise_std: float
) -> None:
    """The velocities' part of :func:`add_sensor_noise`."""
    if proprio_noise_std > 0.0:
        values[SPINS] += rng.normal(0.0, DIFFERENCE_NOISE_FACTOR * proprio_noise_std, size=4)
    if vision_noise_std > 0.0:
        std = DIFFERENCE_NOISE_FACTOR * vision_noise_std
        values[TOOL_VELOCITY] += rng.normal(0.0, std, size=2)
        values[BALL_VELOCITY] += rng.normal(0.0, std, size=2)


def observation_dict(flat: np.ndarray) -> dict[str, np.ndarray]:
    """The dict observation: views of a float32 ``(..., 27)`` flat observation."""
    if flat.ndim == 1:  # one observation (every env step): plain slices, the cheapest views
        return {
            "joint_angles": flat[ANGLES],
            "joint_velocities": flat[SPINS],
            "link_positions": flat[LINK_ENDS].reshape(4, 2),
            "tool": flat[TOOL_POINTS].reshape(2, 2),
            "tool_velocity": flat[TOOL_VELOCITY],
            "ball": flat[BALL],
            "ball_velocity": flat[BALL_VELOCITY],
            "touch": flat[TOUCH],
        }
    lead = flat.shape[:-1]
    return {
        "joint_angles": flat[..., ANGLES],
        "joint_velocities": flat[..., SPINS],
        "link_positions": flat[..., LINK_ENDS].reshape(*lead, 4, 2),
        "tool": flat[..., TOOL_POINTS].reshape(*lead, 2, 2),
        "tool_velocity": flat[..., TOOL_VELOCITY],
        "ball": flat[..., BALL],
        "ball_velocity": flat[..., BALL_VELOCITY],
        "touch": flat[..., TOUCH],
    }


@functools.lru_cache(maxsize=64)
def _divisors(half_width: float, max_joint_speed: float, dtype: np.dtype[Any]) -> np.ndarray:
    """Divisors of the values at ``_NUMERATORS`` in ``dtype``: what an array of it divided by each Python float uses."""
    divisors = np.array(
        [max_joint_speed] * 4 + [half_width] * 14 + [_SPEED_SCALE] * 4 + [half_width] * 4, dtype=dtype
    )
    divisors.flags.writeable = False
    return divisors


def vector_from_flat(flat: np.ndarray, half_width: float, max_joint_speed: float) -> np.ndarray:
    """The 35-value vector observation (float32, clipped to [-1, 1]) of ``(..., 27)`` flat ones.

    ``half_width`` (px) is the arena half-width D; the layout is :data:`VECTOR_OBS_LAYOUT`.
    The arithmetic is in ``flat``'s dtype (float32 for the env's observations) and cast to
    float32 at the end, value by value as on the dict's arrays.
    """
    if flat.shape == _ONE_FLAT and flat.dtype == _FLOAT32:  # one observation: the same bits, faster
        try:
            return _vector_of_values(flat.tolist(), half_width, max_joint_speed)
        except OverflowError:  # a difference beyond float32's range: NumPy's arithmetic makes it inf
            pass
    return _vector_from_arrays(flat, half_width, max_joint_speed)


def _vector_from_arrays(flat: np.ndarray, half_width: float, max_joint_speed: float) -> np.ndarray:
    """:func:`vector_from_flat` in NumPy calls, for any leading shape and dtype."""
    out = np.empty((*flat.shape[:-1], VECTOR_OBS_SIZE), dtype=flat.dtype)
    ja = flat[..., ANGLES]
    np.sin(ja, out=out[..., 0:4])
    np.cos(ja, out=out[..., 4:8])
    numerators = flat[..., _NUMERATORS]
    numerators[..., _DIFFERENCES] -= flat[..., _FROM]
    np.divide(numerators, _divisors(half_width, max_joint_speed, flat.dtype), out=out[..., 8:34])
    out[..., 34] = flat[..., TOUCH.start]
    np.maximum(out, -1.0, out=out)
    np.minimum(out, 1.0, out=out)
    return out.astype(np.float32, copy=False)


def vector_observation(obs: dict[str, Any], half_width: float, max_joint_speed: float) -> np.ndarray:
    """Flatten a dict observation into 35 float32 values clipped to [-1, 1].

    ``D`` is the arena half-width; the layout is :data:`VECTOR_OBS_LAYOUT`. Works on a single
    observation or on a batch (a leading axis on every array), its arrays of one dtype.
    """
    lead = np.shape(obs["joint_angles"])[:-1]
    flat = np.concatenate([np.reshape(obs[key], (*lead, -1)) for key in _DICT_KEYS], axis=-1)
    return vector_from_flat(flat, half_width, max_joint_speed)


# ---------------------------------------------------------------- one observation, every env step
# The single env's path, from the floats of :func:`flat_observation`: ``struct`` packs them into
# float32 with C's double-to-float cast, NumPy's ``astype``, so they are the bits of
# ``np.array(values, np.float32)``; what follows repeats the functions above in fewer NumPy calls.
_FLAT_FLOAT32 = struct.Struct(f"{FLAT_SIZE}f")
_RECORD = np.dtype(
    {
        "names": list(_DICT_KEYS),
        "formats": [
            (np.float32, (4,)),
            (np.float32, (4,)),
            (np.float32, (4, 2)),
            (np.float32, (2, 2)),
            (np.float32, (2,)),
            (np.float32, (2,)),
            (np.float32, (2,)),
            (np.float32, (1,)),
        ],
        "offsets": [
            4 * part.start
            for part in (ANGLES, SPINS, LINK_ENDS, TOOL_POINTS, TOOL_VELOCITY, BALL, BALL_VELOCITY, TOUCH)
        ],
        "itemsize": 4 * FLAT_SIZE,
    }
)
"""A flat float32 observation as one record whose fields are the dict's arrays."""
_FLOAT32 = np.dtype(np.float32)
_ONE_FLAT = (FLAT_SIZE,)
_ANGLES_FLOAT32 = struct.Struct("4f")
_DIFFERENCE_ENDS = struct.Struct("8f")
_QUOTIENTS = struct.Struct(f"{VECTOR_OBS_SIZE - 8}f")
_HAND_TO_TIP = slice(HAND.start, TOOL_TIP.stop)
"""Hand, tool origin and tool tip: adjacent in the layout, read in one slice."""
_SCALED = operator.itemgetter(*_NUMERATORS[: _DIFFERENCES.start].tolist())
"""The 22 values of a flat list that the vector scales, in its order."""


def _frozen(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


_MINUS_ONE, _ONE = _frozen(np.array(-1.0, _FLOAT32)), _frozen(np.array(1.0, _FLOAT32))
"""The clip's bounds as float32 arrays: the same comparisons as with Python floats, cheaper for NumPy."""


def dict_observation(values: Sequence[float]) -> dict[str, np.ndarray]:
    """The dict observation of one step's 27 flat values (floats): ``observation_dict(np.array(values, np.float32))``.

    The same float32 arrays (values, shapes, fresh memory every call), made as the fields of
    one record: a field is a cheaper view than a slice. (The keys are written out: a literal
    is cheaper than building the dict from ``_DICT_KEYS``.)
    """
    try:
        memory = bytearray(_FLAT_FLOAT32.pack(*values))
    except OverflowError:  # struct refuses a finite double beyond float32's range, NumPy makes it inf
        memory = bytearray(np.array(values, dtype=np.float32).tobytes())
    record = np.ndarray((), _RECORD, memory)
    return {
        "joint_angles": record["joint_angles"],
        "joint_velocities": record["joint_velocities"],
        "link_positions": record["link_positions"],
        "tool": record["tool"],
        "tool_velocity": record["tool_velocity"],
        "ball": record["ball"],
        "ball_velocity": record["ball_velocity"],
        "touch": record["touch"],
    }


def vector_of_values(values: Sequence[float], half_width: float, max_joint_speed: float) -> np.ndarray:
    """The vector observation of one step's 27 flat values (floats): ``vector_from_flat(np.array(values, np.float32), ...)``."""
    try:
        return _vector_of_values(values, half_width, max_joint_speed)
    except OverflowError:  # a value or difference beyond float32's range: NumPy's arithmetic makes it inf
        return _vector_from_arrays(np.array(values, dtype=np.float32), half_width, max_joint_speed)


@functools.lru_cache(maxsize=64)
def _one_divisors(half_width: float, max_joint_speed: float) -> np.ndarray:
    """:func:`_divisors` in float32, then 1 for touch: the divisors of one vector's values 8 to 34."""
    return _frozen(np.append(_divisors(half_width, max_joint_speed, _FLOAT32), np.float32(1.0)))


def _vector_of_values(values: Sequence[float], half_width: float, max_joint_speed: float) -> np.ndarray:
    """:func:`vector_from_flat`'s arithmetic on one observation's floats, each value first rounded to float32.

    The values are packed into the result as float32, the numerators gathered in Python and
    the two differences taken between float32 values as floats: their rounding to float32 is
    the float32 difference, NumPy's (53 bits >= 2 x 24 + 2). sin, cos, the division (touch
    by 1) and the clip are NumPy's float32 calls. Raises ``OverflowError`` for a value beyond
    float32's range.
    """
    out = np.empty(VECTOR_OBS_SIZE, _FLOAT32)
    # an ndarray is a writable buffer (NumPy's type stubs do not say so)
    _ANGLES_FLOAT32.pack_into(out, 0, *values[ANGLES])  # type: ignore[arg-type]
    angles = out[0:4]
    np.cos(angles, out=out[4:8])
    np.sin(angles, out=angles)
    hx, hy, ox, oy, tx, ty = values[_HAND_TO_TIP]
    bx, by = values[BALL]
    hx, hy, ox, oy, tx, ty, bx, by = _DIFFERENCE_ENDS.unpack(
        _DIFFERENCE_ENDS.pack(hx, hy, ox, oy, tx, ty, bx, by)
    )
    numerators = (*_SCALED(values), ox - hx, oy - hy, bx - tx, by - ty, values[TOUCH.start])
    _QUOTIENTS.pack_into(out, 8 * 4, *numerators)  # type: ignore[arg-type]
    quotients = out[8:]
    np.divide(quotients, _one_divisors(half_width, max_joint_speed), out=quotients)
    np.maximum(out, _MINUS_ONE, out=out)
    np.minimum(out, _ONE, out=out)
    return out


def observation_space(config: EnvConfig) -> spaces.Space[Any]:
    """The observation space of ``config.obs_mode``: the dict of float32 boxes, or the vector's box.

    The dict's bounds leave room for the noise (10 standard deviations) and for the fastest
    motions: a held tool's origin moves with the arm.
    """
    if config.obs_mode == "vector":
        return spaces.Box(-1.0, 1.0, (VECTOR_OBS_SIZE,), np.float32)
    lim = config.half_width + 10.0 * max(config.vision_noise_std, 1.0) + config.tool_length
    vmax = 2.0 * MAX_SPEED + 8.0 * config.max_joint_speed * (np.sum(config.link_lengths) + config.tool_length)
    wmax = max(1.0, 10.0 * config.max_joint_speed)
    ball_vmax = 2 * MAX_SPEED
    if config.velocity_noise == "finite_difference":  # room for the velocities' noise too
        vmax += 10.0 * DIFFERENCE_NOISE_FACTOR * config.vision_noise_std
        ball_vmax += 10.0 * DIFFERENCE_NOISE_FACTOR * config.vision_noise_std
        wmax += 10.0 * DIFFERENCE_NOISE_FACTOR * config.proprio_noise_std
    angle = math.pi + 10 * max(config.proprio_noise_std, 0.1)

    def box(high: float, shape: tuple[int, ...], low: float | None = None) -> spaces.Box:
        return spaces.Box(-high if low is None else low, high, shape, np.float32)

    return spaces.Dict(
        {
            "joint_angles": box(angle, (4,)),
            "joint_velocities": box(wmax, (4,)),
            "link_positions": box(lim, (4, 2)),
            "tool": box(lim, (2, 2)),
            "tool_velocity": box(vmax, (2,)),
            "ball": box(lim, (2,)),
            "ball_velocity": box(ball_vmax, (2,)),
            "touch": box(1.0, (1,), low=0.0),
        }
    )

"""One step's observation built from floats (the single env's path) is the batched NumPy path's, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from toolreach_env import ToolReachEnv
from toolreach_env.observation import (
    FLAT_SIZE,
    dict_observation,
    observation_dict,
    vector_from_flat,
    vector_of_values,
)

# values where rounding, clipping or float32's range decide the result
EDGES = [0.0, -0.0, 1.0, -1.0, 650.0, -650.0, 649.99999, 650.0000001, 0.05, -0.05, 0.05 * (1 + 1e-7)]
EDGES += [20.0, -20.0, 1300.0, -1300.0, 1e-40, -1e-45, 3.4e38, -3.5e38, 1e300, np.inf, -np.inf, np.nan]


def _flat_values(rng: np.random.Generator, kind: int) -> list[float]:
    """27 floats: env-like values, wide magnitudes, or edge values mixed in."""
    if kind == 0:
        values = np.concatenate(
            [
                rng.uniform(-np.pi, np.pi, 4),
                rng.uniform(-0.06, 0.06, 4),
                rng.uniform(-700.0, 700.0, 16),
                rng.uniform(-30.0, 30.0, 2),
                [float(rng.integers(2))],
            ]
        )
    elif kind == 1:
        values = rng.normal(0.0, 1.0, FLAT_SIZE) * 10.0 ** rng.integers(-4, 5, FLAT_SIZE)
    else:
        values = rng.uniform(-800.0, 800.0, FLAT_SIZE)
        at = rng.integers(0, FLAT_SIZE, 1 + kind)
        values[at] = rng.choice(np.array(EDGES), len(at))
    return values.tolist()


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # overflow and NaN in the NumPy path, on purpose
@pytest.mark.parametrize(("half_width", "max_joint_speed"), [(650.0, 0.05), (700.0, 0.3), (750.5, 0.013)])
def test_one_observation_from_floats_has_the_bits_of_the_batched_path(
    half_width: float, max_joint_speed: float
) -> None:
    rng = np.random.default_rng(7)
    for k in range(3000):
        values = _flat_values(rng, k % 5)
        batch = np.array([values], dtype=np.float32)
        expected_dict = {key: part[0] for key, part in observation_dict(batch).items()}
        expected_vector = vector_from_flat(batch, half_width, max_joint_speed)[0]
        got = dict_observation(values)
        assert list(got) == list(expected_dict)
        for key, array in got.items():
            assert array.dtype == np.float32 and array.shape == expected_dict[key].shape
            assert array.tobytes() == expected_dict[key].tobytes(), (key, values)
        for vector in (
            vector_of_values(values, half_width, max_joint_speed),
            vector_from_flat(batch[0], half_width, max_joint_speed),
        ):
            assert vector.dtype == np.float32 and vector.shape == (35,)
            assert vector.tobytes() == expected_vector.tobytes(), values


def _arrays(obs: dict[str, np.ndarray] | np.ndarray) -> list[np.ndarray]:
    return list(obs.values()) if isinstance(obs, dict) else [obs]


@pytest.mark.parametrize("obs_mode", ["dict", "vector"])
def test_each_step_returns_fresh_writable_arrays(obs_mode: str) -> None:
    env = ToolReachEnv(obs_mode=obs_mode)
    first, _ = env.reset(seed=0)
    kept = [np.copy(a) for a in _arrays(first)]
    second, *_ = env.step(np.full(4, 0.5, dtype=np.float32))
    for a in _arrays(first):
        assert a.flags.writeable and a.flags.c_contiguous and a.dtype == np.float32
        for b in _arrays(second):
            assert not np.shares_memory(a, b)
    for a in _arrays(second):
        a[...] = 7.0  # a user may write into an observation: the kept one stays as it was
    for a, b in zip(_arrays(first), kept, strict=True):
        assert a.tobytes() == b.tobytes()

"""Potential dynamics: the gathered form against the paper's linear one, ``f_m = lambda K_m x``."""

from __future__ import annotations

import numpy as np
import pytest

from aif_agent import intentions as I
from aif_agent.kinematics import wrap_angle

MAPS = [I.K_LEVEL4, I.K_LEVEL4_INT, I.K_LEVEL5_EXT, I.K_LEVEL5_INT]


def _reference(mu, k_m, lam, angle_dims, mu1=None):
    """Explicit loops over ``f_m(x)_e = lambda sum_j K_m[e, j] (x_j - x_e)`` (angles wrapped)
    plus, with ``mu1``, the targets' own motion for the pursuing rows."""
    b, n_lvl, n_ent, n_dim = mu.shape
    out = np.zeros((b, k_m.shape[0], n_lvl, n_ent, n_dim))
    for m in range(k_m.shape[0]):
        for e in range(n_ent):
            for j in range(n_ent):
                diff = mu[:, :, j] - mu[:, :, e]
                for k in angle_dims:
                    diff[..., k] = wrap_angle(diff[..., k])
                out[:, m, :, e] += lam * k_m[m, e, j] * diff
                if mu1 is not None and j != e:
                    out[:, m, :, e] += k_m[m, e, j] * mu1[:, :, j]
    return out


@pytest.mark.parametrize("k_m", MAPS)
@pytest.mark.parametrize("with_velocity", [False, True])
def test_potential_dynamics_are_the_linear_map_of_each_intention(k_m, with_velocity):
    rng = np.random.default_rng(11)
    mu = rng.uniform(-1.5, 1.5, size=(6, 2, 3, 3))  # angles beyond the wrap included
    mu1 = rng.normal(size=mu.shape) if with_velocity else None
    got = I.potential_dynamics(mu, k_m, 0.3, (2,), mu1)
    np.testing.assert_allclose(got, _reference(mu, k_m, 0.3, (2,), mu1), rtol=0, atol=1e-14)


def test_only_the_pursuing_entities_move_under_an_intention():
    mu = np.random.default_rng(2).normal(size=(4, 1, 3, 3))
    f = I.potential_dynamics(mu, I.K_LEVEL4, 1.0, (2,))
    assert np.all(f[:, I.STAY] == 0.0)  # stay: nothing moves
    assert np.all(f[:, I.TOOL, :, [I.TOOL_E, I.BALL_E]] == 0.0)  # reach tool moves the arm only
    np.testing.assert_allclose(f[:, I.TOOL, 0, I.ARM, :2], mu[:, 0, I.TOOL_E, :2] - mu[:, 0, I.ARM, :2])


@pytest.mark.parametrize("pull_target", [True, False])
def test_the_mixture_gradient_is_the_transposed_average_map(pull_target):
    rng = np.random.default_rng(5)
    w = rng.normal(size=(5, 4, 3, 1))
    v = rng.dirichlet(np.ones(3), size=5)
    k_v = np.einsum("bm,mej->bej", v, I.K_LEVEL4_INT)
    if not pull_target:
        k_v = k_v * np.eye(3)
    ref = 0.7 * np.einsum("bej,bled->bljd", k_v, w)
    got = I.mixture_gradient(w, I.K_LEVEL4_INT, v, 0.7, pull_target)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-15)

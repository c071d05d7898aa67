"""Fidelity 1: analytic Jacobians of the roto-translation likelihood vs finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from aif_agent import kinematics as K
from aif_agent import units

RTOL = 1e-5


def _random_beliefs(rng: np.random.Generator, shape=(4, 5, 3)):
    mu_int = np.stack((rng.uniform(-1, 1, shape), rng.uniform(0.1, 0.5, shape)), axis=-1)
    mu_ext = np.stack(
        (rng.uniform(-1, 1, shape), rng.uniform(-1, 1, shape), rng.uniform(-1, 1, shape)), axis=-1
    )
    return mu_int, mu_ext


def _central_diff(f, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """d f(x)[..., out] / d x[..., in] -> (..., out, in) by central differences."""
    cols = []
    for j in range(x.shape[-1]):
        e = np.zeros_like(x)
        e[..., j] = h
        cols.append((f(x + e) - f(x - e)) / (2 * h))
    return np.stack(cols, axis=-1)


# --------------------------------------------------------------------------------------
# Reference implementations the live code is checked against: the Jacobian of every level's
# prediction wrt every intrinsic variable, and the damped Gauss-Newton solve on it. The
# agent's solver (aif_agent.solvers.gauss_newton) uses the narrower, batched
# units.pathway_jacobian and units.joint_gauss_newton_step instead.


def _chain_jacobian(chain: units.Chain) -> np.ndarray:
    """Jacobian of every level's extrinsic prediction wrt every intrinsic belief.

    ``J[b, i, e, c, k, v] = d pred[b, i, e, c] / d mu_int[b, k, e, v]`` with ``c`` in
    (p_x, p_y, phi) and ``v`` in (theta, l); zero for ``k > i``. Shape
    ``(B, L, E, 3, L, 2)``.
    """
    p = chain.pred[..., :2]  # (B, L, E, 2)
    joints = np.concatenate((np.zeros_like(p[:, :1]), p[:, :-1]), axis=1)
    d = p[:, :, None] - joints[:, None]  # (B, i, k, E, 2)
    n = p.shape[1]
    tri = np.tril(np.ones((n, n)))[None, :, :, None]  # (1, i, k, 1)
    J = np.zeros(p.shape[:2] + (p.shape[2], 3, n, 2))
    # theta_k turns everything beyond joint k: d p_i = pi * perp(p_i - joint_k)
    J[:, :, :, 0, :, 0] = np.moveaxis(-K.ANGLE_SCALE * d[..., 1] * tri, 2, 3)
    J[:, :, :, 1, :, 0] = np.moveaxis(K.ANGLE_SCALE * d[..., 0] * tri, 2, 3)
    J[:, :, :, 2, :, 0] = np.moveaxis(np.broadcast_to(tri, d.shape[:-1]), 2, 3)
    # l_k stretches link k along its direction
    J[:, :, :, 0, :, 1] = np.moveaxis(tri * chain.c[:, None], 2, 3)
    J[:, :, :, 1, :, 1] = np.moveaxis(tri * chain.s[:, None], 2, 3)
    return J


def _gauss_newton_step(
    J: np.ndarray,
    pi_data: np.ndarray,
    grad: np.ndarray,
    prior_diag: np.ndarray,
    damping: float,
    gn_vars: np.ndarray | None = None,
) -> np.ndarray:
    """Damped Gauss-Newton preconditioning of an intrinsic gradient (per pathway).

    Solves ``(J^T Pi J + diag(prior) + damping I) step = grad`` for every batch element and
    entity, with ``J`` from :func:`_chain_jacobian`, ``pi_data`` ``(B or 1, L, E, 3)`` the
    data precisions, ``grad`` and ``prior_diag`` ``(B or 1, L, E, 2)``. Returns the step
    ``(B, L, E, 2)``.

    ``gn_vars`` ``(L, 2)`` bool selects the variables solved jointly (default all); the
    others get a diagonal step scaled by the Gershgorin bound of their rows of ``J^T Pi J``.
    """
    b, n_lvl, n_ent = grad.shape[:3]
    n = n_lvl * 2
    sel = np.ones(n, bool) if gn_vars is None else np.asarray(gn_vars, bool).reshape(-1)
    # (B, E, i*c, n): rows are data components, columns intrinsic variables
    Jf = J.reshape(b, n_lvl, n_ent, 3, n).transpose(0, 2, 1, 3, 4).reshape(b, n_ent, -1, n)
    pw = np.broadcast_to(pi_data, (b, n_lvl, n_ent, 3)).transpose(0, 2, 1, 3).reshape(b, n_ent, -1, 1)
    JW = Jf * pw
    diag = np.broadcast_to(prior_diag, grad.shape).transpose(0, 2, 1, 3).reshape(b, n_ent, n)
    g = grad.transpose(0, 2, 1, 3).reshape(b, n_ent, n)
    step = np.empty_like(g)
    if (~sel).any():
        curv = (np.abs(JW[..., ~sel]) * np.abs(Jf).sum(axis=-1, keepdims=True)).sum(axis=2)
        step[..., ~sel] = g[..., ~sel] / (curv + diag[..., ~sel] + damping)
    Js, JWs = Jf[..., sel], JW[..., sel]
    H = np.matmul(JWs.swapaxes(-1, -2), Js)
    k = int(sel.sum())
    H[..., np.arange(k), np.arange(k)] += diag[..., sel] + damping
    step[..., sel] = np.linalg.solve(H, g[..., sel, None])[..., 0]
    return step.reshape(b, n_ent, n_lvl, 2).transpose(0, 2, 1, 3)


def test_jacobian_wrt_intrinsic_matches_finite_differences():
    mu_int, mu_ext = _random_beliefs(np.random.default_rng(0))
    num = _central_diff(lambda q: K.forward(q, mu_ext), mu_int)
    np.testing.assert_allclose(K.jacobian_int(mu_int, mu_ext), num, rtol=RTOL, atol=1e-8)


def test_jacobian_wrt_parent_extrinsic_matches_finite_differences():
    mu_int, mu_ext = _random_beliefs(np.random.default_rng(1))
    num = _central_diff(lambda x: K.forward(mu_int, x), mu_ext)
    np.testing.assert_allclose(K.jacobian_ext(mu_int, mu_ext), num, rtol=RTOL, atol=1e-8)


def test_transposed_products_equal_jacobian_transpose():
    rng = np.random.default_rng(2)
    mu_int, mu_ext = _random_beliefs(rng)
    err = rng.normal(size=mu_ext.shape)
    _, c, s = K.forward_and_vjp(mu_int, mu_ext)
    ji, je = K.jacobian_int(mu_int, mu_ext), K.jacobian_ext(mu_int, mu_ext)
    np.testing.assert_allclose(
        K.vjp_int(err, mu_int[..., 1], c, s), np.einsum("...kv,...k->...v", ji, err), rtol=1e-12, atol=1e-12
    )
    np.testing.assert_allclose(
        K.vjp_ext(err, mu_int[..., 1], c, s), np.einsum("...kv,...k->...v", je, err), rtol=1e-12, atol=1e-12
    )


def test_chain_forward_makes_every_extrinsic_error_zero():
    mu_int, _ = _random_beliefs(np.random.default_rng(3))
    x = K.chain_forward(mu_int)
    par = units.parent_extrinsic(x, np.zeros((1, 1, 3, 3)))
    np.testing.assert_allclose(x, K.forward(mu_int, par), atol=1e-12)


def test_reference_chain_jacobian_matches_finite_differences():
    mu_int, _ = _random_beliefs(np.random.default_rng(4), (2, 5, 3))
    J = _chain_jacobian(units.chain_predictions(mu_int))
    h = 1e-6
    for k in range(5):
        for v in range(2):
            e = np.zeros_like(mu_int)
            e[:, k, :, v] = h
            num = (units.chain_predictions(mu_int + e).pred - units.chain_predictions(mu_int - e).pred) / (
                2 * h
            )
            np.testing.assert_allclose(J[:, :, :, :, k, v], num, rtol=RTOL, atol=1e-8)


def test_chain_velocity_is_time_derivative_of_predictions():
    rng = np.random.default_rng(5)
    mu_int, _ = _random_beliefs(rng, (2, 5, 3))
    mu_int1 = rng.normal(size=mu_int.shape)
    h = 1e-6
    num = (
        units.chain_predictions(mu_int + h * mu_int1).pred
        - units.chain_predictions(mu_int - h * mu_int1).pred
    ) / (2 * h)
    got = units.chain_velocity(units.chain_predictions(mu_int), mu_int1)
    np.testing.assert_allclose(got, num, rtol=RTOL, atol=1e-8)


def test_first_order_error_uses_the_same_jacobians():
    rng = np.random.default_rng(6)
    mu_int, mu_ext = _random_beliefs(rng)
    mu_int1, mu_ext1 = rng.normal(size=mu_int.shape), rng.normal(size=mu_ext.shape)
    base = np.zeros((1, 1, 3, 3))
    err = units.prediction_errors(
        mu_int, mu_ext, base, np.zeros((4, 4)), np.zeros(mu_ext.shape[:-1] + (2,)), np.zeros((5, 3))
    )
    par1 = units.parent_extrinsic(mu_ext1, base)
    par = units.parent_extrinsic(mu_ext, base)
    expect = mu_ext1 - (
        np.einsum("...kv,...v->...k", K.jacobian_int(mu_int, par), mu_int1)
        + np.einsum("...kv,...v->...k", K.jacobian_ext(mu_int, par), par1)
    )
    got = units.first_order_errors(mu_int, mu_int1, mu_ext1, base, err)
    np.testing.assert_allclose(got, expect, atol=1e-12)


def test_backward_messages_are_the_gradient_through_the_chain():
    """The backward pass (tip to base) equals the gradient of the chain's data terms (FD)."""
    rng = np.random.default_rng(7)
    mu_int, _ = _random_beliefs(rng, (2, 5, 3))
    y = rng.normal(size=(2, 5, 3, 2))
    y_phi = rng.normal(size=(2, 5, 3))
    pi_pos, pi_phi = rng.uniform(0, 1, (5, 3)), rng.uniform(0, 1, (5, 3))

    def free_energy(q):
        pred = units.chain_predictions(q).pred
        return (
            0.5 * (pi_pos[..., None] * (y - pred[..., :2]) ** 2).sum()
            + 0.5 * (pi_phi * (y_phi - pred[..., 2]) ** 2).sum()
        )

    chain = units.chain_predictions(mu_int)
    force = np.concatenate(
        (pi_pos[..., None] * (y - chain.pred[..., :2]), (pi_phi * (y_phi - chain.pred[..., 2]))[..., None]),
        axis=-1,
    )
    got = units.intrinsic_messages(chain, units.backward_messages(chain, force))
    num = np.zeros_like(mu_int)
    h = 1e-6
    for idx in np.ndindex(mu_int.shape):
        e = np.zeros_like(mu_int)
        e[idx] = h
        num[idx] = -(free_energy(mu_int + e) - free_energy(mu_int - e)) / (2 * h)
    np.testing.assert_allclose(got, num, rtol=RTOL, atol=1e-7)


def test_reference_gauss_newton_step_solves_the_normal_equations():
    rng = np.random.default_rng(8)
    mu_int, _ = _random_beliefs(rng, (2, 5, 3))
    J = _chain_jacobian(units.chain_predictions(mu_int))
    pi = rng.uniform(0, 1, (1, 5, 3, 3))
    grad = rng.normal(size=mu_int.shape)
    prior = rng.uniform(0.1, 1, (1, 5, 3, 2))
    step = _gauss_newton_step(J, pi, grad, prior, 0.01)
    Jf = J.reshape(2, 5, 3, 3, 10)
    for b in range(2):
        for e in range(3):
            H = sum(
                pi[0, i, e, c] * np.outer(Jf[b, i, e, c], Jf[b, i, e, c]) for i in range(5) for c in range(3)
            )
            H += np.diag(prior[0, :, e].reshape(-1) + 0.01)
            np.testing.assert_allclose(
                H @ step[b, :, e].reshape(-1), grad[b, :, e].reshape(-1), rtol=1e-9, atol=1e-9
            )


@pytest.mark.parametrize("a", [-3.5, -1.0, -0.2, 0.0, 0.999, 1.0, 2.7])
def test_wrap_angle_maps_to_half_open_interval(a):
    w = K.wrap_angle(np.array(a))
    assert -1.0 <= w < 1.0
    assert np.isclose(np.cos(np.pi * w), np.cos(np.pi * a))


def test_pathway_gauss_newton_equals_general_solver_on_joint_angles():
    """The live solver (joint angles + virtual length, batched matmul) against the reference
    one on the full Jacobian with the same variable selection: the same Jacobian entries and
    the same step."""
    rng = np.random.default_rng(9)
    mu_int, _ = _random_beliefs(rng, (3, 5, 3))
    chain = units.chain_predictions(mu_int)
    J = _chain_jacobian(chain)
    Jp = units.pathway_jacobian(chain)
    ref = np.concatenate((J[..., 0], J[:, :, :, :, 4:5, 1]), axis=-1)
    np.testing.assert_array_equal(Jp, ref.transpose(0, 2, 1, 3, 4).reshape(3, 3, 15, 6))
    grad = rng.normal(size=mu_int.shape)
    grad[:, :4, :, 1] = 0.0
    pi = rng.uniform(size=(1, 5, 3, 3))
    prior = rng.uniform(0.1, 1.0, (5, 3, 2))
    sel = np.zeros((5, 2), bool)
    sel[:, 0] = True
    sel[4, 1] = True
    a = _gauss_newton_step(J, pi, grad, prior, 0.01, sel)
    b = units.joint_gauss_newton_step(Jp, pi.transpose(0, 2, 1, 3).reshape(1, 3, 15), grad, prior, 0.01)
    np.testing.assert_allclose(b[..., 0], a[..., 0], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(b[:, 4, :, 1], a[:, 4, :, 1], rtol=1e-10, atol=1e-12)
    assert np.all(b[:, :4, :, 1] == 0.0)

"""Intrinsic and extrinsic hybrid units with two temporal orders (Appendix A, Alg. 5 and 6).

Every level ``i`` of the IE hierarchy holds, for each entity (arm 0, tool t, ball b):

* an intrinsic unit, ``mu_int (batch, level, entity, 2) = [theta, l]`` and its first
  temporal order ``mu_int1``;
* an extrinsic unit, ``mu_ext (batch, level, entity, 3) = [p_x, p_y, phi]`` and
  ``mu_ext1``.

The first part gives the terms of Algorithms 5 and 6 for all levels and entities at once
(as the Jacobi solver, :mod:`aif_agent.solvers.jacobi`, applies them): the extrinsic
prediction of level ``i`` uses the extrinsic belief of level ``i - 1`` (level 0's parent is
the fixed arm base). Prediction errors come by kind:

* ``eps_ext = mu_ext - g_e(mu_int, mu_ext_parent)`` (extrinsic, every level/entity),
* ``eps_prop = y_p - g_p(mu_int)`` (proprioceptive, arm joint angles, wrap-safe),
* ``eps_vis = y_v - g_v(mu_ext)`` (visual, observed positions only),
* ``eps_x_int = mu_int1 - eta'_int``, ``eps_x_ext = mu_ext1 - eta'_ext`` (dynamics).

The second part is the fast-extrinsic limit used by the Gauss-Newton solver
(:mod:`aif_agent.solvers.gauss_newton`): the extrinsic units relaxed to their fixed point by
a forward pass of predictions (base to tip) and a backward pass of messages (tip to base),
and damped Gauss-Newton steps on each pathway's joints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kinematics import ANGLE_SCALE, forward_and_vjp, vjp_ext, vjp_int, wrap_angle


@dataclass
class Errors:
    """Prediction errors and the cached trigonometry of one evaluation of the hierarchy.

    eps_ext: ``(batch, level, entity, 3)``; eps_prop: ``(batch, 4)``;
    eps_vis: ``(batch, level, entity, 2)`` (zero where unobserved); c, s: ``(batch, level,
    entity)``.
    """

    eps_ext: np.ndarray
    eps_prop: np.ndarray
    eps_vis: np.ndarray
    c: np.ndarray
    s: np.ndarray


def parent_extrinsic(mu_ext: np.ndarray, base: np.ndarray) -> np.ndarray:
    """Belief of each level's parent: ``(batch, level, entity, 3)`` (level 0 <- base)."""
    return np.concatenate((np.broadcast_to(base, mu_ext[:, :1].shape), mu_ext[:, :-1]), axis=1)


def prediction_errors(
    mu_int: np.ndarray,
    mu_ext: np.ndarray,
    base: np.ndarray,
    y_prop: np.ndarray,
    y_vis: np.ndarray,
    vis_mask: np.ndarray,
) -> Errors:
    """Prediction errors of Algorithms 5 and 6 for all levels and entities.

    mu_int ``(B, L, E, 2)``, mu_ext ``(B, L, E, 3)``, base ``(1, 1, E, 3)``, y_prop ``(B, 4)``
    (joint angles, units of 180 deg), y_vis ``(B, L, E, 2)``, vis_mask ``(L, E)``.
    """
    pred, c, s = forward_and_vjp(mu_int, parent_extrinsic(mu_ext, base))
    eps_ext = mu_ext - pred
    eps_ext[..., 2] = wrap_angle(eps_ext[..., 2])
    n_joint = y_prop.shape[1]
    eps_prop = wrap_angle(y_prop - mu_int[:, :n_joint, 0, 0])
    eps_vis = (y_vis - mu_ext[..., :2]) * vis_mask[..., None]
    return Errors(eps_ext, eps_prop, eps_vis, c, s)


def intrinsic_update(
    mu_int: np.ndarray,
    mu_int1: np.ndarray,
    err: Errors,
    w_ext: np.ndarray,
    pi_prop: float,
    w_dyn: np.ndarray,
    dyn_grad: np.ndarray,
    prior_grad: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Algorithm 5: time derivatives of an intrinsic unit's two temporal orders.

    ``dmu_int  = mu_int1 + dg_p^T Pi_p eps_p + dg_e^T Pi_e eps_e + d eta'^T Pi_x eps_x``
    ``dmu_int1 = -Pi_x eps_x``

    w_ext: precision-weighted ``Pi_e eps_ext``; w_dyn: ``Pi_x eps_x_int``; dyn_grad:
    ``d eta'^T Pi_x eps_x`` from :func:`aif_agent.intentions.mixture_gradient`;
    prior_grad: gradient of any static prior on ``mu_int`` (e.g. link lengths).
    All ``(B, L, E, 2)``; returns ``(dmu_int, dmu_int1)``.
    """
    d0 = mu_int1 + vjp_int(w_ext, mu_int[..., 1], err.c, err.s) + dyn_grad + prior_grad
    n_joint = err.eps_prop.shape[1]
    d0[:, :n_joint, 0, 0] += pi_prop * err.eps_prop
    return d0, -w_dyn


def extrinsic_update(
    mu_int: np.ndarray,
    mu_ext1: np.ndarray,
    err: Errors,
    w_ext: np.ndarray,
    pi_vis: np.ndarray,
    w_dyn: np.ndarray,
    dyn_grad: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Algorithm 6: time derivatives of an extrinsic unit's two temporal orders.

    ``dmu_ext  = mu_ext1 - Pi_e eps_e + sum_children dg_e/dx_e^T Pi_e' eps_e'
                 + dg_v^T Pi_v eps_v + d eta'^T Pi_x eps_x``
    ``dmu_ext1 = -Pi_x eps_x``

    The children's term is each level's own weighted error sent to its parent through
    the transposed Jacobian of T wrt the parent (one child per level here).
    pi_vis: ``(L, E)`` visual precisions. Returns ``(dmu_ext, dmu_ext1)``, ``(B, L, E, 3)``.
    """
    d0 = mu_ext1 - w_ext + dyn_grad
    d0[:, :-1] += vjp_ext(w_ext[:, 1:], mu_int[:, 1:, :, 1], err.c[:, 1:], err.s[:, 1:])
    d0[..., :2] += pi_vis[..., None] * err.eps_vis
    return d0, -w_dyn


def first_order_errors(
    mu_int: np.ndarray,
    mu_int1: np.ndarray,
    mu_ext1: np.ndarray,
    base1: np.ndarray,
    err: Errors,
) -> np.ndarray:
    """First-order extrinsic prediction error of generalised coordinates (Methods, eq. of
    the generalised likelihood ``g~ = [g, g']``): ``eps_ext1 = mu_ext1 - g_e'`` with

    ``g_e' = dT/dx_i mu_int1 + dT/dx_e mu_ext1_parent``
    ``     = [px' + l' c - pi l s (theta' + phi'), py' + l' s + pi l c (theta' + phi'),
              phi' + theta']``.

    Shapes as in :func:`prediction_errors`; returns ``(B, L, E, 3)``.
    """
    par1 = parent_extrinsic(mu_ext1, base1)
    length = mu_int[..., 1]
    rate = ANGLE_SCALE * length * (mu_int1[..., 0] + par1[..., 2])
    pred1 = np.stack(
        (
            par1[..., 0] + mu_int1[..., 1] * err.c - rate * err.s,
            par1[..., 1] + mu_int1[..., 1] * err.s + rate * err.c,
            par1[..., 2] + mu_int1[..., 0],
        ),
        axis=-1,
    )
    eps_ext1: np.ndarray = mu_ext1 - pred1
    return eps_ext1


def first_order_update(mu_int: np.ndarray, err: Errors, w_ext1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gradients of the first-order extrinsic likelihood on the first temporal orders.

    ``dmu_int1 += dg_e'/dmu_int1^T Pi eps1 = (dT/dx_i)^T Pi eps1``,
    ``dmu_ext1 += -Pi eps1 + (dT/dx_e)^T Pi eps1_child`` (the same transposed Jacobians as
    the 0th order, :func:`extrinsic_update`). Returns ``(d_int1, d_ext1)``.
    """
    d_int1 = vjp_int(w_ext1, mu_int[..., 1], err.c, err.s)
    d_ext1 = -w_ext1
    d_ext1[:, :-1] += vjp_ext(w_ext1[:, 1:], mu_int[:, 1:, :, 1], err.c[:, 1:], err.s[:, 1:])
    return d_int1, d_ext1


def _factor_row_sums(length: np.ndarray, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Row sums of |J| of one extrinsic factor ``x_i - T(x_int, x_parent)`` over all the
    variables it touches (``x_i``, ``x_int``, ``x_parent``): ``(..., 3)``."""
    rs, rc = np.abs(ANGLE_SCALE * length * s), np.abs(ANGLE_SCALE * length * c)
    return np.stack((2.0 + 2.0 * rs + np.abs(c), 2.0 + 2.0 * rc + np.abs(s), np.full_like(c, 3.0)), axis=-1)


def curvature_bounds(mu_int: np.ndarray, err: Errors, pi_ext: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gershgorin bounds of the Gauss-Newton curvature of the extrinsic likelihoods.

    For every intrinsic and extrinsic variable ``v`` returns
    ``D_v = sum_factors sum_k |J_kv| Pi_k sum_u |J_ku|`` (over all variables ``u`` of the
    factor), which dominates the curvature matrix (``D >= H``), so that a step
    ``D^-1 grad`` of the quadratic part never diverges (a diagonal preconditioner that,
    unlike rescaling by the precisions alone, stays stable). The first-order likelihood has the same Jacobians, so the
    same bounds scaled by its precision apply to the first temporal orders.
    pi_ext: ``(L, E, 3)`` (zero where masked). Returns ``(D_int (B, L, E, 2),
    D_ext (B, L, E, 3))``.
    """
    length, c, s = mu_int[..., 1], err.c, err.s
    S = pi_ext * _factor_row_sums(length, c, s)  # Pi_k * row sums, (B, L, E, 3)
    rs, rc = np.abs(ANGLE_SCALE * length * s), np.abs(ANGLE_SCALE * length * c)
    d_int = np.stack(
        (rs * S[..., 0] + rc * S[..., 1] + S[..., 2], np.abs(c) * S[..., 0] + np.abs(s) * S[..., 1]), axis=-1
    )
    d_ext = S.copy()
    child = np.stack(
        (
            S[:, 1:, :, 0],
            S[:, 1:, :, 1],
            rs[:, 1:] * S[:, 1:, :, 0] + rc[:, 1:] * S[:, 1:, :, 1] + S[:, 1:, :, 2],
        ),
        axis=-1,
    )
    d_ext[:, :-1] += child
    return d_int, d_ext


# --------------------------------------------------------------------------------------
# Fast-extrinsic limit: the extrinsic units relaxed to their fixed point within one
# iteration by a forward pass of predictions (base to tip, cumulative sums over the levels)
# and a backward pass of messages (tip to base, reversed cumulative sums).
# --------------------------------------------------------------------------------------


@dataclass
class Chain:
    """Forward kinematics of every pathway and the trigonometry of every level.

    pred: ``(B, L, E, 3)`` extrinsic states predicted by the intrinsic beliefs alone;
    c, s: ``(B, L, E)`` cos/sin of each level's absolute angle; length ``(B, L, E)``.
    """

    pred: np.ndarray
    c: np.ndarray
    s: np.ndarray
    length: np.ndarray


def chain_predictions(mu_int: np.ndarray) -> Chain:
    """Forward pass (base to tip) of the extrinsic predictions ``T`` (cumulative sums over
    levels).

    mu_int ``(B, L, E, 2)``; the base is at the origin with orientation 0.
    """
    phi = np.cumsum(mu_int[..., 0], axis=1)
    a = ANGLE_SCALE * phi
    c, s = np.cos(a), np.sin(a)
    length = mu_int[..., 1]
    pred = np.stack((np.cumsum(length * c, axis=1), np.cumsum(length * s, axis=1), phi), axis=-1)
    return Chain(pred, c, s, length)


def _reverse_cumsum(a: np.ndarray) -> np.ndarray:
    """Cumulative sum from the tip (last level) to the base along axis 1."""
    return np.cumsum(a[:, ::-1], axis=1)[:, ::-1]


def backward_messages(chain: Chain, force: np.ndarray) -> np.ndarray:
    """Backward pass (tip to base): the precision-weighted extrinsic errors at the fixed point.

    With ``force`` ``(B, L, E, 3)`` the data term acting on each extrinsic unit (visual
    errors ``Pi_v eps_v``, dynamics), the extrinsic units' stationarity condition of
    Algorithm 6 (``Pi_e eps_e,i = force_i + dT/dx_e^T Pi_e eps_e,i+1``) is solved by the
    reverse recursion ``w_i = force_i + (dT_{i+1}/dx_e)^T w_{i+1}``:
    positions accumulate the forces of all descendants, orientations also their torques.
    Returns ``w = Pi_e eps_e`` ``(B, L, E, 3)``.
    """
    W = _reverse_cumsum(force[..., :2])  # (B, L, E, 2)
    torque = ANGLE_SCALE * chain.length * (chain.c * W[..., 1] - chain.s * W[..., 0])
    # torque of level j acts on the orientation of every level below it (j > i)
    t_below = _reverse_cumsum(torque) - torque
    w_phi = _reverse_cumsum(force[..., 2]) + t_below
    return np.concatenate((W, w_phi[..., None]), axis=-1)


def forward_deviations(chain: Chain, eps: np.ndarray) -> np.ndarray:
    """Forward pass (base to tip) of the extrinsic beliefs' deviations from ``chain.pred``.

    ``delta_i = eps_i + dT_i/dx_e delta_{i-1}`` (linearised), so that
    ``mu_ext = pred + delta`` has extrinsic prediction errors ``eps``.
    """
    d_phi = np.cumsum(eps[..., 2], axis=1)
    d_phi_par = d_phi - eps[..., 2]
    rot = ANGLE_SCALE * chain.length * d_phi_par
    dx = np.cumsum(eps[..., 0] - rot * chain.s, axis=1)
    dy = np.cumsum(eps[..., 1] + rot * chain.c, axis=1)
    return np.stack((dx, dy, d_phi), axis=-1)


def chain_velocity(chain: Chain, mu_int1: np.ndarray) -> np.ndarray:
    """First-order prediction of every extrinsic unit, ``g_e' = J mu_int'`` for the whole
    chain (a forward pass, base to tip): ``(B, L, E, 3)``."""
    phi1 = np.cumsum(mu_int1[..., 0], axis=1)
    rate = ANGLE_SCALE * chain.length * phi1
    vx = np.cumsum(mu_int1[..., 1] * chain.c - rate * chain.s, axis=1)
    vy = np.cumsum(mu_int1[..., 1] * chain.s + rate * chain.c, axis=1)
    return np.stack((vx, vy, phi1), axis=-1)


def intrinsic_messages(chain: Chain, w: np.ndarray) -> np.ndarray:
    """``(dT_i/dx_i)^T w_i`` for every level: ``(B, L, E, 2)`` gradients on [theta, l]."""
    return vjp_int(w, chain.length, chain.c, chain.s)


def pathway_jacobian(chain: Chain) -> np.ndarray:
    """Jacobian of each pathway's predictions wrt its joint angles and virtual length.

    Columns: ``theta`` of levels 1-5 and ``l`` of level 5 (the body's link lengths are
    known); rows: (level, [p_x, p_y, phi]). Shape ``(B, E, L * 3, L + 1)``, laid out for
    batched matrix products. tests/test_agent_kinematics.py checks it against finite
    differences through a reference Jacobian over every intrinsic variable.
    """
    p = chain.pred[..., :2].transpose(0, 2, 1, 3)  # (B, E, L, 2)
    b, n_ent, n_lvl, _ = p.shape
    joints = np.concatenate((np.zeros_like(p[:, :, :1]), p[:, :, :-1]), axis=2)
    d = p[:, :, :, None, :] - joints[:, :, None, :, :]  # (B, E, i, k, 2)
    tri = np.tril(np.ones((n_lvl, n_lvl)))
    J = np.zeros((b, n_ent, n_lvl, 3, n_lvl + 1))
    J[:, :, :, 0, :n_lvl] = -ANGLE_SCALE * d[..., 1] * tri
    J[:, :, :, 1, :n_lvl] = ANGLE_SCALE * d[..., 0] * tri
    J[:, :, :, 2, :n_lvl] = tri
    J[:, :, -1, 0, n_lvl] = chain.c[:, -1]
    J[:, :, -1, 1, n_lvl] = chain.s[:, -1]
    return J.reshape(b, n_ent, n_lvl * 3, n_lvl + 1)


def joint_gauss_newton_step(
    Jp: np.ndarray,
    pi_rows: np.ndarray,
    grad: np.ndarray,
    prior_diag: np.ndarray,
    damping: float,
    with_length: bool = True,
) -> np.ndarray:
    """Damped Gauss-Newton step on the joint angles and the virtual length.

    Solves ``(Jp^T Pi Jp + diag(prior) + damping I) step = grad`` per batch element and
    entity: Jp from :func:`pathway_jacobian`, ``pi_rows`` ``(B or 1, E, L * 3)`` the data
    precision of each row, ``grad`` ``(B, L, E, 2)`` and ``prior_diag`` ``(B or 1, L, E, 2)``
    or broadcastable. Returns ``(B, L, E, 2)`` with zero for the body's link lengths; with
    ``with_length=False`` the virtual length is frozen too (its column is left out of the
    solve, ``AgentConfig.infer_tool_length``). tests/test_agent_kinematics.py checks it against a reference solve of the normal
    equations on that full Jacobian.
    """
    b, n_lvl, n_ent = grad.shape[:3]
    g = np.concatenate(
        (grad[..., 0].transpose(0, 2, 1), grad[:, -1:, :, 1].transpose(0, 2, 1)), axis=-1
    )  # (B, E, L + 1)
    prior = np.broadcast_to(prior_diag, np.broadcast_shapes(np.shape(prior_diag), (1, n_lvl, n_ent, 2)))
    diag = (
        np.concatenate((prior[..., 0].transpose(0, 2, 1), prior[:, -1:, :, 1].transpose(0, 2, 1)), axis=-1)
        + damping
    )
    k = n_lvl + 1 if with_length else n_lvl
    Jp, g, diag = Jp[..., :k], g[..., :k], diag[..., :k]
    H = np.matmul((Jp * pi_rows[..., None]).swapaxes(-1, -2), Jp)
    H[..., np.arange(k), np.arange(k)] += diag
    step = np.linalg.solve(H, g[..., None])[..., 0]
    out = np.zeros_like(grad)
    out[..., 0] = step[..., :n_lvl].transpose(0, 2, 1)
    if with_length:
        out[:, -1, :, 1] = step[..., n_lvl]
    return out


UPDATE_COMPONENTS: tuple[str, ...] = ("derivative", "prev_level", "next_level", "visual", "dynamics")
"""Names of the terms of :func:`extrinsic_update_components`, in order."""


def extrinsic_update_components(
    mu_int: np.ndarray,
    mu_ext1: np.ndarray,
    err: Errors,
    pi_ext: np.ndarray,
    pi_vis: np.ndarray,
    dyn_grad: np.ndarray,
) -> np.ndarray:
    """The terms of Algorithm 6's 0th-order update (paper eq. of the extrinsic update), apart.

    Returns ``(B, 5, L, E, 3)`` stacked in the order of :data:`UPDATE_COMPONENTS`:

    0. ``mu_ext1``, the 1st-order derivative;
    1. ``-Pi_e eps_e``, the extrinsic prediction error from the previous level (the level's
       own error against the prediction of its parent);
    2. ``dg_e/dx_e^T Pi_e eps_e,child``, the extrinsic prediction error from the next level;
    3. ``dg_v^T Pi_v eps_v``, the visual prediction error;
    4. ``d eta'/d mu^T Pi_x eps_x``, the backward dynamics error (``dyn_grad``).

    Their sum is :func:`extrinsic_update`'s ``dmu_ext`` for the same inputs. ``pi_ext``
    ``(L, E, 3)``, ``pi_vis`` ``(L, E)``; the rest as in :func:`extrinsic_update`.
    """
    w_ext = pi_ext * err.eps_ext
    nxt = np.zeros_like(w_ext)
    nxt[:, :-1] = vjp_ext(w_ext[:, 1:], mu_int[:, 1:, :, 1], err.c[:, 1:], err.s[:, 1:])
    vis = np.zeros_like(w_ext)
    vis[..., :2] = pi_vis[..., None] * err.eps_vis
    return np.stack((np.broadcast_to(mu_ext1, w_ext.shape), -w_ext, nxt, vis, dyn_grad), axis=1)

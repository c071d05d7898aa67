"""Intrinsic and extrinsic hybrid units with two temporal orders (Appendix A, Alg. 5 and 6).

Every level ``i`` of the IE hierarchy holds, for each entity (arm 0, tool t, ball b):

* an intrinsic unit, ``mu_int (batch, level, entity, 2) = [theta, l]`` and its first
  temporal order ``mu_int1``;
* an extrinsic unit, ``mu_ext (batch, level, entity, 3) = [p_x, p_y, phi]`` and
  ``mu_ext1``.

All levels and entities are updated at once (a Jacobi sweep): the extrinsic prediction of
level ``i`` uses the extrinsic belief of level ``i - 1`` (level 0's parent is the fixed arm
base). Prediction errors come by kind:

* ``eps_ext = mu_ext - g_e(mu_int, mu_ext_parent)`` (extrinsic, every level/entity),
* ``eps_prop = y_p - g_p(mu_int)`` (proprioceptive, arm joint angles, wrap-safe),
* ``eps_vis = y_v - g_v(mu_ext)`` (visual, observed positions only),
* ``eps_x_int = mu_int1 - eta'_int``, ``eps_x_ext = mu_ext1 - eta'_ext`` (dynamics).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kinematics import forward_and_vjp, vjp_ext, vjp_int, wrap_angle


@dataclass
class Errors:
    """Prediction errors and the cached trigonometry of one sweep.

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

"""The Jacobi solver (``ext_solver="jacobi"``): Algorithms 5 and 6 as written.

Every iteration takes one Euler step of every intrinsic and extrinsic unit of every level at
once, from the prediction errors of the previous iteration, so information crosses one level
per iteration (every stage of the chain is a first-order lag of a moving target). With
``AgentConfig.precondition`` each belief's gradient step is divided by the Gershgorin bound
of its local curvature (:func:`aif_agent.units.curvature_bounds`) instead of using one
learning rate for all; the first temporal order still advances the 0th by ``dt``.

Lengths are handled as the Gauss-Newton solver handles them: the body's link lengths are
never updated, the virtual link's only with ``AgentConfig.infer_tool_length``
(``Params.int_mask``, :func:`aif_agent.state.intrinsic_update_mask`).

The static priors are those of the Gauss-Newton solver (:func:`aif_agent.priors.static_prior_gradient`:
link length, ``pi_body``, ``pi_grasp_axis``, ``pi_in_hand``, ``pi_grip``), with their
curvature in the preconditioner (``Params.curv_int``), so that the solver is the only
difference between the two.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .. import units
from ..dynamics import backward_error_ext, backward_error_int, level_dynamics
from ..kinematics import wrap_angle
from ..observations import Inputs
from ..priors import gated_prior_curvature, static_prior_gradient
from ..state import N_LEVEL, AgentState, Params
from .base import Inference, Solver

__all__ = ["SOLVER", "Derivatives", "euler_iteration", "ext_dynamics_precision", "solve", "unit_derivatives"]


def ext_dynamics_precision(params: Params) -> np.ndarray:
    """``Pi_x`` of the extrinsic dynamics errors, per level and entity ``(L, E, 1)`` (the
    same as the Gauss-Newton solver's, :attr:`aif_agent.state.Params.pi_x_ext_le`)."""
    return params.pi_x_ext_le[..., None]


def euler_iteration(
    mu_int: np.ndarray,
    mu_int1: np.ndarray,
    mu_ext: np.ndarray,
    mu_ext1: np.ndarray,
    inp: Inputs,
    params: Params,
    v4: np.ndarray,
    v5: np.ndarray,
) -> Inference:
    """One Euler step of every unit (Algorithms 5 and 6), **in place** on the four belief
    arrays ``(B, L, E, 2 or 3)``, of the intrinsic variables ``Params.int_mask`` frees (no
    body link length), in the order ``AgentConfig.unit_schedule`` gives: all levels at once,
    or level by level from the base, each from the beliefs below it updated. Returns the
    errors it started from (the dynamics errors ``eps_x`` are those before the step)."""
    beliefs = (mu_int, mu_int1, mu_ext, mu_ext1)
    if params.cfg.unit_schedule == "base_to_tip":
        first = _euler_update(beliefs, inp, params, (v4, v5), 0)
        for level in range(1, N_LEVEL):
            _euler_update(beliefs, inp, params, (v4, v5), level)
        return first
    return _euler_update(beliefs, inp, params, (v4, v5), None)


def _update_masks(params: Params, level: int | None) -> tuple[np.ndarray, np.ndarray]:
    """``(m (1, L, E, 1), m_int (1, L, E, 2))``: which extrinsic units and intrinsic variables
    a step updates; every level (``level`` None) or only ``level``."""
    m, m_int = params.ent_mask[None, :, :, None], params.int_mask[None]
    if level is None:
        return m, m_int
    only = np.zeros((1, N_LEVEL, 1, 1))
    only[:, level] = 1.0
    return m * only, m_int * only


def _euler_update(
    beliefs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    inp: Inputs,
    params: Params,
    causes: tuple[np.ndarray, np.ndarray],
    level: int | None,
) -> Inference:
    """The errors of the current beliefs ``(mu_int, mu_int1, mu_ext, mu_ext1)`` and one Euler
    step of them, in place, of every level (``level`` None) or of ``level`` only; ``causes``
    are ``(v4 (B, 3), v5 (B, 2))``."""
    cfg = params.cfg
    mu_int, mu_int1, mu_ext, mu_ext1 = beliefs
    v4, v5 = causes
    err = units.prediction_errors(mu_int, mu_ext, params.base, inp.y_prop, inp.y_vis, params.vis_mask)
    dyn = level_dynamics(mu_int, mu_int1, mu_ext, v4, v5, cfg)
    eps_x_ext = mu_ext1 - dyn.eta_ext1
    eps_x_int = mu_int1 - dyn.eta_int1
    d = unit_derivatives(mu_int, mu_int1, mu_ext1, err, eps_x_ext, eps_x_int, inp, params, v4, v5)
    m, m_int = _update_masks(params, level)
    if cfg.precondition:
        _preconditioned_step(mu_int, mu_int1, mu_ext, mu_ext1, d, err, inp, params, v5, (m, m_int))
    else:
        mu_int += cfg.dt * d.d_int * m_int
        mu_int1 += cfg.dt * d.d_int1 * m_int
        mu_ext += cfg.dt * d.d_ext * m
        mu_ext1 += cfg.dt * d.d_ext1 * m
    mu_int[..., 0] = wrap_angle(mu_int[..., 0])
    mu_ext[..., 2] = wrap_angle(mu_ext[..., 2])
    np.clip(mu_int[..., 1], 0.02, 2.0, out=mu_int[..., 1])
    return Inference(err, dyn, eps_x_ext, eps_x_int)


class Derivatives(NamedTuple):
    """Time derivatives of both temporal orders of every unit (Algorithms 5 and 6).

    d_int, d_int1 ``(B, L, E, 2)``: intrinsic 0th and 1st order; d_ext, d_ext1 ``(B, L, E,
    3)``: extrinsic.
    """

    d_int: np.ndarray
    d_int1: np.ndarray
    d_ext: np.ndarray
    d_ext1: np.ndarray


def unit_derivatives(
    mu_int: np.ndarray,
    mu_int1: np.ndarray,
    mu_ext1: np.ndarray,
    err: units.Errors,
    eps_x_ext: np.ndarray,
    eps_x_int: np.ndarray,
    inp: Inputs,
    params: Params,
    v4: np.ndarray,
    v5: np.ndarray,
) -> Derivatives:
    """The updates of Algorithms 5 and 6 (:func:`aif_agent.units.intrinsic_update`,
    :func:`aif_agent.units.extrinsic_update`) from the prediction errors ``err`` and the
    dynamics errors ``eps_x_ext`` ``(B, L, E, 3)``, ``eps_x_int`` ``(B, L, E, 2)``, with the
    static priors, the first-order chain likelihood (``pi_ext1``) and the observed object
    velocities (``pi_vel_obs``) where they are on."""
    cfg = params.cfg
    w_ext = params.pi_ext * err.eps_ext
    w_x_ext = ext_dynamics_precision(params) * eps_x_ext
    w_x_int = params.pi_x_int_le * eps_x_int
    g_ext = backward_error_ext(w_x_ext, v4, v5, cfg)
    g_int = backward_error_int(w_x_int, v4, v5, cfg)
    prior_int = static_prior_gradient(mu_int, inp, params, v5)

    d_int, d_int1 = units.intrinsic_update(
        mu_int, mu_int1, err, w_ext, cfg.pi_prop, w_x_int, g_int, prior_int
    )
    d_ext, d_ext1 = units.extrinsic_update(mu_int, mu_ext1, err, w_ext, params.pi_vis, w_x_ext, g_ext)
    if cfg.pi_ext1 > 0:
        eps_ext1 = units.first_order_errors(mu_int, mu_int1, mu_ext1, params.base, err)
        a1, b1 = units.first_order_update(mu_int, err, cfg.pi_ext1 * eps_ext1)
        d_int1 += a1
        d_ext1 += b1
    # first-order observations: object velocities (per env step -> per time unit)
    if cfg.pi_vel_obs > 0:
        d_ext1[..., :2] += (
            cfg.pi_vel_obs * inp.vis1_mask[..., None] * (inp.y_vis1 / cfg.step_time - mu_ext1[..., :2])
        )
    return Derivatives(d_int, d_int1, d_ext, d_ext1)


def _preconditioned_step(
    mu_int: np.ndarray,
    mu_int1: np.ndarray,
    mu_ext: np.ndarray,
    mu_ext1: np.ndarray,
    d: Derivatives,
    err: units.Errors,
    inp: Inputs,
    params: Params,
    v5: np.ndarray,
    masks: tuple[np.ndarray, np.ndarray],
) -> None:
    """``AgentConfig.precondition``: the step of every belief, in place, with a per-variable
    learning rate ``lr / D``, ``D`` the Gershgorin bound of its local curvature
    (:func:`aif_agent.units.curvature_bounds` plus the priors' and dynamics' curvature);
    ``masks`` ``(m, m_int)`` from :func:`_update_masks`."""
    cfg = params.cfg
    m, m_int = masks
    # the first temporal order mu' still advances mu by dt (the D operator, not a gradient)
    c_int, c_ext = units.curvature_bounds(mu_int, err, params.pi_ext)
    lam2 = 2.0 * max(cfg.lambda_int, cfg.lambda_ext) ** 2
    D_int = c_int + params.curv_int + lam2 * params.pi_x_int_le
    if cfg.gn_gated_priors:
        D_int = D_int + gated_prior_curvature(inp, params, v5)
    D_ext = c_ext + params.curv_ext + lam2 * ext_dynamics_precision(params)
    # (+ 1e-9: the masked arm entity of level 5 has no curvature at all)
    D_int1 = params.pi_x_int_le + cfg.pi_ext1 * c_int / np.maximum(params.pi_ext[..., :2], 1e-12) + 1e-9
    D_ext1 = ext_dynamics_precision(params) + cfg.pi_ext1 * c_ext / np.maximum(params.pi_ext, 1e-12) + 1e-9
    D_ext1[..., :2] += cfg.pi_vel_obs * inp.vis1_mask[..., None]
    lr = cfg.lr
    mu_int += (cfg.dt * mu_int1 + lr * (d.d_int - mu_int1) / D_int) * m_int
    mu_ext += (cfg.dt * mu_ext1 + lr * (d.d_ext - mu_ext1) / D_ext) * m
    mu_int1 += lr * d.d_int1 / D_int1 * m_int
    mu_ext1 += lr * d.d_ext1 / D_ext1 * m


def solve(
    state: AgentState,
    inp: Inputs,
    params: Params,
    v4: np.ndarray,
    v5: np.ndarray,
    n_iter: int,
) -> tuple[AgentState, Inference]:
    """``n_iter >= 1`` Euler iterations (:func:`euler_iteration`) on copies of the beliefs.

    Returns the new state and the :class:`~aif_agent.solvers.base.Inference` of the last
    iteration.
    """
    mu_int, mu_int1 = state.mu_int.copy(), state.mu_int1.copy()
    mu_ext, mu_ext1 = state.mu_ext.copy(), state.mu_ext1.copy()
    out = euler_iteration(mu_int, mu_int1, mu_ext, mu_ext1, inp, params, v4, v5)
    for _ in range(n_iter - 1):
        out = euler_iteration(mu_int, mu_int1, mu_ext, mu_ext1, inp, params, v4, v5)
    return state._replace(mu_int=mu_int, mu_int1=mu_int1, mu_ext=mu_ext, mu_ext1=mu_ext1), out


SOLVER = Solver("jacobi", solve, ext_dynamics_precision)
"""The table entry (:data:`aif_agent.solvers.SOLVERS`)."""

"""The Gauss-Newton solver (``ext_solver="gauss_newton"``, the default): inference in the
fast-extrinsic limit.

The extrinsic units of Algorithm 6 are relaxed to their fixed point given the intrinsic
beliefs within every iteration: a forward pass of predictions from the base to the tip
(:func:`aif_agent.units.chain_predictions`), a backward pass of the precision-weighted
errors from the tip to the base (:func:`aif_agent.units.backward_messages`, the
stationarity condition of Algorithm 6), then ``mu_ext = prediction + deviations``. The intrinsic units (Algorithm 5) receive
these messages through ``dT/dx_i^T``, and each pathway's step is preconditioned by its damped
Gauss-Newton curvature (:func:`aif_agent.units.joint_gauss_newton_step`), so an observation
at the tip reaches every joint in one iteration. The first temporal order gets the same
treatment through the generalised likelihood ``x' = J x_i'``, so observed object velocities
carry the potential configurations along.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .. import units
from ..dynamics import backward_error_int, level_dynamics
from ..kinematics import wrap_angle
from ..observations import Inputs
from ..priors import gated_prior_curvature, static_prior_gradient
from ..state import ARM, N_ENTITY, N_JOINT, AgentState, Params
from .base import Inference, Solver

__all__ = [
    "SOLVER",
    "FixedPoint",
    "ext_dynamics_precision",
    "extrinsic_fixed_point",
    "first_order_step",
    "intrinsic_prior_gradient",
    "solve",
    "zeroth_order_step",
]


def ext_dynamics_precision(params: Params) -> np.ndarray:
    """``Pi_x`` of the extrinsic dynamics errors: per level and entity, ``(L, E, 1)`` (only
    the pursuing entities: the arm at level 4, the tool pathway at levels 4 and 5)."""
    return params.pi_x_ext_le[..., None]


class FixedPoint(NamedTuple):
    """The extrinsic units at their fixed point given the intrinsic beliefs.

    chain: the forward kinematics of every pathway (:class:`aif_agent.units.Chain`); w: the
    messages ``Pi_e eps_e`` ``(B, L, E, 3)``; eps_vis ``(B, L, E, 2)`` and eps_ext ``(B, L,
    E, 3)``: the visual and extrinsic prediction errors; mu_ext ``(B, L, E, 3)``: the
    extrinsic beliefs (prediction + deviations).
    """

    chain: units.Chain
    w: np.ndarray
    eps_vis: np.ndarray
    eps_ext: np.ndarray
    mu_ext: np.ndarray


def extrinsic_fixed_point(mu_int: np.ndarray, inp: Inputs, params: Params) -> FixedPoint:
    """The extrinsic units at their fixed point given the intrinsic beliefs ``(B, L, E, 2)``
    (the stationarity condition of Algorithm 6).

    Forward pass of every pathway's predictions, visual errors and the backward pass of
    their messages, then the extrinsic beliefs whose prediction errors those messages are.
    """
    chain = units.chain_predictions(mu_int)
    eps_vis = (inp.y_vis - chain.pred[..., :2]) * params.vis_mask[..., None]
    force = np.zeros_like(chain.pred)
    force[..., :2] = params.pi_vis[..., None] * eps_vis
    w = units.backward_messages(chain, force)
    eps_ext = w / params.pi_ext_safe
    mu_ext = chain.pred + units.forward_deviations(chain, eps_ext)
    mu_ext[..., 2] = wrap_angle(mu_ext[..., 2])
    return FixedPoint(chain, w, eps_vis, eps_ext, mu_ext * params.ent_mask[None, :, :, None])


def intrinsic_prior_gradient(
    mu_int: np.ndarray,
    inp: Inputs,
    params: Params,
    v5: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Gradients of proprioception and the static priors on the intrinsic 0th order.

    Returns ``(grad (B, L, E, 2), eps_prop (B, 4))``: ``Pi_p eps_p`` on the arm's joints plus
    :func:`aif_agent.priors.static_prior_gradient` (the same priors the Jacobi solver applies).
    """
    grad = static_prior_gradient(mu_int, inp, params, v5)
    eps_prop = wrap_angle(inp.y_prop - mu_int[:, :N_JOINT, ARM, 0])
    grad[:, :N_JOINT, ARM, 0] += params.cfg.pi_prop * eps_prop
    return grad, eps_prop


def first_order_step(
    chain: units.Chain,
    Jp: np.ndarray,
    mu_int1: np.ndarray,
    eps_x_int: np.ndarray,
    eta_ext1: np.ndarray,
    inp: Inputs,
    params: Params,
) -> tuple[np.ndarray, np.ndarray]:
    """The first temporal order, once per env step: the forward and backward passes on the
    generalised likelihood ``x' = J x_i'`` infer the intrinsic velocities ``mu_int1`` ``(B,
    L, E, 2)`` from observed object velocities and the extrinsic potential dynamics
    ``eta_ext1`` ``(B, L, E, 3)``, with the intrinsic potential dynamics as prior (Algorithm
    5, ``dmu' = -Pi_x eps_x``, ``eps_x_int = mu_int1 - eta'_int``), in one damped
    Gauss-Newton step on the pathway Jacobian ``Jp`` (:func:`aif_agent.units.pathway_jacobian`).

    Returns the new ``(mu_int1 (B, L, E, 2), mu_ext1 (B, L, E, 3))``.
    """
    cfg = params.cfg
    m = params.ent_mask[None, :, :, None]
    w_x_int = params.pi_x_int_le * eps_x_int
    vel = units.chain_velocity(chain, mu_int1)
    pi_xe = ext_dynamics_precision(params)  # (L, E, 1)
    force1 = pi_xe * (eta_ext1 - vel)
    vis1 = cfg.pi_vel_obs * inp.vis1_mask
    force1[..., :2] += vis1[..., None] * (inp.y_vis1 / cfg.step_time - vel[..., :2])
    w1 = units.backward_messages(chain, force1)
    grad1 = cfg.pi_ext1 * units.intrinsic_messages(chain, w1) - w_x_int
    pi_data1 = np.empty(vis1.shape + (3,))
    pi_data1[...] = pi_xe[None]
    pi_data1[..., :2] += vis1[..., None]
    rows1 = cfg.pi_ext1 * pi_data1.transpose(0, 2, 1, 3).reshape(vis1.shape[0], N_ENTITY, -1)
    step1 = units.joint_gauss_newton_step(
        Jp, rows1, grad1 * m, params.prior1, cfg.gn_damping, cfg.infer_tool_length
    )
    mu1 = mu_int1 + cfg.lr * step1 * m
    mu_ext1 = (vel + units.forward_deviations(chain, w1 / max(cfg.pi_ext1, 1e-12))) * m
    return mu1, mu_ext1


def zeroth_order_step(
    mu_int: np.ndarray,
    fixed: FixedPoint,
    Jp: np.ndarray,
    inp: Inputs,
    params: Params,
    *,
    mu_int1: np.ndarray,
    dyn_grad: np.ndarray,
    prior_curv: np.ndarray,
    v5: np.ndarray,
) -> np.ndarray:
    """One iteration of the 0th order, **in place** on ``mu_int`` ``(B, L, E, 2)``:
    ``mu += dt mu' + step``, the step the gradient of Algorithm 5 (the extrinsic messages of
    ``fixed``, proprioception, the static priors and the backward dynamics errors
    ``dyn_grad``) preconditioned by the damped Gauss-Newton curvature of its pathway (``Jp``,
    the data precisions ``Params.rows0`` and the prior curvature ``prior_curv``).

    Returns the proprioceptive prediction errors ``eps_prop`` ``(B, 4)`` from before the step.
    """
    cfg = params.cfg
    m = params.ent_mask[None, :, :, None]
    grad, eps_prop = intrinsic_prior_gradient(mu_int, inp, params, v5)
    grad += units.intrinsic_messages(fixed.chain, fixed.w) + dyn_grad
    step0 = units.joint_gauss_newton_step(
        Jp, params.rows0, grad * m, prior_curv, cfg.gn_damping, cfg.infer_tool_length
    )
    if cfg.gn_max_step > 0:
        # trust region: bound each pathway's joint-space step (per iteration)
        norm = np.sqrt((step0[..., 0] ** 2).sum(axis=1, keepdims=True))  # (B, 1, E)
        step0 = step0 * np.minimum(1.0, cfg.gn_max_step / np.maximum(norm, 1e-12))[..., None]
    mu_int += (cfg.dt * mu_int1 + cfg.lr * step0) * m
    mu_int[..., 0] = wrap_angle(mu_int[..., 0])
    np.clip(mu_int[..., 1], 0.02, 2.0, out=mu_int[..., 1])
    return eps_prop


def solve(
    state: AgentState,
    inp: Inputs,
    params: Params,
    v4: np.ndarray,
    v5: np.ndarray,
    n_iter: int,
) -> tuple[AgentState, Inference]:
    """One env step of inference in the fast-extrinsic limit.

    Order: (1) extrinsic fixed point (:func:`extrinsic_fixed_point`) and potential dynamics
    ``eta'`` of every unit; (2) the first temporal order (:func:`first_order_step`), once
    per step; (3) ``n_iter >= 1`` iterations of the 0th order (:func:`zeroth_order_step`),
    each from the fixed point of the beliefs it starts from.

    In the returned :class:`~aif_agent.solvers.base.Inference`, ``eps_x_int`` is from before
    the first-order update and ``eps_x_ext`` from after it.
    """
    cfg = params.cfg
    mu_int = state.mu_int.copy()  # updated in place below; mu_ext, mu_ext1 are replaced
    fixed = extrinsic_fixed_point(mu_int, inp, params)
    dyn = level_dynamics(mu_int, state.mu_int1, fixed.mu_ext, v4, v5, cfg)
    Jp = units.pathway_jacobian(fixed.chain)
    eps_x_int = state.mu_int1 - dyn.eta_int1
    mu1, mu_ext1 = first_order_step(fixed.chain, Jp, state.mu_int1, eps_x_int, dyn.eta_ext1, inp, params)
    # backward dynamics errors d eta'/d mu^T Pi_x eps_x on the 0th order (fixed this step)
    g_dyn = backward_error_int(params.pi_x_int_le * (mu1 - dyn.eta_int1), v4, v5, cfg)
    prior0 = params.prior0
    if cfg.gn_gated_priors:
        prior0 = prior0 + gated_prior_curvature(inp, params, v5)
    terms = {"mu_int1": mu1, "dyn_grad": g_dyn, "prior_curv": prior0, "v5": v5}
    eps_prop = zeroth_order_step(mu_int, fixed, Jp, inp, params, **terms)
    for _ in range(n_iter - 1):
        fixed = extrinsic_fixed_point(mu_int, inp, params)
        Jp = units.pathway_jacobian(fixed.chain)
        eps_prop = zeroth_order_step(mu_int, fixed, Jp, inp, params, **terms)
    err = units.Errors(fixed.eps_ext, eps_prop, fixed.eps_vis, fixed.chain.c, fixed.chain.s)
    new = state._replace(mu_int=mu_int, mu_int1=mu1, mu_ext=fixed.mu_ext, mu_ext1=mu_ext1)
    return new, Inference(err, dyn, mu_ext1 - dyn.eta_ext1, eps_x_int)


SOLVER = Solver("gauss_newton", solve, ext_dynamics_precision)
"""The table entry (:data:`aif_agent.solvers.SOLVERS`)."""

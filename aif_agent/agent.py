"""The deep hybrid active-inference agent: state, one step (Algorithm 3), thin shell.

Algorithm 3 of Appendix A, per env step: every ``n_tau`` steps the discrete model is
updated (Algorithm 4, with the hidden causes from Bayesian model comparison); then the
intrinsic and extrinsic units (Algorithms 5, 6) of the 5 levels x 3 entities are updated
at once; log evidence is accumulated (Algorithm 2); finally the action follows the
proprioceptive prediction errors, ``a_dot = -dg_p/da^T Pi_p eps_p``.

Entities: 0 arm, 1 tool pathway, 2 ball pathway. Levels 0-3 are the joints, level 4 the
virtual (tool) level, which has no arm entity (masked out).

Two solvers for the units (``AgentConfig.ext_solver``):

* ``"jacobi"`` (:func:`inference_sweep`): Algorithms 5 and 6 as written, one Euler step
  of every unit per iteration (optionally with a Gershgorin-damped diagonal
  preconditioner). Information crosses one level per iteration: the lag of SPEC 2.4.
* ``"sweep"`` (:func:`chain_step`, default): the extrinsic units are relaxed to their
  fixed point within the iteration (base-to-tip sweep of predictions, tip-to-base sweep of
  the precision-weighted errors, both as cumulative sums over levels), and each pathway's
  intrinsic update is preconditioned by its damped Gauss-Newton curvature. The first
  temporal order gets the same treatment through the generalised likelihood
  ``x' = J x_i'``, so observed object velocities carry the potential configurations along.

Where intentions act (tuned, SPEC 2.1 allows it): joint space at levels 1-4 (the arm's
joints pursue the potential configuration's, with the target's velocity fed forward),
weak extrinsic intentions at levels 4-5 (paper; they also feed model comparison), and the
ball configuration's virtual link copying the tool pathway's (the real grip).
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from . import bmr, discrete, intentions, units
from .config import AgentConfig
from .kinematics import ANGLE_SCALE, chain_forward, wrap_angle

N_LEVEL, N_ENTITY, N_JOINT = 5, 3, 4
ARM, TOOL, BALL = 0, 1, 2


@dataclass
class Inputs:
    """Normalised observations (angles / 180 deg, lengths / arm length).

    y_prop ``(B, 4)``; y_prop1 ``(B, 4)`` joint velocities per env step; y_vis ``(B, L, E,
    2)`` observed positions placed at their level/entity; y_vis1 same for velocities per env
    step; vis1_mask ``(B, L, E)`` which velocities are observed; touch ``(B,)``.
    """

    y_prop: np.ndarray
    y_prop1: np.ndarray
    y_vis: np.ndarray
    y_vis1: np.ndarray
    vis1_mask: np.ndarray
    touch: np.ndarray


@dataclass
class Params:
    """Static arrays derived from the config (built once)."""

    cfg: AgentConfig
    ent_mask: np.ndarray  # (L, E)
    vis_mask: np.ndarray  # (L, E)
    pi_vis: np.ndarray  # (L, E)
    pi_ext: np.ndarray  # (L, E, 3)
    pi_x_int: np.ndarray  # (E,) intrinsic dynamics precision per entity
    pi_x_int_le: np.ndarray  # (L, E, 1) intrinsic dynamics precision per level and entity
    pi_x_ext: np.ndarray  # (L,) extrinsic dynamics precision per level
    pi_x_ext_le: np.ndarray  # (L, E) extrinsic dynamics precision per level and entity
    curv_int: np.ndarray  # (L, E, 2) curvature of proprioceptive and static priors
    pi_data0: np.ndarray  # (1, L, E, 3) data precisions of the 0th-order chain
    prior0: np.ndarray  # (L, E, 2) prior curvature of the 0th order (sweep solver)
    pi_ext_safe: np.ndarray  # (L, E, 3) extrinsic precisions, no zeros
    rows0: np.ndarray  # (1, E, L * 3) data precision per Jacobian row, 0th order
    prior1: np.ndarray  # (L, E, 2) prior curvature of the first order
    curv_ext: np.ndarray  # (L, E, 3) curvature of visual likelihoods
    eta_len: np.ndarray  # (L, E)
    base: np.ndarray  # (1, 1, E, 3)
    model: discrete.DiscreteModel


@dataclass
class AgentState:
    """Beliefs and discrete variables, all arrays with a leading batch axis."""

    mu_int: np.ndarray  # (B, L, E, 2) [theta, l]
    mu_int1: np.ndarray  # (B, L, E, 2)
    mu_ext: np.ndarray  # (B, L, E, 3) [p_x, p_y, phi]
    mu_ext1: np.ndarray  # (B, L, E, 3)
    log_ev4: np.ndarray  # (B, 3) accumulated log evidence, level 4 (stay, tool, ball)
    log_ev5: np.ndarray  # (B, 2) level 5 (stay, ball)
    v4: np.ndarray  # (B, 3) hidden causes
    v5: np.ndarray  # (B, 2)
    s: np.ndarray  # (B, 6) discrete posterior
    D: np.ndarray  # (B, 6) discrete prior for the next step
    G: np.ndarray  # (B, n_policies)
    q_pi: np.ndarray  # (B, n_policies)
    t: int = 0
    last: dict = field(default_factory=dict)  # last prediction errors etc. (for trace)


def make_params(cfg: AgentConfig) -> Params:
    """Masks, precisions and priors as arrays over (level, entity)."""
    ent_mask = np.ones((N_LEVEL, N_ENTITY))
    ent_mask[4, ARM] = 0.0
    vis_mask = np.zeros((N_LEVEL, N_ENTITY))
    vis_mask[:4, ARM] = 1.0
    vis_mask[3, TOOL] = 1.0  # tool origin at the hand level
    vis_mask[4, TOOL] = 1.0  # tool tip at the virtual level
    vis_mask[4, BALL] = 1.0  # ball at the virtual level
    pi_vis = vis_mask * cfg.pi_vis_obj
    pi_vis[:4, ARM] = cfg.pi_vis_arm
    pi_vis[3, TOOL] = cfg.pi_vis_origin
    pi_ext = np.empty((N_LEVEL, N_ENTITY, 3))
    pi_ext[..., :2] = cfg.pi_ext_pos
    pi_ext[..., 2] = cfg.pi_ext_phi
    pi_ext *= ent_mask[..., None]
    lengths = np.array(cfg.link_lengths) / cfg.arm_length
    eta_len = np.empty((N_LEVEL, N_ENTITY))
    eta_len[:4] = lengths[:, None]
    eta_len[4] = cfg.tool_length / cfg.arm_length
    base = np.zeros((1, 1, N_ENTITY, 3))
    model = discrete.build_model(a_precision=cfg.a_precision, horizon=cfg.horizon)
    pi_x_int = np.array([cfg.pi_x_int, cfg.pi_x_pot, cfg.pi_x_pot])
    pi_x_int_le = np.broadcast_to(pi_x_int[None, :, None], (N_LEVEL, N_ENTITY, 1)).copy()
    pi_x_int_le[4, BALL] = cfg.pi_x_grip
    pi_x_ext = np.full(N_LEVEL, cfg.pi_x_free)
    pi_x_ext[3:] = cfg.pi_x_ext
    # extrinsic dynamics act on the pursuing entities (arm at level 4, tool at 4 and 5)
    pi_x_ext_le = np.zeros((N_LEVEL, N_ENTITY))
    pi_x_ext_le[3, ARM] = cfg.pi_x_ext
    pi_x_ext_le[3:, TOOL] = cfg.pi_x_ext_tool
    curv_int = np.zeros((N_LEVEL, N_ENTITY, 2))
    curv_int[:N_JOINT, ARM, 0] += cfg.pi_prop
    curv_int[:N_JOINT, 1:, 0] += cfg.pi_body
    curv_int[..., 1] += cfg.pi_len
    curv_int[4, TOOL, 0] += cfg.pi_grasp_axis
    curv_int[4, BALL] += cfg.pi_grip
    curv_int[:N_JOINT, TOOL, 0] += cfg.pi_in_hand
    curv_ext = np.zeros((N_LEVEL, N_ENTITY, 3))
    curv_ext[..., :2] += pi_vis[..., None]
    curv_int += 1e-6
    curv_ext += 1e-6
    pi_data0 = np.zeros((1, N_LEVEL, N_ENTITY, 3))
    pi_data0[..., :2] = pi_vis[None, ..., None]
    prior0 = curv_int + 2.0 * cfg.lambda_int ** 2 * pi_x_int_le
    pi_ext_safe = np.maximum(pi_ext, 1e-12)
    return Params(cfg, ent_mask, vis_mask, pi_vis, pi_ext, pi_x_int, pi_x_int_le, pi_x_ext, pi_x_ext_le,
                  curv_int, pi_data0, prior0, pi_ext_safe,
                  pi_data0.transpose(0, 2, 1, 3).reshape(1, N_ENTITY, -1),
                  np.broadcast_to(pi_x_int_le, (N_LEVEL, N_ENTITY, 2)).copy(), curv_ext,
                  eta_len, base, model)


def init_state(params: Params, inp: Inputs) -> AgentState:
    """Beliefs start at the observed arm configuration for every entity (paper, Analysis),
    the virtual link straight with the prior tool length; then ``n_settle`` perception-only
    sweeps infer the potential configurations."""
    cfg = params.cfg
    b = inp.y_prop.shape[0]
    mu_int = np.zeros((b, N_LEVEL, N_ENTITY, 2))
    mu_int[:, :4, :, 0] = inp.y_prop[:, :, None]
    mu_int[:, :, :, 1] = params.eta_len
    mu_int *= params.ent_mask[None, :, :, None]
    mu_ext = chain_forward(mu_int) * params.ent_mask[None, :, :, None]
    n_pi = len(params.model.policies)
    D = np.broadcast_to(params.model.D0, (b, discrete.N_STATES)).copy()
    state = AgentState(
        mu_int=mu_int,
        mu_int1=np.zeros_like(mu_int),
        mu_ext=mu_ext,
        mu_ext1=np.zeros_like(mu_ext),
        log_ev4=np.zeros((b, 3)),
        log_ev5=np.zeros((b, 2)),
        v4=np.broadcast_to(params.model.A4 @ params.model.D0, (b, 3)).copy(),
        v5=np.broadcast_to(params.model.A5 @ params.model.D0, (b, 2)).copy(),
        s=D.copy(),
        D=D,
        G=np.zeros((b, n_pi)),
        q_pi=np.full((b, n_pi), 1.0 / n_pi),
    )
    stay4 = np.zeros((b, 3))
    stay4[:, 0] = 1.0
    stay5 = np.zeros((b, 2))
    stay5[:, 0] = 1.0
    for _ in range(cfg.n_settle):
        if cfg.ext_solver == "sweep":
            chain_step(state, inp, params, stay4, stay5, 1)
        else:
            inference_sweep(state, inp, params, stay4, stay5)
    state.mu_int1[:] = 0.0
    state.mu_ext1[:] = 0.0
    return state


def _dynamics(state: AgentState, params: Params, v4: np.ndarray, v5: np.ndarray) -> dict:
    """Potential dynamics of every level group and their mixtures (``eta'``)."""
    cfg = params.cfg
    ff = cfg.intention_ff
    f4_ext = intentions.potential_dynamics(
        state.mu_ext[:, 3:4], intentions.K_LEVEL4, cfg.lambda_ext, (2,),
    )  # (B, 3, 1, E, 3)
    f5_ext = intentions.potential_dynamics(
        state.mu_ext[:, 4:5], intentions.K_LEVEL5_EXT, cfg.lambda_ext, (2,),
    )  # (B, 2, 1, E, 3)
    eta_ext1 = np.zeros_like(state.mu_ext)
    eta_ext1[:, 3:4] = intentions.mixture(f4_ext, v4)
    eta_ext1[:, 4:5] = intentions.mixture(f5_ext, v5)
    eta_int1 = np.zeros_like(state.mu_int)
    if cfg.intrinsic_intentions:
        f4_int = intentions.potential_dynamics(
            state.mu_int[:, :4, :, :1], intentions.K_LEVEL4_INT, cfg.lambda_int, (0,),
            state.mu_int1[:, :4, :, :1] if ff else None,
        )  # (B, 3, 4, E, 1)
        f5_int = intentions.potential_dynamics(
            state.mu_int[:, 4:5], intentions.K_LEVEL5_INT, cfg.lambda_int, (0,),
            state.mu_int1[:, 4:5] if ff else None,
        )  # (B, 2, 1, E, 2)
        eta_int1[:, :4, :, :1] = intentions.mixture(f4_int, v4)
        eta_int1[:, 4:5] = intentions.mixture(f5_int, v5)
    return {"f4_ext": f4_ext, "f5_ext": f5_ext, "eta_ext1": eta_ext1, "eta_int1": eta_int1}


def inference_sweep(
    state: AgentState, inp: Inputs, params: Params, v4: np.ndarray, v5: np.ndarray
) -> dict:
    """One Euler step of every unit (Algorithms 5 and 6), in place. Returns the errors."""
    cfg = params.cfg
    mu_int, mu_ext = state.mu_int, state.mu_ext
    err = units.prediction_errors(mu_int, mu_ext, params.base, inp.y_prop, inp.y_vis,
                                  params.vis_mask)
    w_ext = params.pi_ext * err.eps_ext
    dyn = _dynamics(state, params, v4, v5)
    eps_x_ext = state.mu_ext1 - dyn["eta_ext1"]
    eps_x_int = state.mu_int1 - dyn["eta_int1"]
    w_x_ext = params.pi_x_ext[:, None, None] * eps_x_ext
    w_x_int = params.pi_x_int_le * eps_x_int

    # d eta'/d mu^T Pi_x eps_x (backward dynamics errors)
    g_ext = np.zeros_like(mu_ext)
    g_ext[:, 3:4] = intentions.mixture_gradient(
        w_x_ext[:, 3:4], intentions.K_LEVEL4, v4, cfg.lambda_ext, cfg.pull_target)
    g_ext[:, 4:5] = intentions.mixture_gradient(
        w_x_ext[:, 4:5], intentions.K_LEVEL5_EXT, v5, cfg.lambda_ext, cfg.pull_target)
    g_int = np.zeros_like(mu_int)
    if cfg.intrinsic_intentions:
        g_int[:, :4, :, :1] = intentions.mixture_gradient(
            w_x_int[:, :4, :, :1], intentions.K_LEVEL4_INT, v4, cfg.lambda_int, cfg.pull_target)
        g_int[:, 4:5] = intentions.mixture_gradient(
            w_x_int[:, 4:5], intentions.K_LEVEL5_INT, v5, cfg.lambda_int, cfg.pull_target)
    prior_int = np.zeros_like(mu_int)
    prior_int[..., 1] = cfg.pi_len * (params.eta_len - mu_int[..., 1])
    if cfg.pi_body > 0:
        theta = mu_int[:, :N_JOINT, :, 0]
        prior_int[:, :N_JOINT, 1:, 0] = cfg.pi_body * wrap_angle(theta[..., :1] - theta[..., 1:])

    d_int, d_int1 = units.intrinsic_update(
        mu_int, state.mu_int1, err, w_ext, cfg.pi_prop, w_x_int, g_int, prior_int)
    d_ext, d_ext1 = units.extrinsic_update(
        mu_int, state.mu_ext1, err, w_ext, params.pi_vis, w_x_ext, g_ext)
    if cfg.pi_ext1 > 0:
        eps_ext1 = units.first_order_errors(mu_int, state.mu_int1, state.mu_ext1,
                                            params.base, err)
        a1, b1 = units.first_order_update(mu_int, err, cfg.pi_ext1 * eps_ext1)
        d_int1 += a1
        d_ext1 += b1
    # first-order observations: object velocities (per env step -> per time unit)
    if cfg.pi_vel_obs > 0:
        d_ext1[..., :2] += cfg.pi_vel_obs * inp.vis1_mask[..., None] * (
            inp.y_vis1 / cfg.step_time - state.mu_ext1[..., :2])

    m = params.ent_mask[None, :, :, None]
    if cfg.precondition:
        # per-variable learning rate = lr / (Gershgorin bound of the local curvature); the
        # first temporal order mu' still advances mu by dt (the D operator, not a gradient)
        c_int, c_ext = units.curvature_bounds(mu_int, err, params.pi_ext)
        lam2 = 2.0 * max(cfg.lambda_int, cfg.lambda_ext) ** 2
        D_int = c_int + params.curv_int + lam2 * params.pi_x_int_le
        D_ext = c_ext + params.curv_ext + lam2 * params.pi_x_ext[:, None, None]
        D_int1 = params.pi_x_int_le + cfg.pi_ext1 * c_int / np.maximum(
            params.pi_ext[..., :2], 1e-12)
        D_ext1 = params.pi_x_ext[:, None, None] + cfg.pi_ext1 * c_ext / np.maximum(params.pi_ext, 1e-12)
        D_ext1[..., :2] += cfg.pi_vel_obs * inp.vis1_mask[..., None]
        lr = cfg.lr
        mu_int += (cfg.dt * state.mu_int1 + lr * (d_int - state.mu_int1) / D_int) * m
        mu_ext += (cfg.dt * state.mu_ext1 + lr * (d_ext - state.mu_ext1) / D_ext) * m
        state.mu_int1 += lr * d_int1 / D_int1 * m
        state.mu_ext1 += lr * d_ext1 / D_ext1 * m
    else:
        mu_int += cfg.dt * d_int * m
        state.mu_int1 += cfg.dt * d_int1 * m
        mu_ext += cfg.dt * d_ext * m
        state.mu_ext1 += cfg.dt * d_ext1 * m
    mu_int[..., 0] = wrap_angle(mu_int[..., 0])
    mu_ext[..., 2] = wrap_angle(mu_ext[..., 2])
    np.clip(mu_int[..., 1], 0.02, 2.0, out=mu_int[..., 1])
    return {"err": err, "dyn": dyn, "eps_x_ext": eps_x_ext, "eps_x_int": eps_x_int}


def _visual_messages(state: AgentState, inp: Inputs, params: Params):
    """Forward predictions of every pathway, visual errors and their tip-to-base messages;
    sets the extrinsic beliefs to their fixed point (prediction + deviations)."""
    chain = units.chain_predictions(state.mu_int)
    eps_vis = (inp.y_vis - chain.pred[..., :2]) * params.vis_mask[..., None]
    force = np.zeros_like(chain.pred)
    force[..., :2] = params.pi_vis[..., None] * eps_vis
    w = units.backward_messages(chain, force)
    eps_ext = w / params.pi_ext_safe
    mu_ext = chain.pred + units.forward_deviations(chain, eps_ext)
    mu_ext[..., 2] = wrap_angle(mu_ext[..., 2])
    state.mu_ext = mu_ext * params.ent_mask[None, :, :, None]
    return chain, w, eps_vis, eps_ext


def _intrinsic_priors(
    state: AgentState, inp: Inputs, params: Params, v5: np.ndarray | None = None
) -> tuple:
    """Gradients of the static priors and of proprioception on the intrinsic 0th order."""
    cfg = params.cfg
    mu_int = state.mu_int
    grad = np.zeros_like(mu_int)
    eps_prop = wrap_angle(inp.y_prop - mu_int[:, :N_JOINT, ARM, 0])
    grad[:, :N_JOINT, ARM, 0] = cfg.pi_prop * eps_prop
    grad[..., 1] = cfg.pi_len * (params.eta_len - mu_int[..., 1])
    if cfg.pi_body > 0:
        theta = mu_int[:, :N_JOINT, :, 0]
        grad[:, :N_JOINT, 1:, 0] += cfg.pi_body * wrap_angle(theta[..., :1] - theta[..., 1:])
    if cfg.pi_grasp_axis > 0:
        # affordance of the free tool: grasped by its origin, in line with the hand, where
        # that posture is reachable (the wrist point behind the origin within reach)
        origin, tip = inp.y_vis[:, 3, TOOL], inp.y_vis[:, 4, TOOL]
        axis = tip - origin
        axis = axis / np.maximum(np.linalg.norm(axis, axis=-1, keepdims=True), 1e-9)
        wrist = origin - params.eta_len[3, ARM] * axis
        reach = 0.95 * params.eta_len[:3, ARM].sum()
        gate = (1.0 - inp.touch) * (np.linalg.norm(wrist, axis=-1) < reach)
        grad[:, 4, TOOL, 0] -= cfg.pi_grasp_axis * gate * wrap_angle(mu_int[:, 4, TOOL, 0])
    if cfg.pi_in_hand > 0:
        # once touch reports the grasp, the tool pathway's body is the arm itself
        theta = mu_int[:, :N_JOINT, :, 0]
        grad[:, :N_JOINT, TOOL, 0] += cfg.pi_in_hand * inp.touch[:, None] * wrap_angle(
            theta[..., ARM] - theta[..., TOOL])
    if cfg.pi_grip > 0 and v5 is not None:
        # reaching the ball, the ball configuration holds the tool as the tool pathway does
        diff = mu_int[:, 4, TOOL] - mu_int[:, 4, BALL]
        diff[:, 0] = wrap_angle(diff[:, 0])
        grad[:, 4, BALL] += cfg.pi_grip * v5[:, 1:2] * diff
    return grad, eps_prop


def chain_step(
    state: AgentState, inp: Inputs, params: Params, v4: np.ndarray, v5: np.ndarray,
    n_iter: int,
) -> dict:
    """One env step of inference in the fast-extrinsic limit (``ext_solver="sweep"``).

    The extrinsic units of Algorithm 6 are relaxed to their fixed point given the
    intrinsic beliefs: a base-to-tip sweep of predictions (``units.chain_predictions``), a
    tip-to-base sweep of the precision-weighted errors (``units.backward_messages``, the
    stationarity condition of Algorithm 6), then ``mu_ext = prediction + deviations``.
    The intrinsic units (Algorithm 5) receive these messages through ``dT/dx_i^T``.

    Order: (1) extrinsic fixed point and potential dynamics ``eta'`` of every unit;
    (2) first temporal order: the same sweeps on the generalised likelihood
    ``x' = J x_i'`` infer the intrinsic velocities from observed object velocities and the
    extrinsic potential dynamics, with the intrinsic potential dynamics as prior
    (Algorithm 5, ``dmu' = -Pi_x eps_x``); (3) ``n_iter`` iterations of the 0th order,
    ``mu += dt mu' + step``, each step the gradient of Algorithm 5 preconditioned by the
    damped Gauss-Newton curvature of its pathway. Returns errors/dynamics for the trace.
    """
    cfg = params.cfg
    m = params.ent_mask[None, :, :, None]
    chain, w, eps_vis, eps_ext = _visual_messages(state, inp, params)
    dyn = _dynamics(state, params, v4, v5)
    Jp = units.pathway_jacobian(chain)

    # ---- first temporal order -------------------------------------------------------
    mu1 = state.mu_int1
    eps_x_int = mu1 - dyn["eta_int1"]
    w_x_int = params.pi_x_int_le * eps_x_int
    vel = units.chain_velocity(chain, mu1)
    eta_ext1 = dyn["eta_ext1"]
    pi_xe = params.pi_x_ext_le  # (L, E)
    force1 = pi_xe[..., None] * (eta_ext1 - vel)
    vis1 = cfg.pi_vel_obs * inp.vis1_mask
    force1[..., :2] += vis1[..., None] * (inp.y_vis1 / cfg.step_time - vel[..., :2])
    w1 = units.backward_messages(chain, force1)
    grad1 = cfg.pi_ext1 * units.intrinsic_messages(chain, w1) - w_x_int
    pi_data1 = np.empty(vis1.shape + (3,))
    pi_data1[...] = pi_xe[None, ..., None]
    pi_data1[..., :2] += vis1[..., None]
    rows1 = cfg.pi_ext1 * pi_data1.transpose(0, 2, 1, 3).reshape(pi_data1.shape[0], N_ENTITY, -1)
    step1 = units.joint_gauss_newton_step(Jp, rows1, grad1 * m, params.prior1, cfg.gn_damping)
    mu1 += cfg.lr * step1 * m
    state.mu_ext1 = (vel + units.forward_deviations(chain, w1 / max(cfg.pi_ext1, 1e-12))) * m

    # backward dynamics errors d eta'/d mu^T Pi_x eps_x on the 0th order (fixed this step)
    g_dyn = np.zeros_like(state.mu_int)
    if cfg.intrinsic_intentions:
        w_x_int = params.pi_x_int_le * (mu1 - dyn["eta_int1"])
        g_dyn[:, :N_JOINT, :, :1] = intentions.mixture_gradient(
            w_x_int[:, :N_JOINT, :, :1], intentions.K_LEVEL4_INT, v4, cfg.lambda_int,
            cfg.pull_target)
        g_dyn[:, 4:5] = intentions.mixture_gradient(
            w_x_int[:, 4:5], intentions.K_LEVEL5_INT, v5, cfg.lambda_int, cfg.pull_target)

    # ---- 0th order iterations ---------------------------------------------------------
    eps_prop = None
    for k in range(n_iter):
        if k > 0:
            chain, w, eps_vis, eps_ext = _visual_messages(state, inp, params)
            Jp = units.pathway_jacobian(chain)
        grad, eps_prop = _intrinsic_priors(state, inp, params, v5)
        grad += units.intrinsic_messages(chain, w) + g_dyn
        step0 = units.joint_gauss_newton_step(Jp, params.rows0, grad * m, params.prior0,
                                              cfg.gn_damping)
        if cfg.gn_max_step > 0:
            # trust region: bound each pathway's joint-space step (per iteration)
            norm = np.sqrt((step0[..., 0] ** 2).sum(axis=1, keepdims=True))  # (B, 1, E)
            step0 = step0 * np.minimum(1.0, cfg.gn_max_step / np.maximum(norm, 1e-12))[..., None]
        state.mu_int += (cfg.dt * mu1 + cfg.lr * step0) * m
        state.mu_int[..., 0] = wrap_angle(state.mu_int[..., 0])
        np.clip(state.mu_int[..., 1], 0.02, 2.0, out=state.mu_int[..., 1])
    err = units.Errors(eps_ext, eps_prop, eps_vis, chain.c, chain.s)
    return {"err": err, "dyn": dyn, "eps_x_ext": state.mu_ext1 - eta_ext1,
            "eps_x_int": eps_x_int}


def accumulate_evidence(state: AgentState, params: Params, dyn: dict) -> None:
    """Algorithm 2 on the first temporal order of the extrinsic units of levels 4 and 5."""
    cfg = params.cfg
    P, Pi = cfg.pi_bmr_post, cfg.pi_x_ext
    state.log_ev4 += cfg.step_time * bmr.log_evidence(
        state.mu_ext1[:, 3], dyn["eta_ext1"][:, 3], dyn["f4_ext"][:, :, 0], P, Pi, Pi,
        include_logdet=False)
    state.log_ev5 += cfg.step_time * bmr.log_evidence(
        state.mu_ext1[:, 4, 1:], dyn["eta_ext1"][:, 4, 1:], dyn["f5_ext"][:, :, 0, 1:], P, Pi,
        Pi, include_logdet=False)


def discrete_step(state: AgentState, inp: Inputs, params: Params) -> None:
    """Algorithm 4: hidden causes by model comparison, state inference, planning, prior."""
    cfg, model = params.cfg, params.model
    v4 = bmr.hidden_causes(model.A4, state.s, state.log_ev4, cfg.gain_prior, cfg.gain_evidence)
    v5 = bmr.hidden_causes(model.A5, state.s, state.log_ev5, cfg.gain_prior, cfg.gain_evidence)
    s, G, q_pi, D = discrete.update(state.D, v4, v5, inp.touch, model, cfg.w_bmc,
                                    cfg.gamma_policy)
    state.s, state.G, state.q_pi, state.D = s, G, q_pi, D
    state.v4 = discrete.batched_matvec(model.A4, D)
    state.v5 = discrete.batched_matvec(model.A5, D)
    state.log_ev4[:] = 0.0
    state.log_ev5[:] = 0.0


def step(state: AgentState, inp: Inputs, params: Params) -> np.ndarray:
    """One env step of Algorithm 3. Returns the env action ``(B, 4)`` in [-1, 1]."""
    cfg = params.cfg
    if state.t % cfg.n_tau == 0:
        discrete_step(state, inp, params)
    out = None
    if cfg.ext_solver == "sweep":
        out = chain_step(state, inp, params, state.v4, state.v5, cfg.n_iter)
    else:
        for _ in range(cfg.n_iter):
            out = inference_sweep(state, inp, params, state.v4, state.v5)
    accumulate_evidence(state, params, out["dyn"])
    state.t += 1
    # action: a_dot = -dy_p/da^T Pi_p eps_p with eps_p = y_p - theta_0 (dy_p/da = 1), plus
    # the feed-forward of the belief's first order (generalised proprioceptive prediction)
    eps_p = wrap_angle(inp.y_prop - state.mu_int[:, :N_JOINT, ARM, 0])
    cmd = -cfg.action_gain * cfg.pi_prop * eps_p + cfg.action_ff * cfg.step_time * (
        state.mu_int1[:, :N_JOINT, ARM, 0])
    action = np.clip(cmd * ANGLE_SCALE / cfg.max_joint_speed, -1.0, 1.0)
    state.last = {**out, "eps_prop": eps_p, "action": action}
    return action


def perceive(state: AgentState, inp: Inputs, params: Params) -> dict:
    """Perception only: ``n_iter`` inference iterations with every hidden cause at
    'stay' (no intention), no discrete update and no action. Returns the last errors."""
    b = inp.y_prop.shape[0]
    stay4 = np.zeros((b, 3))
    stay4[:, 0] = 1.0
    stay5 = np.zeros((b, 2))
    stay5[:, 0] = 1.0
    if params.cfg.ext_solver == "sweep":
        out = chain_step(state, inp, params, stay4, stay5, params.cfg.n_iter)
    else:
        for _ in range(params.cfg.n_iter):
            out = inference_sweep(state, inp, params, stay4, stay5)
    state.last = {**out, "eps_prop": out["err"].eps_prop}
    return out


class AIFAgent:
    """Deep hybrid active-inference agent for a batch of ToolReach trials (SPEC 2.3).

    ``reset(obs)`` and ``act(obs)`` take env dict observations with a leading batch axis
    (as ``gym.make_vec`` returns them; a single unbatched observation also works for
    ``batch_size=1``); ``act`` returns ``(batch, 4)`` actions in [-1, 1]; ``trace()``
    returns beliefs, errors, evidences, hidden causes, discrete states and policies.
    """

    def __init__(self, config: AgentConfig | None = None, batch_size: int = 1) -> None:
        self.config = config or AgentConfig()
        self.batch_size = int(batch_size)
        self.params = make_params(self.config)
        self.state: AgentState | None = None

    def _inputs(self, obs: dict) -> Inputs:
        from .adapter import observation_to_inputs

        return observation_to_inputs(obs, self.config, self.batch_size)

    def reset(self, obs: dict) -> None:
        """Start new trials from their first observations."""
        self.state = init_state(self.params, self._inputs(obs))

    def act(self, obs: dict) -> np.ndarray:
        """One env step of perception, planning and action; ``(batch, 4)`` actions."""
        if self.state is None:
            self.reset(obs)
        return step(self.state, self._inputs(obs), self.params)

    def perceive(self, obs: dict) -> None:
        """Update the beliefs from ``obs`` without intentions or action (perception only)."""
        if self.state is None:
            self.reset(obs)
        perceive(self.state, self._inputs(obs), self.params)

    def trace(self) -> dict[str, np.ndarray]:
        """Copies of the current beliefs and discrete variables (for plots).

        Keys: ``mu_int, mu_int1, mu_ext, mu_ext1`` (normalised units), ``hand_px`` (arm
        entity's belief of the hand, px), ``log_ev4, log_ev5, v4, v5, s, D, G, q_pi``,
        ``eps_ext, eps_vis, eps_prop`` (last sweep), ``action``.
        """
        if self.state is None:
            return {}
        st = self.state
        out = {f.name: np.array(getattr(st, f.name)) for f in fields(st)
               if isinstance(getattr(st, f.name), np.ndarray)}
        out["hand_px"] = st.mu_ext[:, 3, ARM, :2] * self.config.arm_length
        if st.last:
            out["eps_ext"] = st.last["err"].eps_ext.copy()
            out["eps_vis"] = st.last["err"].eps_vis.copy()
            out["eps_prop"] = st.last["eps_prop"].copy()
            if "action" in st.last:
                out["action"] = st.last["action"].copy()
        return out

"""The agent's state (beliefs and discrete variables) and its static parameters.

Shapes: ``B`` batch, ``L`` = 5 levels (0-3 the joints, 4 the virtual tool level; the paper's
levels 1-5), ``E`` = 3 entities (pathways): the arm, the potential configuration for the
tool, the potential configuration for the ball. The virtual level has no arm entity (masked
out by ``Params.ent_mask``).

Arrays index levels from 0, the paper counts them from 1: :data:`HAND_LEVEL` (index 3) is the
paper's level 4 and :data:`VIRTUAL_LEVEL` (index 4) its level 5, the two levels where the
intentions act and whose hidden causes are ``v4`` and ``v5``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import discrete
from .config import AgentConfig

__all__ = [
    "ARM",
    "BALL",
    "HAND_LEVEL",
    "HAND_SLICE",
    "N_ENTITY",
    "N_JOINT",
    "N_LEVEL",
    "TOOL",
    "VIRTUAL_LEVEL",
    "VIRTUAL_SLICE",
    "AgentState",
    "Params",
    "intrinsic_update_mask",
    "make_params",
    "stay_causes",
]

N_LEVEL, N_ENTITY, N_JOINT = 5, 3, 4
ARM, TOOL, BALL = 0, 1, 2
HAND_LEVEL = 3
"""The paper's level 4: the arm's last link, whose end is the hand (the tool's origin is seen
here, and the hand's extrinsic intentions act here). Levels ``:HAND_LEVEL`` are the links
before it, ``HAND_LEVEL:`` the paper's levels 4 and 5."""
VIRTUAL_LEVEL = 4
"""The paper's level 5: the virtual link from the hand to the tool's tip (tool pathway) or to
the ball (ball pathway); it has no arm entity."""
HAND_SLICE = slice(HAND_LEVEL, HAND_LEVEL + 1)
"""The hand level as a slice (keeps the level axis: ``mu_ext[:, HAND_SLICE]`` is ``(B, 1, E, 3)``)."""
VIRTUAL_SLICE = slice(VIRTUAL_LEVEL, VIRTUAL_LEVEL + 1)
"""The virtual level as a slice (keeps the level axis)."""


@dataclass(frozen=True)
class Params:
    """Static arrays derived from the config (built once by :func:`make_params`)."""

    cfg: AgentConfig
    ent_mask: np.ndarray  # (L, E)
    # (L, E, 2) which intrinsic variables the solvers update (:func:`intrinsic_update_mask`)
    int_mask: np.ndarray
    vis_mask: np.ndarray  # (L, E)
    pi_vis: np.ndarray  # (L, E)
    pi_ext: np.ndarray  # (L, E, 3)
    pi_x_int: np.ndarray  # (E,) intrinsic dynamics precision per entity
    pi_x_int_le: np.ndarray  # (L, E, 1) intrinsic dynamics precision per level and entity
    pi_x_ext: np.ndarray  # (L,) extrinsic dynamics precision per level
    pi_x_ext_le: np.ndarray  # (L, E) extrinsic dynamics precision per level and entity
    # (L, E, 2) curvature of proprioception and the static priors (AgentConfig.gn_gated_priors)
    curv_int: np.ndarray
    pi_data0: np.ndarray  # (1, L, E, 3) data precisions of the 0th-order chain
    prior0: np.ndarray  # (L, E, 2) prior curvature of the 0th order (Gauss-Newton solver)
    pi_ext_safe: np.ndarray  # (L, E, 3) extrinsic precisions, no zeros
    rows0: np.ndarray  # (1, E, L * 3) data precision per Jacobian row, 0th order
    prior1: np.ndarray  # (L, E, 2) prior curvature of the first order
    curv_ext: np.ndarray  # (L, E, 3) curvature of visual likelihoods
    eta_len: np.ndarray  # (L, E)
    base: np.ndarray  # (1, 1, E, 3)
    model: discrete.DiscreteModel


class AgentState(NamedTuple):
    """Beliefs and discrete variables, all arrays with a leading batch axis.

    Immutable (a ``NamedTuple``, as optax's states): the step functions return a new state
    (``state._replace(...)``) and never write into the arrays of the one they are given.
    """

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
    G: np.ndarray  # (B, n_policies) expected free energy
    q_pi: np.ndarray  # (B, n_policies) policy posterior
    t: int = 0  # env steps taken
    a: np.ndarray | None = None  # (B, 4) last action (env units), kept with action_integrate


def make_params(cfg: AgentConfig) -> Params:
    """Masks, precisions and priors as arrays over (level, entity), built once per config."""
    ent_mask, vis_mask = _masks()
    pi_vis = _visual_precisions(cfg, vis_mask)
    pi_ext = _extrinsic_precisions(cfg, ent_mask)
    pi_x_int, pi_x_int_le = _intrinsic_dynamics_precisions(cfg, ent_mask)
    pi_x_ext, pi_x_ext_le = _extrinsic_dynamics_precisions(cfg, ent_mask)
    curv_int, curv_ext = _curvatures(cfg, pi_vis)
    # the Gauss-Newton solver's data and prior precisions (aif_agent.solvers.gauss_newton)
    pi_data0 = np.zeros((1, N_LEVEL, N_ENTITY, 3))
    pi_data0[..., :2] = pi_vis[None, ..., None]
    return Params(
        cfg=cfg,
        ent_mask=ent_mask,
        int_mask=intrinsic_update_mask(cfg, ent_mask),
        vis_mask=vis_mask,
        pi_vis=pi_vis,
        pi_ext=pi_ext,
        pi_x_int=pi_x_int,
        pi_x_int_le=pi_x_int_le,
        pi_x_ext=pi_x_ext,
        pi_x_ext_le=pi_x_ext_le,
        curv_int=curv_int,
        pi_data0=pi_data0,
        prior0=curv_int + 2.0 * cfg.lambda_int**2 * pi_x_int_le,
        pi_ext_safe=np.maximum(pi_ext, 1e-12),
        rows0=pi_data0.transpose(0, 2, 1, 3).reshape(1, N_ENTITY, -1),
        prior1=np.broadcast_to(pi_x_int_le, (N_LEVEL, N_ENTITY, 2)).copy(),
        curv_ext=curv_ext,
        eta_len=_length_priors(cfg),
        base=np.zeros((1, 1, N_ENTITY, 3)),
        model=_discrete_model(cfg),
    )


def _masks() -> tuple[np.ndarray, np.ndarray]:
    """``(ent_mask, vis_mask)``, both ``(L, E)``: which units exist (the virtual level has no
    arm entity) and which extrinsic units see an observed position."""
    ent_mask = np.ones((N_LEVEL, N_ENTITY))
    ent_mask[VIRTUAL_LEVEL, ARM] = 0.0
    vis_mask = np.zeros((N_LEVEL, N_ENTITY))
    vis_mask[:N_JOINT, ARM] = 1.0
    vis_mask[HAND_LEVEL, TOOL] = 1.0  # tool origin at the hand level
    vis_mask[VIRTUAL_LEVEL, TOOL] = 1.0  # tool tip at the virtual level
    vis_mask[VIRTUAL_LEVEL, BALL] = 1.0  # ball at the virtual level
    return ent_mask, vis_mask


def intrinsic_update_mask(cfg: AgentConfig, ent_mask: np.ndarray) -> np.ndarray:
    """``(L, E, 2)``: 1 where a solver updates an intrinsic variable ``[theta, l]``, else 0.

    Every joint angle of every unit that exists (``ent_mask`` ``(L, E)``); no length of the
    body's links (levels 1-4: the arm's lengths are known, as in the authors' code of the
    paper, whose length learning rate is 0); the virtual link's length unless
    ``cfg.infer_tool_length`` is off. Both solvers apply it: the Gauss-Newton step has no
    column for a frozen length (:func:`aif_agent.units.joint_gauss_newton_step`), the Jacobi
    step multiplies its update by this mask.
    """
    mask = np.repeat(ent_mask[..., None], 2, axis=-1)
    mask[:N_JOINT, :, 1] = 0.0
    if not cfg.infer_tool_length:
        mask[VIRTUAL_LEVEL, :, 1] = 0.0
    return mask


def _visual_precisions(cfg: AgentConfig, vis_mask: np.ndarray) -> np.ndarray:
    """``pi_vis`` ``(L, E)``: the arm's own links, the tool's origin and the other objects."""
    pi_vis = vis_mask * cfg.pi_vis_obj
    pi_vis[:N_JOINT, ARM] = cfg.pi_vis_arm
    pi_vis[HAND_LEVEL, TOOL] = cfg.pi_vis_origin
    return pi_vis


def _extrinsic_precisions(cfg: AgentConfig, ent_mask: np.ndarray) -> np.ndarray:
    """``pi_ext`` ``(L, E, 3)``: precisions of the extrinsic likelihood (positions, angle)."""
    pi_ext = np.empty((N_LEVEL, N_ENTITY, 3))
    pi_ext[..., :2] = cfg.pi_ext_pos
    pi_ext[..., 2] = cfg.pi_ext_phi
    pi_ext *= ent_mask[..., None]
    return pi_ext


def _intrinsic_dynamics_precisions(cfg: AgentConfig, ent_mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(pi_x_int (E,), pi_x_int_le (L, E, 1))``: the arm's and the potential configurations'
    intrinsic dynamics precision, and per unit (the ball configuration's virtual link apart)."""
    pi_x_int = np.array([cfg.pi_x_int, cfg.pi_x_pot, cfg.pi_x_pot])
    pi_x_int_le = np.broadcast_to(pi_x_int[None, :, None], (N_LEVEL, N_ENTITY, 1)).copy()
    pi_x_int_le[VIRTUAL_LEVEL, BALL] = cfg.pi_x_grip
    pi_x_int_le *= ent_mask[..., None]
    return pi_x_int, pi_x_int_le


def _extrinsic_dynamics_precisions(cfg: AgentConfig, ent_mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(pi_x_ext (L,), pi_x_ext_le (L, E))``: extrinsic dynamics precision per level, and of
    every unit (both solvers): levels 1-3 ``pi_x_free``; at levels 4-5 the pursuing entities
    (arm at 4, tool pathway at 4 and 5) and the others."""
    pi_x_ext = np.full(N_LEVEL, cfg.pi_x_free)
    pi_x_ext[HAND_LEVEL:] = cfg.pi_x_ext
    pi_x_ext_le = np.full((N_LEVEL, N_ENTITY), cfg.pi_x_free)
    pi_x_ext_le[HAND_LEVEL:] = cfg.pi_x_target
    pi_x_ext_le[HAND_LEVEL, ARM] = cfg.pi_x_ext
    pi_x_ext_le[HAND_LEVEL:, TOOL] = cfg.pi_x_ext_tool
    pi_x_ext_le *= ent_mask
    return pi_x_ext, pi_x_ext_le


def _curvatures(cfg: AgentConfig, pi_vis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(curv_int (L, E, 2), curv_ext (L, E, 3))``: curvature of proprioception and the static
    priors on the intrinsic units, and of the visual likelihoods on the extrinsic ones (each
    plus 1e-6, so that no unit has none)."""
    curv_int = np.zeros((N_LEVEL, N_ENTITY, 2))
    curv_int[:N_JOINT, ARM, 0] += cfg.pi_prop
    curv_int[:N_JOINT, 1:, 0] += cfg.pi_body
    curv_int[..., 1] += cfg.pi_len
    if not cfg.gn_gated_priors:
        # the fixed preconditioner: the gated priors' curvature at full weight (with
        # gn_gated_priors the solvers add aif_agent.priors.gated_prior_curvature per step)
        curv_int[VIRTUAL_LEVEL, TOOL, 0] += cfg.pi_grasp_axis
        curv_int[VIRTUAL_LEVEL, BALL] += cfg.pi_grip
        curv_int[:N_JOINT, TOOL, 0] += cfg.pi_in_hand
    curv_ext = np.zeros((N_LEVEL, N_ENTITY, 3))
    curv_ext[..., :2] += pi_vis[..., None]
    curv_int += 1e-6
    curv_ext += 1e-6
    return curv_int, curv_ext


def _length_priors(cfg: AgentConfig) -> np.ndarray:
    """``eta_len`` ``(L, E)``: the prior link lengths (the body's, then the tool's), arm lengths."""
    lengths = np.array(cfg.link_lengths) / cfg.arm_length
    eta_len = np.empty((N_LEVEL, N_ENTITY))
    eta_len[:N_JOINT] = lengths[:, None]
    eta_len[VIRTUAL_LEVEL] = cfg.tool_length / cfg.arm_length
    return eta_len


def _discrete_model(cfg: AgentConfig) -> discrete.DiscreteModel:
    """The discrete model of Algorithms 1 and 4 with the config's constants."""
    return discrete.build_model(
        a_precision=cfg.a_precision,
        touch_precision=cfg.touch_precision,
        b_success=cfg.b_success,
        c_ball=cfg.pref_ball,
        c_tool=cfg.pref_tool,
        horizon=cfg.horizon,
        d0_other=cfg.d0_other,
        position_only=cfg.transitions == "position_only",
    )


def stay_causes(batch_size: int) -> tuple[np.ndarray, np.ndarray]:
    """Hidden causes ``(v4 (B, 3), v5 (B, 2))`` with all weight on 'stay' (no intention)."""
    stay4 = np.zeros((batch_size, 3))
    stay4[:, 0] = 1.0
    stay5 = np.zeros((batch_size, 2))
    stay5[:, 0] = 1.0
    return stay4, stay5

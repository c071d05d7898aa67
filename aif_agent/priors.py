"""Static priors on the intrinsic 0th order, shared by both solvers.

The paper's units have no static prior on the intrinsic beliefs; these are the tuned ones
(:class:`aif_agent.config.AgentConfig`, each 0 in the paper preset): the virtual link's
length (``pi_len``), the potential configurations' posture (``pi_body``), the tool's
affordance of an in-line grip (``pi_grasp_axis``), the tool pathway held by the arm once
touch reports the grasp (``pi_in_hand``) and the ball configuration holding the tool as the
tool pathway does (``pi_grip``). Both :mod:`aif_agent.solvers.gauss_newton` and
:mod:`aif_agent.solvers.jacobi` add :func:`static_prior_gradient` to Algorithm 5's
0th-order gradient, so the solver is the only difference between them.
"""

from __future__ import annotations

import numpy as np

from .kinematics import nearest_grip, wrap_angle
from .observations import Inputs
from .state import ARM, BALL, HAND_LEVEL, N_JOINT, TOOL, VIRTUAL_LEVEL, Params

__all__ = ["gated_prior_curvature", "static_prior_gradient"]


def static_prior_gradient(
    mu_int: np.ndarray,
    inp: Inputs,
    params: Params,
    v5: np.ndarray | None = None,
) -> np.ndarray:
    """Gradient ``-d/dmu_int`` of the static priors' free energy, ``(B, L, E, 2)``.

    mu_int ``(B, L, E, 2)``; v5 ``(B, 2)`` the level-5 hidden causes (``pi_grip`` acts with
    the weight of 'reach ball'; without ``v5`` it is off).
    """
    cfg = params.cfg
    grad = np.zeros_like(mu_int)
    grad[..., 1] = cfg.pi_len * (params.eta_len - mu_int[..., 1])
    if cfg.pi_body > 0:
        theta = mu_int[:, :N_JOINT, :, 0]
        grad[:, :N_JOINT, 1:, 0] += cfg.pi_body * wrap_angle(theta[..., :1] - theta[..., 1:])
    if cfg.pi_grasp_axis > 0:
        # affordance of the free tool: grasped by its origin, as nearly in line with the hand
        # as the arm's reach allows (the wrist point behind the origin within reach)
        origin, tip = inp.y_vis[:, HAND_LEVEL, TOOL], inp.y_vis[:, VIRTUAL_LEVEL, TOOL]
        axis = tip - origin
        grip = nearest_grip(
            origin,
            np.arctan2(axis[:, 1], axis[:, 0]) / np.pi,
            params.eta_len[HAND_LEVEL, ARM],
            cfg.grasp_axis_reach * params.eta_len[:HAND_LEVEL, ARM].sum(),
        )
        grad[:, VIRTUAL_LEVEL, TOOL, 0] += (
            cfg.pi_grasp_axis * (1.0 - inp.touch) * wrap_angle(grip - mu_int[:, VIRTUAL_LEVEL, TOOL, 0])
        )
    if cfg.pi_in_hand > 0:
        # once touch reports the grasp, the tool pathway's body is the arm itself
        theta = mu_int[:, :N_JOINT, :, 0]
        grad[:, :N_JOINT, TOOL, 0] += (
            cfg.pi_in_hand * inp.touch[:, None] * wrap_angle(theta[..., ARM] - theta[..., TOOL])
        )
    if cfg.pi_grip > 0 and v5 is not None:
        # reaching the ball, the ball configuration holds the tool as the tool pathway does
        diff = mu_int[:, VIRTUAL_LEVEL, TOOL] - mu_int[:, VIRTUAL_LEVEL, BALL]
        diff[:, 0] = wrap_angle(diff[:, 0])
        grad[:, VIRTUAL_LEVEL, BALL] += cfg.pi_grip * v5[:, 1:2] * diff
    return grad


def gated_prior_curvature(inp: Inputs, params: Params, v5: np.ndarray | None = None) -> np.ndarray:
    """Curvature ``(B, L, E, 2)`` of the static priors that act under a gate, with the gate's
    weight: the grasp axis while the tool is free (``1 - touch``), the tool pathway held by
    the arm once touch reports the grasp (``touch``), the grip with the weight of 'reach
    ball' (``v5``; off without it). With ``AgentConfig.gn_gated_priors`` the solvers add it
    to the other priors' curvature (``Params.curv_int``), so that a prior that is off does not
    damp the step.
    """
    cfg = params.cfg
    curv = np.zeros((inp.touch.shape[0], *params.curv_int.shape))
    curv[:, VIRTUAL_LEVEL, TOOL, 0] = cfg.pi_grasp_axis * (1.0 - inp.touch)
    curv[:, :N_JOINT, TOOL, 0] = cfg.pi_in_hand * inp.touch[:, None]
    if v5 is not None:
        curv[:, VIRTUAL_LEVEL, BALL] = cfg.pi_grip * v5[:, 1:2]
    return curv

"""Where the intentions act in the hierarchy: the priors ``eta'`` of the first temporal order
and the backward dynamics errors they send to the 0th order.

The paper puts extrinsic intentions at levels 4 and 5 (reach tool, reach ball; they also
feed model comparison, Algorithm 2). Tuned, and allowed by the paper ("similar functions can
be defined at every level"): intrinsic intentions in joint space at levels 1-4 (the arm's
joints pursue the potential configuration's, with the target's velocity fed forward when
``intention_ff``) and at level 5 (the ball configuration's virtual link copies the tool
pathway's, the real grip). The intentions themselves are :mod:`aif_agent.intentions`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from . import intentions
from .config import AgentConfig
from .state import ARM, HAND_LEVEL, HAND_SLICE, N_JOINT, VIRTUAL_SLICE

__all__ = ["Dynamics", "backward_error_ext", "backward_error_int", "level_dynamics"]


class Dynamics(NamedTuple):
    """Potential dynamics of one step and their mixtures.

    f4_ext ``(B, 3, 1, E, 3)``: ``f_m`` of level 4's extrinsic units for each cause (stay,
    reach tool, reach ball); f5_ext ``(B, 2, 1, E, 3)``: level 5 (stay, reach ball);
    eta_ext1 ``(B, L, E, 3)`` and eta_int1 ``(B, L, E, 2)``: the priors of the first temporal
    order, ``eta' = sum_m v_m f_m(mu)`` (zero where no intention acts); f4_int
    ``(B, 3, 4, E, 1)`` and f5_int ``(B, 2, 1, E, 2)``: the intrinsic ``f_m`` of levels 1-4
    (joint angles, the level-4 causes) and of level 5 (``None`` without intrinsic
    intentions).
    """

    f4_ext: np.ndarray
    f5_ext: np.ndarray
    eta_ext1: np.ndarray
    eta_int1: np.ndarray
    f4_int: np.ndarray | None = None
    f5_int: np.ndarray | None = None


def level_dynamics(
    mu_int: np.ndarray,
    mu_int1: np.ndarray,
    mu_ext: np.ndarray,
    v4: np.ndarray,
    v5: np.ndarray,
    cfg: AgentConfig,
) -> Dynamics:
    """Potential dynamics of every level group (:func:`aif_agent.intentions.potential_dynamics`)
    and their Bayesian model averages ``eta'`` (:func:`aif_agent.intentions.mixture`).

    mu_int, mu_int1 ``(B, L, E, 2)``, mu_ext ``(B, L, E, 3)``; v4 ``(B, 3)``, v5 ``(B, 2)``
    the hidden causes of levels 4 and 5 (paper eq. for ``eta'_{x,e}``).
    """
    pre = _pre_grasp(mu_ext, cfg)
    f4_ext, f5_ext = _extrinsic_potential_dynamics(mu_ext, pre, cfg)
    eta_ext1 = np.zeros_like(mu_ext)
    eta_ext1[:, HAND_SLICE] = intentions.mixture(f4_ext, v4)
    eta_ext1[:, VIRTUAL_SLICE] = intentions.mixture(f5_ext, v5)
    eta_int1 = np.zeros_like(mu_int)
    f4_int = f5_int = None
    if cfg.intrinsic_intentions:
        f4_int, f5_int = _intrinsic_potential_dynamics(mu_int, mu_int1, pre, cfg)
        eta_int1[:, :N_JOINT, :, :1] = intentions.mixture(f4_int, v4)
        eta_int1[:, VIRTUAL_SLICE] = intentions.mixture(f5_int, v5)
    return Dynamics(f4_ext, f5_ext, eta_ext1, eta_int1, f4_int, f5_int)


def _pre_grasp(mu_ext: np.ndarray, cfg: AgentConfig) -> tuple[np.ndarray, np.ndarray] | None:
    """The reach-tool intention's pre-grasp offsets (:func:`aif_agent.intentions.pre_grasp_offsets`,
    ``(d_ext (B, 3), d_theta (B, 4))``: behind the tool on its axis, for the arm entity), or
    ``None`` when ``pre_grasp_distance`` is 0."""
    if not cfg.pre_grasp_distance > 0:
        return None
    unit = cfg.arm_length
    return intentions.pre_grasp_offsets(
        mu_ext,
        cfg.pre_grasp_distance / unit,
        cfg.pre_grasp_angle / 180.0,
        cfg.link_lengths[HAND_LEVEL] / unit,
        cfg.grasp_axis_reach * sum(cfg.link_lengths[:HAND_LEVEL]) / unit,
    )


def _extrinsic_potential_dynamics(
    mu_ext: np.ndarray, pre: tuple[np.ndarray, np.ndarray] | None, cfg: AgentConfig
) -> tuple[np.ndarray, np.ndarray]:
    """``(f4_ext (B, 3, 1, E, 3), f5_ext (B, 2, 1, E, 3))``: the extrinsic ``f_m`` of the
    hand and virtual levels (reach tool aims at the pre-grasp state ``pre`` when given)."""
    f4_ext = intentions.potential_dynamics(
        mu_ext[:, HAND_SLICE],
        intentions.K_LEVEL4,
        cfg.lambda_ext,
        (2,),
    )
    f5_ext = intentions.potential_dynamics(
        mu_ext[:, VIRTUAL_SLICE],
        intentions.K_LEVEL5_EXT,
        cfg.lambda_ext,
        (2,),
    )
    if pre is not None:
        f4_ext[:, intentions.TOOL, 0, ARM] += cfg.lambda_ext * pre[0]
    return f4_ext, f5_ext


def _intrinsic_potential_dynamics(
    mu_int: np.ndarray, mu_int1: np.ndarray, pre: tuple[np.ndarray, np.ndarray] | None, cfg: AgentConfig
) -> tuple[np.ndarray, np.ndarray]:
    """``(f4_int (B, 3, 4, E, 1), f5_int (B, 2, 1, E, 2))``: the intrinsic ``f_m`` of levels
    1-4 (joint angles, the level-4 causes) and of level 5, with the targets' own first order
    fed forward when ``intention_ff``."""
    ff = cfg.intention_ff
    k4, k5 = intentions.INTRINSIC_TARGETS[cfg.intention_targets]
    f4_int = intentions.potential_dynamics(
        mu_int[:, :N_JOINT, :, :1],
        k4,
        cfg.lambda_int,
        (0,),
        mu_int1[:, :N_JOINT, :, :1] if ff else None,
    )
    if pre is not None:
        f4_int[:, intentions.TOOL, :, ARM, 0] += cfg.lambda_int * pre[1]
    f5_int = intentions.potential_dynamics(
        mu_int[:, VIRTUAL_SLICE],
        k5,
        cfg.lambda_int,
        (0,),
        mu_int1[:, VIRTUAL_SLICE] if ff else None,
    )
    return f4_int, f5_int


def backward_error_ext(w_x_ext: np.ndarray, v4: np.ndarray, v5: np.ndarray, cfg: AgentConfig) -> np.ndarray:
    """Backward dynamics error ``d eta'/d mu_ext^T Pi_x eps_x`` of the extrinsic units (the
    last term of Algorithm 6's 0th-order update), ``(B, L, E, 3)``.

    w_x_ext: precision-weighted dynamics errors ``Pi_x (mu_ext1 - eta'_ext)`` ``(B, L, E, 3)``;
    nonzero at levels 4 and 5, where the extrinsic intentions act.
    """
    g = np.zeros_like(w_x_ext)
    g[:, HAND_SLICE] = intentions.mixture_gradient(
        w_x_ext[:, HAND_SLICE], intentions.K_LEVEL4, v4, cfg.lambda_ext, cfg.pull_target
    )
    g[:, VIRTUAL_SLICE] = intentions.mixture_gradient(
        w_x_ext[:, VIRTUAL_SLICE], intentions.K_LEVEL5_EXT, v5, cfg.lambda_ext, cfg.pull_target
    )
    return g


def backward_error_int(w_x_int: np.ndarray, v4: np.ndarray, v5: np.ndarray, cfg: AgentConfig) -> np.ndarray:
    """Backward dynamics error ``d eta'/d mu_int^T Pi_x eps_x`` of the intrinsic units (the
    last term of Algorithm 5's 0th-order update), ``(B, L, E, 2)``; zero without intrinsic
    intentions.

    w_x_int: precision-weighted dynamics errors ``Pi_x (mu_int1 - eta'_int)`` ``(B, L, E, 2)``.
    """
    g = np.zeros_like(w_x_int)
    if cfg.intrinsic_intentions:
        k4, k5 = intentions.INTRINSIC_TARGETS[cfg.intention_targets]
        g[:, :N_JOINT, :, :1] = intentions.mixture_gradient(
            w_x_int[:, :N_JOINT, :, :1], k4, v4, cfg.lambda_int, cfg.pull_target
        )
        g[:, VIRTUAL_SLICE] = intentions.mixture_gradient(
            w_x_int[:, VIRTUAL_SLICE], k5, v5, cfg.lambda_int, cfg.pull_target
        )
    return g

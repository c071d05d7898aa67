"""Potential dynamics (intentions) and their Bayesian model average.

Paper, "Implementation details": an intention ``m`` defines an intentional state
``i_m(x)`` in which some entities take the value of another entity, and the potential
dynamics ``f_m(x) = lambda (i_m(x) - x)``. Because every intentional state used here copies
whole entity states, ``f_m`` is linear in the belief: for each entity ``e`` that pursues a
target ``tgt_m(e)``,

    f_m(x)_e = lambda (x_tgt - x_e),      f_m(x)_e = 0 for the others.

An intention is therefore encoded by an entity map ``W_m`` (``(entity, entity)``, one 1 per
pursuing row at the target column) minus the diagonal of pursuing rows,
``K_m = W_m - diag(rows(W_m))``, and ``f_m(x) = lambda K_m x``. Angle components are
differenced wrap-safely. The top-down prior over the first temporal order is the average
``eta' = sum_m v_m f_m(mu)`` (paper eq. for ``eta'_{x,e}``), and its gradient
``d eta'/d mu^T Pi eps`` is ``lambda K(v)^T Pi eps`` with ``K(v) = sum_m v_m K_m``.
"""

from __future__ import annotations

import numpy as np

from .kinematics import nearest_grip, wrap_angle
from .state import ARM, HAND_LEVEL, VIRTUAL_LEVEL
from .state import BALL as BALL_E
from .state import TOOL as TOOL_E

__all__ = [
    "ARM",
    "BALL",
    "BALL_E",
    "INTRINSIC_TARGETS",
    "K_LEVEL4",
    "K_LEVEL4_INT",
    "K_LEVEL4_INT_KEEP",
    "K_LEVEL4_INT_PAPER",
    "K_LEVEL5_EXT",
    "K_LEVEL5_INT",
    "K_LEVEL5_INT_KEEP",
    "K_LEVEL5_INT_PAPER",
    "STAY",
    "TOOL",
    "TOOL_E",
    "intention_matrices",
    "mixture",
    "mixture_gradient",
    "potential_dynamics",
    "pre_grasp_offsets",
    "pursuit_targets",
]

STAY, TOOL, BALL = 0, 1, 2
"""The hidden causes (intentions) of the hand level: stay, reach tool, reach ball (the virtual
level's are stay and reach ball). The entities are :mod:`aif_agent.state`'s ``ARM``, ``TOOL``
and ``BALL``, here ``ARM``, ``TOOL_E`` and ``BALL_E`` beside the causes' names."""


def intention_matrices(targets: list[dict[int, int]], n_entity: int = 3) -> np.ndarray:
    """Build ``K_m`` matrices, ``(cause, entity, entity)``, from ``{pursuer: target}`` maps."""
    k = np.zeros((len(targets), n_entity, n_entity))
    for m, mapping in enumerate(targets):
        for e, tgt in mapping.items():
            k[m, e, tgt] += 1.0
            k[m, e, e] -= 1.0
    return k


# Level 4 (end effector) causes: stay, reach tool, reach ball (paper eqs. i_e,s / i_e,t / i_e,b).
K_LEVEL4 = intention_matrices([{}, {ARM: TOOL_E}, {ARM: BALL_E, TOOL_E: BALL_E}])
# Levels 1-4 intrinsic (joint space), same causes: the arm's joints pursue the potential
# configuration's; once the tool is held (reach ball) the tool pathway's joints follow the
# arm's, since the tool is then part of the arm (its virtual link gives the real grip).
K_LEVEL4_INT = intention_matrices([{}, {ARM: TOOL_E}, {ARM: BALL_E, TOOL_E: ARM}])
# Level 5 (virtual) causes: stay, reach ball (tool tip pulled to the ball configuration).
K_LEVEL5_EXT = intention_matrices([{}, {TOOL_E: BALL_E}])
# Level 5 intrinsic, reach ball: the ball configuration adopts the tool's grip (its virtual
# link copies the tool pathway's one), so that reaching the ball uses the real tool pose.
K_LEVEL5_INT = intention_matrices([{}, {BALL_E: TOOL_E}])
# The paper's maps at the intrinsic level ("similar functions at every level"): the same
# pursuers and targets as the extrinsic intentions of levels 4 and 5.
K_LEVEL4_INT_PAPER = intention_matrices([{}, {ARM: TOOL_E}, {ARM: BALL_E, TOOL_E: BALL_E}])
K_LEVEL5_INT_PAPER = intention_matrices([{}, {TOOL_E: BALL_E}])

# The authors' code of the paper: no intrinsic intention at levels 1-4, and at level 5 the
# same map under both causes ('keep tool angle': the ball configuration's virtual link
# pursues the tool pathway's), so that it acts whatever the causes.
K_LEVEL4_INT_KEEP = intention_matrices([{}, {}, {}])
K_LEVEL5_INT_KEEP = intention_matrices([{BALL_E: TOOL_E}, {BALL_E: TOOL_E}])

INTRINSIC_TARGETS: dict[str, tuple[np.ndarray, np.ndarray]] = {
    "grip": (K_LEVEL4_INT, K_LEVEL5_INT),
    "paper": (K_LEVEL4_INT_PAPER, K_LEVEL5_INT_PAPER),
    "keep_tool_angle": (K_LEVEL4_INT_KEEP, K_LEVEL5_INT_KEEP),
}
"""``AgentConfig.intention_targets`` -> the intrinsic ``K_m`` of levels 1-4 and of level 5."""


def pursuit_targets(k_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each entity's target under every intention, read off ``K_m``.

    Returns ``(tgt, pursues)``, both ``(cause, entity)``: the column of a pursuing row's
    1 (its only positive entry, :func:`intention_matrices`), and the entity itself for the
    others (whose difference is then zero).
    """
    pursues = k_m.max(axis=-1) > 0
    return np.where(pursues, k_m.argmax(axis=-1), np.arange(k_m.shape[-1])), pursues


def potential_dynamics(
    mu: np.ndarray,
    k_m: np.ndarray,
    lam: float,
    angle_dims: tuple[int, ...],
    mu1: np.ndarray | None = None,
) -> np.ndarray:
    """All reduced dynamics ``f_m(mu)`` of one level group (paper eqs. of ``f_m``).

    mu: ``(batch, level, entity, dim)``; k_m: ``(cause, entity, entity)`` from
    :func:`intention_matrices`. With ``mu1`` (the first temporal order, same shape) the
    intentional state's own motion is added, ``f_m = lambda (i_m(mu) - mu) + i_m(mu')``
    restricted to the pursuing entities, so that a pursuer follows a moving target without
    lag. Returns ``(batch, cause, level, entity, dim)``.
    """
    # every row of K_m has one target, so lambda K_m mu is a gather of differences: the
    # same numbers as the matrix product without its zero terms
    tgt, pursues = pursuit_targets(k_m)
    d = mu[:, :, tgt] - mu[:, :, None]  # (B, L, M, E, D)
    for k in angle_dims:
        d[..., k] = wrap_angle(d[..., k])
    f = lam * d
    if mu1 is not None:
        f += mu1[:, :, tgt] * pursues[..., None]
    f_m: np.ndarray = f.transpose(0, 2, 1, 3, 4)
    return f_m


def mixture(f_m: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bayesian model average ``eta' = sum_m v_m f_m(mu)``.

    f_m: ``(batch, cause, level, entity, dim)``; v: ``(batch, cause)``.
    Returns ``(batch, level, entity, dim)``.
    """
    eta1: np.ndarray = np.einsum("bm,bmled->bled", v, f_m)
    return eta1


def mixture_gradient(
    w_eps: np.ndarray, k_m: np.ndarray, v: np.ndarray, lam: float, pull_target: bool
) -> np.ndarray:
    """``d eta'/d mu^T Pi_x eps_x`` for the 0th-order update (Algorithms 5 and 6).

    w_eps: precision-weighted dynamics errors ``(batch, level, entity, dim)``.
    With ``pull_target=False`` the target entity's belief receives no force from the
    pursuing entity's dynamics error (stop-gradient), only the pursuers' own term remains.
    """
    n = k_m.shape[-1]
    k_v = (v @ k_m.reshape(k_m.shape[0], -1)).reshape(-1, n, n)  # (B, E, E)
    if not pull_target:
        k_v = k_v * np.eye(n)
    grad: np.ndarray = lam * np.matmul(k_v.swapaxes(1, 2)[:, None], w_eps)
    return grad


def pre_grasp_offsets(
    mu_ext: np.ndarray,
    distance: float,
    angle: float,
    last_link: float,
    reach: float,
    damping: float = 1e-3,
    orbit_step: float = 1.0 / 3.0,
) -> tuple[np.ndarray, np.ndarray]:
    """The pre-grasp intentional state of 'reach tool': where the arm's hand should be
    before it closes on the tool's origin, as offsets from the tool pathway's configuration.

    The tool is to be held as nearly in line with the hand as the arm can reach (its
    affordance, :func:`aif_agent.kinematics.nearest_grip` with the wrist within ``reach`` of
    the base), i.e. with the hand's orientation ``phi_g`` = the tool's angle minus that grip.
    Touch sticks the tool to the hand wherever they meet, so a hand that came straight at the
    origin from the tip's side would grasp it reversed on its way. The intentional state
    therefore lies on a circle of radius ``d`` round the origin, at the arm's hand's bearing
    ``beta`` turned towards the bearing behind the grasp (``phi_g + 180 deg``) by at most
    ``orbit_step`` (units of 180 deg): the hand goes round the origin at that distance.
    ``d = distance * min(1, max(|phi_0 - phi_g|, |beta - beta_behind|) / angle)`` shrinks as
    the hand comes behind the grasp and its orientation ``phi_0`` aligns, so it closes on the
    origin along the grip's axis.

    mu_ext ``(B, L, E, 3)`` (normalised units: ``distance``, ``last_link`` and ``reach`` in
    arm lengths, ``angle`` and ``orbit_step`` in units of 180 deg). Returns ``(d_ext (B, 3),
    d_theta (B, 4))``: the offset of the level-4 extrinsic target ``[offset, 0]`` and the
    joint-angle offset of levels 1-4 that moves the tool pathway's hand by it at a fixed
    orientation (damped least squares on the tool pathway's Jacobian).
    """
    tool = mu_ext[:, :, TOOL_E]  # (B, L, 3)
    hand = tool[:, HAND_LEVEL, :2]
    grip_phi = tool[:, VIRTUAL_LEVEL, 2] - nearest_grip(
        hand, tool[:, VIRTUAL_LEVEL, 2], last_link, reach
    )  # hand orientation to grasp with
    mis = np.abs(wrap_angle(mu_ext[:, HAND_LEVEL, ARM, 2] - grip_phi))
    rel = mu_ext[:, HAND_LEVEL, ARM, :2] - hand
    beta = np.arctan2(rel[:, 1], rel[:, 0]) / np.pi
    turn = wrap_angle(grip_phi + 1.0 - beta)  # to the bearing behind the hand's grasp
    d = distance * np.minimum(1.0, np.maximum(mis, np.abs(turn)) / angle)
    goal = np.pi * (beta + np.clip(turn, -orbit_step, orbit_step))
    d_ext = np.zeros((mu_ext.shape[0], 3))
    d_ext[:, 0] = d * np.cos(goal)
    d_ext[:, 1] = d * np.sin(goal)
    joints = np.concatenate((np.zeros_like(hand[:, None]), tool[:, :HAND_LEVEL, :2]), axis=1)  # (B, 4, 2)
    r = hand[:, None] - joints
    J = np.empty((mu_ext.shape[0], 3, 4))
    J[:, 0] = -np.pi * r[..., 1]
    J[:, 1] = np.pi * r[..., 0]
    J[:, 2] = 1.0
    H = J @ J.swapaxes(1, 2) + damping * np.eye(3)
    d_theta = (J.swapaxes(1, 2) @ np.linalg.solve(H, d_ext[..., None]))[..., 0]
    return d_ext, d_theta

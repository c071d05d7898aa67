"""Discrete (POMDP) model at the top of the deep hybrid model.

Paper, "Implementation details" and Appendix A, Algorithms 1 and 4. Hidden states are the
product of the agent's position {none, tool, ball} and the tool's status {free, grasped}
(6 states, index ``2 * position + grasped``). Discrete actions: stay / to-tool / to-ball.
Likelihoods map states to the extrinsic hidden causes of level 4 (stay, tool, ball) and of
level 5 (stay, ball), and to touch (free, grasped). Transitions are such that the ball can
be reached only with the tool grasped; reaching the tool's position grasps it on the
following transition. Preferences ``C`` favour being at the ball with the tool.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from .bmr import softmax

N_STATES = 6
STAY, TO_TOOL, TO_BALL = 0, 1, 2
ACTION_NAMES = ("stay", "to_tool", "to_ball")
POSITION_NAMES = ("start", "at tool", "at ball")
STATUS_NAMES = ("free", "grasped")
STATE_NAMES: tuple[str, ...] = tuple(
    f"{POSITION_NAMES[k // 2]} / {STATUS_NAMES[k % 2]}" for k in range(N_STATES)
)
"""Names of the discrete states, index ``2 * position + grasped``."""


def state_index(position: int, grasped: int) -> int:
    """Index of (position in {0 none, 1 tool, 2 ball}, grasped in {0, 1})."""
    return 2 * position + grasped


def state_name(index: int) -> str:
    """Readable name of discrete state ``index`` (e.g. ``"at tool / grasped"``): where the
    agent believes it is (start, at the tool, at the ball) and the tool's status."""
    return STATE_NAMES[int(index)]


@dataclass(frozen=True)
class DiscreteModel:
    """Matrices of the discrete model (columns index states, rows outcomes/next states).

    A4: ``(3, 6)`` level-4 causes; A5: ``(2, 6)`` level-5 causes; A_touch: ``(2, 6)``;
    B: ``(3, 6, 6)`` with ``B[u][next, prev]``; C: ``(6,)`` preferred states; D0: ``(6,)``
    initial prior; policies: ``(n_policies, horizon)`` action indices.
    """

    A4: np.ndarray
    A5: np.ndarray
    A_touch: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D0: np.ndarray
    policies: np.ndarray


def build_model(
    a_precision: float = 0.95,
    touch_precision: float = 1e-6,
    b_success: float = 0.9,
    c_ball: float = 4.0,
    c_tool: float = 1.0,
    horizon: int = 3,
    d0_other: float = 1e-3,
    position_only: bool = False,
) -> DiscreteModel:
    """Construct A, B, C, D and the policies (all sequences of length ``horizon``).

    The constants are :class:`aif_agent.config.AgentConfig` fields (``a_precision``,
    ``touch_precision``, ``b_success``, ``pref_ball``, ``pref_tool``, ``horizon``,
    ``d0_other``; ``position_only`` is ``transitions="position_only"``), where their reasons
    are given.
    """
    A4 = np.zeros((3, N_STATES))
    A5 = np.zeros((2, N_STATES))
    A_touch = np.zeros((2, N_STATES))
    for pos in range(3):
        for g in range(2):
            k = state_index(pos, g)
            A4[:, k] = (1.0 - a_precision) / 2.0
            A4[pos, k] = a_precision
            A5[:, k] = 1.0 - a_precision
            A5[1 if pos == 2 else 0, k] = a_precision
            A_touch[:, k] = touch_precision
            A_touch[g, k] = 1.0 - touch_precision

    def det(next_of: dict[tuple[int, int], tuple[int, int]]) -> np.ndarray:
        b = np.zeros((N_STATES, N_STATES))
        for (pos, g), (npos, ng) in next_of.items():
            src, dst = state_index(pos, g), state_index(npos, ng)
            b[dst, src] += b_success
            b[src, src] += 1.0 - b_success
        return b

    states = [(p, g) for p in range(3) for g in range(2)]
    b_stay = np.eye(N_STATES)
    if position_only:
        # the status changes through touch alone; to-ball only from the tool with the tool held
        b_tool = det({(p, g): (1, g) for p, g in states})
        b_ball = det({(p, g): ((2, 1) if (p, g) == (1, 1) else (p, g)) for p, g in states})
    else:
        # to-tool: go to the tool; being at the free tool grasps it.
        b_tool = det({(p, g): ((1, 1) if (p == 1 or g == 1) else (1, 0)) for p, g in states})
        # to-ball: possible only with the tool grasped; otherwise nothing changes.
        b_ball = det({(p, g): ((2, 1) if g == 1 else (p, g)) for p, g in states})
    B = np.stack((b_stay, b_tool, b_ball))
    C = softmax(np.array([0.0, 0.0, 0.0, c_tool, c_tool, c_ball]))
    D0 = np.full(N_STATES, d0_other)
    D0[state_index(0, 0)] = 1.0
    D0 /= D0.sum()
    policies = np.array(list(itertools.product(range(3), repeat=horizon)), dtype=int)
    return DiscreteModel(A4, A5, A_touch, B, C, D0, policies)


def expected_free_energy(s: np.ndarray, model: DiscreteModel) -> np.ndarray:
    """Algorithm 1: ``G_pi = sum_tau s_pi,tau (ln s_pi,tau - ln C)``.

    s: ``(batch, 6)``. Returns ``(batch, n_policies)``; all policies in parallel.
    """
    log_c = np.log(model.C)
    s_pi = np.broadcast_to(s[:, None, :], (s.shape[0], len(model.policies), N_STATES))
    G = np.zeros(s_pi.shape[:2])
    for tau in range(model.policies.shape[1]):
        b_tau = model.B[model.policies[:, tau]]  # (n_pi, 6, 6)
        s_pi = np.einsum("pij,bpj->bpi", b_tau, s_pi)
        G += np.sum(s_pi * (np.log(np.maximum(s_pi, 1e-16)) - log_c), axis=-1)
    return G


def first_action_probabilities(q_pi: np.ndarray, model: DiscreteModel) -> np.ndarray:
    """Marginal probability of each first action under the policy posterior ``(batch, 3)``."""
    onehot = np.eye(3)[model.policies[:, 0]]  # (n_pi, 3)
    p: np.ndarray = (q_pi[:, :, None] * onehot[None]).sum(axis=1)
    return p


def action_probabilities(q_pi: np.ndarray, policies: np.ndarray) -> np.ndarray:
    """Probability of each next discrete action, for the trace and the video's status line.

    q_pi ``(..., n_policies)`` summed over the policies whose first action it is; returns
    ``(..., 3)``. The values of :func:`first_action_probabilities` (which the update uses),
    summed in another order.
    """
    first = policies[:, 0]
    return np.stack([q_pi[..., first == u].sum(axis=-1) for u in range(len(ACTION_NAMES))], axis=-1)


def batched_matvec(M: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``M x`` for every batch row of ``x`` ``(batch, n)``; ``M`` ``(m, n)``. Written as a
    broadcast sum so that a trial's result does not depend on the batch it is in."""
    y: np.ndarray = (M[None] * x[:, None, :]).sum(axis=-1)
    return y


def update(
    D: np.ndarray,
    v4: np.ndarray,
    v5: np.ndarray,
    touch: np.ndarray,
    model: DiscreteModel,
    w_bmc: float,
    gamma: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Algorithm 4 (second half): infer ``s``, plan, and predict the next prior ``D``.

    D: ``(batch, 6)`` prior from the previous step; v4, v5: hidden causes from Bayesian model
    comparison; touch: ``(batch,)`` in {0, 1}. Returns ``(s, G, q_pi, D_next)``.
    ``s = softmax(ln D + w_bmc sum ln A^T v + ln A_t^T o_t)``; ``q_pi = softmax(-gamma G)``;
    ``D_next = sum_pi q_pi B_pi,0 s``.
    """
    o_t = np.stack((1.0 - touch, touch), axis=-1)
    log_post = (
        np.log(np.maximum(D, 1e-16))
        + w_bmc * np.log(np.maximum(batched_matvec(model.A4.T, v4), 1e-16))
        + w_bmc * np.log(np.maximum(batched_matvec(model.A5.T, v5), 1e-16))
        + np.log(np.maximum(batched_matvec(model.A_touch.T, o_t), 1e-16))
    )
    s = softmax(log_post)
    G = expected_free_energy(s, model)
    q_pi = softmax(-gamma * G)
    p_u = first_action_probabilities(q_pi, model)  # (B, 3)
    next_u = (model.B[None] * s[:, None, None, :]).sum(axis=-1)  # (B, 3, 6)
    D_next = (p_u[..., None] * next_u).sum(axis=1)
    return s, G, q_pi, D_next

"""Fidelity 3: the discrete planner (expected free energy over policies of length 3)."""

from __future__ import annotations

import numpy as np

from aif_agent import discrete as dm

MODEL = dm.build_model()


def _first_action(s: np.ndarray) -> int:
    G = dm.expected_free_energy(s[None], MODEL)
    q_pi = np.exp(-G - (-G).max())
    q_pi /= q_pi.sum()
    return int(np.argmax(dm.first_action_probabilities(q_pi, MODEL)[0]))


def _update(D: np.ndarray, touch: float):
    v4 = np.full((1, 3), 1 / 3)
    v5 = np.full((1, 2), 1 / 2)
    return dm.update(D[None], v4, v5, np.array([touch]), MODEL, 2.0, 4.0)


def test_planner_goes_for_tool_first():
    s, G, q_pi, D = _update(MODEL.D0, touch=0.0)
    p_u = dm.first_action_probabilities(q_pi, MODEL)[0]
    assert np.argmax(p_u) == dm.TO_TOOL
    assert np.argmax(s[0]) == dm.state_index(0, 0)
    # the predicted next state is at the tool, hence the reach-tool hidden cause
    assert np.argmax(D[0] @ MODEL.A4.T) == 1


def test_planner_goes_for_ball_once_touch_reports_the_grasp():
    s, G, q_pi, D = _update(MODEL.D0, touch=0.0)
    s, G, q_pi, D = _update(D[0], touch=1.0)
    assert s[0, 1::2].sum() > 0.99  # believes the tool is grasped
    assert np.argmax(dm.first_action_probabilities(q_pi, MODEL)[0]) == dm.TO_BALL
    assert np.argmax(D[0] @ MODEL.A4.T) == 2 and np.argmax(D[0] @ MODEL.A5.T) == 1
    # at the ball it stays there, and keeps predicting the reach-ball causes
    for _ in range(3):
        s, G, q_pi, D = _update(D[0], touch=1.0)
    assert np.argmax(D[0] @ MODEL.A4.T) == 2 and np.argmax(D[0] @ MODEL.A5.T) == 1


def test_touch_keeps_the_agent_on_the_tool_until_grasped():
    s, G, q_pi, D = _update(MODEL.D0, touch=0.0)
    for _ in range(5):
        s, G, q_pi, D = _update(D[0], touch=0.0)
        assert s[0, 1::2].sum() < 1e-3  # never believes in a grasp without touch
        assert np.argmax(dm.first_action_probabilities(q_pi, MODEL)[0]) == dm.TO_TOOL


def test_tool_then_ball_policy_has_lowest_expected_free_energy():
    s0 = np.zeros(dm.N_STATES)
    s0[dm.state_index(0, 0)] = 1.0
    G = dm.expected_free_energy(s0[None], MODEL)[0]
    best = tuple(MODEL.policies[np.argmin(G)])
    # approach the tool, grasp it (second transition), then go to the ball
    assert best == (dm.TO_TOOL, dm.TO_TOOL, dm.TO_BALL)
    others = [g for pol, g in zip(MODEL.policies, G, strict=True) if tuple(pol) != best]
    assert G.min() < min(others)
    # any policy that tries the ball first is worse than one that fetches the tool first
    ball_first = G[MODEL.policies[:, 0] == dm.TO_BALL]
    tool_first = G[MODEL.policies[:, 0] == dm.TO_TOOL]
    assert tool_first.min() < ball_first.min()


def test_ball_is_unreachable_without_the_tool():
    free = [dm.state_index(p, 0) for p in range(3)]
    b_ball = MODEL.B[dm.TO_BALL]
    for k in free:
        assert b_ball[dm.state_index(2, 1), k] == 0.0
    np.testing.assert_allclose(MODEL.B.sum(axis=1), 1.0)  # columns are distributions

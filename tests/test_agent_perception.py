"""Fidelity 4: perception alone, the arm moved by a scripted policy (no agent action)."""

from __future__ import annotations

import numpy as np
import pytest

toolreach_env = pytest.importorskip("toolreach_env")

from aif_agent import AgentConfig, AIFAgent  # noqa: E402
from aif_agent.kinematics import chain_forward  # noqa: E402

ARM = 500.0


def _scripted_action(t: int) -> np.ndarray:
    phase = np.array([0.0, 1.0, 2.0, 3.0])
    return 0.5 * np.sin(0.03 * t + phase).astype(np.float32)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_perception_tracks_hand_and_infers_tool_configuration(seed):
    env = toolreach_env.ToolReachEnv(condition="static")
    obs, _ = env.reset(seed=seed)
    agent = AIFAgent(AgentConfig(), batch_size=1)
    agent.reset(obs)
    for t in range(200):
        obs, *_ = env.step(_scripted_action(t))
        agent.perceive(obs)
    tr = agent.trace()
    hand = obs["link_positions"][3]
    assert np.linalg.norm(tr["hand_px"][0] - hand) < 10.0
    # the tool pathway's configuration puts its hand on the tool origin
    tool_hand = chain_forward(tr["mu_int"])[0, 3, 1, :2] * ARM
    assert np.linalg.norm(tool_hand - obs["tool"][0]) < 10.0
    # and the ball pathway's extended configuration puts the tool tip on the ball
    ball_tip = chain_forward(tr["mu_int"])[0, 4, 2, :2] * ARM
    if np.linalg.norm(obs["ball"]) < 0.9 * 650:
        assert np.linalg.norm(ball_tip - obs["ball"]) < 10.0
    env.close()


def _hand_error(cfg: AgentConfig) -> float:
    env = toolreach_env.ToolReachEnv(condition="static")
    obs, _ = env.reset(seed=0)
    agent = AIFAgent(cfg, batch_size=1)
    agent.reset(obs)
    errs = []
    for t in range(200):
        obs, *_ = env.step(_scripted_action(t))
        agent.perceive(obs)
        errs.append(np.linalg.norm(agent.trace()["hand_px"][0] - obs["link_positions"][3]))
    env.close()
    assert np.all(np.isfinite(errs))
    return float(np.mean(errs[100:]))


def test_sweep_solver_tracks_a_moving_arm_better_than_plain_euler():
    """One Euler step of Algorithms 5-6 per iteration (the Jacobi solver) lags a moving arm;
    the Gauss-Newton sweep does not."""
    jacobi = AgentConfig(ext_solver="jacobi", dt=0.1, pi_ext_pos=2.0, pi_ext_phi=2.0,
                         precondition=False, pi_ext1=0.0)
    assert _hand_error(AgentConfig()) < 0.2 * _hand_error(jacobi)

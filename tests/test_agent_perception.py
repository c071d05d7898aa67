"""Fidelity 4: perception alone, the arm moved by a scripted policy (no agent action)."""

from __future__ import annotations

import numpy as np
import pytest

toolreach_env = pytest.importorskip("toolreach_env")

from aif_agent import AgentConfig, AIFAgent  # noqa: E402
from aif_agent.kinematics import chain_forward  # noqa: E402
from aif_agent.state import HAND_LEVEL, TOOL  # noqa: E402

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
    # the tool pathway's configuration puts its hand on the tool origin, within the grasp
    # radius (15 px; seed 2's tool, 177 px from the base, is the hardest: 13.9 px, 1.1 with
    # the exact curvature of test_with_the_exact_curvature_...)
    tool_hand = chain_forward(tr["mu_int"])[0, 3, 1, :2] * ARM
    assert np.linalg.norm(tool_hand - obs["tool"][0]) < 15.0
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


def test_gauss_newton_solver_tracks_a_moving_arm_better_than_plain_euler():
    """One Euler step of Algorithms 5-6 per iteration (the Jacobi solver) lags a moving arm;
    the Gauss-Newton solver (extrinsic units at their fixed point) does not."""
    jacobi = AgentConfig(
        ext_solver="jacobi", dt=0.1, pi_ext_pos=2.0, pi_ext_phi=2.0, precondition=False, pi_ext1=0.0
    )
    assert _hand_error(AgentConfig()) < 0.2 * _hand_error(jacobi)


def _perceive_layouts(cfg: AgentConfig, trials: list[int], steps: int = 200) -> tuple[AIFAgent, dict]:
    """Perception only on static layouts of the protocol (base seed 7), the arm scripted."""
    from toolreach_env.benchmark.policy import stack_observations
    from toolreach_env.benchmark.protocol import ProtocolConfig, make_trial

    protocol = ProtocolConfig(conditions=("static",), seed=7)
    specs = [make_trial(protocol, "static", k) for k in trials]
    envs = [toolreach_env.ToolReachEnv(condition="static") for _ in specs]
    obs = stack_observations(
        [e.reset(seed=s.seed, options=s.reset_options())[0] for e, s in zip(envs, specs, strict=True)]
    )
    agent = AIFAgent(cfg, batch_size=len(envs))
    agent.reset(obs)
    for t in range(steps):
        obs = stack_observations([e.step(_scripted_action(t))[0] for e in envs])
        agent.perceive(obs)
    for e in envs:
        e.close()
    return agent, obs


def _grasp_point_errors(cfg: AgentConfig) -> np.ndarray:
    # tools 186-306 px from the base (trials 0, 2, 4), never touched by the scripted arm
    agent, obs = _perceive_layouts(cfg, [0, 2, 4])
    assert not obs["touch"].any()
    tool_hand = agent.trace()["mu_ext"][:, HAND_LEVEL, TOOL, :2] * cfg.arm_length
    return np.linalg.norm(tool_hand - obs["tool"][:, 0], axis=1)


def test_with_the_exact_curvature_a_free_tools_grasp_point_is_perceived_on_its_origin():
    """The tool pathway's hand (where the arm is sent to grasp) on the tool's origin; the
    fixed preconditioner, whose in-hand curvature slows the tool pathway while the tool is
    free, leaves it further off near the base (AgentConfig.gn_gated_priors)."""
    exact = _grasp_point_errors(AgentConfig(gn_gated_priors=True))
    fixed = _grasp_point_errors(AgentConfig())
    assert np.all(exact < 5.0)
    assert fixed.max() > 3.0 * exact.max()


@pytest.mark.parametrize("solver", ["gauss_newton", "jacobi"])
def test_with_the_exact_curvature_a_prior_whose_gate_is_closed_changes_nothing(solver):
    """The in-hand prior acts only once touch reports the grasp: before it, neither its
    gradient nor its curvature (the step's preconditioner) may touch the beliefs."""
    runs = [
        _perceive_layouts(
            AgentConfig(ext_solver=solver, gn_gated_priors=True, pi_in_hand=p), [0, 2], steps=60
        )[0]
        for p in (20.0, 0.0)
    ]
    np.testing.assert_array_equal(runs[0].trace()["mu_int"], runs[1].trace()["mu_int"])

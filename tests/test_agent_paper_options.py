"""The options that express the authors' code of the paper where the paper is silent: the
Jacobi solver's base-to-tip schedule, the 'keep tool angle' intrinsic map, the model
comparison's precision, the transitions that move the position only, the arm's link
velocities; the paper preset built from them; and the default agent, unchanged by them."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

toolreach_env = pytest.importorskip("toolreach_env")

from aif_agent import AgentConfig  # noqa: E402
from aif_agent.agent import discrete_step, init_state  # noqa: E402
from aif_agent.discrete import build_model, state_index  # noqa: E402
from aif_agent.dynamics import level_dynamics  # noqa: E402
from aif_agent.observations import link_end_velocities, observation_to_inputs  # noqa: E402
from aif_agent.policy import make_policy  # noqa: E402
from aif_agent.presets import PAPER  # noqa: E402
from aif_agent.solvers.jacobi import euler_iteration  # noqa: E402
from aif_agent.state import ARM, BALL, N_JOINT, TOOL, VIRTUAL_LEVEL, make_params  # noqa: E402


def _inputs(cfg: AgentConfig, n: int = 2, seed: int = 11):
    envs = [toolreach_env.ToolReachEnv(condition="static") for _ in range(n)]
    obs = [env.reset(seed=seed + i)[0] for i, env in enumerate(envs)]
    for env in envs:
        env.close()
    return observation_to_inputs({k: np.stack([o[k] for o in obs]) for k in obs[0]}, cfg, n)


def _one_iteration_after_the_first_link_is_seen_moved(schedule: str) -> tuple[np.ndarray, np.ndarray]:
    """The arm's extrinsic beliefs ``(B, L, 3)`` before and after one Jacobi iteration in which
    vision reports the end of the first link 0.1 arm lengths (50 px) off its belief."""
    cfg = AgentConfig(
        ext_solver="jacobi",
        precondition=False,
        dt=0.3,
        pi_ext_pos=0.5,
        pi_ext_phi=1.0,
        intrinsic_intentions=False,
        unit_schedule=schedule,
    )
    params, inp = make_params(cfg), _inputs(cfg)
    state = init_state(params, inp)
    y_vis = inp.y_vis.copy()
    y_vis[:, 0, ARM, 0] += 0.1
    mu_int, mu_int1 = state.mu_int.copy(), state.mu_int1.copy()
    mu_ext, mu_ext1 = state.mu_ext.copy(), state.mu_ext1.copy()
    euler_iteration(mu_int, mu_int1, mu_ext, mu_ext1, inp._replace(y_vis=y_vis), params, state.v4, state.v5)
    return state.mu_ext[:, :N_JOINT, ARM], mu_ext[:, :N_JOINT, ARM]


def test_base_to_tip_schedule_carries_a_change_at_the_base_up_the_chain_in_one_iteration():
    before, simultaneous = _one_iteration_after_the_first_link_is_seen_moved("simultaneous")
    _, base_to_tip = _one_iteration_after_the_first_link_is_seen_moved("base_to_tip")
    # all levels at once: the change reaches the first level's extrinsic unit only
    assert np.abs(simultaneous[:, 0] - before[:, 0]).max() > 1e-3
    np.testing.assert_allclose(simultaneous[:, 1:], before[:, 1:], atol=1e-12)
    # level by level from the base: every level above follows its parent's new belief
    assert np.all(np.abs(base_to_tip[:, 1:] - before[:, 1:]).max(axis=-1) > 1e-5)


def test_unknown_schedule_or_intention_targets_is_one_clear_error():
    with pytest.raises(ValueError, match="unit_schedule='tip_first'.*'simultaneous', 'base_to_tip'"):
        AgentConfig(unit_schedule="tip_first")
    with pytest.raises(ValueError, match="intention_targets='tool'.*'keep_tool_angle'"):
        AgentConfig(intention_targets="tool")


@pytest.mark.parametrize("v5_ball", [0.0, 1.0])
def test_keep_tool_angle_moves_the_ball_grip_towards_the_tool_grip_under_every_cause(v5_ball):
    cfg = AgentConfig(intention_targets="keep_tool_angle", intention_ff=False, pre_grasp_distance=0.0)
    rng = np.random.default_rng(0)
    mu_int = rng.uniform(-0.5, 0.5, (2, 5, 3, 2))
    mu_ext = rng.uniform(-0.5, 0.5, (2, 5, 3, 3))
    v4 = np.array([[0.2, 0.3, 0.5]] * 2)
    v5 = np.array([[1.0 - v5_ball, v5_ball]] * 2)
    dyn = level_dynamics(mu_int, np.zeros_like(mu_int), mu_ext, v4, v5, cfg)
    # no intrinsic intention at levels 1-4
    np.testing.assert_array_equal(dyn.eta_int1[:, :N_JOINT], 0.0)
    virtual = mu_int[:, VIRTUAL_LEVEL]
    expected = cfg.lambda_int * (virtual[:, TOOL] - virtual[:, BALL])
    np.testing.assert_allclose(dyn.eta_int1[:, VIRTUAL_LEVEL, BALL], expected)
    np.testing.assert_array_equal(dyn.eta_int1[:, VIRTUAL_LEVEL, TOOL], 0.0)
    # every cause has the same intrinsic dynamics, so the intrinsic units give no evidence
    np.testing.assert_array_equal(dyn.f4_int, 0.0)
    np.testing.assert_array_equal(dyn.f5_int[:, 0], dyn.f5_int[:, 1])


def test_bmc_precision_sharpens_the_comparison_so_evidence_moves_the_state_more():
    """The authors' ``w_bmc`` is the precision of the model comparison: with 2 instead of 1
    the same evidence for 'reach tool' puts more of the posterior on 'at tool'."""
    at_tool = []
    for precision in (1.0, 2.0):
        cfg = AgentConfig(a_precision=0.9, bmc_precision=precision)
        params, inp = make_params(cfg), _inputs(cfg)
        state = init_state(params, inp)
        state = state._replace(log_ev4=np.array([[0.0, 0.4, 0.0]] * 2))
        s = discrete_step(state, inp, params).s
        at_tool.append(s[:, 2:4].sum(axis=-1))
    assert np.all(at_tool[1] > at_tool[0] + 0.05)


def test_the_paper_preset_takes_the_authors_choices_where_the_paper_is_silent():
    assert PAPER.ext_solver == "jacobi" and not PAPER.precondition
    assert PAPER.unit_schedule == "base_to_tip"
    assert not PAPER.infer_tool_length
    assert PAPER.intention_targets == "keep_tool_angle"
    assert PAPER.bmc_precision == 2.0 and PAPER.w_bmc == 1.0
    model = make_params(PAPER).model
    assert set(np.unique(model.A4)) == {0.0, 1.0} and set(np.unique(model.A5)) == {0.0, 1.0}
    assert set(np.unique(model.A_touch)) == {0.0, 1.0}
    assert model.C.argmax() == 5 and model.C[:5].max() < 1e-15
    assert PAPER.pi_vel_obs == PAPER.pi_vis_obj == 1.0


def test_the_paper_preset_takes_the_authors_transitions_prior_gain_and_arm_velocities():
    model = make_params(PAPER).model
    assert PAPER.transitions == "position_only" and PAPER.b_success == 1.0
    assert set(np.unique(model.B)) == {0.0, 1.0}
    np.testing.assert_array_equal(model.D0, np.eye(6)[0])  # one-hot on 'start / free'
    # the authors' command: dt (-dt eps) in angles / 180 deg, x 180 as a motor rate in rad/s,
    # 1/6 s of physics per step: 0.3**2 x 30 rad per step per unit of error, over pi
    assert PAPER.action_gain == pytest.approx(0.3**2 * 30.0 / np.pi) == pytest.approx(0.8594, abs=1e-4)
    assert PAPER.observe_arm_velocity and PAPER.pi_vis_arm == 0.1


def test_position_only_transitions_leave_the_tools_status_to_touch():
    model = build_model(b_success=1.0, position_only=True)
    stay, to_tool, to_ball = model.B
    np.testing.assert_array_equal(stay, np.eye(6))
    for pos in range(3):
        for grasped in range(2):
            src = state_index(pos, grasped)
            assert to_tool[:, src].argmax() == state_index(1, grasped)  # no grasp by B
            reaches_ball = (pos, grasped) == (1, 1)
            assert to_ball[:, src].argmax() == (state_index(2, 1) if reaches_ball else src)
    default = build_model()
    assert default.B[1][state_index(1, 1), state_index(1, 0)] == 0.9  # default: reaching the tool grasps it


def test_unknown_transitions_is_one_clear_error():
    with pytest.raises(ValueError, match="transitions='touch'.*'grasp_on_reach', 'position_only'"):
        AgentConfig(transitions="touch")


def test_arm_link_velocities_are_the_link_ends_motion_and_observed_only_when_asked():
    env = toolreach_env.ToolReachEnv(condition="static")
    obs, _ = env.reset(seed=2)
    action = np.array([0.6, -0.4, 0.8, 0.3])
    for _ in range(10):  # the motors reach the commanded rates
        obs, *_ = env.step(action)
    before = obs["link_positions"].astype(float)
    velocity = link_end_velocities(
        obs["joint_angles"][None], obs["joint_velocities"][None], (100, 140, 180, 80)
    )
    obs, *_ = env.step(action)
    moved = obs["link_positions"].astype(float) - before
    # one step's chord of the arc against its tangent: within 1 px at 0.05 rad/step
    np.testing.assert_allclose(velocity[0], moved, atol=1.0)
    assert np.abs(moved).max() > 5.0
    env.close()
    off = observation_to_inputs(obs, AgentConfig(), 1)
    on = observation_to_inputs(obs, AgentConfig(observe_arm_velocity=True, pi_vis_arm=0.1, pi_vis_obj=1.0), 1)
    np.testing.assert_array_equal(off.vis1_mask[0, :N_JOINT, ARM], 0.0)
    np.testing.assert_array_equal(off.y_vis1[0, :N_JOINT, ARM], 0.0)
    np.testing.assert_allclose(on.vis1_mask[0, :N_JOINT, ARM], 0.1)
    assert np.abs(on.y_vis1[0, :N_JOINT, ARM]).max() > 0.0
    np.testing.assert_array_equal(on.y_vis1[:, :, TOOL:], off.y_vis1[:, :, TOOL:])


def _default_actions_digest(condition: str, seed: int, n_steps: int = 80, **env_kwargs) -> str:
    env = toolreach_env.ToolReachEnv(condition=condition, **env_kwargs)
    obs, _ = env.reset(seed=seed)
    policy = make_policy(1, {"condition": condition, **env_kwargs})
    policy.reset({k: v[None] for k, v in obs.items()})
    digest = hashlib.sha256()
    for _ in range(n_steps):
        action = np.asarray(policy.act({k: v[None] for k, v in obs.items()}))
        digest.update(action.tobytes())
        obs, *_ = env.step(action[0])
    env.close()
    return digest.hexdigest()[:16]


# The default agent's actions, recorded before the paper preset's transitions, prior, gain
# and arm velocities were options (the default's arithmetic does not change with them).
DEFAULT_ACTIONS = {
    ("static", 3, 0.0): "8c1e9dd659b0cf36",
    ("moving_ball", 4, 0.0): "f4a15483b438ae51",
    ("moving_both", 5, 0.0): "22596dd8ecd51b29",
    ("moving_both", 5, 2.0): "d6c5f7ed230d49de",
}


@pytest.mark.parametrize(("condition", "seed", "noise"), sorted(DEFAULT_ACTIONS))
def test_the_default_agent_acts_as_recorded_before_the_options(condition, seed, noise):
    assert (
        _default_actions_digest(condition, seed, vision_noise_std=noise)
        == DEFAULT_ACTIONS[condition, seed, noise]
    )

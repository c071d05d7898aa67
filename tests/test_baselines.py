"""The baselines: oracle is the ceiling of the physics, random is near zero, both well-formed."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from baselines.oracle import dls_step, planar_jacobian  # noqa: E402
from baselines.random_policy import RandomPolicy  # noqa: E402
from toolreach_env.benchmark.agents import load_factory, registered_agents  # noqa: E402
from toolreach_env.benchmark.errors import AgentNotFoundError  # noqa: E402
from toolreach_env.benchmark.policy import scale_to_action, stack_observations  # noqa: E402
from toolreach_env.benchmark.protocol import ProtocolConfig, make_trials  # noqa: E402
from toolreach_env.benchmark.runner import RunConfig, run_trials  # noqa: E402


def _success_rate(agent, protocol):
    records = run_trials(RunConfig(protocol=protocol, agent=agent, progress=False), make_trials(protocol))
    return np.mean([r["success"] for r in records]), records


def test_oracle_solves_at_least_95_percent_of_static_trials():
    rate, records = _success_rate("oracle", ProtocolConfig(conditions=("static",), n_trials=40, n_steps=700))
    assert rate >= 0.95, [r["trial"] for r in records if not r["success"]]


def test_oracle_grasps_moving_tools_and_tracks_moving_balls():
    protocol = ProtocolConfig(conditions=("moving_tool", "moving_ball"), n_trials=9, n_steps=900)
    rate, records = _success_rate("oracle", protocol)
    assert all(r["picked"] for r in records)
    assert rate >= 0.7


def test_random_stays_near_zero():
    rate, _ = _success_rate(
        "random", ProtocolConfig(conditions=("static", "moving_ball"), n_trials=10, n_steps=700)
    )
    assert rate <= 0.1


def _forward(angles, lengths):
    absolute = np.cumsum(angles)
    return np.cumsum(lengths[:, None] * np.stack([np.cos(absolute), np.sin(absolute)], 1), axis=0)


def test_planar_jacobian_matches_finite_differences():
    rng = np.random.default_rng(0)
    lengths = np.array([100.0, 140.0, 180.0, 80.0])
    for _ in range(5):
        angles = rng.uniform(-np.pi, np.pi, 4)
        points = _forward(angles, lengths)
        joints = np.vstack([np.zeros(2), points[:-1]])[None]
        jacobian = planar_jacobian(joints, points[-1][None])[0]
        numeric = np.empty((2, 4))
        for i in range(4):
            step = np.zeros(4)
            step[i] = 1e-6
            numeric[:, i] = (
                _forward(angles + step, lengths)[-1] - _forward(angles - step, lengths)[-1]
            ) / 2e-6
        np.testing.assert_allclose(jacobian, numeric, atol=1e-4)


def test_dls_step_moves_toward_the_target_and_null_space_leaves_the_effector():
    jacobian = np.array([[[-100.0, -80.0, -50.0, -10.0], [300.0, 200.0, 100.0, 40.0]]])
    error = np.array([[5.0, -3.0]])
    dtheta = dls_step(jacobian, error, damping=1.0)
    np.testing.assert_allclose(jacobian[0] @ dtheta[0], error[0], atol=0.05)
    pinv = jacobian[0].T @ np.linalg.inv(jacobian[0] @ jacobian[0].T + np.eye(2))
    np.testing.assert_allclose(dtheta[0], pinv @ error[0], rtol=1e-9)
    secondary = np.ones((1, 4))
    null_motion = dls_step(jacobian, np.zeros((1, 2)), 1.0, secondary)
    direct = np.linalg.norm(jacobian[0] @ secondary[0])
    assert np.linalg.norm(jacobian[0] @ null_motion[0]) < 1e-3 * direct  # damped: not exact


def test_scale_to_action_keeps_direction_within_bounds():
    action = scale_to_action(np.array([[0.1, -0.05, 0.0, 0.02], [0.01, 0.0, 0.0, 0.0]]), 0.05)
    np.testing.assert_allclose(action[0], [1.0, -0.5, 0.0, 0.2], atol=1e-6)
    np.testing.assert_allclose(action[1], [0.2, 0.0, 0.0, 0.0], atol=1e-6)
    assert action.dtype == np.float32


def test_random_policy_streams_follow_the_trial_seeds():
    policy = RandomPolicy(3)
    policy.seed([7, 8, 9])
    first = np.stack([policy.act(None) for _ in range(5)])
    other = RandomPolicy(2)
    other.seed([9, 7])
    second = np.stack([other.act(None) for _ in range(5)])
    np.testing.assert_array_equal(first[:, 2], second[:, 0])
    np.testing.assert_array_equal(first[:, 0], second[:, 1])
    assert first.shape == (5, 3, 4) and np.all(np.abs(first) <= 1.0)


def test_registry_loads_baselines_lazily_and_names_missing_agents():
    assert registered_agents()["oracle"] == "baselines.oracle:make_policy"
    policy = load_factory("oracle")(2, {"condition": "static"})
    assert policy.obs_mode == "dict"
    with pytest.raises(AgentNotFoundError, match="unknown agent"):
        load_factory("nobody")
    with pytest.raises(AgentNotFoundError, match="no callable"):
        load_factory("baselines.oracle:no_such_factory")


def test_stack_observations_matches_the_vector_env_layout():
    obs = [{"ball": np.array([1.0, 2.0]), "touch": np.array([0.0])} for _ in range(3)]
    stacked = stack_observations(obs)
    assert stacked["ball"].shape == (3, 2) and stacked["touch"].shape == (3, 1)
    assert stack_observations([np.zeros(5), np.ones(5)]).shape == (2, 5)

"""Observations and the benchmark policy: validation, normalisation, action mapping, the factory."""

from __future__ import annotations

import numpy as np
import pytest

from aif_agent import AgentConfig, AIFAgent, make_policy
from aif_agent.agent import motor_command
from aif_agent.observations import OBS_SHAPES, observation_to_inputs


def _obs(batch: int | None = None) -> dict:
    rng = np.random.default_rng(0)
    o = {k: rng.normal(size=s).astype(np.float32) for k, s in OBS_SHAPES.items()}
    o["touch"] = np.zeros(1, np.float32)
    if batch is not None:
        o = {k: np.repeat(v[None], batch, axis=0) for k, v in o.items()}
    return o


@pytest.mark.parametrize("key", sorted(OBS_SHAPES))
def test_nan_observation_raises_value_error_naming_the_key(key):
    o = _obs(2)
    o[key] = o[key].copy()
    o[key].flat[0] = np.nan
    with pytest.raises(ValueError, match=key):
        observation_to_inputs(o, AgentConfig(), 2)


@pytest.mark.parametrize("key", sorted(OBS_SHAPES))
def test_wrong_shape_raises_value_error_with_expected_shape(key):
    o = _obs(2)
    o[key] = np.zeros((2, 7))
    with pytest.raises(ValueError, match=rf"{key}.*expected \(2, "):
        observation_to_inputs(o, AgentConfig(), 2)


def test_missing_key_raises_value_error():
    o = _obs(1)
    del o["ball"]
    with pytest.raises(ValueError, match="ball"):
        AIFAgent(batch_size=1).reset(o)


def test_single_unbatched_observation_is_accepted_for_batch_one():
    inp = observation_to_inputs(_obs(), AgentConfig(), 1)
    assert inp.y_prop.shape == (1, 4) and inp.y_vis.shape == (1, 5, 3, 2)


def test_normalisation_of_angles_and_lengths():
    o = _obs(1)
    o["joint_angles"][:] = np.pi / 2
    o["ball"][:] = [250.0, -500.0]
    inp = observation_to_inputs(o, AgentConfig(), 1)
    np.testing.assert_allclose(inp.y_prop, 0.5)
    np.testing.assert_allclose(inp.y_vis[0, 4, 2], [0.5, -1.0])


def test_policy_factory_protocol_and_action_range():
    pol = make_policy(3, {"link_lengths": (100, 140, 180, 80), "max_joint_speed": 0.05})
    assert pol.obs_mode == "dict"
    o = _obs(3)
    o["joint_angles"][:] = [-0.7, 0, 0, 0]
    pol.reset(o)
    a = pol.act(o)
    assert a.shape == (3, 4) and a.dtype == np.float32
    assert np.all(np.abs(a) <= 1.0)


def test_policy_factory_rejects_unknown_option():
    with pytest.raises(ValueError, match="not_an_option"):
        make_policy(1, {}, not_an_option=1)


def test_action_is_desired_joint_speed_over_max_speed():
    """With the belief 0.01 rad ahead of the arm and no intention, the P term asks for
    0.01 rad/step, i.e. 0.2 of max_joint_speed 0.05."""
    cfg = AgentConfig(action_ff=0.0, action_gain=1.0, n_settle=0)
    agent = AIFAgent(cfg, 1)
    o = _obs(1)
    agent.reset(o)
    inp = observation_to_inputs(o, cfg, 1)
    st = agent.state
    st.mu_int[0, :4, 0, 0] = inp.y_prop[0] + 0.01 / np.pi
    eps_prop, action = motor_command(st, inp, cfg)
    np.testing.assert_allclose(eps_prop, -0.01 / np.pi, rtol=1e-6)
    np.testing.assert_allclose(action, 0.2, rtol=1e-6)


def test_config_rejects_unknown_solver_and_bad_geometry():
    with pytest.raises(ValueError, match="ext_solver"):
        AgentConfig(ext_solver="euler")
    with pytest.raises(ValueError, match="link_lengths"):
        AgentConfig(link_lengths=(100.0, 140.0, 180.0))

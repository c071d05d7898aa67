"""The functional core: the step takes a state and returns a new one, the solver table, the shell."""

from __future__ import annotations

import numpy as np
import pytest

toolreach_env = pytest.importorskip("toolreach_env")

from aif_agent import AgentConfig, AIFAgent  # noqa: E402
from aif_agent.agent import StepRecord, init_state, perceive, step  # noqa: E402
from aif_agent.config import EXT_SOLVER_ALIASES, EXT_SOLVERS  # noqa: E402
from aif_agent.kinematics import wrap_angle  # noqa: E402
from aif_agent.observations import observation_to_inputs  # noqa: E402
from aif_agent.policy import make_policy  # noqa: E402
from aif_agent.solvers import SOLVERS  # noqa: E402
from aif_agent.state import make_params  # noqa: E402
from toolreach_env.conditions import DEFAULT_GEOMETRY  # noqa: E402
from toolreach_env.planar import wrap_angle as planar_wrap_angle  # noqa: E402

SOLVER_CONFIGS = {
    "gauss_newton": AgentConfig(n_settle=5),
    "jacobi": AgentConfig(ext_solver="jacobi", n_settle=5),
}


def _inputs(cfg: AgentConfig, n: int = 2, seed: int = 3):
    envs = [toolreach_env.ToolReachEnv(condition="moving_both") for _ in range(n)]
    obs = [env.reset(seed=seed + i)[0] for i, env in enumerate(envs)]
    for env in envs:
        env.close()
    return observation_to_inputs({k: np.stack([o[k] for o in obs]) for k in obs[0]}, cfg, n)


def _arrays(state) -> dict[str, np.ndarray]:
    return {
        name: np.array(value)
        for name, value in zip(state._fields, state, strict=True)
        if isinstance(value, np.ndarray)
    }


def test_every_configurable_solver_is_in_the_table_and_only_those():
    assert sorted(SOLVERS) == sorted(EXT_SOLVERS)
    for name, solver in SOLVERS.items():
        assert solver.name == name


def test_the_former_solver_name_sweep_builds_the_same_gauss_newton_agent():
    """Run configurations stored with ``ext_solver="sweep"`` (the solver's former name) stay
    re-runnable: the config is the Gauss-Newton one, and so are its steps."""
    assert EXT_SOLVER_ALIASES == {"sweep": "gauss_newton"}
    old = AgentConfig(ext_solver="sweep", n_settle=5)
    assert old == SOLVER_CONFIGS["gauss_newton"]
    assert old.ext_solver == "gauss_newton"
    assert make_policy(1, None, ext_solver="sweep").agent.config.ext_solver == "gauss_newton"
    inp = _inputs(old)
    actions = []
    for cfg in (old, SOLVER_CONFIGS["gauss_newton"]):
        params = make_params(cfg)
        actions.append(step(init_state(params, inp), inp, params)[1])
    np.testing.assert_array_equal(actions[0], actions[1])
    with pytest.raises(ValueError, match="ext_solver='euler'.*'gauss_newton' or 'jacobi'"):
        AgentConfig(ext_solver="euler")


@pytest.mark.parametrize("solver", sorted(SOLVER_CONFIGS))
def test_step_leaves_the_given_state_unchanged_and_is_repeatable(solver):
    cfg = SOLVER_CONFIGS[solver]
    params, inp = make_params(cfg), _inputs(cfg)
    state = init_state(params, inp)
    for _ in range(3):  # past the first discrete step
        state, _, _ = step(state, inp, params)
    before = _arrays(state)
    new_a, action_a, record_a = step(state, inp, params)
    for key, value in _arrays(state).items():
        np.testing.assert_array_equal(value, before[key], err_msg=key)
    new_b, action_b, record_b = step(state, inp, params)
    np.testing.assert_array_equal(action_a, action_b)
    for key, value in _arrays(new_a).items():
        np.testing.assert_array_equal(value, getattr(new_b, key), err_msg=key)
    assert new_a.t == state.t + 1
    assert isinstance(record_a, StepRecord)
    np.testing.assert_array_equal(record_a.action, action_a)
    np.testing.assert_array_equal(record_a.eps_ext, record_b.eps_ext)


@pytest.mark.parametrize("solver", sorted(SOLVER_CONFIGS))
def test_perception_leaves_the_given_state_unchanged_and_takes_no_action(solver):
    cfg = SOLVER_CONFIGS[solver]
    params, inp = make_params(cfg), _inputs(cfg)
    state = init_state(params, inp)
    before = _arrays(state)
    new, record = perceive(state, inp, params)
    for key, value in _arrays(state).items():
        np.testing.assert_array_equal(value, before[key], err_msg=key)
    assert record.action is None and new.t == state.t
    assert not np.array_equal(new.mu_int, state.mu_int)


def test_shell_keeps_the_state_and_record_of_the_functional_step():
    cfg = SOLVER_CONFIGS["gauss_newton"]
    envs = [toolreach_env.ToolReachEnv(condition="moving_both") for _ in range(2)]
    obs = [env.reset(seed=3 + i)[0] for i, env in enumerate(envs)]
    batched = {k: np.stack([o[k] for o in obs]) for k in obs[0]}
    agent = AIFAgent(cfg, 2)
    agent.reset(batched)
    assert agent.record is None
    params, inp = make_params(cfg), observation_to_inputs(batched, cfg, 2)
    state = init_state(params, inp)
    for _ in range(4):
        state, action, record = step(state, inp, params)
        np.testing.assert_array_equal(agent.act(batched), action)
    for key, value in _arrays(state).items():
        np.testing.assert_array_equal(getattr(agent.state, key), value, err_msg=key)
    tr = agent.trace()
    assert list(tr) == [
        "mu_int",
        "mu_int1",
        "mu_ext",
        "mu_ext1",
        "log_ev4",
        "log_ev5",
        "v4",
        "v5",
        "s",
        "D",
        "G",
        "q_pi",
        "hand_px",
        "eps_ext",
        "eps_vis",
        "eps_prop",
        "action",
    ]
    np.testing.assert_array_equal(tr["eps_prop"], record.eps_prop)
    agent.perceive(batched)
    assert "action" not in agent.trace() and "eps_prop" in agent.trace()
    for env in envs:
        env.close()


def test_geometry_defaults_are_the_envs():
    cfg = AgentConfig()
    assert cfg.link_lengths == DEFAULT_GEOMETRY.link_lengths
    assert cfg.tool_length == DEFAULT_GEOMETRY.tool_length
    assert cfg.max_joint_speed == DEFAULT_GEOMETRY.max_joint_speed


def test_normalised_angle_wrapping_is_the_worlds_in_units_of_180_degrees():
    a = np.linspace(-7.3, 7.3, 1001)
    # the same map up to the last bit (the agent's form is cheaper), in [-1, 1)
    np.testing.assert_allclose(wrap_angle(a), planar_wrap_angle(a, 1.0), rtol=0, atol=1e-14)
    w = wrap_angle(a)
    assert np.all((w >= -1.0) & (w < 1.0))
    assert wrap_angle(np.array(1.0)) == -1.0
    assert wrap_angle(np.array(-1.0)) == -1.0
    assert wrap_angle(np.array(3.0)) == -1.0

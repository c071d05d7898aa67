"""Fidelity 5: a batch of B trials acts exactly as B single-trial agents."""

from __future__ import annotations

import numpy as np
import pytest

toolreach_env = pytest.importorskip("toolreach_env")

from aif_agent import AgentConfig, AIFAgent  # noqa: E402


def _envs(n: int):
    conds = ["moving_ball", "moving_tool", "moving_both", "static"]
    envs = [toolreach_env.ToolReachEnv(condition=conds[i % 4]) for i in range(n)]
    obs = [env.reset(seed=10 + i)[0] for i, env in enumerate(envs)]
    return envs, obs


def _stack(obs_list):
    return {k: np.stack([o[k] for o in obs_list]) for k in obs_list[0]}


def test_batch_of_trials_equals_single_trial_agents():
    n, steps = 4, 60
    envs, obs = _envs(n)
    batch = AIFAgent(AgentConfig(), batch_size=n)
    singles = [AIFAgent(AgentConfig(), batch_size=1) for _ in range(n)]
    batch.reset(_stack(obs))
    for agent, o in zip(singles, obs, strict=True):
        agent.reset(o)
    for _ in range(steps):
        a_batch = batch.act(_stack(obs))
        a_single = np.concatenate([ag.act(o) for ag, o in zip(singles, obs, strict=True)])
        np.testing.assert_allclose(a_batch, a_single, rtol=0, atol=1e-10)
        obs = [env.step(a.astype(np.float32))[0] for env, a in zip(envs, a_batch, strict=True)]
    for env in envs:
        env.close()

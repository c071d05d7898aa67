"""One contract, every registered agent: action shape and range, batch independence, seeding.

Run over whatever the ``toolreach.agents`` entry points list, so an agent added to
``pyproject.toml`` is held to the same contract without a test of its own.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from toolreach_env.benchmark.agents import load_agent, registered_agents  # noqa: E402
from toolreach_env.benchmark.episode import DEFAULT_ENV, make_env_batch, play_episodes  # noqa: E402
from toolreach_env.benchmark.policy import obs_mode_of  # noqa: E402
from toolreach_env.benchmark.protocol import ProtocolConfig, make_trials  # noqa: E402
from toolreach_env.benchmark.runner import RunConfig, run_trials  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MODELS = {algo: ROOT / "models" / algo / "seed0" / "model.zip" for algo in ("ppo", "sac")}
"""A committed model for each agent that needs one."""
PROTOCOL = ProtocolConfig(conditions=("moving_both",), n_trials=3, n_steps=80, seed=100)


def _config(agent: str, batch_size: int) -> RunConfig:
    options: tuple[tuple[str, object], ...] = ()
    if load_agent(agent).info.requires_model:
        if agent not in MODELS:
            pytest.skip(f"no committed model for {agent!r}")
        options = (("model", str(MODELS[agent])),)
    return RunConfig(
        agent=agent, protocol=PROTOCOL, agent_options=options, batch_size=batch_size, progress=False
    )


@pytest.fixture(params=sorted(registered_agents()))
def agent(request):
    return request.param


def test_agent_acts_in_range_for_a_batch(agent):
    config = _config(agent, 3)
    policy = config.resolved_agent.make(3, {"condition": "moving_both"}, **config.options)
    envs = make_env_batch(DEFAULT_ENV, "moving_both", 3, obs_mode_of(policy), {})
    actions = []
    act = policy.act
    policy.act = lambda obs: actions.append(np.asarray(act(obs))) or actions[-1]
    for _ in play_episodes(policy, envs, make_trials(PROTOCOL), 20, label=agent):
        pass
    envs.close()
    stacked = np.stack(actions)
    assert stacked.shape == (20, 3, 4)
    assert np.all(np.isfinite(stacked)) and np.all(np.abs(stacked) <= 1.0)


def test_agent_results_do_not_depend_on_the_batch_and_replay_exactly(agent):
    specs = make_trials(PROTOCOL)
    together = run_trials(_config(agent, 3), specs)
    alone = [record for spec in specs for record in run_trials(_config(agent, 1), [spec])]
    assert together == alone
    assert run_trials(_config(agent, 3), specs) == together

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

from toolreach_env import ToolReachEnv  # noqa: E402
from toolreach_env.benchmark.agents import agent_info, load_factory, registered_agents  # noqa: E402
from toolreach_env.benchmark.episode import play_episodes  # noqa: E402
from toolreach_env.benchmark.protocol import ProtocolConfig, make_trials  # noqa: E402
from toolreach_env.benchmark.runner import RunConfig, run_trials  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MODELS = {algo: ROOT / "models" / algo / "seed0" / "model.zip" for algo in ("ppo", "sac")}
"""A committed model for each agent that needs one."""
PROTOCOL = ProtocolConfig(conditions=("moving_both",), n_trials=3, n_steps=80, seed=100)


def _config(agent: str, batch_size: int) -> RunConfig:
    options: tuple[tuple[str, object], ...] = ()
    if agent_info(agent).requires_model:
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
    policy = load_factory(agent)(3, {"condition": "moving_both"}, **config.options)
    envs = [
        ToolReachEnv(condition="moving_both", obs_mode=getattr(policy, "obs_mode", "dict")) for _ in range(3)
    ]
    actions = []
    act = policy.act
    policy.act = lambda obs: actions.append(np.asarray(act(obs))) or actions[-1]
    for _ in play_episodes(policy, envs, make_trials(PROTOCOL), 20, label=agent):
        pass
    for env in envs:
        env.close()
    stacked = np.stack(actions)
    assert stacked.shape == (20, 3, 4)
    assert np.all(np.isfinite(stacked)) and np.all(np.abs(stacked) <= 1.0)


def test_agent_results_do_not_depend_on_the_batch_and_replay_exactly(agent):
    specs = make_trials(PROTOCOL)
    together = run_trials(_config(agent, 3), specs)
    alone = [record for spec in specs for record in run_trials(_config(agent, 1), [spec])]
    assert together == alone
    assert run_trials(_config(agent, 3), specs) == together

"""Behaviour and robustness through the real env (slow ones marked ``slow``)."""

from __future__ import annotations

import numpy as np
import pytest

toolreach_env = pytest.importorskip("toolreach_env")

from aif_agent import make_policy  # noqa: E402
from toolreach_env.benchmark.protocol import ProtocolConfig, make_trial  # noqa: E402


def _run(condition: str, indices: list[int], n_steps: int, env_kwargs: dict | None = None):
    env_kwargs = env_kwargs or {}
    proto = ProtocolConfig.create(n_steps=n_steps)
    specs = [make_trial(proto, condition, i) for i in indices]
    envs = [toolreach_env.ToolReachEnv(condition=condition, **env_kwargs) for _ in specs]
    obs_l = [e.reset(seed=s.seed, options=s.reset_options())[0] for e, s in zip(envs, specs, strict=True)]
    keys = list(obs_l[0])
    obs = {k: np.stack([o[k] for o in obs_l]) for k in keys}
    policy = make_policy(len(specs), env_kwargs)
    policy.reset(obs)
    tip = np.empty((len(specs), n_steps))
    grasped = np.zeros(len(specs), bool)
    finite = True
    for t in range(n_steps):
        act = policy.act(obs)
        finite &= bool(np.all(np.isfinite(act)))
        finite &= all(bool(np.all(np.isfinite(v))) for v in policy.trace().values())
        outs = [e.step(act[i]) for i, e in enumerate(envs)]
        for i, o in enumerate(outs):
            tip[i, t] = o[4]["tip_to_ball"]
            grasped[i] = o[4]["grasped"]
        obs = {k: np.stack([o[0][k] for o in outs]) for k in keys}
    for e in envs:
        e.close()
    return tip, grasped, finite


def test_static_trial_picks_tool_and_reaches_ball_quickly():
    tip, grasped, finite = _run("static", [0], 800)
    assert finite and grasped[0]
    assert tip[0, -100:].mean() < 100.0


@pytest.mark.slow
def test_static_trials_succeed():
    tip, grasped, finite = _run("static", list(range(6)), 3000)
    assert finite
    success = grasped & (tip[:, -300:].mean(axis=1) < 100.0)
    assert success.mean() >= 5 / 6


@pytest.mark.slow
@pytest.mark.parametrize("condition", ["moving_tool", "moving_ball", "moving_both"])
def test_no_nan_at_top_speed_with_vision_noise(condition):
    """Robustness: 8 px/step and 5 px vision noise, finite beliefs and actions throughout
    (reduced length: 1000 steps)."""
    idx = [8, 17]  # speed index % 9 == 8
    _, _, finite = _run(condition, idx, 1000, {"vision_noise_std": 5.0})
    assert finite

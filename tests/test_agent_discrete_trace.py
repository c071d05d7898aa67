"""The discrete model's course through a trial: start -> at tool -> at ball / grasped.

Runs a few static benchmark trials of the tuning set (base seed 100) with the default
agent and reads the discrete posterior ``s`` at the end of every discrete step: the most
probable position (start, at tool, at ball; each summed over the tool's status) must visit
the three positions in this order, and the trial must end in "at ball / grasped" once the
tool is held and the ball reached.
"""

from __future__ import annotations

import numpy as np

from aif_agent import make_policy
from aif_agent.discrete import N_STATES, state_index, state_name
from toolreach_env.benchmark.episode import DEFAULT_ENV, make_env_batch, play_episodes
from toolreach_env.benchmark.protocol import ProtocolConfig, make_trial

N_STEPS = 900


def _positions(s: np.ndarray) -> np.ndarray:
    """Most probable position of ``s`` ``(..., 6)``: 0 start, 1 at tool, 2 at ball."""
    return np.argmax(s[..., 0::2] + s[..., 1::2], axis=-1)


def _run(indices: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    protocol = ProtocolConfig.create(seed=100, n_steps=N_STEPS)
    specs = [make_trial(protocol, "static", i) for i in indices]
    policy = make_policy(len(specs), {})
    envs = make_env_batch(DEFAULT_ENV, "static", len(specs), "dict", {})
    n_tau = policy.agent.config.n_tau
    s = np.zeros((N_STEPS // n_tau, len(specs), N_STATES))
    tip = np.zeros((N_STEPS, len(specs)))
    grasped = np.zeros((N_STEPS, len(specs)), bool)
    for t, info in play_episodes(policy, envs, specs, N_STEPS, label="test"):
        if t % n_tau == n_tau - 1:
            s[t // n_tau] = policy.agent.state.s
        tip[t] = info["tip_to_ball"]
        grasped[t] = info["grasped"]
    envs.close()
    return s, tip, grasped


def test_discrete_posterior_goes_start_tool_ball_and_ends_at_ball_grasped():
    s, tip, grasped = _run([0, 1, 2, 3])
    for i in range(s.shape[1]):
        assert grasped[-1, i] and tip[-100:, i].mean() < 100.0, f"trial {i} did not complete the task"
        pos = _positions(s[:, i])
        seq = [int(pos[0])] + [int(p) for k, p in enumerate(pos[1:]) if p != pos[k]]
        assert seq[:3] == [0, 1, 2], f"trial {i}: positions {seq}"
        assert 0 not in seq[1:], f"trial {i} went back to the start: {seq}"
        final = int(np.argmax(s[-1, i]))
        assert final == state_index(2, 1), f"trial {i} ends at {state_name(final)}"
        # the grasped state is believed only once touch reports the grasp
        first_grasp_step = int(np.argmax(grasped[:, i]))
        believed_grasped = s[:, i, 1::2].sum(axis=-1) > 0.5
        n_tau = tip.shape[0] // s.shape[0]
        assert not believed_grasped[: first_grasp_step // n_tau].any()

"""Link lengths: both solvers leave the body's link lengths where they start (the arm's own
lengths are known), so the solver ablation row compares solvers only; the virtual link's
length is inferred unless ``infer_tool_length`` is off (the authors' code of the paper
freezes every length)."""

from __future__ import annotations

import numpy as np
import pytest

toolreach_env = pytest.importorskip("toolreach_env")

from aif_agent import AgentConfig, AIFAgent  # noqa: E402
from aif_agent.presets import PAPER  # noqa: E402
from aif_agent.state import N_JOINT, VIRTUAL_LEVEL, make_params  # noqa: E402

CONFIGS = {
    "gauss_newton": AgentConfig(),
    "jacobi, preconditioned": AgentConfig(ext_solver="jacobi"),
    "jacobi, plain Euler (the paper preset's update)": AgentConfig(
        ext_solver="jacobi", precondition=False, dt=0.3, pi_ext_pos=0.5, pi_ext_phi=1.0
    ),
}


def _lengths_after(
    cfg: AgentConfig, n_steps: int = 40, n: int = 2, seed: int = 5
) -> tuple[np.ndarray, np.ndarray]:
    """``(start, end)`` intrinsic lengths ``(B, L, E)`` of an agent acting on moving_both trials
    (zero for the virtual level's arm entity, which does not exist)."""
    envs = [toolreach_env.ToolReachEnv(condition="moving_both") for _ in range(n)]
    obs = [env.reset(seed=seed + i)[0] for i, env in enumerate(envs)]
    agent = AIFAgent(cfg, batch_size=n)
    batch = {k: np.stack([o[k] for o in obs]) for k in obs[0]}
    agent.reset(batch)
    start = agent.state.mu_int[..., 1].copy()
    for _ in range(n_steps):
        actions = agent.act(batch)
        obs = [env.step(a)[0] for env, a in zip(envs, actions, strict=True)]
        batch = {k: np.stack([o[k] for o in obs]) for k in obs[0]}
    for env in envs:
        env.close()
    exists = make_params(cfg).ent_mask
    return start * exists, agent.state.mu_int[..., 1] * exists


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_no_solver_changes_the_body_link_lengths(name):
    cfg = CONFIGS[name]
    start, end = _lengths_after(cfg)
    body = make_params(cfg).eta_len[:N_JOINT]
    np.testing.assert_array_equal(start[:, :N_JOINT], np.broadcast_to(body, start[:, :N_JOINT].shape))
    np.testing.assert_array_equal(end[:, :N_JOINT], start[:, :N_JOINT])
    # the virtual link's length is inferred by default: the tool pathway fits the seen tool
    assert not np.array_equal(end[:, VIRTUAL_LEVEL, 1:], start[:, VIRTUAL_LEVEL, 1:])


@pytest.mark.parametrize("solver", ["gauss_newton", "jacobi"])
def test_infer_tool_length_off_freezes_the_virtual_link_in_both_solvers(solver):
    start, end = _lengths_after(AgentConfig(ext_solver=solver, infer_tool_length=False))
    np.testing.assert_array_equal(end, start)


def test_the_paper_preset_updates_no_length():
    """The authors' code of the paper updates no length (``lr_len = 0``); neither does the preset."""
    assert PAPER.infer_tool_length is False
    start, end = _lengths_after(PAPER)
    np.testing.assert_array_equal(end, start)

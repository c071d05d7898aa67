"""The training variant of the RL baselines: shorter episodes, speed 0 oversampled; defaults unchanged.

``max_episode_steps`` truncates a training episode, flagged as a time limit (so SB3
bootstraps it, and SAC's replay buffer stores it as a timeout, not an end), in both vector
envs; ``speed_zero_fraction`` puts that fraction of the training episodes at speed 0 (the
others uniform over 1..8), counted over thousands of seeded episodes with a tolerance of
several standard deviations; left out, it is today's uniform draw, bit for bit.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from baselines.rl import hyperparams, train  # noqa: E402
from baselines.rl.envs import MixedConditionEnv, make_training_vec_env, training_vec_env  # noqa: E402
from toolreach_env.conditions import BENCHMARK_CONDITIONS  # noqa: E402
from toolreach_env.vector import draw_speed_level  # noqa: E402

LEVELS = 9


@pytest.mark.parametrize(("vec_env", "n_envs"), [("batched", 3), ("subproc", 2)])
def test_training_episodes_truncate_at_max_episode_steps_flagged_as_a_time_limit(
    vec_env: str, n_envs: int
) -> None:
    venv = make_training_vec_env(n_envs, BENCHMARK_CONDITIONS, {}, 50, LEVELS, vec_env)
    try:
        venv.seed(3)
        venv.reset()
        for step in range(1, 101):
            _, _, dones, infos = venv.step(np.zeros((n_envs, 4), dtype=np.float32))
            assert dones.tolist() == [step % 50 == 0] * n_envs, step
            for done, info in zip(dones, infos, strict=True):
                assert info.get("TimeLimit.truncated", False) == bool(done)
                assert ("terminal_observation" in info) == bool(done)
            if step % 50 == 0:
                assert [info["episode"]["l"] for info in infos] == [50] * n_envs  # VecMonitor's length
    finally:
        venv.close()


def test_sac_stores_a_truncated_training_episode_as_a_timeout_so_it_is_bootstrapped() -> None:
    hp = hyperparams.read_hyperparameters(
        "sac",
        overrides={
            "n_envs": 1,
            "max_episode_steps": 50,
            "learning_starts": 200,
            "buffer_size": 500,
            "policy_kwargs.net_arch": [8, 8],
        },
    )
    model = train.build_model("sac", hp, seed=0)
    try:
        model.learn(120)
        rb = model.replay_buffer
        ended = np.flatnonzero(rb.dones[: rb.pos, 0]).tolist()
        assert ended == [49, 99]  # the 50th and 100th transition, each the end of an episode
        assert rb.timeouts[ended, 0].all() and rb.handle_timeout_termination  # bootstrapped, not terminal
    finally:
        model.get_env().close()


def _level(tool_speed: float, ball_speed: float) -> int:
    """The episode's speed level: that of its moving objects (a static one is at 0)."""
    return int(max(tool_speed, ball_speed))


def _batched_levels(n_envs: int, steps: int, fraction: float | None) -> list[int]:
    """The speed level of every episode of a seeded batched training env of one-step episodes."""
    venv = make_training_vec_env(n_envs, BENCHMARK_CONDITIONS, {}, 1, LEVELS, "batched", fraction)
    try:
        venv.seed(11)
        venv.reset()
        scenes = venv.venv.venv  # VecMonitor -> BatchedVecEnv -> ToolReachVectorEnv
        levels = []
        for _ in range(steps):
            levels += [_level(s.tool_speed, s.ball_speed) for s in map(scenes.episode_start, range(n_envs))]
            venv.step(np.zeros((n_envs, 4), dtype=np.float32))
    finally:
        venv.close()
    return levels


def _worker_env_levels(episodes: int, fraction: float | None) -> list[int]:
    """The same for the subprocess workers' env, reset ``episodes`` times."""
    env = MixedConditionEnv(speed_levels=LEVELS, speed_zero_fraction=fraction)
    try:
        infos = [env.reset(seed=11)[1]] + [env.reset()[1] for _ in range(episodes - 1)]
    finally:
        env.close()
    return [_level(info["tool_speed"], info["ball_speed"]) for info in infos]


@pytest.mark.parametrize("source", ["batched", "worker"])
def test_speed_zero_fraction_sets_the_share_of_speed_0_episodes_the_rest_uniform(source: str) -> None:
    # 3200 (1500) seeded episodes: one standard deviation of the share is 0.008 (0.012), the
    # tolerances are more than 4 of them, and the seed makes the count the same every run
    if source == "batched":
        levels, tolerance = _batched_levels(32, 100, 0.33), 0.04
    else:
        levels, tolerance = _worker_env_levels(1500, 0.33), 0.05
    counts = Counter(levels)
    assert set(counts) == set(range(LEVELS))
    assert counts[0] / len(levels) == pytest.approx(0.33, abs=tolerance)
    for level in range(1, LEVELS):
        assert counts[level] / len(levels) == pytest.approx(0.67 / 8, abs=tolerance)
    assert Counter(_worker_env_levels(300, 1.0)) == {0: 300}  # the bounds are honoured exactly
    assert 0 not in Counter(_worker_env_levels(300, 0.0))


def test_by_default_speeds_are_drawn_as_before_and_episodes_are_the_protocols_length() -> None:
    for algo in ("ppo", "sac"):
        section = hyperparams.read_hyperparameters(algo)
        assert section["speed_zero_fraction"] is None and section["max_episode_steps"] == 3000
    # the default draw is the one integers(9) call of before, consuming the generator alike
    ours, before = np.random.default_rng(5), np.random.default_rng(5)
    assert [draw_speed_level(ours, LEVELS) for _ in range(500)] == [
        int(before.integers(LEVELS)) for _ in range(500)
    ]
    assert ours.bit_generator.state == before.bit_generator.state
    levels = Counter(_batched_levels(32, 100, None))
    assert levels[0] / sum(levels.values()) == pytest.approx(1 / LEVELS, abs=0.03)
    default = training_vec_env(hyperparams.read_hyperparameters("sac", overrides={"n_envs": 2}))
    try:
        assert default.venv.venv._zero_fraction is None
    finally:
        default.close()


def test_a_bad_speed_zero_fraction_is_a_one_line_error_naming_it() -> None:
    for value in (1.5, -0.1, "a third", True):
        with pytest.raises(hyperparams.HyperparameterError, match=r"speed_zero_fraction=.*\[0, 1\]"):
            hyperparams.read_hyperparameters("sac", overrides={"speed_zero_fraction": value})
    with pytest.raises(hyperparams.HyperparameterError, match="speed_zero_fraction needs speed_levels"):
        hyperparams.read_hyperparameters("sac", overrides={"speed_zero_fraction": 0.3, "speed_levels": None})


def test_a_run_configured_before_speed_zero_fraction_existed_still_resumes(tmp_path: Path) -> None:
    import yaml

    settings = {"n_envs": 1, "n_steps": 64, "batch_size": 64, "n_epochs": 1, "eval_freq": 0}
    hp = hyperparams.read_hyperparameters("ppo", overrides={**settings, "policy_kwargs.net_arch": [8]})
    run = tmp_path / "run"
    train.train("ppo", hp, run, 64)
    config = yaml.safe_load((run / "config.yaml").read_text())
    del config["hyperparams"]["speed_zero_fraction"]  # as an older version wrote it
    (run / "config.yaml").write_text(yaml.safe_dump(config))
    assert train.train("ppo", hp, run, 128, resume=True).session_steps == 64
    stored = yaml.safe_load((run / "config.yaml").read_text())["hyperparams"]
    with pytest.raises(hyperparams.HyperparameterError, match="another config"):
        train.train("ppo", {**hp, "speed_zero_fraction": 0.5}, run, 192, resume=True)
    assert json.dumps(stored["speed_zero_fraction"]) == "null"

"""rl-baselines3-zoo trains on ToolReach through the shipped files, for every id."""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

from toolreach_env import ENV_IDS, GOAL_ENV_IDS

pytest.importorskip("rl_zoo3")

ROOT = Path(__file__).resolve().parents[1]
ZOO = ROOT / "baselines" / "zoo"
ALL_IDS = sorted({*ENV_IDS, *GOAL_ENV_IDS})


def _sections(algo: str) -> dict:
    with (ZOO / f"{algo}.yml").open() as handle:
        return yaml.load(handle, Loader=yaml.UnsafeLoader)  # the zoo's own loader


def _zoo_train(algo: str, env_id: str, steps: int, log: Path, *extra: str) -> subprocess.CompletedProcess:
    cmd = [
        sys.executable, "-m", "rl_zoo3.train", "--algo", algo, "--env", env_id,
        "--gym-packages", "toolreach_env", "--conf-file", str(ZOO / f"{algo}.yml"),
        "-n", str(steps), "--eval-freq", "-1", "--seed", "0", "--num-threads", "1",
        "--log-folder", str(log), *extra,
    ]  # fmt: skip
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy"}
    return subprocess.run(cmd, cwd=log.parent, env=env, capture_output=True, text=True, timeout=400)


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_every_id_has_a_section_whose_policy_fits_its_observation(algo):
    from stable_baselines3.common.env_util import make_vec_env  # noqa: F401 (the zoo's stack)
    from torch import nn  # noqa: F401 (policy_kwargs strings name nn.*)

    sections = _sections(algo)
    for env_id in ALL_IDS:
        params = sections[env_id]
        env = gym.make(env_id)
        wrapper = params.get("env_wrapper")
        if wrapper:
            module, _, name = wrapper.rpartition(".")
            env = getattr(__import__(module, fromlist=[name]), name)(env)
        space = env.observation_space
        if params["policy"] == "MlpPolicy":
            assert isinstance(space, gym.spaces.Box) and space.shape == (35,), env_id
            assert params["normalize"]["norm_obs"] is True
        else:
            assert params["policy"] == "MultiInputPolicy" and isinstance(space, gym.spaces.Dict), env_id
        assert isinstance(eval(params["policy_kwargs"]), dict)  # noqa: S307 - how the zoo reads it
        env.close()


def test_zoo_trains_ppo_with_the_shipped_file_and_the_benchmark_evaluates_it(tmp_path):
    log = tmp_path / "logs"
    done = _zoo_train("ppo", "toolreach/ToolReachStatic-v0", 2048, log)
    assert done.returncode == 0, done.stderr[-3000:]
    run = log / "ppo" / "toolreach-ToolReachStatic-v0_1"
    model = run / "toolreach-ToolReachStatic-v0.zip"
    assert model.is_file() and (run / "toolreach-ToolReachStatic-v0" / "vecnormalize.pkl").is_file()
    with (run / "0.monitor.csv").open() as handle:
        next(handle)  # the monitor's JSON header line
        assert "is_success" in next(csv.reader(handle))
    # the README's step: the statistics beside the model, then `toolreach evaluate --agent ppo`
    shutil.copy(
        run / "toolreach-ToolReachStatic-v0" / "vecnormalize.pkl",
        run / "toolreach-ToolReachStatic-v0.vecnormalize.pkl",
    )
    from toolreach_env.benchmark.cli import main

    out = tmp_path / "eval"
    args = ["evaluate", "--agent", "ppo", "--model", str(model), "--conditions", "static"]
    assert (
        main([*args, "--trials", "2", "--steps", "50", "--workers", "1", "--out", str(out), "--no-progress"])
        == 0
    )
    assert len((out / "trials.jsonl").read_text().splitlines()) == 2


def test_zoo_trains_sac_with_her_on_the_goal_id(tmp_path):
    log = tmp_path / "logs"
    done = _zoo_train(
        "sac", "toolreach/ToolReachGoal-v1", 300, log,
        "--env-kwargs", "max_episode_steps:100", "-params", "learning_starts:200", "batch_size:64",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    model = log / "sac" / "toolreach-ToolReachGoal-v1_1" / "toolreach-ToolReachGoal-v1.zip"
    from stable_baselines3 import SAC, HerReplayBuffer

    env = gym.make("toolreach/ToolReachGoal-v1")
    loaded = SAC.load(model, env=env, device="cpu")
    assert loaded.replay_buffer_class is HerReplayBuffer
    obs, _ = env.reset(seed=0)
    action, _ = loaded.predict(obs, deterministic=True)
    assert action.shape == (4,) and np.all(np.abs(action) <= 1)
    env.close()

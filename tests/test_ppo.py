"""The PPO baseline: training smoke run, save/load fidelity, resume, bad input (issue 5)."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from baselines import ppo  # noqa: E402
from toolreach_env.benchmark import cli  # noqa: E402
from toolreach_env.benchmark.protocol import ProtocolConfig, make_trials  # noqa: E402
from toolreach_env.benchmark.runner import RunConfig, run_trials  # noqa: E402

# A tiny in-process setup (DummyVecEnv, 64-step rollouts, short episodes) for the unit tests.
TINY = {
    "n_envs": 1,
    "max_episode_steps": 200,
    "checkpoint_freq": 128,
    "eval_freq": 0,
    "ppo.n_steps": 64,
    "ppo.batch_size": 64,
    "ppo.n_epochs": 1,
    "ppo.net_arch": [16, 16],
}


def _tiny_config(**extra: object) -> ppo.TrainConfig:
    return ppo.load_config(**{**TINY, **extra})


def _snapshot(path: Path) -> dict[str, bytes]:
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """`toolreach train-ppo --timesteps 20000` (2 subprocess envs, short rollouts)."""
    out = tmp_path_factory.mktemp("ppo") / "run"
    code = cli.main(
        [
            "train-ppo",
            "--timesteps", "20000",
            "--out", str(out),
            "--set", "n_envs=2",
            "--set", "ppo.n_steps=1024",
            "--set", "ppo.n_epochs=1",
            "--set", "ppo.batch_size=1024",
            "--set", "ppo.net_arch=[32,32]",
            "--set", "eval_freq=10000",
            "--set", "eval_trials=1",
            "--set", "eval_steps=200",
            "--set", "checkpoint_freq=8192",
        ]
    )  # fmt: skip
    assert code == 0
    return out


def test_train_ppo_command_writes_model_stats_config_and_logs(smoke_run: Path) -> None:
    state = json.loads((smoke_run / "train_state.json").read_text())
    assert state["num_timesteps"] == 20480  # whole rollouts of 2 x 1024 steps
    assert (smoke_run / "model.zip").is_file()
    assert (smoke_run / "model.vecnormalize.pkl").is_file()
    assert list((smoke_run / "tb").rglob("events.out.tfevents.*"))
    evals = [json.loads(line) for line in (smoke_run / "eval.jsonl").read_text().splitlines()]
    assert [e["steps"] for e in evals] == [10240, 20480]
    assert {"success_moving_tool", "success_moving_ball", "success_moving_both"} <= set(evals[0])
    curve = [json.loads(line) for line in (smoke_run / "curve.jsonl").read_text().splitlines()]
    assert curve[-1]["steps"] == 20480
    import yaml

    config = yaml.safe_load((smoke_run / "config.yaml").read_text())
    assert config["seed"] == 0 and config["train"]["n_envs"] == 2
    assert config["ppo"]["n_steps"] == 1024
    assert {"torch", "stable_baselines3", "gymnasium", "pymunk"} <= set(config["versions"])


def test_saved_model_evaluates_through_the_runner(smoke_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "eval"
    code = cli.main(
        [
            "evaluate", "--agent", "ppo", "--model", str(smoke_run / "model.zip"),
            "--trials", "2", "--steps", "100", "--workers", "1", "--no-progress",
            "--out", str(out),
        ]
    )  # fmt: skip
    assert code == 0
    records = [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()]
    assert len(records) == 6  # 3 conditions x 2 trials
    assert (out / "summary.md").is_file()


def test_loaded_model_acts_exactly_as_before_saving(tmp_path: Path) -> None:
    config = _tiny_config()
    model = ppo.build_model(config, seed=3)
    try:
        model.learn(128)
        normalizer = ppo.ObsNormalizer.from_vec_normalize(model.get_env())
        protocol = ProtocolConfig(n_trials=2, n_steps=1)
        env = ppo.MixedConditionEnv()
        obs = np.stack([env.reset(seed=s)[0] for s in range(6)])
        env.close()
        before = ppo.PPOPolicy(model, normalizer, batch_size=6).act(obs)
        path = ppo.save_model(model, tmp_path / "m.zip")
    finally:
        model.get_env().close()
    after = ppo.make_policy(6, {}, model=path).act(obs)
    np.testing.assert_array_equal(before, after)
    assert before.shape == (6, 4) and np.all(np.abs(before) <= 1.0)
    # ... and the in-memory and the file model give the same protocol records.
    specs = make_trials(protocol)
    live = RunConfig(protocol=protocol, agent="ppo", agent_options=(("model", (model, normalizer)),), workers=1)
    saved = RunConfig(protocol=protocol, agent="ppo", agent_options=(("model", str(path)),), workers=1)
    assert run_trials(live, specs) == run_trials(saved, specs)


def test_resume_from_checkpoint_reaches_the_same_steps_and_keeps_statistics(tmp_path: Path) -> None:
    config = _tiny_config()
    full = ppo.train(config, tmp_path / "full", 384, seed=1)
    assert full.num_timesteps == 384
    # Interrupted: the same run stopped after its 256-step checkpoint (later files gone).
    stopped = tmp_path / "stopped"
    ppo.train(config, stopped, 384, seed=1)
    (stopped / "model.zip").unlink()
    (stopped / "checkpoints" / "step_000000384.zip").unlink()
    steps, checkpoint = ppo.latest_checkpoint(stopped)
    assert steps == 256
    with ppo.stats_path(checkpoint).open("rb") as handle:
        saved = pickle.load(handle).obs_rms
    resumed = ppo.train(config, stopped, 384, seed=1, resume=True)
    assert resumed.num_timesteps == full.num_timesteps == 384
    assert resumed.session_steps == 128
    with ppo.stats_path(resumed.model_path).open("rb") as handle:
        after = pickle.load(handle).obs_rms
    # the statistics continued from the checkpoint's: its count plus the new observations
    # (128 steps and one reset of the single env), not a fresh start
    assert after.count == pytest.approx(saved.count + 128 + 1)
    assert not np.allclose(after.mean, 0.0)
    curve = [json.loads(line)["steps"] for line in (stopped / "curve.jsonl").read_text().splitlines()]
    assert curve == [64, 128, 192, 256, 320, 384]  # the lines after the checkpoint were redone once


def test_resume_loads_normalisation_statistics_of_the_checkpoint(tmp_path: Path) -> None:
    config = _tiny_config()
    ppo.train(config, tmp_path / "run", 128, seed=0)
    steps, checkpoint = ppo.latest_checkpoint(tmp_path / "run")
    model, normalizer = ppo.load_model(checkpoint)
    with ppo.stats_path(checkpoint).open("rb") as handle:
        rms = pickle.load(handle).obs_rms
    np.testing.assert_array_equal(normalizer.mean, rms.mean)
    np.testing.assert_array_equal(normalizer.var, rms.var)
    assert steps == model.num_timesteps == 128


def test_mixed_condition_env_replays_with_a_seed_and_draws_every_condition() -> None:
    env_a, env_b = ppo.MixedConditionEnv(), ppo.MixedConditionEnv()
    first = [env_a.reset(seed=5)] + [env_a.reset() for _ in range(11)]
    second = [env_b.reset(seed=5)] + [env_b.reset() for _ in range(11)]
    for (oa, ia), (ob, ib) in zip(first, second, strict=True):
        np.testing.assert_array_equal(oa, ob)
        assert ia["condition"] == ib["condition"]
    assert {info["condition"] for _, info in first} == {"moving_tool", "moving_ball", "moving_both"}
    assert first[0][0].shape == (35,)


# ------------------------------------------------------------------------------ bad input


def test_missing_model_file_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ppo.PPOModelError, match="model=.*does not exist"):
        ppo.make_policy(1, {}, model=tmp_path / "nope.zip")


def test_missing_statistics_file_is_a_clear_error(tmp_path: Path) -> None:
    config = _tiny_config()
    result = ppo.train(config, tmp_path / "run", 64, seed=0)
    ppo.stats_path(result.model_path).unlink()
    with pytest.raises(ppo.PPOModelError, match="normalisation statistics"):
        ppo.make_policy(1, {}, model=result.model_path)


def test_model_of_another_observation_size_is_rejected_by_evaluate(tmp_path: Path, capsys) -> None:
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = VecNormalize(DummyVecEnv([lambda: gym.make("Pendulum-v1")]))
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64)
    path = ppo.save_model(model, tmp_path / "pendulum.zip")
    venv.close()
    with pytest.raises(ppo.PPOModelError, match=r"shape \(3,\).*\(35,\)"):
        ppo.make_policy(1, {}, model=path)
    out = tmp_path / "eval"
    code = cli.main(["evaluate", "--agent", "ppo", "--model", str(path), "--trials", "1", "--out", str(out)])
    assert code == 2
    assert "(35,)" in capsys.readouterr().err
    assert not out.exists()


def test_unknown_hyperparameter_key_names_the_key(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("ppo:\n  learning_rat: 0.001\n")
    with pytest.raises(ppo.PPOConfigError, match="learning_rat"):
        ppo.load_config(bad)
    with pytest.raises(ppo.PPOConfigError, match="ppo.bogus"):
        ppo.load_config(**{"ppo.bogus": 1})
    out = tmp_path / "run"
    assert cli.main(["train-ppo", "--config", str(bad), "--out", str(out)]) == 2
    assert "learning_rat" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("timesteps", ["0", "-5"])
def test_non_positive_timesteps_is_an_error_and_overwrites_nothing(
    tmp_path: Path, timesteps: str, capsys
) -> None:
    config = _tiny_config()
    run = tmp_path / "run"
    ppo.train(config, run, 64, seed=0)
    before = _snapshot(run)
    with pytest.raises(ppo.PPOConfigError, match="timesteps must be a positive integer"):
        ppo.train(config, run, int(timesteps), seed=0, resume=True)
    assert cli.main(["train-ppo", "--timesteps", timesteps, "--out", str(run), "--resume"]) == 2
    assert "timesteps" in capsys.readouterr().err
    assert _snapshot(run) == before


def test_existing_run_is_not_overwritten_without_resume(tmp_path: Path) -> None:
    config = _tiny_config()
    run = tmp_path / "run"
    ppo.train(config, run, 64, seed=0)
    before = _snapshot(run)
    with pytest.raises(ppo.PPOConfigError, match="already holds files"):
        ppo.train(config, run, 64, seed=0)
    with pytest.raises(ppo.PPOConfigError, match="another config or seed"):
        ppo.train(config, run, 128, seed=1, resume=True)
    assert _snapshot(run) == before


def test_resume_without_checkpoint_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(ppo.PPOConfigError, match="no checkpoint"):
        ppo.train(_tiny_config(), tmp_path / "empty", 64, resume=True)
    assert not (tmp_path / "empty").exists()


def test_bad_config_values_name_the_setting() -> None:
    with pytest.raises(ppo.PPOConfigError, match="ppo.gamma"):
        ppo.load_config(**{"ppo.gamma": 1.5})
    with pytest.raises(ppo.PPOConfigError, match="train.conditions"):
        ppo.load_config(conditions=["flying"])
    with pytest.raises(ppo.PPOConfigError, match="dense"):
        ppo.load_config(env_kwargs={"reward_mode": "sparse"})


def test_resuming_a_finished_run_touches_nothing(tmp_path: Path) -> None:
    config = _tiny_config()
    run = tmp_path / "run"
    ppo.train(config, run, 128, seed=0)
    before = _snapshot(run)
    result = ppo.train(config, run, 128, seed=0, resume=True)
    assert result.num_timesteps == 128 and result.session_steps == 0
    assert _snapshot(run) == before


def test_resume_continues_a_run_that_holds_only_its_final_model(tmp_path: Path) -> None:
    import shutil

    config = _tiny_config()
    run = tmp_path / "run"
    ppo.train(config, run, 128, seed=0)
    shutil.rmtree(run / "checkpoints")  # what a committed model directory holds
    result = ppo.train(config, run, 256, seed=0, resume=True)
    assert result.num_timesteps == 256 and result.session_steps == 128

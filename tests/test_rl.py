"""The RL baselines (every algorithm of ALGOS): training, save/load fidelity, resume, bad input.

As stable-baselines3's tests run over its ``MODEL_LIST``, every test whose behaviour holds for
any algorithm is parametrised over :data:`baselines.rl.algos.ALGOS` (tiny budgets, one
in-process env); the few that test one algorithm's own settings (PPO's ``train-ppo`` alias
and subprocess workers, SAC's replay buffer) say so in their names.
"""

from __future__ import annotations

import functools
import json
import os
import pickle
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from baselines.rl import callbacks, hyperparams, policy, saving, train  # noqa: E402
from baselines.rl.algos import ALGOS, algo_class  # noqa: E402
from baselines.rl.envs import ENV_ID, MixedConditionEnv  # noqa: E402
from toolreach_env.benchmark import cli, files  # noqa: E402
from toolreach_env.benchmark.agents import agent_info, load_factory, registered_agents  # noqa: E402
from toolreach_env.benchmark.errors import RunError  # noqa: E402
from toolreach_env.benchmark.protocol import ProtocolConfig, make_trials  # noqa: E402
from toolreach_env.benchmark.runner import RunConfig, run_trials  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
# A tiny in-process setup (one env, short episodes, small networks) for the unit tests: every
# budget below is a whole number of rollouts (64 steps for PPO, 1 for SAC), so a run ends on it.
SMALL = {
    "n_envs": 1,
    "max_episode_steps": 200,
    "checkpoint_freq": 128,
    "curve_freq": 64,
    "eval_freq": 0,
    "policy_kwargs.net_arch": [16, 16],
}
TINY = {
    "ppo": {"n_steps": 64, "batch_size": 64, "n_epochs": 1},
    "sac": {"learning_starts": 64, "buffer_size": 2000, "batch_size": 32, "gradient_steps": 1},
}
"""Per algorithm: the settings that make its updates cheap (a new algorithm adds a line)."""
REJECTED = {"ppo": ({"batch_size": 1}, "batch_size"), "sac": ({"ent_coef": "bogus"}, "bogus")}
"""Per algorithm: a value its SB3 class rejects when the model is built, and what the error names."""
ALGO_NAMES = list(ALGOS)
every_algo = pytest.mark.parametrize("algo", ALGO_NAMES)


def _tiny(algo: str, **extra: object) -> dict:
    return hyperparams.read_hyperparameters(algo, overrides={**SMALL, **TINY[algo], **extra})


def _train(algo: str, out: Path, timesteps: int | None, seed: int = 0, **kwargs: object) -> train.TrainResult:
    return train.train(algo, _tiny(algo), out, timesteps, seed, **kwargs)


def _cli_tiny(algo: str) -> list[str]:
    """``--set`` arguments of :func:`_tiny` for the command line."""
    return [
        arg
        for key, value in {**SMALL, **TINY[algo]}.items()
        for arg in ("--set", f"{key}={json.dumps(value)}")
    ]


def _other(algo: str) -> str:
    return next(name for name in ALGO_NAMES if name != algo)


def _exit_code(argv: list[str]) -> int:
    """``toolreach ARGV``'s exit code (argparse exits for a bad argument value)."""
    try:
        return cli.main(argv)
    except SystemExit as exc:
        return int(exc.code)


def _snapshot(path: Path) -> dict[str, bytes]:
    """Every file's bytes, but the lock (a run that refuses still takes the lock, writing its pid there)."""
    return {
        str(p.relative_to(path)): p.read_bytes()
        for p in sorted(path.rglob("*"))
        if p.is_file() and p.name != train.LOCK_FILE
    }


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """`toolreach train-ppo --timesteps 20000 --vec-env subproc` (2 subprocess envs, short rollouts)."""
    out = tmp_path_factory.mktemp("ppo") / "run"
    code = cli.main(
        [
            "train-ppo",
            "--vec-env", "subproc",
            "--timesteps", "20000",
            "--out", str(out),
            "--set", "n_envs=2",
            "--set", "n_steps=1024",
            "--set", "n_epochs=1",
            "--set", "batch_size=1024",
            "--set", "policy_kwargs.net_arch=[32,32]",
            "--set", "eval_freq=10000",
            "--set", "eval_trials=1",
            "--set", "eval_steps=200",
            "--set", "checkpoint_freq=8192",
            "--set", "curve_freq=2048",
        ]
    )  # fmt: skip
    assert code == 0
    return out


@pytest.fixture(scope="module", params=ALGO_NAMES)
def tiny_run(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path]:
    """``(algo, run directory)`` of `toolreach train --algo ALGO --timesteps 128` in the tiny setup (read only)."""
    algo = request.param
    out = tmp_path_factory.mktemp(algo) / "run"
    argv = [
        "train",
        "--algo",
        algo,
        "--timesteps",
        "128",
        "--out",
        str(out),
        "--no-progress",
        *_cli_tiny(algo),
    ]
    assert cli.main(argv) == 0
    return algo, out


def test_every_algorithm_has_an_agent_and_a_hyperparameter_file_and_the_train_commands_are_registered() -> (
    None
):
    assert set(TINY) == set(REJECTED) == set(ALGOS)  # each algorithm is tested below
    assert registered_agents()["ppo"] == "baselines.rl.policy:make_policy"
    assert registered_agents()["sac"] == "baselines.rl.policy:make_sac_policy"
    for algo in ALGOS:
        assert agent_info(algo).requires_model
        assert hyperparams.read_hyperparameters(algo)["n_timesteps"] > 0
    parser = cli.build_parser()
    commands = next(a for a in parser._actions if a.dest == "command")
    assert {"train", "train-ppo"} <= set(commands.choices)


def test_train_ppo_command_with_subprocess_workers_writes_model_stats_config_and_logs(
    smoke_run: Path,
) -> None:
    state = json.loads((smoke_run / "train_state.json").read_text())
    assert state["num_timesteps"] == 20480  # whole rollouts of 2 x 1024 steps
    assert (smoke_run / "model.zip").is_file()
    assert (smoke_run / "model.vecnormalize.pkl").is_file()
    assert list((smoke_run / "tb").rglob("events.out.tfevents.*"))
    evals = [json.loads(line) for line in (smoke_run / "eval.jsonl").read_text().splitlines()]
    assert [e["steps"] for e in evals] == [10240, 20480]
    assert {"success_moving_tool", "success_moving_ball", "success_moving_both"} <= set(evals[0])
    curve = [json.loads(line) for line in (smoke_run / "curve.jsonl").read_text().splitlines()]
    assert [c["steps"] for c in curve] == list(range(2048, 20481, 2048))
    assert set(curve[0]) == {"steps", "ep_return_mean", "episodes", "time"}  # what compare_agents.py reads
    # a checkpoint after the first rollout at or past each multiple of 8192 steps, and the final
    # state (model.zip is its copy); the newest two kept
    assert [s for s, _ in callbacks.checkpoints(smoke_run / "checkpoints")] == [16384, 20480]
    import yaml

    config = yaml.safe_load((smoke_run / "config.yaml").read_text())
    assert config["algo"] == "ppo" and config["env"] == ENV_ID and config["seed"] == 0
    assert config["hyperparams"]["n_envs"] == 2 and config["hyperparams"]["n_steps"] == 1024
    assert config["hyperparams"]["vec_env"] == "subproc"
    assert config["hyperparams"]["n_timesteps"] == 20000
    assert {"PyTorch", "Stable-Baselines3", "Gymnasium", "pymunk"} <= set(config["system_info"])


def test_train_command_writes_the_run_directory_of_every_algorithm(tiny_run: tuple[str, Path]) -> None:
    algo, run = tiny_run
    state = json.loads((run / "train_state.json").read_text())
    assert state["num_timesteps"] == 128 and saving.final_model_intact(run) == 128
    assert [s for s, _ in callbacks.checkpoints(run / "checkpoints")] == [128]
    assert [json.loads(line)["steps"] for line in (run / "curve.jsonl").read_text().splitlines()] == [64, 128]
    import yaml

    config = yaml.safe_load((run / "config.yaml").read_text())
    assert config["algo"] == algo and config["hyperparams"]["n_timesteps"] == 128
    assert list((run / "tb").rglob("events.out.tfevents.*"))


def test_saved_model_evaluates_through_the_runner(tiny_run: tuple[str, Path], tmp_path: Path) -> None:
    algo, run = tiny_run
    out = tmp_path / "eval"
    code = cli.main(
        [
            "evaluate", "--agent", algo, "--model", str(run / "model.zip"),
            "--trials", "2", "--steps", "100", "--workers", "1", "--no-progress",
            "--out", str(out),
        ]
    )  # fmt: skip
    assert code == 0
    records = [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()]
    assert len(records) == 6  # 3 conditions x 2 trials
    assert (out / "summary.md").is_file()


def test_a_model_evaluated_with_another_algorithms_agent_is_a_one_line_error(
    tiny_run: tuple[str, Path], tmp_path: Path, capsys
) -> None:
    algo, run = tiny_run
    wrong, out = _other(algo), tmp_path / "wrong"
    argv = [
        "evaluate",
        "--agent",
        wrong,
        "--model",
        str(run / "model.zip"),
        "--trials",
        "1",
        "--out",
        str(out),
    ]
    assert _exit_code(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("toolreach: error:") and err.count("\n") == 1
    assert str(run / "model.zip") in err and wrong.upper() in err  # the file, and the agent's algorithm
    if policy.model_algo(run / "model.zip") is not None:  # a saver the file names (SAC's policy class)
        assert f"is a {algo.upper()} model, not {wrong.upper()}" in err and f"--agent {algo}" in err
    assert not out.exists()


@every_algo
def test_loaded_model_acts_exactly_as_before_saving(algo: str, tmp_path: Path) -> None:
    model = train.build_model(algo, _tiny(algo), seed=3)
    try:
        model.learn(128)
        normalizer = policy.ObsNormalizer.from_vec_normalize(model.get_env())
        protocol = ProtocolConfig(n_trials=2, n_steps=1)
        env = MixedConditionEnv()
        obs = np.stack([env.reset(seed=s)[0] for s in range(6)])
        env.close()
        before = policy.RLPolicy(model, normalizer, batch_size=6).act(obs)
        path = train.save_model(model, tmp_path / "m.zip")
    finally:
        model.get_env().close()
    after = load_factory(algo)(6, {}, model=path).act(obs)
    np.testing.assert_array_equal(before, after)
    assert before.shape == (6, 4) and np.all(np.abs(before) <= 1.0)
    # ... and the in-memory and the file model give the same protocol records.
    specs = make_trials(protocol)
    live = RunConfig(
        protocol=protocol,
        agent=functools.partial(policy.policy_from_model, network=model, normalizer=normalizer),
        workers=1,
    )
    saved = RunConfig(protocol=protocol, agent=algo, agent_options=(("model", str(path)),), workers=1)
    assert run_trials(live, specs) == run_trials(saved, specs)


@pytest.mark.parametrize("seed", [0, 1, 2])
@every_algo
def test_committed_models_load_without_their_old_config(algo: str, seed: int) -> None:
    model = ROOT / "models" / algo / f"seed{seed}" / "model.zip"
    if not model.is_file():
        pytest.skip("no committed model")
    agent = load_factory(algo)(3, {}, model=model)
    actions = agent.act(np.zeros((3, 35), dtype=np.float32))
    assert actions.shape == (3, 4) and np.all(np.abs(actions) <= 1.0)
    np.testing.assert_array_equal(actions[0], actions[2])  # one network, row by row


@every_algo
def test_model_whose_schedule_class_is_gone_still_loads_for_prediction(
    algo: str, tmp_path: Path, monkeypatch
) -> None:
    # A model trained with a learning-rate schedule of a module that no longer exists (as
    # models trained with an old linear schedule hold): prediction does not need it.
    (tmp_path / "gone_schedule.py").write_text(
        "class Linear:\n    def __init__(self, start):\n        self.start = start\n"
        "    def __call__(self, progress):\n        return self.start * progress\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    import gone_schedule

    hp = _tiny(algo, learning_rate=gone_schedule.Linear(3e-4))
    model = train.build_model(algo, hp, seed=0)
    try:
        path = train.save_model(model, tmp_path / "m.zip")
    finally:
        model.get_env().close()
    monkeypatch.delitem(sys.modules, "gone_schedule")
    (tmp_path / "gone_schedule.py").unlink()
    obs = np.zeros((2, 35), dtype=np.float32)
    assert load_factory(algo)(2, {}, model=path).act(obs).shape == (2, 4)


@every_algo
def test_resume_from_checkpoint_reaches_the_same_steps_and_keeps_statistics(
    algo: str, tmp_path: Path
) -> None:
    # SAC without its replay buffer (refilled on resuming): only the newest checkpoint keeps
    # it, and this run loses that one (tests/test_rl_resume.py resumes one with its buffer)
    hp = _tiny(algo, save_replay_buffer=False)
    full = train.train(algo, hp, tmp_path / "full", 384, 1)
    assert full.num_timesteps == 384
    # Interrupted: the same run stopped after its 256-step checkpoint (later files gone).
    stopped = tmp_path / "stopped"
    train.train(algo, hp, stopped, 384, 1)
    (stopped / "model.zip").unlink()
    (stopped / "checkpoints" / "model_384_steps.zip").unlink()
    steps, checkpoint = train.latest_checkpoint(stopped)
    assert steps == 256 and checkpoint.name == "model_256_steps.zip"
    with policy.stats_path(checkpoint).open("rb") as handle:
        saved = pickle.load(handle).obs_rms
    resumed = train.train(algo, hp, stopped, 384, 1, resume=True)
    assert resumed.num_timesteps == full.num_timesteps == 384
    assert resumed.session_steps == 128
    with policy.stats_path(resumed.model_path).open("rb") as handle:
        after = pickle.load(handle).obs_rms
    # the statistics continued from the checkpoint's: its count plus the new observations
    # (128 steps and one reset of the single env), not a fresh start
    assert after.count == pytest.approx(saved.count + 128 + 1)
    assert not np.allclose(after.mean, 0.0)
    curve = [json.loads(line)["steps"] for line in (stopped / "curve.jsonl").read_text().splitlines()]
    assert curve == [64, 128, 192, 256, 320, 384]  # the lines after the checkpoint were redone once


def test_resume_loads_normalisation_statistics_of_the_checkpoint(tiny_run: tuple[str, Path]) -> None:
    algo, run = tiny_run
    steps, checkpoint = train.latest_checkpoint(run)
    model, normalizer = policy.load_model(checkpoint, algo)
    with policy.stats_path(checkpoint).open("rb") as handle:
        rms = pickle.load(handle).obs_rms
    np.testing.assert_array_equal(normalizer.mean, rms.mean)
    np.testing.assert_array_equal(normalizer.var, rms.var)
    assert steps == model.num_timesteps == 128


@every_algo
def test_only_the_newest_checkpoints_are_kept(algo: str, tmp_path: Path) -> None:
    _train(algo, tmp_path / "run", 512)
    assert [s for s, _ in callbacks.checkpoints(tmp_path / "run" / "checkpoints")] == [384, 512]
    buffers = int(hasattr(algo_class(algo), "load_replay_buffer") and _tiny(algo)["save_replay_buffer"])
    assert (
        len(list((tmp_path / "run" / "checkpoints").iterdir())) == 4 + buffers
    )  # two models, two statistics
    assert not list(
        (tmp_path / "run").rglob(f"*{files.TMP_MARK}*")
    )  # every atomic write renamed its temporary


def test_mixed_condition_env_replays_with_a_seed_and_draws_every_condition() -> None:
    env_a, env_b = MixedConditionEnv(), MixedConditionEnv()
    first = [env_a.reset(seed=5)] + [env_a.reset() for _ in range(11)]
    second = [env_b.reset(seed=5)] + [env_b.reset() for _ in range(11)]
    for (oa, ia), (ob, ib) in zip(first, second, strict=True):
        np.testing.assert_array_equal(oa, ob)
        assert ia["condition"] == ib["condition"]
    assert {info["condition"] for _, info in first} == {"moving_tool", "moving_ball", "moving_both"}
    assert first[0][0].shape == (35,)


@every_algo
def test_hyperparameters_pass_through_to_sb3(algo: str) -> None:
    import torch

    hp = _tiny(
        algo,
        learning_rate="lin_0.001",
        **{"policy_kwargs.activation_fn": "Tanh", "normalize.norm_reward": False},
    )
    model = train.build_model(algo, hp, seed=0)
    try:
        assert model.gamma == hp["gamma"]
        for key, value in TINY[algo].items():
            assert getattr(model, key) == value, key
        assert model.lr_schedule(1.0) == pytest.approx(0.001)
        assert model.lr_schedule(0.25) == pytest.approx(0.00025)
        layers = {type(module) for module in model.policy.modules()}
        assert torch.nn.Tanh in layers and torch.nn.ReLU not in layers
        assert model.get_env().norm_obs and not model.get_env().norm_reward
    finally:
        model.get_env().close()


# ------------------------------------------------------------------------------ bad input


@every_algo
def test_missing_model_file_is_a_clear_error(algo: str, tmp_path: Path) -> None:
    with pytest.raises(policy.ModelError, match="model=.*does not exist"):
        load_factory(algo)(1, {}, model=tmp_path / "nope.zip")


@every_algo
def test_missing_statistics_file_is_a_clear_error(algo: str, tmp_path: Path) -> None:
    result = _train(algo, tmp_path / "run", 64)
    policy.stats_path(result.model_path).unlink()
    with pytest.raises(policy.ModelError, match="normalisation statistics"):
        load_factory(algo)(1, {}, model=result.model_path)


def test_a_model_path_without_a_suffix_is_refused_before_anything_is_written(tmp_path: Path) -> None:
    model = train.build_model("ppo", _tiny("ppo"), seed=0)
    try:
        with pytest.raises(ValueError, match="path=.*has no suffix"):
            train.save_model(model, tmp_path / "model")
    finally:
        model.get_env().close()
    assert not list(tmp_path.iterdir())


PENDULUM = {"ppo": {"n_steps": 64, "batch_size": 64}, "sac": {"buffer_size": 64}}


@every_algo
def test_model_of_another_observation_size_is_rejected_by_evaluate(algo: str, tmp_path: Path, capsys) -> None:
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = VecNormalize(DummyVecEnv([lambda: gym.make("Pendulum-v1")]))
    model = algo_class(algo)("MlpPolicy", venv, **PENDULUM[algo])
    path = train.save_model(model, tmp_path / "pendulum.zip")
    venv.close()
    with pytest.raises(policy.ModelError, match=r"shape \(3,\).*\(35,\)"):
        load_factory(algo)(1, {}, model=path)
    out = tmp_path / "eval"
    code = cli.main(["evaluate", "--agent", algo, "--model", str(path), "--trials", "1", "--out", str(out)])
    assert code == 2
    err = capsys.readouterr().err
    assert "(35,)" in err and err.startswith("toolreach: error:") and err.count("\n") == 1
    assert not out.exists()


@every_algo
def test_unknown_hyperparameter_key_names_the_key(algo: str, tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"{ENV_ID}:\n  learning_rat: 0.001\n")
    with pytest.raises(hyperparams.HyperparameterError, match="learning_rat"):
        hyperparams.read_hyperparameters(algo, bad)
    with pytest.raises(hyperparams.HyperparameterError, match="bogus"):
        hyperparams.read_hyperparameters(algo, overrides={"bogus": 1})
    with pytest.raises(hyperparams.HyperparameterError, match="net_arc"):
        hyperparams.read_hyperparameters(algo, overrides={"policy_kwargs.net_arc": [8]})
    with pytest.raises(hyperparams.HyperparameterError, match="norm_rewards"):
        hyperparams.read_hyperparameters(algo, overrides={"normalize.norm_rewards": False})
    out = tmp_path / "run"
    assert _exit_code(["train", "--algo", algo, "--config", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "learning_rat" in err and err.startswith("toolreach: error:") and err.count("\n") == 1
    assert _exit_code(["train", "--algo", algo, "--set", f"{algo}.gamma=0.9", "--out", str(out)]) == 2
    assert f"'{algo}.gamma'" in capsys.readouterr().err  # the old schema's sections are gone
    assert _exit_code(["train-ppo", "--set", "ppo.n_steps=64", "--out", str(out)]) == 2  # the alias too
    assert "'ppo.n_steps'" in capsys.readouterr().err
    assert not out.exists()


@every_algo
def test_hyperparameter_file_without_the_env_section_is_an_error(algo: str, tmp_path: Path) -> None:
    old = tmp_path / "old.yaml"
    old.write_text(f"train:\n  n_envs: 2\n{algo}:\n  gamma: 0.9\n")
    with pytest.raises(hyperparams.HyperparameterError, match=ENV_ID):
        hyperparams.read_hyperparameters(algo, old)


@pytest.mark.parametrize("timesteps", ["0", "-5"])
@every_algo
def test_non_positive_timesteps_is_an_error_and_overwrites_nothing(
    algo: str, tmp_path: Path, timesteps: str, capsys
) -> None:
    run = tmp_path / "run"
    _train(algo, run, 64)
    before = _snapshot(run)
    with pytest.raises(hyperparams.HyperparameterError, match="timesteps must be a positive integer"):
        _train(algo, run, int(timesteps), resume=True)
    argv = ["train", "--algo", algo, "--timesteps", timesteps, "--out", str(run), "--resume"]
    assert _exit_code(argv) == 2
    err = capsys.readouterr().err
    assert "timesteps" in err and err.startswith("toolreach: error:") and err.count("\n") == 1
    assert _snapshot(run) == before


@every_algo
def test_existing_run_is_not_overwritten_without_resume(algo: str, tmp_path: Path) -> None:
    run = tmp_path / "run"
    _train(algo, run, 64)
    before = _snapshot(run)
    with pytest.raises(hyperparams.HyperparameterError, match="already holds files"):
        _train(algo, run, 64)
    with pytest.raises(hyperparams.HyperparameterError, match="another config or seed"):
        _train(algo, run, 128, seed=1, resume=True)
    with pytest.raises(hyperparams.HyperparameterError, match="another config or seed"):
        train.train(algo, _tiny(algo, gamma=0.95), run, 128, 0, resume=True)
    with pytest.raises(hyperparams.HyperparameterError, match="another config or seed"):
        train.train(_other(algo), _tiny(_other(algo)), run, 128, 0, resume=True)
    assert _snapshot(run) == before


@every_algo
def test_resume_of_a_run_stopped_before_its_first_checkpoint_starts_over(algo: str, tmp_path: Path) -> None:
    run = tmp_path / "run"
    _train(algo, run, 64)
    for name in ("model.zip", "model.vecnormalize.pkl", "train_state.json"):
        (run / name).unlink()
    shutil.rmtree(run / "checkpoints", ignore_errors=True)  # killed before any save: config and logs only
    result = _train(algo, run, 128, resume=True)
    assert result.num_timesteps == 128 and result.session_steps == 128
    curve = [json.loads(line)["steps"] for line in (run / "curve.jsonl").read_text().splitlines()]
    assert curve == [64, 128]  # the first attempt's lines were dropped
    fresh = _train(algo, tmp_path / "never", 64, resume=True)  # --resume on an empty directory: a new run
    assert fresh.num_timesteps == 64


@every_algo
def test_resuming_a_run_of_the_old_config_schema_is_a_clear_error(algo: str, tmp_path: Path) -> None:
    run = tmp_path / "run"
    _train(algo, run, 64)
    (run / "config.yaml").write_text("seed: 0\ntimesteps: 64\ntrain: {n_envs: 1}\nppo: {n_steps: 64}\n")
    before = _snapshot(run)
    with pytest.raises(RunError, match="older version"):
        _train(algo, run, 128, resume=True)
    assert _snapshot(run) == before


@every_algo
def test_bad_config_values_name_the_setting(algo: str, tmp_path: Path) -> None:
    with pytest.raises(hyperparams.HyperparameterError, match="conditions"):
        hyperparams.read_hyperparameters(algo, overrides={"conditions": ["flying"]})
    with pytest.raises(hyperparams.HyperparameterError, match="dense"):
        hyperparams.read_hyperparameters(algo, overrides={"env_kwargs": {"reward_mode": "sparse"}})
    with pytest.raises(hyperparams.HyperparameterError, match="n_envs must be a positive integer"):
        hyperparams.read_hyperparameters(algo, overrides={"n_envs": 0})
    with pytest.raises(hyperparams.HyperparameterError, match="activation_fn"):
        hyperparams.algo_kwargs(_tiny(algo, **{"policy_kwargs.activation_fn": "Wiggle"}))
    # values of SB3's own arguments are checked by SB3, before anything is written
    value, named = REJECTED[algo]
    with pytest.raises(hyperparams.HyperparameterError, match=f"rejected the hyperparameters.*{named}"):
        train.train(algo, _tiny(algo, **value), tmp_path / "run", 64)
    assert not (tmp_path / "run").exists()


@every_algo
def test_resuming_a_finished_run_touches_nothing(algo: str, tmp_path: Path) -> None:
    run = tmp_path / "run"
    _train(algo, run, 128)
    before = _snapshot(run)
    result = _train(algo, run, 128, resume=True)
    assert result.num_timesteps == 128 and result.session_steps == 0
    assert _snapshot(run) == before


@every_algo
def test_resume_continues_a_run_that_holds_only_its_final_model_unless_it_needs_its_replay_buffer(
    algo: str, tmp_path: Path
) -> None:
    run = tmp_path / "run"
    _train(algo, run, 128)
    shutil.rmtree(run / "checkpoints")  # what a committed model directory holds
    if hasattr(algo_class(algo), "load_replay_buffer") and _tiny(algo)["save_replay_buffer"]:
        before = _snapshot(run)
        with pytest.raises(train.OutDirError, match="only with its replay buffer"):
            _train(algo, run, 256, resume=True)
        assert _snapshot(run) == before
        return
    result = _train(algo, run, 256, resume=True)
    assert result.num_timesteps == 256 and result.session_steps == 128


# ------------------------------------------------------------------------------ issue 13: training state


@every_algo
def test_a_half_saved_final_model_is_never_used_resume_republishes_the_newest_checkpoint(
    algo: str, tmp_path: Path
) -> None:
    run = tmp_path / "run"
    _train(algo, run, 256)
    # an interrupted final save: new statistics beside another save's model
    other = tmp_path / "other"
    _train(algo, other, 128, seed=5)
    shutil.copyfile(other / "model.zip", run / "model.zip")
    with pytest.raises(policy.ModelError, match="interrupted"):
        load_factory(algo)(1, {}, model=run / "model.zip")
    assert train.latest_checkpoint(run)[1].name == "model_256_steps.zip"
    result = _train(algo, run, 256, resume=True)
    assert result.num_timesteps == 256 and result.session_steps == 0
    assert (run / "model.zip").read_bytes() == (run / "checkpoints" / "model_256_steps.zip").read_bytes()
    load_factory(algo)(1, {}, model=run / "model.zip")  # intact again
    (run / "model.zip").unlink()  # a final model lost altogether
    assert _train(algo, run, 256, resume=True).num_timesteps == 256 and (run / "model.zip").is_file()


@every_algo
def test_a_second_training_in_the_same_directory_is_refused_while_the_first_holds_the_lock(
    algo: str, tmp_path: Path, capsys
) -> None:
    run = tmp_path / "run"
    _train(algo, run, 64)
    before = _snapshot(run)
    with files.directory_lock(run):  # as a running training holds it
        with pytest.raises(RunError, match=f"being trained by pid {os.getpid()}"):
            _train(algo, run, 128, resume=True)
        assert _exit_code(["train", "--algo", algo, "--out", str(run), "--resume", "--timesteps", "128"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("toolreach: error:") and "being trained" in err and err.count("\n") == 1
    assert _snapshot(run) == before


@every_algo
def test_swapped_normalisation_statistics_are_a_different_evaluation_configuration(
    algo: str, tmp_path: Path, capsys
) -> None:
    a, b = _train(algo, tmp_path / "a", 64).model_path, _train(algo, tmp_path / "b", 128, seed=4).model_path
    out = tmp_path / "eval"
    argv = [
        "evaluate",
        "--agent",
        algo,
        "--model",
        str(a),
        "--trials",
        "1",
        "--steps",
        "20",
        "--out",
        str(out),
    ]
    assert _exit_code([*argv, "--no-progress", "--workers", "1"]) == 0
    state = json.loads((a.parent / "train_state.json").read_text())
    shutil.copyfile(policy.stats_path(b), policy.stats_path(a))
    state["stats_sha256"] = saving.file_sha256(policy.stats_path(a))  # no interrupted save: a deliberate swap
    (a.parent / "train_state.json").write_text(json.dumps(state))
    capsys.readouterr()
    assert _exit_code([*argv, "--no-progress", "--workers", "1", "--resume"]) == 2
    assert "configuration" in capsys.readouterr().err


def test_unknown_algorithm_and_vec_env_are_one_line_errors(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    for argv in (["train", "--algo", "dqn"], ["train", "--vec-env", "ray"]):
        assert _exit_code([*argv, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("toolreach: error:") or "error:" in err.splitlines()[-1]
        assert argv[2] in err and ("ppo, sac" in err or "batched, subproc" in err)
    with pytest.raises(hyperparams.HyperparameterError, match="unknown algorithm 'dqn'"):
        hyperparams.read_hyperparameters("dqn")
    with pytest.raises(hyperparams.HyperparameterError, match="clip_range"):
        hyperparams.read_hyperparameters("sac", overrides={"clip_range": 0.2})  # a PPO argument, not SAC's
    with pytest.raises(hyperparams.HyperparameterError, match="buffer_size"):
        hyperparams.read_hyperparameters("ppo", overrides={"buffer_size": 100})  # a SAC argument, not PPO's
    assert not out.exists()


SAC_TINY = [
    "--set", "n_envs=2", "--set", "max_episode_steps=100", "--set", "learning_starts=64",
    "--set", "buffer_size=2000", "--set", "batch_size=32", "--set", "gradient_steps=1",
    "--set", "policy_kwargs.net_arch=[16,16]", "--set", "checkpoint_freq=128", "--set", "curve_freq=64",
    "--set", "eval_freq=0",
]  # fmt: skip


def test_sac_keeps_the_newest_checkpoints_replay_buffer_and_resumes_from_it(tmp_path: Path) -> None:
    run = tmp_path / "sac"
    assert cli.main(["train", "--algo", "sac", "--timesteps", "256", "--out", str(run), *SAC_TINY]) == 0
    assert json.loads((run / "train_state.json").read_text())["num_timesteps"] == 256
    buffers = sorted((run / "checkpoints").glob("model_replay_buffer_*_steps.pkl"))
    assert [b.name for b in buffers] == ["model_replay_buffer_256_steps.pkl"]  # the newest checkpoint only
    with buffers[0].open("rb") as handle:
        saved = pickle.load(handle)
    assert saved.size() == 128  # 128 vec steps of 2 envs, all kept
    # resume from the checkpoint (not model.zip, which has no buffer): its buffer is loaded
    (run / "model.zip").unlink()
    assert (
        cli.main(["train", "--algo", "sac", "--timesteps", "384", "--out", str(run), "--resume", *SAC_TINY])
        == 0
    )
    state = json.loads((run / "train_state.json").read_text())
    assert state["num_timesteps"] == 384 and state["sessions"][-1]["session_steps"] == 128
    with (run / "checkpoints" / "model_replay_buffer_384_steps.pkl").open("rb") as handle:
        assert pickle.load(handle).size() == 192  # the loaded 128 vec steps and 64 new ones

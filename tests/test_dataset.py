"""``toolreach dataset``: Minari datasets of an agent's episodes, and behaviour cloning on them."""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

import numpy as np
import pytest

minari = pytest.importorskip("minari")

from toolreach_env.benchmark.cli import main  # noqa: E402
from toolreach_env.benchmark.dataset import DATASET_ENV_ID, DatasetConfig, episode_seed, make_dataset  # noqa: E402
from toolreach_env.benchmark.protocol import DEFAULT_CONDITIONS, ProtocolConfig, make_trials  # noqa: E402
from toolreach_env.benchmark.runner import RunConfig, run_trials  # noqa: E402
from toolreach_env.conditions import moving  # noqa: E402

EPISODES, STEPS = 3, 50
DATASET_ID = "toolreach/oracle-v0"


def _make(root: Path, *extra: str) -> int:
    return main(
        ["dataset", "--agent", "oracle", "--episodes", str(EPISODES), "--max-episode-steps", str(STEPS)]
        + ["--out", str(root), "--no-progress", *extra]
    )


@pytest.fixture(scope="module")
def root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("datasets")
    assert _make(path) == 0
    return path


@pytest.fixture
def dataset(root: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return minari.load_dataset(DATASET_ID)


def _episode_metadata(dataset) -> list[dict]:
    return list(dataset.storage.get_episode_metadata(dataset.episode_indices))


def test_dataset_loads_with_minari_with_the_episodes_asked_for(dataset):
    assert dataset.total_episodes == EPISODES
    assert dataset.total_steps == EPISODES * STEPS
    for episode in dataset:
        assert episode.observations.shape == (STEPS + 1, 35)
        assert episode.observations.dtype == np.float32
        assert episode.actions.shape == (STEPS, 4)
        assert np.all(np.abs(episode.actions) <= 1.0)
        assert episode.rewards.shape == episode.terminations.shape == (STEPS,)
        assert not episode.terminations.any()
        assert episode.truncations.tolist() == [False] * (STEPS - 1) + [True]
        assert {"tip_to_ball", "grasped", "is_success", "condition", "tool_speed"} <= set(episode.infos)
        assert all(len(values) == STEPS + 1 for values in episode.infos.values())


def test_metadata_names_the_env_agent_seeds_and_version(dataset):
    from toolreach_env import __version__

    stored = dataset.storage.metadata
    info = stored["toolreach"]
    assert info["agent"] == "oracle"
    assert info["agent_factory"] == "baselines.oracle:make_policy"
    assert info["toolreach_version"] == __version__
    assert info["seed"] == 0 and info["max_episode_steps"] == STEPS
    assert info["conditions"] == list(DEFAULT_CONDITIONS)
    assert info["command"].startswith("toolreach dataset --agent oracle")
    assert stored["algorithm_name"] == "oracle"
    assert [meta["seed"] for meta in _episode_metadata(dataset)] == [
        episode_seed(0, i) for i in range(EPISODES)
    ]


def test_recovered_env_has_the_dataset_spec_and_replays_every_episode_bit_for_bit(dataset):
    spec = dataset.env_spec
    assert spec.id == DATASET_ENV_ID and spec.max_episode_steps == STEPS
    assert spec.kwargs == {
        "conditions": list(DEFAULT_CONDITIONS),
        "max_episode_steps": STEPS,
        "speed_levels": 9,
    }
    env = dataset.recover_environment()
    assert env.spec.id == DATASET_ENV_ID and env.spec.kwargs == spec.kwargs
    assert env.observation_space == dataset.observation_space
    for episode, meta in zip(dataset, _episode_metadata(dataset), strict=True):
        obs, info = env.reset(seed=meta["seed"])
        assert np.array_equal(obs, episode.observations[0])
        assert info["condition"] == meta["condition"]
        for t, action in enumerate(episode.actions):
            obs, reward, terminated, truncated, _ = env.step(action)
            assert np.array_equal(obs, episode.observations[t + 1])
            assert reward == episode.rewards[t] and truncated == episode.truncations[t] and not terminated
    env.close()


def test_each_episode_draws_a_training_condition_and_a_protocol_speed(dataset):
    for episode, meta in zip(dataset, _episode_metadata(dataset), strict=True):
        condition = meta["condition"]
        assert condition in DEFAULT_CONDITIONS
        assert {value.decode() for value in episode.infos["condition"]} == {condition}
        tool_moves, ball_moves = moving(condition)
        for speed, moves in ((meta["tool_speed"], tool_moves), (meta["ball_speed"], ball_moves)):
            assert speed == int(speed) and 0 <= speed <= 8
            if not moves:
                assert speed == 0
        assert isinstance(bool(meta["success"]), bool) and np.isfinite(meta["error"])


def test_episodes_do_not_depend_on_the_batch_they_were_collected_in(tmp_path, dataset):
    result = make_dataset(
        "oracle",
        DatasetConfig(EPISODES, STEPS, batch_size=1),
        tmp_path,
        dataset_id="toolreach/one-by-one-v0",
        show_progress=False,
    )
    assert result.path == tmp_path / "toolreach" / "one-by-one-v0"
    alone = minari.MinariDataset(result.path / "data")
    for a, b in zip(alone, dataset, strict=True):
        assert np.array_equal(a.observations, b.observations) and np.array_equal(a.actions, b.actions)


def test_an_existing_dataset_is_refused_without_force_and_replaced_with_it(tmp_path, capsys):
    assert _make(tmp_path) == 0
    capsys.readouterr()
    assert _make(tmp_path) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "already exists" in err and "--force" in err
    assert _make(tmp_path, "--seed", "5", "--force") == 0
    stored = minari.MinariDataset(tmp_path / DATASET_ID / "data")
    assert stored.storage.metadata["toolreach"]["seed"] == 5
    assert sorted(p.name for p in tmp_path.iterdir()) == ["toolreach"]  # no temporary folder left


@pytest.mark.parametrize("value", ["0", "-2", "many"])
def test_bad_episodes_is_one_error_line_naming_it(tmp_path, capsys, value):
    with pytest.raises(SystemExit) as exc:
        main(["dataset", "--agent", "oracle", "--episodes", value, "--out", str(tmp_path)])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--episodes" in err
    assert not any(tmp_path.iterdir())


def test_a_bad_dataset_name_is_one_error_line(tmp_path, capsys):
    assert _make(tmp_path, "--name", "no version") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--name" in err and "NAMESPACE/NAME-vVERSION" in err


def test_a_bad_env_argument_is_one_error_line_before_any_episode(tmp_path, capsys):
    assert _make(tmp_path, "--env", "frame_skip=0") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--env" in err and "frame_skip" in err
    assert list(tmp_path.iterdir()) == []


def test_a_failing_agent_leaves_no_dataset_behind(tmp_path, capsys):
    assert (
        main(
            [
                "dataset",
                "--agent",
                f"{__name__}:make_wrong_policy",
                "--episodes",
                "2",
                "--max-episode-steps",
                "5",
            ]
            + ["--out", str(tmp_path), "--no-progress"]
        )
        == 2
    )
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "shape" in err
    assert list(tmp_path.iterdir()) == []


class _WrongPolicy:
    obs_mode = "vector"

    def reset(self, obs):
        pass

    def act(self, obs):
        return np.zeros((len(obs), 3))


def make_wrong_policy(batch_size, env_kwargs):
    return _WrongPolicy()


class _SelfStopping(_WrongPolicy):
    """Acts, and sends SIGTERM to its own process at its 8th step (in the second episode of 5 steps)."""

    steps = 0

    def act(self, obs):
        type(self).steps += 1
        if type(self).steps == 8:
            os.kill(os.getpid(), signal.SIGTERM)
        return np.zeros((len(obs), 4), dtype=np.float32)


def make_self_stopping_policy(batch_size, env_kwargs):
    return _SelfStopping()


def test_an_interrupted_collection_leaves_nothing_and_says_so(tmp_path, capsys):
    code = main(
        [
            "dataset",
            "--agent",
            f"{__name__}:make_self_stopping_policy",
            "--episodes",
            "2",
            "--batch-size",
            "1",
        ]
        + ["--max-episode-steps", "5", "--out", str(tmp_path), "--no-progress"]
    )
    assert code == 130 and _SelfStopping.steps == 8
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "interrupted" in err and "nothing was written" in err
    assert list(tmp_path.iterdir()) == []


def test_without_minari_the_error_names_the_data_extra(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "minari", None)
    assert _make(tmp_path) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'pip install -e ".[data]"' in err


def test_behaviour_cloning_trains_on_the_dataset_and_runs_through_the_benchmark(tmp_path, dataset):
    pytest.importorskip("torch")
    from baselines.bc import BCConfig, save_model, train

    model = train(dataset, BCConfig(hidden=(16,), epochs=2, successful_only=False), show_progress=False)
    assert model["transitions"] == EPISODES * STEPS and np.isfinite(model["loss"])
    path = save_model(model, tmp_path / "bc.pt")
    protocol = ProtocolConfig(conditions=("moving_ball",), n_trials=2, n_steps=20, seed=100)
    config = RunConfig("baselines.bc:make_policy", protocol, agent_options=(("model", str(path)),), workers=1)
    records = run_trials(config, make_trials(protocol))
    assert len(records) == 2 and all(r["condition"] == "moving_ball" and "success" in r for r in records)


def test_a_dataset_of_a_vector_agent_with_a_model_names_the_model_and_replays(tmp_path, dataset):
    pytest.importorskip("torch")
    from baselines.bc import BCConfig, save_model, train
    from toolreach_env.benchmark.provenance import file_sha256

    path = save_model(
        train(dataset, BCConfig(hidden=(8,), epochs=1, successful_only=False), show_progress=False),
        tmp_path / "bc.pt",
    )
    code = main(
        ["dataset", "--agent", "baselines.bc:make_policy", "--model", str(path), "--episodes", "2"]
        + ["--max-episode-steps", "20", "--out", str(tmp_path / "root"), "--no-progress"]
    )
    assert code == 0
    clone = minari.MinariDataset(tmp_path / "root" / "toolreach" / "baselines_bc_make_policy-v0" / "data")
    info = clone.storage.metadata["toolreach"]
    assert info["agent_options"] == {"model": str(path)} and info["model_sha256"] == file_sha256(path)
    assert "--model" in info["command"]
    env = clone.recover_environment()
    for episode, meta in zip(clone, _episode_metadata(clone), strict=True):
        obs, _ = env.reset(seed=meta["seed"])
        observed = [obs] + [env.step(action)[0] for action in episode.actions]
        assert np.array_equal(np.array(observed), episode.observations)


def test_behaviour_cloning_needs_a_model_and_refuses_another_file(tmp_path, capsys):
    pytest.importorskip("torch")
    from baselines.bc import BCModelError, make_policy
    from toolreach_env.benchmark.agents import load_agent

    assert load_agent("baselines.bc:make_policy").info.requires_model
    other = tmp_path / "other.pt"
    other.write_text("not a model")
    with pytest.raises(BCModelError, match="not a behaviour-cloning model"):
        make_policy(1, {}, model=other)
    with pytest.raises(BCModelError, match="does not exist"):
        make_policy(1, {}, model=tmp_path / "missing.pt")


def test_cloning_successful_episodes_only_refuses_a_dataset_without_one(dataset):
    from baselines.bc import transitions

    assert not any(bool(meta["success"]) for meta in _episode_metadata(dataset))  # 50 steps are too few
    assert len(transitions(dataset, successful_only=False)[0]) == EPISODES * STEPS
    with pytest.raises(ValueError, match="no episode to learn from"):
        transitions(dataset, successful_only=True)

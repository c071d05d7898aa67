"""The declared hyperparameter searches (``baselines/rl/search/*.yml``) and ``tune-rl --space``.

Every committed search file parses, trains on tuning seeds only, and every value it can
draw (each choice, both bounds) is accepted by its algorithm; ``tune-rl --space`` takes the
file's declaration, lets the command line override it, and refuses a conflicting one. The
n-step returns a search varies train and resume with the replay buffer they need.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("stable_baselines3")

from baselines.rl import search, tune  # noqa: E402
from baselines.rl.hyperparams import HyperparameterError, read_hyperparameters  # noqa: E402
from toolreach_env.benchmark.errors import RunError  # noqa: E402

COMMITTED = sorted(search.SEARCH_DIR.glob("*.yml"))


def test_there_is_a_committed_search_for_sac_and_ppo() -> None:
    assert {path.stem for path in COMMITTED} >= {"sac", "ppo"}


@pytest.mark.parametrize("path", COMMITTED, ids=[p.stem for p in COMMITTED])
def test_a_committed_search_parses_trains_on_tuning_seeds_and_every_value_it_draws_is_accepted(
    path: Path,
) -> None:
    declared = search.read_search_file(path)  # tries every choice and both bounds
    assert declared.algo == path.stem
    assert all(seed >= search.FIRST_TUNING_SEED for seed in declared.seeds) and len(declared.seeds) == 1
    assert read_hyperparameters(declared.algo, overrides=declared.overrides)["eval_seed"] >= 100
    names = set(declared.space.names)
    assert {"gamma", "max_episode_steps", "learning_rate"} <= names  # what the searches are for
    for name, (kind, *args) in declared.space.search:
        if name == "gamma":
            assert (kind, *args) == ("uniform", 0.95, 0.99)
    assert declared.budget == declared.samples * declared.timesteps


def test_the_sac_search_varies_n_step_returns_and_the_update_to_data_ratio() -> None:
    declared = search.read_search_file(search.search_path("sac"))
    space = dict(declared.space.search)
    assert space["n_steps"][0] == "choice" and max(space["n_steps"][1:]) > 1
    assert space["gradient_steps"][0] == "choice" and len(space["gradient_steps"]) > 2


def test_the_ppo_search_decays_its_learning_rate_with_256_unit_networks_and_a_smaller_initial_std() -> None:
    from stable_baselines3.common.utils import LinearSchedule

    from baselines.rl.hyperparams import algo_kwargs

    declared = search.read_search_file(search.search_path("ppo"))
    for values in declared.values_to_check():
        kwargs = algo_kwargs(read_hyperparameters("ppo", overrides=values))
        assert isinstance(kwargs["learning_rate"], LinearSchedule)
        assert kwargs["learning_rate"](0.0) == 0.0 < kwargs["learning_rate"](1.0)
        assert kwargs["policy_kwargs"]["net_arch"] == {"pi": [256, 256], "vf": [256, 256]}
        assert kwargs["policy_kwargs"]["log_std_init"] < 0


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "space.yml"
    path.write_text(text)
    return path


GOOD = """
algo: sac
seeds: [100]
timesteps: 1000
samples: 2
objective: score
scheduler: fifo
set: {eval_seed: 100}
search:
  gamma: [uniform, 0.95, 0.99]
"""


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (("seeds: [100]", "seeds: [0]"), "seeds: 0 is not a tuning seed"),
        (("set: {eval_seed: 100}", "set: {eval_seed: 0}"), "set.eval_seed must be a tuning seed"),
        (("algo: sac", "algo: dqn"), "algo='dqn' is invalid: expected one of"),
        (("[uniform, 0.95, 0.99]", "[uniform, 0.99, 0.95]"), "need LOW < HIGH"),
        (
            ("gamma: [uniform, 0.95, 0.99]", "gama: [uniform, 0.95, 0.99]"),
            "unknown hyperparameter(s) ['gama']",
        ),
        (("samples: 2\n", ""), "must hold exactly the keys"),
    ],
    ids=[
        "comparison-seed",
        "comparison-eval-seed",
        "unknown-algo",
        "bad-bounds",
        "unknown-key",
        "missing-key",
    ],
)
def test_a_bad_search_file_is_one_error_naming_what_is_wrong(
    tmp_path: Path, change: tuple[str, str], message: str
) -> None:
    path = _write(tmp_path, GOOD.replace(*change))
    with pytest.raises((HyperparameterError, RunError)) as caught:
        search.read_search_file(path)
    assert message in str(caught.value) and "\n" not in str(caught.value)


def _parsed(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    tune.add_tune_rl(parser.add_subparsers())
    return parser.parse_args(["tune-rl", *argv])


def _captured(monkeypatch: pytest.MonkeyPatch, argv: list[str]) -> tuple[argparse.Namespace, dict[str, Any]]:
    """What ``tune-rl ARGV`` would run: its arguments and fixed hyperparameters (Ray is not started)."""
    seen: dict[str, Any] = {}

    def run(args: argparse.Namespace, overrides: dict[str, Any]) -> int:
        seen.update(args=args, overrides=overrides)
        return 0

    monkeypatch.setattr(tune, "run_training_trials", run)
    args = _parsed(argv)
    assert args.handler(args) == 0
    return seen["args"], seen["overrides"]


def test_tune_rl_space_runs_the_declared_search_and_the_command_line_wins(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = _write(tmp_path, GOOD)
    args, overrides = _captured(monkeypatch, ["--space", str(path)])
    assert (args.algo, args.seeds, args.timesteps, args.samples) == ("sac", [100], 1000, 2)
    assert (args.objective, args.scheduler) == ("score", "fifo")
    assert args.search == [("gamma", ("uniform", 0.95, 0.99))] and overrides == {"eval_seed": 100}
    args, overrides = _captured(
        monkeypatch, ["--space", str(path), "--timesteps", "64", "--samples", "1", "--set", "eval_seed=101"]
    )
    assert (args.timesteps, args.samples, overrides) == (64, 1, {"eval_seed": 101})


def test_tune_rl_without_space_keeps_its_defaults(monkeypatch: pytest.MonkeyPatch) -> None:
    args, overrides = _captured(monkeypatch, ["--search", "gamma=uniform:0.9:0.99"])
    assert (args.algo, args.seeds, args.samples, args.objective, args.scheduler) == (
        "ppo", [0], 8, "success", "fifo"
    )  # fmt: skip
    assert overrides == {}


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--search", "gamma=uniform:0.9:0.99"], "give no --grid or --search with it"),
        (["--algo", "ppo"], "--algo ppo: the --space file"),
    ],
)
def test_tune_rl_space_refuses_a_conflicting_search_in_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, extra: list[str], message: str
) -> None:
    path = _write(tmp_path, GOOD)
    with pytest.raises(RunError, match=message):
        _captured(monkeypatch, ["--space", str(path), *extra])


@pytest.mark.parametrize("impl", ["sb3", "sbx"])
def test_n_step_returns_train_and_resume_with_their_n_step_buffer(impl: str, tmp_path: Path) -> None:
    if impl == "sbx":
        pytest.importorskip("sbx")
    import pickle

    from baselines.rl.train import train

    tiny = {"impl": impl, "n_steps": 3, "n_envs": 2, "learning_starts": 32, "buffer_size": 500, "batch_size": 16,
            "eval_freq": 0, "max_episode_steps": 40, "checkpoint_freq": 64, "curve_freq": 64,
            "policy_kwargs.net_arch": [8, 8]}  # fmt: skip
    hp = read_hyperparameters("sac", overrides=tiny)
    assert train("sac", hp, tmp_path / "run", 128, 0).num_timesteps == 128
    assert train("sac", hp, tmp_path / "run", 256, 0, resume=True).num_timesteps == 256
    with (tmp_path / "run" / "checkpoints" / "model_replay_buffer_256_steps.pkl").open("rb") as handle:
        buffer = pickle.load(handle)
    assert type(buffer).__name__ == "NStepReplayBuffer" and buffer.n_steps == 3 and buffer.pos == 256 // 2


@pytest.fixture(scope="module")
def small_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny SAC run with three checkpoints kept and its final model."""
    from baselines.rl.train import train

    tiny = {"n_envs": 2, "learning_starts": 32, "buffer_size": 500, "batch_size": 16, "eval_freq": 0,
            "max_episode_steps": 40, "checkpoint_freq": 64, "curve_freq": 64, "keep_checkpoints": 3,
            "policy_kwargs.net_arch": [8, 8]}  # fmt: skip
    run = tmp_path_factory.mktemp("select") / "run"
    train("sac", read_hyperparameters("sac", overrides=tiny), run, 256, 0)
    return run


def test_selection_scores_every_saved_state_on_tuning_trials_and_publishes_the_best(
    small_run: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import json

    from baselines.rl import selection

    lines: list[str] = []
    chosen = selection.select_checkpoint(small_run, seed=100, n_trials=1, n_steps=30, log=lines.append)
    steps = [row["steps"] for row in chosen.rows]
    assert steps == [128, 192, 256] and len(lines) == 3  # 3 checkpoints kept; the final one is model.zip
    best_row = max(chosen.rows, key=lambda row: (row["score"], row["steps"]))
    assert (chosen.steps, chosen.score) == (best_row["steps"], best_row["score"])
    assert chosen.best.read_bytes() == (small_run / best_row["file"]).read_bytes()
    assert selection.stats_path(chosen.best).is_file()
    stored = json.loads((small_run / selection.SELECTION_FILE).read_text())
    assert stored["chosen"] == chosen.steps and stored["trials"] == {
        "seed": 100,
        "n_trials": 1,
        "n_steps": 30,
    }
    # a rerun on the same trials evaluates nothing again
    monkeypatch.setattr(selection, "_evaluate", lambda *a: pytest.fail("evaluated again"))
    assert (
        selection.select_checkpoint(small_run, seed=100, n_trials=1, n_steps=30, log=lines.append).rows
        == chosen.rows
    )


def test_selection_on_a_comparison_seed_is_refused(small_run: Path) -> None:
    from baselines.rl import selection

    with pytest.raises(RunError, match="seed=0 is a comparison seed"):
        selection.select_checkpoint(small_run, seed=0)

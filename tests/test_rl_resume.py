"""A SAC run stopped at any point and resumed continues exactly: buffer, step count, learning starts.

A tiny SAC (one env, 16-unit networks, a 1000-transition buffer, updates from step 64) is
stopped by SIGTERM through the trainer's own interruption path (before learning starts,
between two checkpoints, right after a checkpoint) or trained to its budget, then resumed
(``resume=True``) to a larger budget. The resumed session must start from the state the
stopped one saved: the same replay buffer (content and position), the same step count and
learning-starts threshold, no second round of random warm-up actions (they are counted),
and at the end as many gradient updates as a run that was never stopped. One case resumes
from a copy of the run directory in another place (what a fresh machine gets).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.callbacks import BaseCallback, CallbackList  # noqa: E402

from baselines.rl import hyperparams, saving, train  # noqa: E402
from toolreach_env.benchmark import cli  # noqa: E402

LEARNING_STARTS = 64
BUDGET = 320
SETTINGS = {
    "n_envs": 1,
    "max_episode_steps": 100,
    "checkpoint_freq": 128,
    "curve_freq": 64,
    "eval_freq": 0,
    "policy_kwargs.net_arch": [16, 16],
    "learning_starts": LEARNING_STARTS,
    "buffer_size": 1000,
    "batch_size": 32,
    "gradient_steps": 1,
}
BUFFER_FIELDS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def _sac(**extra: Any) -> dict[str, Any]:
    return hyperparams.read_hyperparameters("sac", overrides={**SETTINGS, **extra})


def _buffer(model: Any) -> dict[str, Any]:
    """The filled part of ``model``'s replay buffer, its position and whether it wrapped."""
    rb = model.replay_buffer
    filled = rb.buffer_size if rb.full else rb.pos
    return {
        "pos": int(rb.pos),
        "full": bool(rb.full),
        **{name: np.array(getattr(rb, name)[:filled]) for name in BUFFER_FIELDS},
    }


def _assert_same_buffer(actual: dict[str, Any], expected: dict[str, Any], prefix_of: bool = False) -> None:
    """``actual`` is ``expected`` (or, with ``prefix_of``, begins with ``expected``'s transitions)."""
    if not prefix_of:
        assert (actual["pos"], actual["full"]) == (expected["pos"], expected["full"])
    for name in BUFFER_FIELDS:
        np.testing.assert_array_equal(actual[name][: len(expected[name])], expected[name], err_msg=name)


class _SigtermAt(BaseCallback):
    """SIGTERM to this process at the first rollout end at or past ``steps`` (after the checkpoints)."""

    def __init__(self, steps: int) -> None:
        super().__init__()
        self.steps, self.sent = steps, False

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        if not self.sent and self.num_timesteps >= self.steps:
            self.sent = True
            os.kill(os.getpid(), signal.SIGTERM)


@dataclass(frozen=True)
class Observed(train.Experiment):
    """The trainer, watched: the model it starts from and the one it saves; SIGTERM at ``stop_at``."""

    stop_at: int | None = None
    seen: dict[str, Any] = field(default_factory=dict, compare=False)

    def setup(self, start: tuple[int, Path] | None) -> Any:
        model = super().setup(start)
        self.seen["start"] = {
            "num_timesteps": int(model.num_timesteps),
            "learning_starts": int(model.learning_starts),
            "buffer": _buffer(model),
        }
        return model

    def callbacks(self, stop_requests: list[int] | None = None) -> Any:
        watched = super().callbacks(stop_requests)
        return watched if self.stop_at is None else CallbackList([watched, _SigtermAt(self.stop_at)])

    def save(self, model: Any, session: train.Session) -> None:
        self.seen["end"] = {
            "num_timesteps": int(model.num_timesteps),
            "n_updates": int(model._n_updates),
            "buffer": _buffer(model),
        }
        super().save(model, session)


def _run(out: Path, budget: int, **options: Any) -> dict[str, Any]:
    """What :class:`Observed` saw of one session in ``out`` (interrupted or not), random actions counted."""
    options.setdefault("hyperparams", _sac())
    experiment = Observed("sac", out_dir=out, timesteps=budget, seed=0, **options)
    seen = experiment.seen
    seen["random_actions"] = 0
    sample = gym.spaces.Box.sample

    def counted(space: gym.spaces.Box, *args: Any, **kwargs: Any) -> Any:
        seen["random_actions"] += 1
        return sample(space, *args, **kwargs)

    # SB3 draws its warm-up actions with action_space.sample(); a class attribute is not pickled
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(gym.spaces.Box, "sample", counted)
        try:
            experiment.run()
        except train.TrainingInterrupted:
            seen["interrupted"] = True
    return seen


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The same run trained to :data:`BUDGET` in one session."""
    return _run(tmp_path_factory.mktemp("sac") / "run", BUDGET)


@pytest.mark.parametrize(
    ("stop_at", "moved"),
    [
        (40, False),  # before learning starts (and before the first checkpoint)
        (200, True),  # between the checkpoints at 128 and 256; resumed from a copy elsewhere
        (256, False),  # right after the checkpoint at 256
        (None, False),  # after the final model of a 200-step budget
    ],
    ids=[
        "before-learning-starts",
        "between-checkpoints-moved",
        "after-a-checkpoint",
        "after-the-final-model",
    ],
)
def test_a_stopped_sac_run_resumes_with_its_replay_buffer_step_count_and_learning_starts(
    stop_at: int | None, moved: bool, uninterrupted: dict[str, Any], tmp_path: Path
) -> None:
    out = tmp_path / "run"
    first = _run(out, 200 if stop_at is None else BUDGET, stop_at=stop_at)
    assert first.get("interrupted", False) == (stop_at is not None)
    stopped = first["end"]
    if moved:  # another machine: the directory alone, at another path
        shutil.copytree(out, tmp_path / "elsewhere")
        shutil.rmtree(out)
        out = tmp_path / "elsewhere"
    resumed = _run(out, BUDGET, resume=True)
    start = resumed["start"]
    assert start["num_timesteps"] == stopped["num_timesteps"]
    _assert_same_buffer(start["buffer"], stopped["buffer"])
    assert start["learning_starts"] == LEARNING_STARTS
    assert resumed["random_actions"] == max(0, LEARNING_STARTS - stopped["num_timesteps"])
    end = resumed["end"]
    assert end["num_timesteps"] == BUDGET
    _assert_same_buffer(end["buffer"], stopped["buffer"], prefix_of=True)
    assert end["buffer"]["pos"] == BUDGET  # every transition of both sessions kept
    assert end["n_updates"] == uninterrupted["end"]["n_updates"] == BUDGET - LEARNING_STARTS
    state = json.loads((out / saving.STATE_FILE).read_text())
    assert state["num_timesteps"] == BUDGET and len(state["sessions"]) == 2


def _cli_settings() -> list[str]:
    return [arg for key, value in SETTINGS.items() for arg in ("--set", f"{key}={json.dumps(value)}")]


def test_resuming_sac_states_that_all_lack_their_replay_buffer_is_refused_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    _run(out, 128)
    for buffer in (out / "checkpoints").glob("model_replay_buffer_*_steps.pkl"):
        buffer.unlink()  # as a model directory committed without its (large) buffer
    before = sorted(p.name for p in out.rglob("*"))
    argv = ["train", "--algo", "sac", "--timesteps", "256", "--out", str(out), "--resume", *_cli_settings()]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "only with its replay buffer" in err and "--out" in err
    assert sorted(p.name for p in out.rglob("*")) == before
    # the way out it names: an empty buffer, explicitly, refilled for learning_starts steps
    refilled = _run(out, 256, resume=True, hyperparams=_sac(save_replay_buffer=False))
    assert refilled["start"]["num_timesteps"] == 128 and refilled["start"]["buffer"]["pos"] == 0
    assert refilled["start"]["learning_starts"] == 128 + LEARNING_STARTS
    assert refilled["random_actions"] == LEARNING_STARTS


def test_a_newer_sac_state_without_its_buffer_is_passed_over_for_the_newest_one_with_it(
    tmp_path: Path,
) -> None:
    out, lines = tmp_path / "run", []
    _run(out, 128)
    kept = tmp_path / "buffer_128.pkl"
    shutil.copyfile(out / "checkpoints" / "model_replay_buffer_128_steps.pkl", kept)
    first = _run(out, 256, resume=True)
    # the 256-step buffer lost, the 128-step one back (a run of an older version could leave this)
    (out / "checkpoints" / "model_replay_buffer_256_steps.pkl").unlink()
    shutil.copyfile(kept, out / "checkpoints" / "model_replay_buffer_128_steps.pkl")
    resumed = _run(out, BUDGET, resume=True, log=lines.append)
    assert resumed["start"]["num_timesteps"] == 128
    assert resumed["start"]["buffer"]["pos"] == 128 < first["end"]["buffer"]["pos"]
    assert len(lines) == 1 and "at 256 env steps has no replay buffer" in lines[0]
    assert "continuing from model_128_steps.zip" in lines[0]


def test_a_signal_during_a_training_evaluation_stops_at_the_next_rollout_start_with_the_state_saved(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from baselines.rl import callbacks
    from toolreach_env.benchmark.errors import RunInterrupted

    real, calls = callbacks.evaluate_on_trials, []

    def interrupted_second(*args: Any, **kwargs: Any) -> Any:
        calls.append(1)
        if len(calls) == 2:  # what the runner raises when a signal reaches it mid-evaluation
            raise RunInterrupted("interrupted by signal 15")
        return real(*args, **kwargs)

    monkeypatch.setattr(callbacks, "evaluate_on_trials", interrupted_second)
    out, evaluated = tmp_path / "run", _sac(eval_freq=64, eval_trials=1, eval_steps=5)
    stopped = _run(out, BUDGET, hyperparams=evaluated)
    assert stopped["interrupted"] and stopped["end"]["num_timesteps"] == 128
    assert [json.loads(line)["steps"] for line in (out / "eval.jsonl").read_text().splitlines()] == [64]
    resumed = _run(out, 192, resume=True, hyperparams=evaluated)
    _assert_same_buffer(resumed["start"]["buffer"], stopped["end"]["buffer"])
    assert resumed["end"]["n_updates"] == 192 - LEARNING_STARTS

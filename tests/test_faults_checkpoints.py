"""Checkpoints trusted by content, not by name; an early Ctrl-C is one line.

A tiny PPO run (one env, 16-unit networks, a checkpoint every 128 steps) is resumed after a
file was put in or damaged in its ``checkpoints/``: a SAC checkpoint or another seed's PPO
checkpoint named as a newer step count, a truncated newest checkpoint, a checkpoint whose
step count is not its name's. The resume must skip (or refuse) that file in one line naming
it and continue from the run's own newest intact state. Then SIGINT shortly after
``toolreach evaluate`` / ``toolreach train`` start: one line, exit code 130.
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("stable_baselines3")

from baselines.rl import hyperparams, policy, saving, train  # noqa: E402

PPO = {
    "n_envs": 1,
    "max_episode_steps": 200,
    "n_steps": 64,
    "batch_size": 64,
    "n_epochs": 1,
    "policy_kwargs.net_arch": [16, 16],
    "checkpoint_freq": 128,
    "curve_freq": 64,
    "eval_freq": 0,
}
SAC = {**PPO, "learning_starts": 64, "buffer_size": 1000, "batch_size": 32, "gradient_steps": 1}
del SAC["n_steps"], SAC["n_epochs"]


def _train(out: Path, budget: int, algo: str = "ppo", seed: int = 0, **options: Any) -> train.TrainResult:
    settings = PPO if algo == "ppo" else SAC
    section = hyperparams.read_hyperparameters(algo, overrides=settings)
    return train.train(algo, section, out, budget, seed, **options)


def _plant(source: Path, run: Path, steps: int) -> Path:
    """Copy checkpoint ``source`` (model and statistics) into ``run``'s checkpoints as the one of ``steps``."""
    target = saving.checkpoint_path(run / saving.CHECKPOINT_DIR, steps)
    shutil.copyfile(source, target)
    shutil.copyfile(policy.stats_path(source), policy.stats_path(target))
    return target


def _resume(out: Path, budget: int) -> tuple[train.TrainResult, list[str]]:
    lines: list[str] = []
    return _train(out, budget, resume=True, log=lines.append), [line for line in lines if "resume" in line]


def _assert_continued_from_own(out: Path, result: train.TrainResult, lines: list[str], planted: Path) -> None:
    """The resume skipped ``planted`` in one line and trained from the run's own checkpoint of 128 steps."""
    assert result.session_steps == result.num_timesteps - 128
    assert len(lines) == 1 and planted.name in lines[0], lines
    curve = [json.loads(line)["steps"] for line in (out / train.CURVE_FILE).read_text().splitlines()]
    assert curve == sorted(set(curve))  # no step trained twice
    assert saving.final_model_intact(out) == result.num_timesteps


def test_a_sac_checkpoint_in_a_ppo_run_is_refused_and_not_published(tmp_path: Path) -> None:
    run, sac = tmp_path / "ppo", tmp_path / "sac"
    _train(run, 128)
    _train(sac, 128, "sac")
    planted = _plant(saving.checkpoint_path(sac / saving.CHECKPOINT_DIR, 128), run, 256)
    result, lines = _resume(run, 256)
    _assert_continued_from_own(run, result, lines, planted)
    from stable_baselines3 import PPO as PPOClass

    assert PPOClass.load(run / saving.MODEL_FILE, device="cpu").num_timesteps == 256


def test_another_seeds_checkpoint_is_refused_and_not_trained_on(tmp_path: Path) -> None:
    run, other = tmp_path / "seed0", tmp_path / "seed1"
    _train(run, 128)
    _train(other, 256, seed=1)
    planted = _plant(saving.checkpoint_path(other / saving.CHECKPOINT_DIR, 256), run, 256)
    result, lines = _resume(run, 384)
    _assert_continued_from_own(run, result, lines, planted)
    assert "digest" in lines[0]


def test_a_truncated_newest_checkpoint_is_skipped_and_resume_continues_from_the_previous(
    tmp_path: Path,
) -> None:
    run = tmp_path / "run"
    _train(run, 256)
    newest = saving.checkpoint_path(run / saving.CHECKPOINT_DIR, 256)
    for damaged in (newest, run / saving.MODEL_FILE):
        damaged.write_bytes(damaged.read_bytes()[:1000])  # a disk fault, or a copy cut short
    result, lines = _resume(run, 384)
    assert result.session_steps == 384 - 128
    skipped = [line for line in lines if newest.name in line]
    assert len(skipped) == 1 and "damaged" in skipped[0] and "model_128_steps.zip" in skipped[0], lines
    assert saving.final_model_intact(run) == 384


def _forget_digests(run: Path) -> None:
    """Make ``run`` look like a run from before the digests: its checkpoints are trusted by name."""
    state = json.loads((run / saving.STATE_FILE).read_text())
    state.pop("checkpoints", None)
    (run / saving.STATE_FILE).write_text(json.dumps(state))


def test_a_checkpoint_whose_step_count_is_not_its_names_is_refused_in_one_line(tmp_path: Path) -> None:
    run = tmp_path / "run"
    _train(run, 128)
    _forget_digests(run)
    planted = _plant(saving.checkpoint_path(run / saving.CHECKPOINT_DIR, 128), run, 192)
    with pytest.raises(train.OutDirError, match=f"{planted.name} holds a model at 128 env steps") as refused:
        _resume(run, 256)
    assert "\n" not in str(refused.value)


def test_a_sac_checkpoint_in_a_run_without_digests_is_refused_after_loading(tmp_path: Path) -> None:
    run, sac = tmp_path / "ppo", tmp_path / "sac"
    _train(run, 128)
    _train(sac, 128, "sac")
    _forget_digests(run)
    planted = _plant(saving.checkpoint_path(sac / saving.CHECKPOINT_DIR, 128), run, 256)
    with pytest.raises(train.OutDirError, match=f"{planted.name} .*PPO") as refused:
        _resume(run, 384)
    assert "\n" not in str(refused.value)
    assert saving.final_model_intact(run) == 128  # nothing published


TINY_CLI = [f"--set={key}={json.dumps(value)}" for key, value in PPO.items()]


# The command's own module imported (an interruption before its main cannot be caught in it),
# a line says so, then its main runs.
STARTER = r"""
import sys
from toolreach_env.benchmark.cli import main
print("imported", flush=True)
sys.exit(main(sys.argv[1:]))
"""


def _interrupt_early(argv: list[str], cwd: Path, after: float) -> subprocess.CompletedProcess[str]:
    """Run ``toolreach ARGV``; SIGINT ``after`` seconds into its main (its handler the default, as in a terminal)."""
    proc = subprocess.Popen(
        [sys.executable, "-c", STARTER, *argv],
        cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    assert proc.stdout is not None and proc.stdout.readline() == "imported\n"
    time.sleep(after)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)


@pytest.mark.parametrize(
    ("argv", "after"),
    [
        (["evaluate", "--agent", "random", "--trials", "100000"], 1.0),  # laying out the trials
        (
            ["train", "--algo", "ppo", "--timesteps", "100000", "--no-progress", *TINY_CLI],
            1.0,
        ),  # imports, build
    ],
    ids=["evaluate", "train"],
)
def test_ctrl_c_during_start_up_prints_one_line_and_exits_130(
    argv: list[str], after: float, tmp_path: Path
) -> None:
    done = _interrupt_early([*argv, "--out", str(tmp_path / "run")], tmp_path, after)
    assert done.returncode == 130, done.stderr
    assert len(done.stderr.strip().splitlines()) <= 2, done.stderr

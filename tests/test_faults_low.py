"""Fault injection, the low-severity probes of the red-team review, each a behaviour a user relies on.

Torn temporary files of a killed training run are removed when the next one takes the lock;
evaluation workers orphaned by a ``kill -9`` of their parent exit without a traceback; a
deleted working directory and a bad ``MPLBACKEND`` are one error line; an env refuses to be
pickled or copied in one clear ``TypeError``; a refused training resume names the keys that
differ.
"""

from __future__ import annotations

import copy
import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import pytest

import toolreach_env  # noqa: F401 - registers the ids
from toolreach_env.benchmark.files import TMP_MARK
from toolreach_env.env import ToolReachEnv
from toolreach_env.vector import ToolReachVectorEnv

REPO = Path(__file__).resolve().parents[1]
CLI = "import sys; from toolreach_env.benchmark.cli import main; sys.exit(main(sys.argv[1:]))"
QUICK = ["evaluate", "--agent", "random", "--conditions", "static", "--trials", "2", "--steps", "20"]
QUICK += ["--workers", "1", "--no-progress"]


def _environ(**extra: str) -> dict[str, str]:
    """This environment with the repository's code first on the path, updated by ``extra``."""
    return {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
        **extra,
    }


def _toolreach(args: list[str], cwd: Path | str, **env: str) -> subprocess.CompletedProcess:
    """``toolreach ARGS`` in a subprocess run from ``cwd``, the environment updated by ``env``."""
    return subprocess.run(
        [sys.executable, "-c", CLI, *args],
        cwd=cwd,
        env=_environ(**env),
        capture_output=True,
        text=True,
        timeout=300,
    )


# --------------------------------------------------------------------------- torn temporaries


def test_the_torn_temporaries_of_a_killed_training_run_are_removed_when_the_lock_is_taken(tmp_path):
    pytest.importorskip("stable_baselines3")
    from baselines.rl.saving import CHECKPOINT_DIR
    from baselines.rl.train import training_lock

    (tmp_path / CHECKPOINT_DIR).mkdir()
    torn = [
        tmp_path / f".model{TMP_MARK}4242.zip",
        tmp_path / f".train_state{TMP_MARK}4242.json",
        tmp_path / CHECKPOINT_DIR / f".model_128_steps{TMP_MARK}4242.zip",
    ]
    kept = [tmp_path / "model.zip", tmp_path / CHECKPOINT_DIR / "model_64_steps.zip"]
    for path in torn + kept:
        path.write_bytes(b"x" * 1000)
    with training_lock(tmp_path):
        assert not any(path.exists() for path in torn)
    assert all(path.read_bytes() == b"x" * 1000 for path in kept)


# --------------------------------------------------------------------------- orphaned workers


def test_workers_orphaned_by_a_kill_9_of_their_parent_exit_without_a_traceback(tmp_path):
    """The workers finish their batch after the parent is gone (fewer steps than the stop check's period)."""
    out, hold = tmp_path / "run", tmp_path / "hold"
    hold.touch()
    args = ["evaluate", "--agent", "fault_tools:make_held_policy", "--agent-option", f"hold={hold}"]
    args += [
        "--conditions",
        "static",
        "--trials",
        "8",
        "--steps",
        "40",
        "--workers",
        "2",
        "--batch-size",
        "2",
    ]
    args += ["--no-progress", "--out", str(out)]
    proc = subprocess.Popen(
        [sys.executable, "-c", CLI, *args],
        cwd=REPO / "tests",
        env=_environ(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    started = Path(f"{hold}.started")
    deadline = time.monotonic() + 120
    while not started.exists() and time.monotonic() < deadline:
        time.sleep(0.02)
    try:
        assert started.exists() and proc.poll() is None, "the workers did not start their batches"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        hold.unlink()  # the orphans finish their batch and find the pipe broken
    _, err = proc.communicate(timeout=180)  # the pipe closes when the orphans are gone too
    text = err.decode()
    assert "Traceback" not in text and "BrokenPipeError" not in text, text


# --------------------------------------------------------------------------- the environment of the CLI


def test_a_deleted_working_directory_is_one_error_line(tmp_path):
    gone = tmp_path / "gone"
    gone.mkdir()
    code = f"import os, runpy, sys; os.chdir({str(gone)!r}); os.rmdir({str(gone)!r}); sys.argv = ['toolreach'] + sys.argv[1:]; "
    code += "from toolreach_env.benchmark.cli import main; sys.exit(main(sys.argv[1:]))"
    args = [*QUICK, "--out", str(tmp_path / "run")]
    result = subprocess.run(
        [sys.executable, "-c", code, *args],
        cwd=tmp_path,
        env=_environ(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 2
    assert result.stderr.startswith("toolreach: error: the working directory no longer exists")
    assert result.stderr.count("\n") == 1 and not (tmp_path / "run").exists()


def test_a_bad_mplbackend_is_one_error_line_naming_it(tmp_path):
    result = _toolreach([*QUICK, "--out", str(tmp_path / "run")], tmp_path, MPLBACKEND="nonsense")
    assert result.returncode == 2
    assert result.stderr == (
        "toolreach: error: MPLBACKEND='nonsense' is not a matplotlib backend: unset it or set one, e.g. MPLBACKEND=Agg\n"
    )
    assert not (tmp_path / "run").exists()


# --------------------------------------------------------------------------- pickling an env


@pytest.mark.parametrize(
    "make",
    [
        lambda: ToolReachEnv(),
        lambda: ToolReachVectorEnv(2),
        lambda: gym.make("toolreach/ToolReach-v0"),
    ],
    ids=["env", "vector-env", "gym.make"],
)
@pytest.mark.parametrize("operation", [pickle.dumps, copy.deepcopy], ids=["pickle", "deepcopy"])
@pytest.mark.parametrize("was_reset", [False, True], ids=["new", "reset"])
def test_pickling_or_deep_copying_an_env_is_one_clear_type_error(make, operation, was_reset):
    env = make()
    if was_reset:
        env.reset(seed=0)
    with pytest.raises(
        TypeError, match=r"cannot be pickled or copied .*: make a new ToolReach\w*Env with the same"
    ):
        operation(env)


def test_a_new_env_of_the_same_arguments_replays_an_episode_as_the_error_says():
    env = gym.make("toolreach/ToolReach-v0")
    again = gym.make(env.spec)
    first = [env.reset(seed=3)[0]["tool"].tolist()]
    second = [again.reset(seed=3)[0]["tool"].tolist()]
    for _ in range(30):
        first.append(env.step([1.0, -1.0, 0.5, 0.0])[0]["tool"].tolist())
        second.append(again.step([1.0, -1.0, 0.5, 0.0])[0]["tool"].tolist())
    assert first == second


# --------------------------------------------------------------------------- training resume refusal


def test_a_refused_training_resume_names_each_differing_key_with_both_values(tmp_path):
    pytest.importorskip("stable_baselines3")
    from baselines.rl import hyperparams, train

    tiny = {"n_envs": 1, "max_episode_steps": 200, "checkpoint_freq": 128, "curve_freq": 64, "eval_freq": 0}
    tiny |= {"policy_kwargs.net_arch": [16, 16], "n_steps": 64, "batch_size": 64, "n_epochs": 1}
    run = tmp_path / "run"
    train.train("ppo", hyperparams.read_hyperparameters("ppo", overrides=tiny), run, 64, 0)
    changed = hyperparams.read_hyperparameters("ppo", overrides={**tiny, "gamma": 0.95})
    with pytest.raises(hyperparams.HyperparameterError) as err:
        train.train("ppo", changed, run, 128, 1, resume=True)
    message = str(err.value)
    assert "hyperparams.gamma: 0.9 there, 0.95 now" in message and "seed: 0 there, 1 now" in message
    assert "\n" not in message

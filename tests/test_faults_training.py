"""Training under faults: kill -9 while a model is being saved, then ``--resume``.

A run trained to 128 steps is resumed towards 256 in a subprocess that is killed (SIGKILL,
no cleanup) at one instant of a save: halfway through writing the model, after the model is
in place but before its statistics, or after both but before ``train_state.json``; of a
checkpoint or of the final model. Meanwhile ``evaluate`` must refuse a final model beside
another save's statistics, and ``--resume`` must then finish the run: exit 0, a final model
whose files are the ones its state names, the step count of an uninterrupted run, and no
duplicated or torn log line.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from baselines.rl import policy, saving  # noqa: E402
from toolreach_env.benchmark import cli  # noqa: E402
from toolreach_env.benchmark.files import TMP_MARK  # noqa: E402

TINY = [
    "--set", "n_envs=1", "--set", "max_episode_steps=200", "--set", "n_steps=64", "--set", "batch_size=64",
    "--set", "n_epochs=1", "--set", "policy_kwargs.net_arch=[16,16]", "--set", "checkpoint_freq=128",
    "--set", "curve_freq=64", "--set", "eval_freq=0",
]  # fmt: skip
BUDGET = 256

# Runs `toolreach train` with saving.atomic_path (benchmark.files') replaced: at the chosen
# save of the chosen file it SIGKILLs its own process at the chosen stage.
KILLER = r"""
import contextlib, os, signal, sys
from pathlib import Path
from baselines.rl import saving
from toolreach_env.benchmark.files import TMP_MARK
target, stage = sys.argv[1], sys.argv[2]
real = saving.atomic_path

@contextlib.contextmanager
def atomic_path(path):
    path = Path(path)
    if path.name == target and stage == "mid-write":
        tmp = path.with_name(f".{path.stem}{TMP_MARK}killed{path.suffix}")
        yield tmp
        data = tmp.read_bytes()
        tmp.write_bytes(data[: len(data) // 2])  # torn, as a kill halfway through would leave it
        os.kill(os.getpid(), signal.SIGKILL)
    with real(path) as tmp:
        yield tmp
    if path.name == target and stage == "after-write":
        os.kill(os.getpid(), signal.SIGKILL)

saving.atomic_path = atomic_path
from toolreach_env.benchmark.cli import main
sys.exit(main(sys.argv[3:]))
"""


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], cwd=cwd, capture_output=True, text=True, timeout=300)


def _train_argv(out: Path, budget: int = BUDGET) -> list[str]:
    return ["train", "--algo", "ppo", "--timesteps", str(budget), "--out", str(out), "--no-progress", *TINY]


@pytest.mark.parametrize(
    ("target", "stage"),
    [
        ("model.zip", "mid-write"),  # the final model torn
        ("model.zip", "after-write"),  # the new final model beside the old statistics
        ("model.vecnormalize.pkl", "after-write"),  # both in place, train_state.json not yet
        ("model_256_steps.zip", "mid-write"),  # the last checkpoint torn
        ("model_vecnormalize_256_steps.pkl", "mid-write"),  # its statistics torn
    ],
)
def test_kill_9_while_saving_a_model_then_resume_finishes_the_run(
    target: str, stage: str, tmp_path: Path, capsys
) -> None:
    out = tmp_path / "run"
    assert cli.main(_train_argv(out, BUDGET // 2)) == 0
    killed = _run(["-c", KILLER, target, stage, *_train_argv(out), "--resume"], tmp_path)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    # whatever the kill left, evaluate never takes a model beside another save's statistics
    final = out / "model.zip"
    if final.is_file() and policy.stats_path(final).is_file() and saving.final_model_intact(out) is None:
        with pytest.raises(policy.ModelError, match="interrupted"):
            policy.make_policy(1, {}, model=final)
    capsys.readouterr()
    assert cli.main([*_train_argv(out), "--resume"]) == 0
    assert f"trained {BUDGET} env steps" in capsys.readouterr().out
    assert saving.final_model_intact(out) == BUDGET
    state = json.loads((out / "train_state.json").read_text())
    assert state["num_timesteps"] == BUDGET
    assert policy.make_policy(1, {}, model=final).act([[0.0] * 35]).shape == (1, 4)
    curve = [json.loads(line)["steps"] for line in (out / "curve.jsonl").read_text().splitlines()]
    assert curve == sorted(set(curve)) and curve[-1] == BUDGET  # no duplicated line, none torn
    # every atomic write renamed its temporary file, but the one the kill tore
    assert all("killed" in p.name for p in out.rglob(f"*{TMP_MARK}*"))


def test_sigterm_saves_the_state_in_one_line_and_resume_continues_from_it(tmp_path: Path) -> None:
    out = tmp_path / "run"
    argv = ["train", "--timesteps", "1000000", "--out", str(out), "--no-progress", *TINY]
    proc = subprocess.Popen(
        [sys.executable, "-m", "toolreach_env.benchmark.cli", *argv],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = 120.0
    import time

    start = time.monotonic()
    while not (out / "checkpoints").is_dir() and time.monotonic() - start < deadline:
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("toolreach: training interrupted at")
    assert "--resume" in lines[0]
    stopped = saving.final_model_intact(out)
    assert stopped is not None and stopped < 1_000_000  # model.zip holds the interrupted state
    budget = stopped + 128
    assert (
        cli.main(["train", "--timesteps", str(budget), "--out", str(out), "--resume", "--no-progress", *TINY])
        == 0
    )
    assert saving.final_model_intact(out) >= budget

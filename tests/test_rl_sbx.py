"""SAC trained with sbx (``impl: sbx``, JAX) through the same trainer, saving, resume and agent as SB3's.

The key case of ``test_rl_resume.py`` with the sbx implementation: a tiny SAC stopped by
SIGTERM between two checkpoints, its run directory moved elsewhere (a fresh machine), and
resumed, continues with the same replay buffer, step count and learning starts, no second
warm-up, and as many gradient updates as a run never stopped. Its model evaluates through
``toolreach evaluate --agent sac`` and acts as the model in memory did.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("sbx")

from test_rl_resume import (  # noqa: E402
    BUDGET,
    LEARNING_STARTS,
    _assert_same_buffer,
    _cli_settings,
    _run,
    _sac,
)

from baselines.rl import policy, saving  # noqa: E402
from baselines.rl.hyperparams import HyperparameterError, read_hyperparameters  # noqa: E402
from toolreach_env.benchmark import cli  # noqa: E402


def _sbx(**extra: Any) -> dict[str, Any]:
    return _sac(impl="sbx", **extra)


@pytest.fixture(scope="module")
def sbx_uninterrupted(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """An sbx SAC run trained to :data:`BUDGET` in one session: its directory and what the trainer saw."""
    out = tmp_path_factory.mktemp("sbx") / "run"
    return out, _run(out, BUDGET, hyperparams=_sbx())


def test_a_stopped_sbx_sac_run_moved_elsewhere_resumes_with_its_buffer_step_count_and_learning_starts(
    sbx_uninterrupted: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    out = tmp_path / "run"
    first = _run(out, BUDGET, stop_at=200, hyperparams=_sbx())
    assert first.get("interrupted") is True
    stopped = first["end"]
    shutil.copytree(out, tmp_path / "elsewhere")
    shutil.rmtree(out)
    out = tmp_path / "elsewhere"
    resumed = _run(out, BUDGET, resume=True, hyperparams=_sbx())
    start = resumed["start"]
    assert start["num_timesteps"] == stopped["num_timesteps"] > LEARNING_STARTS
    _assert_same_buffer(start["buffer"], stopped["buffer"])
    assert start["learning_starts"] == LEARNING_STARTS
    assert resumed["random_actions"] == 0
    end = resumed["end"]
    assert end["num_timesteps"] == BUDGET and end["buffer"]["pos"] == BUDGET
    _assert_same_buffer(end["buffer"], stopped["buffer"], prefix_of=True)
    assert end["n_updates"] == sbx_uninterrupted[1]["end"]["n_updates"] == BUDGET - LEARNING_STARTS
    state = json.loads((out / saving.STATE_FILE).read_text())
    assert state["num_timesteps"] == BUDGET and len(state["sessions"]) == 2
    assert set(state[saving.DIGESTS_KEY]["model_320_steps.zip"]) == {"model", "stats", "replay_buffer"}


def test_an_sbx_run_resumed_with_the_sb3_implementation_is_refused(
    sbx_uninterrupted: tuple[Path, dict[str, Any]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    shutil.copytree(sbx_uninterrupted[0], out)
    argv = [
        "train",
        "--algo",
        "sac",
        "--timesteps",
        str(BUDGET),
        "--out",
        str(out),
        "--resume",
        *_cli_settings(),
    ]
    assert cli.main(argv) == 2  # the same settings but impl (sb3 by default)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "another config" in err
    assert cli.main([*argv, "--set", "impl=sbx"]) == 0  # its own implementation: at its budget already


def test_an_sbx_sac_model_evaluates_with_the_sac_agent_and_acts_as_the_trained_model(
    sbx_uninterrupted: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    from sbx import SAC

    run = sbx_uninterrupted[0]
    model_path = run / saving.MODEL_FILE
    assert policy.model_implementation(model_path) == ("sac", "sbx")
    acting = policy.make_sac_policy(3, {}, model=model_path)
    obs = np.random.default_rng(0).uniform(-1, 1, size=(3, 35)).astype(np.float32)
    network, normalizer = policy.load_model(model_path, "sac")
    assert isinstance(network, SAC) and normalizer is not None
    padded = np.zeros((policy.FORWARD_ROWS, 35), dtype=np.float32)  # the agent's block of rows
    padded[:3] = normalizer(obs)
    expected = SAC.load(model_path, device="cpu").predict(padded, deterministic=True)[0][:3]
    np.testing.assert_array_equal(acting.act(obs), np.clip(expected, -1, 1))
    out = tmp_path / "eval"
    argv = ["evaluate", "--agent", "sac", "--model", str(model_path), "--trials", "1", "--steps", "50"]
    assert cli.main([*argv, "--workers", "1", "--no-progress", "--out", str(out)]) == 0
    assert len((out / "trials.jsonl").read_text().splitlines()) == 3  # one trial per condition


def test_sbx_refuses_arguments_it_does_not_take_and_algorithms_it_lacks_in_one_line() -> None:
    with pytest.raises(HyperparameterError, match=r"unknown hyperparameter\(s\) \['optimize_memory_usage'\]"):
        read_hyperparameters("sac", overrides={"impl": "sbx", "optimize_memory_usage": True})
    with pytest.raises(HyperparameterError, match="impl=sbx has no PPO"):
        read_hyperparameters("ppo", overrides={"impl": "sbx"})
    with pytest.raises(HyperparameterError, match="impl='jax' is invalid: expected one of sb3, sbx"):
        read_hyperparameters("sac", overrides={"impl": "jax"})
    assert read_hyperparameters("sac")["impl"] == "sb3"

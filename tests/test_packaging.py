"""The package as people install it: version, typing marker, licence, extras, RL agents without torch."""

from __future__ import annotations

import os
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import gymnasium as gym
import numpy as np
import tomllib

import toolreach_env
from toolreach_env.benchmark.cli import main

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())

# Hides torch and stable-baselines3 as if the `rl` extra were not installed.
WITHOUT_RL = "import sys; sys.modules['torch'] = None; sys.modules['stable_baselines3'] = None\n"


def _cli_without_rl(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    code = WITHOUT_RL + f"from toolreach_env.benchmark.cli import main; sys.exit(main({args!r}))"
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy"}
    return subprocess.run(
        [sys.executable, "-c", code], cwd=cwd, env=env, capture_output=True, text=True, timeout=120
    )


def test_version_is_the_installed_distributions(capsys):
    assert toolreach_env.__version__ == metadata.version("toolreach") == PYPROJECT["project"]["version"]
    try:
        main(["--version"])
    except SystemExit as exc:
        assert exc.code == 0
    assert capsys.readouterr().out.strip() == f"toolreach {toolreach_env.__version__}"


def test_packages_ship_a_typing_marker():
    for package in ("toolreach_env", "aif_agent", "baselines"):
        assert (ROOT / package / "py.typed").is_file()
        assert "py.typed" in PYPROJECT["tool"]["setuptools"]["package-data"][package]


def test_licence_is_an_spdx_expression_with_its_file():
    assert PYPROJECT["project"]["license"] == "MIT"
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")


def test_rl_extra_takes_a_torch_range_not_a_pin():
    (torch,) = [r for r in PYPROJECT["project"]["optional-dependencies"]["rl"] if r.startswith("torch")]
    assert "==" not in torch and ">=" in torch
    assert "torch==" in (ROOT / "Makefile").read_text()  # the exact build: the Makefile's step only


def test_is_success_is_in_every_info():
    env = gym.make("toolreach/ToolReachStatic-v0")
    _, info = env.reset(seed=1)
    assert info["is_success"] is False
    for _ in range(5):
        _, _, _, _, info = env.step(np.zeros(4, np.float32))
        assert info["is_success"] is False and not info["grasped"]  # the episode's success: no grasp, none
    env.close()


def test_is_success_turns_true_with_the_tip_on_the_ball():
    """A grasped tool whose tip sits on the ball is a success on that very step."""
    env = toolreach_env.ToolReachEnv("static")
    _, info = env.reset(seed=0)
    hand = env.unwrapped.scene_state()["joints"][-1]
    # tool origin on the hand, pointing along +x; the ball just past the tip
    obs, info = env.reset(
        seed=0, options={"tool_pos": hand, "tool_angle": 0.0, "ball_pos": hand + [150.0, 0.0]}
    )
    _, _, _, _, info = env.step(np.zeros(4, np.float32))
    assert info["grasped"] and info["tip_to_ball"] < 100.0
    assert info["is_success"] is True
    env.close()


def test_agents_without_rl_extra_name_the_extra(tmp_path):
    done = _cli_without_rl(["agents"], tmp_path)
    assert done.returncode == 0, done.stderr
    (line,) = [row for row in done.stdout.splitlines() if row.startswith("ppo ")]
    assert "not available" in line and "'rl' extra" in line and "'torch'" in line
    oracle = [row for row in done.stdout.splitlines() if row.startswith("oracle ")]
    assert oracle and oracle[0].endswith(" available")


def test_evaluate_ppo_without_rl_extra_is_one_error_line(tmp_path):
    model = ROOT / "models" / "ppo" / "seed0" / "model.zip"
    done = _cli_without_rl(["evaluate", "--agent", "ppo", "--model", str(model), "--out", "out"], tmp_path)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("toolreach: error: agent 'ppo' is not available")
    assert 'install the rl extra: pip install -e ".[rl]"' in lines[0] and "Traceback" not in done.stderr
    assert not (tmp_path / "out").exists()

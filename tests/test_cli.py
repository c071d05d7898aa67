"""The `toolreach` command line: help, runs, comparison, and one-line errors with exit code 2."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from toolreach_env.benchmark.cli import main  # noqa: E402

FAST = ["--trials", "2", "--steps", "60", "--workers", "1", "--no-progress"]


def _exit_code(argv):
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


@pytest.mark.parametrize("command", [[], ["evaluate"], ["compare"], ["demo"], ["agents"]])
def test_every_command_has_help(command, capsys):
    assert _exit_code([*command, "--help"]) == 0
    assert "usage: toolreach" in capsys.readouterr().out


def _one_error_line(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("toolreach: error: "), err
    return err[0]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["evaluate", "--agent", "nobody"], "unknown agent 'nobody'"),
        (["evaluate", "--agent", "oracle", "--conditions", "flying"], "unknown condition 'flying'"),
        (["evaluate", "--agent", "oracle", "--trials", "0"], "--trials"),
        (["evaluate", "--agent", "oracle", "--trials", "-3"], "--trials"),
        (["evaluate", "--agent", "oracle", "--steps", "many"], "--steps"),
        (["evaluate", "--agent", "oracle", "--model", "no/such/model.zip"], "does not exist"),
        (["evaluate", "--agent", "ppo"], "ppo"),
        (["evaluate", "--agent", "no_such_module:make_policy"], "not installed"),
        (["evaluate", "--agent", "oracle", "--env", "tool_length=-5"], "tool_length"),
        (["compare", "no/such/dir"], "not a run directory"),
        (["frobnicate"], "frobnicate"),
    ],
)
def test_bad_input_gives_one_error_line_and_exit_code_2(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert _exit_code(argv) == 2
    assert message in _one_error_line(capsys)
    assert not (tmp_path / "results").exists() or not any((tmp_path / "results").rglob("trials.jsonl"))


def test_out_with_other_results_is_refused_and_left_untouched(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["evaluate", "--agent", "random", "--out", str(out), *FAST]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    capsys.readouterr()
    assert _exit_code(["evaluate", "--agent", "random", "--out", str(out), *FAST]) == 2
    assert "--resume" in _one_error_line(capsys)
    argv = ["evaluate", "--agent", "random", "--out", str(out), "--resume", *FAST, "--seed", "1"]
    assert _exit_code(argv) == 2
    assert "different configuration (differs in: seed)" in _one_error_line(capsys)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_evaluate_prints_the_table_and_compare_joins_runs(tmp_path, capsys):
    for agent in ("random", "oracle"):
        assert main(["evaluate", "--agent", agent, "--out", str(tmp_path / agent), *FAST]) == 0
        assert "| moving_ball | 2 |" in capsys.readouterr().out
    prefix = tmp_path / "cmp"
    assert main(["compare", str(tmp_path / "random"), str(tmp_path / "oracle"), "--out", str(prefix)]) == 0
    out = capsys.readouterr().out
    assert "| random |" in out and "| oracle |" in out
    assert Path(f"{prefix}.md").is_file() and Path(f"{prefix}.png").stat().st_size > 0


def test_demo_runs_and_reuses_a_complete_run(tmp_path, capsys):
    argv = ["demo", "--agent", "oracle", "--conditions", "static", "--out", str(tmp_path / "demo"), *FAST]
    assert main(argv) == 0
    assert "| static | 2 |" in capsys.readouterr().out
    assert main(argv) == 0
    assert "already complete" in capsys.readouterr().err

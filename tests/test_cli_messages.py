"""What the `toolreach` command says about input it does not accept: one line that lists or
suggests the valid options and values, no abbreviated options, help texts whose defaults are
the parsers' own, and the other user-facing words of the command (labels, install hints)."""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from toolreach_env.benchmark.agents import registered_agents  # noqa: E402
from toolreach_env.benchmark.cli import build_parser, main  # noqa: E402
from toolreach_env.benchmark.report import summary_markdown  # noqa: E402
from toolreach_env.benchmark.stats import summarize  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FAST = ["--trials", "2", "--steps", "60", "--workers", "1", "--no-progress"]


def _exit_code(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def _error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """The single ``toolreach: error:`` line ``argv`` ends in (exit code 2)."""
    assert _exit_code(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("toolreach: error: "), err
    return err[0]


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    (commands,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return {"toolreach": parser, **commands.choices}


ORACLE_OPTIONS = ("gain: float = 0.7", "damping: float = 25.0", "patience: int = 40")


def test_a_misspelt_agent_option_lists_the_agents_options_with_types_and_defaults(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["evaluate", "--agent", "oracle", "--agent-option", "gian=0.3", "--out", str(out), *FAST]
    line = _error(argv, capsys)
    assert "--agent-option 'gian'" in line and "(did you mean 'gain'?)" in line
    assert all(option in line for option in ORACLE_OPTIONS)
    assert not out.exists()


def test_a_misspelt_option_of_a_sweep_grid_gets_the_same_line(tmp_path, capsys):
    argv = ["sweep", "--agent", "oracle", "--grid", "gian=0.3,0.5", "--out", str(tmp_path / "sweep")]
    line = _error(argv, capsys)
    assert "--grid 'gian'" in line and "(did you mean 'gain'?)" in line
    assert all(option in line for option in ORACLE_OPTIONS)
    fixed = ["sweep", "--agent", "oracle", "--grid", "gain=0.3,0.5", "--agent-option", "dampin=3"]
    line = _error([*fixed, "--out", str(tmp_path / "sweep")], capsys)
    assert "--agent-option 'dampin'" in line and "(did you mean 'damping'?)" in line


def test_agents_options_prints_each_option_with_type_and_default(capsys):
    assert main(["agents", "--options", "oracle"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("oracle: 6 options")
    assert [line.strip() for line in lines[1:4]] == [
        "gain: float = 0.7",
        "damping: float = 25.0",
        "align_gain: float = 0.3",
    ]
    assert main(["agents", "--options", "random"]) == 0
    assert "seed: int = 0" in capsys.readouterr().out


def test_a_presets_options_show_the_presets_values_as_defaults(capsys):
    assert main(["agents", "--options", "aif"]) == 0
    tuned = capsys.readouterr().out
    assert main(["agents", "--options", "aif-paper"]) == 0
    paper = capsys.readouterr().out
    assert "ext_solver: str = 'gauss_newton'" in tuned and "ext_solver: str = 'jacobi'" in paper
    assert "lambda_int: float" in tuned


def test_agents_options_of_an_unknown_agent_is_one_line_with_a_suggestion(capsys):
    assert "(did you mean 'oracle'?)" in _error(["agents", "--options", "oracel"], capsys)


@pytest.mark.parametrize(
    ("argv", "abbreviation"),
    [
        (["evaluate", "--agent", "random", "--tri", "2"], "--tri"),
        (["demo", "--tri", "2"], "--tri"),
        (["video", "--agent", "random", "--condition", "static", "--out", "v.gif", "--ever", "2"], "--ever"),
        (["sweep", "--agent", "oracle", "--grid", "gain=1,2", "--out", "s", "--sampl", "3"], "--sampl"),
        (["train", "--timestep", "64"], "--timestep"),
        (["tune-rl", "--sampl", "3"], "--sampl"),
        (["compare", "somewhere", "--forc"], "--forc"),
    ],
)
def test_no_option_is_abbreviated(argv, abbreviation, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert all(not parser.allow_abbrev for parser in _subparsers().values())
    assert f"unrecognized arguments: {abbreviation}" in _error(argv, capsys)
    assert not any(tmp_path.iterdir())


def test_trial_is_not_read_as_trials(tmp_path, capsys):
    out = tmp_path / "run"
    line = _error(["evaluate", "--agent", "random", "--trial", "3", "--out", str(out)], capsys)
    assert "unrecognized arguments: --trial 3 (did you mean '--trials'?)" in line
    assert "see toolreach evaluate --help" in line and not out.exists()


def test_a_misspelt_option_gets_the_closest_one(capsys):
    line = _error(["evaluate", "--agent", "random", "--trails", "3"], capsys)
    assert "(did you mean '--trials'?)" in line
    line = _error(
        ["video", "--agent", "random", "--condition", "static", "--out", "x.gif", "--evry", "2"], capsys
    )
    assert "(did you mean '--every'?)" in line


@pytest.mark.parametrize(
    ("argv", "suggestion", "listed"),
    [
        (["evaluate", "--agent", "oracel"], "'oracle'", "aif, aif-paper, oracle"),
        (["evaluate", "--agent", "oracle", "--conditions", "statc"], "'static'", "moving_tool"),
        (["evaluate", "--agent", "oracle", "--backend", "ry"], "'ray'", "local, ray"),
        (
            ["evaluate", "--agent", "oracle", "--env", "vison_noise_std=1"],
            "'vision_noise_std'",
            "tool_length",
        ),
        (
            ["video", "--agent", "oracle", "--condition", "moving_bal", "--out", "v.gif"],
            "'moving_ball'",
            "static",
        ),
        (["train", "--algo", "ppoo"], "'ppo'", "ppo, sac"),
        (["tune-rl", "--algo", "sak"], "'sac'", "ppo, sac"),
        (["evalute"], "'evaluate'", "compare"),
    ],
)
def test_a_misspelt_value_gets_the_closest_and_the_valid_ones(
    argv, suggestion, listed, capsys, tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    line = _error(argv, capsys)
    assert f"(did you mean {suggestion}?)" in line and listed in line


def _help_defaults() -> list[tuple[str, argparse.Action, str]]:
    """(command, action, the text its help quotes as default) for every option that quotes one."""
    found = []
    for name, parser in _subparsers().items():
        for action in parser._actions:
            for match in re.finditer(r"\bdefault:? ([^,;)]+)", action.help or ""):
                found.append((name, action, match.group(1).strip()))
    return found


def test_every_default_quoted_in_help_is_the_parsers_default():
    checked = 0
    for name, action, quoted in _help_defaults():
        where = f"toolreach {name} {'/'.join(action.option_strings)}: help says default {quoted!r}"
        if action.nargs == 0:
            continue  # a flag: its help describes what happens without it
        if action.default is None:
            # a default computed elsewhere: the help must describe it, not quote a value
            assert not re.fullmatch(r"-?\d+(\.\d+)?", quoted), f"{where}, the parser's is None"
            continue
        default = action.default
        shown = " ".join(map(str, default)) if isinstance(default, list | tuple) else str(default)
        assert quoted == shown, f"{where}, the parser's is {shown!r}"
        checked += 1
    assert checked >= 20  # the scan found the options (a change of wording would empty it)


def test_sweep_help_quotes_its_own_seed_default():
    sweep = _subparsers()["sweep"]
    (seed,) = [a for a in sweep._actions if "--seed" in a.option_strings]
    assert seed.default == 100 and "(default 100)" in (seed.help or "")


def test_agent_help_lists_every_registered_agent():
    names = list(registered_agents())
    for command in ("evaluate", "demo", "video", "sweep"):
        (agent,) = [a for a in _subparsers()[command]._actions if "--agent" in a.option_strings]
        assert all(name in (agent.help or "") for name in names), command


def _two_runs_of(agent: str, tmp_path: Path) -> list[Path]:
    runs = []
    for seed in ("0", "1"):
        out = tmp_path / f"{agent}-seed{seed}"
        assert main(["evaluate", "--agent", agent, "--out", str(out), "--seed", seed, *FAST]) == 0
        runs.append(out)
    return runs


def test_compare_labels_two_runs_of_one_agent_by_their_directories(tmp_path, capsys):
    runs = _two_runs_of("random", tmp_path)
    capsys.readouterr()
    assert main(["compare", *map(str, runs), "--out", str(tmp_path / "cmp")]) == 0
    out = capsys.readouterr().out
    assert "| random-seed0 |" in out and "| random-seed1 |" in out
    assert "### random-seed0" in out and "(random)" not in out


def test_compare_refuses_to_overwrite_its_outputs_without_force(tmp_path, capsys):
    runs = _two_runs_of("random", tmp_path)
    prefix = tmp_path / "cmp"
    assert main(["compare", *map(str, runs), "--out", str(prefix)]) == 0
    first = (tmp_path / "cmp.md").read_bytes()
    (tmp_path / "cmp.md").write_text("my notes")
    capsys.readouterr()
    line = _error(["compare", str(runs[0]), "--out", str(prefix)], capsys)
    assert "cmp.md and" in line and "already exist" in line and "--force" in line
    assert (tmp_path / "cmp.md").read_text() == "my notes"
    assert main(["compare", *map(str, runs), "--out", str(prefix), "--force"]) == 0
    assert (tmp_path / "cmp.md").read_bytes() == first


def test_train_into_a_used_directory_answers_in_the_commands_words(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "used"
    out.mkdir()
    (out / "notes.txt").write_text("someone's")
    line = _error(["train", "--out", str(out), "--timesteps", "64", "--no-progress"], capsys)
    assert f"--out {out} already holds files" in line and "pass --resume" in line
    assert "resume=True" not in line and "out_dir" not in line
    assert (out / "notes.txt").read_text() == "someone's"


def test_a_per_speed_cell_without_spread_shows_the_value_alone():
    record = {
        "condition": "static",
        "trial": 0,
        "speed": 0.0,
        "success": True,
        "time": 44,
        "error": 2.0,
        "picked": True,
    }
    records = [record, {**record, "trial": 1, "success": False, "time": None, "error": 9.0}]
    table = summary_markdown(summarize(records), by_speed=True)
    assert "| 44 |" in table and "44 [44, 44]" not in table
    assert "50.0 [" in table  # a real interval is still shown


def _make_dry_run(directory: Path, target: str) -> str:
    done = subprocess.run(["make", "-n", target], cwd=directory, capture_output=True, text=True, check=True)
    return done.stdout


@pytest.mark.skipif(shutil.which("make") is None, reason="needs make")
def test_make_demo_installs_the_package_alone_and_make_test_every_extra(tmp_path):
    for name in ("Makefile", "pyproject.toml"):
        shutil.copy(ROOT / name, tmp_path / name)
    demo = _make_dry_run(tmp_path, "demo")
    installs = [line for line in demo.splitlines() if "pip install" in line and "--upgrade pip" not in line]
    assert installs and all("[" not in line and "torch" not in line for line in installs), demo
    full = _make_dry_run(tmp_path, "test")
    assert full.index('"torch==') < full.index('-e ".[rl,dev,docs,ray,data,sbx]"'), full
    # after `make demo` (its stamp made), `make test` still installs every extra
    (tmp_path / ".venv" / "bin").mkdir(parents=True)
    (tmp_path / ".venv" / "bin" / "python").touch()
    stamp = tmp_path / ".venv" / ".installed-core"
    stamp.touch()
    os.utime(stamp, (os.path.getmtime(tmp_path / "pyproject.toml") + 5,) * 2)
    assert "pip install" not in _make_dry_run(tmp_path, "demo")
    assert '-e ".[rl,dev,docs,ray,data,sbx]"' in _make_dry_run(tmp_path, "test")

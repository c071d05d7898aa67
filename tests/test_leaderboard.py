"""`toolreach leaderboard`: validated runs become rows; tampered, incomplete and other-protocol runs are refused."""

from __future__ import annotations

import json
import os
import shlex
import shutil
import zipfile
from pathlib import Path

import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from toolreach_env.benchmark import leaderboard  # noqa: E402
from toolreach_env.benchmark.cli import main  # noqa: E402
from toolreach_env.benchmark.errors import RunError  # noqa: E402
from toolreach_env.benchmark.protocol import ProtocolConfig  # noqa: E402
from toolreach_env.benchmark.provenance import file_sha256  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SMALL = ProtocolConfig(n_trials=3, n_steps=60)
"""The declared protocol of these tests: the real one (150 trials x 3000 steps) takes minutes."""


def _evaluate(out: Path, trials: int = SMALL.n_trials) -> Path:
    argv = ["evaluate", "--agent", "oracle", "--trials", str(trials), "--steps", str(SMALL.n_steps)]
    assert main([*argv, "--workers", "1", "--no-progress", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def made(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("runs")
    return {"complete": _evaluate(base / "oracle"), "two_trials": _evaluate(base / "oracle-2", trials=2)}


@pytest.fixture
def run(made: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A copy of the complete run (tests edit it), with the small protocol declared."""
    monkeypatch.setattr(leaderboard, "DECLARED_PROTOCOL", SMALL)
    monkeypatch.chdir(tmp_path)
    return Path(shutil.copytree(made["complete"], tmp_path / "runs" / "oracle"))


def _rows(board: Path) -> list[dict]:
    return json.loads(board.read_text())["rows"]


def _lines(path: Path) -> list[str]:
    return path.read_text().splitlines(keepends=True)


def _one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("toolreach: error: leaderboard: cannot add"), err
    return err[0]


def test_a_complete_run_is_added_and_printed(
    run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    board = tmp_path / "board.json"
    assert main(["leaderboard", "--board", str(board), "add", str(run)]) == 0
    assert main(["leaderboard", "--board", str(board)]) == 0
    out = capsys.readouterr().out
    assert "added oracle (runs/oracle, seed 0)" in out
    assert out.count("| oracle | 0 | none | 3 |") == 3  # one line per condition's table
    assert board.with_suffix(".md").read_text() in out
    (row,) = _rows(board)
    summary = json.loads((run / "summary.json").read_text())["summary"]
    for condition, stats in row["conditions"].items():
        assert stats == summary[condition]["overall"]
        assert stats["accuracy_ci"][0] <= stats["accuracy"] <= stats["accuracy_ci"][1]
    assert row["training"] == "none" and row["seeds"] == [0] and row["run"] == "runs/oracle"
    assert row["code_digest_scheme"] == "ast-imports-1" and row["protocol"]["n_trials"] == 3
    assert (
        row["env"]["ids"]["moving_tool"] == "toolreach/ToolReachMovingTool-v0"
        and row["env"]["version"] == "v0"
    )
    assert "reconstructed" in row["command_source"]


def test_the_rows_command_remakes_the_run(run: Path, tmp_path: Path) -> None:
    board = tmp_path / "board.json"
    leaderboard.add_runs(board, [run])
    words = shlex.split(_rows(board)[0]["command"])
    assert words[:2] == ["toolreach", "evaluate"] and words[-2:] == ["--out", "runs/oracle"]
    assert main([*words[1:-2], "--workers", "1", "--no-progress", "--out", "again"]) == 0
    assert (tmp_path / "again" / "trials.jsonl").read_text() == (run / "trials.jsonl").read_text()
    assert json.loads((tmp_path / "again" / "config.json").read_text()) == json.loads(
        (run / "config.json").read_text()
    )


def _edit_first_record(run: Path, key: str, value: object) -> None:
    lines = _lines(run / "trials.jsonl")
    record = json.loads(lines[0])
    record[key] = value(record[key]) if callable(value) else value
    lines[0] = json.dumps(record) + "\n"
    (run / "trials.jsonl").write_text("".join(lines))


def _edit_a_value(run: Path) -> None:
    """A plausible edit: the record stays valid, the run's results do not."""
    _edit_first_record(run, "error", lambda error: error + 1.0)


def _break_a_record(run: Path) -> None:
    _edit_first_record(run, "success", "no")


def _delete_a_line(run: Path) -> None:
    (run / "trials.jsonl").write_text("".join(_lines(run / "trials.jsonl")[1:]))


def _interrupt(run: Path) -> None:
    """What a run killed before its last batch leaves: fewer records, no summary."""
    _delete_a_line(run)
    for name in ("summary.json", "summary.md", "scores.png"):
        (run / name).unlink()


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (_edit_a_value, "tampered: the records of trials.jsonl do not give its summary.json"),
        (_break_a_record, "tampered or damaged:"),
        (_delete_a_line, "tampered: trials.jsonl holds 8 trials, its summary.json counts 9"),
        (
            _interrupt,
            "the run is incomplete (8 of 9 trials, no summary.json); finish it with `toolreach evaluate",
        ),
    ],
)
def test_a_tampered_or_incomplete_run_is_refused_with_one_line(
    damage, message: str, run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    damage(run)
    board = tmp_path / "board.json"
    assert main(["leaderboard", "--board", str(board), "add", str(run)]) == 2
    assert message in _one_error_line(capsys)
    assert not board.exists()


def test_a_run_of_another_protocol_is_refused_naming_what_differs(
    made: dict[str, Path], run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    board = tmp_path / "board.json"
    assert main(["leaderboard", "--board", str(board), "add", str(made["two_trials"])]) == 2
    assert "not the declared protocol (n_trials is 2, not 3)" in _one_error_line(capsys)
    assert not board.exists()


def test_a_refused_run_leaves_the_board_as_it_was(
    made: dict[str, Path], run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    board = tmp_path / "board.json"
    leaderboard.add_runs(board, [run])
    before = board.read_bytes(), board.with_suffix(".md").read_bytes()
    assert main(["leaderboard", "--board", str(board), "add", str(run), str(made["two_trials"])]) == 2
    _one_error_line(capsys)
    assert (board.read_bytes(), board.with_suffix(".md").read_bytes()) == before


def test_adding_the_same_run_twice_replaces_its_row(run: Path, tmp_path: Path) -> None:
    board = tmp_path / "board.json"
    leaderboard.add_runs(board, [run])
    leaderboard.add_runs(board, [run])
    assert len(_rows(board)) == 1
    moved = Path(shutil.copytree(run, tmp_path / "elsewhere"))
    leaderboard.add_runs(board, [moved])
    (row,) = _rows(board)
    assert row["run"] == "elsewhere"
    assert board.with_suffix(".md").read_text().count("| oracle | 0 | none |") == 3


def _set_code(run: Path, code: dict) -> None:
    """Edit the code digests of the run consistently (config.json and summary.json)."""
    for name in ("config.json", "summary.json"):
        data = json.loads((run / name).read_text())
        (data["config"] if name == "summary.json" else data)["code"] = code
        (run / name).write_text(json.dumps(data))


def test_code_digests_of_other_code_are_refused(run: Path, tmp_path: Path) -> None:
    code = json.loads((run / "config.json").read_text())["code"]
    path = next(p for p in code["modules"] if p.endswith("env.py"))
    _set_code(run, {**code, "modules": {**code["modules"], path: "0" * 64}})
    with pytest.raises(RunError, match=f"not those of the code installed here.*{path}"):
        leaderboard.add_runs(tmp_path / "board.json", [run])


def test_old_digests_are_added_only_when_allowed_and_marked(run: Path, tmp_path: Path) -> None:
    code = json.loads((run / "config.json").read_text())["code"]
    _set_code(run, {"env": code["env"], "agent": code["agent"]})
    board = tmp_path / "board.json"
    with pytest.raises(RunError, match="--allow-old-digests"):
        leaderboard.add_runs(board, [run])
    leaderboard.add_runs(board, [run], allow_old_digests=True)
    assert _rows(board)[0]["code_digest_scheme"] == "old"
    assert "(code digest scheme: old)" in board.with_suffix(".md").read_text()


def _model_folder(folder: Path) -> Path:
    """A trained model's folder as `toolreach train` leaves it (a stable-baselines3 archive)."""
    folder.mkdir(parents=True)
    with zipfile.ZipFile(folder / "model.zip", "w") as archive:
        archive.writestr("data", json.dumps({"_n_updates": 4880, "num_timesteps": 100352, "seed": 3}))
    (folder / "train_state.json").write_text(json.dumps({"num_timesteps": 100352, "budget": 100000}))
    (folder / "config.yaml").write_text(
        "algo: ppo\nseed: 3\nhyperparams:\n  n_envs: 32\ncommand: toolreach train --algo ppo --seed 3\n  --out m\n"
    )
    return folder / "model.zip"


def test_the_training_budget_comes_from_the_models_training_files(tmp_path: Path) -> None:
    model = _model_folder(tmp_path / "models" / "ppo" / "seed3")
    config = {"agent_options": {"model": "/elsewhere/model.zip"}, "model_sha256": file_sha256(model)}
    budget = leaderboard.training_budget(config, tmp_path / "models")
    assert budget == {
        "model": str(model),
        "model_sha256": file_sha256(model),
        "env_steps": 100352,
        "budget": 100000,
        "updates": 4880,
        "seed": 3,
        "algo": "ppo",
        "command": "toolreach train --algo ppo --seed 3 --out m",
    }
    with pytest.raises(RunError, match="not found with the sha256 stored in the run"):
        leaderboard.training_budget({**config, "model_sha256": "0" * 64}, tmp_path / "models")
    assert leaderboard.training_budget({"agent_options": {}}) == "none"


def _documented_command() -> list[str]:
    doc = leaderboard.__doc__ or ""
    block = doc.split("are made, from the repository's root, by::", 1)[1].split("\n\n")[1]
    return shlex.split(" ".join(line.strip() for line in block.splitlines()))


def test_the_committed_leaderboard_is_what_the_documented_command_makes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    words = _documented_command()
    assert words[:3] == ["toolreach", "leaderboard", "add"]
    monkeypatch.chdir(ROOT)
    board = tmp_path / "leaderboard.json"
    assert main(["leaderboard", "--board", str(board), *words[2:]]) == 0
    assert json.loads(board.read_text()) == json.loads((ROOT / "results" / "leaderboard.json").read_text())
    assert board.with_suffix(".md").read_text() == (ROOT / "results" / "leaderboard.md").read_text()
    agents = {
        json.loads((d / "config.json").read_text())["agent"]
        for d in (ROOT / "results/comparison/runs").iterdir()
    }
    assert agents == {row["agent"] for row in _rows(board)}


@pytest.mark.parametrize("command", [["leaderboard"], ["leaderboard", "add"]])
def test_the_leaderboard_commands_have_help(command: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        main([*command, "--help"])
    assert exit_.value.code == 0 and "150 trials x 3000 steps" in " ".join(capsys.readouterr().out.split())


def test_a_directory_that_is_no_run_is_refused_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["leaderboard", "--board", str(tmp_path / "b.json"), "add", str(tmp_path)]) == 2
    assert "not a run directory (no config.json)" in _one_error_line(capsys)


@pytest.mark.parametrize("walls, version", [(None, "v0"), (False, "v0"), (True, "v1")])
def test_a_row_names_the_ids_of_the_world_its_run_played(walls: bool | None, version: str) -> None:
    """A run with ``--env held_tool_walls=true`` played the -v1 world; one without it the -v0 one."""
    env_kwargs = {} if walls is None else {"held_tool_walls": walls}
    config = {
        "env": "toolreach_env.env:ToolReachEnv",
        "protocol": {"conditions": ["static", "moving_both"], "env_kwargs": env_kwargs},
    }
    assert leaderboard.env_ids(config) == {
        "static": f"toolreach/ToolReachStatic-{version}",
        "moving_both": f"toolreach/ToolReachMovingBoth-{version}",
    }

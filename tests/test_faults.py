"""Fault injection: results are never lost, duplicated or silently wrong, and a run that cannot
go on says why in one ``toolreach: error:`` line.

Each defect of the hostile review has a test here named after the behaviour it guards; the
rest of the file kills ``toolreach evaluate`` at every stage, fills and write-protects its
disk (small tmpfs mounts, when this process may mount them), runs it concurrently and
corrupts its files.
"""

from __future__ import annotations

import contextlib
import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from toolreach_env.benchmark.cli import main  # noqa: E402
from toolreach_env.benchmark.rundir import load_records  # noqa: E402
from toolreach_env.benchmark.runner import RunConfig, usable_cores  # noqa: E402
from toolreach_env.env import ToolReachEnv  # noqa: E402

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent
ENV = {**os.environ, "SDL_VIDEODRIVER": "dummy", "PYTHONPATH": str(REPO)}
SMALL = ["--conditions", "static", "moving_ball", "--trials", "6", "--steps", "40", "--no-progress"]
"""12 trials, in batches of 2 (6 batches) when run with --batch-size 2."""
ORACLE_SMALL = ["evaluate", "--agent", "oracle", "--workers", "1", "--batch-size", "2", *SMALL]
"""The oracle on SMALL in one process, 6 batches: the run the fault tests interrupt (add --out)."""


def _cli(*args: str, timeout: float = 120, stage: str | None = None, **kwargs) -> subprocess.CompletedProcess:
    command = (
        [sys.executable, str(TESTS / "fault_tools.py"), stage]
        if stage
        else [sys.executable, "-m", "toolreach_env.cli"]
    )
    return subprocess.run(
        [*command, *args], cwd=TESTS, env=ENV, capture_output=True, text=True, timeout=timeout, **kwargs
    )


def _error_line(proc: subprocess.CompletedProcess) -> str:
    """The single stderr line of a run that could not go on (exit code 2, no traceback)."""
    lines = [line for line in proc.stderr.strip().splitlines() if not line.startswith("toolreach: note:")]
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and lines[0].startswith("toolreach: error: "), proc.stderr
    return lines[0]


def _exit_code(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code)


def _in_process_error(argv: list[str], capsys) -> str:
    assert _exit_code(argv) == 2
    err = [
        line
        for line in capsys.readouterr().err.strip().splitlines()
        if not line.startswith("toolreach: note:")
    ]
    assert len(err) == 1 and err[0].startswith("toolreach: error: "), err
    return err[0]


def _keys(records):
    return [(r["condition"], r["trial"]) for r in records]


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """An uninterrupted oracle run of SMALL: what every interrupted-and-resumed run must equal."""
    out = tmp_path_factory.mktemp("reference") / "run"
    assert main([*ORACLE_SMALL, "--out", str(out)]) == 0
    return out


def _assert_same_run(out: Path, reference: Path) -> None:
    records = load_records(out / "trials.jsonl")
    assert len(records) == 12 and len(set(_keys(records))) == 12, "a trial is missing or twice"
    expected = {(r["condition"], r["trial"]): r for r in load_records(reference / "trials.jsonl")}
    assert {(r["condition"], r["trial"]): r for r in records} == expected
    summary = json.loads((out / "summary.json").read_text())
    assert summary == json.loads((reference / "summary.json").read_text())
    assert not list(out.glob(".*.tmp-*")), "a temporary file was left behind"


# --------------------------------------------------------------------------- defect 1


def test_concurrent_resumes_on_one_directory_write_every_trial_once(tmp_path):
    out = tmp_path / "run"
    args = "evaluate --agent fault_tools:make_slow_start_policy --conditions static --trials 3".split()
    args += [
        "--steps",
        "30",
        "--batch-size",
        "3",
        "--workers",
        "1",
        "--no-progress",
        "--out",
        str(out),
        "--resume",
    ]
    command = [sys.executable, "-m", "toolreach_env.cli", *args]
    first = subprocess.Popen(
        command, cwd=TESTS, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    time.sleep(1.0)
    second = subprocess.Popen(
        command, cwd=TESTS, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    results = [(p.wait(timeout=120), p.communicate()[1]) for p in (first, second)]
    lines = (out / "trials.jsonl").read_bytes().splitlines()
    assert len(lines) == 3, f"{len(lines)} lines for 3 trials"
    assert len(set(_keys(load_records(out / "trials.jsonl")))) == 3
    for code, err in results:
        assert code == 0 or (
            code == 2 and "another run is using" in err and len(err.strip().splitlines()) == 1
        ), err


# --------------------------------------------------------------------------- defect 3


def _two_runs(tmp_path: Path) -> tuple[Path, Path]:
    runs = []
    for agent in ("random", "oracle"):
        out = tmp_path / agent
        assert main(["evaluate", "--agent", agent, "--out", str(out), "--workers", "1", *SMALL]) == 0
        runs.append(out)
    return runs[0], runs[1]


def test_compare_refuses_a_run_with_a_trial_stored_twice(tmp_path, capsys):
    random_run, oracle_run = _two_runs(tmp_path)
    path = random_run / "trials.jsonl"
    lines = path.read_bytes().splitlines(keepends=True)
    path.write_bytes(b"".join(lines) + lines[3])
    capsys.readouterr()
    message = _in_process_error(
        ["compare", str(random_run), str(oracle_run), "--out", str(tmp_path / "cmp")], capsys
    )
    assert "twice" in message and "lines 4 and 13" in message and "sed -i '13d'" in message
    assert not (tmp_path / "cmp.md").exists()


def test_compare_marks_an_incomplete_run_and_warns(tmp_path, capsys):
    random_run, oracle_run = _two_runs(tmp_path)
    path = random_run / "trials.jsonl"
    path.write_bytes(b"".join(path.read_bytes().splitlines(keepends=True)[:7]))
    capsys.readouterr()
    assert main(["compare", str(random_run), str(oracle_run), "--out", str(tmp_path / "cmp")]) == 0
    captured = capsys.readouterr()
    assert "incomplete (7 of 12 trials)" in captured.err
    assert "random [incomplete: 7/12 trials]" in captured.out
    assert "| oracle |" in captured.out


@pytest.mark.parametrize("line", [b"[1, 2]\n", b"3\n", b'"text"\n', b'{"condition": "static"}\n'])
def test_compare_refuses_a_line_that_is_valid_json_but_no_trial_record(tmp_path, capsys, line):
    random_run, oracle_run = _two_runs(tmp_path)
    path = random_run / "trials.jsonl"
    lines = path.read_bytes().splitlines(keepends=True)
    path.write_bytes(lines[0] + line + b"".join(lines[1:]))
    capsys.readouterr()
    message = _in_process_error(["compare", str(random_run), str(oracle_run)], capsys)
    assert "line 2" in message and "damaged" in message


def test_compare_and_figures_refuse_a_truncated_config_in_one_line(tmp_path, capsys):
    random_run, oracle_run = _two_runs(tmp_path)
    config = random_run / "config.json"
    config.write_bytes(config.read_bytes()[:100])
    capsys.readouterr()
    assert "config.json is damaged" in _in_process_error(
        ["compare", str(random_run), str(oracle_run)], capsys
    )
    argv = ["figures", str(random_run), "--only", "e", "--out", str(tmp_path / "figs")]
    assert "config.json is damaged" in _in_process_error(argv, capsys)


# --------------------------------------------------------------------------- defect 5


@pytest.mark.parametrize(
    ("env", "conditions"),
    [
        (["tool_length=90000", "arena_size=100000"], ["static"]),
        (["link_lengths=[30,30,30,30]", "tool_length=2000", "arena_size=2120"], ["moving_tool"]),
    ],
)
def test_geometries_without_room_for_a_start_layout_are_refused_at_once(tmp_path, env, conditions):
    args = ["evaluate", "--agent", "oracle", "--conditions", *conditions, "--trials", "2", "--steps", "5"]
    args += ["--workers", "1", "--no-progress", "--out", str(tmp_path / "run")]
    for item in env:
        args += ["--env", item]
    assert "is invalid" in _error_line(_cli(*args, timeout=60))
    assert not (tmp_path / "run").exists()


def test_the_start_sampler_gives_up_instead_of_looping_forever():
    code = (
        "import numpy as np\n"
        "from toolreach_env.layout import sample_start\n"
        "try:\n"
        "    sample_start(np.random.default_rng(0), condition='static', start_angles=np.zeros(4),"
        " link_lengths=np.full(4, 125.0), tool_length=90000.0, ball_radius=24.0, arena_size=100000.0)\n"
        "except ValueError as exc:\n"
        "    print(exc)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, env=ENV, capture_output=True, text=True, timeout=60
    )
    assert "no start position for the tool" in done.stdout, done.stderr


def test_every_accepted_geometry_lays_out_its_trials():
    """The smallest arm, a long tool and the smallest arena the env accepts still lay out quickly."""
    from toolreach_env.benchmark.protocol import ProtocolConfig, make_trials

    for env in (
        {"link_lengths": (28, 28, 28, 28), "tool_length": 3000.0, "arena_size": 6224.0},
        {"link_lengths": (28, 28, 28, 28), "tool_length": 1.0, "arena_size": 226.0},
    ):
        ToolReachEnv(**env).close()
        protocol = ProtocolConfig.create(
            env, conditions=("static", "moving_tool", "moving_both"), n_trials=200
        )
        assert len(make_trials(protocol)) == 600


def test_a_billion_trials_is_refused_in_one_line_at_once():
    message = _error_line(
        _cli("evaluate", "--agent", "oracle", "--trials", "1000000000", "--no-progress", timeout=30)
    )
    assert "--trials" in message and "100000" in message


# --------------------------------------------------------------------------- defect 6


def test_a_start_that_fails_before_any_trial_does_not_block_the_corrected_rerun(tmp_path, capsys):
    out = tmp_path / "run"
    base = "evaluate --agent aif --conditions static --trials 1 --steps 5 --workers 1".split()
    base += ["--no-progress", "--out", str(out)]
    assert "gain_evidence" in _in_process_error([*base, "--agent-option", "gain_evidence=abc"], capsys)
    assert not (out / "config.json").exists()
    assert main(base) == 0
    assert len(load_records(out / "trials.jsonl")) == 1


def test_an_empty_config_left_by_a_full_disk_does_not_block_a_directory_without_results(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "config.json").write_bytes(b"")
    assert main(["evaluate", "--agent", "random", "--out", str(out), "--workers", "1", *SMALL]) == 0
    assert json.loads((out / "config.json").read_text())["agent"] == "random"


# --------------------------------------------------------------------------- defect 7


@pytest.mark.parametrize(
    ("option", "name"),
    [
        ("gain_evidence=abc", "gain_evidence"),
        ("gain_evidence=NaN", "NaN"),
        ("n_iter=1.5", "n_iter"),
        ("horizon=2.5", "horizon"),
        ("intention_ff=1", "intention_ff"),
        ("no_such_field=1", "no_such_field"),
    ],
)
def test_ill_typed_agent_options_give_one_error_line(option, name, tmp_path, capsys):
    argv = "evaluate --agent aif --conditions static --trials 1 --steps 5 --workers 1".split()
    argv += ["--no-progress", "--out", str(tmp_path / "run"), "--agent-option", option]
    assert name in _in_process_error(argv, capsys)
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(
    ("argv", "name"),
    [
        (["--env", "link_lengths=[1,1,1,1]"], "link_lengths"),
        (["--steps", "1000000000"], "--steps"),
        (["--agent-option", "gain=abc"], "gain"),
    ],
)
def test_extreme_arguments_give_one_error_line(argv, name, tmp_path):
    base = "evaluate --agent oracle --trials 1 --steps 5 --workers 1 --no-progress".split()
    assert name in _error_line(_cli(*base, "--out", str(tmp_path / "run"), *argv, timeout=60))


def test_trace_onto_a_file_and_a_corrupt_trace_give_one_error_line(tmp_path, capsys):
    target = tmp_path / "a_file"
    target.write_text("x")
    argv = [
        "trace",
        "--condition",
        "static",
        "--steps",
        "5",
        "--trials",
        "1",
        "--no-progress",
        "--out",
        str(target),
    ]
    assert "is a file" in _in_process_error(argv, capsys)
    run_dir = tmp_path / "run"
    assert (
        main(
            [
                "trace",
                "--condition",
                "static",
                "--steps",
                "20",
                "--trials",
                "1",
                "--no-progress",
                "--out",
                str(run_dir),
            ]
        )
        == 0
    )
    (trace,) = (run_dir / "traces").glob("*.npz")
    trace.write_bytes(trace.read_bytes()[:200])
    capsys.readouterr()
    assert "cannot be read" in _in_process_error(
        ["figures", str(run_dir), "--only", "b", "--out", str(tmp_path / "f")], capsys
    )


def _children(pid: int) -> list[int]:
    found = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        with contextlib.suppress(OSError):
            found += [int(c) for c in (task / "children").read_text().split()]
    return found


def _worker_pids(pid: int) -> list[int]:
    workers = []
    for child in _children(pid):
        with contextlib.suppress(OSError):
            cmdline = Path(f"/proc/{child}/cmdline").read_bytes()
            if b"multiprocessing" in cmdline and b"resource_tracker" not in cmdline:
                workers.append(child)
    return workers


@pytest.mark.skipif(usable_cores() < 2, reason="needs 2 usable cores for 2 worker processes")
def test_a_killed_worker_stops_the_run_in_one_line_and_resume_completes_it(tmp_path, reference):
    out = tmp_path / "run"
    args = ["evaluate", "--agent", "oracle", "--out", str(out), "--workers", "2", "--batch-size", "2"]
    args += [a if a != "40" else "400" for a in SMALL]
    proc = subprocess.Popen(
        [sys.executable, "-m", "toolreach_env.cli", *args],
        cwd=TESTS,
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    workers: list[int] = []
    while time.monotonic() < deadline and len(workers) < 2:
        workers = _worker_pids(proc.pid)
        time.sleep(0.05)
    assert len(workers) == 2, "the workers did not start"
    while time.monotonic() < deadline and not (out / "trials.jsonl").exists():
        time.sleep(0.02)
    os.kill(workers[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=60)
    done = subprocess.CompletedProcess(proc.args, proc.returncode, "", err)
    assert "was killed by signal 9" in _error_line(done)
    assert 0 < len(load_records(out / "trials.jsonl")) < 12
    resumed = _cli(*args, "--resume")
    assert resumed.returncode == 0, resumed.stderr
    records = load_records(out / "trials.jsonl")
    assert len(records) == 12 and len(set(_keys(records))) == 12


# --------------------------------------------------------------------------- defect 8


def test_a_horizon_of_20_is_refused_before_any_memory_is_spent(tmp_path):
    limit = 3 * 2**30  # the old behaviour (3^20 policies) would need hundreds of GB

    def cap_memory() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    args = "evaluate --agent aif --conditions static --trials 1 --steps 5 --workers 1".split()
    args += ["--no-progress", "--out", str(tmp_path / "run"), "--agent-option", "horizon=20"]
    message = _error_line(_cli(*args, timeout=120, preexec_fn=cap_memory))
    assert "horizon=20" in message and "[1, 6]" in message


def test_workers_are_capped_at_the_usable_cores_with_a_note(tmp_path, capsys):
    assert RunConfig(agent="oracle", workers=450).n_workers() == usable_cores()
    argv = ["evaluate", "--agent", "oracle", "--out", str(tmp_path / "run"), "--workers", "450", *SMALL]
    assert main(argv) == 0
    assert f"{usable_cores()} worker processes instead of 450" in capsys.readouterr().err


# --------------------------------------------------------------------------- defect 9


@pytest.mark.parametrize("arena_size", [650.0, 1000.0, 1299.0])
def test_an_arena_narrower_than_twice_the_reach_is_refused(arena_size):
    with pytest.raises(ValueError, match=r"arena_size=.* is invalid: expected a float in \[1300, 100000\]"):
        ToolReachEnv(arena_size=arena_size)


def test_at_the_smallest_arena_the_stretched_arm_and_tool_stay_inside_the_observation_space():
    env = ToolReachEnv("static", arena_size=1300.0, start_angles=(0, 0, 0, 0))
    obs, _ = env.reset(seed=0, options={"tool_pos": np.array([490.0, 0.0]), "tool_angle": 0.0})
    for _ in range(400):  # the hand reaches the origin straight ahead, then the arm sweeps round
        obs, *_ = env.step(np.array([1.0, 0.0, 0.0, 0.0]))
        assert env.observation_space.contains(obs)
        assert np.all(np.abs(env.scene_state()["tool"]) <= 650.0 + 1e-6)
    env.close()


# --------------------------------------------------------------------------- defect 10


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"frame_skip": True}, "frame_skip"),
        ({"condition": "moving_tool", "tool_speed": True}, "tool_speed"),
        ({"vision_noise_std": "abc"}, "vision_noise_std"),
        ({"proprio_noise_std": float("nan")}, "proprio_noise_std"),
        ({"tool_length": True}, "tool_length"),
        ({"link_lengths": ("a", 1, 1, 1)}, "link_lengths"),
        ({"render_size": True}, "render_size"),
    ],
)
def test_loose_env_arguments_are_refused_naming_the_argument(kwargs, name):
    with pytest.raises(ValueError, match=rf"^{name}=.* is invalid"):
        ToolReachEnv(**kwargs)


@pytest.mark.parametrize(
    "key", ["tool_angle", "tool_direction", "ball_direction", "tool_pos", "start_angles"]
)
def test_ill_typed_reset_options_are_refused_naming_the_option(key):
    env = ToolReachEnv("moving_both")
    with pytest.raises(ValueError, match=rf"options\['{key}'\]='x' is invalid"):
        env.reset(seed=0, options={key: "x"})


def test_the_aif_agent_refuses_a_batch_of_zero():
    from aif_agent.agent import AIFAgent

    for size in (0, -1, True, 1.5):
        with pytest.raises(ValueError, match="batch_size=.* is invalid"):
            AIFAgent(batch_size=size)


def test_a_ppo_option_of_the_wrong_type_is_refused_naming_it(tmp_path, capsys):
    model = tmp_path / "model.zip"
    model.write_bytes(b"not read: the option is checked first")
    argv = ["evaluate", "--agent", "ppo", "--model", str(model), "--agent-option", "deterministic=abc"]
    argv += [
        "--trials",
        "1",
        "--steps",
        "5",
        "--workers",
        "1",
        "--no-progress",
        "--out",
        str(tmp_path / "run"),
    ]
    message = _in_process_error(argv, capsys)
    assert "deterministic='abc'" in message and "true or false" in message


# --------------------------------------------------------------------------- kill -9 at each stage


@pytest.mark.parametrize("stage", ["first-batch", "config", "mid-run", "torn-append", "summary"])
def test_kill_at_each_stage_then_resume_gives_the_uninterrupted_run(tmp_path, reference, stage):
    out = tmp_path / "run"
    args = ["evaluate", "--agent", "oracle", "--out", str(out), "--workers", "1", "--batch-size", "2", *SMALL]
    killed = _cli(*args, stage=stage)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    written = load_records(out / "trials.jsonl")
    assert len(set(_keys(written))) == len(written)
    expected_lines = {"first-batch": 0, "config": 0, "mid-run": 4, "torn-append": 2, "summary": 12}[stage]
    assert len(written) == expected_lines
    assert not (out / "summary.json").exists()
    if stage in ("first-batch", "config"):
        assert not (out / "config.json").exists(), "a configuration without results was left"
    resumed = _cli(*args, "--resume")
    assert resumed.returncode == 0, resumed.stderr
    _assert_same_run(out, reference)


def test_sigterm_while_resuming_keeps_every_trial(tmp_path, reference):
    out = tmp_path / "run"
    args = ["evaluate", "--agent", "oracle", "--out", str(out), "--workers", "1", "--batch-size", "2", *SMALL]
    assert _cli(*args, stage="mid-run").returncode == -signal.SIGKILL
    proc = subprocess.Popen(
        [sys.executable, "-m", "toolreach_env.cli", *args, "--resume"],
        cwd=TESTS,
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    path = out / "trials.jsonl"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(path.read_bytes().splitlines()) < 6:
        time.sleep(0.01)
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=60)
    written = load_records(path)
    assert len(set(_keys(written))) == len(written) >= 6
    assert _cli(*args, "--resume").returncode == 0
    _assert_same_run(out, reference)


# --------------------------------------------------------------------------- concurrent runs


def test_a_second_run_into_a_directory_in_use_is_refused_and_writes_nothing(tmp_path):
    out, hold = tmp_path / "run", tmp_path / "hold"
    hold.touch()
    held = ["evaluate", "--agent", "fault_tools:make_held_policy", "--agent-option", f"hold={hold}"]
    held += ["--out", str(out), "--workers", "1", "--batch-size", "2", *SMALL]
    first = subprocess.Popen(
        [sys.executable, "-m", "toolreach_env.cli", *held],
        cwd=TESTS,
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    started = Path(f"{hold}.started")
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not started.exists():
        time.sleep(0.02)
    try:
        assert started.exists(), "the first run did not start"
        other = ["evaluate", "--agent", "random", "--out", str(out), "--workers", "1", *SMALL]
        for argv in (other, [*other, "--resume"], [*held, "--resume"]):
            assert "another run is using" in _error_line(_cli(*argv))
    finally:
        hold.unlink()
    assert first.wait(timeout=120) == 0, first.stderr.read()
    records = load_records(out / "trials.jsonl")
    assert len(records) == 12 and len(set(_keys(records))) == 12
    assert json.loads((out / "config.json").read_text())["agent"] == "fault_tools:make_held_policy"


# --------------------------------------------------------------------------- corrupted files


def test_a_damaged_line_says_how_to_repair_and_the_repair_works(tmp_path, reference, capsys):
    out = tmp_path / "run"
    argv = ["evaluate", "--agent", "oracle", "--out", str(out), "--workers", "1", "--batch-size", "2", *SMALL]
    assert main(argv) == 0
    path = out / "trials.jsonl"
    lines = path.read_bytes().splitlines(keepends=True)
    path.write_bytes(b"".join(lines[:4]) + b"\x00\x00garbage\n" + b"".join(lines[5:]))
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    capsys.readouterr()
    message = _in_process_error([*argv, "--resume"], capsys)
    assert "line 5 is not valid JSON" in message and f"sed -i '5d' {path}" in message
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    subprocess.run(["sed", "-i", "5d", str(path)], check=True)
    assert main([*argv, "--resume"]) == 0
    _assert_same_run(out, reference)


def test_a_record_of_another_layout_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["evaluate", "--agent", "oracle", "--out", str(out), "--workers", "1", *SMALL]
    assert main(argv) == 0
    path = out / "trials.jsonl"
    records = load_records(path)
    records[2]["spec"]["tool_angle"] += 0.5
    path.write_text("".join(json.dumps(r) + "\n" for r in records[:-1]))
    capsys.readouterr()
    assert "laid out differently" in _in_process_error([*argv, "--resume"], capsys)


def test_a_damaged_config_beside_results_is_refused_with_the_way_out(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["evaluate", "--agent", "oracle", "--out", str(out), "--workers", "1", *SMALL]
    assert main(argv) == 0
    (out / "config.json").write_text('{"protocol": ')
    capsys.readouterr()
    message = _in_process_error([*argv, "--resume"], capsys)
    assert (
        "config.json is damaged" in message and "12 trial results" in message and "another --out" in message
    )


# --------------------------------------------------------------------------- full and read-only disks


@contextlib.contextmanager
def _tmpfs(path: Path, size: str):
    """A tmpfs of ``size`` at ``path``; skips the test if this process may not mount one."""
    path.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True
    )
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.decode().strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)


def test_a_full_disk_stops_the_run_in_one_line_keeps_whole_records_and_resume_completes(tmp_path, reference):
    with _tmpfs(tmp_path / "disk", "12k") as disk:
        out = disk / "run"
        args = [*ORACLE_SMALL, "--out", str(out)]
        message = _error_line(_cli(*args))
        assert "No space left on device" in message and "--resume" in message
        written = load_records(out / "trials.jsonl")
        assert 0 < len(written) < 12 and len(set(_keys(written))) == len(written)
        assert (out / "trials.jsonl").read_bytes().endswith(b"\n"), "a partial line was left"
        json.loads((out / "config.json").read_text())
        subprocess.run(["mount", "-o", "remount,size=4m", str(disk)], check=True)
        resumed = _cli(*args, "--resume")
        assert resumed.returncode == 0, resumed.stderr
        _assert_same_run(out, reference)


def test_a_full_disk_while_writing_the_summary_keeps_every_trial(tmp_path, reference):
    with _tmpfs(tmp_path / "disk", "40k") as disk:
        out = disk / "run"
        args = [*ORACLE_SMALL, "--out", str(out)]
        message = _error_line(_cli(*args))  # the records fit, the plot does not
        assert "No space left on device" in message and "every trial result is kept" in message
        assert len(load_records(out / "trials.jsonl")) == 12
        assert not (out / "summary.json").exists() and not list(out.glob(".*.tmp-*"))
        subprocess.run(["mount", "-o", "remount,size=4m", str(disk)], check=True)
        assert _cli(*args, "--resume").returncode == 0
        _assert_same_run(out, reference)


def test_a_read_only_disk_gives_one_error_line_and_leaves_results_untouched(tmp_path, reference):
    with _tmpfs(tmp_path / "disk", "4m") as disk:
        args = ["evaluate", "--agent", "oracle", "--workers", "1", "--batch-size", "2", *SMALL]
        partial = disk / "partial"
        assert _cli(*args, "--out", str(partial)).returncode == 0
        (partial / "summary.json").unlink()  # as a run stopped after 7 trials leaves it
        (partial / "trials.jsonl").write_bytes(
            b"".join((partial / "trials.jsonl").read_bytes().splitlines(True)[:7])
        )
        before = (partial / "trials.jsonl").read_bytes()
        subprocess.run(["mount", "-o", "remount,ro", str(disk)], check=True)
        assert "Read-only file system" in _error_line(_cli(*args, "--out", str(partial), "--resume"))
        assert "Read-only file system" in _error_line(_cli(*args, "--out", str(disk / "new")))
        assert (partial / "trials.jsonl").read_bytes() == before
        compare = _cli("compare", str(reference), "--out", str(disk / "cmp"))
        assert "Read-only file system" in _error_line(compare)

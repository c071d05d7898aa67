"""Fault injection, continued: nothing silently mixed into a run.

Each test is a probe of the red-team review of the harness (changed code between a kill and
``--resume``, a renamed running run, settings stored and ignored, ill-typed records, a batch
too large for the memory, figures of an incomplete run), named after the behaviour it guards.
"""

from __future__ import annotations

import json
import shutil
import textwrap
from pathlib import Path

import pytest

from toolreach_env.benchmark.errors import RunError
from toolreach_env.benchmark.protocol import ProtocolConfig
from toolreach_env.benchmark.rundir import TRIALS_FILE
from toolreach_env.benchmark.runner import RunConfig, run

REPO = Path(__file__).resolve().parents[1]
SMALL = ProtocolConfig(conditions=("static", "moving_ball"), n_trials=3, n_steps=40)
"""6 trials: 3 batches of 2."""


def _config(agent: str = "oracle", protocol: ProtocolConfig = SMALL, **kwargs) -> RunConfig:
    return RunConfig(agent=agent, protocol=protocol, workers=1, batch_size=2, progress=False, **kwargs)


def _cut(out: Path, keep: int) -> None:
    """Keep the first ``keep`` records of a run: what a kill after ``keep`` trials leaves."""
    path = out / TRIALS_FILE
    lines = path.read_bytes().splitlines(keepends=True)
    path.write_bytes(b"".join(lines[:keep]))


# --------------------------------------------------------------------------- item 1: provenance

_FACTORY = '''
"""A policy that holds still, with a helper module of its own."""
from fault_tools import ZeroPolicy

from {package}.helper import scale


def make_policy(batch_size, env_kwargs):
    return ZeroPolicy(batch_size) if scale else None
'''


def _agent_package(root: Path, name: str, namespace: bool = False) -> Path:
    """A package ``name`` under ``root`` whose factory imports ``name.helper``; returns the helper."""
    package = root / name
    package.mkdir()
    if not namespace:
        (package / "__init__.py").write_text("")
    (package / "factory.py").write_text(textwrap.dedent(_FACTORY.format(package=name)))
    helper = package / "helper.py"
    helper.write_text('"""Scale of the actions."""\nscale = 1.0\n')
    return helper


@pytest.mark.parametrize("namespace", [False, True], ids=["package", "namespace-package"])
def test_an_edit_of_a_module_the_agent_imports_between_kill_and_resume_is_refused_naming_it(
    tmp_path, monkeypatch, namespace
):
    name = f"probe_agent_edit_{int(namespace)}"
    monkeypatch.syspath_prepend(str(tmp_path))
    helper = _agent_package(tmp_path, name, namespace)
    out = tmp_path / "run"
    run(_config(f"{name}.factory:make_policy"), out)
    _cut(out, 2)
    helper.write_text('"""Scale of the actions."""\nscale = 0.5\n')
    with pytest.raises(RunError, match=rf"{name}/helper\.py, changed since the run started"):
        run(_config(f"{name}.factory:make_policy"), out, resume=True)


def test_a_comment_or_docstring_edit_does_not_strand_a_run(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    helper = _agent_package(tmp_path, "probe_agent_doc")
    out = tmp_path / "run"
    first = run(_config("probe_agent_doc.factory:make_policy"), out)
    _cut(out, 2)
    helper.write_text('"""How much the actions are scaled."""\n\n# one\nscale = 1.0  # unchanged\n')
    resumed = run(_config("probe_agent_doc.factory:make_policy"), out, resume=True)
    assert resumed.new_trials == 4 and resumed.records == first.records


def test_the_loop_helpers_and_the_agents_own_imports_are_in_the_code_digest():
    from toolreach_env.benchmark.provenance import module_digests

    config = _config("oracle")
    modules = config.fingerprint()["code"]["modules"]
    # the episode loop calls stack_observations of policy.py, the oracle its scale_to_action
    assert "toolreach_env/benchmark/policy.py" in module_digests(["toolreach_env.benchmark.episode"])
    assert "toolreach_env/benchmark/policy.py" in module_digests(["baselines.oracle"])
    assert {"toolreach_env/benchmark/policy.py", "toolreach_env/vector.py", "baselines/oracle.py"} <= set(
        modules
    )


def test_an_edit_of_the_loop_helpers_between_kill_and_resume_is_refused_naming_the_file(tmp_path):
    # a copy of the code, edited as a user would between a kill and --resume
    import subprocess
    import sys

    code = tmp_path / "code"
    for package in ("toolreach_env", "aif_agent", "baselines"):
        shutil.copytree(REPO / package, code / package, ignore=shutil.ignore_patterns("__pycache__"))
    out = tmp_path / "run"
    argv = [sys.executable, "-m", "toolreach_env.cli", "evaluate", "--agent", "oracle", "--workers", "1"]
    argv += ["--conditions", "static", "--trials", "4", "--steps", "30", "--batch-size", "2"]
    argv += ["--no-progress", "--out", str(out)]
    env = {"PYTHONPATH": str(code), "SDL_VIDEODRIVER": "dummy", "PATH": "/usr/bin:/bin"}
    assert subprocess.run(argv, env=env, cwd=tmp_path, capture_output=True, timeout=120).returncode == 0
    _cut(out, 2)
    policy = code / "toolreach_env" / "benchmark" / "policy.py"
    policy.write_text(policy.read_text() + "\nEDITED = 1\n")
    resumed = subprocess.run(
        [*argv, "--resume"], env=env, cwd=tmp_path, capture_output=True, text=True, timeout=120
    )
    assert resumed.returncode == 2, resumed.stderr
    line = resumed.stderr.strip()
    assert "\n" not in line and "the code of toolreach_env/benchmark/policy.py, changed since" in line, line
    assert len((out / TRIALS_FILE).read_bytes().splitlines()) == 2  # no new-code record mixed in


def test_resuming_a_run_of_the_older_digest_scheme_is_refused_in_one_line(tmp_path):
    committed = REPO / "results" / "comparison" / "runs" / "oracle"
    out = tmp_path / "oracle"
    shutil.copytree(committed, out)
    _cut(out, 10)
    stored = json.loads((out / "config.json").read_text())
    config = RunConfig(
        agent=stored["agent"], protocol=ProtocolConfig.from_dict(stored["protocol"]), progress=False
    )
    with pytest.raises(RunError) as raised:
        run(config, out, resume=True)
    message = str(raised.value)
    assert "\n" not in message and "made by an older toolreach" in message and "another --out" in message


# --------------------------------------------------------------------------- item 3: writes follow the lock


def test_a_renamed_running_run_never_writes_into_a_new_directory_of_the_old_name(tmp_path, monkeypatch):
    from toolreach_env.benchmark import rundir

    out, moved = tmp_path / "run", tmp_path / "moved"
    append = rundir.append_records

    def append_then_move(path: Path, records: list) -> None:
        append(path, records)
        if not moved.exists():  # after the first batch: the run is renamed, another takes the name
            out.rename(moved)
            out.mkdir()
            (out / "other-run.txt").write_text("another run's directory")

    monkeypatch.setattr(rundir, "append_records", append_then_move)
    with pytest.raises(RunError) as raised:
        run(_config(), out)
    assert sorted(p.name for p in out.iterdir()) == ["other-run.txt"], "the moved run wrote into the new one"
    message = str(raised.value)
    assert "\n" not in message and "was moved or replaced" in message and str(moved) in message
    assert len((moved / TRIALS_FILE).read_bytes().splitlines()) == 2  # its first batch, where it went


def test_a_dangling_symlink_as_out_says_where_it_points(tmp_path):
    link = tmp_path / "run"
    link.symlink_to(tmp_path / "nowhere")
    with pytest.raises(RunError, match=r"symbolic link to .*nowhere, which does not exist"):
        run(_config(), link)


# --------------------------------------------------------------------------- item 4: speeds set per trial


def _one_error_line(argv: list[str], capsys) -> str:
    from toolreach_env.benchmark.cli import main

    try:
        code = main(argv)
    except SystemExit as exc:
        code = int(exc.code or 0)
    err = [
        line
        for line in capsys.readouterr().err.strip().splitlines()
        if not line.startswith("toolreach: note:")
    ]
    assert code == 2 and len(err) == 1 and err[0].startswith("toolreach: error: "), err
    return err[0]


@pytest.mark.parametrize("name", ["tool_speed", "ball_speed"])
def test_an_object_speed_for_the_env_is_refused_as_the_protocol_sets_it_per_trial(name, tmp_path, capsys):
    with pytest.raises(ValueError, match=rf"env_kwargs may not set {name!r}: the protocol gives each trial"):
        ProtocolConfig.create(env_kwargs={name: 5.0})
    argv = ["evaluate", "--agent", "oracle", "--env", f"{name}=5", "--trials", "2", "--steps", "20"]
    line = _one_error_line([*argv, "--no-progress", "--out", str(tmp_path / "run")], capsys)
    assert name in line and "speed_levels" in line
    assert not (tmp_path / "run").exists()


# --------------------------------------------------------------------------- item 7: records checked on load


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("finished") / "run"
    run(_config(), out)
    return out


def _edited_copy(source: Path, target: Path, line: int, **changes) -> Path:
    shutil.copytree(source, target)
    path = target / TRIALS_FILE
    lines = path.read_text().splitlines()
    record = json.loads(lines[line - 1])
    record.update(changes)
    lines[line - 1] = json.dumps(record)
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize(
    ("changes", "named"),
    [
        ({"success": "false"}, "success"),
        ({"picked": 1}, "picked"),
        ({"error": "12.5"}, "error"),
        ({"error": -3.0}, "error"),
        ({"speed": None}, "speed"),
        ({"time": 2.5}, "time"),
        ({"spec": [1, 2]}, "spec"),
        ({"picked": False, "pick_step": None, "success": True}, "success"),
        ({"picked": False, "pick_step": None, "success": False, "time": 10}, "time"),
        ({"speed": 7.0}, "spec"),
    ],
)
def test_an_ill_typed_or_self_contradicting_record_is_refused_naming_file_line_and_field(
    finished_run, tmp_path, changes, named
):
    from toolreach_env.benchmark.rundir import load_records, read_run

    path = _edited_copy(finished_run, tmp_path / "run", 3, **changes)
    for load in (lambda: load_records(path), lambda: read_run(tmp_path / "run")):
        with pytest.raises(RunError) as raised:
            load()
        message = str(raised.value)
        assert "\n" not in message and f"{path}: line 3" in message and repr(named) in message, message


def test_every_committed_record_passes_the_checks():
    from toolreach_env.benchmark.rundir import load_records

    paths = sorted((REPO / "results").rglob(TRIALS_FILE))
    assert paths
    for path in paths:
        assert load_records(path)


# --------------------------------------------------------------------------- item 9: batch size and memory


def test_a_batch_size_beyond_any_memory_is_refused_naming_it():
    with pytest.raises(
        RunError, match=r"batch_size=10000000 needs about .* MB .* use batch_size \d+ or fewer"
    ):
        RunConfig(agent="oracle", protocol=SMALL, workers=1, batch_size=10**7)


def test_a_batch_size_beyond_the_memory_limit_is_refused_in_one_line(tmp_path):
    # the child limits its own address space (after its imports) to 400 MB more than it uses
    script = textwrap.dedent(
        """
        import resource, sys
        from toolreach_env.benchmark.errors import RunError
        from toolreach_env.benchmark.runner import RunConfig
        used = int(open("/proc/self/statm").read().split()[0]) * resource.getpagesize()
        resource.setrlimit(resource.RLIMIT_AS, (used + 400 * 2**20, resource.RLIM_INFINITY))
        RunConfig(agent="oracle", workers=1, batch_size=100)  # 30 MB: fits
        try:
            RunConfig(agent="oracle", workers=1, batch_size=5000)  # 1.5 GB: does not
        except RunError as exc:
            print(exc)
            sys.exit(2)
        """
    )
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-c", script],
        cwd=tmp_path,
        env={"PYTHONPATH": str(REPO), "SDL_VIDEODRIVER": "dummy", "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "batch_size=5000" in proc.stdout and "memory" in proc.stdout, proc.stdout


# --------------------------------------------------------------------------- item 10: figures of an incomplete run


def test_figures_of_an_incomplete_run_warn_in_one_line_and_title_the_real_trial_count(
    finished_run, tmp_path, capsys, monkeypatch
):
    from toolreach_env.benchmark import report
    from toolreach_env.benchmark.cli import main

    out = tmp_path / "run"
    shutil.copytree(finished_run, out)
    _cut(out, 4)
    titles: list[str] = []
    plot = report.plot_scores
    monkeypatch.setattr(report, "plot_scores", lambda runs, path: titles.extend(runs) or plot(runs, path))
    capsys.readouterr()
    assert main(["figures", str(out), "--only", "e"]) == 0
    warnings = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert len(warnings) == 1 and "incomplete (4 of 6 trials)" in warnings[0], warnings
    assert titles and "4 of 6 trials" in titles[0], titles


# --------------------------------------------------------------------------- item 11 (low): loose values


def test_a_number_given_as_a_string_is_refused_naming_the_argument():
    from toolreach_env.config import EnvConfig

    with pytest.raises(ValueError, match=r"arena_size='1500' is invalid: expected"):
        EnvConfig(arena_size="1500")


@pytest.mark.parametrize(("name", "value"), [("gain", [0.5, 0.5]), ("gain", -0.7), ("align_gain", -1.0)])
def test_a_list_or_negative_oracle_gain_is_refused_in_one_line(name, value, tmp_path, capsys):
    from baselines.oracle import OracleConfig

    with pytest.raises(ValueError, match=rf"{name}=.* is invalid: expected"):
        OracleConfig(**{name: value})
    argv = ["evaluate", "--agent", "oracle", "--agent-option", f"{name}={json.dumps(value)}", "--trials", "2"]
    line = _one_error_line([*argv, "--steps", "20", "--no-progress", "--out", str(tmp_path / "run")], capsys)
    assert name in line


def test_the_suggested_repair_works_on_a_path_with_spaces(finished_run, tmp_path):
    import re
    import subprocess

    from toolreach_env.benchmark.rundir import load_records

    out = tmp_path / "my runs" / "run one"
    out.parent.mkdir()
    shutil.copytree(finished_run, out)
    path = out / TRIALS_FILE
    lines = path.read_bytes().splitlines(keepends=True)
    path.write_bytes(b"".join([lines[0], b"not json\n", *lines[1:]]))
    with pytest.raises(RunError) as raised:
        load_records(path)
    command = re.search(r"\((sed -i .*?)\)", str(raised.value))
    assert command, raised.value
    subprocess.run(command.group(1), shell=True, check=True)
    assert len(load_records(path)) == 6


def test_a_ray_node_running_other_code_is_told_which_modules_differ():
    from toolreach_env.benchmark.ray_backend import CodeMismatchError, check_node_code

    config = _config()
    code = config.fingerprint()["code"]
    code["modules"]["toolreach_env/benchmark/policy.py"] = "0" * 64  # what the driver ran
    code["env"] = code["agent"] = "0" * 64
    with pytest.raises(CodeMismatchError, match=r"modules that differ: toolreach_env/benchmark/policy\.py"):
        check_node_code(config.resolved_agent, config.env, code)

"""The runner: reproducible results, resumable run directories, interruption by SIGTERM."""

from __future__ import annotations

import functools
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from toolreach_env.benchmark.protocol import ProtocolConfig, make_trials  # noqa: E402
from toolreach_env.benchmark.rundir import load_records  # noqa: E402
from toolreach_env.benchmark.runner import RunConfig, RunError, run, run_trials  # noqa: E402

SMALL = ProtocolConfig(conditions=("static", "moving_both"), n_trials=4, n_steps=120)
REPO = Path(__file__).resolve().parents[1]


def _config(agent="random", protocol=SMALL, **kwargs):
    return RunConfig(protocol=protocol, agent=agent, progress=False, **kwargs)


def _by_key(records):
    return {(r["condition"], r["trial"]): r for r in records}


def test_same_seed_gives_identical_per_trial_results():
    specs = make_trials(SMALL)
    first = run_trials(_config(batch_size=4), specs)
    second = run_trials(_config(batch_size=4), specs)
    assert first == second
    other = run_trials(_config(protocol=ProtocolConfig(**{**SMALL.to_dict(), "seed": 1})), specs)
    assert other == first  # the specs, not the config seed, fix the trials of run_trials
    assert run_trials(_config(), make_trials(ProtocolConfig(**{**SMALL.to_dict(), "seed": 1}))) != first


def test_results_do_not_depend_on_batch_size_or_workers(tmp_path):
    specs = make_trials(SMALL)
    reference = _by_key(run_trials(_config(batch_size=4), specs))
    assert _by_key(run_trials(_config(batch_size=3), specs)) == reference
    result = run(_config(workers=2, batch_size=2), tmp_path / "parallel")
    assert _by_key(result.records) == reference
    assert len(load_records(tmp_path / "parallel" / "trials.jsonl")) == len(specs)


def test_every_agent_sees_the_same_trials(tmp_path):
    random_run = run(_config("random", workers=1), tmp_path / "random")
    oracle_run = run(_config("oracle", workers=1), tmp_path / "oracle")
    specs = {k: r["spec"] for k, r in _by_key(random_run.records).items()}
    assert specs == {k: r["spec"] for k, r in _by_key(oracle_run.records).items()}
    assert specs == {s.key: s.to_dict() for s in make_trials(SMALL)}


def test_run_writes_config_records_summary_table_and_plot(tmp_path):
    out = tmp_path / "run"
    result = run(_config(workers=1), out)
    for name in ("config.json", "trials.jsonl", "summary.json", "summary.md", "scores.png"):
        assert (out / name).is_file(), name
    stored = json.loads((out / "summary.json").read_text())
    assert stored["summary"] == json.loads(json.dumps(result.summary))
    assert stored["config"]["protocol"]["n_trials"] == 4
    assert "| moving_both | 4 |" in (out / "summary.md").read_text()


def test_refuses_a_directory_with_results_and_never_overwrites_them(tmp_path):
    out = tmp_path / "run"
    run(_config(workers=1), out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(RunError, match="--resume"):
        run(_config(workers=1), out)
    other = ProtocolConfig(**{**SMALL.to_dict(), "n_steps": 121})
    with pytest.raises(RunError, match="different configuration.*n_steps"):
        run(_config(protocol=other, workers=1), out, resume=True)
    with pytest.raises(RunError, match="different configuration.*agent"):
        run(_config("oracle", workers=1), out, resume=True)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_resume_of_a_complete_run_recomputes_nothing(tmp_path):
    out = tmp_path / "run"
    first = run(_config(workers=1), out)
    again = run(_config(workers=1), out, resume=True)
    assert again.new_trials == 0 and again.summary == first.summary


def test_torn_last_line_is_detected_and_its_trial_rerun(tmp_path):
    reference = run(_config(workers=1, batch_size=1), tmp_path / "whole")
    out = tmp_path / "torn"
    run(_config(workers=1, batch_size=1), out)
    path = out / "trials.jsonl"
    lines = path.read_bytes().splitlines(keepends=True)
    path.write_bytes(b"".join(lines[:5]) + lines[5][: len(lines[5]) // 2])
    assert len(load_records(path)) == 5
    resumed = run(_config(workers=1, batch_size=1), out, resume=True)
    assert resumed.new_trials == len(lines) - 5
    on_disk = load_records(path)
    assert len(on_disk) == len(lines) and len(_by_key(on_disk)) == len(lines)
    assert _by_key(on_disk) == _by_key(reference.records)
    assert resumed.summary == reference.summary


def test_damaged_line_in_the_middle_is_an_error(tmp_path):
    out = tmp_path / "run"
    run(_config(workers=1), out)
    path = out / "trials.jsonl"
    lines = path.read_bytes().splitlines(keepends=True)
    path.write_bytes(lines[0] + b"{not json\n" + b"".join(lines[1:]))
    with pytest.raises(RunError, match="line 2"):
        run(_config(workers=1), out, resume=True)


def _cli(*args):
    return [sys.executable, "-m", "toolreach_env.cli", *args]


def test_sigterm_mid_run_then_resume_gives_the_uninterrupted_summary(tmp_path):
    args = ["evaluate", "--agent", "random", "--conditions", "moving_ball", "--trials", "8"]
    args += ["--steps", "1500", "--batch-size", "1", "--workers", "2", "--no-progress"]
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy"}
    out = tmp_path / "killed"
    proc = subprocess.Popen(_cli(*args, "--out", str(out)), cwd=REPO, env=env, stdout=subprocess.DEVNULL)
    path = out / "trials.jsonl"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and (not path.exists() or len(path.read_bytes().splitlines()) < 2):
        time.sleep(0.02)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=30) != 0
    written = load_records(path)
    assert 2 <= len(written) < 8, "the run should have been stopped mid-way"
    assert not (out / "summary.json").exists()
    resumed = subprocess.run(
        _cli(*args, "--out", str(out), "--resume"), cwd=REPO, env=env, capture_output=True
    )
    assert resumed.returncode == 0, resumed.stderr.decode()
    whole = tmp_path / "whole"
    subprocess.run(_cli(*args, "--out", str(whole)), cwd=REPO, env=env, check=True, capture_output=True)
    records = load_records(path)
    assert len(records) == 8 and len(_by_key(records)) == 8
    assert _by_key(records) == _by_key(load_records(whole / "trials.jsonl"))
    summary = json.loads((out / "summary.json").read_text())["summary"]
    assert summary == json.loads((whole / "summary.json").read_text())["summary"]


def test_toolreach_env_imports_no_agent_code():
    code = (
        "import sys, toolreach_env, toolreach_env.cli, toolreach_env.benchmark.runner, toolreach_env.benchmark.agents;"
        "bad = [m for m in sys.modules if m.split('.')[0] in ('baselines', 'aif_agent', 'torch')];"
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], cwd=REPO, check=True)


class _VectorPolicy:
    """Records the observation shapes it is given (a vector-observation policy)."""

    obs_mode = "vector"

    def __init__(self, batch_size):
        self.shapes = []

    def reset(self, obs):
        self.shapes.append(obs.shape)

    def act(self, obs):
        self.shapes.append(obs.shape)
        return np.zeros((obs.shape[0], 4), dtype=np.float32)


def make_vector_policy(batch_size, env_kwargs, **options):
    return _VectorPolicy(batch_size)


def test_vector_observation_policies_get_a_batch_array():
    protocol = ProtocolConfig(conditions=("static",), n_trials=3, n_steps=5)
    config = _config(f"{__name__}:make_vector_policy", protocol=protocol, batch_size=3)
    records = run_trials(config, make_trials(protocol))
    assert len(records) == 3 and not any(r["picked"] for r in records)


def test_a_policy_returning_wrong_shapes_is_a_clear_error():
    protocol = ProtocolConfig(conditions=("static",), n_trials=2, n_steps=5)
    config = _config(f"{__name__}:make_bad_policy", protocol=protocol)
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        run_trials(config, make_trials(protocol))


def make_bad_policy(batch_size, env_kwargs, **options):
    policy = _VectorPolicy(batch_size)
    policy.act = lambda obs: np.zeros(3)
    return policy


def test_results_of_changed_agent_code_are_not_mixed_in(tmp_path):
    out = tmp_path / "run"
    run(_config(workers=1), out)
    stored = json.loads((out / "config.json").read_text())
    assert stored["code"]["agent"] and stored["code"]["env"]
    stored["code"]["agent"] = "0" * 64
    (out / "config.json").write_text(json.dumps(stored))
    with pytest.raises(RunError, match="the agent's code"):
        run(_config(workers=1), out, resume=True)


def test_a_factory_callable_gives_the_records_of_its_registered_name(tmp_path):
    from baselines import oracle, random_policy

    specs = make_trials(SMALL)
    by_name = run_trials(_config("oracle", batch_size=4), specs)
    assert run_trials(_config(oracle.make_policy, batch_size=4), specs) == by_name
    # a partial of a module-level factory travels to worker processes
    seeded = functools.partial(random_policy.make_policy, seed=0)
    result = run(_config(seeded, workers=2, batch_size=2), tmp_path / "partial")
    assert _by_key(result.records) == _by_key(run_trials(_config("random", batch_size=4), specs))
    stored = json.loads((tmp_path / "partial" / "config.json").read_text())
    assert stored["agent"] == stored["agent_factory"] == "partial(baselines.random_policy:make_policy)"


def test_the_agent_is_resolved_once_per_run(tmp_path, monkeypatch):
    from toolreach_env.benchmark import agents

    imports = []
    real = agents._import_factory
    monkeypatch.setattr(agents, "_import_factory", lambda *a: imports.append(a) or real(*a))
    run(_config("oracle", workers=1), tmp_path / "run")
    assert len(imports) == 1
    config = _config("oracle", workers=1)
    assert (
        config.resolved_agent.label == "oracle"
        and config.resolved_agent.spec == "baselines.oracle:make_policy"
    )
    assert len(imports) == 2


def test_a_factory_that_cannot_be_pickled_with_workers_is_one_clear_error(tmp_path, monkeypatch):
    from baselines import oracle
    from toolreach_env.benchmark import runner

    monkeypatch.setattr(runner, "usable_cores", lambda: 2)
    config = _config(lambda batch_size, env_kwargs: oracle.make_policy(batch_size, env_kwargs), workers=2)
    with pytest.raises(RunError, match="cannot be sent to 2 worker processes.*workers=1"):
        run(config, tmp_path / "run")
    assert not (tmp_path / "run").exists()
    records = run_trials(config, make_trials(SMALL))  # in-process it runs
    assert records == run_trials(_config("oracle"), make_trials(SMALL))


class _PlainPolicy:
    """No obs_mode, a summary per trial: the optional hooks, half of them."""

    def __init__(self, batch_size):
        self.batch_size = batch_size
        self.keys = None

    def reset(self, obs):
        self.keys = sorted(obs)

    def act(self, obs):
        return np.zeros((self.batch_size, 4), dtype=np.float32)

    def episode_summary(self):
        return [{"row": i, "keys": len(self.keys)} for i in range(self.batch_size)]


def make_plain_policy(batch_size, env_kwargs, **options):
    return _PlainPolicy(batch_size)


def test_a_policy_without_obs_mode_gets_dict_observations_and_its_summary_is_stored():
    protocol = ProtocolConfig(conditions=("static",), n_trials=3, n_steps=5)
    records = run_trials(_config(make_plain_policy, protocol=protocol, batch_size=3), make_trials(protocol))
    assert [r["agent_summary"] for r in records] == [{"row": i, "keys": 8} for i in range(3)]


def make_odd_policy(batch_size, env_kwargs, **options):
    policy = _VectorPolicy(batch_size)
    policy.obs_mode = "pixels"
    return policy


def test_an_unknown_obs_mode_is_a_clear_error(tmp_path):
    with pytest.raises(
        RunError,
        match="could not be created: obs_mode=.pixels. of the policy is invalid: expected one of dict, vector",
    ):
        run(_config(make_odd_policy, workers=1), tmp_path / "run")


def test_an_env_class_of_ones_own_runs_as_a_batch_of_single_envs_with_the_same_records():
    # the same class named by another path is "one's own": stepped one env at a time, not batched
    specs = make_trials(SMALL)
    batched = run_trials(_config("oracle", batch_size=4), specs)
    single = run_trials(_config("oracle", batch_size=4, env="toolreach_env:ToolReachEnv"), specs)
    assert single == batched
    stored = _config("oracle", env="toolreach_env:ToolReachEnv").fingerprint()
    assert stored["env"] == "toolreach_env:ToolReachEnv"

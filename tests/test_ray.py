"""The Ray backend, sweeps and training seeds on a Ray cluster that this module starts itself.

One head (``ray start --head --block`` bound to 127.0.0.1, 2 CPUs, its own temp dir) serves
every test of the module; it is started and stopped by its process id, never by ``ray
stop`` (which would end every Ray instance on the machine).
"""

from __future__ import annotations

import dataclasses
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from toolreach_env.benchmark.protocol import ProtocolConfig, make_trials, records_equal
from toolreach_env.benchmark.rundir import load_records
from toolreach_env.benchmark.runner import RunConfig, run, run_trials

# one xdist worker runs them all (make test: --dist loadgroup), so one head serves the module
pytestmark = pytest.mark.xdist_group("ray")
REPO = Path(__file__).resolve().parents[1]
SMALL = ProtocolConfig(conditions=("static", "moving_both"), n_trials=4, n_steps=150)
# Ray >= 2.61 starts a head with token authentication: the head and every client of this
# module share one token (earlier Ray ignores the variable)
RAY_TOKEN = secrets.token_hex(32)
ENV = {
    **os.environ,
    "SDL_VIDEODRIVER": "dummy",
    # this checkout's code first, for the head's workers too (not a copy installed elsewhere)
    "PYTHONPATH": os.pathsep.join([str(Path(__file__).parent), str(REPO)]),
    "RAY_AUTH_TOKEN": RAY_TOKEN,
}


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture(scope="module")
def head():
    """The address of a 2-CPU Ray head started for this module (stopped by its pid after it)."""
    pytest.importorskip("ray")
    ray_cli = Path(sys.executable).with_name("ray")
    port = _free_port()
    temp_dir = tempfile.mkdtemp(prefix="tr-ray-", dir="/tmp")
    proc = subprocess.Popen(
        [str(ray_cli), "start", "--head", "--node-ip-address", "127.0.0.1", "--port", str(port),
         "--num-cpus", "2", "--include-dashboard", "false", "--disable-usage-stats",
         "--temp-dir", temp_dir, "--system-config", '{"worker_niceness": 0}', "--block"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env={**ENV, "RAY_USAGE_STATS_ENABLED": "0"},
        start_new_session=True,  # its own process group (id = its pid): the teardown ends every process it started
    )  # fmt: skip
    lines = []
    for line in proc.stdout:
        lines.append(line)
        if "Ray runtime started" in line:
            break
    else:
        proc.wait()
        pytest.fail("ray start --head failed:\n" + "".join(lines))
    threading.Thread(target=proc.stdout.read, daemon=True).start()  # keep its pipe drained
    before = os.environ.get("RAY_AUTH_TOKEN")
    os.environ["RAY_AUTH_TOKEN"] = RAY_TOKEN  # for the clients in this process
    try:
        yield f"127.0.0.1:{port}"
    finally:
        if before is None:
            os.environ.pop("RAY_AUTH_TOKEN", None)
        else:
            os.environ["RAY_AUTH_TOKEN"] = before
        # `ray start --block` may exit on SIGTERM before its gcs_server and raylet do: signal the
        # whole group it leads, by its pid, and kill what is left after a grace period
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            pass
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                break
            time.sleep(0.2)
        else:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        shutil.rmtree(temp_dir, ignore_errors=True)


def _by_key(records):
    return {(r["condition"], r["trial"]): r for r in records}


def _config(agent="random", protocol=SMALL, **kwargs):
    return RunConfig(protocol=protocol, agent=agent, progress=False, **kwargs)


def _cli(*args):
    return [sys.executable, "-m", "toolreach_env.cli", *args]


class _Scripted:
    """Constant actions read from a model file scaled by its companion file; slow on purpose."""

    obs_mode = "dict"

    def __init__(self, batch_size, action, delay, pid_dir, shipped_model):
        self.batch_size, self.action, self.delay, self.pid_dir = batch_size, action, delay, pid_dir
        self.shipped_model = shipped_model

    def reset(self, obs):
        if self.shipped_model is not None:  # where the model and this module were read from
            shipped = "toolreach-model-" in self.shipped_model
            from_working_dir = Path(__file__).resolve().parent == Path.cwd().resolve()
            where = "shipped" if shipped and from_working_dir else "driver"
            Path(self.pid_dir, f"{where}-{os.getpid()}-{time.monotonic_ns()}").touch()
        elif self.pid_dir:
            Path(self.pid_dir, f"{os.getpid()}-{time.monotonic_ns()}").touch()

    def act(self, obs):
        if self.delay:
            time.sleep(self.delay)
        return np.tile(self.action, (self.batch_size, 1)).astype(np.float32)


def _scripted_files(model):
    return (Path(model), Path(model).with_suffix(".scale.json"))


def _describe(factory):
    from toolreach_env.benchmark.agents import describe

    return describe(requires_model=False, model_files=_scripted_files)(factory)


@_describe
def make_scripted(batch_size, env_kwargs, *, model=None, delay=0.0, pid_dir=None, expect_shipped=False):
    action = np.array([0.3, -0.2, 0.1, 0.4])
    if model is not None:
        action = np.array(json.loads(Path(model).read_text())["action"])
        action = action * json.loads(Path(model).with_suffix(".scale.json").read_text())["scale"]
    return _Scripted(batch_size, action, delay, pid_dir, str(model) if expect_shipped else None)


def test_records_are_identical_on_the_local_and_ray_backends(head, tmp_path):
    local = run(_config(workers=2, batch_size=3), tmp_path / "local")
    on_ray = run(_config(backend="ray", address=head, batch_size=3), tmp_path / "ray")
    assert records_equal(on_ray.records, local.records) and len(on_ray.records) == 8
    assert on_ray.summary == local.summary
    # the backend is not part of what determines the results: the same configuration
    assert (tmp_path / "ray" / "config.json").read_text() == (tmp_path / "local" / "config.json").read_text()
    resumed = run(_config(backend="ray", address=head), tmp_path / "ray", resume=True)
    assert resumed.new_trials == 0


def test_evaluate_with_address_ships_the_model_files_and_the_working_directory_policy(head, tmp_path):
    # the policy lives in a folder that is not installed: it reaches the workers as a working_dir
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "my_policy.py").write_text(Path(__file__).read_text())
    model = tmp_path / "models" / "scripted.json"
    model.parent.mkdir()
    model.write_text(json.dumps({"action": [1.0, -1.0, 0.5, 0.0]}))
    model.with_suffix(".scale.json").write_text(json.dumps({"scale": 0.5}))
    args = ["evaluate", "--agent", "my_policy:make_scripted", "--conditions", "static", "moving_ball",
            "--trials", "3", "--steps", "100", "--model", str(model), "--no-progress"]  # fmt: skip
    env = {**ENV, "PYTHONPATH": ""}
    markers = tmp_path / "resets"
    markers.mkdir()
    shipped = args + ["--agent-option", "expect_shipped=true", "--agent-option", f"pid_dir={markers}"]
    on_ray = subprocess.run(
        _cli(*shipped, "--backend", "ray", "--address", head, "--out", str(tmp_path / "ray")),
        cwd=folder,
        env=env,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert on_ray.returncode == 0, on_ray.stderr
    assert "| static | 3 |" in on_ray.stdout
    # the driver resets the policy once before the run (a check of its options); every trial ran
    # on a worker, with the shipped model and the policy module from Ray's working_dir
    resets = [path.name.split("-")[0] for path in markers.iterdir()]
    assert resets.count("driver") == 1 and resets.count("shipped") >= 2, resets
    local = subprocess.run(
        _cli(*args, "--workers", "1", "--out", str(tmp_path / "local")),
        cwd=folder,
        env=env,
        capture_output=True,
        text=True,
    )
    assert local.returncode == 0, local.stderr
    ray_records = load_records(tmp_path / "ray" / "trials.jsonl")
    assert records_equal(ray_records, load_records(tmp_path / "local" / "trials.jsonl"))
    assert len(ray_records) == 6
    # (the factory reads both files: a companion that did not travel would fail the run)


def test_killing_the_driver_then_resume_loses_and_duplicates_nothing(head, tmp_path):
    args = ["evaluate", "--agent", f"{Path(__file__).stem}:make_scripted", "--conditions", "moving_ball",
            "--trials", "10", "--steps", "200", "--batch-size", "1", "--agent-option", "delay=0.003",
            "--no-progress"]  # fmt: skip
    out = tmp_path / "killed"
    ray_args = [*args, "--backend", "ray", "--address", head, "--out", str(out)]
    proc = subprocess.Popen(
        _cli(*ray_args), cwd=REPO, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    path = out / "trials.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and (not path.exists() or len(path.read_bytes().splitlines()) < 2):
        time.sleep(0.02)
    proc.kill()
    proc.wait(timeout=30)
    written = load_records(path)
    assert 2 <= len(written) < 10, "the driver should have been killed mid-run"
    assert not (out / "summary.json").exists()
    resumed = subprocess.run(
        _cli(*ray_args, "--resume"), cwd=REPO, env=ENV, capture_output=True, text=True, timeout=180
    )
    assert resumed.returncode == 0, resumed.stderr
    records = load_records(path)
    assert len(records) == 10 and len(_by_key(records)) == 10
    whole = run_trials(
        _config(f"{Path(__file__).stem}:make_scripted", protocol=ProtocolConfig(conditions=("moving_ball",), n_trials=10, n_steps=200)),
        make_trials(ProtocolConfig(conditions=("moving_ball",), n_trials=10, n_steps=200)),
    )  # fmt: skip
    assert records_equal(records, whole)


def test_a_killed_ray_worker_is_rerun_and_nothing_is_duplicated(head, tmp_path):
    pids = tmp_path / "pids"
    pids.mkdir()
    protocol = ProtocolConfig(conditions=("moving_tool",), n_trials=6, n_steps=200)
    options = (("delay", 0.003), ("pid_dir", str(pids)))
    config = _config(f"{__name__}:make_scripted", protocol=protocol, agent_options=options, batch_size=2)
    result: dict = {}
    on_ray = dataclasses.replace(config, backend="ray", address=head)
    thread = threading.Thread(target=lambda: result.update(run=run(on_ray, tmp_path / "run")))
    thread.start()
    deadline = time.monotonic() + 120

    def workers() -> set[int]:  # the driver (this process) also resets the policy once, to check it
        return {int(path.name.split("-")[0]) for path in pids.iterdir()} - {os.getpid()}

    while time.monotonic() < deadline and not workers():
        time.sleep(0.01)
    os.kill(min(workers()), signal.SIGKILL)
    thread.join(timeout=180)
    assert "run" in result, "the run did not finish"
    assert len(workers()) >= 2, "the killed worker's batch ran elsewhere"
    records = load_records(tmp_path / "run" / "trials.jsonl")
    assert len(records) == 6 and len(_by_key(records)) == 6
    assert records_equal(records, run_trials(config, make_trials(protocol)))


def test_a_node_running_other_code_fails_loudly(head, tmp_path):
    from toolreach_env.benchmark.ray_backend import CodeMismatchError, run_ray
    from toolreach_env.benchmark.runner import _batches

    config = _config(backend="ray", address=head)
    fingerprint = config.fingerprint()
    fingerprint["code"]["agent"] = "0" * 64  # as if the driver ran another version of the agent
    stream = run_ray(config, fingerprint, lambda cpus: _batches(make_trials(SMALL), None, cpus))
    with pytest.raises(
        CodeMismatchError, match=r"runs other code than the driver \(agent code: driver 000000000000"
    ):
        list(stream)


@pytest.mark.parametrize(
    "args, what",
    [
        (
            ["evaluate", "--agent", "random", "--trials", "1", "--steps", "5", "--backend", "ray"],
            "--backend ray",
        ),
        (
            ["sweep", "--agent", "oracle", "--grid", "gain=0.5,0.7", "--trials", "1", "--steps", "5"],
            "toolreach sweep",
        ),
    ],
    ids=["evaluate", "sweep"],
)
def test_ray_commands_without_ray_installed_are_one_clear_error(tmp_path, args, what):
    code = (
        "import sys; sys.modules['ray'] = None; from toolreach_env.benchmark.cli import main;"
        f"sys.exit(main({[*args, '--out', str(tmp_path / 'run')]!r}))"
    )
    proc = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=ENV, capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f'toolreach: error: {what} needs Ray, which is not installed; install the ray extra: pip install -e ".[ray]"'
    ]
    assert not (tmp_path / "run").exists()


def test_a_two_point_grid_sweep_writes_run_directories_reruns_the_best_and_reuses_them(head, tmp_path):
    from toolreach_env.benchmark.rundir import load_run
    from toolreach_env.benchmark.stats import summarize
    from toolreach_env.benchmark.sweep_run import run_sweep
    from toolreach_env.benchmark.sweep_spec import SweepSpec

    protocol = ProtocolConfig(conditions=("static", "moving_ball"), n_trials=2, n_steps=200, seed=100)
    spec = SweepSpec(
        agent="oracle", protocol=protocol, grid=(("gain", (0.05, 0.7)),), objective="error_mean", confirm=1
    )
    args = ["sweep", "--agent", "oracle", "--grid", "gain=0.05,0.7", "--objective", "error_mean", "--confirm", "1",
            "--conditions", "static", "moving_ball", "--trials", "2", "--steps", "200", "--address", head,
            "--out", "sweep"]  # fmt: skip
    cli = subprocess.run(_cli(*args), cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=300)
    assert cli.returncode == 0, cli.stderr
    assert "best: gain=0.7" in cli.stdout
    progress = sorted(line for line in cli.stderr.splitlines() if line.startswith("sweep: point "))
    assert [line.split(" gain=")[0] for line in progress] == ["sweep: point 1/2", "sweep: point 2/2"]
    assert all(line.endswith("(ran)") for line in progress), cli.stderr
    stored = json.loads((tmp_path / "sweep" / "results.json").read_text())
    assert stored["sweep"] == spec.to_dict()
    trial_files = sorted((tmp_path / "sweep").glob("*/*/trials.jsonl"))
    assert len(trial_files) == 3  # two points and one rerun
    before = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in trial_files}
    result = run_sweep(spec, tmp_path / "sweep", address=head, resume=True)  # reuses every point
    assert {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in trial_files} == before
    assert [p.params for p in result.points] == [{"gain": 0.7}, {"gain": 0.05}]  # lower error first
    for point in result.points:
        config, summary = load_run(point.run)  # an ordinary run directory
        assert config["agent_options"]["gain"] == point.params["gain"] and config["protocol"]["seed"] == 100
        records = run_trials(_config("oracle", protocol=protocol, agent_options=tuple(point.params.items())),
                             make_trials(protocol))  # fmt: skip
        errors = [summarize(records)[c]["overall"]["error_mean"] for c in protocol.conditions]
        assert point.objective == pytest.approx(sum(errors) / 2)
    best = result.points[0]
    rerun_config, _ = load_run(best.confirm_run)
    assert rerun_config["protocol"]["seed"] == 1100 and result.points[1].confirm_run is None
    assert [sorted(p) for p in stored["points"]] == [
        ["confirm_objective", "confirm_run", "objective", "params", "run"], ["objective", "params", "run"]
    ]  # fmt: skip
    table = (tmp_path / "sweep" / "sweep.md").read_text()
    assert "| 1 | 0.7 |" in table and "| 2 | 0.05 |" in table
    assert (tmp_path / "sweep" / "sweep.png").stat().st_size > 0


def test_an_interrupted_sweep_says_so_and_resume_evaluates_the_points_left(head, tmp_path):
    args = ["sweep", "--agent", "test_ray:make_scripted", "--grid", "delay=0,0.02,0.03", "--conditions", "static",
            "--trials", "2", "--steps", "200", "--confirm", "0", "--max-concurrent", "1", "--address", head,
            "--out", "sweep"]  # fmt: skip
    proc = subprocess.Popen(_cli(*args), cwd=tmp_path, env=ENV, stderr=subprocess.PIPE, text=True)
    seen = []
    for line in proc.stderr:  # the first point is quick, the second slow: stop the sweep between them
        seen.append(line)
        if line.startswith("sweep: point 1/3"):
            proc.send_signal(signal.SIGINT)
            break
    rest = proc.communicate(timeout=180)[1]
    assert proc.returncode == 130, "".join(seen) + rest
    assert rest.strip().splitlines()[-1] == (
        "toolreach: the sweep was interrupted; finished trials are kept, rerun with --resume to continue"
    )
    assert not (tmp_path / "sweep" / "sweep.md").exists()
    resumed = subprocess.run(
        _cli(*args, "--resume"), cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=300
    )
    assert resumed.returncode == 0, resumed.stderr
    points = json.loads((tmp_path / "sweep" / "results.json").read_text())["points"]
    assert sorted(p["params"]["delay"] for p in points) == [0, 0.02, 0.03]


def _counted_trial(config, *, marks, refuse):
    """A Tune trial that leaves a mark per run, reports ``value = x`` and fails on ``x == refuse``."""
    from ray import tune

    Path(marks, f"{config['x']}-{time.monotonic_ns()}").touch()
    if config["x"] == refuse:
        raise ValueError(f"x={refuse} is refused")
    tune.report({"value": float(config["x"])})


def test_the_tune_driver_makes_a_failed_trial_one_error_and_resume_reruns_only_that_trial(head, tmp_path):
    from toolreach_env.benchmark.errors import RunError
    from toolreach_env.benchmark.ray_backend import ray_session
    from toolreach_env.benchmark.search_space import SearchSpace
    from toolreach_env.benchmark.tuning import TuneSpec, run_tune

    marks = tmp_path / "marks"
    marks.mkdir()
    spec = TuneSpec(
        trainable=_counted_trial, parameters={"marks": str(marks), "refuse": 2}, space=SearchSpace(grid=(("x", (1, 2)),)),
        metric="value", folder=tmp_path / "tune" / "exp", trial_noun="test trial",
    )  # fmt: skip
    with ray_session(head, worker_logs=False):
        with pytest.raises(RunError) as failed:
            run_tune(spec)
        outcomes = run_tune(
            dataclasses.replace(spec, parameters={"marks": str(marks), "refuse": None}), resume=True
        )
    assert (
        str(failed.value)
        == "a test trial failed (ValueError): x=2 is refused; fix it and continue with --resume"
    )
    assert sorted((o.config["x"], o.metrics["value"]) for o in outcomes) == [(1, 1.0), (2, 2.0)]
    runs = sorted(path.name.split("-")[0] for path in marks.iterdir())
    assert runs == ["1", "2", "2"], "the finished trial ran again"


TINY_PPO = {"n_envs": 1, "n_steps": 256, "batch_size": 64, "n_epochs": 1, "policy_kwargs.net_arch": [16, 16],
            "eval_freq": 1024, "eval_trials": 1, "eval_steps": 100, "checkpoint_freq": 1024, "curve_freq": 1024,
            "max_episode_steps": 200}  # fmt: skip


def test_two_training_seeds_on_ray_tune_report_their_evaluations_and_resume(head, tmp_path):
    pytest.importorskip("stable_baselines3")
    import yaml

    from baselines.rl.tune import tune_training

    rows = tune_training(
        "ppo", tmp_path / "exp", seeds=[0, 1], timesteps=2048, overrides=TINY_PPO, address=head
    )
    assert sorted(r["seed"] for r in rows) == [0, 1]
    curves = []
    for row in rows:
        run_dir = Path(row["run"])
        assert row["steps"] == 2048 and run_dir.name == f"seed{row['seed']}"
        assert (run_dir / "model.zip").is_file() and (run_dir / "model.vecnormalize.pkl").is_file()
        assert yaml.safe_load((run_dir / "config.yaml").read_text())["seed"] == row["seed"]
        evaluations = [json.loads(line) for line in (run_dir / "eval.jsonl").read_text().splitlines()]
        assert [e["steps"] for e in evaluations] == [1024, 2048]
        assert row["success"] == evaluations[-1]["success"]  # what Tune was told
        curves.append((run_dir / "curve.jsonl").read_text())
    assert curves[0] != curves[1], "the seeds trained alike"
    models = {r["run"]: (Path(r["run"]) / "model.zip").read_bytes() for r in rows}
    # resumed through `toolreach train --backend ray --seeds ...` (the same Tune experiment): nothing retrains
    from toolreach_env.benchmark.cli import main

    sets = [arg for key, value in TINY_PPO.items() for arg in ("--set", f"{key}={json.dumps(value)}")]
    args = ["train", "--algo", "ppo", "--backend", "ray", "--seeds", "0", "1", "--timesteps", "2048",
            "--address", head, "--out", str(tmp_path / "exp"), "--resume", *sets]  # fmt: skip
    assert main(args) == 0
    assert {r["run"]: (Path(r["run"]) / "model.zip").read_bytes() for r in rows} == models


def test_an_optuna_search_of_training_hyperparameters_ranks_its_trials_by_the_tuning_score(head, tmp_path):
    pytest.importorskip("stable_baselines3")
    tiny = {**TINY_PPO, "eval_freq": 512, "checkpoint_freq": 512, "curve_freq": 512, "eval_seed": 100}
    sets = [arg for key, value in tiny.items() if key != "policy_kwargs.net_arch"
            for arg in ("--set", f"{key}={json.dumps(value)}")]  # fmt: skip
    args = ["tune-rl", "--algo", "ppo", "--seeds", "3", "--timesteps", "1024", *sets,
            "--search", "learning_rate=loguniform:1e-4:1e-3", "--search", "policy_kwargs.net_arch=choice:[8],[16,16]",
            "--samples", "2", "--objective", "score", "--address", head, "--out", "exp"]  # fmt: skip
    proc = subprocess.run(_cli(*args), cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    stored = json.loads((tmp_path / "exp" / "results.json").read_text())
    trials = stored["trials"]
    assert stored["objective"] == "score" and len(trials) == 2
    assert [t["score"] for t in trials] == sorted((t["score"] for t in trials), reverse=True)
    for trial in trials:
        assert 1e-4 <= trial["params"]["learning_rate"] <= 1e-3
        assert trial["params"]["policy_kwargs.net_arch"] in ([8], [16, 16]) and trial["seed"] == 3
        evaluations = [
            json.loads(line) for line in (Path(trial["run"]) / "eval.jsonl").read_text().splitlines()
        ]
        assert [e["steps"] for e in evaluations] == [512, 1024]
        last = evaluations[-1]
        assert trial["score"] == pytest.approx(
            last["success"] + 0.1 * last["picked"] - last["error"] / 10_000
        )
    assert (tmp_path / "exp" / "results.md").read_text() in proc.stdout
    assert sum(line.startswith("tune-rl: ") and ", score " in line for line in proc.stderr.splitlines()) == 4


def test_train_refuses_ray_options_without_the_ray_backend(tmp_path, capsys):
    from toolreach_env.benchmark.cli import main

    assert main(["train", "--seeds", "0", "1", "--timesteps", "64", "--out", str(tmp_path / "run")]) == 2
    assert "need --backend ray" in capsys.readouterr().err and not (tmp_path / "run").exists()


def test_an_address_where_no_head_listens_is_one_clear_error_and_writes_nothing(tmp_path):
    pytest.importorskip("ray")
    port = _free_port()  # nothing listens there
    args = ["evaluate", "--agent", "random", "--trials", "1", "--steps", "5", "--backend", "ray",
            "--address", f"127.0.0.1:{port}", "--out", str(tmp_path / "run")]  # fmt: skip
    proc = subprocess.run(_cli(*args), cwd=REPO, env=ENV, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"toolreach: error: --address 127.0.0.1:{port}: no Ray head answers there (Connection refused)"
    ]
    assert not (tmp_path / "run").exists()

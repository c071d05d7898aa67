"""The parameter sweep's parts that need no Ray: its search-space language, its spec, its report,
and the trials' table of ``toolreach tune-rl`` (the runs themselves are in test_ray.py)."""

from __future__ import annotations

import argparse
import json
import math

import pytest

from toolreach_env.benchmark.errors import RunError
from toolreach_env.benchmark.protocol import ProtocolConfig
from toolreach_env.benchmark.search_space import (
    SearchSpace,
    check_distribution,
    parse_grid,
    parse_search,
    point_name,
)
from toolreach_env.benchmark.sweep_report import PLOT_FILE, RESULTS_FILE, TABLE_FILE, write_reports
from toolreach_env.benchmark.sweep_spec import SweepPoint, SweepSpec, objective_value

PROTOCOL = ProtocolConfig(conditions=("static", "moving_ball"), n_trials=2, n_steps=50, seed=100)


def test_grid_and_search_values_are_json_and_a_json_list_keeps_its_commas():
    assert parse_grid("gain=0.5,true,x") == ("gain", (0.5, True, "x"))
    assert parse_grid("policy_kwargs.net_arch=[64,64],[128,128]") == (
        "policy_kwargs.net_arch",
        ([64, 64], [128, 128]),
    )
    assert parse_search("lr=loguniform:1e-4:1e-3") == ("lr", ("loguniform", 1e-4, 1e-3))
    assert parse_search("mode=choice:a,b,1") == ("mode", ("choice", "a", "b", 1))
    assert parse_search('arch=choice:{"pi":[64]},{"pi":[128]}') == (
        "arch",
        ("choice", {"pi": [64]}, {"pi": [128]}),
    )


@pytest.mark.parametrize("text", ["gain", "=1,2", "gain="])
def test_a_grid_without_a_key_or_values_is_refused_by_the_parser(text):
    with pytest.raises(argparse.ArgumentTypeError, match="KEY=V1,V2"):
        parse_grid(text)


@pytest.mark.parametrize(
    "dist, message",
    [
        (("normal", 0, 1), "unknown distribution; use one of uniform, loguniform, int, choice"),
        (("choice",), "give the values"),
        (("uniform", 1), "needs two numbers"),
        (("uniform", 2, 1), "need LOW < HIGH"),
        (("loguniform", 0, 1), "need 0 < LOW < HIGH"),
        (("int", 0.5, 3), "must be integers"),
    ],
)
def test_a_bad_distribution_is_one_error_naming_the_option(dist, message):
    with pytest.raises(RunError, match=f"--search x=.*{message}"):
        check_distribution("x", dist)


def test_point_names_stay_those_of_existing_sweep_directories():
    # a resumed sweep finds its finished points by these names
    assert point_name({"gain": 0.7}) == "gain=0.7-e2469676"
    assert point_name({"net": [64, 64], "mode": "a b", "lambda_int": 0.123456}) == (
        "lambda_int=0.1235,mode=a_b,net=_64,_64_-fc124f3e"
    )


def test_a_space_is_a_grid_or_a_search_and_knows_its_points():
    grid = SearchSpace(grid=(("a", (1, 2, 3)), ("b", ("x", "y"))))
    assert grid.size == 6 and grid.names == ["a", "b"]
    assert grid.probe_points() == [
        {"a": 1, "b": "x"}, {"a": 2, "b": "x"}, {"a": 3, "b": "x"}, {"a": 1, "b": "x"}, {"a": 1, "b": "y"},
    ]  # fmt: skip
    search = SearchSpace(search=(("lr", ("loguniform", 1e-4, 1e-2)), ("n", ("choice", 8, 16))), samples=5)
    assert search.size == 5 and search.probe_points() == [{"lr": 1e-4, "n": 8}]
    assert SearchSpace(fixed=(("seed", 3),)).probe_points() == [{}]


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"grid": (("a", (1,)),), "search": (("b", ("choice", 1)),)}, "not both"),
        ({"grid": (("a", (1,)), ("a", (2,)))}, "swept twice: a"),
        ({"grid": (("a", ()),)}, "--grid a= has no values"),
        ({"search": (("a", ("choice", 1)),), "samples": 0}, "samples must be a positive integer"),
    ],
)
def test_a_bad_space_is_one_error(kwargs, message):
    with pytest.raises(RunError, match=message):
        SearchSpace(**kwargs)


def test_a_sweep_spec_fills_in_its_direction_and_rerun_seed_and_its_json_is_stable():
    spec = SweepSpec(agent="oracle", protocol=PROTOCOL, grid=(("gain", (0.05, 0.7)),), objective="error_mean")
    assert spec.mode == "min" and spec.confirm_seed == 1100
    data = spec.to_dict()
    assert data["grid"] == {"gain": [0.05, 0.7]} and data["samples"] is None
    assert json.loads(json.dumps(data)) == data  # what sweep.json holds and --resume compares


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({}, "give either --grid or --search"),
        ({"grid": (("gain", (1,)),), "fixed_options": (("gain", 2),)}, "'gain' is both swept and fixed"),
        ({"grid": (("gain", (1,)),), "objective": "speed"}, "expected \\[CONDITION.\\]METRIC"),
        ({"grid": (("gain", (1,)),), "objective": "moving_tool.accuracy"}, "not in the protocol"),
        ({"grid": (("gain", (1,)),), "mode": "best"}, "expected max or min"),
        ({"grid": (("gain", (1,)),), "confirm": -1}, "confirm must be a non-negative integer"),
    ],
)
def test_a_bad_sweep_spec_is_one_error(kwargs, message):
    with pytest.raises(RunError, match=message):
        SweepSpec(agent="oracle", protocol=PROTOCOL, **kwargs)


def test_the_objective_is_one_condition_or_the_mean_over_conditions():
    summary = {"static": {"overall": {"accuracy": 0.5}}, "moving_ball": {"overall": {"accuracy": 0.25}}}
    assert objective_value(summary, "accuracy") == 0.375
    assert objective_value(summary, "static.accuracy") == 0.5
    assert objective_value({"static": {"overall": {"time_mean": None}}}, "time_mean") is None


def test_the_report_ranks_the_points_marks_the_reruns_and_leaves_no_temporary(tmp_path):
    spec = SweepSpec(agent="oracle", protocol=PROTOCOL, grid=(("gain", (0.05, 0.7)),), objective="error_mean")
    points = [
        SweepPoint(
            {"gain": 0.7}, 12.5, str(tmp_path / "points" / "a"), {}, 13.0, str(tmp_path / "confirm" / "a")
        ),
        SweepPoint({"gain": 0.05}, None, str(tmp_path / "points" / "b"), {}),
    ]
    write_reports(spec, tmp_path, points)
    table = (tmp_path / TABLE_FILE).read_text()
    assert "| 1 | 0.7 | 12.5 | 13 | a |" in table and "| 2 | 0.05 | - |  | b |" in table
    stored = json.loads((tmp_path / RESULTS_FILE).read_text())
    assert stored["sweep"] == spec.to_dict()
    assert stored["points"] == [
        points[0].to_dict(),
        {"params": {"gain": 0.05}, "objective": None, "run": points[1].run},
    ]
    assert (tmp_path / PLOT_FILE).read_bytes()[:4] == b"\x89PNG"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([TABLE_FILE, RESULTS_FILE, PLOT_FILE])


def test_training_trials_rank_by_the_objective_with_unscored_ones_last(tmp_path):
    from baselines.rl.tune import TrainingTrials, _trials_table, tuning_score
    from toolreach_env.benchmark.tuning import TrialOutcome

    assert tuning_score({"success": 0.5, "picked": 1.0, "error": 100.0}) == pytest.approx(0.59)
    outcomes = [
        TrialOutcome({"seed": 0}, {"steps": 64, "success": 0.0, "score": 0.05}),
        TrialOutcome({"seed": 1}, {"steps": 64, "success": math.nan, "score": math.nan}),
        TrialOutcome({"seed": 2}, {"steps": 64, "success": 0.0, "score": 0.08}),
    ]
    trials = TrainingTrials("ppo", tmp_path.resolve(), (0, 1, 2), SearchSpace(), objective="score")
    rows = trials.rows(outcomes)
    assert [r["seed"] for r in rows] == [2, 0, 1]
    assert rows[0]["run"] == str(tmp_path.resolve() / "default" / "seed2")
    table = _trials_table(rows, tmp_path, "score").splitlines()
    assert table[0] == "| seed | env steps | last evaluation success | score | run |"
    assert table[2] == f"| 2 | 64 | 0.000 | 0.0800 | {tmp_path / 'default' / 'seed2'} |"
    assert table[4].startswith("| 1 | 64 | - | - |")


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"seeds": (0, 0)}, "--seeds must be distinct, got 0 0"),
        (
            {"seeds": (0, 1), "space": SearchSpace(search=(("gamma", ("choice", 0.9, 0.99)),))},
            "one --seeds value",
        ),
        ({"space": SearchSpace(grid=(("seed", (1, 2)),))}, "the seed is not a hyperparameter"),
        ({"objective": "return"}, "objective='return' is invalid: expected one of success, score"),
        ({"scheduler": "pbt"}, "scheduler='pbt' is invalid"),
    ],
)
def test_bad_training_trials_are_one_error_before_anything_runs(tmp_path, kwargs, message):
    from baselines.rl.tune import TrainingTrials

    request = {"algo": "ppo", "out": tmp_path, "seeds": (0,), "space": SearchSpace(), **kwargs}
    with pytest.raises(RunError, match=message):
        TrainingTrials(**request)


@pytest.mark.parametrize(
    "kind, name",
    [("fifo", "FIFOScheduler"), ("asha", "AsyncHyperBandScheduler"), ("median", "MedianStoppingRule")],
)
def test_each_scheduler_name_builds_tunes_scheduler(kind, name):
    pytest.importorskip("ray")
    from toolreach_env.benchmark.tuning import Scheduler

    assert type(Scheduler(kind, "steps", max_t=4096, grace=0).build()).__name__ == name


def test_an_unknown_scheduler_is_one_error():
    from toolreach_env.benchmark.tuning import Scheduler

    with pytest.raises(RunError, match="scheduler='pbt' is invalid: expected one of fifo, asha, median"):
        Scheduler("pbt")


@pytest.mark.parametrize("vec_env, cpus", [("subproc", 8), ("batched", 1)])
def test_a_training_trial_reserves_a_cpu_per_process_it_trains_with(tmp_path, vec_env, cpus):
    from baselines.rl.tune import TrainingTrials

    trials = TrainingTrials(
        "ppo", tmp_path, (0, 1), SearchSpace(grid=(("gamma", (0.9, 0.99)),)), scheduler="asha"
    )
    spec = trials.tune_spec({"n_timesteps": 4096, "n_envs": 8, "vec_env": vec_env, "eval_freq": 1024})
    assert spec.resources == {"cpu": cpus} and spec.folder == tmp_path / "tune" / "train"
    assert spec.scheduler.max_t == 4096 and spec.scheduler.grace == 1024
    assert spec.space.grid == (("seed", (0, 1)), ("gamma", (0.9, 0.99)))

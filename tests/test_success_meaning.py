"""One meaning of success: ``info["is_success"]`` at an episode's last step is the benchmark's success.

The benchmark scores a trial by the tip-ball distance averaged over its last 300 steps (and
the grasp); stable-baselines3's ``Monitor`` and ``EvalCallback``, rl-zoo3 and the batched
envs' final infos read ``is_success`` at the last step. The same trials are played through
each of those paths and compared with the benchmark's own records.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest

from toolreach_env.benchmark.agents import load_agent
from toolreach_env.benchmark.episode import BatchRunner
from toolreach_env.benchmark.policy import SeedablePolicy
from toolreach_env.benchmark.protocol import ProtocolConfig, TrialSpec, make_trials, trial_metrics
from toolreach_env.env import ToolReachEnv
from toolreach_env.success import FINAL_WINDOW, RunningSuccess, RunningSuccessBatch
from toolreach_env.vector import ToolReachVectorEnv

N_STEPS = 300  # the oracle has grasped by then, and is on the ball in some trials only
IDS = {"static": "toolreach/ToolReachStatic-v0", "moving_ball": "toolreach/ToolReachMovingBall-v0"}


class ZeroPolicy:
    """Never moves: never grasps, so every episode fails."""

    obs_mode = "dict"

    def reset(self, obs: Any) -> None:
        pass

    def act(self, obs: Any) -> np.ndarray:
        return np.zeros((len(obs["touch"]), 4))


def make_zero_policy(batch_size: int, env_kwargs: Any, **options: Any) -> ZeroPolicy:
    return ZeroPolicy()


AGENTS = {"oracle": "oracle", "random": "random", "zero": make_zero_policy}


def _policy(agent: str, size: int, condition: str, specs: Sequence[TrialSpec]) -> Any:
    """A fresh policy for ``specs``, seeded as the benchmark's episode loop seeds it."""
    policy = load_agent(AGENTS[agent]).make(size, {"condition": condition})
    if isinstance(policy, SeedablePolicy):
        policy.seed([spec.seed for spec in specs])
    return policy


def _benchmark_success(agent: str, condition: str, n_trials: int) -> tuple[list[TrialSpec], list[bool]]:
    """The protocol's trials of ``condition`` and the benchmark's success of each."""
    protocol = ProtocolConfig.create(conditions=(condition,), n_trials=n_trials, n_steps=N_STEPS)
    specs = make_trials(protocol)
    runner = BatchRunner(protocol, load_agent(AGENTS[agent]))
    records = runner.run_batch(specs)
    runner.close()
    return specs, [record["success"] for record in records]


class _Predictor:
    """A benchmark policy where stable-baselines3's ``evaluate_policy`` expects a model."""

    def __init__(self, policy: Any) -> None:
        self.policy = policy

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ):
        if episode_start is not None and np.all(episode_start):
            self.policy.reset(observation)
        return np.asarray(self.policy.act(observation)), None


def _through_sb3(agent: str, condition: str, specs: Sequence[TrialSpec]) -> tuple[list[bool], list[bool]]:
    """Each trial as an rl-zoo3 env (``make_vec_env`` + ``Monitor(info_keywords=("is_success",))``),
    evaluated by ``evaluate_policy`` with ``EvalCallback``'s success logger: what the Monitor
    wrote and what the callback counted."""
    from stable_baselines3.common.callbacks import EvalCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy

    monitored, counted = [], []
    for spec in specs:
        venv = make_vec_env(
            IDS[condition],
            n_envs=1,
            env_kwargs={"max_episode_steps": N_STEPS},
            monitor_kwargs={"info_keywords": ("is_success",)},
        )
        callback = EvalCallback(venv, n_eval_episodes=1, warn=False)
        venv.seed(spec.seed)
        venv.set_options(spec.reset_options())

        def log(locals_: dict[str, Any], globals_: dict[str, Any], callback: Any = callback) -> None:
            callback._log_success_callback(locals_, globals_)  # noqa: SLF001 - EvalCallback's own reader
            if locals_["done"]:
                monitored.append(bool(locals_["info"]["episode"]["is_success"]))

        _, lengths = evaluate_policy(
            _Predictor(_policy(agent, 1, condition, [spec])),
            venv,
            n_eval_episodes=1,
            callback=log,
            return_episode_rewards=True,
        )
        assert lengths == [N_STEPS]
        counted += [bool(value) for value in callback._is_success_buffer]  # noqa: SLF001
        venv.close()
    return monitored, counted


def _through_vector_env(
    agent: str, condition: str, specs: Sequence[TrialSpec]
) -> tuple[list[bool], list[bool]]:
    """The trials in one batched env truncating at ``N_STEPS``: ``final_info["is_success"]``,
    and the last step's per-step ``success_now``."""
    vec = ToolReachVectorEnv(len(specs), condition, max_episode_steps=N_STEPS, obs_mode="dict")
    obs, _ = vec.reset(seed=[spec.seed for spec in specs], options=[spec.reset_options() for spec in specs])
    policy = _policy(agent, len(specs), condition, specs)
    policy.reset(obs)
    for _ in range(N_STEPS):
        obs, _, _, truncated, info = vec.step(np.asarray(policy.act(obs)))
    assert truncated.all()
    finals = info["final_info"]
    vec.close()
    return [bool(final["is_success"]) for final in finals], [bool(final["success_now"]) for final in finals]


CASES = [
    ("oracle", "static", 9),
    ("oracle", "moving_ball", 9),
    ("random", "static", 3),
    ("zero", "moving_ball", 3),
]


@pytest.mark.parametrize(("agent", "condition", "n_trials"), CASES)
def test_the_batched_envs_final_is_success_is_the_benchmarks_success(agent, condition, n_trials):
    specs, benchmark = _benchmark_success(agent, condition, n_trials)
    final, last_step = _through_vector_env(agent, condition, specs)
    assert final == benchmark
    if agent == "oracle":  # successes and failures, and trials the last step alone would score wrong
        assert any(benchmark) and not all(benchmark)
        assert last_step != benchmark
    else:
        assert not any(benchmark)


@pytest.mark.parametrize(("agent", "condition", "n_trials"), [c for c in CASES if c[0] != "random"])
def test_zoo_monitor_and_eval_callback_success_rates_are_the_benchmarks(agent, condition, n_trials):
    pytest.importorskip("stable_baselines3")
    specs, benchmark = _benchmark_success(agent, condition, n_trials)
    monitored, counted = _through_sb3(agent, condition, specs)
    assert monitored == counted == benchmark
    assert np.mean(monitored) == np.mean(benchmark)


def test_training_adapter_reports_the_benchmarks_success_at_each_episode_end():
    """baselines.rl's BatchedVecEnv (what `toolreach train` steps) in lockstep with the same
    trials in a dict-observation batched env driven by the oracle."""
    pytest.importorskip("stable_baselines3")
    from baselines.rl.batched import BatchedVecEnv

    specs, benchmark = _benchmark_success("oracle", "static", 9)
    options = [spec.reset_options() for spec in specs]
    adapter = BatchedVecEnv(len(specs), ("static",), {}, N_STEPS)
    adapter.seed(0)
    adapter.set_options(options)
    adapter.reset()
    twin = ToolReachVectorEnv(
        len(specs), ("static",), max_episode_steps=N_STEPS, mix_single=True, obs_mode="dict"
    )
    obs, _ = twin.reset(seed=list(range(len(specs))), options=options)
    policy = _policy("oracle", len(specs), "static", specs)
    policy.reset(obs)
    for _ in range(N_STEPS):
        actions = np.asarray(policy.act(obs))
        obs, *_ = twin.step(actions)
        _, _, dones, infos = adapter.step(actions)
    assert dones.all()
    assert [info["is_success"] for info in infos] == benchmark
    adapter.close()
    twin.close()


def test_single_env_is_success_at_any_truncation_is_the_metric_of_that_many_steps():
    """Wherever a TimeLimit cuts the episode, the last step's is_success is the trial metric of it."""
    env = ToolReachEnv("static")
    spec = make_trials(ProtocolConfig.create(conditions=("static",), n_trials=1))[0]
    obs, info = env.reset(seed=spec.seed, options=spec.reset_options())
    assert info["is_success"] is False
    policy = _policy("oracle", 1, "static", [spec])
    policy.reset({key: value[None] for key, value in obs.items()})
    distances, grasps, values = [], [], []
    for _ in range(2 * FINAL_WINDOW + 50):
        obs, _, _, _, info = env.step(policy.act({key: value[None] for key, value in obs.items()})[0])
        distances.append(info["tip_to_ball"])
        grasps.append(info["grasped"])
        values.append(info["is_success"])
    expected = [trial_metrics(distances[:t], grasps[:t]).success for t in range(1, len(distances) + 1)]
    assert values == expected
    assert True in values and False in values


def _near_threshold_episodes() -> list[tuple[np.ndarray, np.ndarray]]:
    """Distances within a few ulps of 100 px, where a running sum and NumPy's mean round apart."""
    rng = np.random.default_rng(5)
    episodes = []
    for length, grasp_at in ((40, 0), (650, 10), (930, 400)):
        distances = 100.0 + rng.integers(-3, 4, size=length) * np.spacing(100.0) * rng.integers(
            1, 50, size=length
        )
        distances[rng.random(length) < 0.2] = 100.0
        grasped = np.arange(length) >= grasp_at
        episodes.append((distances, grasped))
    return episodes


def test_running_success_is_the_benchmarks_rule_bit_for_bit_at_the_threshold():
    """Prefix by prefix, single and batched running forms give trial_metrics' success, also
    where a plain running mean would not."""
    episodes = _near_threshold_episodes()
    batch = RunningSuccessBatch(len(episodes))
    naive_wrong = 0
    longest = max(len(d) for d, _ in episodes)
    singles = [RunningSuccess() for _ in episodes]
    for t in range(longest):
        live = [i for i, (d, _) in enumerate(episodes) if t < len(d)]
        step_d = np.array(
            [episodes[i][0][t] if t < len(episodes[i][0]) else 1e4 for i in range(len(episodes))]
        )
        step_g = np.array(
            [bool(episodes[i][1][t]) if t < len(episodes[i][1]) else False for i in range(len(episodes))]
        )
        batched = batch.update(step_d, step_g)
        for i in live:
            distances, grasped = episodes[i]
            expected = trial_metrics(distances[: t + 1], grasped[: t + 1]).success
            assert singles[i].update(float(distances[t]), bool(grasped[t])) is expected
            assert bool(batched[i]) is expected
            window = distances[max(0, t + 1 - FINAL_WINDOW) : t + 1]
            naive_wrong += bool(grasped[t]) and (sum(window.tolist()) / len(window) < 100.0) != expected
    assert naive_wrong > 0, "the episodes should reach cases a plain running mean gets wrong"


def test_reset_starts_a_new_episode():
    tracker, batch = RunningSuccess(), RunningSuccessBatch(2)
    for _ in range(5):
        assert tracker.update(10.0, True)
        batch.update(np.array([10.0, 10.0]), np.array([True, True]))
    tracker.reset()
    batch.reset(1)
    assert tracker.update(500.0, True) is False
    assert batch.update(np.array([500.0, 500.0]), np.array([True, True])).tolist() == [True, False]

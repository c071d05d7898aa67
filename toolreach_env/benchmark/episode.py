"""The one episode loop: a policy drives a batch of envs through benchmark trials.

:func:`play_episodes` is the loop itself (reset the batch to its trials, then one ``act``
call per env step for the whole batch), yielding after every step. The batch is one env
object stepping ``B`` envs at once (:class:`EnvBatch`): for the ToolReach world
(:data:`DEFAULT_ENV`) a :class:`~toolreach_env.vector.ToolReachVectorEnv`, for an env class
of your own a :class:`SyncEnvBatch` of single envs (:func:`make_env_batch` builds either).
:class:`BatchRunner` runs batches of trials through the loop and turns them into records;
:func:`play_trial` runs one trial through it for videos and traces.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from toolreach_env import MAX_EPISODE_STEPS
from toolreach_env.benchmark.agents import Agent, AgentLike, load_agent
from toolreach_env.benchmark.errors import RunInterrupted
from toolreach_env.benchmark.policy import (
    Policy,
    SeedablePolicy,
    SummarizingPolicy,
    obs_mode_of,
    stack_observations,
)
from toolreach_env.benchmark.progress import progress as progress_report
from toolreach_env.benchmark.protocol import (
    DEFAULT_N_TRIALS,
    MAX_STEPS,
    ProtocolConfig,
    TrialSpec,
    make_record,
    make_trial,
    trial_metrics,
)
from toolreach_env.conditions import CONDITIONS

__all__ = [
    "DEFAULT_ENV",
    "BatchRunner",
    "EnvBatch",
    "SyncEnvBatch",
    "TrialRef",
    "TrialStep",
    "import_attribute",
    "make_env_batch",
    "play_episodes",
    "play_trial",
]

DEFAULT_ENV = "toolreach_env.env:ToolReachEnv"
"""The env of the benchmark, as ``"module:attribute"``: the ToolReach world, stepped batched."""
STOP_CHECK_EVERY = 256
"""Steps between two looks at the stop flag of a worker."""


def import_attribute(spec: str) -> Any:
    """The object named by ``"module:attribute"``."""
    module_name, _, attr = spec.partition(":")
    return getattr(importlib.import_module(module_name), attr)


@runtime_checkable
class EnvBatch(Protocol):
    """``B`` envs stepped as one: what the episode loop resets and steps.

    ``reset(seed=[...], options=[...])`` takes one seed and one options dict per env;
    observations are batched (leading axis ``B``); ``info`` maps each key to an array of
    ``B`` values. :class:`~toolreach_env.vector.ToolReachVectorEnv` is one, and so is
    :class:`SyncEnvBatch`.
    """

    def reset(
        self, *, seed: Sequence[int] | None = None, options: Sequence[Mapping[str, Any]] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset every env; ``(batched observation, batched info)``."""

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        """Step every env with its row of ``(B, 4)`` actions."""

    def scene_state(self, index: int) -> dict[str, np.ndarray]:
        """The true scene of env ``index`` for drawing (as ``ToolReachEnv.scene_state``)."""

    def close(self) -> None:
        """Release the envs."""


class SyncEnvBatch:
    """Single envs (``gym.Env``) stepped one after the other as one :class:`EnvBatch`.

    For an env class of your own given as ``RunConfig.env``; the ToolReach world runs as a
    :class:`~toolreach_env.vector.ToolReachVectorEnv` instead.
    """

    def __init__(self, envs: Sequence[Any]) -> None:
        if not envs:
            raise ValueError("SyncEnvBatch needs at least one env")
        self.envs = list(envs)

    def reset(
        self, *, seed: Sequence[int] | None = None, options: Sequence[Mapping[str, Any]] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        seeds = list(seed) if seed is not None else [None] * len(self.envs)
        given = list(options) if options is not None else [None] * len(self.envs)
        results = [env.reset(seed=s, options=o) for env, s, o in zip(self.envs, seeds, given, strict=True)]
        return stack_observations([r[0] for r in results]), _stack_infos([r[1] for r in results])

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        results = [env.step(action) for env, action in zip(self.envs, actions, strict=True)]
        obs, reward, terminated, truncated, infos = zip(*results, strict=True)
        return (
            stack_observations(obs),
            np.array(reward),
            np.array(terminated),
            np.array(truncated),
            _stack_infos(infos),
        )

    def scene_state(self, index: int) -> dict[str, np.ndarray]:
        state: dict[str, np.ndarray] = self.envs[index].unwrapped.scene_state()
        return state

    def close(self) -> None:
        for env in self.envs:
            env.close()


def _stack_infos(infos: Sequence[Mapping[str, Any]]) -> dict[str, np.ndarray]:
    """Per-env info dicts as one dict of arrays (the keys every env gives)."""
    keys = [key for key in infos[0] if all(key in info for info in infos[1:])]
    return {key: np.array([info[key] for info in infos]) for key in keys}


def make_env_batch(
    env: str, condition: str, size: int, obs_mode: str, env_kwargs: Mapping[str, Any]
) -> EnvBatch:
    """``size`` envs of ``condition`` as one batch: the ToolReach world batched, or ``env``'s class.

    Args:
        env: :data:`DEFAULT_ENV` or another env class as ``"module:attribute"``.
        condition: the trials' condition.
        size: envs in the batch.
        obs_mode: the policy's observation mode.
        env_kwargs: the protocol's env arguments.

    Raises:
        ValueError, TypeError: the env rejects its arguments.
    """
    if env == DEFAULT_ENV:
        from toolreach_env.vector import ToolReachVectorEnv

        batch: EnvBatch = ToolReachVectorEnv(
            size,
            condition=condition,
            max_episode_steps=None,
            autoreset_mode="disabled",
            obs_mode=obs_mode,
            **env_kwargs,
        )
        return batch
    env_class = import_attribute(env)
    return SyncEnvBatch(
        [env_class(condition=condition, obs_mode=obs_mode, **env_kwargs) for _ in range(size)]
    )


def play_episodes(
    policy: Policy,
    envs: EnvBatch | Sequence[Any],
    specs: Sequence[TrialSpec],
    n_steps: int,
    *,
    label: str = "policy",
) -> Iterator[tuple[int, dict[str, np.ndarray]]]:
    """Run ``specs`` on the batch ``envs`` with ``policy``; yield ``(t, info)`` after each step.

    ``envs`` is an :class:`EnvBatch` of ``len(specs)`` envs (or a sequence of single envs,
    stepped as a :class:`SyncEnvBatch`); ``info`` holds each info key as an array of one
    value per trial. Every env is reset to its trial's seed and layout; a
    :class:`~toolreach_env.benchmark.policy.SeedablePolicy` gets one seed per trial first,
    so its randomness does not depend on the batch it runs in.

    Raises:
        ValueError: the policy returned actions of the wrong shape (``label`` names it).
    """
    batch = envs if isinstance(envs, EnvBatch) else SyncEnvBatch(envs)
    size = len(specs)
    obs, _ = batch.reset(seed=[spec.seed for spec in specs], options=[spec.reset_options() for spec in specs])
    if isinstance(policy, SeedablePolicy):
        policy.seed([spec.seed for spec in specs])
    policy.reset(obs)
    for t in range(n_steps):
        actions = np.asarray(policy.act(obs))
        if actions.shape != (size, 4):
            raise ValueError(
                f"policy {label!r} returned actions of shape {actions.shape}, expected {(size, 4)}"
            )
        obs, _, _, _, info = batch.step(actions)
        yield t, info


@dataclass
class BatchRunner:
    """Runs batches of trials in one process, keeping env batches and policy instances for reuse.

    Attributes:
        protocol: the trials' protocol (steps, metrics, env arguments).
        agent: the agent (:func:`~toolreach_env.benchmark.agents.load_agent`).
        options: keyword options of the agent's factory.
        env: the env class as ``"module:attribute"`` (:func:`make_env_batch`).
        stop_check: polled every :data:`STOP_CHECK_EVERY` steps; True stops the batch with
            :class:`~toolreach_env.benchmark.errors.RunInterrupted`.
    """

    protocol: ProtocolConfig
    agent: Agent
    options: Mapping[str, Any] = field(default_factory=dict)
    env: str = DEFAULT_ENV
    stop_check: Callable[[], bool] = lambda: False
    _policies: dict[tuple[str, int], Policy] = field(default_factory=dict)
    _envs: dict[tuple[str, int], EnvBatch] = field(default_factory=dict)

    def _env_kwargs(self, condition: str) -> dict[str, Any]:
        return {"condition": condition, **self.protocol.env_kwargs_dict}

    def _policy(self, condition: str, size: int) -> Policy:
        key = (condition, size)
        if key not in self._policies:
            self._policies[key] = self.agent.make(size, self._env_kwargs(condition), **self.options)
        return self._policies[key]

    def _env_batch(self, condition: str, size: int, obs_mode: str) -> EnvBatch:
        key = (condition, size)
        if key not in self._envs:
            kwargs = self.protocol.env_kwargs_dict
            self._envs[key] = make_env_batch(self.env, condition, size, obs_mode, kwargs)
        return self._envs[key]

    def close(self) -> None:
        """Close every cached env batch."""
        for batch in self._envs.values():
            batch.close()
        self._envs.clear()

    def run_batch(self, specs: Sequence[TrialSpec]) -> list[dict[str, Any]]:
        """Run the trials ``specs`` (one condition) together; return their records."""
        condition = specs[0].condition
        if any(s.condition != condition for s in specs):
            raise ValueError("a batch must hold trials of one condition")
        size, n_steps = len(specs), self.protocol.n_steps
        policy = self._policy(condition, size)
        batch = self._env_batch(condition, size, obs_mode_of(policy))
        tip_to_ball = np.empty((n_steps, size), dtype=np.float64)
        grasped = np.empty((n_steps, size), dtype=bool)
        grip = np.full((n_steps, size), np.nan)
        for t, info in play_episodes(policy, batch, specs, n_steps, label=self.agent.label):
            tip_to_ball[t] = info["tip_to_ball"]
            grasped[t] = info["grasped"]
            if "grip_angle" in info:
                grip[t] = info["grip_angle"]
            if t % STOP_CHECK_EVERY == STOP_CHECK_EVERY - 1 and self.stop_check():
                raise RunInterrupted("stopped")
        return self._records(specs, tip_to_ball, grasped, grip, policy)

    def _records(
        self,
        specs: Sequence[TrialSpec],
        tip_to_ball: np.ndarray,
        grasped: np.ndarray,
        grip: np.ndarray,
        policy: Policy,
    ) -> list[dict[str, Any]]:
        """The trials' records from their per-step ``(n_steps, B)`` distances, grasps and grip angles."""
        protocol = self.protocol
        records = [
            make_record(
                spec,
                trial_metrics(
                    tip_to_ball[:, i],
                    grasped[:, i],
                    success_distance=protocol.success_distance,
                    final_window=protocol.final_window,
                    curve_bins=protocol.curve_bins,
                    grip_angle=grip[:, i],
                ),
            )
            for i, spec in enumerate(specs)
        ]
        if isinstance(policy, SummarizingPolicy):  # the agent's own end state per trial, stored as it is
            for record, summary in zip(records, policy.episode_summary(), strict=True):
                record["agent_summary"] = summary
        return records


@dataclass(frozen=True)
class TrialRef:
    """One benchmark trial by reference, laid out exactly as a run lays it out.

    Attributes:
        condition: one of :data:`~toolreach_env.conditions.CONDITIONS`.
        trial: the trial's index in its condition; its speed level is ``trial mod 9``.
        n_trials: trials per condition of the protocol the index refers to.
        steps: env steps to run.
        seed: the protocol's base seed.
        env_kwargs: extra env arguments, as for ``toolreach evaluate --env``.

    Raises:
        ValueError: unknown condition, ``trial`` outside ``[0, n_trials)``, ``steps <= 0``.
    """

    condition: str
    trial: int = 0
    n_trials: int = DEFAULT_N_TRIALS
    steps: int = MAX_EPISODE_STEPS
    seed: int = 0
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.condition not in CONDITIONS:
            raise ValueError(
                f"condition={self.condition!r} is invalid: expected one of {', '.join(CONDITIONS)}"
            )
        if not 0 <= self.trial < self.n_trials:
            raise ValueError(
                f"trial={self.trial} is out of range: expected an index in [0, {self.n_trials - 1}]"
            )
        if not 0 < self.steps <= MAX_STEPS:
            raise ValueError(f"steps={self.steps} is invalid: expected an integer in [1, {MAX_STEPS}]")

    def protocol(self) -> ProtocolConfig:
        """The one-condition protocol the trial belongs to."""
        return ProtocolConfig.create(
            dict(self.env_kwargs),
            conditions=(self.condition,),
            n_trials=self.n_trials,
            n_steps=self.steps,
            seed=self.seed,
        )

    def spec(self) -> TrialSpec:
        """The trial's layout and seed."""
        return make_trial(self.protocol(), self.condition, self.trial)


@dataclass(frozen=True)
class TrialStep:
    """One step of :func:`play_trial`: the step index, the batch of one after it, its info.

    Attributes:
        t: the step index (0-based).
        env: the :class:`EnvBatch` of one env running the trial.
        policy: the batch-of-one policy.
        spec: the trial.
        info: the env's info after the step, one value per key.
    """

    t: int
    env: EnvBatch
    policy: Policy
    spec: TrialSpec
    info: dict[str, Any]

    def scene_state(self) -> dict[str, np.ndarray]:
        """The true scene after the step, for drawing (as ``ToolReachEnv.scene_state``)."""
        return self.env.scene_state(0)


def play_trial(
    agent: AgentLike,
    ref: TrialRef,
    *,
    agent_options: Mapping[str, Any] | None = None,
    progress: bool = False,
    desc: str | None = None,
) -> Iterator[TrialStep]:
    """Run the trial ``ref`` with a batch-of-one policy of ``agent``, yielding after every step.

    Videos and traces use this loop; the trial runs in the benchmark's env batch of one.

    Raises:
        AgentNotFoundError: unknown agent.
    """
    resolved = load_agent(agent)
    spec = ref.spec()
    policy = resolved.make(1, {"condition": ref.condition, **ref.env_kwargs}, **dict(agent_options or {}))
    batch = make_env_batch(DEFAULT_ENV, ref.condition, 1, obs_mode_of(policy), ref.env_kwargs)
    try:
        label = desc or f"{resolved.label} {ref.condition} #{ref.trial}"
        with progress_report(ref.steps, desc=label, enabled=progress, unit="step") as bar:
            for t, info in play_episodes(policy, batch, [spec], ref.steps, label=resolved.label):
                bar.update(1)
                yield TrialStep(t, batch, policy, spec, _first_row(info))
    finally:
        batch.close()


def _first_row(info: Mapping[str, Any]) -> dict[str, Any]:
    """The info of env 0 of a batched info, as plain Python values (Gymnasium's masks dropped)."""
    return {key: np.asarray(value)[0].item() for key, value in info.items() if not key.startswith("_")}

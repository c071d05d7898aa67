"""The one episode loop: a policy drives a batch of envs through benchmark trials.

:func:`play_episodes` is the loop itself (reset every env to its trial, then one ``act``
call per env step for the whole batch), yielding after every step. :class:`BatchRunner`
runs batches of trials through it and turns them into records; :func:`play_trial` runs one
trial through it for videos and traces.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from toolreach_env.benchmark.agents import load_factory
from toolreach_env.benchmark.errors import RunInterrupted
from toolreach_env.benchmark.policy import Policy, stack_observations
from toolreach_env.benchmark.progress import progress as progress_report
from toolreach_env.benchmark.protocol import (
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
    "TrialRef",
    "TrialStep",
    "import_attribute",
    "play_episodes",
    "play_trial",
]

DEFAULT_ENV = "toolreach_env.env:ToolReachEnv"
"""The env class the benchmark builds, as ``"module:attribute"``."""
STOP_CHECK_EVERY = 256
"""Steps between two looks at the stop flag of a worker."""


def import_attribute(spec: str) -> Any:
    """The object named by ``"module:attribute"``."""
    module_name, _, attr = spec.partition(":")
    return getattr(importlib.import_module(module_name), attr)


def play_episodes(
    policy: Policy, envs: Sequence[Any], specs: Sequence[TrialSpec], n_steps: int, *, label: str = "policy"
) -> Iterator[tuple[int, list[dict[str, Any]]]]:
    """Run ``specs`` on ``envs`` (one each) with ``policy``; yield ``(t, infos)`` after each step.

    Every env is reset to its trial's seed and layout; a policy with a ``seed`` hook gets
    one seed per trial first, so its randomness does not depend on the batch it runs in.

    Raises:
        ValueError: the policy returned actions of the wrong shape (``label`` names it).
    """
    size = len(specs)
    first = [
        env.reset(seed=spec.seed, options=spec.reset_options())[0]
        for env, spec in zip(envs, specs, strict=True)
    ]
    obs = stack_observations(first)
    seed = getattr(policy, "seed", None)
    if callable(seed):
        seed([spec.seed for spec in specs])
    policy.reset(obs)
    for t in range(n_steps):
        actions = np.asarray(policy.act(obs))
        if actions.shape != (size, 4):
            raise ValueError(
                f"policy {label!r} returned actions of shape {actions.shape}, expected {(size, 4)}"
            )
        step_obs, infos = [], []
        for env, action in zip(envs, actions, strict=True):
            o, _, _, _, info = env.step(action)
            step_obs.append(o)
            infos.append(info)
        obs = stack_observations(step_obs)
        yield t, infos


@dataclass
class BatchRunner:
    """Runs batches of trials in one process, keeping envs and policy instances for reuse.

    Attributes:
        protocol: the trials' protocol (steps, metrics, env arguments).
        agent: agent name or ``"module:factory"``.
        options: keyword options of the agent's factory.
        env: the env class as ``"module:attribute"``.
        stop_check: polled every :data:`STOP_CHECK_EVERY` steps; True stops the batch with
            :class:`~toolreach_env.benchmark.errors.RunInterrupted`.
    """

    protocol: ProtocolConfig
    agent: str
    options: Mapping[str, Any] = field(default_factory=dict)
    env: str = DEFAULT_ENV
    stop_check: Callable[[], bool] = lambda: False
    _factory: Any = None
    _env_cls: Any = None
    _policies: dict[tuple[str, int], Policy] = field(default_factory=dict)
    _envs: dict[str, list[Any]] = field(default_factory=dict)

    def _env_kwargs(self, condition: str) -> dict[str, Any]:
        return {"condition": condition, **self.protocol.env_kwargs_dict}

    def _policy(self, condition: str, size: int) -> Policy:
        key = (condition, size)
        if key not in self._policies:
            if self._factory is None:
                self._factory = load_factory(self.agent)
            self._policies[key] = self._factory(size, self._env_kwargs(condition), **self.options)
        return self._policies[key]

    def _env_list(self, condition: str, size: int, obs_mode: str) -> list[Any]:
        if self._env_cls is None:
            self._env_cls = import_attribute(self.env)
        envs = self._envs.setdefault(condition, [])
        while len(envs) < size:
            envs.append(self._env_cls(obs_mode=obs_mode, **self._env_kwargs(condition)))
        return envs[:size]

    def close(self) -> None:
        """Close every cached env."""
        for envs in self._envs.values():
            for env in envs:
                env.close()
        self._envs.clear()

    def run_batch(self, specs: Sequence[TrialSpec]) -> list[dict[str, Any]]:
        """Run the trials ``specs`` (one condition) together; return their records."""
        condition = specs[0].condition
        if any(s.condition != condition for s in specs):
            raise ValueError("a batch must hold trials of one condition")
        protocol = self.protocol
        size, n_steps = len(specs), protocol.n_steps
        policy = self._policy(condition, size)
        envs = self._env_list(condition, size, getattr(policy, "obs_mode", "dict"))
        tip_to_ball = np.empty((n_steps, size), dtype=np.float64)
        grasped = np.empty((n_steps, size), dtype=bool)
        grip = np.full((n_steps, size), np.nan)
        for t, infos in play_episodes(policy, envs, specs, n_steps, label=self.agent):
            tip_to_ball[t] = [info["tip_to_ball"] for info in infos]
            grasped[t] = [info["grasped"] for info in infos]
            grip[t] = [info.get("grip_angle", np.nan) for info in infos]
            if t % STOP_CHECK_EVERY == STOP_CHECK_EVERY - 1 and self.stop_check():
                raise RunInterrupted("stopped")
        # an agent may describe its own end state per trial (e.g. a belief); stored as it is
        summaries = policy.episode_summary() if hasattr(policy, "episode_summary") else None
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
        if summaries is not None:
            for record, summary in zip(records, summaries, strict=True):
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
    n_trials: int = 150
    steps: int = 3000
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

    def spec(self) -> TrialSpec:
        """The trial's layout and seed."""
        protocol = ProtocolConfig.create(
            dict(self.env_kwargs),
            conditions=(self.condition,),
            n_trials=self.n_trials,
            n_steps=self.steps,
            seed=self.seed,
        )
        return make_trial(protocol, self.condition, self.trial)


@dataclass(frozen=True)
class TrialStep:
    """One step of :func:`play_trial`: the step index, the env after it, its info."""

    t: int
    env: Any
    policy: Policy
    spec: TrialSpec
    info: dict[str, Any]


def play_trial(
    agent: str,
    ref: TrialRef,
    *,
    agent_options: Mapping[str, Any] | None = None,
    progress: bool = False,
    desc: str | None = None,
) -> Iterator[TrialStep]:
    """Run the trial ``ref`` with a batch-of-one policy of ``agent``, yielding after every step.

    Videos and traces use this loop.

    Raises:
        AgentNotFoundError: unknown agent.
    """
    spec = ref.spec()
    kwargs = {"condition": ref.condition, **ref.env_kwargs}
    policy = load_factory(agent)(1, kwargs, **dict(agent_options or {}))
    env = import_attribute(DEFAULT_ENV)(obs_mode=getattr(policy, "obs_mode", "dict"), **kwargs)
    try:
        label = desc or f"{agent} {ref.condition} #{ref.trial}"
        with progress_report(ref.steps, desc=label, enabled=progress, unit="step") as bar:
            for t, infos in play_episodes(policy, [env], [spec], ref.steps, label=agent):
                bar.update(1)
                yield TrialStep(t, env, policy, spec, infos[0])
    finally:
        env.close()

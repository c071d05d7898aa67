"""The benchmark protocol: which trials a run faces and what is measured in each.

* :class:`ProtocolConfig` fixes what a run measures (conditions, trials, steps, base seed,
  env arguments). :func:`make_trials` turns it into :class:`TrialSpec` objects; each trial is
  fully determined by ``(condition, trial index, base seed)``, so every agent faces the same
  trials, and ``TrialSpec.reset_options()`` gives the env's ``reset(options=...)``.
* :func:`trial_metrics` computes the per-trial metrics from the per-step info of one trial;
  :func:`make_record` turns a trial and its metrics into the record a run directory stores.
  :mod:`toolreach_env.benchmark.stats` summarises records.

Trial layout. Trial ``k`` moves its moving object(s) at ``k mod 9`` px/step in a uniform
direction. An object that does not move (a static condition, or speed level 0) starts
where the task is possible: tool origin within ``0.9 x`` arm length of the base and over
100 px from it; ball within ``0.9 x (arm + tool)`` of the base. A moving object starts
uniformly in the arena, at least its size from the walls. Every object starts over 60 px
from the hand at the start angles, the tool fully inside the arena, the tool angle uniform.
With the env argument ``start_layout="arena"`` every object starts uniformly in the arena,
as a moving one does. The world's :func:`~toolreach_env.layout.sample_start` draws the layout, so env and
benchmark agree.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from toolreach_env import MAX_EPISODE_STEPS
from toolreach_env.conditions import (
    BENCHMARK_CONDITIONS,
    CONDITIONS,
    DEFAULT_GEOMETRY,
    SUCCESS_DISTANCE,
    moving,
)
from toolreach_env.layout import sample_start
from toolreach_env.success import FINAL_WINDOW, episode_success, final_error

__all__ = [
    "CONDITIONS",
    "CURVE_BINS",
    "DEFAULT_CONDITIONS",
    "DEFAULT_N_TRIALS",
    "FINAL_WINDOW",
    "MAX_STEPS",
    "MAX_TRIALS",
    "ProtocolConfig",
    "TRIAL_SPEEDS",
    "TrialMetrics",
    "TrialSpec",
    "make_record",
    "make_trial",
    "make_trials",
    "records_equal",
    "trial_metrics",
]

DEFAULT_CONDITIONS: tuple[str, ...] = BENCHMARK_CONDITIONS
"""The paper's three conditions (``static`` is a sanity condition, on request)."""
DEFAULT_N_TRIALS = 150
"""Trials per condition of the paper's protocol (the steps per trial: ``MAX_EPISODE_STEPS``)."""
CURVE_BINS = 30
"""Bins of a record's tip-ball distance curve."""
MAX_TRIALS = 100_000
"""Largest ``n_trials``: every trial of a run is laid out before the first one runs."""
MAX_STEPS = 100_000
"""Largest ``n_steps``: a batch keeps two values per step and trial until it ends."""
_GEOMETRY_KEYS = ("link_lengths", "tool_length", "arena_size", "start_angles")
"""The env arguments that trial layouts depend on."""


def _freeze(value: Any) -> Any:
    """Turn lists (e.g. from JSON) into tuples so that configurations compare and hash."""
    if isinstance(value, list | tuple):
        return tuple(_freeze(v) for v in value)
    return value


TRIAL_SPEEDS = ("tool_speed", "ball_speed")
"""Env arguments the protocol sets per trial (at reset), so that none may be given for the env."""


@dataclass(frozen=True)
class ProtocolConfig:
    """What a benchmark run measures. Two runs with equal configs face identical trials.

    Attributes:
        conditions: conditions to run, a subset of :data:`CONDITIONS`.
        n_trials: trials per condition (the paper: 150).
        n_steps: env steps per trial (the paper: 3000).
        seed: base seed of the trial layouts.
        env_kwargs: extra ``ToolReachEnv`` keyword arguments as sorted ``(name, value)``
            pairs (use :meth:`create` to pass a dict); ``condition`` and ``obs_mode`` are set
            by the runner.
        speed_levels: trial ``k`` moves at ``k mod speed_levels`` px/step.
        success_distance: tip-ball distance (px) that counts as reaching the ball.
        final_window: the last steps over which success and error are averaged.
        curve_bins: the tip-ball distance curve is stored as this many bin means.
    """

    conditions: tuple[str, ...] = DEFAULT_CONDITIONS
    n_trials: int = DEFAULT_N_TRIALS
    n_steps: int = MAX_EPISODE_STEPS
    seed: int = 0
    env_kwargs: tuple[tuple[str, Any], ...] = ()
    speed_levels: int = 9
    success_distance: float = SUCCESS_DISTANCE
    final_window: int = FINAL_WINDOW
    curve_bins: int = CURVE_BINS

    def __post_init__(self) -> None:
        object.__setattr__(self, "conditions", tuple(self.conditions))
        object.__setattr__(
            self, "env_kwargs", tuple(sorted((str(k), _freeze(v)) for k, v in self.env_kwargs))
        )
        if not self.conditions:
            raise ValueError("conditions must name at least one condition")
        for condition in self.conditions:
            if condition not in CONDITIONS:
                raise ValueError(f"unknown condition {condition!r}: use one of {', '.join(CONDITIONS)}")
        if len(set(self.conditions)) != len(self.conditions):
            raise ValueError(f"conditions repeat a condition: {self.conditions}")
        for name in ("n_trials", "n_steps", "speed_levels", "final_window", "curve_bins"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        for name, limit in (("n_trials", MAX_TRIALS), ("n_steps", MAX_STEPS)):
            if getattr(self, name) > limit:
                why = (
                    "the trials are laid out up front"
                    if name == "n_trials"
                    else "a batch keeps every step's distances"
                )
                raise ValueError(f"{name}={getattr(self, name)} is too large: at most {limit} ({why})")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")
        if not self.success_distance > 0:
            raise ValueError(f"success_distance must be > 0, got {self.success_distance!r}")
        for key, _ in self.env_kwargs:
            if key in ("condition", "obs_mode", "render_mode"):
                raise ValueError(f"env_kwargs may not set {key!r}: the runner sets it")
            if key in TRIAL_SPEEDS:
                raise ValueError(
                    f"env_kwargs may not set {key!r}: the protocol gives each trial its own speed (trial"
                    f" k moves at k mod speed_levels = {self.speed_levels} px/step); results by speed:"
                    " the summary's per-speed table (--by-speed)"
                )

    @classmethod
    def create(cls, env_kwargs: Mapping[str, Any] | None = None, **fields: Any) -> ProtocolConfig:
        """Build a config with ``env_kwargs`` given as a dict."""
        return cls(env_kwargs=tuple((env_kwargs or {}).items()), **fields)

    @property
    def env_kwargs_dict(self) -> dict[str, Any]:
        """The extra env arguments as a dict."""
        return dict(self.env_kwargs)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable dict (inverse of :meth:`from_dict`)."""
        data = asdict(self)
        data["conditions"] = list(self.conditions)
        data["env_kwargs"] = {k: v for k, v in self.env_kwargs}
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ProtocolConfig:
        """Rebuild a config written by :meth:`to_dict`."""
        fields = dict(data)
        env_kwargs = fields.pop("env_kwargs", {}) or {}
        return cls(env_kwargs=tuple(env_kwargs.items()), **fields)

    def geometry(self) -> dict[str, Any]:
        """Link lengths, tool length, arena size and start angles this config places against."""
        given = self.env_kwargs_dict
        return {key: given.get(key, getattr(DEFAULT_GEOMETRY, key)) for key in _GEOMETRY_KEYS}


@dataclass(frozen=True)
class TrialSpec:
    """One trial, fully determined by ``(condition, index, base seed)``.

    Positions are px in the env frame (origin at the arm base, y up), angles rad. Directions
    and speeds are ``None`` for an object that the condition keeps static.
    """

    condition: str
    index: int
    speed: float
    seed: int
    tool_pos: tuple[float, float]
    tool_angle: float
    ball_pos: tuple[float, float]
    tool_direction: float | None = None
    tool_speed: float | None = None
    ball_direction: float | None = None
    ball_speed: float | None = None
    start_angles: tuple[float, ...] | None = None  # degrees; only when the env's are "random"

    @property
    def key(self) -> tuple[str, int]:
        """``(condition, index)``: unique within a run."""
        return self.condition, self.index

    def reset_options(self) -> dict[str, Any]:
        """The ``options`` for ``ToolReachEnv.reset`` that lay out this trial."""
        options: dict[str, Any] = {
            "tool_pos": np.array(self.tool_pos, dtype=np.float64),
            "tool_angle": self.tool_angle,
            "ball_pos": np.array(self.ball_pos, dtype=np.float64),
        }
        if self.tool_speed is not None:
            options["tool_speed"] = self.tool_speed
            options["tool_direction"] = self.tool_direction
        if self.ball_speed is not None:
            options["ball_speed"] = self.ball_speed
            options["ball_direction"] = self.ball_direction
        if self.start_angles is not None:
            options["start_angles"] = np.array(self.start_angles, dtype=np.float64)
        return options

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable dict."""
        data = asdict(self)
        data["tool_pos"] = list(self.tool_pos)
        data["ball_pos"] = list(self.ball_pos)
        if self.start_angles is not None:
            data["start_angles"] = list(self.start_angles)
        return data


def make_trial(config: ProtocolConfig, condition: str, index: int) -> TrialSpec:
    """The trial ``index`` of ``condition`` (independent of every other trial).

    The layout is drawn by the world's :func:`toolreach_env.layout.sample_start` from a
    generator seeded by ``(base seed, condition, index)``, so the protocol and the env agree
    on where objects may start.
    """
    if condition not in CONDITIONS:
        raise ValueError(f"unknown condition {condition!r}: use one of {', '.join(CONDITIONS)}")
    sequence = np.random.SeedSequence(config.seed, spawn_key=(CONDITIONS.index(condition), index))
    env_seed = int(sequence.generate_state(1)[0])
    rng = np.random.default_rng(sequence)
    geometry = config.geometry()
    tool_moves, ball_moves = moving(condition)
    speed = float(index % config.speed_levels) if (tool_moves or ball_moves) else 0.0
    random_start = isinstance(geometry["start_angles"], str)
    if random_start:
        start_deg = rng.uniform(-180.0, 180.0, size=4)
    else:
        start_deg = np.asarray(geometry["start_angles"], dtype=np.float64)
    start = sample_start(
        rng,
        condition=condition,
        start_angles=np.deg2rad(start_deg),
        link_lengths=np.asarray(geometry["link_lengths"], dtype=np.float64),
        tool_length=float(geometry["tool_length"]),
        ball_radius=DEFAULT_GEOMETRY.ball_radius,
        arena_size=float(geometry["arena_size"]),
        tool_speed=speed if tool_moves else None,
        ball_speed=speed if ball_moves else None,
        layout=config.env_kwargs_dict.get("start_layout", "reachable"),
    )
    return TrialSpec(
        condition=condition,
        index=index,
        speed=speed,
        seed=env_seed,
        tool_pos=(float(start.tool_pos[0]), float(start.tool_pos[1])),
        tool_angle=start.tool_angle,
        ball_pos=(float(start.ball_pos[0]), float(start.ball_pos[1])),
        tool_direction=start.tool_direction if tool_moves else None,
        tool_speed=speed if tool_moves else None,
        ball_direction=start.ball_direction if ball_moves else None,
        ball_speed=speed if ball_moves else None,
        start_angles=tuple(float(a) for a in start_deg) if random_start else None,
    )


def make_trials(config: ProtocolConfig) -> list[TrialSpec]:
    """Every trial of ``config``, condition by condition, in trial order."""
    return [
        make_trial(config, condition, index)
        for condition in config.conditions
        for index in range(config.n_trials)
    ]


@dataclass(frozen=True)
class TrialMetrics:
    """The per-trial metrics.

    Attributes:
        picked: the tool was grasped during the trial.
        pick_step: env steps taken until the grasp (1-based), None if never grasped.
        success: picked and the mean tip-ball distance over the final window < threshold.
        time: env steps taken until first picked and tip-ball < threshold, None if never.
        error: mean tip-ball distance (px) over the final window.
        min_tip_ball: smallest tip-ball distance (px) of the trial.
        final_tip_ball: tip-ball distance (px) after the last step.
        curve: mean tip-ball distance (px) in ``curve_bins`` equal spans of the trial.
        grip_angle: the env's ``info["grip_angle"]`` (degrees) at the grasp, None if never
            grasped or not given (|angle| > 90: a reversed grip).
    """

    picked: bool
    pick_step: int | None
    success: bool
    time: int | None
    error: float
    min_tip_ball: float
    final_tip_ball: float
    curve: tuple[float, ...] = field(default=())
    grip_angle: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable dict."""
        data = asdict(self)
        data["curve"] = list(self.curve)
        return data


def trial_metrics(
    tip_to_ball: Sequence[float] | np.ndarray,
    grasped: Sequence[bool] | np.ndarray,
    *,
    success_distance: float = SUCCESS_DISTANCE,
    final_window: int = FINAL_WINDOW,
    curve_bins: int = CURVE_BINS,
    grip_angle: Sequence[float] | np.ndarray | None = None,
) -> TrialMetrics:
    """Metrics of one trial from its per-step ``info["tip_to_ball"]`` and ``info["grasped"]``.

    ``tip_to_ball[t]`` and ``grasped[t]`` are the values after env step ``t + 1``. The final
    window is the last ``final_window`` steps (all steps if the trial is shorter).
    ``grip_angle`` (optional, per step as ``info["grip_angle"]``) gives the record's grip
    angle, its value at the grasp.
    """
    distance = np.asarray(tip_to_ball, dtype=np.float64)
    held = np.asarray(grasped, dtype=bool)
    if distance.ndim != 1 or distance.shape != held.shape or distance.size == 0:
        raise ValueError(
            f"tip_to_ball and grasped must be equal-length 1-D sequences, got shapes "
            f"{distance.shape} and {held.shape}"
        )
    if not np.all(np.isfinite(distance)):
        raise ValueError("tip_to_ball holds NaN or inf")
    picked = bool(held.any())
    pick_step = int(np.argmax(held)) + 1 if picked else None
    error = final_error(distance, final_window)
    success = episode_success(picked, error, success_distance)
    reached = held & (distance < success_distance)
    time = int(np.argmax(reached)) + 1 if reached.any() else None
    bins = np.array_split(distance, min(curve_bins, distance.size))
    curve = tuple(round(float(b.mean()), 3) for b in bins)
    grip = None
    if pick_step is not None and grip_angle is not None:  # picked
        value = float(np.asarray(grip_angle, dtype=np.float64)[pick_step - 1])
        grip = round(value, 3) if np.isfinite(value) else None
    return TrialMetrics(
        picked=picked,
        pick_step=pick_step,
        success=success,
        time=time,
        error=error,
        min_tip_ball=float(distance.min()),
        final_tip_ball=float(distance[-1]),
        curve=curve,
        grip_angle=grip,
    )


def make_record(spec: TrialSpec, metrics: TrialMetrics) -> dict[str, Any]:
    """The JSONL record of one finished trial: its spec followed by its metrics."""
    record = {"condition": spec.condition, "trial": spec.index, "speed": spec.speed}
    record.update(metrics.to_dict())
    record["spec"] = spec.to_dict()
    return record


def records_equal(a: Iterable[Mapping[str, Any]], b: Iterable[Mapping[str, Any]]) -> bool:
    """True if two sets of records hold the same trials with identical results."""

    def canonical(records: Iterable[Mapping[str, Any]]) -> list[str]:
        return sorted(json.dumps(r, sort_keys=True) for r in records)

    return canonical(a) == canonical(b)

"""The benchmark protocol of SPEC section 3: trials, metrics and summaries.

* :class:`ProtocolConfig` fixes what a run measures (conditions, trials, steps, base seed,
  env arguments). :func:`make_trials` turns it into :class:`TrialSpec` objects; each trial is
  fully determined by ``(condition, trial index, base seed)``, so every agent faces the same
  trials, and ``TrialSpec.reset_options()`` gives the env's ``reset(options=...)``.
* :func:`trial_metrics` computes the per-trial metrics from the per-step info of one trial.
* :func:`summarize` aggregates per-trial records per condition and per speed, with 95 %
  intervals (Wilson for rates, Student t for means); :func:`summary_markdown` renders it.

Trial layout (SPEC 1.1). Trial ``k`` moves its moving object(s) at ``k mod 9`` px/step in
a uniform direction. An object that does not move (a static condition, or speed level 0)
starts where the task is possible: tool origin within ``0.9 x`` arm length of the base and
over 100 px from it; ball within ``0.9 x (arm + tool)`` of the base. A moving object starts
uniformly in the arena, at least its size from the walls. Every object starts over 60 px
from the hand at the start angles, the tool fully inside the arena, the tool angle uniform.
The env's :func:`~toolreach_env.env.sample_start` draws the layout, so both agree.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from toolreach_env.env import sample_start

__all__ = [
    "BALL_RADIUS",
    "CONDITIONS",
    "DEFAULT_CONDITIONS",
    "ProtocolConfig",
    "TrialMetrics",
    "TrialSpec",
    "make_record",
    "make_trials",
    "mean_interval",
    "summarize",
    "summary_markdown",
    "t_quantile",
    "trial_metrics",
    "wilson_interval",
]

CONDITIONS: tuple[str, ...] = ("static", "moving_tool", "moving_ball", "moving_both")
"""Every condition the env knows; the index is part of each trial's seed."""
DEFAULT_CONDITIONS: tuple[str, ...] = ("moving_tool", "moving_ball", "moving_both")
"""The paper's three conditions (``static`` is a sanity condition, on request)."""

BALL_RADIUS = 24.0
"""Ball radius in px (SPEC 1.1; not an env argument)."""

_ENV_DEFAULTS: Mapping[str, Any] = {
    "link_lengths": (100.0, 140.0, 180.0, 80.0),
    "tool_length": 150.0,
    "arena_size": 1300.0,
    "start_angles": (-40.0, 0.0, 0.0, 0.0),
}


def _moving(condition: str) -> tuple[bool, bool]:
    """(tool moves, ball moves) in ``condition``."""
    return condition in ("moving_tool", "moving_both"), condition in ("moving_ball", "moving_both")


def _freeze(value: Any) -> Any:
    """Turn lists (e.g. from JSON) into tuples so that configurations compare and hash."""
    if isinstance(value, list | tuple):
        return tuple(_freeze(v) for v in value)
    return value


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
    n_trials: int = 150
    n_steps: int = 3000
    seed: int = 0
    env_kwargs: tuple[tuple[str, Any], ...] = ()
    speed_levels: int = 9
    success_distance: float = 100.0
    final_window: int = 300
    curve_bins: int = 30

    def __post_init__(self) -> None:
        object.__setattr__(self, "conditions", tuple(self.conditions))
        object.__setattr__(
            self, "env_kwargs", tuple(sorted((str(k), _freeze(v)) for k, v in self.env_kwargs))
        )
        if not self.conditions:
            raise ValueError("conditions must name at least one condition")
        for condition in self.conditions:
            if condition not in CONDITIONS:
                raise ValueError(
                    f"unknown condition {condition!r}: use one of {', '.join(CONDITIONS)}"
                )
        if len(set(self.conditions)) != len(self.conditions):
            raise ValueError(f"conditions repeat a condition: {self.conditions}")
        for name in ("n_trials", "n_steps", "speed_levels", "final_window", "curve_bins"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")
        if not self.success_distance > 0:
            raise ValueError(f"success_distance must be > 0, got {self.success_distance!r}")
        for key, _ in self.env_kwargs:
            if key in ("condition", "obs_mode", "render_mode"):
                raise ValueError(f"env_kwargs may not set {key!r}: the runner sets it")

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
        geometry = dict(_ENV_DEFAULTS)
        for key in geometry:
            if key in self.env_kwargs_dict:
                geometry[key] = self.env_kwargs_dict[key]
        return geometry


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

    The layout is drawn by the env's own :func:`toolreach_env.env.sample_start` from a
    generator seeded by ``(base seed, condition, index)``, so the protocol and the env agree
    on where objects may start.
    """
    if condition not in CONDITIONS:
        raise ValueError(f"unknown condition {condition!r}: use one of {', '.join(CONDITIONS)}")
    sequence = np.random.SeedSequence(config.seed, spawn_key=(CONDITIONS.index(condition), index))
    env_seed = int(sequence.generate_state(1)[0])
    rng = np.random.default_rng(sequence)
    geometry = config.geometry()
    tool_moves, ball_moves = _moving(condition)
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
        ball_radius=BALL_RADIUS,
        arena_size=float(geometry["arena_size"]),
        tool_speed=speed if tool_moves else None,
        ball_speed=speed if ball_moves else None,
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
    """The per-trial metrics of SPEC 3.

    Attributes:
        picked: the tool was grasped during the trial.
        pick_step: env steps taken until the grasp (1-based), None if never grasped.
        success: picked and the mean tip-ball distance over the final window < threshold.
        time: env steps taken until first picked and tip-ball < threshold, None if never.
        error: mean tip-ball distance (px) over the final window.
        min_tip_ball: smallest tip-ball distance (px) of the trial.
        final_tip_ball: tip-ball distance (px) after the last step.
        curve: mean tip-ball distance (px) in ``curve_bins`` equal spans of the trial.
    """

    picked: bool
    pick_step: int | None
    success: bool
    time: int | None
    error: float
    min_tip_ball: float
    final_tip_ball: float
    curve: tuple[float, ...] = field(default=())

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable dict."""
        data = asdict(self)
        data["curve"] = list(self.curve)
        return data


def trial_metrics(
    tip_to_ball: Sequence[float] | np.ndarray,
    grasped: Sequence[bool] | np.ndarray,
    *,
    success_distance: float = 100.0,
    final_window: int = 300,
    curve_bins: int = 30,
) -> TrialMetrics:
    """Metrics of one trial from its per-step ``info["tip_to_ball"]`` and ``info["grasped"]``.

    ``tip_to_ball[t]`` and ``grasped[t]`` are the values after env step ``t + 1``. The final
    window is the last ``final_window`` steps (all steps if the trial is shorter).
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
    window = distance[-min(final_window, distance.size) :]
    error = float(window.mean())
    success = picked and error < success_distance
    reached = held & (distance < success_distance)
    time = int(np.argmax(reached)) + 1 if reached.any() else None
    bins = np.array_split(distance, min(curve_bins, distance.size))
    curve = tuple(round(float(b.mean()), 3) for b in bins)
    return TrialMetrics(
        picked=picked,
        pick_step=pick_step,
        success=success,
        time=time,
        error=error,
        min_tip_ball=float(distance.min()),
        final_tip_ball=float(distance[-1]),
        curve=curve,
    )


def make_record(spec: TrialSpec, metrics: TrialMetrics) -> dict[str, Any]:
    """The JSONL record of one finished trial: its spec followed by its metrics."""
    record = {"condition": spec.condition, "trial": spec.index, "speed": spec.speed}
    record.update(metrics.to_dict())
    record["spec"] = spec.to_dict()
    return record


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The Wilson score interval of a binomial rate (95 % by default); ``(0, 1)`` for n = 0."""
    if n <= 0:
        return 0.0, 1.0
    if not 0 <= successes <= n:
        raise ValueError(f"successes must lie in [0, n], got {successes} of {n}")
    p = successes / n
    denominator = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z / denominator * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def _t_cdf(x: float, df: int) -> float:
    """Student t CDF for ``x >= 0`` by Simpson integration of the density."""
    log_norm = (
        math.lgamma((df + 1) / 2) - math.lgamma(df / 2) - 0.5 * math.log(df * math.pi)
    )
    grid = np.linspace(0.0, x, 2001)
    density = np.exp(log_norm - (df + 1) / 2 * np.log1p(grid * grid / df))
    h = x / 2000
    integral = h / 3 * (density[0] + density[-1] + 4 * density[1:-1:2].sum() + 2 * density[2:-1:2].sum())
    return 0.5 + float(integral)


def t_quantile(probability: float, df: int) -> float:
    """The ``probability`` quantile (> 0.5) of Student's t with ``df`` degrees of freedom."""
    if not 0.5 < probability < 1.0:
        raise ValueError(f"probability must lie in (0.5, 1), got {probability}")
    if df < 1:
        raise ValueError(f"df must be >= 1, got {df}")
    low, high = 0.0, 1.0
    while _t_cdf(high, df) < probability:
        high *= 2.0
    for _ in range(60):
        middle = 0.5 * (low + high)
        if _t_cdf(middle, df) < probability:
            low = middle
        else:
            high = middle
    return 0.5 * (low + high)


def mean_interval(
    values: Sequence[float] | np.ndarray, *, lower_bound: float | None = None
) -> tuple[float | None, float | None, float | None]:
    """Mean and 95 % Student t interval; ``(None, None, None)`` for no values, a point for one.

    ``lower_bound`` clips the interval of a quantity that cannot go below it (time, error).
    """
    data = np.asarray(values, dtype=np.float64)
    if data.size == 0:
        return None, None, None
    mean = float(data.mean())
    if data.size == 1:
        return mean, mean, mean
    half = t_quantile(0.975, data.size - 1) * float(data.std(ddof=1)) / math.sqrt(data.size)
    low = mean - half if lower_bound is None else max(lower_bound, mean - half)
    return mean, low, mean + half


def _group_stats(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    n = len(records)
    successes = sum(bool(r["success"]) for r in records)
    picks = sum(bool(r["picked"]) for r in records)
    times = [r["time"] for r in records if r["success"] and r["time"] is not None]
    errors = [r["error"] for r in records]
    time_mean, time_low, time_high = mean_interval(times, lower_bound=0.0)
    error_mean, error_low, error_high = mean_interval(errors, lower_bound=0.0)
    return {
        "n": n,
        "accuracy": successes / n if n else None,
        "accuracy_ci": list(wilson_interval(successes, n)),
        "pick_rate": picks / n if n else None,
        "pick_rate_ci": list(wilson_interval(picks, n)),
        "time_mean": time_mean,
        "time_ci": [time_low, time_high],
        "time_n": len(times),
        "error_mean": error_mean,
        "error_ci": [error_low, error_high],
    }


def summarize(records: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """Aggregate per-trial records per condition (``overall``) and per speed (``by_speed``).

    Accuracy and pick rate carry 95 % Wilson intervals; mean time (over successful trials)
    and mean error (over all trials) carry 95 % t intervals. Records are sorted by
    ``(condition, trial)`` first, so the summary does not depend on the order trials
    finished in.
    """
    ordered = sorted(records, key=lambda r: (CONDITIONS.index(r["condition"]), r["trial"]))
    summary: dict[str, Any] = {}
    for condition in CONDITIONS:
        group = [r for r in ordered if r["condition"] == condition]
        if not group:
            continue
        speeds = sorted({float(r["speed"]) for r in group})
        summary[condition] = {
            "overall": _group_stats(group),
            "by_speed": {
                _speed_key(speed): _group_stats([r for r in group if float(r["speed"]) == speed])
                for speed in speeds
            },
        }
    return summary


def _speed_key(speed: float) -> str:
    return f"{speed:g}"


def _fmt(value: float | None, digits: int) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _fmt_interval(mean: float | None, interval: Sequence[float | None], digits: int) -> str:
    if mean is None:
        return "-"
    return f"{mean:.{digits}f} [{_fmt(interval[0], digits)}, {_fmt(interval[1], digits)}]"


def _row(label: Sequence[str], stats: Mapping[str, Any]) -> str:
    cells = [
        *label,
        str(stats["n"]),
        _fmt_interval(
            None if stats["accuracy"] is None else 100 * stats["accuracy"],
            [100 * c for c in stats["accuracy_ci"]],
            1,
        ),
        _fmt_interval(stats["time_mean"], stats["time_ci"], 0),
        _fmt_interval(stats["error_mean"], stats["error_ci"], 1),
        _fmt(None if stats["pick_rate"] is None else 100 * stats["pick_rate"], 1),
    ]
    return "| " + " | ".join(cells) + " |"


def summary_markdown(summary: Mapping[str, Any], *, by_speed: bool = True, title: str = "") -> str:
    """Markdown tables of a :func:`summarize` result (per condition, then per speed)."""
    header = "| {} | n | accuracy % [95% CI] | time (steps) [95% CI] | error (px) [95% CI] | picked % |"
    lines = [f"### {title}", ""] if title else []
    lines += [header.format("condition"), "|---|---:|---:|---:|---:|---:|"]
    for condition, block in summary.items():
        lines.append(_row([condition], block["overall"]))
    if by_speed:
        lines += ["", header.format("condition | speed (px/step)"), "|---|---:|---:|---:|---:|---:|---:|"]
        for condition, block in summary.items():
            for speed, stats in block["by_speed"].items():
                lines.append(_row([condition, speed], stats))
    return "\n".join(lines) + "\n"


def records_equal(a: Iterable[Mapping[str, Any]], b: Iterable[Mapping[str, Any]]) -> bool:
    """True if two sets of records hold the same trials with identical results."""

    def canonical(records: Iterable[Mapping[str, Any]]) -> list[str]:
        return sorted(json.dumps(r, sort_keys=True) for r in records)

    return canonical(a) == canonical(b)

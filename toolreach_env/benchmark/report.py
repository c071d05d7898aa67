"""Reports of runs: markdown tables and the score figure (accuracy, time, error against speed).

One table (:func:`summary_markdown`) and one figure (:func:`plot_scores`) serve a single
run and several runs alike; :func:`comparison_table` puts several runs side by side;
:func:`plot_performance_profiles` draws the performance profiles of
:func:`~toolreach_env.benchmark.aggregates.aggregate`.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from toolreach_env.benchmark.files import atomic_path
from toolreach_env.benchmark.stats import SPEED_BANDS
from toolreach_env.conditions import CONDITIONS

__all__ = [
    "MIN_TRIALS_PER_SPEED",
    "STATS_COLUMNS",
    "comparison_table",
    "plot_performance_profiles",
    "plot_scores",
    "pools_speeds",
    "score_points",
    "stats_cells",
    "stats_row",
    "summary_markdown",
]

MIN_TRIALS_PER_SPEED = 5
"""Below this many trials at some speed the score figure pools speeds into :data:`SPEED_BANDS`:
the interval of two trials spans most of the axis and says little."""
STATS_COLUMNS = ("n", "accuracy % [95% CI]", "time (steps) [95% CI]", "error (px) [95% CI]", "picked %")
"""The headers of the statistics cells of a table row (:func:`stats_cells`)."""
_BAND_CENTRES = {name: (low + high) / 2.0 for name, low, high in SPEED_BANDS}


def _fmt(value: float | None, digits: int) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _fmt_interval(mean: float | None, interval: Sequence[float | None], digits: int) -> str:
    """``mean [low, high]``; the mean alone when the interval shows no spread at these digits
    (one value, e.g. the time of a single success, or values all alike): ``44 [44, 44]``
    would look like a measured certainty."""
    if mean is None:
        return "-"
    low, high = _fmt(interval[0], digits), _fmt(interval[1], digits)
    value = f"{mean:.{digits}f}"
    return value if low == high else f"{value} [{low}, {high}]"


def stats_cells(stats: Mapping[str, Any]) -> list[str]:
    """The cells of :data:`STATS_COLUMNS` (n, accuracy, time, error, picked %) of a
    :func:`~toolreach_env.benchmark.stats.group_stats` block, with their intervals."""
    return [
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


def stats_row(label: Sequence[str], stats: Mapping[str, Any]) -> str:
    """One markdown line: the ``label`` cells, then the :func:`stats_cells` of ``stats``."""
    return "| " + " | ".join([*label, *stats_cells(stats)]) + " |"


def summary_markdown(summary: Mapping[str, Any], *, by_speed: bool = True, title: str = "") -> str:
    """Markdown tables of a :func:`summarize` result (per condition, then per speed)."""
    header = "| {} | " + " | ".join(STATS_COLUMNS) + " |"
    lines = [f"### {title}", ""] if title else []
    lines += [header.format("condition"), "|---|---:|---:|---:|---:|---:|"]
    for condition, block in summary.items():
        lines.append(stats_row([condition], block["overall"]))
    if by_speed:
        lines += ["", header.format("condition | speed (px/step)"), "|---|---:|---:|---:|---:|---:|---:|"]
        for condition, block in summary.items():
            for speed, stats in block["by_speed"].items():
                lines.append(stats_row([condition, speed], stats))
    return "\n".join(lines) + "\n"


def comparison_table(summaries: dict[str, dict[str, Any]]) -> str:
    """Accuracy % per agent (rows) and condition (columns), with time and error."""
    conditions = [c for c in CONDITIONS if any(c in s for s in summaries.values())]
    head = "| agent | " + " | ".join(conditions) + " |"
    lines = [
        "accuracy % / mean time (steps) / mean error (px) per condition",
        "",
        head,
        "|---|" + "---:|" * len(conditions),
    ]
    for label, summary in summaries.items():
        cells = []
        for condition in conditions:
            if condition not in summary:
                cells.append("-")
                continue
            stats = summary[condition]["overall"]
            time = "-" if stats["time_mean"] is None else f"{stats['time_mean']:.0f}"
            cells.append(f"{100 * stats['accuracy']:.1f} / {time} / {stats['error_mean']:.1f}")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


_METRICS = (
    ("accuracy", "accuracy_ci", "accuracy (%)", 100.0),
    ("time_mean", "time_ci", "time (steps)", 1.0),
    ("error_mean", "error_ci", "error (px)", 1.0),
)


def pools_speeds(summaries: Sequence[Mapping[str, Any]]) -> bool:
    """True if the score figure of these summaries shows speed bands instead of speeds.

    That is when some condition of some summary has fewer than :data:`MIN_TRIALS_PER_SPEED`
    trials at a speed (and every summary holds its ``by_band`` statistics).
    """
    blocks = [block for summary in summaries for block in summary.values()]
    few = any(stats["n"] < MIN_TRIALS_PER_SPEED for block in blocks for stats in block["by_speed"].values())
    return few and all(block.get("by_band") for block in blocks)


def score_points(block: Mapping[str, Any], pooled: bool) -> dict[float, Mapping[str, Any]]:
    """x position -> statistics of one condition: each speed, or each band's centre speed."""
    if pooled:
        return {_BAND_CENTRES[name]: stats for name, stats in block["by_band"].items()}
    return {float(speed): stats for speed, stats in block["by_speed"].items()}


def _series(
    block: Mapping[str, Any], key: str, ci_key: str, scale: float, pooled: bool = False
) -> tuple[np.ndarray, ...]:
    """(speeds, values, low, high) of one condition of one summary; the band is the 95 % interval."""
    speeds, values, low, high = [], [], [], []
    for speed, stats in score_points(block, pooled).items():
        value = stats[key]
        speeds.append(speed)
        values.append(np.nan if value is None else scale * value)
        low.append(np.nan if stats[ci_key][0] is None else scale * stats[ci_key][0])
        high.append(np.nan if stats[ci_key][1] is None else scale * stats[ci_key][1])
    return tuple(np.asarray(v, dtype=float) for v in (speeds, values, low, high))


def _seed_series(
    blocks: Sequence[Mapping[str, Any]], key: str, scale: float, pooled: bool = False
) -> tuple[np.ndarray, ...]:
    """(speeds, mean over runs, lowest, highest run) of one condition of several runs (seeds)."""
    points = [score_points(block, pooled) for block in blocks]
    speeds = sorted({s for p in points for s in p})
    table = np.full((len(blocks), len(speeds)), np.nan)
    for row, p in enumerate(points):
        for speed, stats in p.items():
            if stats[key] is not None:
                table[row, speeds.index(speed)] = scale * stats[key]
    counted = np.isfinite(table).any(axis=0)
    mean, low, high = (np.full(len(speeds), np.nan) for _ in range(3))
    mean[counted] = np.nanmean(table[:, counted], axis=0)
    low[counted] = np.nanmin(table[:, counted], axis=0)
    high[counted] = np.nanmax(table[:, counted], axis=0)
    return np.asarray(speeds, dtype=float), mean, low, high


def _speed_axis(ax: Any, pooled: bool) -> None:
    if pooled:
        ax.set_xticks(list(_BAND_CENTRES.values()), list(_BAND_CENTRES))
        ax.set_xlabel("speed band (px/step)")
    else:
        ax.set_xlabel("speed (px/step)")


def _set_limits(ax: Any, key: str, peak: float) -> None:
    """Accuracy on 0-100 %; time and error up to a little over the highest mean.

    The intervals of a few trials per speed can be far wider than the data; they are drawn
    but do not set the scale.
    """
    if key == "accuracy":
        ax.set_ylim(-3, 103)
    elif np.isfinite(peak) and peak > 0:
        ax.set_ylim(0, 1.3 * peak)


def _pyplot() -> Any:
    """matplotlib's pyplot on the Agg backend: figures are files, no display needed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt: Any, fig: Any, path: str | os.PathLike[str]) -> None:
    """Write ``fig`` as a PNG to ``path`` atomically and free it."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def plot_scores(
    summaries: Mapping[str, Mapping[str, Any] | Sequence[Mapping[str, Any]]], path: str | os.PathLike[str]
) -> None:
    """Accuracy, time and error against speed (the paper's score figure) as a PNG, written atomically.

    One run: three panels, one line per condition. Several runs (``label -> summary``): a
    grid of metric rows by condition columns, one line per run. Shaded bands: 95 % intervals.
    A label may map to a list of summaries (e.g. the seeds of one RL algorithm): its line is
    their mean, shaded from the lowest to the highest. With few trials per speed
    (:func:`pools_speeds`) the x axis shows the speed bands 0-2, 3-5 and 6-8 px/step.
    """
    plt = _pyplot()
    runs = [s for v in summaries.values() for s in (v if isinstance(v, Sequence) else [v])]
    conditions = [c for c in CONDITIONS if any(c in s for s in runs)]
    pooled = pools_speeds(runs)
    first = next(iter(summaries.values()), None)
    if len(summaries) == 1 and first is not None and not isinstance(first, Sequence):
        fig = _plot_single(plt, next(iter(summaries)), first, conditions, pooled)
    else:
        fig = _plot_grid(plt, summaries, conditions, pooled)
    _save(plt, fig, path)


def _plot_single(
    plt: Any, title: str, summary: Mapping[str, Any], conditions: Sequence[str], pooled: bool
) -> Any:
    """The figure of one run: a panel per metric, a line per condition."""
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), squeeze=False)
    for column, (key, ci_key, label, scale) in enumerate(_METRICS):
        ax = axes[0, column]
        peak = 0.0
        for condition in conditions:
            speeds, values, low, high = _series(summary[condition], key, ci_key, scale, pooled)
            (line,) = ax.plot(speeds, values, marker="o", label=condition)
            ax.fill_between(speeds, low, high, color=line.get_color(), alpha=0.2)
            peak = np.nanmax([peak, *values]) if column else peak
        _set_limits(ax, key, peak)
        _speed_axis(ax, pooled)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize="small")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def _plot_grid(
    plt: Any,
    summaries: Mapping[str, Mapping[str, Any] | Sequence[Mapping[str, Any]]],
    conditions: Sequence[str],
    pooled: bool,
) -> Any:
    """The figure of several runs: metric rows by condition columns, a line per run."""
    fig, axes = plt.subplots(
        3, len(conditions), figsize=(4.2 * len(conditions), 9), squeeze=False, sharex=True
    )
    handles: dict[str, Any] = {}
    for column, condition in enumerate(conditions):
        for row, (key, ci_key, label, scale) in enumerate(_METRICS):
            ax = axes[row, column]
            peak = 0.0
            for name, summary in summaries.items():
                series = _run_series(summary, condition, key, ci_key, scale, pooled)
                if series is None:
                    continue
                speeds, values, low, high = series
                color = f"C{list(summaries).index(name)}"
                (line,) = ax.plot(speeds, values, marker="o", label=name, color=color)
                ax.fill_between(speeds, low, high, color=color, alpha=0.2)
                handles.setdefault(name, line)
                peak = np.nanmax([peak, *values])
            _set_limits(ax, key, peak)
            ax.grid(alpha=0.3)
            if column == 0:
                ax.set_ylabel(label)
            if row == 0:
                ax.set_title(condition)
            if row == 2:
                _speed_axis(ax, pooled)
    fig.legend(list(handles.values()), list(handles), loc="upper center", ncol=len(handles))
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    return fig


def _run_series(
    summary: Mapping[str, Any] | Sequence[Mapping[str, Any]],
    condition: str,
    key: str,
    ci_key: str,
    scale: float,
    pooled: bool,
) -> tuple[np.ndarray, ...] | None:
    """One run's (or one group of seeds') series of ``condition``; None if it lacks the condition."""
    if isinstance(summary, Sequence):
        blocks = [s[condition] for s in summary if condition in s]
        return _seed_series(blocks, key, scale, pooled) if blocks else None
    if condition in summary:
        return _series(summary[condition], key, ci_key, scale, pooled)
    return None


def plot_performance_profiles(
    thresholds: np.ndarray,
    profiles: Mapping[str, np.ndarray],
    path: str | os.PathLike[str],
    *,
    title: str = "",
) -> None:
    """Performance profiles as a PNG, written atomically: for each agent the fraction of its
    runs x conditions whose normalised score exceeds tau, against tau, shaded over its 95 %
    interval (``profiles``: agent -> ``(3, thresholds)``, the fraction, low, high)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8.5, 4.2))
    styles = ("-", "--", "-.", ":")  # lines that coincide (e.g. at 0 or 1) stay distinguishable
    for index, (agent, (fraction, low, high)) in enumerate(profiles.items()):
        color = f"C{index}"
        ax.plot(
            thresholds,
            fraction,
            color=color,
            ls=styles[index % 4],
            lw=1.6,
            label=agent,
            drawstyle="steps-post",
        )
        ax.fill_between(thresholds, low, high, color=color, alpha=0.2, step="post")
    ax.set_xlabel("normalised score tau (random = 0, oracle = 100)")
    ax.set_ylabel("fraction of runs x conditions\nwith score > tau")
    ax.set_ylim(-0.03, 1.03)
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small", loc="center left", bbox_to_anchor=(1.01, 0.5))
    if title:
        ax.set_title(title)
    fig.tight_layout()
    _save(plt, fig, path)

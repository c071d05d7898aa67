"""A parameter sweep's report: the table, the figure and the numbers of every point.

``OUT/sweep.md`` ranks the points (best first) with their reruns; ``OUT/sweep.png`` has one
panel per swept option, the objective of every point against the option's value (reruns
marked); ``OUT/results.json`` holds the sweep and its points. Each file is replaced
atomically (:mod:`~toolreach_env.benchmark.files`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from toolreach_env.benchmark.files import atomic_path, write_atomic, write_json
from toolreach_env.benchmark.search_space import format_value
from toolreach_env.benchmark.sweep_spec import SweepPoint, SweepSpec

__all__ = ["PLOT_FILE", "RESULTS_FILE", "TABLE_FILE", "plot_sweep", "sweep_table", "write_reports"]

RESULTS_FILE = "results.json"
TABLE_FILE = "sweep.md"
PLOT_FILE = "sweep.png"


def _score(value: float | None) -> str:
    return "-" if value is None else f"{value:.4g}"


def sweep_table(spec: SweepSpec, points: Sequence[SweepPoint]) -> str:
    """Markdown table of the points, best first."""
    seed, confirm = spec.protocol.seed, spec.confirm_seed
    header = ["rank", *spec.options, f"{spec.objective} (seed {seed})", f"rerun (seed {confirm})", "run"]
    lines = [
        f"### sweep of {spec.agent}: {len(points)} points, objective {spec.objective} ({spec.mode}),"
        f" {spec.protocol.n_trials} trials x {spec.protocol.n_steps} steps per condition",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---:|" * len(header),
    ]
    for rank, point in enumerate(points, start=1):
        cells = [
            str(rank),
            *(format_value(point.params[name]) for name in spec.options),
            _score(point.objective),
            "" if point.confirm_run is None else _score(point.confirm_objective),
            Path(point.run).name,
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _panel(ax: Any, spec: SweepSpec, name: str, points: Sequence[SweepPoint]) -> None:
    """The objective of every point (and of the reruns) against the value of option ``name``."""
    values = [p.params[name] for p in points]
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
    labels = sorted({json.dumps(v) for v in values})
    xs = values if numeric else [labels.index(json.dumps(v)) for v in values]
    ys = [math.nan if p.objective is None else p.objective for p in points]
    ax.scatter(xs, ys, color="tab:blue", label=f"seed {spec.protocol.seed}", zorder=2)
    confirmed = [
        (x, p.confirm_objective) for x, p in zip(xs, points, strict=True) if p.confirm_objective is not None
    ]
    if confirmed:
        ax.scatter(
            *zip(*confirmed, strict=True),
            marker="x",
            color="tab:red",
            label=f"rerun, seed {spec.confirm_seed}",
            zorder=3,
        )
    if not numeric:
        ax.set_xticks(range(len(labels)), [json.loads(label) for label in labels])
    elif any(kind == "loguniform" for n, (kind, *_) in spec.search if n == name):
        ax.set_xscale("log")
    ax.set_xlabel(name)
    ax.set_ylabel(spec.objective)
    ax.grid(alpha=0.3)


def plot_sweep(spec: SweepSpec, points: Sequence[SweepPoint], path: Path) -> None:
    """One panel per swept option: the objective of every point against the option's value."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = spec.options
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.4), squeeze=False)
    for ax, name in zip(axes[0], names, strict=True):
        _panel(ax, spec, name, points)
    axes[0][0].legend(fontsize="small")
    fig.suptitle(f"sweep of {spec.agent} ({spec.protocol.n_trials} trials per condition)")
    fig.tight_layout()
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110)
    finally:
        plt.close(fig)


def write_reports(spec: SweepSpec, out: Path, points: Sequence[SweepPoint]) -> None:
    """``OUT/sweep.md``, ``OUT/results.json`` and ``OUT/sweep.png`` of the evaluated points."""
    write_atomic(out / TABLE_FILE, sweep_table(spec, points))
    write_json(out / RESULTS_FILE, {"sweep": spec.to_dict(), "points": [p.to_dict() for p in points]})
    plot_sweep(spec, points, out / PLOT_FILE)

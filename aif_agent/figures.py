"""The paper's figures from a run directory: traces of single trials and the run's scores.

A run directory (``RUN_DIR``) for ``toolreach figures`` holds

* ``traces/CONDITION-KKK.npz``: per-step traces of single trials of the aif agent, written
  by ``toolreach trace --condition C --trial K --out RUN_DIR`` (:func:`record_trial_trace`),
  needed by figures a-d;
* ``config.json`` + ``trials.jsonl``: a run of ``toolreach evaluate``, needed by figure e.

Figures (one PNG each, in ``RUN_DIR/figures/`` unless told otherwise):

a. frames of the trial with the potential configurations for the tool and the ball as ghost arms;
b. normalised log evidences of the hand (4) and virtual (5) levels and the discrete states
   over discrete steps, with the normalised hand-origin and tip-ball distances dashed;
c. extrinsic hidden causes, norms of the potential and estimated dynamics at levels 4 and 5;
d. every term of the extrinsic belief update per level (4, 5) and entity;
e. accuracy, time and error against speed for the conditions of the run, 95 % intervals.

The renderer and the report of ``toolreach_env`` (and matplotlib) are imported inside the
functions that need them.
"""

from __future__ import annotations

import itertools
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from toolreach_env.benchmark.episode import TrialRef, play_trial
from toolreach_env.benchmark.files import atomic_path
from toolreach_env.conditions import SUCCESS_DISTANCE

from .bmr import softmax
from .config import EXT_SOLVER_ALIASES
from .discrete import POSITION_NAMES, STATE_NAMES
from .policy import AIFPolicy, belief_overlay
from .recorder import TraceRecorder, load_trace
from .state import ARM, HAND_LEVEL, VIRTUAL_LEVEL

__all__ = ["FIGURES", "FigureError", "figure_builders", "make_figures", "record_trial_trace", "trace_path"]

FIGURES: dict[str, str] = {
    "a": "frames",
    "b": "evidence",
    "c": "dynamics",
    "d": "updates",
    "e": "scores",
}
"""Figure letter -> file stem (``fig_<letter>_<stem>.png``)."""
TRACE_DIR = "traces"
POLICY_FACTORY = "aif_agent.policy:make_policy"
"""The agent traces are recorded with (found without the entry points being installed)."""
COMPONENT_LABELS = (
    "1st-order derivative $\\mu'_e$",
    "ext. error, previous level",
    "ext. error, next level",
    "visual error",
    "backward dynamics error",
)
CAUSES4 = ("stay", "reach tool", "reach ball")
CAUSES5 = ("stay", "reach ball")
CAUSE_COLORS = {"stay": "C0", "reach tool": "C1", "reach ball": "C4"}
STATE_COLORS = ("C0", "C9", "C1", "C5", "C4", "C6")
POSITION_COLORS = ("C0", "C1", "C4")


ENTITIES = ("arm", "tool", "ball")


def _rgb(color: Sequence[int]) -> tuple[float, float, float]:
    """An 8-bit RGB colour (the renderer's) as matplotlib's floats."""
    r, g, b = color
    return r / 255, g / 255, b / 255


def _legend(ax: Any) -> None:
    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)


class FigureError(ValueError):
    """Bad input for the figures (missing traces, unknown figure, trial not recorded)."""


def trace_path(run_dir: str | os.PathLike[str], condition: str, trial: int) -> Path:
    """Where the trace of ``(condition, trial)`` lives in ``run_dir``."""
    return Path(run_dir) / TRACE_DIR / f"{condition}-{trial:03d}.npz"


def record_trial_trace(
    ref: TrialRef,
    out: str | os.PathLike[str],
    *,
    agent_options: dict[str, Any] | None = None,
    progress: bool = True,
) -> Path:
    """Run the aif agent on the benchmark trial ``ref`` and write its trace to ``out``
    (``.npz``, :class:`TraceRecorder`)."""
    playback = play_trial(
        POLICY_FACTORY,
        ref,
        agent_options=agent_options,
        progress=progress,
        desc=f"trace aif {ref.condition} #{ref.trial}",
    )
    first = next(playback)
    spec = first.spec
    if not isinstance(first.policy, AIFPolicy):
        raise TypeError(f"{POLICY_FACTORY} made a {type(first.policy).__name__}, not an AIFPolicy")
    recorder = TraceRecorder(first.policy.agent, ref.steps)
    for step in itertools.chain([first], playback):
        recorder.record([{**step.scene_state(), **step.info}])
    info = step.info
    return recorder.save(
        out,
        condition=ref.condition,
        trial=ref.trial,
        speed=spec.speed,
        seed=ref.seed,
        n_trials=ref.n_trials,
        grasp_step=int(info["grasp_step"]),
        env_kwargs=dict(ref.env_kwargs),
    )


# ------------------------------------------------------------------------------------------
# figures from one trace


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _key_steps(tr: dict[str, np.ndarray]) -> tuple[int, int]:
    """(grasp step, first step with the grasped tool's tip within the success distance of the
    ball, :data:`toolreach_env.conditions.SUCCESS_DISTANCE`), -1 if none."""
    grasped = tr["grasped"] > 0.5
    g = int(np.argmax(grasped)) if grasped.any() else -1
    hit = grasped & (tr["tip_to_ball"] < SUCCESS_DISTANCE)
    s = int(np.argmax(hit)) if hit.any() else -1
    return g, s


def _window(tr: dict[str, np.ndarray]) -> int:
    """Steps shown by the time-course figures: at least 600 (as the paper) and 200 past success."""
    n = len(tr["s"])
    _, s = _key_steps(tr)
    return n if s < 0 else min(n, max(600, s + 200))


def _mark_phases(ax: Any, tr: dict[str, np.ndarray], scale: float = 1.0) -> None:
    g, s = _key_steps(tr)
    for step, label in ((g, "grasp"), (s, "tip at ball")):
        if step >= 0:
            ax.axvline(step / scale, color="0.4", lw=0.8, ls=":")
            ax.text(
                step / scale,
                1.0,
                f" {label}",
                transform=ax.get_xaxis_transform(),
                fontsize=7,
                va="top",
                color="0.3",
            )


def _title(meta: dict[str, Any]) -> str:
    return f"aif, {meta['condition']} trial {meta['trial']} (speed {meta['speed']:g} px/step)"


def figure_frames(tr: dict[str, np.ndarray], meta: dict[str, Any], n_frames: int = 6) -> Any:
    """(a) Frames of the trial with the agent's potential configurations as ghost arms."""
    from toolreach_env.rendering import Renderer, draw_arm, draw_marker, surface_to_array

    plt = _plt()
    n = len(tr["s"])
    g, s = _key_steps(tr)
    if g >= 0 and s >= 0:
        steps = [0, g // 2, g, (g + s) // 2, s, n - 1]
    elif g >= 0:
        steps = [0, g // 2, g, *np.linspace(g, n - 1, 4)[1:].astype(int)]
    else:
        steps = list(np.linspace(0, n - 1, n_frames).astype(int))
    steps = sorted(set(int(k) for k in steps))
    renderer = Renderer(float(meta.get("env_kwargs", {}).get("arena_size", 1300.0)), 650, "rgb_array")
    cols = 3
    rows = -(-len(steps) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.75 * rows + 0.5), squeeze=False)
    for ax in axes.flat[len(steps) :]:
        ax.remove()
    for ax, k in zip(axes.flat, steps, strict=False):
        renderer.reset()
        for j in range(max(0, k - 59), k + 1):
            surface = renderer.draw({"joints": tr["joints"][j], "tool": tr["tool"][j], "ball": tr["ball"][j]})
        over = belief_overlay(tr["mu_ext"][k], meta["arm_length"])
        for _label, joints, color in over["arms"]:
            draw_arm(surface, renderer.view, joints, color=color, alpha=110, width=8.0)
        for _label, point, color in over["markers"]:
            draw_marker(surface, renderer.view, point, color, radius=16.0)
        ax.imshow(surface_to_array(surface))
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"step {k + 1}: {STATE_NAMES[int(np.argmax(tr['s'][k]))]}", fontsize=10)
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=_rgb(c), lw=4, alpha=0.6, label=lab) for lab, _, c in over["arms"]]
    handles.append(
        Line2D(
            [],
            [],
            color=_rgb(over["markers"][0][2]),
            marker="o",
            ls="",
            mfc="none",
            ms=9,
            label="hand belief (arm pathway)",
        )
    )
    handles.append(Line2D([], [], color=_rgb((40, 70, 140)), lw=4, label="real arm"))
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=9, frameon=False)
    fig.suptitle(_title(meta) + ": frames with the agent's potential configurations", fontsize=11)
    fig.tight_layout(rect=(0, 0.05, 1, 0.96))
    return fig


def figure_evidence(tr: dict[str, np.ndarray], meta: dict[str, Any]) -> Any:
    """(b) Normalised log evidences of levels 4 and 5 and the discrete position states (start,
    at tool, at ball; each summed over the tool's status) over discrete steps."""
    plt = _plt()
    n_tau = int(meta["n_tau"])
    gain = float(meta["config"]["gain_evidence"])
    end = _window(tr)
    ends = np.arange(n_tau - 1, end, n_tau)  # last step of each discrete step
    tau = np.arange(len(ends))
    d_ho = tr["hand_to_origin"][ends]
    d_tb = tr["tip_to_ball"][ends]
    d_ho = d_ho / max(d_ho.max(), 1e-9)
    d_tb = d_tb / max(d_tb.max(), 1e-9)
    fig, axes = plt.subplots(3, 1, figsize=(10, 8.2), sharex=True)
    for ax, key, names, label in (
        (axes[0], "log_ev4", CAUSES4, "level 4 (hand)"),
        (axes[1], "log_ev5", CAUSES5, "level 5 (virtual)"),
    ):
        p = softmax(gain * tr[key][ends].astype(float))
        for i, name in enumerate(names):
            ax.plot(tau, p[:, i], lw=1.6, label=f"$l$ {name}", color=CAUSE_COLORS[name])
        ax.set_ylabel(f"normalised log evidence\n{label}")
    s = tr["s"][ends].astype(float)
    # the paper plots the position factor: each position's probability summed over the
    # tool's status (state index 2 * position + grasped)
    for i, name in enumerate(POSITION_NAMES):
        axes[2].plot(tau, s[:, 2 * i] + s[:, 2 * i + 1], lw=1.6, label=name, color=POSITION_COLORS[i])
    axes[2].plot(tau, s[:, 1::2].sum(axis=1), ":", color="0.3", lw=1.2, label="tool grasped")
    axes[2].set_ylabel("discrete hidden states $s$\n(position)")
    axes[2].set_xlabel(f"discrete step $\\tau$ ({n_tau} env steps each)")
    for ax in axes:
        ax.plot(tau, d_tb, "--", color="tab:green", lw=1.2, label="tip-ball distance (norm.)")
        ax.plot(tau, d_ho, "--", color="tab:red", lw=1.2, label="hand-origin distance (norm.)")
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
        _mark_phases(ax, tr, n_tau)
        _legend(ax)
    axes[0].set_title(
        _title(meta) + f"\nevidence = softmax({gain:g} $l$) accumulated over each $\\tau$", fontsize=10
    )
    fig.tight_layout()
    return fig


def figure_dynamics(tr: dict[str, np.ndarray], meta: dict[str, Any]) -> Any:
    """(c) Hidden causes; norms of potential and estimated extrinsic dynamics, levels 4, 5."""
    plt = _plt()
    end = _window(tr)
    t = np.arange(end)
    scale = float(meta["arm_length"])
    fig, axes = plt.subplots(3, 1, figsize=(10, 8.2), sharex=True)
    ax = axes[0]
    for i, name in enumerate(CAUSES4):
        ax.plot(t, tr["v4"][:end, i], lw=1.6, color=CAUSE_COLORS[name], label=f"$v^{{(4)}}$ {name}")
    for i, name in enumerate(CAUSES5):
        ax.plot(t, tr["v5"][:end, i], lw=1.2, ls="--", color=CAUSE_COLORS[name], label=f"$v^{{(5)}}$ {name}")
    ax.set_ylabel("extrinsic hidden causes $v_e$")
    ax.set_ylim(-0.05, 1.05)
    for ax, key, level, names in (
        (axes[1], "f4_ext", HAND_LEVEL, CAUSES4),
        (axes[2], "f5_ext", VIRTUAL_LEVEL, CAUSES5),
    ):
        f = np.linalg.norm(tr[key][:end, :, :, :2], axis=(-1, -2)) * scale  # (T, cause)
        for i, name in enumerate(names):
            ax.plot(
                t, f[:, i], lw=1.4, color=CAUSE_COLORS[name], label=f"$||f^{{({level + 1})}}_{{e}}||$ {name}"
            )
        est = np.linalg.norm(tr["mu_ext1"][:end, level, :, :2], axis=(-1, -2)) * scale
        ax.plot(t, est, lw=1.4, color="k", label=f"$||\\mu'^{{({level + 1})}}_e||$ estimated")
        ax.set_ylabel(f"level {level + 1} dynamics\n(px/step, norm over entities)")
        peak = np.percentile(np.concatenate([f.ravel(), est]), 99.5)
        ax.set_ylim(0, 1.15 * max(peak, 1e-6))
    axes[2].set_xlabel("env step")
    for ax in axes:
        ax.grid(alpha=0.3)
        _legend(ax)
        _mark_phases(ax, tr)
    axes[0].set_title(_title(meta), fontsize=10)
    fig.tight_layout()
    return fig


def figure_updates(tr: dict[str, np.ndarray], meta: dict[str, Any]) -> Any:
    """(d) Every term of the extrinsic belief update, levels 4 (left) and 5 (right), per entity."""
    plt = _plt()
    end = _window(tr)
    upd = tr["update"][:end]  # (T, term, L, E, 3)
    fig, axes = plt.subplots(3, 2, figsize=(11, 8.2), sharex=True)
    for col, level in enumerate((HAND_LEVEL, VIRTUAL_LEVEL)):
        for row, entity in enumerate(ENTITIES):
            ax = axes[row, col]
            if level == VIRTUAL_LEVEL and row == ARM:
                ax.text(
                    0.5,
                    0.5,
                    "no arm entity at the virtual level",
                    ha="center",
                    va="center",
                    transform=ax.transAxes,
                    color="0.4",
                )
                ax.set_yticks([])
            else:
                _plot_update_terms(ax, np.linalg.norm(upd[:, :, level, row], axis=-1), tr)
            ax.set_title(
                f"level {level + 1} ({'hand' if level == HAND_LEVEL else 'virtual'}), {entity} belief",
                fontsize=10,
            )
            ax.grid(alpha=0.3)
            if col == 0:
                ax.set_ylabel("norm of term (a.u.)")
            if row == 2:
                ax.set_xlabel("env step")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=5, fontsize=8, frameon=False)
    # traces recorded before the solver's rename store its former name
    solver = EXT_SOLVER_ALIASES.get(meta["config"]["ext_solver"], meta["config"]["ext_solver"])
    note = (
        (
            "\nGauss-Newton solver: extrinsic beliefs at their fixed point, so previous-level error"
            " = -(next-level + visual)"
        )
        if solver == "gauss_newton"
        else ""
    )
    fig.suptitle(_title(meta) + f": terms of the extrinsic update ({solver} solver){note}", fontsize=10)
    fig.tight_layout(rect=(0, 0.04, 1, 0.96))
    return fig


def _plot_update_terms(ax: Any, norms: np.ndarray, tr: dict[str, np.ndarray]) -> None:
    """The norms ``(T, term)`` of the extrinsic update's terms of one level and entity."""
    t = np.arange(len(norms))
    for k, label in enumerate(COMPONENT_LABELS):
        # the previous-level error is drawn dashed on top: with the Gauss-Newton solver it
        # equals -(next level + visual) and would hide behind them
        ax.plot(
            t,
            norms[:, k],
            lw=1.5 if k == 1 else 1.2,
            color=f"C{k}",
            label=label,
            ls="--" if k == 1 else "-",
            zorder=3 if k == 1 else 2,
        )
    peak = np.percentile(norms, 99.5)
    ax.set_ylim(0, 1.15 * max(peak, 1e-6))
    _mark_phases(ax, tr)


def figure_scores(run_dir: Path, path: Path) -> None:
    """(e) The run's score figure (:func:`toolreach_env.benchmark.report.plot_scores`)."""
    from toolreach_env.benchmark import report
    from toolreach_env.benchmark.rundir import read_run
    from toolreach_env.benchmark.stats import summarize

    contents = read_run(run_dir)
    label = contents.config.get("agent", run_dir.name)
    if contents.complete:
        title = f"{label} ({contents.config['protocol']['n_trials']} trials per condition)"
    else:
        done = f"{len(contents.records)} of {contents.expected} trials"
        title = f"{label} (incomplete run: {done})"
        print(
            f"toolreach: warning: {run_dir} is incomplete ({done}); figure e shows only those: finish"
            f" it with `toolreach evaluate ... --out {run_dir} --resume`",
            file=sys.stderr,
        )
    report.plot_scores({title: summarize(contents.records)}, path)


def figure_builders() -> dict[str, Any]:
    """Letter -> function ``(trace arrays of one row, meta) -> matplotlib Figure`` (a-d)."""
    return {"a": figure_frames, "b": figure_evidence, "c": figure_dynamics, "d": figure_updates}


# ------------------------------------------------------------------------------------------


def _parse_only(only: str | Sequence[str] | None) -> list[str] | None:
    if only is None:
        return None
    items = only.split(",") if isinstance(only, str) else list(only)
    items = [x.strip().lower() for x in items if x.strip()]
    for x in items:
        if x not in FIGURES:
            raise FigureError(f"unknown figure {x!r} in --only: expected letters from {','.join(FIGURES)}")
    if not items:
        raise FigureError(f"--only is empty: expected letters from {','.join(FIGURES)}")
    return sorted(set(items))


def _select_trace(run_dir: Path, condition: str | None, trial: int | None) -> Path:
    traces = sorted((run_dir / TRACE_DIR).glob("*.npz"))
    recorded = ", ".join(p.stem for p in traces)
    if not traces:
        raise FigureError(
            f"{run_dir} has no traces ({TRACE_DIR}/*.npz), needed by figures a-d: record one with"
            f" `toolreach trace --condition moving_both --trial 0 --out {run_dir}`"
        )
    chosen = [
        p
        for p in traces
        if (condition is None or p.stem.rsplit("-", 1)[0] == condition)
        and (trial is None or int(p.stem.rsplit("-", 1)[1]) == trial)
    ]
    if not chosen:
        want = f"{condition or '*'}-{'*' if trial is None else f'{trial:03d}'}"
        raise FigureError(f"no trace {want} in {run_dir / TRACE_DIR} (recorded: {recorded})")
    return chosen[0]


def make_figures(
    run_dir: str | os.PathLike[str],
    only: str | Sequence[str] | None = None,
    *,
    condition: str | None = None,
    trial: int | None = None,
    out: str | os.PathLike[str] | None = None,
    dpi: int = 110,
) -> list[Path]:
    """Write the PNGs of figures ``only`` (default: all whose inputs ``run_dir`` holds).

    Figures a-d use the trace of ``(condition, trial)`` (default: the first recorded);
    figure e the run's summary. Raises :class:`FigureError` on bad input.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FigureError(f"{run_dir} is not a directory")
    wanted = _parse_only(only)
    has_run = (run_dir / "config.json").is_file()
    has_traces = any((run_dir / TRACE_DIR).glob("*.npz"))
    if wanted is None:
        wanted = [k for k in FIGURES if (k == "e" and has_run) or (k != "e" and has_traces)]
        if not wanted:
            _select_trace(run_dir, condition, trial)  # raises the missing-traces error
    if "e" in wanted and not has_run:
        raise FigureError(
            f"{run_dir} is not a run directory of `toolreach evaluate` (no config.json), needed by figure e"
        )
    out_dir = Path(out) if out is not None else run_dir / "figures"
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    trace_figs = [k for k in wanted if k != "e"]
    if trace_figs:
        arrays, meta = load_trace(_select_trace(run_dir, condition, trial))
        row = {k: v[0] for k, v in arrays.items() if k != "policies"}
        plt = _plt()
        for key in trace_figs:
            fig = figure_builders()[key](row, meta)
            path = out_dir / f"fig_{key}_{FIGURES[key]}.png"
            with atomic_path(path) as tmp:
                fig.savefig(tmp, dpi=dpi)
            plt.close(fig)
            written.append(path)
    if "e" in wanted:
        path = out_dir / f"fig_e_{FIGURES['e']}.png"
        figure_scores(run_dir, path)
        written.append(path)
    return written

"""The AIF-versus-RL comparison: run every agent through one protocol, then table and figures.

    python scripts/compare_agents.py                       # full protocol: 3 x 150 x 3000
    python scripts/compare_agents.py --trials 45           # a reduced protocol (stated in the table)
    python scripts/compare_agents.py --no-run --allow-old-digests   # rebuild table/figures from run dirs

For each agent (``aif``, ``aif-paper`` when registered, ``ppo`` and ``sac`` once per seed
model ``models/<algo>/seed*/model.zip`` (or ``--ppo-models`` / ``--sac-models``), ``oracle``,
``random``)
it runs :func:`toolreach_env.benchmark.runner.run` into ``OUT/runs/<name>/`` with ``resume=True``, so
a finished run directory is reused as it is and an interrupted one continues (the runner
fingerprints each directory with the protocol, model file and agent and env code; a
directory made by other code is deleted and redone unless ``--keep-stale``). Run
directories of a protocol other than the default go to ``OUT/runs-<trials>x<steps>-seed<S>/``.
``--trials-for AGENT=N`` runs one agent on the first ``N`` trials per condition only (the
same trials as the others' first ``N``; its rows say so). An agent that cannot be loaded is
skipped with a note. Then it writes into ``OUT``:

* ``table.md``: accuracy, time and error per condition and per speed band (0-2, 3-5, 6-8
  px/step) for every agent; PPO as mean +- standard deviation over its seeds, and each
  seed on its own; then the paired tests of every agent against ``aif`` per condition
  (accuracy with its interval, the exact McNemar p of every run with Holm's correction over
  the table, the seed-level intervals of the difference:
  :func:`toolreach_env.benchmark.paired.seed_comparisons`) and the aggregates over runs x
  conditions on scores normalised random = 0, oracle = 100 (IQM and P(aif > agent) with
  stratified-bootstrap intervals: :func:`toolreach_env.benchmark.aggregates.aggregate`);
* ``comparison.json``: the same numbers;
* ``performance_profile.png``: the fraction of each agent's runs x conditions whose
  normalised score exceeds tau, against tau, with 95 % bands;
* ``scores.png``: accuracy, time and error against speed per condition (PPO: the mean over
  seeds, shaded from the worst to the best seed);
* ``learning_curves.png``: PPO's protocol success (fixed evaluation trials) and mean
  episode return against env steps, one line per seed (from ``models/ppo/seed*/``);
* ``sample_efficiency.png`` and ``sample_efficiency.json``: evaluation success of PPO and
  SAC against env steps (mean over seeds, band from the worst to the best seed; from each
  seed's ``eval.jsonl``, the fixed evaluation trials of base seed 1000), with the ``aif``
  agent (0 training steps) and the ``oracle`` as horizontal lines (their accuracy on the
  full protocol, mean over conditions), and the first evaluated step at which an algorithm's
  mean reaches the aif line (or none).

``--curves-only`` draws only the two curve figures (no protocol run; aif and oracle lines
from their existing run directories). ``--no-run`` runs nothing: it reads the run
directories, and uses a run only if it is complete, untampered and of the protocol (the
checks of ``toolreach leaderboard add``); a run whose code digests are of an older scheme is
read only with ``--allow-old-digests``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import shutil
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from toolreach_env.benchmark import files  # noqa: E402
from toolreach_env.benchmark.agents import agent_available  # noqa: E402
from toolreach_env.benchmark.aggregates import aggregate, aggregates_markdown, outcomes  # noqa: E402
from toolreach_env.benchmark.leaderboard import validate_run  # noqa: E402
from toolreach_env.benchmark.paired import seed_comparison_markdown, seed_comparisons  # noqa: E402
from toolreach_env.benchmark.protocol import DEFAULT_CONDITIONS, ProtocolConfig  # noqa: E402
from toolreach_env.benchmark.report import plot_performance_profiles, plot_scores  # noqa: E402
from toolreach_env.benchmark.rundir import CONFIG_FILE, load_records  # noqa: E402
from toolreach_env.benchmark.runner import RunConfig, RunError, run  # noqa: E402
from toolreach_env.benchmark.stats import SPEED_BANDS, group_stats, summarize  # noqa: E402

METRICS = ("accuracy", "time", "error")
GROUPS = ("all", *(name for name, _, _ in SPEED_BANDS))
"""Columns of the table per condition: all speeds, then each speed band."""


def _value(stats: Mapping[str, Any], metric: str) -> float | None:
    """One number of a :func:`summarize` group: accuracy and pick rate in %, time, error."""
    key = {"accuracy": "accuracy", "time": "time_mean", "error": "error_mean", "picked": "pick_rate"}[metric]
    value = stats[key]
    if value is None:
        return None
    return 100.0 * value if metric in ("accuracy", "picked") else value


def _group(summary: Mapping[str, Any], condition: str, group: str) -> Mapping[str, Any]:
    block = summary[condition]
    return block["overall"] if group == "all" else block["by_band"].get(group, group_stats([]))


def seed_spread(per_seed: Sequence[Mapping[str, Any]], conditions: Sequence[str]) -> dict[str, Any]:
    """Mean, standard deviation (ddof 1), min and max over seeds of every table cell."""
    out: dict[str, Any] = {}
    for condition in conditions:
        out[condition] = {}
        for group in GROUPS:
            cells = [_group(s, condition, group) for s in per_seed]
            entry: dict[str, Any] = {"n_seeds": len(cells)}
            for metric in (*METRICS, "picked"):
                values = [v for v in (_value(c, metric) for c in cells) if v is not None]
                entry[metric] = {
                    "mean": float(np.mean(values)) if values else None,
                    "std": float(np.std(values, ddof=1)) if len(values) > 1 else None,
                    "min": float(np.min(values)) if values else None,
                    "max": float(np.max(values)) if values else None,
                    "n": len(values),
                }
            out[condition][group] = entry
    return out


def _cells(stats: Mapping[str, Any]) -> dict[str, Any]:
    return {"n": stats["n"], **{m: _value(stats, m) for m in (*METRICS, "picked")}}


def _single(summary: Mapping[str, Any], conditions: Sequence[str]) -> dict[str, Any]:
    """The table cells of one run: ``{condition: {group or "by_speed": cells}}``."""
    out: dict[str, Any] = {}
    for c in conditions:
        out[c] = {g: _cells(_group(summary, c, g)) for g in GROUPS}
        out[c]["by_speed"] = {speed: _cells(stats) for speed, stats in summary[c]["by_speed"].items()}
    return out


def _cell(stats: Mapping[str, Any], metric: str) -> str:
    value = stats[metric]
    if isinstance(value, Mapping):  # PPO over seeds
        if value["mean"] is None:
            return "-"
        digits = 1 if metric != "time" else 0
        spread = "" if value["std"] is None else f" ± {value['std']:.{digits}f}"
        missing = "" if value["n"] == stats["n_seeds"] else f" ({value['n']}/{stats['n_seeds']} seeds)"
        return f"{value['mean']:.{digits}f}{spread}{missing}"
    if value is None:
        return "-"
    return f"{value:.0f}" if metric == "time" else f"{value:.1f}"


def markdown_table(
    rows: Mapping[str, Mapping[str, Any]], conditions: Sequence[str], protocol: ProtocolConfig
) -> str:
    """One table per metric: agents as rows, condition x speed band as columns."""
    groups = GROUPS
    titles = {
        "accuracy": "Accuracy (% of trials successful)",
        "time": "Time (env steps to first reach the ball, successful trials only)",
        "error": "Error (mean tip-ball distance over the last 300 steps, px)",
    }
    lines = [
        "# AIF versus RL on the ToolReach benchmark",
        "",
        f"Protocol: {len(conditions)} conditions x {protocol.n_trials} trials x {protocol.n_steps} steps,"
        f" base seed {protocol.seed}; speed of trial k = k mod 9 px/step. PPO: mean ± standard"
        " deviation over seeds (each seed also on its own row). Columns: all speeds, then speed"
        " bands in px/step. Made by `python scripts/compare_agents.py` (see docs/rl.md); this file is"
        " rebuilt from the run directories under runs/ by `python scripts/compare_agents.py --no-run"
        " --allow-old-digests` (the statistics: docs/benchmark.md, Statistics).",
        "",
    ]
    for metric in METRICS:
        lines += [f"## {titles[metric]}", ""]
        head = ["agent"] + [f"{c} {g}" for c in conditions for g in groups]
        lines.append("| " + " | ".join(head) + " |")
        lines.append("|---|" + "---:|" * (len(head) - 1))
        for name, stats in rows.items():
            cells = [_cell(stats[c][g], metric) for c in conditions for g in groups]
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        lines.append("")
    lines += ["## Pick rate (% of trials with the tool grasped, all speeds)", ""]
    lines.append("| agent | " + " | ".join(conditions) + " |")
    lines.append("|---|" + "---:|" * len(conditions))
    for name, stats in rows.items():
        lines.append(f"| {name} | " + " | ".join(_cell(stats[c]["all"], "picked") for c in conditions) + " |")
    return "\n".join(lines) + "\n"


def _read_jsonl(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def plot_learning_curves(model_dirs: Sequence[Path], path: Path) -> bool:
    """Evaluation success and mean episode return against env steps, one line per seed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [(d, _read_jsonl(d / "eval.jsonl"), _read_jsonl(d / "curve.jsonl")) for d in model_dirs]
    runs = [r for r in runs if r[1] or r[2]]
    if not runs:
        return False
    fig, axes = plt.subplots(1, 2, figsize=(12, 4))
    for index, (directory, evals, curve) in enumerate(runs):
        color = f"C{index}"
        if evals:
            steps = [e["steps"] for e in evals]
            axes[0].plot(
                steps,
                [100 * e["success"] for e in evals],
                color=color,
                marker="o",
                label=f"{directory.name} (all conditions)",
            )
            for style, condition in zip(("--", ":", "-."), DEFAULT_CONDITIONS, strict=True):
                key = f"success_{condition}"
                if key in evals[0]:
                    label = condition if index == 0 else None
                    axes[0].plot(
                        steps, [100 * e[key] for e in evals], color=color, ls=style, alpha=0.6, label=label
                    )
        points = [(c["steps"], c["ep_return_mean"]) for c in curve if c.get("ep_return_mean") is not None]
        if points:
            axes[1].plot(*zip(*points, strict=True), color=color, label=directory.name)
    axes[0].set_title("protocol success on the fixed evaluation trials")
    axes[0].set_ylabel("success (%)")
    axes[0].set_ylim(-3, 103)
    axes[1].set_title("mean episode return (dense reward, 3000-step episodes)")
    axes[1].set_ylabel("return")
    for ax in axes:
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize="x-small")
    axes[1].legend(fontsize="small")
    fig.tight_layout()
    with files.atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return True


def sample_efficiency(
    algo_dirs: Mapping[str, Sequence[Path]], lines: Mapping[str, float], path: Path
) -> dict[str, Any]:
    """Draw evaluation success (mean and min-max band over seeds) against env steps; return the numbers.

    Seeds are compared on a common grid: the evaluated steps of the first seed up to the
    shortest run, other seeds linearly interpolated onto it.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    result: dict[str, Any] = {"lines": dict(lines), "algos": {}}
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for index, (algo, dirs) in enumerate(algo_dirs.items()):
        evaluated = [
            (d, [(e["steps"], 100 * e["success"]) for e in _read_jsonl(d / "eval.jsonl")]) for d in dirs
        ]
        evaluated = [(d, r) for d, r in evaluated if r]
        runs = [r for _, r in evaluated]
        if not runs:
            continue
        end = min(r[-1][0] for r in runs)
        grid = np.array([s for s, _ in runs[0] if s <= end], dtype=float)
        values = np.array([np.interp(grid, *np.array(r, dtype=float).T) for r in runs])
        mean = values.mean(axis=0)
        color = f"C{index}"
        # each seed's own curve too: seeds trained for different lengths show beyond the mean
        for r in runs:
            xs, ys = np.array(r, dtype=float).T
            ax.plot(xs, ys, color=color, lw=0.7, alpha=0.5)
        ax.plot(
            grid,
            mean,
            color=color,
            marker="o",
            ms=3,
            label=f"{algo} (mean of {len(runs)} seeds; thin: each seed)",
        )
        ax.fill_between(grid, values.min(axis=0), values.max(axis=0), color=color, alpha=0.2)
        crossing = None
        if "aif" in lines:
            reached = np.flatnonzero(mean >= lines["aif"])
            crossing = int(grid[reached[0]]) if reached.size else None
        best = int(np.argmax(mean))
        result["algos"][algo] = {
            "seeds": len(runs),
            "steps": grid.astype(int).tolist(),
            "mean": mean.tolist(),
            "min": values.min(axis=0).tolist(),
            "max": values.max(axis=0).tolist(),
            "best_mean": float(mean[best]),
            "best_mean_at": int(grid[best]),
            "reaches_aif_at": crossing,
            "per_seed": [
                {
                    "run": str(d.name),
                    "last_steps": int(r[-1][0]),
                    "last": float(r[-1][1]),
                    "best": float(max(v for _, v in r)),
                    "best_at": int(max(r, key=lambda e: e[1])[0]),
                }
                for d, r in evaluated
            ],
        }
    for style, (name, value) in zip(("-", "--", ":"), lines.items(), strict=False):
        label = f"{name} (no training steps)" if name.startswith("aif") else name
        ax.axhline(value, color="k", ls=style, lw=1, label=f"{label}: full protocol, mean of the conditions")
    ax.set_xscale("log")  # PPO's 10M steps and SAC's 1M on one axis
    ax.set_xlabel("env steps of training (log scale)")
    ax.set_ylabel("success (%)")
    ax.set_ylim(-3, 103)
    ax.set_title("sample efficiency: RL evaluation success (27 fixed trials) vs training steps")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small", loc="lower right")
    fig.tight_layout()
    with files.atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return result


def _mean_accuracy(summary: Mapping[str, Any], conditions: Sequence[str]) -> float:
    return float(np.mean([100.0 * summary[c]["overall"]["accuracy"] for c in conditions]))


def _runs_dir(out: Path, protocol: ProtocolConfig) -> Path:
    default = ProtocolConfig(conditions=protocol.conditions)
    if protocol == default:
        return out / "runs"
    return out / f"runs-{protocol.n_trials}x{protocol.n_steps}-seed{protocol.seed}"


def _run_agent(
    name: str,
    agent: str,
    options: Mapping[str, Any],
    protocol: ProtocolConfig,
    out: Path,
    args: argparse.Namespace,
) -> list[dict[str, Any]] | None:
    run_dir = _runs_dir(out, protocol) / name
    if args.no_run:
        if not (run_dir / CONFIG_FILE).is_file():
            return None
        checked = validate_run(run_dir, declared=protocol, allow_old_digests=args.allow_old_digests)
        return list(checked.contents.records)
    if args.fresh and run_dir.exists():
        shutil.rmtree(run_dir)
    config = RunConfig(
        protocol=protocol,
        agent=agent,
        agent_options=tuple(options.items()),
        workers=args.workers,
        batch_size=args.batch_size,
        progress=not args.no_progress,
    )
    print(f"compare_agents: {name} -> {run_dir}", file=sys.stderr)
    try:
        result = run(config, run_dir, resume=True)
    except RunError as exc:
        if "different configuration" not in str(exc) or args.keep_stale:
            raise
        # results of older code or another protocol: derived data, so redo them
        print(f"compare_agents: {name}: stale run ({exc}); rerunning", file=sys.stderr)
        shutil.rmtree(run_dir)
        result = run(config, run_dir, resume=True)
    print(
        f"compare_agents: {name}: {result.new_trials} new trials, {result.wall_time:.0f} s", file=sys.stderr
    )
    return list(result.records)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(allow_abbrev=False, description=__doc__.split("\n\n")[0])
    parser.add_argument("--agents", nargs="+", default=["aif", "aif-paper", "ppo", "sac", "oracle", "random"])
    parser.add_argument(
        "--ppo-models",
        nargs="*",
        type=Path,
        default=None,
        help="PPO model files (default: models/ppo/seed*/model.zip)",
    )
    parser.add_argument(
        "--sac-models",
        nargs="*",
        type=Path,
        default=None,
        help="SAC model files (default: models/sac/seed*/model.zip)",
    )
    parser.add_argument(
        "--curves-only", action="store_true", help="only the learning-curve figures (no runs)"
    )
    parser.add_argument("--trials", type=int, default=150, help="trials per condition (default 150)")
    parser.add_argument("--steps", type=int, default=3000, help="env steps per trial (default 3000)")
    parser.add_argument("--seed", type=int, default=0, help="base seed of the trials (default 0)")
    parser.add_argument("--workers", type=int, default=None, help="worker processes (default: all cores)")
    parser.add_argument("--batch-size", type=int, default=None)
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "comparison")
    parser.add_argument(
        "--no-run", action="store_true", help="only rebuild outputs from existing (checked) run dirs"
    )
    parser.add_argument(
        "--allow-old-digests",
        action="store_true",
        help="with --no-run, also read runs whose code digests are of an older scheme (cannot be checked)",
    )
    parser.add_argument("--fresh", action="store_true", help="delete and redo the agents' run dirs")
    parser.add_argument(
        "--keep-stale",
        action="store_true",
        help="skip (do not redo) a run dir made by other code or another protocol",
    )
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument(
        "--trials-for",
        action="append",
        default=[],
        metavar="AGENT=N",
        help="run AGENT on the first N trials per condition only (e.g. aif=45), repeatable",
    )
    args = parser.parse_args(argv)
    reduced = {}
    for item in args.trials_for:
        agent, _, count = item.partition("=")
        reduced[agent] = int(count)

    conditions = DEFAULT_CONDITIONS
    protocol = ProtocolConfig(conditions=conditions, n_trials=args.trials, n_steps=args.steps, seed=args.seed)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    given = {"ppo": args.ppo_models, "sac": args.sac_models}
    rl_models = {
        algo: given[algo]
        if given[algo] is not None
        else sorted((ROOT / "models" / algo).glob("seed*/model.zip"))
        for algo in given
    }
    rl_dirs = {
        algo: sorted(d for d in (ROOT / "models" / algo).glob("seed*") if (d / "eval.jsonl").is_file())
        if given[algo] is None
        else sorted({m.parent for m in given[algo]})
        for algo in given
    }
    if args.curves_only:
        lines = {}
        for name in ("aif", "oracle"):
            records = load_records(_runs_dir(out, protocol) / name / "trials.jsonl")
            if records:
                lines[name] = _mean_accuracy(summarize(records), conditions)
        plot_learning_curves(rl_dirs["ppo"], out / "learning_curves.png")
        numbers = sample_efficiency(rl_dirs, lines, out / "sample_efficiency.png")
        files.write_json(out / "sample_efficiency.json", numbers, indent=1)
        print(
            json.dumps(
                {
                    a: {k: v for k, v in n.items() if k not in ("steps", "mean", "min", "max")}
                    for a, n in numbers["algos"].items()
                }
            )
        )
        return 0
    rows: dict[str, Any] = {}
    notes: list[str] = []
    per_seed: dict[str, Any] = {}
    summaries: dict[str, Any] = {}
    runs_of: dict[str, dict[str, list[dict[str, Any]]]] = {}  # label -> {run -> records}: the paired tests'
    for agent in args.agents:
        if agent in rl_models:
            seeds = []
            seed_records: dict[str, list[dict[str, Any]]] = {}
            for model in rl_models[agent]:
                name = f"{agent}-{model.parent.name}"
                try:
                    records = _run_agent(name, agent, {"model": str(model)}, protocol, out, args)
                except RunError as exc:
                    notes.append(f"{name}: {exc}")
                    continue
                if records:
                    per_seed[name] = summarize(records)
                    seeds.append(per_seed[name])
                    seed_records[name] = records
            if not seeds:
                notes.append(
                    f"{agent}: no trained model found under models/{agent}/seed*/ (train one: docs/rl.md)"
                )
                continue
            label = f"{agent} ({len(seeds)} seeds)"
            runs_of[label] = seed_records
            rows[label] = seed_spread(seeds, conditions)
            summaries[label] = seeds
            continue
        if not args.no_run and not agent_available(agent):
            notes.append(f"{agent}: not available here (cannot be imported), skipped")
            continue
        own = protocol
        label = agent
        if agent in reduced and reduced[agent] != protocol.n_trials:
            own = dataclasses.replace(protocol, n_trials=reduced[agent])
            label = f"{agent} (first {own.n_trials} trials)"
            notes.append(
                f"{agent}: reduced protocol, the first {own.n_trials} of the {protocol.n_trials} trials per"
                " condition (the same trials the other agents ran first)"
            )
        try:
            records = _run_agent(agent, agent, {}, own, out, args)
        except RunError as exc:
            notes.append(f"{agent}: {exc}")
            continue
        if records:
            summaries[label] = summarize(records)
            rows[label] = _single(summaries[label], conditions)
            runs_of[label] = {label: records}
    for name, summary in per_seed.items():
        rows[f"  {name}"] = _single(summary, conditions)
    curves = plot_learning_curves(rl_dirs["ppo"], out / "learning_curves.png")
    lines = {
        name: _mean_accuracy(summaries[name], conditions) for name in ("aif", "oracle") if name in summaries
    }
    numbers = sample_efficiency(rl_dirs, lines, out / "sample_efficiency.png")
    files.write_json(out / "sample_efficiency.json", numbers, indent=1)
    if not rows:
        print("compare_agents: nothing to compare", file=sys.stderr)
        return 1
    table = markdown_table(rows, conditions, protocol)
    statistics_text, statistics = paired_statistics(runs_of, out / "performance_profile.png", notes)
    table += statistics_text
    if notes:
        table += "\nNotes:\n\n" + "\n".join(f"- {n}" for n in notes) + "\n"
    files.write_atomic(out / "table.md", table)
    files.write_atomic(
        out / "comparison.json",
        json.dumps(
            {"protocol": protocol.to_dict(), "rows": rows, **statistics, "notes": notes},
            indent=1,
            default=_json_default,
        )
        + "\n",
    )
    plot_scores(summaries, out / "scores.png")
    print(table)
    print(
        f"written: {out}/table.md, comparison.json, scores.png"
        + (", performance_profile.png" if "aggregates" in statistics else "")
        + (", learning_curves.png" if curves else "")
    )
    return 0


REFERENCE, RANDOM, ORACLE = "aif", "random", "oracle"
"""The agent every other is tested against, and the two that fix the normalised score (0, 100)."""


def paired_statistics(
    runs_of: Mapping[str, Mapping[str, Sequence[Mapping[str, Any]]]], figure: Path, notes: list[str]
) -> tuple[str, dict[str, Any]]:
    """The markdown sections and JSON entries of the paired tests against :data:`REFERENCE`
    and of the aggregates (which also draw ``figure``); a section that lacks its agents is
    left out with a note."""
    if REFERENCE not in runs_of:
        notes.append(f"no paired tests or aggregates: the {REFERENCE} run is missing")
        return "", {}
    (reference,) = runs_of[REFERENCE].values()
    others = {label: runs for label, runs in runs_of.items() if label != REFERENCE}
    paired = seed_comparisons(reference, others)
    text = f"\n## Paired tests against {REFERENCE} (accuracy, same trials)\n\n"
    text += seed_comparison_markdown(paired, REFERENCE)
    numbers: dict[str, Any] = {"paired": [dataclasses.asdict(row) for row in paired]}
    if RANDOM not in runs_of or ORACLE not in runs_of:
        notes.append(f"no aggregates: they need the {RANDOM} and {ORACLE} runs (the score's 0 and 100)")
        return text, numbers
    try:
        data = outcomes({label: list(runs.values()) for label, runs in runs_of.items()})
        result = aggregate(data, reference=REFERENCE, random=RANDOM, oracle=ORACLE)
    except ValueError as exc:  # e.g. an oracle that never beats random on a short protocol
        notes.append(f"no aggregates: {exc}")
        return text, numbers
    trials = data.speeds.shape[1]
    text += f"\n## Aggregates over runs x conditions (normalised scores, {trials} shared trials per condition)\n\n"
    text += aggregates_markdown(result, random=RANDOM, oracle=ORACLE)
    text += "\nPerformance profiles (the fraction of runs x conditions above each score): `performance_profile.png`.\n"
    plot_performance_profiles(
        result.thresholds,
        result.profiles,
        figure,
        title="performance profiles, 95 % stratified-bootstrap bands",
    )
    numbers["aggregates"] = {
        "conditions": list(result.conditions),
        "normalisers": {"zero": RANDOM, "hundred": ORACLE},
        "trials_per_condition": trials,
        "scores": {agent: scores.tolist() for agent, scores in result.scores.items()},
        "iqm": {agent: dataclasses.asdict(e) for agent, e in result.iqm.items()},
        f"probability_{REFERENCE}_better": {
            agent: dataclasses.asdict(e) for agent, e in result.improvement.items()
        },
        "profile_thresholds": result.thresholds.tolist(),
        "profiles": {agent: p.tolist() for agent, p in result.profiles.items()},
    }
    return text, numbers


def _json_default(value: Any) -> Any:
    if isinstance(value, float) and math.isnan(value):
        return None
    raise TypeError(type(value))


if __name__ == "__main__":
    sys.exit(main())

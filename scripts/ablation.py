"""Ablation of the AIF agent's departures from the paper, and the pooled fresh-seed table.

Each row of :data:`ROWS` reverts one departure of the tuned default (or one group of
departures that only work together) to the paper's value and runs the full protocol
(3 conditions x 150 trials x 3000 steps) on base seed 7, a seed used for nothing else;
the rows ``default`` and ``paper preset`` (the agent ``aif-paper``) frame them. Runs go to
``results/ablation/runs/<row>/`` through ``toolreach evaluate --resume`` (a finished run is
reused, an interrupted one continues), ``--jobs`` at a time under ``nice``.

    python scripts/ablation.py --jobs 2            # run what is missing, then the report
    python scripts/ablation.py --no-run            # only the report from the run dirs
    python scripts/ablation.py --fresh results/comparison/runs-fresh   # pooled fresh-seed table

The report (``results/ablation/table.md``, ``ablation.json``, ``ablation.png``): accuracy
per condition and speed band (0-2, 3-5, 6-8 px/step) with 95 % Wilson intervals, the share
of reversed grips (|grip angle| > 90 deg at the grasp) and of trials whose discrete
posterior ends at "at ball / grasped", and perception alone (:func:`perception_errors`: the
arm moved by a scripted policy on the ablation seed's first static layouts, the hand belief
and the tool pathway's grasp point against the truth; seconds per row, computed with the
report). ``--fresh DIR`` instead pools ``DIR/<agent>-seed<S>``
run directories per agent and writes ``DIR/table.md`` and ``DIR/pooled.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from toolreach_env.benchmark import files  # noqa: E402
from toolreach_env.benchmark.protocol import DEFAULT_CONDITIONS  # noqa: E402
from toolreach_env.benchmark.rundir import load_records  # noqa: E402
from toolreach_env.benchmark.stats import SPEED_BANDS, speed_band, wilson_interval  # noqa: E402

SEED = 7
"""Base seed of every ablation run (not used for tuning or for any other result)."""

ROWS: tuple[tuple[str, str, dict[str, Any], str], ...] = (
    ("default", "aif", {}, "the tuned default (every row below reverts one of its departures)"),
    ("paper preset", "aif-paper", {}, "Algorithms 1-6 as written, reference parameters"),
    (
        "solver: jacobi",
        "aif",
        {"ext_solver": "jacobi"},
        "Euler steps of every unit (preconditioned), same priors, instead of the Gauss-Newton solver",
    ),
    (
        "no pre-grasp",
        "aif",
        {"pre_grasp_distance": 0.0},
        "pre_grasp_distance 40 -> 0: the hand goes straight at the tool's origin",
    ),
    ("no body prior", "aif", {"pi_body": 0.0}, "pi_body 0.02 -> 0"),
    (
        "no grasp/grip priors",
        "aif",
        {"pi_grasp_axis": 0.0, "pi_grip": 0.0, "pi_in_hand": 0.0},
        "pi_grasp_axis, pi_grip, pi_in_hand -> 0",
    ),
    (
        "exact prior curvature",
        "aif",
        {"gn_gated_priors": True},
        "gn_gated_priors False -> True: the Gauss-Newton curvature counts the gated priors with"
        " their gates' weight (the paper has no Gauss-Newton step; a detail of that solver)",
    ),
    ("no observed velocities", "aif", {"pi_vel_obs": 0.0}, "pi_vel_obs 4 -> 0"),
    ("no first-order chain", "aif", {"pi_ext1": 0.0}, "pi_ext1 2 -> 0"),
    ("no target feed-forward", "aif", {"intention_ff": False}, "intention_ff True -> False"),
    (
        "dynamics precisions 1",
        "aif",
        {
            "pi_x_ext_tool": 1.0,
            "pi_x_free": 1.0,
            "pi_x_target": 1.0,
            "pi_x_int": 1.0,
            "pi_x_pot": 1.0,
            "pi_x_grip": 1.0,
        },
        "every dynamics precision 1 (tool pathway, levels 1-3, targets, arm joints, potential joints)",
    ),
    (
        "extrinsic precisions 0.5/1",
        "aif",
        {"pi_ext_pos": 0.5, "pi_ext_phi": 1.0},
        "pi_ext_pos 20 -> 0.5, pi_ext_phi 20 -> 1",
    ),
    ("vision of the arm 0.1", "aif", {"pi_vis_arm": 0.1}, "pi_vis_arm 1.0 -> 0.1"),
    ("vision of the origin 1", "aif", {"pi_vis_origin": 1.0}, "pi_vis_origin 5 -> 1"),
    ("lambda_ext 0.24", "aif", {"lambda_ext": 0.24}, "lambda_ext 0.1 -> 0.8 per 0.3 time units"),
    ("intentions pull targets", "aif", {"pull_target": True}, "pull_target False -> True"),
    (
        "discrete gains",
        "aif",
        {"a_precision": 0.95, "gamma_policy": 1.0},
        "a_precision 0.999 -> 0.95, gamma_policy 4 -> 1",
    ),
    ("no action feed-forward", "aif", {"action_ff": 0.0}, "action_ff 1 -> 0"),
    (
        "paper action update",
        "aif",
        {"action_gain": 0.3, "action_integrate": True},
        "action_gain 1 -> 0.3 per 0.3 time units, the action integrated (a += a_dot) instead of set",
    ),
)
"""(row name, agent, AgentConfig overrides, what is reverted)."""


PERCEPTION_LAYOUTS = 6
"""Static layouts (trials 0-5 of the ablation seed) of the perception columns."""
PERCEPTION_STEPS = 200
"""Steps of the scripted arm; errors are averaged over the second half."""


def _scripted_action(t: int) -> np.ndarray:
    """Slow sinusoids, a different phase per joint: the arm sweeps its workspace."""
    return (0.5 * np.sin(0.03 * t + np.arange(4.0))).astype(np.float32)


def perception_errors(agent: str, options: Mapping[str, Any]) -> dict[str, float]:
    """Perception alone, one row's configuration: the agent only perceives while a scripted
    policy moves the arm, on :data:`PERCEPTION_LAYOUTS` static layouts of base seed
    :data:`SEED`. Returns, in px over the last half of :data:`PERCEPTION_STEPS` steps, the
    mean distance of the arm's hand belief from the true hand (``hand``) and the mean and
    largest distance of the tool pathway's hand (the grasp point the arm is sent to) from
    the tool's origin (``grasp_point``, ``grasp_point_max``, per layout)."""
    from aif_agent import AgentConfig, AIFAgent
    from aif_agent.presets import PAPER
    from aif_agent.state import HAND_LEVEL, TOOL
    from toolreach_env import ToolReachEnv
    from toolreach_env.benchmark.policy import stack_observations
    from toolreach_env.benchmark.protocol import ProtocolConfig, make_trial

    cfg = dataclasses.replace(PAPER if agent == "aif-paper" else AgentConfig(), **options)
    protocol = ProtocolConfig(conditions=("static",), seed=SEED)
    specs = [make_trial(protocol, "static", k) for k in range(PERCEPTION_LAYOUTS)]
    envs = [ToolReachEnv(condition="static") for _ in specs]
    obs = stack_observations(
        [e.reset(seed=s.seed, options=s.reset_options())[0] for e, s in zip(envs, specs, strict=True)]
    )
    policy = AIFAgent(cfg, batch_size=len(envs))
    policy.reset(obs)
    hand, grasp = [], []
    for t in range(PERCEPTION_STEPS):
        obs = stack_observations([e.step(_scripted_action(t))[0] for e in envs])
        policy.perceive(obs)
        if t >= PERCEPTION_STEPS // 2:
            tr = policy.trace()
            hand.append(np.linalg.norm(tr["hand_px"] - obs["link_positions"][:, 3], axis=1))
            tool_hand = tr["mu_ext"][:, HAND_LEVEL, TOOL, :2] * cfg.arm_length
            grasp.append(np.linalg.norm(tool_hand - obs["tool"][:, 0], axis=1))
    for e in envs:
        e.close()
    per_layout = np.mean(grasp, axis=0)
    return {
        "hand": float(np.mean(hand)),
        "grasp_point": float(per_layout.mean()),
        "grasp_point_max": float(per_layout.max()),
    }


def slug(name: str) -> str:
    """Directory name of a row."""
    return "".join(c if c.isalnum() else "-" for c in name.lower()).strip("-").replace("--", "-")


def command(agent: str, options: Mapping[str, Any], seed: int, out: Path, trials: int) -> list[str]:
    """The ``toolreach evaluate`` command of one run (one worker, resumable)."""
    exe = str(Path(sys.executable).with_name("toolreach"))
    cmd = [
        "nice",
        "-n",
        "10",
        exe,
        "evaluate",
        "--agent",
        agent,
        "--seed",
        str(seed),
        "--trials",
        str(trials),
        "--out",
        str(out),
        "--workers",
        "1",
        "--no-progress",
    ]
    if out.exists():
        cmd.append("--resume")
    for key, value in options.items():
        cmd += ["--agent-option", f"{key}={json.dumps(value)}"]
    return cmd


def finished(out: Path) -> bool:
    """Whether a run directory holds its summary (the run ended)."""
    return (out / "summary.json").exists()


def run_all(jobs: Sequence[tuple[list[str], Path]], parallel: int) -> None:
    """Run the commands, ``parallel`` at a time; each one's output goes to ``OUT.log``."""
    pending = [j for j in jobs if not finished(j[1])]
    active: list[tuple[subprocess.Popen, Path]] = []
    while pending or active:
        while pending and len(active) < parallel:
            cmd, out = pending.pop(0)
            out.parent.mkdir(parents=True, exist_ok=True)
            log = open(out.with_suffix(".log"), "a")  # noqa: SIM115 - closed with the process
            print(f"start {out.name}: {' '.join(cmd)}", flush=True)
            active.append((subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT), out))
        time.sleep(5)
        for proc, out in list(active):
            if proc.poll() is not None:
                active.remove((proc, out))
                print(f"done {out.name} (exit {proc.returncode})", flush=True)


def _share(flags: Sequence[bool]) -> dict[str, Any]:
    k, n = sum(flags), len(flags)
    low, high = wilson_interval(k, n)
    return {"value": k / n if n else None, "k": k, "n": n, "ci": [low, high]}


def row_stats(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Accuracy per condition and band, grips and end states of one run (or pooled runs)."""
    out: dict[str, Any] = {}
    for cond in sorted({r["condition"] for r in records}):
        recs = [r for r in records if r["condition"] == cond]
        cell = {"all": _share([bool(r["success"]) for r in recs])}
        for band, _, _ in SPEED_BANDS:
            group = [r for r in recs if speed_band(float(r["speed"])) == band]
            if group:
                cell[band] = _share([bool(r["success"]) for r in group])
        grips = [abs(r["grip_angle"]) > 90.0 for r in recs if r.get("grip_angle") is not None]
        cell["reversed_grip"] = _share(grips)
        ends = [
            r["agent_summary"]["discrete_state"] == "at ball / grasped"
            for r in recs
            if r.get("success") and r.get("agent_summary")
        ]
        cell["ends_at_ball"] = _share(ends) if ends else None
        out[cond] = cell
    return out


def _pct(cell: Mapping[str, Any] | None, ci: bool = True) -> str:
    if not cell or cell["value"] is None:
        return "-"
    text = f"{100 * cell['value']:.1f}"
    if ci:
        text += f" [{100 * cell['ci'][0]:.0f}, {100 * cell['ci'][1]:.0f}]"
    return text


def markdown(
    rows: Mapping[str, Mapping[str, Any]],
    conditions: Sequence[str],
    title: str,
    notes: Mapping[str, str] | None = None,
    perception: Mapping[str, Mapping[str, float]] | None = None,
) -> str:
    """Accuracy table (% and 95 % Wilson interval), a grips / end-state table and, with
    ``perception`` (:func:`perception_errors` per row), a perception table."""
    groups = ("all", *(b for b, _, _ in SPEED_BANDS))
    head = "| row | " + " | ".join(f"{c} {g}" for c in conditions for g in groups) + " |"
    lines = [
        title,
        "",
        "## Accuracy, % [95 % interval]",
        "",
        head,
        "|---|" + "---:|" * (len(conditions) * len(groups)),
    ]
    for name, stats in rows.items():
        cells = [_pct(stats.get(c, {}).get(g)) for c in conditions for g in groups]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "## Reversed grips (% of grasps) and discrete end state (% of successful trials"
        " ending at 'at ball / grasped')",
        "",
        "| row | " + " | ".join(f"{c} reversed | {c} ends at ball" for c in conditions) + " |",
        "|---|" + "---:|" * (2 * len(conditions)),
    ]
    for name, stats in rows.items():
        cells = []
        for c in conditions:
            cell = stats.get(c, {})
            cells += [_pct(cell.get("reversed_grip")), _pct(cell.get("ends_at_ball"))]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    if perception:
        lines += [
            "",
            f"## Perception alone (px; the arm moved by a scripted policy, {PERCEPTION_LAYOUTS}"
            f" static layouts of base seed {SEED}, steps {PERCEPTION_STEPS // 2}-{PERCEPTION_STEPS})",
            "",
            "| row | hand belief - true hand | grasp point - tool origin, mean | same, worst layout |",
            "|---|---:|---:|---:|",
        ]
        lines += [
            f"| {name} | {e['hand']:.1f} | {e['grasp_point']:.1f} | {e['grasp_point_max']:.1f} |"
            for name, e in perception.items()
        ]
    if notes:
        lines += ["", "## Rows", ""] + [f"- **{k}**: {v}" for k, v in notes.items()]
    return "\n".join(lines) + "\n"


def plot(rows: Mapping[str, Mapping[str, Any]], conditions: Sequence[str], path: Path) -> None:
    """Accuracy per row (all speeds), one panel per condition, 95 % intervals as bars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(rows)
    fig, axes = plt.subplots(
        1, len(conditions), figsize=(4.2 * len(conditions), 0.32 * len(names) + 1.5), sharey=True
    )
    for ax, cond in zip(axes, conditions, strict=True):
        vals, lows, highs = [], [], []
        for n in names:
            cell = rows[n].get(cond, {}).get("all")
            v = cell["value"] if cell else float("nan")
            vals.append(100 * v)
            # a Wilson bound can sit a rounding error on the wrong side of 0 % or 100 %
            lows.append(max(0.0, 100 * (v - cell["ci"][0])) if cell else 0)
            highs.append(max(0.0, 100 * (cell["ci"][1] - v)) if cell else 0)
        y = range(len(names))
        colors = [
            "tab:blue" if "default" in n else "tab:red" if n == "paper preset" else "tab:gray" for n in names
        ]
        ax.barh(y, vals, xerr=[lows, highs], color=colors, capsize=2)
        ax.axvline(vals[names.index("default")], color="tab:blue", lw=0.8, ls="--")
        ax.set_title(cond)
        ax.set_xlim(0, 100)
        ax.set_xlabel("accuracy (%)")
    axes[0].set_yticks(range(len(names)), names)
    axes[0].invert_yaxis()
    fig.suptitle(f"Ablation: one departure reverted to the paper's value per row (base seed {SEED})")
    fig.tight_layout()
    with files.atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def ablation_report(out: Path) -> None:
    rows: dict[str, Any] = {}
    notes: dict[str, str] = {}
    perception: dict[str, dict[str, float]] = {}
    for name, agent, options, what in ROWS:
        run_dir = out / "runs" / slug(name)
        if not finished(run_dir):
            print(f"skip {name}: {run_dir} has no summary yet")
            continue
        rows[name] = row_stats(load_records(run_dir / "trials.jsonl"))
        perception[name] = perception_errors(agent, options)
        opts = ", ".join(f"{k}={v}" for k, v in options.items()) or "-"
        notes[name] = f"{what} (agent `{agent}`, options: {opts})"
    conditions = list(DEFAULT_CONDITIONS)
    sizes = sorted(
        {
            json.loads((out / "runs" / slug(n) / "config.json").read_text())["protocol"]["n_trials"]
            for n in rows
        }
    )
    title = (
        f"# Ablation of the AIF agent\n\nProtocol: 3 conditions x {'/'.join(map(str, sizes))} trials"
        f" x 3000 steps (trial k at speed k mod 9 px/step) on base seed {SEED}, used for"
        " nothing else. Each row reverts one departure of the default (or one group) to the"
        " paper's value; every row faces the same trials. Regenerate with"
        f" `python scripts/ablation.py --trials {sizes[0] if sizes else 150}`."
    )
    files.write_atomic(out / "table.md", markdown(rows, conditions, title, notes, perception))
    files.write_atomic(
        out / "ablation.json", json.dumps({"seed": SEED, "rows": rows, "perception": perception}, indent=1)
    )
    if rows:
        plot(rows, conditions, out / "ablation.png")
    print((out / "table.md").read_text())


def fresh_report(base: Path) -> None:
    """Pool ``base/<agent>-seed<S>/`` run dirs per agent; ratios against the oracle."""
    found: dict[tuple[str, int], list[Path]] = {}
    for run_dir in sorted(base.iterdir()):
        match = re.fullmatch(r"(.+)-seed(\d+)(-static)?", run_dir.name)
        if run_dir.is_dir() and match is not None and finished(run_dir):
            found.setdefault((match.group(1), int(match.group(2))), []).append(run_dir)
    # pool only the seeds every agent has finished, so that all face the same trials
    agents = sorted({a for a, _ in found})
    common = sorted(set.intersection(*({s for a2, s in found if a2 == a} for a in agents))) if agents else []
    pooled: dict[str, list[dict[str, Any]]] = {}
    seeds: dict[str, list[int]] = {a: common for a in agents}
    for (agent, seed), dirs in found.items():
        if seed in common:
            for run_dir in dirs:
                pooled.setdefault(agent, []).extend(load_records(run_dir / "trials.jsonl"))
    rows = {f"{a} (seeds {', '.join(map(str, sorted(seeds[a])))})": row_stats(r) for a, r in pooled.items()}
    conditions = [c for c in ("static", *DEFAULT_CONDITIONS) if any(c in stats for stats in rows.values())]
    title = (
        "# Fresh-seed results, pooled\n\nFull protocol per base seed; trials pooled over the"
        " seeds. No choice of the agent was made on these seeds (tuning: base seed 100+)."
        " Regenerate with `python scripts/ablation.py --fresh " + str(base) + "`."
    )
    text = markdown(rows, conditions, title)
    by_agent = {a: row_stats(r) for a, r in pooled.items()}
    if "aif" in by_agent and "oracle" in by_agent:
        text += (
            "\n## AIF / oracle accuracy ratio\n\n| condition | "
            + " | ".join(("all", *(b for b, _, _ in SPEED_BANDS)))
            + " |\n|---|"
            + "---:|" * 4
            + "\n"
        )
        for c in conditions:
            cells = []
            for g in ("all", *(b for b, _, _ in SPEED_BANDS)):
                a, o = by_agent["aif"].get(c, {}).get(g), by_agent["oracle"].get(c, {}).get(g)
                cells.append(f"{a['value'] / o['value']:.3f}" if a and o and o["value"] else "-")
            text += f"| {c} | " + " | ".join(cells) + " |\n"
    files.write_atomic(base / "table.md", text)
    files.write_atomic(base / "pooled.json", json.dumps({"seeds": seeds, "rows": by_agent}, indent=1))
    print(text)


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(allow_abbrev=False, description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "ablation")
    ap.add_argument("--jobs", type=int, default=2, help="runs at a time (default 2)")
    ap.add_argument("--no-run", action="store_true", help="only write the report")
    ap.add_argument(
        "--trials",
        type=int,
        default=150,
        help="trials per condition (default 150, the full protocol; the committed"
        " ablation used 45 = 5 per speed level, for compute)",
    )
    ap.add_argument("--only", nargs="*", default=None, help="row names to run (default all)")
    ap.add_argument(
        "--fresh",
        type=Path,
        default=None,
        help="pool the run dirs DIR/<agent>-seed<S>/ into DIR/table.md instead",
    )
    args = ap.parse_args(argv)
    if args.jobs < 1:
        ap.error(f"--jobs must be >= 1, got {args.jobs}")
    if args.trials < 1:
        ap.error(f"--trials must be >= 1, got {args.trials}")
    if args.fresh is not None:
        if not args.fresh.is_dir():
            ap.error(f"--fresh: {args.fresh} is not a directory")
        fresh_report(args.fresh)
        return
    if not args.no_run:
        names = {n for n, _, _, _ in ROWS}
        unknown = set(args.only or ()) - names
        if unknown:
            ap.error(f"--only: unknown row(s) {sorted(unknown)}; expected some of {sorted(names)}")
        jobs = [
            (
                command(agent, options, SEED, args.out / "runs" / slug(name), args.trials),
                args.out / "runs" / slug(name),
            )
            for name, agent, options, _ in ROWS
            if args.only is None or name in args.only
        ]
        run_all(jobs, args.jobs)
    ablation_report(args.out)


if __name__ == "__main__":
    main()

"""The ``toolreach`` command: evaluate agents on the benchmark, compare runs, run the demo.

``toolreach evaluate --agent oracle`` runs the paper's protocol (3 conditions x 150 trials x
3000 steps) and writes a run directory; ``toolreach compare DIR ...`` puts several runs in
one table and figure; ``toolreach demo`` runs a small protocol with the best agent
available. Bad input prints one ``toolreach: error: ...`` line and exits with code 2.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from toolreach_env.policy import AGENTS, agent_available, load_factory
from toolreach_env.protocol import CONDITIONS, DEFAULT_CONDITIONS, ProtocolConfig, summary_markdown
from toolreach_env.runner import (
    PLOT_FILE,
    TABLE_FILE,
    RunConfig,
    RunError,
    RunInterrupted,
    load_run,
    plot_scores,
    run,
)

__all__ = ["build_parser", "main"]

EXIT_USAGE = 2
DEMO_TRIALS = 18
DEMO_STEPS = 3000


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr (exit code 2)."""

    def error(self, message: str) -> NoReturn:
        sys.stderr.write(f"toolreach: error: {message} (see {self.prog} --help)\n")
        raise SystemExit(EXIT_USAGE)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return value


def _key_value(text: str) -> tuple[str, Any]:
    key, sep, raw = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    if isinstance(value, list):
        value = tuple(value)
    return key, value


def _conditions(values: Sequence[str] | None) -> tuple[str, ...]:
    if not values:
        return DEFAULT_CONDITIONS
    if list(values) == ["all"]:
        return CONDITIONS
    for value in values:
        if value not in CONDITIONS:
            raise RunError(
                f"unknown condition {value!r}: use {', '.join(CONDITIONS)} or 'all'"
            )
    return tuple(values)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``toolreach`` (its subcommands each have ``--help``)."""
    parser = _Parser(
        prog="toolreach",
        description="Evaluate agents on the ToolReach tool-use benchmark (SPEC section 3).",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    evaluate = commands.add_parser(
        "evaluate",
        help="run an agent through the benchmark protocol",
        description=(
            "Run an agent through the protocol: per-trial results are appended to"
            " OUT/trials.jsonl as trials finish; OUT/summary.json, summary.md and scores.png"
            " are written at the end. An interrupted run continues with --resume."
        ),
    )
    evaluate.add_argument(
        "--agent",
        required=True,
        help=f"agent name ({', '.join(AGENTS)}) or 'module:factory' for your own policy",
    )
    _add_protocol_arguments(evaluate, trials=150, steps=3000)
    evaluate.add_argument(
        "--out",
        type=Path,
        help="run directory (default: runs/AGENT-<hash of the configuration and code>)",
    )
    evaluate.add_argument(
        "--resume", action="store_true", help="continue the run in --out, rerunning nothing"
    )
    evaluate.add_argument("--model", type=Path, help="model file, for agents that need one (ppo)")
    evaluate.add_argument(
        "--agent-option",
        type=_key_value,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="extra keyword option for the agent factory (JSON value), repeatable",
    )
    evaluate.add_argument(
        "--by-speed", action="store_true", help="also print the per-speed table"
    )

    compare = commands.add_parser(
        "compare",
        help="one table and one figure for several runs",
        description="Compare run directories written by `toolreach evaluate`.",
    )
    compare.add_argument("dirs", nargs="+", type=Path, metavar="DIR", help="run directories")
    compare.add_argument(
        "--out",
        type=Path,
        default=Path("runs/compare"),
        help="prefix of the written files PREFIX.md and PREFIX.png (default: runs/compare)",
    )
    compare.add_argument("--by-speed", action="store_true", help="include the per-speed rows")

    demo = commands.add_parser(
        "demo",
        help="a small protocol with the best agent available (about a minute)",
        description=(
            f"Run {DEMO_TRIALS} trials x {DEMO_STEPS} steps per condition with the best agent"
            " available (aif if importable, else oracle), print its table and write its plot."
        ),
    )
    demo.add_argument("--agent", help="agent to run instead of the best available")
    _add_protocol_arguments(demo, trials=DEMO_TRIALS, steps=DEMO_STEPS)
    demo.add_argument(
        "--out", type=Path, help="run directory (default: runs/demo-AGENT-<hash of the configuration and code>)"
    )

    video = commands.add_parser(
        "video",
        help="film one benchmark trial (mp4 or gif), with the agent's beliefs drawn on top",
        description=(
            "Run trial --trial of --condition (the benchmark layout for --seed) with an agent and"
            " write its frames to OUT (.mp4 or .gif). Agents that expose beliefs (aif) get them"
            " drawn translucently; others (oracle, ppo, random) show the plain scene."
        ),
    )
    video.add_argument("--agent", required=True, help=f"agent name ({', '.join(AGENTS)}) or 'module:factory'")
    video.add_argument("--condition", required=True, help=f"one of {', '.join(CONDITIONS)}")
    video.add_argument("--trial", type=_non_negative_int, default=0, help="trial index (default 0)")
    video.add_argument("--trials", type=_positive_int, default=150, help="trials per condition (default 150)")
    video.add_argument("--steps", type=_positive_int, default=3000, help="env steps (default 3000)")
    video.add_argument("--seed", type=_non_negative_int, default=0, help="base seed of the trials (default 0)")
    video.add_argument("--every", type=_positive_int, default=3, help="keep one frame every N steps (default 3)")
    video.add_argument("--fps", type=_positive_int, default=30, help="frames per second (default 30)")
    video.add_argument("--model", type=Path, help="model file, for agents that need one (ppo)")
    video.add_argument(
        "--env", type=_key_value, action="append", default=[], metavar="KEY=VALUE", help="env keyword argument"
    )
    video.add_argument("--out", type=Path, required=True, help="output file, .mp4 or .gif")
    video.add_argument("--no-progress", action="store_true", help="no progress bar")

    trace = commands.add_parser(
        "trace",
        help="record the aif agent's beliefs over one trial (.npz) for `toolreach figures`",
        description=(
            "Run the aif agent on trial --trial of --condition and write its per-step beliefs,"
            " errors, evidences, hidden causes and discrete states to OUT/traces/COND-KKK.npz."
            " If OUT is a run directory of `toolreach evaluate`, its protocol (trials, steps,"
            " seed, env) is the default, so the trace is of one of the run's trials."
        ),
    )
    trace.add_argument("--condition", required=True, help=f"one of {', '.join(CONDITIONS)}")
    trace.add_argument("--trial", type=_non_negative_int, default=0, help="trial index (default 0)")
    trace.add_argument("--trials", type=_positive_int, help="trials per condition (default: the run's, or 150)")
    trace.add_argument("--steps", type=_positive_int, help="env steps (default: the run's, or 3000)")
    trace.add_argument("--seed", type=_non_negative_int, help="base seed (default: the run's, or 0)")
    trace.add_argument(
        "--env", type=_key_value, action="append", default=None, metavar="KEY=VALUE", help="env keyword argument"
    )
    trace.add_argument(
        "--agent-option", type=_key_value, action="append", default=[], metavar="KEY=VALUE",
        help="AgentConfig override (JSON value), repeatable",
    )
    trace.add_argument("--out", type=Path, required=True, help="run directory to write traces/ into")
    trace.add_argument("--no-progress", action="store_true", help="no progress bar")

    figures = commands.add_parser(
        "figures",
        help="the paper's figures (PNGs) from a run directory with traces",
        description=(
            "Write one PNG per paper figure to RUN_DIR/figures/: (a) frames with the agent's"
            " potential configurations, (b) log evidences and discrete states, (c) hidden causes"
            " and dynamics, (d) terms of the extrinsic update (these need a trace from"
            " `toolreach trace --out RUN_DIR`), (e) scores against speed (needs a run of"
            " `toolreach evaluate`). Default: every figure whose inputs RUN_DIR holds."
        ),
    )
    figures.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="run directory")
    figures.add_argument("--only", help="comma-separated figure letters, e.g. a,b,e")
    figures.add_argument("--condition", help="condition of the trace to plot (default: the first recorded)")
    figures.add_argument("--trial", type=_non_negative_int, help="trial of the trace to plot")
    figures.add_argument("--out", type=Path, help="output directory (default RUN_DIR/figures)")

    commands.add_parser(
        "train-ppo",
        add_help=False,
        help="train the PPO baseline (needs the rl extra)",
    )
    commands.add_parser(
        "agents",
        help="list the registered agents and whether they can be loaded",
        description="List the registered agents and whether they can be loaded here.",
    )
    return parser


def _add_protocol_arguments(parser: argparse.ArgumentParser, *, trials: int, steps: int) -> None:
    parser.add_argument(
        "--conditions",
        nargs="+",
        metavar="COND",
        help=f"conditions ({', '.join(CONDITIONS)} or all; default: {' '.join(DEFAULT_CONDITIONS)})",
    )
    parser.add_argument(
        "--trials", type=_positive_int, default=trials, help=f"trials per condition (default {trials})"
    )
    parser.add_argument(
        "--steps", type=_positive_int, default=steps, help=f"env steps per trial (default {steps})"
    )
    parser.add_argument(
        "--seed", type=_non_negative_int, default=0, help="base seed of the trials (default 0)"
    )
    parser.add_argument(
        "--workers", type=_positive_int, help="worker processes (default: the number of cores)"
    )
    parser.add_argument(
        "--batch-size",
        type=_positive_int,
        help="envs driven by one policy instance (default: balanced over the workers, <= 100)",
    )
    parser.add_argument(
        "--env",
        type=_key_value,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="extra ToolReachEnv argument (JSON value), e.g. vision_noise_std=2; repeatable",
    )
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def _run_config(args: argparse.Namespace, agent: str) -> RunConfig:
    try:
        protocol = ProtocolConfig.create(
            env_kwargs=dict(args.env),
            conditions=_conditions(args.conditions),
            n_trials=args.trials,
            n_steps=args.steps,
            seed=args.seed,
        )
    except ValueError as exc:
        raise RunError(str(exc)) from exc
    options = dict(getattr(args, "agent_option", []))
    model = getattr(args, "model", None)
    if model is not None:
        options["model"] = str(model)
    return RunConfig(
        protocol=protocol,
        agent=agent,
        agent_options=tuple(options.items()),
        batch_size=args.batch_size,
        workers=args.workers,
        progress=not args.no_progress,
    )


def _default_out(config: RunConfig, prefix: str) -> Path:
    digest = hashlib.sha256(json.dumps(config.fingerprint(), sort_keys=True).encode()).hexdigest()
    return Path("runs") / f"{prefix}-{digest[:8]}"


def _report(result_out: Path, summary: dict[str, Any], by_speed: bool) -> None:
    print(summary_markdown(summary, by_speed=by_speed), end="")
    print(f"\nresults: {result_out}/  (table {TABLE_FILE}, plot {PLOT_FILE})")


def _evaluate(args: argparse.Namespace) -> int:
    config = _run_config(args, args.agent)
    out = args.out or _default_out(config, args.agent.replace(":", "_").replace("/", "_"))
    result = run(config, out, resume=args.resume)
    _report(result.out, result.summary, args.by_speed)
    return 0


def _demo(args: argparse.Namespace) -> int:
    agent = args.agent or ("aif" if agent_available("aif") else "oracle")
    config = _run_config(args, agent)
    out = args.out or _default_out(config, f"demo-{agent}")
    print(
        f"toolreach demo: agent {agent!r}, {len(config.protocol.conditions)} conditions x"
        f" {config.protocol.n_trials} trials x {config.protocol.n_steps} steps -> {out}/",
        file=sys.stderr,
    )
    result = run(config, out, resume=True)
    if not result.new_trials:
        print(f"toolreach demo: {out} was already complete; shown as stored", file=sys.stderr)
    _report(result.out, result.summary, by_speed=False)
    return 0


def _compare(args: argparse.Namespace) -> int:
    summaries: dict[str, dict[str, Any]] = {}
    protocols = []
    for directory in args.dirs:
        config, summary = load_run(directory)
        label = config.get("agent", directory.name)
        if label in summaries:
            label = f"{label} ({directory.name})"
        summaries[label] = summary
        protocols.append(config["protocol"])
    if any(p != protocols[0] for p in protocols[1:]):
        print(
            "toolreach: warning: the runs used different protocols (trials, steps, seed or env);"
            " compare with care",
            file=sys.stderr,
        )
    parts = [summary_markdown(s, by_speed=args.by_speed, title=label) for label, s in summaries.items()]
    table = _comparison_table(summaries) + "\n" + "\n".join(parts)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    md_path, png_path = args.out.with_suffix(".md"), args.out.with_suffix(".png")
    md_path.write_text(table)
    plot_scores(summaries, png_path)
    print(table, end="")
    print(f"\nwritten: {md_path} and {png_path}")
    return 0


def _comparison_table(summaries: dict[str, dict[str, Any]]) -> str:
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


def _video(args: argparse.Namespace) -> int:
    from toolreach_env.policy import AgentNotFoundError
    from toolreach_env.video import record_trial_video

    options: dict[str, Any] = {}
    if args.model is not None:
        if not args.model.exists():
            raise RunError(f"--model {str(args.model)!r} does not exist")
        options["model"] = str(args.model)
    if args.out.exists():
        raise RunError(f"--out {str(args.out)!r} already exists: remove it or choose another file")
    try:
        result = record_trial_video(
            args.agent,
            args.condition,
            args.trial,
            args.out,
            n_trials=args.trials,
            steps=args.steps,
            seed=args.seed,
            every=args.every,
            fps=args.fps,
            env_kwargs=dict(args.env),
            agent_options=options,
            progress=not args.no_progress,
        )
    except (AgentNotFoundError, ValueError) as exc:
        raise RunError(str(exc)) from None
    grasp = "not grasped" if result.grasp_step < 0 else f"grasped at step {result.grasp_step}"
    print(
        f"wrote {result.path} ({result.frames} frames of {result.steps} steps; {grasp};"
        f" final tip-ball {result.final_tip_to_ball:.0f} px)"
    )
    return 0


def _trace(args: argparse.Namespace) -> int:
    from aif_agent.figures import FigureError, record_trial_trace, trace_path

    protocol: dict[str, Any] = {}
    options = dict(args.agent_option)
    if (args.out / "config.json").is_file():
        run_config = json.loads((args.out / "config.json").read_text())
        protocol = run_config.get("protocol", {})
        if not options and run_config.get("agent") == "aif":
            options = dict(run_config.get("agent_options", {}))
    n_trials = args.trials or protocol.get("n_trials", 150)
    steps = args.steps or protocol.get("n_steps", 3000)
    seed = protocol.get("seed", 0) if args.seed is None else args.seed
    env = dict(args.env) if args.env is not None else dict(protocol.get("env_kwargs", {}))
    path = trace_path(args.out, args.condition, args.trial)
    try:
        record_trial_trace(
            args.condition, args.trial, path, n_trials=n_trials, steps=steps, seed=seed,
            env_kwargs=env, agent_options=options, progress=not args.no_progress,
        )
    except FigureError as exc:
        raise RunError(str(exc)) from None
    print(f"wrote {path} ({steps} steps, {path.stat().st_size / 1e6:.1f} MB)")
    return 0


def _figures(args: argparse.Namespace) -> int:
    from aif_agent.figures import FigureError, make_figures

    try:
        paths = make_figures(args.run_dir, args.only, condition=args.condition, trial=args.trial, out=args.out)
    except FigureError as exc:
        raise RunError(str(exc)) from None
    for path in paths:
        print(f"wrote {path}")
    return 0


def _agents(_: argparse.Namespace) -> int:
    for name, spec in AGENTS.items():
        status = "available" if agent_available(name) else "not available"
        print(f"{name:8s} {spec:40s} {status}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``toolreach`` console script; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["train-ppo"]:  # its own parser lives with the baseline, imported lazily
        return int(load_factory("baselines.ppo:cli_main")(argv[1:]))
    args = build_parser().parse_args(argv)
    if os.getcwd() not in sys.path:  # so that --agent mymodule:make_policy finds ./mymodule.py
        sys.path.insert(0, os.getcwd())
    handlers = {
        "evaluate": _evaluate, "compare": _compare, "demo": _demo, "video": _video,
        "trace": _trace, "figures": _figures, "agents": _agents,
    }
    try:
        return handlers[args.command](args)
    except RunError as exc:
        print(f"toolreach: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except RunInterrupted as exc:
        print(
            f"toolreach: {exc}; finished trials are kept, rerun with --resume to continue",
            file=sys.stderr,
        )
        return 130


if __name__ == "__main__":
    sys.exit(main())

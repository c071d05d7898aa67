"""The ``toolreach`` command: evaluate agents on the benchmark, compare runs, film trials.

``toolreach evaluate --agent oracle`` runs the benchmark protocol (3 conditions x 150 trials x
3000 steps) and writes a run directory; ``toolreach compare DIR ...`` puts several runs in
one table and figure; ``toolreach demo`` runs a small protocol with the best agent
installed. Installed packages add agents (entry-point group ``toolreach.agents``) and
subcommands (``toolreach.commands``, see :mod:`toolreach_env.benchmark.arguments`). Bad
input prints one ``toolreach: error: ...`` line and exits with code 2.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path
from typing import Any, NoReturn

from toolreach_env import MAX_EPISODE_STEPS, __version__
from toolreach_env.benchmark import dataset, leaderboard
from toolreach_env.benchmark.agents import (
    agent_info,
    agent_options,
    agent_problem,
    check_option_names,
    load_agent,
    registered_agents,
)
from toolreach_env.benchmark.arguments import (
    COMMANDS_GROUP,
    MODEL_HELP,
    add_backend_arguments,
    add_key_values,
    add_protocol_arguments,
    agent_help,
    conditions,
    env_argument_names,
    non_negative_int,
    positive_int,
)
from toolreach_env.benchmark.episode import TrialRef
from toolreach_env.benchmark.errors import AgentNotFoundError, RunError, RunInterrupted, did_you_mean
from toolreach_env.benchmark.files import write_atomic
from toolreach_env.benchmark.html_report import DEFAULT_WORST, write_report
from toolreach_env.benchmark.paired import paired_markdown
from toolreach_env.benchmark.protocol import DEFAULT_N_TRIALS, ProtocolConfig
from toolreach_env.benchmark.report import comparison_table, plot_scores, summary_markdown
from toolreach_env.benchmark.rundir import PLOT_FILE, TABLE_FILE, read_run
from toolreach_env.benchmark.runner import RunConfig, run
from toolreach_env.benchmark.stats import summarize
from toolreach_env.conditions import CONDITIONS

__all__ = ["build_parser", "main"]

EXIT_USAGE = 2
DEMO_TRIALS = 18
DEMO_STEPS = MAX_EPISODE_STEPS
DEMO_FALLBACK = "oracle"
"""The demo's agent when no installed agent asks for the demo (the scripted controller)."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr (exit code 2).

    It takes no abbreviation of an option (``--trial`` is not ``--trials``: a typo must not
    silently become another option), and names the closest option or choice to a misspelt
    one. Every subcommand's parser is one, contributed ones included.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs["allow_abbrev"] = False
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        sys.stderr.write(f"toolreach: error: {message} (see {self.prog} --help)\n")
        raise SystemExit(EXIT_USAGE)

    def parse_args(self, args: Any = None, namespace: Any = None) -> Any:
        parsed, extras = self.parse_known_args(args, namespace)
        if extras:
            parser = _chosen_subparser(self, parsed)
            parser.error(f"unrecognized arguments: {' '.join(extras)}{_option_hint(parser, extras)}")
        return parsed

    def _check_value(self, action: argparse.Action, value: Any) -> None:
        if action.choices is not None and value not in action.choices:
            choices = ", ".join(map(str, action.choices))
            raise argparse.ArgumentError(
                action, f"invalid choice {value!r}{did_you_mean(value, action.choices)}: use one of {choices}"
            )
        super()._check_value(action, value)


def _chosen_subparser(parser: argparse.ArgumentParser, parsed: argparse.Namespace) -> argparse.ArgumentParser:
    """The subcommand's parser ``parsed`` went through (``parser`` itself without one)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            chosen = action.choices.get(getattr(parsed, action.dest or "", None) or "")
            if isinstance(chosen, argparse.ArgumentParser):
                return _chosen_subparser(chosen, parsed)
    return parser


def _option_hint(parser: argparse.ArgumentParser, extras: Sequence[str]) -> str:
    """`` (did you mean '--trials'?)`` for the first unrecognized option that is close to one of ``parser``'s."""
    flags = [flag for action in parser._actions for flag in action.option_strings]
    for extra in extras:
        if extra.startswith("-"):
            hint = did_you_mean(extra.partition("=")[0], flags)
            if hint:
                return hint
    return ""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``toolreach``, with the subcommands installed packages contribute."""
    parser = _Parser(prog="toolreach", description="Evaluate agents on the ToolReach tool-use benchmark.")
    parser.add_argument("--version", action="version", version=f"toolreach {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=_Parser)
    _add_evaluate(commands)
    _add_compare(commands)
    _add_demo(commands)
    _add_video(commands)
    _add_report_page(commands)
    _add_agents(commands)
    _add_leaderboard(commands)
    dataset.add_command(commands)
    for entry in sorted(metadata.entry_points(group=COMMANDS_GROUP), key=lambda e: e.name):
        entry.load()(commands)
    return parser


def _add_evaluate(commands: Any) -> None:
    evaluate = commands.add_parser(
        "evaluate",
        help="run an agent through the benchmark protocol",
        description=(
            "Run an agent through the protocol: per-trial results are appended to"
            " OUT/trials.jsonl as trials finish; OUT/summary.json, summary.md and scores.png"
            " are written at the end. An interrupted run continues with --resume."
        ),
    )
    evaluate.add_argument("--agent", required=True, help=agent_help("for your own policy"))
    add_protocol_arguments(evaluate, trials=DEFAULT_N_TRIALS, steps=MAX_EPISODE_STEPS)
    add_backend_arguments(evaluate)
    evaluate.add_argument(
        "--out", type=Path, help="run directory (default: runs/AGENT-<hash of the configuration and code>)"
    )
    evaluate.add_argument(
        "--resume", action="store_true", help="continue the run in --out, rerunning nothing"
    )
    evaluate.add_argument("--model", type=Path, help=MODEL_HELP)
    add_key_values(
        evaluate, "--agent-option", "extra keyword option for the agent factory (JSON value), repeatable"
    )
    evaluate.add_argument("--by-speed", action="store_true", help="also print the per-speed table")
    evaluate.set_defaults(handler=_evaluate)


def _add_compare(commands: Any) -> None:
    compare = commands.add_parser(
        "compare",
        help="one table and one figure for several runs",
        description=(
            "Compare run directories written by `toolreach evaluate`: a table per agent and"
            " condition, and for each pair of runs the paired statistics over their common"
            " trials (exact McNemar test on success, paired bootstrap intervals of the"
            " differences in time and error)."
        ),
    )
    compare.add_argument("dirs", nargs="+", type=Path, metavar="DIR", help="run directories")
    compare.add_argument(
        "--out",
        type=Path,
        default=Path("runs/compare"),
        help="prefix of the written files PREFIX.md and PREFIX.png (default: runs/compare)",
    )
    compare.add_argument(
        "--force", action="store_true", help="overwrite PREFIX.md and PREFIX.png if they exist"
    )
    compare.add_argument("--by-speed", action="store_true", help="include the per-speed rows")
    compare.set_defaults(handler=_compare)


_DEMO_WORK = len(ProtocolConfig().conditions) * DEMO_TRIALS * DEMO_STEPS


def _add_demo(commands: Any) -> None:
    demo = commands.add_parser(
        "demo",
        help="a small protocol with the best agent installed",
        description=(
            f"Run {DEMO_TRIALS} trials x {DEMO_STEPS} steps per condition with the best agent"
            " installed (the one with the highest demo priority, else the oracle), print its"
            f" table and write its plot: {_DEMO_WORK:,} agent steps in all (the protocol's"
            " moving conditions), spread over the cores (see --workers)."
        ),
    )
    demo.add_argument("--agent", help=agent_help("to run instead of the best installed"))
    add_protocol_arguments(demo, trials=DEMO_TRIALS, steps=DEMO_STEPS)
    demo.add_argument(
        "--out",
        type=Path,
        help="run directory (default: runs/demo-AGENT-<hash of the configuration and code>)",
    )
    demo.set_defaults(handler=_demo)


def _add_video(commands: Any) -> None:
    video = commands.add_parser(
        "video",
        help="film one benchmark trial (mp4 or gif), with the agent's beliefs drawn on top",
        description=(
            "Run trial --trial of --condition (the benchmark layout for --seed) with an agent and"
            " write its frames to OUT (.mp4 or .gif). Agents that expose an overlay (aif: its"
            " beliefs) get it drawn translucently; others show the plain scene."
        ),
    )
    video.add_argument("--agent", required=True, help=agent_help())
    video.add_argument("--condition", required=True, help=f"one of {', '.join(CONDITIONS)}")
    video.add_argument("--trial", type=non_negative_int, default=0, help="trial index (default 0)")
    video.add_argument(
        "--trials",
        type=positive_int,
        default=DEFAULT_N_TRIALS,
        help=f"trials per condition (default {DEFAULT_N_TRIALS})",
    )
    video.add_argument(
        "--steps",
        type=positive_int,
        default=MAX_EPISODE_STEPS,
        help=f"env steps (default {MAX_EPISODE_STEPS})",
    )
    video.add_argument("--seed", type=non_negative_int, default=0, help="base seed of the trials (default 0)")
    video.add_argument(
        "--every", type=positive_int, default=3, help="keep one frame every N steps (default 3)"
    )
    video.add_argument("--fps", type=positive_int, default=30, help="frames per second (default 30)")
    video.add_argument("--model", type=Path, help=MODEL_HELP)
    add_key_values(video, "--env", "env keyword argument (JSON value), repeatable", keys=env_argument_names())
    video.add_argument("--out", type=Path, required=True, help="output file, .mp4 or .gif")
    video.add_argument("--no-progress", action="store_true", help="no progress bar")
    video.set_defaults(handler=_video)


def _add_report_page(commands: Any) -> None:
    page = commands.add_parser(
        "report",
        help="one self-contained HTML page of a run: its tables, plots, trials and worst trials filmed",
        description=(
            "Write one HTML file with everything inlined: the run's summary with 95% intervals, the"
            " score figure, every trial in a table that sorts by any column, and the --worst trials"
            " replayed with the run's agent and filmed (MP4, the agent's beliefs drawn where it has them)."
        ),
    )
    page.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a run directory of `toolreach evaluate`")
    page.add_argument(
        "--out", type=Path, metavar="FILE", help="the page, .html (default: RUN_DIR/report.html)"
    )
    page.add_argument(
        "--worst",
        type=non_negative_int,
        default=DEFAULT_WORST,
        metavar="N",
        help=f"trials to film, the worst first (default {DEFAULT_WORST})",
    )
    page.add_argument("--no-media", action="store_true", help="film nothing (runs no agent)")
    page.add_argument("--no-progress", action="store_true", help="no progress lines while filming")
    page.set_defaults(handler=_report_page)


def _report_page(args: argparse.Namespace) -> int:
    result = write_report(
        args.run_dir, args.out, worst=args.worst, media=not args.no_media, progress=not args.no_progress
    )
    films = f"{result.films} film{'s' if result.films != 1 else ''}"
    print(f"wrote {result.path} ({result.size / 1e6:.1f} MB: {result.trials} trials, {films})")
    return 0


def _add_agents(commands: Any) -> None:
    agents = commands.add_parser(
        "agents",
        help="list the installed agents and whether they can be loaded, or one agent's options",
        description=(
            "List the agents installed packages register, and whether each can be loaded here;"
            " with --options AGENT, the options AGENT takes (--agent-option KEY=VALUE) with"
            " their types and defaults."
        ),
    )
    agents.add_argument(
        "--options", metavar="AGENT", help="print the options of AGENT (a name or 'module:factory')"
    )
    agents.set_defaults(handler=_agents)


def _add_leaderboard(commands: Any) -> None:
    declared = leaderboard.DECLARED_PROTOCOL
    board_help = f"the leaderboard file; its table is the .md beside it (default: {leaderboard.BOARD_FILE})"
    checks = (
        "complete, untampered, the declared protocol of"
        f" {len(declared.conditions)} conditions x {declared.n_trials} trials x {declared.n_steps} steps"
    )
    board = commands.add_parser(
        "leaderboard",
        help="print the leaderboard, or add validated runs to it",
        description=(
            f"Print the leaderboard table; `leaderboard add RUN_DIR ...` validates each run ({checks})"
            " and adds or replaces its row."
        ),
    )
    board.add_argument("--board", type=Path, default=leaderboard.BOARD_FILE, help=board_help)
    actions = board.add_subparsers(dest="board_command", metavar="ACTION", parser_class=_Parser)
    add = actions.add_parser(
        "add",
        help="validate runs and add their rows",
        description=(
            f"Validate each RUN_DIR ({checks}) and add its row to the leaderboard, replacing the row of"
            " the same evaluation (the same config.json); nothing is written unless every run is valid."
        ),
    )
    add.add_argument("dirs", nargs="+", type=Path, metavar="RUN_DIR", help="run directories")
    add.add_argument("--board", type=Path, default=argparse.SUPPRESS, help=board_help)
    add.add_argument(
        "--models",
        type=Path,
        default=Path("models"),
        help="where to find the models runs name (default: models)",
    )
    add.add_argument(
        "--allow-old-digests",
        action="store_true",
        help="add runs whose code digests an older toolreach made (unchecked; the row says so)",
    )
    board.set_defaults(handler=_leaderboard)


def _leaderboard(args: argparse.Namespace) -> int:
    if args.board_command == "add":
        rows = leaderboard.add_runs(
            args.board, args.dirs, allow_old_digests=args.allow_old_digests, models_dir=args.models
        )
        for row in rows:
            print(
                f"added {row['agent']} ({row['run']}, seed {', '.join(map(str, row['seeds']))}) to {args.board}"
            )
        return 0
    rows = leaderboard.read_board(args.board)
    if not rows:
        raise RunError(f"no leaderboard at {args.board}: add a run with `toolreach leaderboard add RUN_DIR`")
    print(leaderboard.board_markdown(rows), end="")
    return 0


def _run_config(args: argparse.Namespace, agent: str) -> RunConfig:
    try:
        protocol = ProtocolConfig.create(
            env_kwargs=dict(args.env),
            conditions=conditions(args.conditions),
            n_trials=args.trials,
            n_steps=args.steps,
            seed=args.seed,
        )
    except ValueError as exc:
        raise RunError(str(exc)) from exc
    options = dict(getattr(args, "agent_option", []))
    check_option_names(agent, options, flag="--agent-option")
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
        **_backend_options(args),
    )


def _backend_options(args: argparse.Namespace) -> dict[str, Any]:
    backend = getattr(args, "backend", "local")
    address, ray_cpus = getattr(args, "address", None), getattr(args, "ray_cpus", None)
    if backend != "ray" and (address is not None or ray_cpus is not None):
        raise RunError("--address and --ray-cpus need --backend ray")
    return {"backend": backend, "address": address, "ray_cpus": ray_cpus}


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


def _run_labels(dirs: Sequence[Path], agents: Sequence[str]) -> list[str]:
    """One label per run: its agent, or where an agent runs more than once, its directory's
    name (its path if the names repeat too; ``#2``, ``#3`` for a directory given twice)."""
    labels = []
    for directory, agent in zip(dirs, agents, strict=True):
        if agents.count(agent) == 1:
            labels.append(agent)
        elif [d.name for d in dirs].count(directory.name) == 1:
            labels.append(directory.name)
        else:
            labels.append(str(directory))
    return [
        label if labels[:i].count(label) == 0 else f"{label} #{labels[:i].count(label) + 1}"
        for i, label in enumerate(labels)
    ]


def _compare(args: argparse.Namespace) -> int:
    runs = [read_run(directory) for directory in args.dirs]
    labels = _run_labels(
        args.dirs, [str(c.config.get("agent", d.name)) for c, d in zip(runs, args.dirs, strict=True)]
    )
    summaries: dict[str, dict[str, Any]] = {}
    records: dict[str, list[dict[str, Any]]] = {}
    for directory, contents, label in zip(args.dirs, runs, labels, strict=True):
        if not contents.complete:
            label = f"{label} [incomplete: {len(contents.records)}/{contents.expected} trials]"
            print(
                f"toolreach: warning: {directory} is incomplete ({len(contents.records)} of"
                f" {contents.expected} trials); finish it with `toolreach evaluate ... --out {directory} --resume`",
                file=sys.stderr,
            )
        summaries[label] = summarize(contents.records)
        records[label] = list(contents.records)
    protocols = [contents.config["protocol"] for contents in runs]
    if any(p != protocols[0] for p in protocols[1:]):
        print(
            "toolreach: warning: the runs used different protocols (trials, steps, seed or env);"
            " compare with care",
            file=sys.stderr,
        )
    parts = [summary_markdown(s, by_speed=args.by_speed, title=label) for label, s in summaries.items()]
    paired = paired_markdown(records) + "\n" if len(records) > 1 else ""
    table = comparison_table(summaries) + "\n" + paired + "\n".join(parts)
    md_path, png_path = _compare_outputs(args.out, args.force)
    try:
        write_atomic(md_path, table)
        plot_scores(summaries, png_path)
    except OSError as exc:
        raise RunError(f"cannot write {args.out}.md/.png: {exc.strerror or exc}") from None
    print(table, end="")
    print(f"\nwritten: {md_path} and {png_path}")
    return 0


def _compare_outputs(prefix: Path, force: bool) -> tuple[Path, Path]:
    """``PREFIX.md`` and ``PREFIX.png``, its folder made; an existing one only with ``force``.

    A report is not overwritten silently: it may be of other runs, and nothing rebuilds it.
    """
    paths = prefix.with_suffix(".md"), prefix.with_suffix(".png")
    existing = [str(path) for path in paths if path.exists()]
    if existing and not force:
        raise RunError(
            f"--out {prefix}: {' and '.join(existing)} already exist{'s' if len(existing) == 1 else ''}:"
            " add --force to overwrite, or choose another --out"
        )
    try:
        prefix.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RunError(f"cannot write {prefix}.md/.png: {exc.strerror or exc}") from None
    return paths


def _video(args: argparse.Namespace) -> int:
    from toolreach_env.benchmark.video import VIDEO_SUFFIXES, record_trial_video

    options: dict[str, Any] = {}
    if args.model is not None:
        if not args.model.exists():
            raise RunError(f"--model {str(args.model)!r} does not exist")
        options["model"] = str(args.model)
    if args.out.suffix.lower() not in VIDEO_SUFFIXES:
        raise RunError(f"--out {str(args.out)!r}: expected a file ending in {' or '.join(VIDEO_SUFFIXES)}")
    if args.out.exists():
        raise RunError(f"--out {str(args.out)!r} already exists: remove it or choose another file")
    if args.condition not in CONDITIONS:
        hint = did_you_mean(args.condition, CONDITIONS)
        raise RunError(f"--condition {args.condition!r} is unknown{hint}: use one of {', '.join(CONDITIONS)}")
    if args.trial >= args.trials:
        raise RunError(
            f"--trial {args.trial} is out of range: expected 0 to {args.trials - 1} (--trials {args.trials})"
        )
    try:
        ref = TrialRef(args.condition, args.trial, args.trials, args.steps, args.seed, dict(args.env))
        result = record_trial_video(
            args.agent,
            ref,
            args.out,
            every=args.every,
            fps=args.fps,
            agent_options=options,
            progress=not args.no_progress,
        )
    except ValueError as exc:
        raise RunError(str(exc)) from None
    grasp = "not grasped" if result.grasp_step < 0 else f"grasped at step {result.grasp_step}"
    print(
        f"wrote {result.path} ({result.frames} frames of {result.steps} steps; {grasp};"
        f" final tip-ball {result.final_tip_to_ball:.0f} px)"
    )
    return 0


def _demo_agent() -> str:
    """The available agent with the highest demo priority (ties: by name), else the fallback."""
    ranked = []
    for name in registered_agents():
        try:
            ranked.append((-agent_info(name).demo_priority, name))
        except AgentNotFoundError:
            continue
    return min(ranked)[1] if ranked and min(ranked)[0] < 0 else DEMO_FALLBACK


def _demo(args: argparse.Namespace) -> int:
    agent = args.agent or _demo_agent()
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


def _agents(args: argparse.Namespace) -> int:
    if args.options is not None:
        return _print_options(args.options)
    for name, spec in registered_agents().items():
        problem = agent_problem(name)
        status = "available" if problem is None else "not available: " + problem.split(": ", 1)[-1]
        print(f"{name:10s} {spec:45s} {status}")
    return 0


def _print_options(agent: str) -> int:
    options = agent_options(agent)
    label = load_agent(agent).label
    if options is None:
        print(f"{label}: takes any keyword option (**options) and names none; see its documentation")
        return 0
    print(f"{label}: {len(options)} option{'s' if len(options) != 1 else ''} (--agent-option KEY=VALUE)")
    for option in options:
        print(f"  {option}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``toolreach`` console script; returns the exit code.

    A Ctrl-C that a command does not handle itself (during the imports of an agent or of
    the RL baselines, the trial layout, a model build) is one line and exit code 130, as an
    interruption the command handles.
    """
    try:
        return _main(argv)
    except KeyboardInterrupt:
        print("toolreach: interrupted (Ctrl-C)", file=sys.stderr)
        return 130


def _environment_error() -> str | None:
    """What makes every command fail before it starts, as one line: a deleted working directory, a bad MPLBACKEND."""
    try:
        cwd = os.getcwd()
    except FileNotFoundError:
        return "the working directory no longer exists (deleted?): cd to an existing directory and rerun"
    if cwd not in sys.path:  # so that --agent mymodule:make_policy finds ./mymodule.py
        sys.path.insert(0, cwd)
    backend = os.environ.get("MPLBACKEND")
    if backend:  # matplotlib refuses a bad one on import, which the figures of a run need
        try:
            import matplotlib  # noqa: F401
        except ValueError:
            return f"MPLBACKEND={backend!r} is not a matplotlib backend: unset it or set one, e.g. MPLBACKEND=Agg"
        except ImportError:
            pass
    return None


def _main(argv: Sequence[str] | None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    problem = _environment_error()
    if problem is not None:
        print(f"toolreach: error: {problem}", file=sys.stderr)
        return EXIT_USAGE
    try:
        args = build_parser().parse_args(argv)
        return int(args.handler(args))
    except RunError as exc:
        print(f"toolreach: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:  # a disk or file the checks above did not foresee: still one line
        where = f": {exc.filename}" if exc.filename else ""
        print(f"toolreach: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return EXIT_USAGE
    except RunInterrupted as exc:
        print(f"toolreach: {exc}; finished trials are kept, rerun with --resume to continue", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

"""The agent's ``toolreach`` subcommands: ``trace`` (record its beliefs over a trial) and
``figures`` (the paper's figures from a run directory).

Registered through the ``toolreach.commands`` entry points of ``pyproject.toml``.
"""

from __future__ import annotations

import argparse
import json
import zipfile
from pathlib import Path
from typing import Any

from toolreach_env import MAX_EPISODE_STEPS
from toolreach_env.benchmark.arguments import add_key_values, non_negative_int, positive_int
from toolreach_env.benchmark.episode import TrialRef
from toolreach_env.benchmark.errors import RunError
from toolreach_env.conditions import CONDITIONS

__all__ = ["add_figures", "add_trace"]

AGENT_NAME = "aif"
"""The name this package registers its agent under (a run of it lends its options to a trace)."""


def add_trace(commands: Any) -> None:
    """Add ``toolreach trace``."""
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
    trace.add_argument("--trial", type=non_negative_int, default=0, help="trial index (default 0)")
    trace.add_argument(
        "--trials", type=positive_int, help="trials per condition (default: the run's, or 150)"
    )
    trace.add_argument(
        "--steps", type=positive_int, help=f"env steps (default: the run's, or {MAX_EPISODE_STEPS})"
    )
    trace.add_argument("--seed", type=non_negative_int, help="base seed (default: the run's, or 0)")
    add_key_values(
        trace,
        "--env",
        "env keyword argument (JSON value; default: the run's), repeatable",
        none_when_unset=True,
    )
    add_key_values(trace, "--agent-option", "AgentConfig override (JSON value), repeatable")
    trace.add_argument("--out", type=Path, required=True, help="run directory to write traces/ into")
    trace.add_argument("--no-progress", action="store_true", help="no progress bar")
    trace.set_defaults(handler=_trace)


def add_figures(commands: Any) -> None:
    """Add ``toolreach figures``."""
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
    figures.add_argument("--trial", type=non_negative_int, help="trial of the trace to plot")
    figures.add_argument("--out", type=Path, help="output directory (default RUN_DIR/figures)")
    figures.set_defaults(handler=_figures)


def _trace(args: argparse.Namespace) -> int:
    from aif_agent.figures import record_trial_trace, trace_path

    protocol: dict[str, Any] = {}
    options = dict(args.agent_option)
    if (args.out / "config.json").is_file():
        try:
            run_config = json.loads((args.out / "config.json").read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise RunError(f"{args.out / 'config.json'} is damaged (not valid JSON: {exc})") from None
        if not isinstance(run_config, dict):
            raise RunError(f"{args.out / 'config.json'} is damaged (not a run configuration)")
        protocol = run_config.get("protocol", {})
        if not options and run_config.get("agent") == AGENT_NAME:
            options = dict(run_config.get("agent_options", {}))
    try:
        ref = TrialRef(
            args.condition,
            args.trial,
            n_trials=args.trials or protocol.get("n_trials", 150),
            steps=args.steps or protocol.get("n_steps", MAX_EPISODE_STEPS),
            seed=protocol.get("seed", 0) if args.seed is None else args.seed,
            env_kwargs=dict(args.env) if args.env is not None else dict(protocol.get("env_kwargs", {})),
        )
    except ValueError as exc:
        raise RunError(str(exc)) from None
    if args.out.exists() and not args.out.is_dir():
        raise RunError(f"--out {args.out} is a file: expected a run directory (or a new one)")
    path = trace_path(args.out, args.condition, args.trial)
    record_trial_trace(ref, path, agent_options=options, progress=not args.no_progress)
    print(f"wrote {path} ({ref.steps} steps, {path.stat().st_size / 1e6:.1f} MB)")
    return 0


def _figures(args: argparse.Namespace) -> int:
    from aif_agent.figures import FigureError, make_figures

    try:
        paths = make_figures(
            args.run_dir, args.only, condition=args.condition, trial=args.trial, out=args.out
        )
    except FigureError as exc:
        raise RunError(str(exc)) from None
    except (OSError, EOFError, KeyError, ValueError, zipfile.BadZipFile) as exc:  # a damaged trace file
        raise RunError(
            f"a trace in {args.run_dir / 'traces'} cannot be read ({type(exc).__name__}: {exc}):"
            " delete it and record it again with `toolreach trace`"
        ) from None
    for path in paths:
        print(f"wrote {path}")
    return 0

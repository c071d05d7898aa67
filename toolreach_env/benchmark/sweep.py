"""``toolreach sweep``: a grid or an Optuna search over an agent's options, on Ray Tune.

``toolreach sweep --agent aif --grid lambda_int=0.1,0.2 --grid pi_grasp_axis=0.1,0.5
--trials 45 --out runs/sweep1`` evaluates every point of the grid through the benchmark
protocol; ``--search KEY=uniform:LOW:HIGH`` (also ``loguniform``, ``int``, ``choice``) with
``--samples N`` lets Optuna choose the points instead. The parts live apart: the search-space
language in :mod:`~toolreach_env.benchmark.search_space`, what a sweep evaluates in
:mod:`~toolreach_env.benchmark.sweep_spec`, its run (points, reruns of the best, ``--resume``)
in :mod:`~toolreach_env.benchmark.sweep_run` over the Tune driver
:mod:`~toolreach_env.benchmark.tuning`, and its table and figure in
:mod:`~toolreach_env.benchmark.sweep_report`. This module is the command.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from toolreach_env.benchmark.agents import check_option_names
from toolreach_env.benchmark.arguments import (
    MODEL_HELP,
    add_key_values,
    add_protocol_arguments,
    add_ray_arguments,
    agent_help,
    conditions,
    non_negative_int,
    positive_int,
)
from toolreach_env.benchmark.errors import RunError
from toolreach_env.benchmark.protocol import ProtocolConfig
from toolreach_env.benchmark.search_space import describe, parse_grid, parse_search
from toolreach_env.benchmark.sweep_report import PLOT_FILE, RESULTS_FILE, TABLE_FILE, sweep_table
from toolreach_env.benchmark.sweep_run import run_sweep
from toolreach_env.benchmark.sweep_spec import METRICS, SweepSpec

__all__ = ["DEFAULT_SEED", "REPORT_SEEDS", "add_sweep"]

REPORT_SEEDS = range(10)
"""The benchmark's report seeds: choices should not be made on them."""
DEFAULT_SEED = 100
"""A sweep's default base seed: the first of the tuning seeds, past the report seeds."""


def add_sweep(commands: Any) -> None:
    """Add ``toolreach sweep``."""
    parser = commands.add_parser(
        "sweep",
        help="a grid or Optuna search over an agent's options, on Ray Tune (needs the ray extra)",
        description=(
            "Evaluate an agent's options over a grid (--grid) or let Optuna choose the points"
            " (--search, --samples); each point is a run directory in OUT/points, the best"
            " --confirm points are rerun on --confirm-seed, and OUT/sweep.md and OUT/sweep.png"
            " show them all. Runs on a local Ray instance or the cluster at --address."
        ),
    )
    parser.add_argument("--agent", required=True, help=agent_help())
    _add_space_arguments(parser)
    add_protocol_arguments(parser, trials=45, steps=3000, seed=DEFAULT_SEED)
    parser.add_argument("--model", type=Path, help=MODEL_HELP)
    add_key_values(parser, "--agent-option", "option common to every point (JSON value), repeatable")
    add_ray_arguments(parser)
    parser.add_argument(
        "--max-concurrent", type=positive_int, default=2, help="points evaluated at once (default 2)"
    )
    parser.add_argument("--out", type=Path, required=True, help="sweep directory")
    parser.add_argument("--resume", action="store_true", help="continue the sweep in --out")
    parser.set_defaults(handler=_sweep)


def _add_space_arguments(parser: argparse.ArgumentParser) -> None:
    """The points (--grid, --search, --samples), the objective and the reruns."""
    parser.add_argument(
        "--grid", type=parse_grid, action="append", default=[], metavar="KEY=V1,V2,...",
        help="an option and its values (JSON each); every combination is a point; repeatable",
    )  # fmt: skip
    parser.add_argument(
        "--search", type=parse_search, action="append", default=[], metavar="KEY=DIST:ARGS",
        help="an option Optuna draws: uniform:LOW:HIGH, loguniform:LOW:HIGH, int:LOW:HIGH or choice:A,B; repeatable",
    )  # fmt: skip
    parser.add_argument("--samples", type=positive_int, default=10, help="points of a --search (default 10)")
    parser.add_argument(
        "--objective", default="accuracy",
        help=f"[CONDITION.]METRIC to optimise, METRIC one of {', '.join(METRICS)}; the mean over conditions without CONDITION (default accuracy)",
    )  # fmt: skip
    parser.add_argument(
        "--mode", choices=("max", "min"), help="maximise or minimise (default: the metric's better way)"
    )
    parser.add_argument(
        "--confirm", type=non_negative_int, default=3, help="best points rerun on --confirm-seed (default 3)"
    )
    parser.add_argument(
        "--confirm-seed", type=non_negative_int, help="base seed of the reruns (default: --seed + 1000)"
    )


def _spec(args: argparse.Namespace) -> SweepSpec:
    """The sweep the parsed arguments describe."""
    options = dict(args.agent_option)
    if args.model is not None:
        options["model"] = str(args.model)
    try:
        protocol = ProtocolConfig.create(
            env_kwargs=dict(args.env), conditions=conditions(args.conditions), n_trials=args.trials,
            n_steps=args.steps, seed=args.seed,
        )  # fmt: skip
    except ValueError as exc:
        raise RunError(str(exc)) from exc
    return SweepSpec(
        agent=args.agent, protocol=protocol, fixed_options=tuple(sorted(options.items())), grid=tuple(args.grid),
        search=tuple(args.search), samples=args.samples, objective=args.objective, mode=args.mode,
        confirm=args.confirm, confirm_seed=args.confirm_seed,
    )  # fmt: skip


def _sweep(args: argparse.Namespace) -> int:
    if args.workers is not None or args.batch_size is not None:
        raise RunError("--workers and --batch-size do not apply to a sweep: its trials run as Ray tasks")
    spec = _spec(args)
    check_option_names(spec.agent, spec.options, flag="--grid" if spec.grid else "--search")
    check_option_names(spec.agent, dict(spec.fixed_options), flag="--agent-option")
    for name, seed in (("--seed", spec.protocol.seed), ("--confirm-seed", spec.confirm_seed)):
        if seed in REPORT_SEEDS:
            print(
                f"toolreach: warning: {name} {seed} is one of the benchmark's report seeds 0-9; tune on 100+",
                file=sys.stderr,
            )
    result = run_sweep(spec, args.out, resume=args.resume, address=args.address, ray_cpus=args.ray_cpus,
                       max_concurrent=args.max_concurrent)  # fmt: skip
    print(sweep_table(spec, result.points), end="")
    print(
        f"\nbest: {describe(result.best.params)}; written: {args.out}/{TABLE_FILE}, {PLOT_FILE}, {RESULTS_FILE}"
    )
    return 0

"""The benchmark harness: agent-agnostic evaluation of any policy on the ToolReach world.

Layers, each module one concept: :mod:`~.policy` (what is driven, its optional hooks) and
:mod:`~.agents` (finding agents: one :class:`~.agents.Agent` value per run),
:mod:`~.protocol` (trials and metrics), :mod:`~.stats` and :mod:`~.report` (summaries,
tables, the score figure), :mod:`~.episode` (the one episode loop), :mod:`~.dataset`
(Minari datasets of an agent's episodes), :mod:`~.backends` (where batches run),
:mod:`~.files` (atomic files, appends, locks, signals),
:mod:`~.rundir` (run directories and resume), :mod:`~.records` (the checks of a stored
record), :mod:`~.provenance` (code digests from the import graph, model digests),
:mod:`~.memory` (how many envs a batch may hold), :mod:`~.runner` (a whole run),
:mod:`~.ray_backend` (batches as Ray tasks), :mod:`~.paired` (paired comparison of two runs, and
of an agent's seeds against a reference run: McNemar, Holm, seed-level bootstrap),
:mod:`~.aggregates` (IQM, probability of improvement and performance profiles over runs x
conditions on normalised scores),
:mod:`~.leaderboard` (validated runs, one row each), :mod:`~.progress`, :mod:`~.video`,
:mod:`~.html_report` (one self-contained HTML page of a run); the
parameter sweep and RL tuning on Ray Tune (:mod:`~.search_space`, :mod:`~.tuning`,
:mod:`~.sweep_spec`, :mod:`~.sweep_run`, :mod:`~.sweep_report`, :mod:`~.sweep`); and the
``toolreach`` command (:mod:`~.cli`, :mod:`~.arguments`). It imports the world (:mod:`toolreach_env`) and never an
agent.
"""

from toolreach_env.benchmark.agents import Agent, load_agent
from toolreach_env.benchmark.errors import AgentNotFoundError, RunError, RunInterrupted
from toolreach_env.benchmark.policy import (
    ObservationModePolicy,
    OverlayPolicy,
    Policy,
    SeedablePolicy,
    SummarizingPolicy,
    scale_to_action,
    stack_observations,
)
from toolreach_env.benchmark.protocol import ProtocolConfig, TrialSpec, make_trials
from toolreach_env.benchmark.runner import RunConfig, RunResult, run, run_trials
from toolreach_env.benchmark.stats import summarize

__all__ = [
    "Agent",
    "AgentNotFoundError",
    "ObservationModePolicy",
    "OverlayPolicy",
    "Policy",
    "ProtocolConfig",
    "RunConfig",
    "RunError",
    "RunInterrupted",
    "RunResult",
    "SeedablePolicy",
    "SummarizingPolicy",
    "TrialSpec",
    "load_agent",
    "make_trials",
    "run",
    "run_trials",
    "scale_to_action",
    "stack_observations",
    "summarize",
]

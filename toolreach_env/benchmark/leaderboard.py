"""The leaderboard: one row per agent and evaluation (run directory), each from a validated run.

``toolreach leaderboard add RUN_DIR ...`` checks each run and adds its row to
``results/leaderboard.json`` (replacing the row of the same evaluation: the same
``config.json``), then rewrites ``results/leaderboard.md`` from it; ``toolreach leaderboard``
prints the table. A run is added only if it is

* **the declared protocol** (:data:`DECLARED_PROTOCOL`: 3 conditions x 150 trials x 3000
  steps, default env; any base seed): otherwise the refusal names each field that differs;
* **complete**: every trial of its protocol has its record and the run wrote its summary;
* **untampered**: every record passes the record checks (:mod:`~toolreach_env.benchmark.records`),
  the records reproduce the run's ``summary.json`` (an edited value or a deleted line does
  not), a model file named by the run has the digest stored with it, and where the run's code
  digests use the current scheme (:data:`~toolreach_env.benchmark.provenance.DIGEST_SCHEME`)
  they are those of the code installed here. Digests of an older scheme cannot be checked:
  such a run is added only with ``--allow-old-digests``, its row saying
  ``code digest scheme: old``.

A row holds, per condition, accuracy, time and error with their 95 % intervals (the run
summary's: :func:`~toolreach_env.benchmark.stats.summarize`), the base seed, the training
budget (env steps, updates and seed from the model's training files, ``"none"`` for an agent
that runs without a model), the env ids and their version, the protocol's fields, the
configuration and code digests, and the command that made the run (reconstructed from
``config.json``, which does not store it; the row says so).

The committed ``results/leaderboard.{json,md}`` are made, from the repository's root, by::

    toolreach leaderboard add --allow-old-digests results/comparison/runs/oracle
        results/comparison/runs/aif results/comparison/runs/aif-paper results/comparison/runs/random
        results/comparison/runs/ppo-seed0 results/comparison/runs/ppo-seed1 results/comparison/runs/ppo-seed2
        results/comparison/runs/sac-seed0 results/comparison/runs/sac-seed1 results/comparison/runs/sac-seed2
        results/comparison/runs-fresh/aif-seed1 results/comparison/runs-fresh/aif-seed2
        results/comparison/runs-fresh/aif-seed3 results/comparison/runs-fresh/oracle-seed1
        results/comparison/runs-fresh/oracle-seed2 results/comparison/runs-fresh/oracle-seed3
        results/comparison/runs/planner

(one command, its lines joined; the ``-static`` runs beside them are of another protocol).
Those runs predate the current digest scheme, hence ``--allow-old-digests``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import shlex
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gymnasium.envs.registration import registry

from toolreach_env import ENV_IDS, ID_VERSIONS, EnvConfig, id_kwargs
from toolreach_env.benchmark import files
from toolreach_env.benchmark.agents import load_agent, registered_agents
from toolreach_env.benchmark.errors import AgentNotFoundError, RunError
from toolreach_env.benchmark.protocol import ProtocolConfig
from toolreach_env.benchmark.provenance import DIGEST_SCHEME, changed_code, code_digests, file_sha256
from toolreach_env.benchmark.report import stats_row
from toolreach_env.benchmark.rundir import CONFIG_FILE, SUMMARY_FILE, RunContents, read_run
from toolreach_env.benchmark.stats import summarize

__all__ = [
    "BOARD_FILE",
    "DECLARED_PROTOCOL",
    "INTERVALS",
    "ValidRun",
    "add_runs",
    "board_markdown",
    "make_row",
    "protocol_differences",
    "read_board",
    "training_budget",
    "validate_run",
]

DECLARED_PROTOCOL = ProtocolConfig()
"""The protocol a leaderboard row must have been run on (any base seed)."""
BOARD_FILE = Path("results/leaderboard.json")
"""The default leaderboard; its table is the ``.md`` beside it."""
INTERVALS = "95 %: Wilson (accuracy), Student t (mean time over successful trials, mean error)"
OLD_SCHEME = "old"
"""What a row says of code digests made by an older scheme (which cannot be checked)."""
RECONSTRUCTED = "reconstructed from config.json, which does not store the command"
_TRAIN_STATE = "train_state.json"
_TRAIN_CONFIG = "config.yaml"


def protocol_differences(protocol: Mapping[str, Any], declared: ProtocolConfig) -> list[str]:
    """``"n_trials is 2, not 150"`` for each field of ``protocol`` (a run's stored protocol)
    that differs from ``declared``; the base seed may be any."""
    expected = declared.to_dict()
    return [
        f"{name} is {json.dumps(protocol.get(name))}, not {json.dumps(value)}"
        for name, value in expected.items()
        if name != "seed" and protocol.get(name) != value
    ]


def _refusal(run_dir: Path, why: str) -> RunError:
    return RunError(f"leaderboard: cannot add {run_dir}: {why}")


def _check_summary(run_dir: Path, contents: RunContents) -> dict[str, Any]:
    """The run's summary, after checking that the run is complete and that the stored summary
    is the one of its records (untampered)."""
    path = run_dir / SUMMARY_FILE
    finish = f"finish it with `{command_line(contents.config, run_dir)} --resume`"
    if not path.is_file():
        have = f"{len(contents.records)} of {contents.expected} trials"
        raise _refusal(run_dir, f"the run is incomplete ({have}, no {SUMMARY_FILE}); {finish}")
    try:
        stored = json.loads(path.read_bytes())
    except (OSError, ValueError) as exc:
        raise _refusal(run_dir, f"{path} is unreadable ({exc}): the run cannot be checked") from None
    if not isinstance(stored, dict) or stored.get("config") != contents.config:
        raise _refusal(run_dir, f"tampered: {path} was written for another {CONFIG_FILE}")
    try:
        counted = sum(int(block["overall"]["n"]) for block in stored["summary"].values())
    except (AttributeError, KeyError, TypeError, ValueError):
        raise _refusal(run_dir, f"tampered: {path} holds no run summary") from None
    if counted != len(contents.records):
        raise _refusal(
            run_dir,
            f"tampered: trials.jsonl holds {len(contents.records)} trials, its {SUMMARY_FILE} counts"
            f" {counted} (a line was deleted or added)",
        )
    summary = summarize(contents.records)
    if stored.get("summary") != summary:
        raise _refusal(run_dir, f"tampered: the records of trials.jsonl do not give its {SUMMARY_FILE}")
    if not contents.complete:
        raise _refusal(
            run_dir,
            f"the run is incomplete ({len(contents.records)} of {contents.expected} trials); {finish}",
        )
    return summary


def _check_code(run_dir: Path, config: Mapping[str, Any], allow_old: bool) -> None:
    """The stored code digests are those of this code (current scheme), or old and allowed."""
    stored = config.get("code") or {}
    if stored.get("scheme") != DIGEST_SCHEME:
        if not allow_old:
            raise _refusal(
                run_dir,
                "its code digests were made by an older toolreach and cannot be checked: rerun it, or pass"
                " --allow-old-digests to add it marked 'code digest scheme: old'",
            )
        return
    try:
        agent = load_agent(str(config.get("agent_factory") or config["agent"]))
    except AgentNotFoundError as exc:
        raise _refusal(
            run_dir, f"its agent cannot be loaded here to check its code digests ({exc})"
        ) from None
    changed = changed_code(stored, code_digests(agent, str(config["env"])))
    if changed:
        raise _refusal(
            run_dir,
            f"its code digests are not those of the code installed here (differs in: {', '.join(changed)}):"
            " rerun it with this code",
        )


@dataclass(frozen=True)
class ValidRun:
    """A run that may take a leaderboard row: its directory, checked contents and summary."""

    path: Path
    contents: RunContents
    summary: dict[str, Any]


def validate_run(
    run_dir: Path, *, declared: ProtocolConfig | None = None, allow_old_digests: bool = False
) -> ValidRun:
    """The checked contents and summary of ``run_dir`` if it may take a leaderboard row.

    Raises:
        RunError: one line saying why not: damaged or tampered records, a protocol other
            than ``declared`` (default :data:`DECLARED_PROTOCOL`; naming each differing
            field), an incomplete run, code digests of other code (or of an older scheme
            without ``allow_old_digests``).
    """
    if not (run_dir / CONFIG_FILE).is_file():
        raise _refusal(
            run_dir, f"not a run directory (no {CONFIG_FILE}): give a directory `toolreach evaluate` wrote"
        )
    try:
        contents = read_run(run_dir)
    except RunError as exc:
        raise _refusal(run_dir, f"tampered or damaged: {exc}") from None
    differences = protocol_differences(contents.config["protocol"], declared or DECLARED_PROTOCOL)
    if differences:
        raise _refusal(run_dir, f"not the declared protocol ({'; '.join(differences)})")
    summary = _check_summary(run_dir, contents)
    _check_code(run_dir, contents.config, allow_old_digests)
    return ValidRun(run_dir, contents, summary)


def _find_model(config: Mapping[str, Any], models_dir: Path) -> Path | None:
    """The model file the run used: the file under ``models_dir`` with the stored sha256, else
    the stored path (a run made in another checkout stores that checkout's absolute path)."""
    stored = Path(str(config["agent_options"]["model"]))
    digest = config.get("model_sha256")
    if digest is None:  # nothing to recognise a copy by
        return stored if stored.is_file() else None
    others = sorted(models_dir.rglob(f"*{stored.suffix}")) if models_dir.is_dir() else []
    for candidate in [*others, stored]:  # the copy under models_dir first: its path is portable
        if candidate.is_file() and file_sha256(candidate) == digest:
            return candidate
    return None


def _json_file(path: Path) -> dict[str, Any]:
    with contextlib.suppress(OSError, ValueError):
        data = json.loads(path.read_bytes())
        if isinstance(data, dict):
            return data
    return {}


def _sb3_data(model: Path) -> dict[str, Any]:
    """The ``data`` entry of a stable-baselines3 model archive ({} for another format)."""
    with contextlib.suppress(OSError, ValueError, KeyError, zipfile.BadZipFile):
        with zipfile.ZipFile(model) as archive:
            data = json.loads(archive.read("data"))
            if isinstance(data, dict):
                return data
    return {}


def _yaml_value(path: Path, key: str) -> str | None:
    """The top-level scalar ``key: value`` of a YAML file, its indented continuation lines
    joined (read without a YAML library: the world does not depend on one)."""
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError):
        return None
    for i, line in enumerate(lines):
        if line.startswith(f"{key}:"):
            words = [line.partition(":")[2].strip()]
            for rest in lines[i + 1 :]:
                if not rest.startswith("  "):
                    break
                words.append(rest.strip())
            return " ".join(w for w in words if w) or None
    return None


def _short_path(path: Path) -> str:
    """``path`` relative to the current directory when it lies under it (how rows show paths)."""
    absolute, here = path.resolve(), Path.cwd().resolve()
    return absolute.relative_to(here).as_posix() if absolute.is_relative_to(here) else str(path)


def training_budget(config: Mapping[str, Any], models_dir: Path = Path("models")) -> str | dict[str, Any]:
    """What the agent was trained with: ``"none"`` for an agent run without a model; else the
    model file and, from its training files (``train_state.json``, ``config.yaml``, the model
    archive), env steps, the budget asked for, updates (stable-baselines3's ``_n_updates``),
    the training seed and command. A value that no file holds is None.

    Raises:
        RunError: the run names a model that is not found with its stored sha256.
    """
    if "model" not in (config.get("agent_options") or {}):
        return "none"
    model = _find_model(config, models_dir)
    if model is None:
        raise RunError(
            f"its model {config['agent_options']['model']} is not found with the sha256 stored in the run"
            f" (looked there and under {models_dir}): pass --models DIR with the model's training folder"
        )
    state, data = _json_file(model.parent / _TRAIN_STATE), _sb3_data(model)
    seed = _yaml_value(model.parent / _TRAIN_CONFIG, "seed")
    return {
        "model": _short_path(model),
        "model_sha256": config.get("model_sha256"),
        "env_steps": state.get("num_timesteps", data.get("num_timesteps")),
        "budget": state.get("budget"),
        "updates": data.get("_n_updates"),
        "seed": int(seed) if seed is not None and seed.isdigit() else data.get("seed"),
        "algo": _yaml_value(model.parent / _TRAIN_CONFIG, "algo"),
        "command": _yaml_value(model.parent / _TRAIN_CONFIG, "command"),
    }


def env_ids(config: Mapping[str, Any]) -> dict[str, str]:
    """condition -> the registered id of the run's env class for that condition (the id's
    ``-vN`` is the env's version), the most specific id where several name one condition;
    empty for an env class registered under no id. Only ids of the run's world count: the
    options an id's version fixes (``held_tool_walls``) must have the run's values."""
    run_kwargs = config["protocol"].get("env_kwargs") or {}
    by_condition = {  # the last id of a condition wins: ToolReach-v0 also names moving_both
        condition: env_id
        for env_id, condition in ENV_IDS.items()
        if registry[env_id].entry_point == config.get("env") and _same_world(id_kwargs(env_id), run_kwargs)
    }
    return {c: by_condition[c] for c in config["protocol"]["conditions"] if c in by_condition}


def _same_world(fixed: Mapping[str, Any], run_kwargs: Mapping[str, Any]) -> bool:
    """Whether a run of env arguments ``run_kwargs`` plays the world of an id fixing ``fixed``:
    every option some id version fixes agrees, at EnvConfig's default where one gives none."""
    options = {name for version in ID_VERSIONS.values() for name in version}
    return all(
        fixed.get(name, getattr(EnvConfig, name)) == run_kwargs.get(name, getattr(EnvConfig, name))
        for name in options
    )


def command_line(config: Mapping[str, Any], run_dir: Path, model: str | None = None) -> str:
    """The ``toolreach evaluate`` command that makes the run of ``config`` in ``run_dir``
    (``model``: the model file where it is now, instead of the stored path)."""
    protocol = config["protocol"]
    agent = str(config["agent"])
    if agent not in registered_agents():
        agent = str(config.get("agent_factory") or agent)
    words = ["toolreach", "evaluate", "--agent", agent, "--conditions", *protocol["conditions"]]
    words += ["--trials", str(protocol["n_trials"]), "--steps", str(protocol["n_steps"])]
    words += ["--seed", str(protocol["seed"])]
    for key, value in (protocol.get("env_kwargs") or {}).items():
        words += ["--env", f"{key}={json.dumps(value)}"]
    for key, value in (config.get("agent_options") or {}).items():
        words += (
            ["--model", model or str(value)]
            if key == "model"
            else ["--agent-option", f"{key}={json.dumps(value)}"]
        )
    return shlex.join([*words, "--out", str(run_dir)])


def config_digest(config: Mapping[str, Any]) -> str:
    """sha256 of the run's configuration as canonical JSON: the row's identity."""
    return hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()


def make_row(run: ValidRun, models_dir: Path = Path("models")) -> dict[str, Any]:
    """The leaderboard row of a validated run (:func:`validate_run`); plain JSON."""
    config, summary, run_dir = run.contents.config, run.summary, run.path
    code = dict(config.get("code") or {})
    scheme = code.get("scheme") if code.get("scheme") == DIGEST_SCHEME else OLD_SCHEME
    ids = env_ids(config)
    versions = ", ".join(sorted({env_id.rpartition("-")[2] for env_id in ids.values()}))
    try:
        training = training_budget(config, models_dir)
    except RunError as exc:
        raise _refusal(run_dir, str(exc)) from None
    return {
        "agent": config["agent"],
        "agent_factory": config.get("agent_factory"),
        "agent_options": config.get("agent_options") or {},
        "run": _short_path(run_dir),
        "seeds": [config["protocol"]["seed"]],
        "conditions": {condition: block["overall"] for condition, block in summary.items()},
        "intervals": INTERVALS,
        "training": training,
        "env": {"entry_point": config.get("env"), "ids": ids, "version": versions or None},
        "protocol": config["protocol"],
        "config_digest": config_digest(config),
        "code_digest_scheme": scheme,
        "code": {"env": code.get("env"), "agent": code.get("agent")},
        "command": command_line(
            config, Path(_short_path(run_dir)), training["model"] if isinstance(training, dict) else None
        ),
        "command_source": RECONSTRUCTED,
    }


def read_board(board: Path) -> list[dict[str, Any]]:
    """The rows of the leaderboard file ``board`` ([] if there is none).

    Raises:
        RunError: the file is not a leaderboard.
    """
    if not board.exists():
        return []
    try:
        data = json.loads(board.read_bytes())
    except (OSError, ValueError) as exc:
        raise RunError(
            f"leaderboard: {board} is unreadable ({exc}): restore it or choose another --board"
        ) from None
    if not isinstance(data, dict) or not isinstance(data.get("rows"), list):
        raise RunError(f"leaderboard: {board} is not a leaderboard (no list of rows): choose another --board")
    return list(data["rows"])


def _training_cell(training: str | Mapping[str, Any]) -> str:
    if not isinstance(training, Mapping):
        return str(training)
    steps, updates, seed = training.get("env_steps"), training.get("updates"), training.get("seed")
    parts = [f"{steps:,} env steps" if isinstance(steps, int) else "env steps unknown"]
    parts.append(f"{updates:,} updates" if isinstance(updates, int) else "updates unknown")
    return ", ".join(parts) + f", seed {seed if seed is not None else 'unknown'}"


def _results_tables(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """One table per condition, one line per row (the run summary's columns)."""
    lines: list[str] = []
    header = "| agent | seed | training | n | accuracy % [95% CI] | time (steps) [95% CI] | error (px) [95% CI] | picked % |"
    for condition in dict.fromkeys(c for row in rows for c in row["conditions"]):
        lines += [f"### {condition}", "", header, "|---|---:|---|---:|---:|---:|---:|---:|"]
        for row in rows:
            if condition in row["conditions"]:
                label = [
                    str(row["agent"]),
                    ", ".join(map(str, row["seeds"])),
                    _training_cell(row["training"]),
                ]
                lines.append(stats_row(label, row["conditions"][condition]))
        lines.append("")
    return lines


def _provenance_table(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    lines = [
        "### Provenance",
        "",
        "| agent | seed | run | env ids | config digest | code digests (env, agent) | command |",
        "|---|---:|---|---|---|---|---|",
    ]
    for row in rows:
        scheme = row["code_digest_scheme"]
        code = f"{str(row['code']['env'])[:12]}, {str(row['code']['agent'])[:12]}"
        code += " (code digest scheme: old)" if scheme == OLD_SCHEME else f" ({scheme})"
        ids = ", ".join(dict.fromkeys(row["env"]["ids"].values())) or str(row["env"]["entry_point"])
        command = f"`{row['command']}` ({row['command_source']})"
        cells = [row["agent"], ", ".join(map(str, row["seeds"])), row["run"], ids, row["config_digest"][:12]]
        lines.append("| " + " | ".join(map(str, [*cells, code, command])) + " |")
    return lines


def board_markdown(rows: Sequence[Mapping[str, Any]], declared: ProtocolConfig | None = None) -> str:
    """The leaderboard as markdown: a results table per condition, then the provenance table."""
    protocol = declared or DECLARED_PROTOCOL
    intro = (
        f"## ToolReach leaderboard\n\n{len(rows)} evaluations, each {len(protocol.conditions)} conditions x"
        f" {protocol.n_trials} trials x {protocol.n_steps} steps; intervals {INTERVALS}.\n"
    )
    return "\n".join([intro, *_results_tables(rows), *_provenance_table(rows)]) + "\n"


def _sorted_rows(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    return sorted(rows, key=lambda row: (str(row["agent"]), row["seeds"], str(row["run"])))


def add_runs(
    board: Path,
    run_dirs: Sequence[Path],
    *,
    declared: ProtocolConfig | None = None,
    allow_old_digests: bool = False,
    models_dir: Path = Path("models"),
) -> list[dict[str, Any]]:
    """Validate every run of ``run_dirs`` and add its row to ``board`` (a row of the same
    configuration is replaced), rewriting ``board`` and its ``.md`` atomically; returns the
    added rows. Nothing is written unless every run is valid.

    Raises:
        RunError: a run is refused (:func:`validate_run`), the board is unreadable or held by
            another ``leaderboard add``.
    """
    added = [
        make_row(validate_run(d, declared=declared, allow_old_digests=allow_old_digests), models_dir)
        for d in run_dirs
    ]
    board.parent.mkdir(parents=True, exist_ok=True)
    try:
        with files.directory_lock(board.parent):
            new = {row["config_digest"] for row in added}
            kept = [row for row in read_board(board) if row.get("config_digest") not in new]
            rows = _sorted_rows([*kept, *{row["config_digest"]: row for row in added}.values()])
            files.write_json(board, {"intervals": INTERVALS, "rows": rows})
            files.write_atomic(board.with_suffix(".md"), board_markdown(rows, declared))
    except files.DirectoryLocked:
        raise RunError(
            f"leaderboard: another `leaderboard add` is writing {board}: wait until it ends"
        ) from None
    return added

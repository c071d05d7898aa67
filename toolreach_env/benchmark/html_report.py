"""One self-contained HTML page of a run directory: what ``toolreach report RUN_DIR`` writes.

The page is one file with everything inlined (styles, the sorting script, the score figure
as a PNG data URI, the films as base64 MP4), so it opens offline, from a mail or a CI
artifact, with nothing beside it. It shows

* the run: agent, options, protocol, env, code digests, and whether every trial is there;
* the summary per condition and per speed, each number with its 95 % interval (the tables
  of ``summary.md``, recomputed from ``trials.jsonl``: :func:`~.stats.summarize`);
* the score figure (accuracy, time and error against speed: :func:`~.report.plot_scores`);
* every trial in one table that sorts by any column (click its header; again to reverse),
  with its tip-ball distance over the trial drawn small in each row;
* the worst trials (failures first, then by final error, highest first) filmed by
  :func:`~.video.record_trial_video`: each trial replayed with the run's agent and options in
  the run's layout, the agent's overlay (its beliefs) drawn where the agent has one, and
  beside each film whether the replay ended as the record says.

The films are H.264 MP4, which Chrome, Firefox, Safari and Debian's Chromium play: the MP4 of the
frames of a 3000-step trial is about a twentieth of the GIF of the same frames (measured:
0.12 MB against 2.2 MB for 300 frames of 326 px). A run of another env class than the
ToolReach world, or whose agent or model is not here, gets the page without films and a line
that says why.
"""

from __future__ import annotations

import base64
import html
import json
import os
import sys
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from toolreach_env import __version__
from toolreach_env.benchmark.agents import Agent, load_agent
from toolreach_env.benchmark.episode import DEFAULT_ENV, TrialRef
from toolreach_env.benchmark.errors import AgentNotFoundError, RunError
from toolreach_env.benchmark.files import write_atomic
from toolreach_env.benchmark.protocol import ProtocolConfig
from toolreach_env.benchmark.report import STATS_COLUMNS, plot_scores, stats_cells
from toolreach_env.benchmark.rundir import RunContents, read_run
from toolreach_env.benchmark.stats import summarize
from toolreach_env.benchmark.video import FRAME_SIZE, record_trial_video
from toolreach_env.conditions import CONDITIONS

__all__ = [
    "DEFAULT_WORST",
    "REPORT_FILE",
    "Film",
    "ReportResult",
    "film_every",
    "worst_trials",
    "write_report",
]

REPORT_FILE = "report.html"
"""The page's name in the run directory (the default ``--out``)."""
DEFAULT_WORST = 3
"""Worst trials filmed by default."""
REPORT_SUFFIXES = (".html", ".htm")
FILM_EVERY = 3
"""One frame every this many steps at least (as ``toolreach video``)..."""
FILM_FRAMES = 500
"""...and at most this many frames per film (17 s; a longer trial keeps fewer of its steps):
the pages of the committed full-protocol runs with their 3 worst trials filmed are 4 to 7 MB."""
FILM_FPS = 30
REPLAY_TOLERANCE = 0.01
"""px: a replay whose final tip-ball distance is this close to the record's ended as recorded
(a batch of one may round differently from the run's batch in the last digits)."""
_DEFAULTS = ProtocolConfig()
"""Where a stored protocol lacks a field (none of today's runs does), its default."""
_SPARK_WIDTH, _SPARK_HEIGHT = 120, 26
"""px: the per-trial distance curve of the trial table."""


@dataclass(frozen=True)
class Film:
    """One filmed trial.

    Attributes:
        record: the trial's record in the run.
        mp4: the film (H.264 MP4 bytes).
        grasp_step: the replay's first step holding the tool, -1 if it never did.
        final_tip_to_ball: the replay's tip-ball distance after its last step, px.
    """

    record: Mapping[str, Any]
    mp4: bytes
    grasp_step: int
    final_tip_to_ball: float


@dataclass(frozen=True)
class ReportResult:
    """What :func:`write_report` wrote.

    Attributes:
        path: the page.
        size: its size, bytes.
        trials: trial rows in its table.
        films: filmed trials.
        no_films: why there are fewer films than asked for (None if there are all of them).
    """

    path: Path
    size: int
    trials: int
    films: int
    no_films: str | None


def worst_trials(records: Sequence[Mapping[str, Any]], n: int) -> list[Mapping[str, Any]]:
    """The ``n`` worst trials: failures before successes, each by error (the mean tip-ball
    distance of the final window), highest first; ties in protocol order."""
    order = {condition: i for i, condition in enumerate(CONDITIONS)}
    ranked = sorted(
        records,
        key=lambda r: (bool(r["success"]), -float(r["error"]), order[r["condition"]], int(r["trial"])),
    )
    return ranked[:n]


def write_report(
    run_dir: str | os.PathLike[str],
    out: str | os.PathLike[str] | None = None,
    *,
    worst: int = DEFAULT_WORST,
    media: bool = True,
    progress: bool = True,
) -> ReportResult:
    """Write the HTML page of the run directory ``run_dir`` to ``out`` (atomically).

    Args:
        run_dir: a directory written by ``toolreach evaluate`` (complete or not).
        out: the page, ``.html`` (default: ``run_dir/report.html``).
        worst: trials to film, the worst first (:func:`worst_trials`).
        media: False films nothing (and runs no agent).
        progress: report the filming on standard error.

    Raises:
        RunError: ``run_dir`` is not a run directory or is damaged, ``out`` is not an
            ``.html`` file, ``worst < 0``.
    """
    run_dir = Path(run_dir)
    target = run_dir / REPORT_FILE if out is None else Path(out)
    if target.suffix.lower() not in REPORT_SUFFIXES or target.is_dir():
        raise RunError(f"--out {str(target)!r}: expected a file ending in {' or '.join(REPORT_SUFFIXES)}")
    if worst < 0:
        raise RunError(f"--worst {worst} is invalid: expected an integer >= 0")
    contents = read_run(run_dir)
    chosen = worst_trials(contents.records, worst if media else 0)
    with tempfile.TemporaryDirectory(prefix="toolreach-report-") as scratch:
        films, no_films = _films(contents, chosen, Path(scratch), progress)
        if not chosen:
            no_films = "not asked for (--no-media)" if not media else "not asked for (--worst 0)"
        summary = summarize(contents.records)
        plot = Path(scratch) / "scores.png"
        plot_scores({str(contents.config["agent"]): summary}, plot)
        page = _page(run_dir, contents, summary, plot.read_bytes(), films, no_films)
    target.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(target, page)
    return ReportResult(target, target.stat().st_size, len(contents.records), len(films), no_films)


def _film_problem(config: Mapping[str, Any]) -> str | None:
    """Why no trial of the run can be replayed here, or None."""
    if config.get("env", DEFAULT_ENV) != DEFAULT_ENV:
        return f"the films replay trials in the ToolReach world, and this run used the env {config['env']}"
    model = (config.get("agent_options") or {}).get("model")
    if model is not None and not Path(str(model)).is_file():
        return f"the agent's model {model} is not here"
    return None


def _trial_ref(config: Mapping[str, Any], record: Mapping[str, Any]) -> TrialRef | None:
    """The trial of ``record`` as the run laid it out; None if the layout here is another
    (a protocol field a reference does not carry, or other layout code)."""
    protocol = config["protocol"]
    ref = TrialRef(
        record["condition"],
        int(record["trial"]),
        int(protocol["n_trials"]),
        int(protocol["n_steps"]),
        int(protocol["seed"]),
        dict(protocol.get("env_kwargs") or {}),
    )
    same = json.loads(json.dumps(ref.spec().to_dict())) == record["spec"]
    return ref if same else None


def _films(
    contents: RunContents, chosen: Sequence[Mapping[str, Any]], scratch: Path, progress: bool
) -> tuple[list[Film], str | None]:
    """The films of the ``chosen`` trials, and why any is missing (None if none is)."""
    if not chosen:
        return [], None
    problem = _film_problem(contents.config)
    agent: Agent | None = None
    if problem is None:
        try:
            agent = load_agent(str(contents.config["agent"]))
        except AgentNotFoundError as exc:
            problem = str(exc)
    if agent is None:
        print(f"toolreach report: no films: {problem}", file=sys.stderr)
        return [], problem
    films, skipped = [], []
    for number, record in enumerate(chosen, start=1):
        name = f"{record['condition']} trial {record['trial']}"
        ref = _trial_ref(contents.config, record)
        if ref is None:
            skipped.append(name)
            continue
        if progress:
            print(
                f"toolreach report: filming {number} of {len(chosen)}: {name} (error {record['error']:.1f} px)",
                file=sys.stderr,
            )
        films.append(_film(agent, contents.config, record, ref, scratch / f"film-{number}.mp4", progress))
    if not skipped:
        return films, None
    problem = f"the layout of {', '.join(skipped)} is not the one this toolreach makes"
    print(f"toolreach report: not filmed: {problem}", file=sys.stderr)
    return films, problem


def _film(
    agent: Agent,
    config: Mapping[str, Any],
    record: Mapping[str, Any],
    ref: TrialRef,
    path: Path,
    progress: bool,
) -> Film:
    options = dict(config.get("agent_options") or {})
    every = film_every(ref.steps)
    result = record_trial_video(
        agent, ref, path, every=every, fps=FILM_FPS, agent_options=options, progress=progress
    )
    return Film(record, path.read_bytes(), result.grasp_step, result.final_tip_to_ball)


def film_every(steps: int) -> int:
    """Steps per frame of the film of a ``steps``-step trial: :data:`FILM_EVERY`, or more
    where the trial is longer than :data:`FILM_FRAMES` frames of it."""
    return max(FILM_EVERY, -(-steps // FILM_FRAMES))


def _data_uri(mime: str, data: bytes) -> str:
    return f"data:{mime};base64,{base64.b64encode(data).decode('ascii')}"


def _text(value: Any) -> str:
    return html.escape(str(value), quote=True)


def _page(
    run_dir: Path,
    contents: RunContents,
    summary: Mapping[str, Any],
    plot: bytes,
    films: Sequence[Film],
    no_films: str | None,
) -> str:
    """The whole page."""
    config = contents.config
    title = f"toolreach run of {config['agent']}"
    filmed = {(f.record["condition"], f.record["trial"]) for f in films}
    body = [
        f"<h1>{_text(title)}</h1>",
        _run_section(run_dir, contents),
        _summary_section(summary),
        "<h2>Scores against speed</h2>",
        f'<img class="plot" alt="accuracy, time and error against speed" src="{_data_uri("image/png", plot)}">',
        _films_section(films, no_films, config["protocol"]),
        _trials_section(contents.records, filmed, float(_protocol_value(config, "success_distance"))),
        f'<p class="made">Made by toolreach {_text(__version__)} with <code>toolreach report</code>.</p>',
    ]
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f'<link rel="icon" href="data:,">\n<title>{_text(title)}</title>\n<style>{_STYLE}</style>\n</head>\n'
        "<body>\n" + "\n".join(body) + f"\n<script>{_SCRIPT}</script>\n</body>\n</html>\n"
    )


def _definitions(items: Sequence[tuple[str, str]]) -> str:
    rows = "".join(f"<tr><th>{_text(key)}</th><td>{value}</td></tr>" for key, value in items)
    return f'<table class="facts">{rows}</table>'


def _json_text(value: Any) -> str:
    return f"<code>{_text(json.dumps(value, sort_keys=True))}</code>"


def _run_section(run_dir: Path, contents: RunContents) -> str:
    """The run's configuration, and a warning if trials are missing."""
    config, protocol = contents.config, contents.config["protocol"]
    layout = (
        f"{', '.join(map(str, protocol['conditions']))}: {protocol['n_trials']} trials x"
        f" {protocol['n_steps']} steps per condition, base seed {protocol['seed']}"
    )
    items = [
        ("run directory", f"<code>{_text(run_dir)}</code>"),
        ("agent", f"<code>{_text(config['agent'])}</code> ({_text(config.get('agent_factory', '-'))})"),
        ("agent options", _json_text(config.get("agent_options") or {})),
        ("protocol", _text(layout)),
        (
            "env",
            f"<code>{_text(config['env'])}</code>, arguments {_json_text(protocol.get('env_kwargs') or {})}",
        ),
        ("success", _text(_success_rule(config))),
        ("code digests", _json_text(config.get("code"))),
        ("trials", f"{len(contents.records)} of {contents.expected}"),
    ]
    if "model_sha256" in config:
        items.insert(3, ("model sha256", f"<code>{_text(config['model_sha256'])}</code>"))
    warning = ""
    if not contents.complete:
        warning = (
            f'<p class="warning">Incomplete run: {len(contents.records)} of {contents.expected} trials;'
            " the tables and figures below are of those trials only.</p>"
        )
    return "<h2>Run</h2>\n" + warning + _definitions(items)


def _protocol_value(config: Mapping[str, Any], name: str) -> Any:
    return config["protocol"].get(name, getattr(_DEFAULTS, name))


def _success_rule(config: Mapping[str, Any]) -> str:
    distance, window = _protocol_value(config, "success_distance"), _protocol_value(config, "final_window")
    return (
        f"the tool grasped and the mean tip-ball distance over the last {window} steps (the error)"
        f" under {distance} px; time: the first step holding the tool with the tip within {distance} px"
        " of the ball (successful trials)"
    )


def _stats_table(
    name: str, rows: Sequence[tuple[Sequence[str], Mapping[str, Any]]], labels: Sequence[str]
) -> str:
    head = "".join(f"<th>{_text(h)}</th>" for h in [*labels, *STATS_COLUMNS])
    body = "".join(
        "<tr>" + "".join(f"<td>{_text(cell)}</td>" for cell in [*label, *stats_cells(stats)]) + "</tr>"
        for label, stats in rows
    )
    return f'<table class="stats" id="{name}"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'


def _summary_section(summary: Mapping[str, Any]) -> str:
    """Per condition, then per speed; 95 % intervals: Wilson (accuracy), Student t (means)."""
    overall = [([condition], block["overall"]) for condition, block in summary.items()]
    by_speed = [
        ([condition, str(speed)], stats)
        for condition, block in summary.items()
        for speed, stats in block["by_speed"].items()
    ]
    return (
        "<h2>Summary</h2>\n<p>Means with their 95 % intervals: Wilson for accuracy, Student t for"
        " the mean time (of the successful trials) and the mean error.</p>\n"
        + _stats_table("summary", overall, ["condition"])
        + "\n<details><summary>By speed</summary>\n"
        + _stats_table("summary-by-speed", by_speed, ["condition", "speed (px/step)"])
        + "\n</details>"
    )


def _replay_line(film: Film) -> str:
    """What the replay ended in, against the record."""
    record = film.record
    grasp = None if film.grasp_step < 0 else film.grasp_step
    text = (
        f"replay: {'not grasped' if grasp is None else f'grasped at step {grasp}'},"
        f" final tip-ball {film.final_tip_to_ball:.1f} px"
    )
    final = record.get("final_tip_ball")
    if grasp == record.get("pick_step") and (
        final is None or abs(float(final) - film.final_tip_to_ball) <= REPLAY_TOLERANCE
    ):
        return text + " (as recorded)"
    recorded_grasp = (
        "not grasped" if record.get("pick_step") is None else f"grasped at step {record['pick_step']}"
    )
    recorded_final = "-" if final is None else f"{float(final):.1f}"
    return (
        f'<span class="warning">{text}; the record: {recorded_grasp}, final tip-ball {recorded_final} px'
        " (the agent's code or packages changed since the run, or it is not deterministic)</span>"
    )


def _films_section(films: Sequence[Film], no_films: str | None, protocol: Mapping[str, Any]) -> str:
    parts = ["<h2>Worst trials</h2>"]
    if films:
        parts.append(
            f"<p>Replayed with the run's agent and options; one frame every"
            f" {film_every(int(protocol['n_steps']))} steps of"
            f" {protocol['n_steps']}, {FILM_FPS} frames per second.</p>"
        )
    if no_films is not None:
        parts.append(f'<p class="note">{"Not filmed" if films else "No films"}: {_text(no_films)}.</p>')
    for film in films:
        record = film.record
        caption = (
            f"{record['condition']} trial {record['trial']}, speed {float(record['speed']):g} px/step:"
            f" {'success' if record['success'] else 'failure'}, error {float(record['error']):.1f} px"
        )
        parts.append(
            f'<figure class="film" id="{_anchor(record)}"><video controls autoplay muted loop playsinline'
            f' preload="auto" width="{FRAME_SIZE}" height="{FRAME_SIZE}" src="{_data_uri("video/mp4", film.mp4)}">'
            "This browser does not play H.264 MP4.</video>"
            f"<figcaption><b>{_text(caption)}</b><br>{_replay_line(film)}</figcaption></figure>"
        )
    return "\n".join(parts)


def _anchor(record: Mapping[str, Any]) -> str:
    return f"film-{record['condition']}-{record['trial']}"


_TRIAL_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("condition", "condition", "text"),
    ("trial", "trial", "int"),
    ("speed (px/step)", "speed", "level"),
    ("picked", "picked", "bool"),
    ("pick step", "pick_step", "int"),
    ("success", "success", "bool"),
    ("time (steps)", "time", "int"),
    ("error (px)", "error", "float"),
    ("min tip-ball (px)", "min_tip_ball", "float"),
    ("final tip-ball (px)", "final_tip_ball", "float"),
    ("grip angle (deg)", "grip_angle", "float"),
)
"""(header, record key, kind) of the sortable columns of the trial table."""


def _cell(value: Any, kind: str) -> str:
    """One ``<td>``: its text and, for numbers, the value it sorts by (empty: missing, sorted last)."""
    if value is None:
        return '<td data-v="">-</td>'
    if kind == "text":
        return f"<td>{_text(value)}</td>"
    if kind == "bool":
        return f'<td data-v="{int(bool(value))}">{"yes" if value else "no"}</td>'
    number = float(value)
    if kind == "level":  # the protocol's speeds are whole px/step; another protocol's shown as they are
        shown = f"{number:g}"
    else:
        shown = (
            f"{int(number)}" if kind == "int" else f"{number:.1f}" if abs(number) >= 10 else f"{number:.2f}"
        )
    return f'<td data-v="{number!r}">{shown}</td>'


def _sparkline(curve: Sequence[float], ceiling: float, success_distance: float) -> str:
    """The tip-ball distance curve as a small SVG on a scale common to all rows; the dashed
    line is the success distance."""
    if len(curve) < 2 or ceiling <= 0:
        return "<td></td>"

    def y(value: float) -> float:
        return _SPARK_HEIGHT - 1 - (_SPARK_HEIGHT - 2) * min(value, ceiling) / ceiling

    step = _SPARK_WIDTH / (len(curve) - 1)
    points = " ".join(f"{i * step:.1f},{y(v):.1f}" for i, v in enumerate(curve))
    line = y(success_distance)
    return (
        f'<td><svg width="{_SPARK_WIDTH}" height="{_SPARK_HEIGHT}" role="img">'
        f'<line x1="0" x2="{_SPARK_WIDTH}" y1="{line:.1f}" y2="{line:.1f}" class="goal"/>'
        f'<polyline points="{points}"/></svg></td>'
    )


def _agent_state(summary: Any) -> str:
    if isinstance(summary, Mapping):
        return ", ".join(f"{key}: {value}" for key, value in summary.items())
    return "" if summary is None else str(summary)


def _trials_section(
    records: Sequence[Mapping[str, Any]], filmed: set[tuple[Any, Any]], success_distance: float
) -> str:
    """Every trial, in protocol order; the headers sort it."""
    order = {condition: i for i, condition in enumerate(CONDITIONS)}
    rows = sorted(records, key=lambda r: (order[r["condition"]], int(r["trial"])))
    peaks = [max(r["curve"]) for r in rows if r.get("curve")]
    ceiling = max(peaks) if peaks else 0.0
    kinds = {"text": "text", "bool": "number", "int": "number", "float": "number", "level": "number"}
    head = "".join(f'<th data-type="{kinds[kind]}">{_text(name)}</th>' for name, _, kind in _TRIAL_COLUMNS)
    head += f'<th data-type="none">tip-ball distance (0 to {ceiling:.0f} px)</th>'
    head += '<th data-type="text">agent\'s end state</th><th data-type="none">film</th>'
    body = []
    for record in rows:
        cells = "".join(_cell(record.get(key), kind) for _, key, kind in _TRIAL_COLUMNS)
        cells += _sparkline(record.get("curve") or [], ceiling, success_distance)
        cells += f"<td>{_text(_agent_state(record.get('agent_summary')))}</td>"
        key = (record["condition"], record["trial"])
        cells += f'<td><a href="#{_anchor(record)}">film</a></td>' if key in filmed else "<td></td>"
        body.append(f'<tr class="{"ok" if record["success"] else "failed"}">{cells}</tr>')
    return (
        f"<h2>Trials</h2>\n<p>{len(rows)} trials; click a column's header to sort by it, again to"
        " reverse. Failed trials are shaded.</p>\n"
        f'<table class="sortable trials" id="trials"><thead><tr>{head}</tr></thead>'
        f"<tbody>\n" + "\n".join(body) + "\n</tbody></table>"
    )


_STYLE = """
body { font-family: system-ui, sans-serif; margin: 1.5rem auto; max-width: 78rem; padding: 0 1rem;
  color: #1d1d1f; }
h1 { font-size: 1.5rem; } h2 { font-size: 1.2rem; margin-top: 2rem; border-bottom: 1px solid #ddd; }
table { border-collapse: collapse; font-size: 0.85rem; margin: 0.5rem 0; }
th, td { padding: 0.2rem 0.5rem; border-bottom: 1px solid #eee; text-align: right; }
th:first-child, td:first-child, .facts th, .facts td { text-align: left; }
.facts th { font-weight: 600; padding-right: 1.5rem; white-space: nowrap; vertical-align: top; }
code { font-size: 0.8rem; word-break: break-all; }
.plot { max-width: 100%; }
.trials thead th { position: sticky; top: 0; background: #f4f4f6; cursor: pointer; user-select: none; }
.trials thead th[data-type="none"] { cursor: default; }
.trials th[aria-sort="ascending"]::after { content: " \\25B2"; }
.trials th[aria-sort="descending"]::after { content: " \\25BC"; }
tr.failed { background: #fdecea; }
svg polyline { fill: none; stroke: #3465a4; stroke-width: 1.2; }
svg line.goal { stroke: #c00; stroke-dasharray: 3 2; stroke-width: 0.8; }
.film { display: inline-block; margin: 0 0.8rem 1rem 0; vertical-align: top; width: 24rem; }
.film video { width: 100%; height: auto; background: #000; }
.warning { color: #a40000; } .note { color: #555; } .made { color: #777; font-size: 0.8rem; }
"""

_SCRIPT = """
"use strict";
function sortTable(table, heads, column) {
  const head = heads[column];
  const ascending = head.getAttribute("aria-sort") !== "ascending";
  heads.forEach((h) => h.removeAttribute("aria-sort"));
  head.setAttribute("aria-sort", ascending ? "ascending" : "descending");
  const numeric = head.dataset.type === "number";
  const value = (row) => row.cells[column].dataset.v ?? row.cells[column].textContent;
  const rows = Array.from(table.tBodies[0].rows);
  rows.sort((a, b) => {
    const x = value(a), y = value(b);
    if (x === "" || y === "") return (x === "") - (y === "");  // missing values last, either way
    const order = numeric ? Number(x) - Number(y) : x.localeCompare(y);
    return ascending ? order : -order;
  });
  table.tBodies[0].append(...rows);
}
for (const table of document.querySelectorAll("table.sortable")) {
  const heads = Array.from(table.tHead.rows[0].cells);
  heads.forEach((head, column) => {
    if (head.dataset.type !== "none") head.addEventListener("click", () => sortTable(table, heads, column));
  });
}
"""

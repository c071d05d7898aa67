"""The state of every training run under models/: steps done, evaluation success, plateau test.

    python scripts/train_status.py [--root models] [--markdown]

Per run directory (``<root>/<algo>/seed<K>/``): env steps saved (``train_state.json``: the
newest of the final model and the checkpoints), the
budget, the newest evaluation success (fixed evaluation trials, base seed 1000) and its gain
over the last 20 % of the steps trained. The plateau rule of docs/rl.md: a run has reached
its plateau when that gain is under 2 points (and it has at least 5 evaluations).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def _jsonl(path: Path) -> list[dict[str, Any]]:
    rows = []
    if path.is_file():
        for line in path.read_text().splitlines():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                continue  # a torn last line
    return rows


def status(run: Path) -> dict[str, Any]:
    """One run's numbers (None where not yet known)."""
    try:
        state = json.loads((run / "train_state.json").read_text())
    except (OSError, json.JSONDecodeError):
        state = {}
    evals = [e for e in _jsonl(run / "eval.jsonl") if isinstance(e.get("steps"), int)]
    saved = [state.get(key) for key in ("num_timesteps", "checkpoint_timesteps")]
    steps = max((v for v in saved if isinstance(v, int)), default=None)
    latest = evals[-1] if evals else None
    gain = None
    if latest is not None and len(evals) >= 5:
        start = 0.8 * latest["steps"]
        earlier = [e for e in evals if e["steps"] <= start]
        if earlier:
            gain = 100.0 * (latest["success"] - earlier[-1]["success"])
    return {
        "run": f"{run.parent.name}/{run.name}",
        "env_steps": steps,
        "budget": state.get("budget"),
        "sessions": len(state.get("sessions", [])),
        "evaluations": len(evals),
        "success": None if latest is None else 100.0 * latest["success"],
        "gain_last_20pct": gain,
        "plateau": gain is not None and gain < 2.0,
    }


def _fmt(value: float | int | None, digits: int = 1) -> str:
    """A table cell: ``-`` for unknown, thousands separated, floats to ``digits`` places."""
    if value is None:
        return "-"
    return f"{value:,.{digits}f}" if isinstance(value, float) else f"{value:,}"


def main() -> None:
    parser = argparse.ArgumentParser(allow_abbrev=False, description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, default=ROOT / "models")
    parser.add_argument("--markdown", action="store_true")
    args = parser.parse_args()
    rows = [status(run) for run in sorted(args.root.glob("*/seed*")) if run.is_dir()]
    if not args.markdown:
        print(json.dumps(rows, indent=1))
        return
    print(
        "| run | env steps saved | budget | evaluations | success % (newest) | gain over last 20 % | plateau |"
    )
    print("|---|---:|---:|---:|---:|---:|---|")
    for r in rows:
        print(
            f"| {r['run']} | {_fmt(r['env_steps'])} | {_fmt(r['budget'])} | {r['evaluations']} |"
            f" {_fmt(r['success'])} | {_fmt(r['gain_last_20pct'])} | {'yes' if r['plateau'] else 'no'} |"
        )


if __name__ == "__main__":
    main()

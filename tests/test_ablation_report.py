"""scripts/ablation.py: the per-row statistics and the pooled fresh-seed report."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from toolreach_env.benchmark.stats import wilson_interval

ROOT = Path(__file__).resolve().parents[1]


def _module():
    spec = importlib.util.spec_from_file_location("ablation", ROOT / "scripts" / "ablation.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _record(cond: str, speed: int, success: bool, grip: float | None, state: str, trial: int = 0) -> dict:
    # a whole trial record (run directories refuse partial ones), with the keys the report reads
    return {
        "condition": cond,
        "trial": trial,
        "speed": speed,
        "success": success,
        "picked": grip is not None,
        "time": 500 if success else None,
        "error": 50.0,
        "spec": {"seed": trial},
        "grip_angle": grip,
        "agent_summary": {"discrete_state": state, "p": 1.0},
    }


def test_row_stats_count_successes_bands_reversed_grips_and_end_states():
    ab = _module()
    recs = [
        _record("moving_ball", 0, True, 10.0, "at ball / grasped"),
        _record("moving_ball", 1, True, 170.0, "at ball / grasped"),
        _record("moving_ball", 4, False, -120.0, "at tool / grasped"),
        _record("moving_ball", 7, True, -30.0, "at tool / grasped"),
        _record("moving_ball", 8, False, None, "at tool / free"),
    ]
    cell = ab.row_stats(recs)["moving_ball"]
    assert (cell["all"]["k"], cell["all"]["n"]) == (3, 5)
    assert cell["all"]["ci"] == list(wilson_interval(3, 5))
    assert (cell["0-2"]["k"], cell["0-2"]["n"]) == (2, 2)
    assert (cell["3-5"]["k"], cell["3-5"]["n"]) == (0, 1)
    assert (cell["6-8"]["k"], cell["6-8"]["n"]) == (1, 2)
    assert (cell["reversed_grip"]["k"], cell["reversed_grip"]["n"]) == (2, 4)  # 170 and -120
    assert (cell["ends_at_ball"]["k"], cell["ends_at_ball"]["n"]) == (2, 3)  # of the successful


def _run_dir(path: Path, records: list[dict]) -> None:
    path.mkdir(parents=True)
    (path / "trials.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    (path / "summary.json").write_text("{}")


def test_fresh_report_pools_only_the_seeds_every_agent_finished(tmp_path, capsys):
    ab = _module()
    ok = [_record("moving_ball", 0, True, 0.0, "at ball / grasped")]
    bad = [_record("moving_ball", 0, False, 0.0, "at ball / grasped")]
    _run_dir(tmp_path / "aif-seed1", ok)
    _run_dir(tmp_path / "oracle-seed1", ok)
    _run_dir(tmp_path / "aif-seed2", bad)  # the oracle has no seed 2: left out
    ab.fresh_report(tmp_path)
    pooled = json.loads((tmp_path / "pooled.json").read_text())
    assert pooled["seeds"] == {"aif": [1], "oracle": [1]}
    assert pooled["rows"]["aif"]["moving_ball"]["all"]["value"] == 1.0
    assert "| moving_ball | 1.000 |" in (tmp_path / "table.md").read_text()


def test_ablation_rows_have_unique_directories():
    ab = _module()
    slugs = [ab.slug(name) for name, _, _, _ in ab.ROWS]
    assert len(slugs) == len(set(slugs))
    with pytest.raises(SystemExit):
        ab.main(["--jobs", "0"])


def test_the_report_shows_each_rows_perception_errors():
    ab = _module()
    stats = ab.row_stats([_record("moving_ball", 0, True, 0.0, "at ball / grasped")])
    text = ab.markdown(
        {"default": stats, "vision of the arm 0.1": stats},
        ["moving_ball"],
        "T",
        perception={
            "default": {"hand": 2.94, "grasp_point": 1.26, "grasp_point_max": 3.1},
            "vision of the arm 0.1": {"hand": 10.6, "grasp_point": 1.26, "grasp_point_max": 3.1},
        },
    )
    assert "## Perception alone" in text
    assert "| default | 2.9 | 1.3 | 3.1 |" in text
    assert "| vision of the arm 0.1 | 10.6 | 1.3 | 3.1 |" in text

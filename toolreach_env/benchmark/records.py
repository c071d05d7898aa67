"""Checks of a stored trial record: each field of its type and range, the fields consistent.

A record read back from ``trials.jsonl`` is trusted by every statistic, so a value of the
wrong type (``"success": "false"``, which Python counts as true) or a record that contradicts
itself (a success without a grasp) must stop the reader rather than be counted.
:func:`record_problem` says what is wrong, naming the field; the reader adds the file and line.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

__all__ = ["record_problem"]

_FLAGS = ("picked", "success")
_DISTANCES = ("speed", "error", "min_tip_ball", "final_tip_ball")
"""Non-negative numbers (px/step, px); all but ``speed`` and ``error`` optional."""
_STEPS = ("time", "pick_step")
"""Env steps counted from 1, or null (never reached / never grasped)."""


def _kind(value: Any) -> str:
    return "null" if value is None else f"a {type(value).__name__}"


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _type_problem(record: Mapping[str, Any]) -> str | None:
    for name in _FLAGS:
        if not isinstance(record[name], bool):
            return f"field {name!r} is {record[name]!r} ({_kind(record[name])}): expected true or false"
    for name in _DISTANCES:
        if name in record and not (_is_number(record[name]) and record[name] >= 0):
            value = record[name]
            return f"field {name!r} is {value!r} ({_kind(value)}): expected a finite number >= 0"
    for name in _STEPS:
        value = record.get(name)
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
            return f"field {name!r} is {value!r} ({_kind(value)}): expected an integer >= 1 or null"
    curve = record.get("curve", [])
    if not isinstance(curve, list) or not all(_is_number(v) for v in curve):
        return f"field 'curve' is not a list of finite numbers ({_kind(curve)})"
    grip = record.get("grip_angle")
    if grip is not None and not _is_number(grip):
        return f"field 'grip_angle' is {grip!r} ({_kind(grip)}): expected a finite number or null"
    if not isinstance(record["spec"], dict):
        return f"field 'spec' is {_kind(record['spec'])}: expected the trial's layout (an object)"
    return None


def _consistency_problem(record: Mapping[str, Any]) -> str | None:
    picked = record["picked"]
    if record["success"] and not picked:
        return "field 'success' is true but 'picked' is false: a success needs a grasp"
    if record["time"] is not None and not picked:
        return "field 'time' is set but 'picked' is false: the time to the ball is counted from a grasp"
    if "pick_step" in record and (record["pick_step"] is None) == picked:
        return f"field 'pick_step' is {record['pick_step']!r} but 'picked' is {str(picked).lower()}"
    if (
        record["time"] is not None
        and record.get("pick_step") is not None
        and record["time"] < record["pick_step"]
    ):
        return f"field 'time' ({record['time']}) is before 'pick_step' ({record['pick_step']})"
    spec = record["spec"]
    for field, name in (("condition", "condition"), ("index", "trial"), ("speed", "speed")):
        if field in spec and spec[field] != record[name]:
            return f"field 'spec' lays out {field} {spec[field]!r}, not this record's {name} {record[name]!r}"
    return None


def record_problem(record: Mapping[str, Any]) -> str | None:
    """What is wrong with a trial record that has every key of
    :data:`~toolreach_env.benchmark.rundir.RECORD_KEYS`, naming the field; None if nothing is."""
    return _type_problem(record) or _consistency_problem(record)

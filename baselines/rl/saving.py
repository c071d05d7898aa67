"""Saving a training directory's models: checkpoints, a model before its statistics, digests last.

Every file is replaced atomically through :mod:`toolreach_env.benchmark.files`
(:func:`~toolreach_env.benchmark.files.atomic_path`: a temporary file that keeps the
target's suffix, fsync, rename, fsync of the folder), so a kill leaves either the old or
the new file, never a torn one. A model is written before its statistics, so statistics
that exist belong to a complete model of the same save; ``train_state.json`` is written
last and names the sha256 of the final model and statistics it describes
(:func:`final_model_intact` checks them). Each checkpoint's digests (model, statistics,
replay buffer) are recorded there too, under ``checkpoints``, once its files are in place:
:func:`newest_state` counts a checkpoint only if its files still have them, so a file put
into ``checkpoints/`` from another run, or damaged after its save, is skipped with the
reason (:func:`checkpoint_problem`). A state from before the digests were recorded (no
``checkpoints`` key) is trusted by name.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from baselines.rl.policy import replay_buffer_path, stats_path
from toolreach_env.benchmark.files import atomic_path, write_json
from toolreach_env.benchmark.provenance import file_sha256

__all__ = [
    "CHECKPOINT_DIR",
    "MODEL_FILE",
    "STATE_FILE",
    "CHECKPOINT_PREFIX",
    "DIGESTS_KEY",
    "checkpoint_problem",
    "checkpoint_path",
    "checkpoints",
    "file_sha256",
    "final_model_intact",
    "latest_checkpoint",
    "newest_state",
    "record_checkpoint",
    "prune_checkpoints",
    "publish_final",
    "read_state",
    "save_checkpoint",
    "save_model",
    "write_state",
]

MODEL_FILE = "model.zip"
CHECKPOINT_DIR = "checkpoints"
STATE_FILE = "train_state.json"
CHECKPOINT_PREFIX = "model"
"""Checkpoints are ``<dir>/model_<N>_steps.zip`` with ``model_vecnormalize_<N>_steps.pkl``."""
DIGESTS_KEY = "checkpoints"
"""The key of ``train_state.json`` that maps each checkpoint's name to its files' sha256."""


def checkpoints(folder: Path) -> list[tuple[int, Path]]:
    """``(env steps, path)`` of the checkpoints in ``folder`` that have their statistics, oldest first."""
    found = []
    for path in folder.glob(f"{CHECKPOINT_PREFIX}_*_steps.zip"):
        try:
            steps = int(path.name.removeprefix(f"{CHECKPOINT_PREFIX}_").removesuffix("_steps.zip"))
        except ValueError:
            continue
        if stats_path(path).is_file():
            found.append((steps, path))
    return sorted(found)


def read_state(out: Path) -> dict[str, Any]:
    path = out / STATE_FILE
    if not path.is_file():
        return {}
    try:
        state = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        return {}
    return state if isinstance(state, dict) else {}


def final_model_intact(out_dir: str | os.PathLike[str]) -> int | None:
    """The step count of ``out_dir``'s final model if it is complete and matches ``train_state.json``, else None.

    A state written before the digests were recorded (no ``model_sha256``) is trusted if
    both files exist.
    """
    out = Path(out_dir)
    state = read_state(out)
    model, stats = out / MODEL_FILE, stats_path(out / MODEL_FILE)
    if not (model.is_file() and stats.is_file()) or not isinstance(state.get("num_timesteps"), int):
        return None
    if "model_sha256" in state and (
        state["model_sha256"] != file_sha256(model) or state.get("stats_sha256") != file_sha256(stats)
    ):
        return None
    steps: int = state["num_timesteps"]
    return steps


def latest_checkpoint(
    out_dir: str | os.PathLike[str], replay_buffer: bool = False
) -> tuple[int, Path] | None:
    """``(env steps, path)`` of the newest intact saved state in ``out_dir``, or None (:func:`newest_state`)."""
    return newest_state(out_dir, replay_buffer)[0]


def newest_state(
    out_dir: str | os.PathLike[str], replay_buffer: bool = False
) -> tuple[tuple[int, Path] | None, list[str]]:
    """The newest intact saved state ``(env steps, path)`` in ``out_dir`` (or None), and why each newer file was skipped.

    Candidates are the checkpoints that have their statistics (written after the model)
    and whose files have the digests recorded in ``train_state.json``
    (:func:`checkpoint_problem`), and the final ``model.zip`` if :func:`final_model_intact`;
    the final model wins a tie. With ``replay_buffer`` (an off-policy run that saves its
    buffer) only the states whose replay buffer is saved beside them
    (:func:`~baselines.rl.policy.replay_buffer_path`) count: a state without its buffer is
    not the state the run was in. The reasons are one line each, ``<file> (<N> env steps): <why>``.
    """
    out = Path(out_dir)
    state = read_state(out)
    recorded = state.get(DIGESTS_KEY)
    found, refused = [], []
    for steps, path in checkpoints(out / CHECKPOINT_DIR):
        if replay_buffer and not replay_buffer_path(path).is_file():
            continue
        problem = checkpoint_problem(path, recorded if isinstance(recorded, Mapping) else None, replay_buffer)
        if problem is None:
            found.append((steps, 1, path))
        else:
            refused.append((steps, f"{CHECKPOINT_DIR}/{path.name} ({steps} env steps): {problem}"))
    final = final_model_intact(out)
    if final is None and (out / MODEL_FILE).is_file() and isinstance(state.get("num_timesteps"), int):
        refused.append((state["num_timesteps"], f"{MODEL_FILE}: {_DAMAGED.format(name=MODEL_FILE)}"))
    elif final is not None and (not replay_buffer or replay_buffer_path(out / MODEL_FILE).is_file()):
        found.append((final, 2, out / MODEL_FILE))
    newest = max(found, default=None)
    skipped = [why for steps, why in sorted(refused) if newest is None or steps >= newest[0]]
    return (None if newest is None else (newest[0], newest[2])), skipped


_DAMAGED = "damaged (the sha256 of {name} is not the one train_state.json records)"


def checkpoint_problem(
    path: Path, recorded: Mapping[str, Any] | None, replay_buffer: bool = False
) -> str | None:
    """Why checkpoint ``path`` is not an intact state of this run, or None if it is.

    ``recorded``: the run's digests (:data:`DIGESTS_KEY`; None: a run from before them, whose
    checkpoints are trusted by name). With ``replay_buffer`` its buffer is checked too.
    """
    if recorded is None:
        return None
    digests = recorded.get(path.name)
    if not isinstance(digests, Mapping):
        return "not this run's (its digest is not recorded in train_state.json: another run's file?)"
    for name, file in _checkpoint_files(path, replay_buffer).items():
        if name not in digests:
            return f"not this run's ({file.name} has no digest recorded in train_state.json)"
        if digests[name] != file_sha256(file):
            return _DAMAGED.format(name=file.name)
    return None


def _checkpoint_files(path: Path, replay_buffer: bool) -> dict[str, Path]:
    """The files of checkpoint ``path`` by their name in its digests: model, stats (and replay_buffer)."""
    files = {"model": path, "stats": stats_path(path)}
    if replay_buffer:
        files["replay_buffer"] = replay_buffer_path(path)
    return files


def record_checkpoint(out: Path, path: Path) -> None:
    """Record the sha256 of checkpoint ``path``'s files in ``out``'s ``train_state.json`` (:data:`DIGESTS_KEY`).

    Entries of checkpoints no longer in ``path``'s folder are dropped; a replay buffer is
    recorded if it is saved beside ``path``.
    """
    recorded = read_state(out).get(DIGESTS_KEY)
    present = {other.name for _, other in checkpoints(path.parent)} - {path.name}
    kept = {
        name: d
        for name, d in dict(recorded if isinstance(recorded, Mapping) else {}).items()
        if name in present
    }
    files = _checkpoint_files(path, replay_buffer_path(path).is_file())
    write_state(out, {DIGESTS_KEY: {**kept, path.name: {name: file_sha256(f) for name, f in files.items()}}})


def checkpoint_path(folder: Path, steps: int) -> Path:
    """The checkpoint of ``steps`` env steps in ``folder``: ``model_<steps>_steps.zip``."""
    return folder / f"{CHECKPOINT_PREFIX}_{steps}_steps.zip"


def save_checkpoint(model: Any, folder: Path, keep: int, replay_buffer: bool = False) -> Path:
    """Save ``model`` as ``folder``'s checkpoint of its step count (:func:`save_model`), then keep the newest ``keep``.

    ``folder`` is a run directory's :data:`CHECKPOINT_DIR`; the checkpoint's digests are
    recorded in the run's ``train_state.json`` (:func:`record_checkpoint`) once its files are
    in place.
    """
    folder.mkdir(parents=True, exist_ok=True)
    path = save_model(model, checkpoint_path(folder, int(model.num_timesteps)), replay_buffer)
    prune_checkpoints(folder, keep)
    record_checkpoint(folder.parent, path)
    return path


def prune_checkpoints(folder: Path, keep: int) -> None:
    """Delete all but the newest ``keep`` checkpoints in ``folder``, and every replay buffer but the newest's (they are large)."""
    kept = checkpoints(folder)
    for _, old in kept[:-keep]:
        stats_path(old).unlink(missing_ok=True)  # statistics first: a model without them is ignored
        old.unlink(missing_ok=True)
    for _, old in kept[:-1]:
        replay_buffer_path(old).unlink(missing_ok=True)


def save_model(model: Any, path: str | os.PathLike[str], replay_buffer: bool = False) -> Path:
    """Save ``model`` then its env's VecNormalize statistics beside it, each atomically.

    The model is written first, so statistics that exist always belong to a complete model
    of the same save. With ``replay_buffer`` (off-policy algorithms) the buffer is written
    before both (:func:`~baselines.rl.policy.replay_buffer_path`).
    """
    target = Path(path)
    if not target.suffix:
        raise ValueError(f"path={str(path)!r} has no suffix: name the model file <name>.zip")
    if replay_buffer and hasattr(model, "save_replay_buffer"):
        with atomic_path(replay_buffer_path(target)) as tmp:
            model.save_replay_buffer(tmp)
    with atomic_path(target) as tmp:
        model.save(tmp)
    with atomic_path(stats_path(target)) as tmp:
        model.get_vec_normalize_env().save(str(tmp))
    return target


def publish_final(out: Path, source: Path | None, model: Any | None, record: Mapping[str, Any]) -> None:
    """Write the final model (from ``model``, or a copy of checkpoint ``source``), then ``train_state.json``."""
    final = out / MODEL_FILE
    if model is not None:
        save_model(model, final)
    else:
        assert source is not None
        for copy_from, copy_to in ((source, final), (stats_path(source), stats_path(final))):
            with atomic_path(copy_to) as tmp:
                shutil.copyfile(copy_from, tmp)
    write_state(
        out, {**record, "model_sha256": file_sha256(final), "stats_sha256": file_sha256(stats_path(final))}
    )


def write_state(out: Path, fields: Mapping[str, Any]) -> None:
    previous = read_state(out)
    write_json(out / STATE_FILE, {**previous, **fields})

"""The file primitives every writer uses: atomic replacement, appends, locks, signals."""

from __future__ import annotations

import errno
import json
import os
import signal

import pytest

from toolreach_env.benchmark import files


def test_atomic_write_replaces_the_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "summary.json"
    path.write_text("old")
    files.write_json(path, {"a": 1})
    assert json.loads(path.read_text()) == {"a": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]


def test_a_failed_atomic_write_keeps_the_old_file(tmp_path):
    path = tmp_path / "table.md"
    path.write_text("old")
    with pytest.raises(RuntimeError), files.atomic_path(path) as tmp:
        tmp.write_text("half")
        raise RuntimeError("the writer died")
    assert path.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["table.md"]


def test_the_temporary_keeps_the_suffix_writers_choose_formats_by(tmp_path):
    with files.atomic_path(tmp_path / "scores.png") as tmp:
        assert tmp.suffix == ".png" and tmp.parent == tmp_path
        tmp.write_bytes(b"x")
    assert (tmp_path / "scores.png").read_bytes() == b"x"


def test_append_jsonl_adds_whole_lines(tmp_path):
    path = tmp_path / "trials.jsonl"
    files.append_jsonl(path, [{"trial": 0}, {"trial": 1}])
    files.append_jsonl(path, [{"trial": 2}])
    assert [json.loads(line)["trial"] for line in path.read_text().splitlines()] == [0, 1, 2]


def test_a_failed_append_is_cut_back_to_whole_lines(tmp_path, monkeypatch):
    path = tmp_path / "trials.jsonl"
    files.append_jsonl(path, [{"trial": 0}])
    before = path.read_bytes()
    real_write = os.write

    def full_disk(fd, data):
        real_write(fd, bytes(data[:5]))  # part of the line reaches the file, then the disk is full
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(files.os, "write", full_disk)
    with pytest.raises(OSError):
        files.append_jsonl(path, [{"trial": 1}])
    monkeypatch.undo()
    assert path.read_bytes() == before


def test_a_directory_lock_is_exclusive_and_released(tmp_path):
    with files.directory_lock(tmp_path):
        with pytest.raises(files.DirectoryLocked), files.directory_lock(tmp_path):
            pass
    with files.directory_lock(tmp_path):  # released when the block ended
        pass


def test_stale_temporaries_are_removed(tmp_path):
    (tmp_path / f".config{files.TMP_MARK}123.json").write_text("torn")
    (tmp_path / "config.json").write_text("{}")
    files.remove_stale_temporaries(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["config.json"]


class Stopped(Exception):
    pass


def test_raise_on_signals_turns_sigterm_into_the_callers_error_and_restores_handlers():
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(Stopped, match=str(int(signal.SIGTERM))), files.raise_on_signals(lambda s: Stopped(s)):
        os.kill(os.getpid(), signal.SIGTERM)
    assert signal.getsignal(signal.SIGTERM) is before


def test_shield_signals_holds_them_off_and_reports_them():
    with files.shield_signals() as caught:
        os.kill(os.getpid(), signal.SIGINT)
        os.kill(os.getpid(), signal.SIGTERM)
    assert caught == [signal.SIGINT, signal.SIGTERM]


def test_keep_signal_handlers_undoes_a_librarys_handler():
    before = signal.getsignal(signal.SIGINT)
    with files.keep_signal_handlers():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    assert signal.getsignal(signal.SIGINT) is before

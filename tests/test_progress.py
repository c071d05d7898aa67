"""One progress policy: a bar on a terminal, plain periodic lines in logs, nothing when disabled."""

from __future__ import annotations

import io
import subprocess
import sys

from toolreach_env.benchmark.progress import progress


class _Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_log_gets_plain_lines_at_start_every_interval_and_end():
    stream, clock = io.StringIO(), _Clock()
    with progress(10, desc="evaluate oracle", unit="trial", stream=stream, interval=5.0, clock=clock) as bar:
        for _ in range(10):
            clock.now += 2.0
            bar.update(1)
    lines = stream.getvalue().splitlines()
    assert "\r" not in stream.getvalue()
    assert lines[0] == "evaluate oracle: 0/10 trials (0 %), 0 s elapsed"
    # updates at t = 2, 4, ..., 20: a line at t = 6, 12, 18 (5 s apart at least), then the end
    assert lines[1] == "evaluate oracle: 3/10 trials (30 %), 6 s elapsed, about 14 s left"
    assert len(lines) == 5
    assert lines[-1] == "evaluate oracle: 10/10 trials (100 %), 20 s elapsed (finished)"


def test_resumed_work_estimates_from_new_units_only():
    stream, clock = io.StringIO(), _Clock()
    with progress(10, desc="d", unit="trial", initial=6, stream=stream, interval=0.0, clock=clock) as bar:
        clock.now = 4.0
        bar.update(2)
    assert stream.getvalue().splitlines()[1] == "d: 8/10 trials (80 %), 4 s elapsed, about 4 s left"


def test_interrupted_work_says_stopped():
    stream = io.StringIO()
    try:
        with progress(5, desc="d", stream=stream) as bar:
            bar.update(2)
            raise KeyboardInterrupt
    except KeyboardInterrupt:
        pass
    assert stream.getvalue().splitlines()[-1].endswith("(stopped)")


def test_terminal_gets_a_bar():
    stream = _Terminal()
    with progress(4, desc="video", stream=stream) as bar:
        bar.update(4)
    assert "\r" in stream.getvalue() and "4/4" in stream.getvalue()


def test_disabled_progress_writes_nothing():
    stream = io.StringIO()
    with progress(4, desc="d", stream=stream, enabled=False) as bar:
        bar.update(4)
    assert stream.getvalue() == ""


def test_video_in_a_log_has_no_carriage_returns(tmp_path):
    """`toolreach video` with stderr to a file: plain lines, no bar."""
    out = tmp_path / "v.gif"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "toolreach_env.cli",
            "video",
            "--agent",
            "oracle",
            "--condition",
            "static",
            "--steps",
            "30",
            "--every",
            "10",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        env={"SDL_VIDEODRIVER": "dummy", **__import__("os").environ},
    )
    assert done.returncode == 0, done.stderr
    assert "\r" not in done.stderr
    assert done.stderr.splitlines()[-1].startswith("oracle static #0: 30/30 steps (100 %)")
    assert out.is_file()

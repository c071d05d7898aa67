"""`toolreach video`: a playable file of one benchmark trial."""

from __future__ import annotations

from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest

from toolreach_env.benchmark.cli import main


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_video_writes_a_playable_file(tmp_path: Path, suffix: str) -> None:
    out = tmp_path / f"trial{suffix}"
    code = main(
        [
            "video",
            "--agent",
            "oracle",
            "--condition",
            "static",
            "--trial",
            "2",
            "--steps",
            "60",
            "--every",
            "3",
            "--out",
            str(out),
            "--no-progress",
        ]
    )
    assert code == 0
    frames = [frame for frame in imageio.get_reader(out)]  # list() trips on the reader's inf length
    assert len(frames) == 21  # steps 0, 3, ..., 57 and the last one
    first, last = np.asarray(frames[0]), np.asarray(frames[-1])
    assert first.shape[:2] == (650, 650)
    assert first.std() > 5  # not blank
    assert np.abs(first.astype(int) - last.astype(int)).mean() > 0.1  # the arm moved


@pytest.mark.parametrize(
    "args, message",
    [
        (["--trial", "150"], "--trial 150 is out of range: expected 0 to 149 (--trials 150)"),
        (["--condition", "flying"], "--condition 'flying' is unknown: use one of static"),
        (["--condition", "statc"], "--condition 'statc' is unknown (did you mean 'static'?)"),
        (["--agent", "nobody"], "nobody"),
        (["--out", "x.avi"], "expected a file ending in .mp4 or .gif"),
    ],
)
def test_video_bad_input_is_one_clear_error(tmp_path: Path, capsys, args: list[str], message: str) -> None:
    base = {"--agent": "oracle", "--condition": "static", "--out": str(tmp_path / "v.mp4")}
    for key, value in zip(args[::2], args[1::2], strict=True):
        base[key] = value
    argv = ["video", "--steps", "5", "--no-progress"] + [x for kv in base.items() for x in kv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("toolreach: error:") and message in err
    assert not (tmp_path / "v.mp4").exists()

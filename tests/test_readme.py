"""Every Python block of README.md and of the docs pages for users runs as written, as a script.

Each block runs in a fresh directory. Pages whose blocks are sketches of signatures
(``docs/interfaces.md``) or full trainings (``docs/rl.md``) are not run.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PYTHON_BLOCK = re.compile(r"```python\n(.*?)```", re.S)
BLOCKS = PYTHON_BLOCK.findall((ROOT / "README.md").read_text())
RUNNABLE_PAGES = ("getting-started.md", "own-agent.md", "environment.md", "agent.md")
PAGE_BLOCKS = [
    (page, index, block)
    for page in RUNNABLE_PAGES
    for index, block in enumerate(PYTHON_BLOCK.findall((ROOT / "docs" / page).read_text()))
]


def _run(path: Path, cwd: Path, timeout: float = 240) -> subprocess.CompletedProcess:
    # one torch thread: the suite runs on 2 cores with 2 test workers
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    return subprocess.run(
        [sys.executable, str(path)], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )


def test_readme_has_python_blocks():
    assert len(BLOCKS) >= 3


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_python_block_runs_as_written(index, tmp_path):
    script = tmp_path / f"readme_block_{index}.py"
    script.write_text(BLOCKS[index])
    done = _run(script, tmp_path)
    assert done.returncode == 0, f"README block {index} failed:\n{BLOCKS[index]}\n{done.stderr[-3000:]}"


def test_docs_pages_have_python_blocks():
    assert {page for page, _, _ in PAGE_BLOCKS} == set(RUNNABLE_PAGES)


@pytest.mark.parametrize(("page", "index", "block"), PAGE_BLOCKS, ids=[f"{p}-{i}" for p, i, _ in PAGE_BLOCKS])
def test_docs_python_block_runs_as_written(page, index, block, tmp_path):
    script = tmp_path / f"{page.removesuffix('.md')}_block_{index}.py"
    script.write_text(block)
    done = _run(script, tmp_path)
    assert done.returncode == 0, f"docs/{page} block {index} failed:\n{block}\n{done.stderr[-3000:]}"


def test_script_without_main_guard_gets_one_line_reason(tmp_path):
    """The README's protocol block with its guard removed: workers would re-run it and die."""
    (block,) = [b for b in BLOCKS if "workers=2" in b]
    unguarded = re.sub(r'^if __name__ == "__main__":.*$', "if True:", block, flags=re.M)
    assert unguarded != block
    script = tmp_path / "unguarded.py"
    script.write_text(unguarded)
    done = _run(script, tmp_path)
    assert done.returncode != 0
    last = done.stderr.strip().splitlines()[-1]
    assert "RunError" in last and 'if __name__ == "__main__":' in last and str(script) in last
    trials = tmp_path / "runs" / "mine" / "trials.jsonl"
    assert not trials.exists() or trials.read_text() == ""  # it stopped before any worker ran

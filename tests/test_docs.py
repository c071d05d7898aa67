"""The README and the docs site stand alone and stay true: paths, commands and figures exist."""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import inspect
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from toolreach_env.benchmark.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").glob("*.md"))]
# the project's specification notes and the paper's sources live outside the package
OUTSIDE = re.compile(r"\bSPEC\b|\.\./shared|shared/|\.tex\b|STYLE\.md")


def _help_texts() -> dict[str, str]:
    parser = build_parser()
    (commands,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return {"toolreach": parser.format_help(), **{n: p.format_help() for n, p in commands.choices.items()}}


@pytest.mark.parametrize("path", DOCS, ids=lambda p: p.name)
def test_docs_cite_nothing_that_does_not_ship(path):
    found = [line for line in path.read_text().splitlines() if OUTSIDE.search(line)]
    assert not found, f"{path.name} cites files outside the project: {found}"


def test_help_texts_cite_nothing_that_does_not_ship():
    for name, text in _help_texts().items():
        assert not OUTSIDE.search(text), f"`toolreach {name} --help` cites files outside the project"


# ---- the README and the site name only what exists -------------------------------------------

README = ROOT / "README.md"
PAGES = [README, *sorted((ROOT / "docs").glob("*.md"))]
README_MAX_LINES = 250
TOP_DIRS = ("toolreach_env", "aif_agent", "baselines", "scripts", "tests", "results", "docs", "models")
REPO_PATH = re.compile(rf"(?<![\w./-])((?:{'|'.join(TOP_DIRS)})/[\w./{{}},-]*[\w}}/])")
TOP_FILES = re.compile(
    r"(?<![\w./-])(README\.md|CHANGELOG\.md|Makefile|pyproject\.toml|mkdocs\.yml|LICENSE)\b"
)
PLACEHOLDER = re.compile(r"[<>*]|[A-Z]{2,}")
CODE = re.compile(r"```[^\n]*\n(.*?)```|`([^`\n]+)`", re.S)
COMMAND = re.compile(r"(?:^|[\s`$(])toolreach ([a-z][\w-]*)((?:[^\n#|;&>]*))")
OPTION = re.compile(r"(?<![\w-])(--[a-z][a-z0-9-]*)")
MAKE_TARGET = re.compile(r"(?:^|[\s`])make ([a-z][\w-]*)")
# work-log words and descriptions of the machines the results were measured on as the reader's
WORK_LOG = re.compile(
    r"this round|\bwaves?\b|last review|we tried|this session|this machine|the lead\b|earlier rounds?"
    r"|on this machine|here \(on|our machine",
    re.I,
)
DURATION = re.compile(r"\b\d+(?:\.\d+)? ?(?:s|sec|seconds|min|minutes|h|hours?)\b(?!/)")


def _expand_braces(path: str) -> list[str]:
    """``models/{ppo,sac}/seed{0,1}`` -> every combination."""
    match = re.search(r"\{([^{}]*)\}", path)
    if not match:
        return [path]
    head, tail = path[: match.start()], path[match.end() :]
    return [p for choice in match.group(1).split(",") for p in _expand_braces(head + choice + tail)]


def _code_texts(text: str) -> list[str]:
    """Fenced blocks and inline code spans, with shell line continuations joined."""
    return [(block or span).replace("\\\n", " ") for block, span in CODE.findall(text)]


def _named_paths(path: Path) -> set[str]:
    text = path.read_text()
    found = {m for m in REPO_PATH.findall(text) if not PLACEHOLDER.search(m)}
    found |= set(TOP_FILES.findall(text))
    return {expanded for name in found for expanded in _expand_braces(name)}


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    (commands,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(commands.choices)


def test_readme_is_short_enough_to_read():
    lines = README.read_text().splitlines()
    assert len(lines) < README_MAX_LINES, f"README.md has {len(lines)} lines (limit {README_MAX_LINES})"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_repository_path_a_page_names_exists(page):
    missing = sorted(name for name in _named_paths(page) if not (ROOT / name).exists())
    assert not missing, f"{page.name} names paths that do not exist: {missing}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_toolreach_command_and_option_a_page_names_exists(page):
    commands = _subparsers()
    wrong = []
    for code in _code_texts(page.read_text()):
        for name, rest in COMMAND.findall(code):
            if name not in commands:
                wrong.append(f"toolreach {name}")
                continue
            known = {s for action in commands[name]._actions for s in action.option_strings}
            wrong += [f"toolreach {name} {o}" for o in OPTION.findall(rest) if o not in known]
    assert not wrong, f"{page.name} names commands or options the parsers do not have: {sorted(set(wrong))}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_make_target_a_page_names_exists(page):
    targets = set(re.findall(r"^([\w-]+):", (ROOT / "Makefile").read_text(), re.M))
    named = {t for code in _code_texts(page.read_text()) for t in MAKE_TARGET.findall(code)}
    named |= set(MAKE_TARGET.findall(page.read_text()))
    assert named <= targets, f"{page.name} names make targets that do not exist: {sorted(named - targets)}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_pages_have_no_work_log_language(page):
    found = [line for line in page.read_text().splitlines() if WORK_LOG.search(line)]
    assert not found, f"{page.name} reads like a work log: {found}"


def test_readme_quotes_no_durations():
    """Install and run times depend on the reader's machine: the README gives none."""
    found = [line for line in README.read_text().splitlines() if DURATION.search(line)]
    assert not found, f"README.md quotes durations: {found}"


def test_readme_calls_no_used_seed_fresh():
    """Base seeds 0, 1 and 7 were used for choices: no sentence calls results on them fresh."""
    for sentence in re.split(r"(?<=[.:])\s", " ".join(README.read_text().split())):
        if re.search(r"\bfresh\b", sentence, re.I):
            assert re.search(r"not fresh|no .*fresh", sentence, re.I), sentence


def test_figures_shown_by_the_site_are_the_committed_ones():
    spec = importlib.util.spec_from_file_location("docs_hook", ROOT / "docs" / "hooks" / "generated.py")
    assert spec is not None and spec.loader is not None
    hook = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hook)
    shown = {p.as_posix() for p in hook.figure_paths()}
    named = {m for page in PAGES for m in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", page.read_text())}
    assert named, "no page shows a figure"
    # images committed under docs/ (a page's img/x.png, the README's docs/img/x.png) need no hook
    named -= {
        n for n in named if (ROOT / "docs" / n).is_file() or (n.startswith("docs/") and (ROOT / n).is_file())
    }
    assert named <= shown, f"pages show images the docs hook does not serve: {sorted(named - shown)}"


def test_docs_site_builds_strict(tmp_path):
    """Broken links, anchors, images or API references fail the build (mkdocs --strict)."""
    pytest.importorskip("mkdocs")
    mkdocs = Path(sys.executable).with_name("mkdocs")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NO_MKDOCS_2_WARNING": "1", "SDL_VIDEODRIVER": "dummy"}
    done = subprocess.run(
        [str(mkdocs), "build", "--strict", "--site-dir", str(tmp_path / "site")],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert (tmp_path / "site" / "results" / "figures" / "fig_a_frames.png").exists()


DOTTED = re.compile(r"`((?:toolreach_env|aif_agent|baselines)(?:\.[A-Za-z_]\w*)+)")


def _resolves(dotted: str) -> bool:
    """A module, or an attribute of one; an instance attribute counts if its class documents it."""
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj: object = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for name in parts[cut:]:
            if hasattr(obj, name):
                obj = getattr(obj, name)
            elif isinstance(obj, type) and re.search(
                rf"^\s*{name}\b[^:\n]*:", inspect.getdoc(obj) or "", re.M
            ):
                return name == parts[-1]
            else:
                return False
        return True
    return False


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_python_name_a_page_names_exists(page):
    wrong = sorted(name for name in set(DOTTED.findall(page.read_text())) if not _resolves(name))
    assert not wrong, f"{page.name} names modules or attributes that do not exist: {wrong}"

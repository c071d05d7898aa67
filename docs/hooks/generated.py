"""mkdocs hook: pages made from the project itself, so they cannot drift from it.

``<!-- toolreach-help -->`` in a page becomes the ``--help`` text of ``toolreach`` and of each
of its subcommands (those contributed by installed packages included); ``changelog.md`` is
the repository's ``CHANGELOG.md``; the committed figures under ``results/`` (:data:`FIGURES`)
are served at the same paths as in the repository (``results/figures/fig_a_frames.png``), so
a page shows them with the link the README uses, and no copy of them is kept in ``docs/``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
from pathlib import Path
from typing import Any

from mkdocs.structure.files import File, Files

MARKER = "<!-- toolreach-help -->"
ROOT = Path(__file__).resolve().parents[2]
# the committed images and videos the pages show, as globs relative to the repository root
FIGURES = (
    "results/figures/*.png",
    "results/figures/*.mp4",
    "results/comparison/*.png",
    "results/ablation/*.png",
)


def _help_texts() -> str:
    from toolreach_env.benchmark.cli import build_parser

    parser = build_parser()
    (commands,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    parts = ["## `toolreach`", "", "```text", parser.format_help().rstrip(), "```", ""]
    for name, sub in sorted(commands.choices.items()):
        parts += [f"## `toolreach {name}`", "", "```text", sub.format_help().rstrip(), "```", ""]
    return "\n".join(parts)


def figure_paths() -> list[Path]:
    """The committed figure files the site serves, sorted (repository-relative paths)."""
    return sorted(path.relative_to(ROOT) for pattern in FIGURES for path in ROOT.glob(pattern))


def on_files(files: Files, config: Any) -> Files:
    for path in figure_paths():
        files.append(File.generated(config, path.as_posix(), abs_src_path=str(ROOT / path)))
    return files


def on_page_read_source(page: Any, config: Any) -> str | None:
    if page.file.src_uri == "changelog.md":
        return (ROOT / "CHANGELOG.md").read_text()
    return None


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    if MARKER in markdown:
        with contextlib.redirect_stdout(io.StringIO()):
            markdown = markdown.replace(MARKER, _help_texts())
    return markdown

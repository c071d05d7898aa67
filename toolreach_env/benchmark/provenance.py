"""Provenance of results: digests of the code and files that determine them.

A run directory stores these digests in its configuration, so results of changed code or
another model file are never mixed with old ones.
"""

from __future__ import annotations

import hashlib
import importlib.util
from collections.abc import Sequence
from pathlib import Path

from toolreach_env.benchmark.agents import Agent

__all__ = ["ENV_SOURCES", "code_digests", "env_code_digest", "file_sha256", "source_digest"]

ENV_SOURCES: tuple[tuple[str, tuple[str, ...] | None], ...] = (
    (
        "toolreach_env",
        (
            "conditions.py",
            "config.py",
            "planar.py",
            "layout.py",
            "env.py",
            "physics.py",
            "wrappers.py",
            "observation.py",
            "vector.py",
        ),
    ),
    ("toolreach_env.benchmark", ("protocol.py", "episode.py")),
)
"""(package, files) whose code determines every agent's results: the world (the single env and
the batched one the loop steps) and the loop."""


def source_digest(module_name: str, names: Sequence[str] | None = None) -> str | None:
    """sha256 of the Python sources of ``module_name``: every file of a package, or one module.

    ``names`` limits a package to those files. None when the sources cannot be found.
    """
    try:
        spec = importlib.util.find_spec(module_name)
    except (ImportError, ValueError):
        return None
    if spec is None:
        return None
    if spec.submodule_search_locations:
        root = Path(next(iter(spec.submodule_search_locations)))
        files = sorted(root.rglob("*.py")) if names is None else [root / n for n in names]
    elif spec.origin and spec.origin.endswith(".py"):
        root, files = Path(spec.origin).parent, [Path(spec.origin)]
    else:
        return None
    digest = hashlib.sha256()
    for path in files:
        if path.is_file():
            digest.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


def env_code_digest(env: str) -> str | None:
    """Digest of the world's and the episode loop's code, for the env class ``env``.

    A custom env (``"module:attribute"`` outside ``toolreach_env``) is hashed as its module
    with the benchmark's loop.
    """
    module = env.partition(":")[0]
    parts = list(ENV_SOURCES)
    if module.split(".")[0] != "toolreach_env":
        parts[0] = (module, None)
    digest = hashlib.sha256()
    for name, files in parts:
        digest.update((source_digest(name, files) or "-").encode())
    return digest.hexdigest()


def file_sha256(path: Path) -> str:
    """sha256 of a file's bytes."""
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def code_digests(agent: Agent, env: str) -> dict[str, str | None]:
    """The ``code`` entry of a run's fingerprint: digests of the env's and the agent's code.

    The agent's code is that of its :attr:`~toolreach_env.benchmark.agents.AgentInfo.sources`.
    """
    sources = agent.info.sources
    return {
        "env": env_code_digest(env),
        "agent": "+".join(source_digest(module) or "-" for module in sources),
    }

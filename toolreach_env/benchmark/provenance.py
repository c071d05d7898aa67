"""Provenance of results: digests of the code and files that determine them.

A run directory stores these digests in its configuration, so results of changed code or
another model file are never mixed with old ones.

The code digest covers every module the episode loop, the env and the agent import: the
import graph is walked from their modules (every ``import`` statement of a module's syntax
tree, those inside functions too) through the world's package and the packages of the
entry modules, and each module reached is hashed, with the ``__init__`` of each package
above it. What is hashed is what runs: the module's syntax tree with its docstrings and
other bare string statements removed, so an edit of a comment, a docstring or the layout
changes no digest, while any edit of the code does.
"""

from __future__ import annotations

import ast
import hashlib
import importlib.util
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from toolreach_env.benchmark.agents import Agent

__all__ = [
    "DIGEST_SCHEME",
    "LOOP_MODULES",
    "WORLD_PACKAGE",
    "changed_code",
    "code_digests",
    "env_code_digest",
    "file_sha256",
    "module_digests",
    "source_digest",
]

DIGEST_SCHEME = "ast-imports-1"
"""Name of how the code digests are made (stored with them: digests of another scheme cannot
be compared with these)."""
WORLD_PACKAGE = __name__.partition(".")[0]
"""The world's package (with the benchmark): imports into it are followed from every entry."""
LOOP_MODULES = ("toolreach_env.benchmark.episode", "toolreach_env.benchmark.protocol")
"""The episode loop and the trial layout: entries of every env's digest."""


@dataclass(frozen=True)
class _Module:
    name: str
    path: Path
    shown: str
    """The path shown and stored: relative to the folder of the module's top-level package."""

    @property
    def is_package(self) -> bool:
        return self.path.name == "__init__.py"


def _locate(name: str) -> _Module | None:
    """The source file of the module ``name``, found without importing it (None if there is none)."""
    top, *rest = name.split(".")
    if not top or top == "__main__":
        return None
    try:
        spec = importlib.util.find_spec(top)  # a top-level name: found without importing it
    except (ImportError, ValueError):
        return None
    if spec is None:
        return None
    if spec.submodule_search_locations:  # a package (a namespace package has no __init__.py)
        path = Path(next(iter(spec.submodule_search_locations))) / "__init__.py"
    elif spec.origin and spec.origin.endswith(".py") and not rest:
        path = Path(spec.origin)
    else:
        return None
    root = path.parent.parent if path.name == "__init__.py" else path.parent
    for part in rest:
        if path.name != "__init__.py":
            return None  # a name inside a module, not a module
        package, module = path.parent / part / "__init__.py", path.parent / f"{part}.py"
        # Python's order: a regular package, a module, a namespace package
        path = package if package.is_file() or not module.is_file() else module
        if not path.is_file() and not path.parent.is_dir():
            return None
    if not path.is_file():
        return None
    return _Module(name, path, path.relative_to(root).as_posix())


def _is_bare_string(node: Any) -> bool:
    """A statement that is only a string (a docstring and the like: it does nothing)."""
    return (
        isinstance(node, ast.Expr)
        and isinstance(node.value, ast.Constant)
        and isinstance(node.value.value, str)
    )


def _canonical(value: Any, out: list[str]) -> None:
    """Append a syntax tree as text to ``out``: no positions, no empty fields, no bare string
    statements (the same across Python versions that parse the code to the same nodes)."""
    if isinstance(value, ast.AST):
        out.append(type(value).__name__ + "(")
        for field, item in ast.iter_fields(value):
            if item is not None and item != []:
                out.append(field + "=")
                _canonical(item, out)
                out.append(",")
        out.append(")")
    elif isinstance(value, list):
        out.append("[")
        for item in value:
            if not _is_bare_string(item):
                _canonical(item, out)
                out.append(",")
        out.append("]")
    else:
        out.append(repr(value))


def _parse(module: _Module) -> ast.Module | None:
    try:
        return ast.parse(module.path.read_bytes(), filename=str(module.path))
    except (OSError, SyntaxError, ValueError):
        return None


def _tree_digest(tree: ast.Module | None) -> str | None:
    if tree is None:
        return None
    text: list[str] = []
    _canonical(tree, text)
    return hashlib.sha256("".join(text).encode()).hexdigest()


def _imported_names(tree: ast.Module, module: _Module) -> Iterator[str]:
    """Every module name an import statement of ``tree`` may load (``from a import b``: ``a``
    and ``a.b``, which is a module or not)."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                package = module.name if module.is_package else module.name.rpartition(".")[0]
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1])
                source = f"{base}.{node.module}" if node.module else base
            else:
                source = node.module or ""
            yield source
            yield from (f"{source}.{alias.name}" for alias in node.names if alias.name != "*")


def _parents(name: str) -> Iterator[str]:
    parts = name.split(".")
    yield from (".".join(parts[:i]) for i in range(1, len(parts)))


@dataclass(frozen=True)
class _Parsed:
    module: _Module
    digest: str | None
    imports: tuple[str, ...]


def _read(name: str, memo: dict[str, _Parsed | None]) -> _Parsed | None:
    """The module ``name`` located, hashed and its imports listed (once per ``memo``)."""
    if name not in memo:
        module = _locate(name)
        tree = _parse(module) if module is not None else None
        memo[name] = (
            None
            if module is None
            else _Parsed(
                module,
                _tree_digest(tree),
                tuple(dict.fromkeys(_imported_names(tree, module))) if tree is not None else (),
            )
        )
    return memo[name]


def module_digests(
    entries: Iterable[str], memo: dict[str, _Parsed | None] | None = None
) -> dict[str, str | None]:
    """Digest of each module the modules ``entries`` import, transitively, by shown path.

    Imports are followed into :data:`WORLD_PACKAGE` and the top-level packages of the
    entries; the ``__init__`` of each package above a module reached is included (it runs
    when the module is imported) without following its own imports, which re-export. An
    entry whose source cannot be found is kept as its name with None. ``memo`` keeps the
    modules read, for another call on the same code.
    """
    entries = list(entries)
    memo = {} if memo is None else memo
    followed = {WORLD_PACKAGE} | {name.split(".")[0] for name in entries}
    digests: dict[str, str | None] = {}
    seen: set[tuple[str, bool]] = set()
    pending = [(name, True) for name in entries]
    while pending:
        name, follow = pending.pop()
        if (name, follow) in seen or (name, True) in seen:
            continue
        seen.add((name, follow))
        parsed = _read(name, memo)
        if parsed is None:
            if name in entries:
                digests[name] = None
            continue
        if follow:
            pending += [(imported, True) for imported in parsed.imports if imported.split(".")[0] in followed]
        pending += [(parent, False) for parent in _parents(name)]
        digests[parsed.module.shown] = parsed.digest
    return dict(sorted(digests.items()))


def _combined(digests: Mapping[str, str | None]) -> str:
    digest = hashlib.sha256()
    for shown, value in sorted(digests.items()):
        digest.update(f"{shown}\0{value or '-'}\n".encode())
    return digest.hexdigest()


def source_digest(module_name: str, names: Sequence[str] | None = None) -> str | None:
    """Digest of the code of ``module_name`` and every module it imports (see :func:`module_digests`).

    ``names`` limits a package to those of its modules. None when the sources cannot be found.
    """
    entries = [f"{module_name}.{n.removesuffix('.py')}" for n in names] if names else [module_name]
    digests = module_digests(entries)
    if all(value is None for value in digests.values()):
        return None
    return _combined(digests)


def _env_entries(env: str) -> list[str]:
    return [env.partition(":")[0], *LOOP_MODULES]


def _agent_entries(agent: Agent) -> list[str]:
    module = (agent.spec or "").partition(":")[0]
    return [*agent.info.sources, *([module] if module and module not in agent.info.sources else [])]


def env_code_digest(env: str) -> str:
    """Digest of the code of the env class ``env`` (``"module:attribute"``) and of the episode
    loop, with every module they import."""
    return _combined(module_digests(_env_entries(env)))


def file_sha256(path: Path) -> str:
    """sha256 of a file's bytes."""
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def code_digests(agent: Agent, env: str) -> dict[str, Any]:
    """The ``code`` entry of a run's fingerprint.

    ``scheme`` (:data:`DIGEST_SCHEME`), ``env`` and ``agent`` (one digest each: the env's
    module with the episode loop; the agent's
    :attr:`~toolreach_env.benchmark.agents.AgentInfo.sources` with its factory's module;
    each with every module they import) and ``modules`` (the digest of each of those
    modules by path, so that a change can be named).
    """
    memo: dict[str, _Parsed | None] = {}
    env_modules = module_digests(_env_entries(env), memo)
    agent_modules = module_digests(_agent_entries(agent), memo)
    return {
        "scheme": DIGEST_SCHEME,
        "env": _combined(env_modules),
        "agent": _combined(agent_modules),
        "modules": dict(sorted({**env_modules, **agent_modules}.items())),
    }


def changed_code(stored: Mapping[str, Any], current: Mapping[str, Any]) -> list[str] | None:
    """What differs between two ``code`` entries: the paths of the modules that changed (were
    added or removed), else ``"the env's code"`` / ``"the agent's code"``.

    None if ``stored`` was made by another digest scheme (an older toolreach): then the two
    cannot be compared.
    """
    if not isinstance(stored, Mapping) or stored.get("scheme") != current.get("scheme"):
        return None
    old, new = stored.get("modules") or {}, current.get("modules") or {}
    files = sorted(path for path in set(old) | set(new) if old.get(path) != new.get(path))
    if files:
        return files
    names = {"env": "the env's code", "agent": "the agent's code"}
    return [names[key] for key in names if stored.get(key) != current.get(key)]

"""The layout is the architecture: arrows point down (world <- benchmark <- agents), no cycles.

Read from the sources with ``ast`` (nothing is imported), so a lazy import inside a function
counts as much as one at the top of a module, and so does a module named in a string.
"""

from __future__ import annotations

import ast
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("toolreach_env", "aif_agent", "baselines")
AGENT_PACKAGES = ("aif_agent", "baselines")
COMPAT_ALIASES = {"toolreach_env.cli"}
"""Kept for ``python -m toolreach_env.cli``; it belongs to the benchmark layer."""


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for package in PACKAGES for p in sorted((ROOT / package).rglob("*.py"))}


MODULES = _modules()


def _layer(module: str) -> str:
    if module.startswith("toolreach_env.benchmark") or module in COMPAT_ALIASES:
        return "benchmark"
    if module.split(".")[0] == "toolreach_env":
        return "world"
    return "agents"


def _imports(module: str, path: Path) -> set[str]:
    """Every project module ``module`` imports, anywhere in its source (relative ones resolved)."""
    tree = ast.parse(path.read_text())
    is_package = path.name == "__init__.py"
    found: set[str] = set()
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                base = base[: len(base) - node.level + (1 if is_package else 0)]
                prefix = ".".join(base + ([node.module] if node.module else []))
            else:
                prefix = node.module or ""
            names = [prefix] + [f"{prefix}.{alias.name}" for alias in node.names]
        for name in names:
            # the longest project module the name refers to (``pkg.mod.attr`` -> ``pkg.mod``)
            while name and name not in MODULES:
                name = name.rpartition(".")[0]
            if name and name != module:
                found.add(name)
    return found


GRAPH = {module: _imports(module, path) for module, path in MODULES.items()}


def _strings(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text())
    docstrings = {
        id(node.body[0].value)
        for node in ast.walk(tree)
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef)
        and node.body
        and isinstance(node.body[0], ast.Expr)
        and isinstance(node.body[0].value, ast.Constant)
    }
    return [
        (node.lineno, node.value)
        for node in ast.walk(tree)
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings
    ]


def test_the_source_tree_holds_the_three_layers():
    layers = {_layer(m) for m in MODULES}
    assert layers == {"world", "benchmark", "agents"}
    assert "toolreach_env.benchmark.runner" in MODULES and "aif_agent" in MODULES


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_module_imports_upward(module):
    order = {"world": 0, "benchmark": 1, "agents": 2}
    upward = sorted(target for target in GRAPH[module] if order[_layer(target)] > order[_layer(module)])
    assert not upward, f"{module} ({_layer(module)}) imports {upward} from a layer above it"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_agents_do_not_import_each_other(module):
    if _layer(module) != "agents":
        return
    own = module.split(".")[0]
    others = sorted(t for t in GRAPH[module] if _layer(t) == "agents" and t.split(".")[0] != own)
    assert not others, f"{module} imports another agent package: {others}"


@pytest.mark.parametrize("module", sorted(m for m in MODULES if _layer(m) != "agents"))
def test_world_and_benchmark_name_no_agent_module(module):
    named = [
        (line, text)
        for line, text in _strings(MODULES[module])
        if any(text == p or text.startswith((p + ".", p + ":")) for p in AGENT_PACKAGES)
    ]
    assert not named, f"{module} names agent code in strings: {named}"


def test_there_is_no_import_cycle():
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []

    def visit(node: str) -> None:  # Tarjan's strongly connected components
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for target in GRAPH[node]:
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            # a package importing its own submodules (re-exports) is not a cycle of concepts
            if len(component) > 1 and not _only_package_reexports(component):
                cycles.append(sorted(component))

    for node in sorted(GRAPH):
        if node not in index:
            visit(node)
    assert not cycles, f"import cycles: {cycles}"


def _only_package_reexports(component: list[str]) -> bool:
    """True if every edge inside ``component`` that closes a loop starts at a package ``__init__``."""
    members = set(component)
    inner = {m: {t for t in GRAPH[m] if t in members} for m in members}
    packages = {m for m in members if MODULES[m].name == "__init__.py"}
    trimmed = {m: (set() if m in packages else targets) for m, targets in inner.items()}
    seen: set[str] = set()

    def cyclic(node: str, path: set[str]) -> bool:
        if node in path:
            return True
        if node in seen:
            return False
        seen.add(node)
        return any(cyclic(t, path | {node}) for t in trimmed[node])

    return not any(cyclic(m, set()) for m in members)


def test_the_world_imports_without_the_benchmark_or_any_agent():
    code = (
        "import sys, gymnasium as gym, toolreach_env;"
        "gym.make('toolreach/ToolReach-v0').close();"
        "bad = sorted(m for m in sys.modules if m.startswith(('toolreach_env.benchmark', 'aif_agent', 'baselines')));"
        "print(bad); assert not bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, capture_output=True)


def test_a_package_registers_its_agent_the_way_the_built_in_ones_do(tmp_path):
    """An installed distribution with a ``toolreach.agents`` entry point is listed and runs."""
    (tmp_path / "my_agents.py").write_text(
        textwrap.dedent(
            """
            import numpy as np

            class Still:
                obs_mode = "dict"

                def __init__(self, batch_size):
                    self.batch_size = batch_size

                def reset(self, obs):
                    pass

                def act(self, obs):
                    return np.zeros((self.batch_size, 4), dtype=np.float32)

            def make_policy(batch_size, env_kwargs, **options):
                return Still(batch_size)
            """
        )
    )
    info = tmp_path / "my_agents-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: my-agents\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[toolreach.agents]\nstill = my_agents:make_policy\n")
    env = {"PYTHONPATH": str(tmp_path), "SDL_VIDEODRIVER": "dummy", "PATH": "/usr/bin:/bin"}
    listed = subprocess.run(
        [sys.executable, "-m", "toolreach_env.cli", "agents"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
    )
    assert listed.returncode == 0, listed.stderr
    assert any(
        line.split()[:3] == ["still", "my_agents:make_policy", "available"]
        for line in listed.stdout.splitlines()
    )
    evaluated = subprocess.run(
        [sys.executable, "-m", "toolreach_env.cli", "evaluate", "--agent", "still", "--conditions", "static",
         "--trials", "1", "--steps", "20", "--workers", "1", "--no-progress", "--out", str(tmp_path / "run")],
        cwd=tmp_path, env=env, capture_output=True, text=True,
    )  # fmt: skip
    assert evaluated.returncode == 0, evaluated.stderr
    assert (tmp_path / "run" / "trials.jsonl").read_text().count("\n") == 1


MAX_FUNCTION_LINES = 60
"""A function of the three packages fits on a screen: longer ones are split by meaning."""


def test_every_function_of_the_packages_fits_on_a_screen():
    long = []
    for module, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                lines = (node.end_lineno or node.lineno) - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    long.append(f"{module}.{node.name} ({lines} lines, line {node.lineno})")
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines: {long}"

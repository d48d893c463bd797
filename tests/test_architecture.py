"""The package's arrows point one way (README "Layout"): each folder imports only
from the floors below it, and the env front ends import nothing from each other."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "fs_lap_env"
# bottom to top; top-level modules (_openmp, errors, scoring, tracks data …) sit on the floor given here
FLOORS = ["_gymnasium", "_openmp", "errors", "models", "solvers", "scoring", "report", "sim", "envs", "rl",
          "cli"]
FRONT_ENDS = {"lap", "vector", "sb3", "endurance"}


def _imports(path: Path) -> list[str]:
    """Every ``fs_lap_env.…`` module a file imports (absolute or relative), anywhere in it."""
    tree = ast.parse(path.read_text())
    rel = path.relative_to(PACKAGE).with_suffix("").parts
    out: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names if a.name.startswith("fs_lap_env")]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = ["fs_lap_env", *rel[: len(rel) - node.level]]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            if name.startswith("fs_lap_env"):
                out.append(name)
                out += [f"{name}.{a.name}" for a in node.names]
    return out


def _floor(module: str) -> int | None:
    parts = module.split(".")
    if len(parts) < 2 or parts[1] not in FLOORS:
        return None
    return FLOORS.index(parts[1])


MODULES = sorted(p for p in PACKAGE.rglob("*.py") if p.name != "__init__.py" or p.parent != PACKAGE)


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_point_down(path: Path):
    own = _floor("fs_lap_env." + ".".join(path.relative_to(PACKAGE).with_suffix("").parts))
    if own is None:
        pytest.skip("not on a floor")
    upward = sorted({m for m in _imports(path) if (f := _floor(m)) is not None and f > own})
    assert not upward, f"{path.relative_to(PACKAGE)} imports from a floor above it: {upward}"


def test_env_front_ends_import_nothing_from_each_other():
    for name in FRONT_ENDS:
        path = PACKAGE / "envs" / f"{name}.py"
        others = {f"fs_lap_env.envs.{o}" for o in FRONT_ENDS - {name}}
        hits = sorted({m for m in _imports(path) if any(m == o or m.startswith(o + ".") for o in others)})
        assert not hits, f"envs/{name}.py imports another front end: {hits}"


def test_the_floors_are_the_folders():
    """Every sub-package is on a floor (a new folder must be placed, not slip past this test)."""
    folders = {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    assert folders <= set(FLOORS), folders - set(FLOORS)


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE).with_suffix("").parts
    return ".".join(("fs_lap_env",) + (parts[:-1] if parts[-1] == "__init__" else parts))


def _import_graph() -> dict[str, set[str]]:
    """Each module of the package and the package modules it imports, anywhere in it (function-level
    imports included), each import resolved to the module that holds the name."""
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        deps = set()
        for imported in _imports(path):
            while imported and imported not in modules:
                imported = imported.rpartition(".")[0]
            if imported and imported not in (name, "fs_lap_env"):
                deps.add(imported)
        graph[name] = deps
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected groups of more than one module (Tarjan): each an import cycle."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                found.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_no_import_cycles_not_even_through_function_level_imports():
    """No module imports itself back through any chain (an import inside a function counts: it hides
    a cycle, it does not remove it); rl/ in particular (rl.config sits below training and endurance)."""
    graph = _import_graph()
    assert "fs_lap_env.rl.config" in graph
    assert not _cycles(graph), _cycles(graph)
    rl = {m: {d for d in deps if d.startswith("fs_lap_env.rl.")} for m, deps in graph.items()
          if m.startswith("fs_lap_env.rl.")}
    assert "fs_lap_env.rl.training" not in rl["fs_lap_env.rl.endurance"]
    assert "fs_lap_env.rl.training" not in rl["fs_lap_env.rl.config"]


def test_the_cycle_finder_finds_a_function_level_cycle():
    assert _cycles({"a": {"b"}, "b": {"a"}, "c": {"a"}}) == [["a", "b"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_importing_the_package_leaves_the_environment_unchanged():
    """``import fs_lap_env`` (and its env front ends) sets, changes and removes nothing in
    ``os.environ``: the user's environment, and every child process's, stays theirs."""
    import os
    import subprocess
    import sys

    code = """
import os, sys
before = dict(os.environ)
import fs_lap_env
import fs_lap_env.envs.lap, fs_lap_env.envs.vector, fs_lap_env.envs.sb3, fs_lap_env.envs.endurance
import fs_lap_env.rl.config, fs_lap_env.cli.main
after = dict(os.environ)
changed = sorted(k for k in set(before) | set(after) if before.get(k) != after.get(k))
print(changed)
"""
    env = {k: v for k, v in os.environ.items()
           if k not in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT", "PYGAME_HIDE_SUPPORT_PROMPT")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]", out.stdout

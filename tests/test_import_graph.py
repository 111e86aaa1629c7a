"""The installed packages import cleanly, one by one, and their import graph has no cycle.

The graph is read with :mod:`ast` from every module of the packages: an edge per import executed when the
module loads (module level, ``try`` / ``if`` bodies included; ``if TYPE_CHECKING:`` and ``if __name__ == "__main__":``
blocks and imports inside functions left out). A cycle between modules, or between the subpackages that hold them (e.g.
``classic.gps`` <-> ``classic.localization``), fails with the cycle spelled out.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("classic", "wheelenv", "policies", "train", "deploy", "wheelnav")


def module_files() -> dict[str, Path]:
    """Dotted module name -> file, for every module of :data:`PACKAGES`."""
    mods = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join(parts)] = path
    return mods


def _load_time_imports(body: list[ast.stmt]):
    """The import statements of a body that run when it runs (not in functions, classes' methods, or
    ``if TYPE_CHECKING:``)."""
    for node in body:
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif isinstance(node, ast.If):
            test = ast.unparse(node.test)
            if "TYPE_CHECKING" not in test and "__name__" not in test:  # not a script's entry point
                yield from _load_time_imports(node.body)
            yield from _load_time_imports(node.orelse)
        elif isinstance(node, ast.Try):
            for block in (node.body, node.orelse, node.finalbody, *[h.body for h in node.handlers]):
                yield from _load_time_imports(block)
        elif isinstance(node, ast.ClassDef):
            yield from _load_time_imports(node.body)


def import_graph(mods: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the project modules it imports at load time."""
    graph: dict[str, set[str]] = {}
    for name, path in mods.items():
        is_pkg = path.name == "__init__.py"
        here = name.split(".") if is_pkg else name.split(".")[:-1]
        targets: set[str] = set()
        for node in _load_time_imports(ast.parse(path.read_text(encoding="utf-8")).body):
            if isinstance(node, ast.Import):
                candidates = [a.name for a in node.names]
            else:
                base = node.module or ""
                if node.level:
                    base = ".".join(here[: len(here) - node.level + 1] + ([base] if base else []))
                candidates = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
            for cand in candidates:
                while cand and cand not in mods:  # `import a.b.c` of a non-module name: its module
                    cand = cand.rpartition(".")[0]
                if cand and cand != name:
                    targets.add(cand)
        graph[name] = targets
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as a list of nodes (first repeated last), or None (iterative DFS)."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    for root in sorted(graph):
        if state.get(root):
            continue
        stack = [(root, iter(sorted(graph[root])))]
        path = [root]
        state[root] = 1
        while stack:
            node, children = stack[-1]
            child = next(children, None)
            if child is None:
                stack.pop()
                path.pop()
                state[node] = 2
            elif state.get(child) == 1:
                return [*path[path.index(child) :], child]
            elif not state.get(child):
                state[child] = 1
                path.append(child)
                stack.append((child, iter(sorted(graph.get(child, ())))))
    return None


def subpackage_of(module: str, mods: dict[str, Path]) -> str:
    """The package that holds ``module`` (itself when it is a package)."""
    return module if mods[module].name == "__init__.py" else module.rpartition(".")[0]


def test_find_cycle_finds_a_planted_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


def test_the_graph_sees_from_imports():
    mods = module_files()
    graph = import_graph(mods)
    assert "classic.types" in graph["classic.localization.base"]  # from classic.types import ...
    assert "classic.gps.bias" in graph["classic.localization.base"]


def test_no_import_cycle_between_modules():
    graph = import_graph(module_files())
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_no_import_cycle_between_subpackages():
    mods = module_files()
    graph: dict[str, set[str]] = {}
    for mod, targets in import_graph(mods).items():
        pkg = subpackage_of(mod, mods)
        graph.setdefault(pkg, set()).update(
            t for t in (subpackage_of(t, mods) for t in targets) if t != pkg and not pkg.startswith(t + ".")
        )
    cycle = find_cycle(graph)
    assert cycle is None, "package import cycle: " + " -> ".join(cycle)


@pytest.mark.parametrize("module", sorted(m for m in module_files() if not m.endswith("__main__")))
def test_every_module_imports(module):
    """Each module imports on its own (``__main__`` modules run a program, so they are left out)."""
    importlib.import_module(module)

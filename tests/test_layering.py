"""The package's import graph: no cycles, and dependencies that point down the layers.

Read from the source with :mod:`ast` (imports inside functions count: a lazy import is
still a dependency). ``if TYPE_CHECKING:`` imports are exempt from the layers (an
annotation may name a higher layer's type) but may not close a cycle. A name imported from a
package is followed to the module its ``__init__`` re-exports it from, so a cycle that
only runs through a package's re-export is not one.
"""

from __future__ import annotations

import ast
from functools import cache
from pathlib import Path

import pytest

import flatfloor

ROOT = Path(flatfloor.__file__).parent

LAYERS = {
    "core": 0, "model": 1, "sim": 2, "control": 3, "estimation": 3, "planning": 3, "system": 4, "io": 5,
    "experiments": 6, "ros": 6, "viz": 6, "identification": 6, "cli": 7,
}
"""Rank of each subpackage: a module may import its own rank and below."""

ROOT_MODULES = {"flatfloor": 1, "flatfloor.__main__": 7}
"""The root package is the public facade: it imports core and model eagerly and the rest
lazily through :mod:`importlib` (not an import statement), so it sits with model; io and
above import what it defines itself (``__version__``). ``python -m flatfloor`` is the
command line."""

KNOWN_CYCLES: set[frozenset[str]] = set()
"""Cycles accepted for now, each with the reason (none)."""

KNOWN_UPWARD: dict[tuple[str, str], str] = {}
"""Upward imports accepted for now: (importer, imported) -> the reason (none)."""


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def is_package(name: str) -> bool:
    return MODULES.get(name, Path()).name == "__init__.py"


def _type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST, module: str, *, type_checking: bool = False) -> list[tuple[str, str | None, int]]:
    """``(module imported, name or None, line)`` of every import statement outside
    ``if TYPE_CHECKING:`` blocks (inside them too with ``type_checking``), relative
    imports resolved."""
    out = []
    package = module if is_package(module) else module.rpartition(".")[0]

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _type_checking(child) and not type_checking:
                for sub in child.orelse:
                    visit_stmt(sub)
                continue
            visit_stmt(child)

    def visit_stmt(node: ast.AST) -> None:
        if isinstance(node, ast.Import):
            out.extend((alias.name, None, node.lineno) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[: len(anchor) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            out.extend((base, alias.name, node.lineno) for alias in node.names)
        visit(node)

    visit(tree)
    return out


@cache
def _tree(module: str) -> ast.Module:
    return ast.parse(MODULES[module].read_text(), str(MODULES[module]))


@cache
def _reexport(package: str, name: str) -> str:
    """The module that defines ``name`` as the package ``package`` exposes it (a
    package that imports its names on first use, through a module ``__getattr__``,
    says where from under ``if TYPE_CHECKING:``)."""
    for source, imported, _ in _imports(_tree(package), package, type_checking=True):
        if imported == name and source in MODULES and source != package:
            if is_package(source):
                return _reexport(source, name) if (source + "." + name) not in MODULES else source + "." + name
            return source
    return package


def dependencies(module: str, *, type_checking: bool = False) -> dict[str, int]:
    """flatfloor modules ``module`` imports (re-exports followed) -> first line; with
    ``type_checking`` the ``if TYPE_CHECKING:`` imports too."""
    deps: dict[str, int] = {}
    for source, name, line in _imports(_tree(module), module, type_checking=type_checking):
        if not (source == "flatfloor" or source.startswith("flatfloor.")):
            continue
        if name is not None and f"{source}.{name}" in MODULES:
            target = f"{source}.{name}"
        elif source in MODULES:
            target = _reexport(source, name) if (name is not None and is_package(source)) else source
        else:
            raise AssertionError(f"{module}:{line} imports {source}, which is not a module of flatfloor")
        if target != module:
            deps.setdefault(target, line)
    return deps


GRAPH = {m: dependencies(m) for m in MODULES}
TYPED_GRAPH = {m: dependencies(m, type_checking=True) for m in MODULES}
"""The graph with the annotation-only imports as well: they may point up the layers
(an interface annotated with a higher layer's type), but not close a cycle."""


def rank(module: str) -> int:
    if module in ROOT_MODULES:
        return ROOT_MODULES[module]
    return LAYERS[module.split(".")[1]]


def find_cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, {}):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return out


def test_every_subpackage_has_a_layer():
    assert {m.split(".")[1] for m in MODULES if m not in ROOT_MODULES} == set(LAYERS)


def test_the_import_graph_has_no_cycles():
    cycles = [c for c in find_cycles(GRAPH) if frozenset(c) not in KNOWN_CYCLES]
    described = ["  " + " <-> ".join(c) + ": " + "; ".join(
        f"{a}:{GRAPH[a][b]} imports {b}" for a in c for b in GRAPH[a] if b in c) for c in cycles]
    assert not cycles, "import cycles:\n" + "\n".join(described)


def test_annotation_only_imports_close_no_cycle_either():
    cycles = [c for c in find_cycles(TYPED_GRAPH) if frozenset(c) not in KNOWN_CYCLES]
    described = ["  " + " <-> ".join(c) + ": " + "; ".join(
        f"{a}:{TYPED_GRAPH[a][b]} imports {b}" for a in c for b in TYPED_GRAPH[a] if b in c) for c in cycles]
    assert not cycles, "import cycles through if TYPE_CHECKING: imports:\n" + "\n".join(described)


def test_no_layer_imports_a_higher_one():
    upward = [f"  {m} (line {line}) imports {dep}: {m.split('.')[1] if m not in ROOT_MODULES else m} is below "
              f"{dep.split('.')[1] if dep not in ROOT_MODULES else dep}"
              for m, deps in GRAPH.items() for dep, line in deps.items()
              if rank(dep) > rank(m) and (m, dep) not in KNOWN_UPWARD]
    assert not upward, "imports against the layers:\n" + "\n".join(upward)


# ----------------------------------------------------------------- the checker itself

def test_the_cycle_finder_finds_a_cycle_and_nothing_in_a_chain():
    assert find_cycles({"a": {"b": 1}, "b": {"c": 1}, "c": {"a": 1}, "d": {"a": 1}}) == [["a", "b", "c"]]
    assert find_cycles({"a": {"b": 1}, "b": {"c": 1}, "c": {}}) == []


def test_lazy_imports_count_and_type_checking_imports_do_not():
    tree = ast.parse(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from flatfloor.cli import main\n"
        "def f():\n    from flatfloor.viz.figures import plot_run\n    import flatfloor.ros.bag\n"
    )
    found = [(source, name) for source, name, _ in _imports(tree, "flatfloor.core.x")]
    assert ("flatfloor.viz.figures", "plot_run") in found and ("flatfloor.ros.bag", None) in found
    assert all(source != "flatfloor.cli" for source, _ in found)


def test_a_name_from_a_package_is_followed_to_the_module_that_defines_it():
    assert _reexport("flatfloor.experiments", "run_experiment") == "flatfloor.experiments.run"


@pytest.mark.parametrize("module", ["flatfloor.core.errors", "flatfloor.model.kernels"])
def test_the_bottom_layers_import_nothing_above_them(module):
    assert all(rank(dep) <= rank(module) for dep in GRAPH[module])

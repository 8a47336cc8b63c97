"""Compiled kernels whose disk cache is keyed on every source they depend on.

Numba's ``cache=True`` keys a cached kernel on its own file only, so a kernel that
inlines a function or a constant from another module (``rk4_step`` from
``model/kernels.py``, ``NX`` from ``core/signals.py``) would survive an edit of that
module and run stale code. :func:`njit` compiles with ``cache=True`` through a cache
locator whose source stamp hashes the kernel's file *and* every flatfloor module it
imports, transitively (lazy imports included, ``if TYPE_CHECKING:`` ones not): edit any of them and the kernel is
recompiled on next use, in place (the caches stay in the package's ``__pycache__``, or
in numba's user-wide cache directory when that is not writable, or under
``NUMBA_CACHE_DIR`` when it is set). Only functions defined in flatfloor's own files
use this locator; other libraries' kernels are untouched.
"""

from __future__ import annotations

import ast
import functools
import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
from numba.core import caching

__all__ = ["njit", "dependency_files", "prepare", "source_stamp", "warm_up"]

PACKAGE_DIR = Path(__file__).resolve().parent.parent
"""The flatfloor package directory (module ``flatfloor.a.b`` is ``a/b.py`` or ``a/b/__init__.py`` in it)."""

def _module_file(name: str) -> Path | None:
    """The source file of flatfloor module ``name`` (dotted), None if there is none."""
    parts = name.split(".")[1:]
    base = PACKAGE_DIR.joinpath(*parts)
    for candidate in (base.with_suffix(".py") if parts else None, base / "__init__.py"):
        if candidate is not None and candidate.is_file():
            return candidate
    return None


def _type_checking(node: ast.AST) -> bool:
    test = getattr(node, "test", None)
    return isinstance(node, ast.If) and (
        (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING")
        or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"))


@functools.cache
def _imports(path: Path) -> frozenset[str]:
    """The flatfloor modules ``path`` imports, lazy imports included and ``if
    TYPE_CHECKING:`` ones not (``from flatfloor.x import y`` counts ``flatfloor.x`` and,
    when it is a module, ``flatfloor.x.y``). Parsed once per file (kernels' closures
    share most files); only statements are walked, as an import is one."""
    found: set[str] = set()
    todo: list[ast.AST] = [ast.parse(path.read_text(encoding="utf-8"))]
    while todo:
        node = todo.pop()
        if _type_checking(node):
            todo.extend(getattr(node, "orelse", []))
            continue
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.split(".")[0] == "flatfloor")
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").split(".")[0] == "flatfloor":
            module = node.module or "flatfloor"
            found.add(module)
            found.update(f"{module}.{a.name}" for a in node.names if _module_file(f"{module}.{a.name}") is not None)
        for _, value in ast.iter_fields(node):  # bodies, else/finally blocks, handlers, match cases
            if isinstance(value, list):
                todo.extend(v for v in value if isinstance(v, _BLOCKS))
    return frozenset(found)


_BLOCKS = (ast.stmt, ast.excepthandler, ast.match_case)
"""Nodes that hold statements (an import can only be one)."""


@functools.cache
def dependency_files(path: str) -> tuple[Path, ...]:
    """``path`` and every flatfloor source file it imports, transitively, sorted."""
    seen: set[Path] = set()
    todo = [Path(path).resolve()]
    while todo:
        file = todo.pop()
        if file in seen:
            continue
        seen.add(file)
        for module in _imports(file):
            dep = _module_file(module)
            if dep is not None and dep not in seen:
                todo.append(dep)
    return tuple(sorted(seen))


@functools.cache
def source_stamp(path: str) -> str:
    """SHA-256 over the contents of :func:`dependency_files` of ``path`` (with their
    paths relative to the package): what a cached kernel of ``path`` is valid for."""
    digest = hashlib.sha256()
    for file in dependency_files(path):
        digest.update(str(file.relative_to(PACKAGE_DIR)).encode())
        digest.update(b"\0")
        digest.update(file.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()


def _ours(py_file: str) -> bool:
    try:
        Path(py_file).resolve().relative_to(PACKAGE_DIR)
    except (ValueError, OSError):
        return False
    return True


def _keyed_on_dependencies(base: type) -> type:
    """A numba cache locator like ``base`` for flatfloor's files only, stamped by
    :func:`source_stamp` instead of the kernel's own file."""

    class Locator(base):
        def get_source_stamp(self) -> Any:
            return ("flatfloor-dependencies", source_stamp(self._py_file))

        @classmethod
        def from_function(cls, py_func: Callable, py_file: str) -> Any:
            if not _ours(py_file):
                return None
            return super().from_function(py_func, py_file)

    Locator.__name__ = Locator.__qualname__ = f"Flatfloor{base.__name__.lstrip('_')}"
    return Locator


def _base_locators() -> list[type]:
    names = (("UserProvidedCacheLocator", "_UserProvidedCacheLocator"), ("InTreeCacheLocator", "_InTreeCacheLocator"),
             ("UserWideCacheLocator", "_UserWideCacheLocator"))
    return [next(getattr(caching, n) for n in pair if hasattr(caching, n)) for pair in names]


LOCATORS: tuple[type, ...] = tuple(_keyed_on_dependencies(base) for base in _base_locators())
"""The locators flatfloor's kernels are cached with, in numba's order of preference."""


def _install() -> None:
    impl = vars(caching).get("CacheImpl") or vars(caching)["_CacheImpl"]  # the older name
    classes = impl._locator_classes
    if not any(cls in classes for cls in LOCATORS):
        classes[0:0] = list(LOCATORS)


def njit(func: Callable | None = None, **options: Any) -> Any:
    """``numba.njit(cache=True, **options)`` with the cache keyed on the kernel's
    dependencies (module docstring). Use as ``@njit`` or ``njit(f)``."""
    _install()
    if func is None:
        return lambda f: numba.njit(cache=True, **options)(f)
    return numba.njit(cache=True, **options)(func)


def _ready(x: float) -> float:  # pragma: no cover - compiled
    return x + 1.0


_ready_kernel: Any = None

_WARM_UPS: dict[str, Callable[[], object]] = {}
"""Registered by :func:`warm_up`, by qualified name; run by :func:`prepare`."""
_WARMED: set[str] = set()


def warm_up(load: Callable[[], object]) -> Callable[[], object]:
    """Register ``load`` (use as a decorator): a call of a module's kernels on empty
    inputs of the types a run passes, which loads them from the disk cache (tens of
    milliseconds a kernel) and does nothing else. :func:`prepare` runs every warm-up
    registered by then, i.e. those of the modules imported so far, so that a process
    waiting for something else loads the kernels it will need in the meantime."""
    _WARM_UPS[f"{load.__module__}.{load.__qualname__}"] = load
    return load


def prepare() -> None:
    """Set numba's compiler up now (its typing and target registries, ~0.3 s CPU, which
    the first kernel a process loads pays for otherwise), through a trivial cached
    kernel, then run the kernel warm-ups registered so far (:func:`warm_up`, each once
    per process): for a process that waits for something else in the meantime
    (``flatfloor run`` while its output worker plans). Idempotent."""
    global _ready_kernel
    if _ready_kernel is None:
        _ready_kernel = njit(_ready)
    _ready_kernel(0.0)
    for name, load in list(_WARM_UPS.items()):
        if name not in _WARMED:
            load()
            _WARMED.add(name)

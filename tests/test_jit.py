"""The numba kernel cache is keyed on every source a kernel depends on (flatfloor.core.jit)."""

from __future__ import annotations

import importlib
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from flatfloor.core import jit

KERNEL_MODULES = ("flatfloor.model.kernels", "flatfloor.model.floor", "flatfloor.sim.actuators", "flatfloor.sim.plant",
                  "flatfloor.estimation.kalman", "flatfloor.control.wrench_sigma_delta")


def _write(root: Path, files: dict[str, str]) -> None:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))


def test_the_stamp_follows_the_imports_transitively_and_nothing_else(tmp_path, monkeypatch):
    pkg = tmp_path / "flatfloor"
    _write(pkg, {
        "__init__.py": "",
        "a.py": "from flatfloor.b import helper\n",
        "b.py": "from typing import TYPE_CHECKING\nfrom flatfloor import c\nif TYPE_CHECKING:\n    import flatfloor.d\n",
        "c.py": "VALUE = 1\ndef lazy():\n    try:\n        pass\n    except ImportError:\n        with open(0):\n"
                "            import flatfloor.f\n",
        "d.py": "",
        "e.py": "",
        "f.py": "",
    })
    monkeypatch.setattr(jit, "PACKAGE_DIR", pkg)
    for fn in (jit._imports, jit.dependency_files, jit.source_stamp):
        fn.cache_clear()
    monkeypatch.setattr(jit, "source_stamp", jit.source_stamp.__wrapped__)  # no memo: files change below
    a = str(pkg / "a.py")
    assert [p.name for p in jit.dependency_files(a)] == ["__init__.py", "a.py", "b.py", "c.py", "f.py"]
    before = jit.source_stamp(a)
    (pkg / "e.py").write_text("X = 2\n")  # not imported
    (pkg / "d.py").write_text("X = 2\n")  # imported for type checking only
    assert jit.source_stamp(a) == before
    (pkg / "c.py").write_text("VALUE = 2\n")  # two imports away
    assert jit.source_stamp(a) != before
    jit.dependency_files.cache_clear()
    jit._imports.cache_clear()


def test_every_cached_kernel_of_the_package_uses_the_dependency_keyed_locator():
    import numba.core.registry

    found = 0
    for name in KERNEL_MODULES:
        module = importlib.import_module(name)
        for value in vars(module).values():
            if isinstance(value, numba.core.registry.CPUDispatcher) and value.__module__ == name:
                locator = value._cache._impl._locator
                assert type(locator) in jit.LOCATORS, (name, value.__name__, type(locator))
                found += 1
    assert found >= 15
    sources = [p for p in jit.PACKAGE_DIR.rglob("*.py") if p.name != "jit.py"]
    assert not [p for p in sources if "cache=True" in p.read_text()], "use flatfloor.core.jit.njit for cached kernels"


KERNEL = """\
from flatfloor.core.jit import njit
from flatfloor.consts import VALUE


@njit
def value():
    return VALUE
"""

RUN = """\
import json
from flatfloor.kern import value
print(json.dumps({"value": value(), "hits": sum(value.stats.cache_hits.values()),
                  "misses": sum(value.stats.cache_misses.values())}))
"""


@pytest.mark.skipif(not hasattr(os, "fork"), reason="posix")
def test_an_edited_dependency_recompiles_a_cached_kernel_instead_of_running_it_stale(tmp_path):
    # a throw-away package with flatfloor's jit module, a constant and a kernel that inlines
    # it: numba's own cache=True would keep returning the old constant after the edit
    pkg = tmp_path / "flatfloor"
    (pkg / "core").mkdir(parents=True)
    shutil.copy(jit.__file__, pkg / "core" / "jit.py")
    _write(pkg, {"__init__.py": "", "core/__init__.py": "", "consts.py": "VALUE = 1\n", "kern.py": KERNEL})
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    env.pop("NUMBA_CACHE_DIR", None)

    def run() -> dict:
        import json

        done = subprocess.run([sys.executable, "-c", RUN], env=env, capture_output=True, text=True, timeout=120,
                              cwd=tmp_path)
        assert done.returncode == 0, done.stderr
        return json.loads(done.stdout.strip().splitlines()[-1])

    assert run() == {"value": 1, "hits": 0, "misses": 1}  # compiled and cached
    assert run() == {"value": 1, "hits": 1, "misses": 0}  # loaded from the cache
    (pkg / "consts.py").write_text("VALUE = 2  # edited\n")
    assert run() == {"value": 2, "hits": 0, "misses": 1}  # stale entry refused, recompiled
    assert run() == {"value": 2, "hits": 1, "misses": 0}


def test_prepare_runs_each_registered_warm_up_once(monkeypatch):
    monkeypatch.setattr(jit, "_WARM_UPS", {})
    monkeypatch.setattr(jit, "_WARMED", set())
    calls = []

    @jit.warm_up
    def load_a():
        calls.append("a")

    jit.prepare()
    jit.prepare()
    assert calls == ["a"]

    @jit.warm_up
    def load_b():  # registered later (its module imported later): run by the next prepare
        calls.append("b")

    jit.prepare()
    assert calls == ["a", "b"]

"""Timing of config validation, which builds nothing (median of repeats):

- the first ``resolve_config("circle")`` in a fresh interpreter (imports included:
  the components' modules, hence numpy/scipy/numba; in a subprocess),
- a later ``resolve_config`` (presets and the platform YAML read again, every section
  checked),
- ``validate_config`` of a resolved config (what a sweep does per grid point),
- for scale, building the tracker's components from it (no planner, no run).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

from benchmarks._timing import median_time
from flatfloor.experiments.run import build_setup
from flatfloor.system.config import resolve_config, validate_config
from flatfloor.system.registry import TRACKER_KINDS, build_component

_FRESH = ("import time; t = time.perf_counter(); from flatfloor.system.config import resolve_config; "
          "resolve_config('circle'); print(time.perf_counter() - t)")



def main(argv: list[str]) -> int:
    repeats = 3 if "--quick" in argv else 7
    src = str(Path(__file__).resolve().parent.parent / "src")
    fresh = [float(subprocess.run([sys.executable, "-c", _FRESH], capture_output=True, text=True, check=True,
                                  env={"PYTHONPATH": src, "PATH": "/usr/bin:/bin"}).stdout)
             for _ in range(max(1, repeats // 2))]
    config = resolve_config("circle")
    resolve_s = median_time(lambda: resolve_config("circle"), repeats)
    validate_s = median_time(lambda: validate_config(config), repeats)
    setup = build_setup(config)

    def build() -> None:
        for kind in TRACKER_KINDS:
            build_component(kind, setup.config[kind], setup.context)

    build()  # warm-up (numba cache load)
    build_s = median_time(build, repeats)
    print(f"first resolve_config in a fresh interpreter (imports included): {np.median(fresh):.2f} s")
    print(f"resolve_config('circle') again:                              {1e3 * resolve_s:.1f} ms")
    print(f"validate_config(resolved config):                            {1e3 * validate_s:.1f} ms")
    print(f"building the tracker's four components, for scale:           {1e3 * build_s:.1f} ms")
    return 0

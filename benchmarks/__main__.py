"""Run the benchmarks: ``python -m benchmarks [NAME ...]`` (all when no name is given).

Each ``bench_NAME.py`` module defines ``main(argv: list[str]) -> int`` and prints its own
figures (medians over repeats; the machine is shared and noisy).
"""

from __future__ import annotations

import importlib
import pkgutil
import sys
from pathlib import Path


def main(argv: list[str]) -> int:
    here = Path(__file__).parent
    names = sorted(m.name[len("bench_"):] for m in pkgutil.iter_modules([str(here)]) if m.name.startswith("bench_"))
    wanted = [a for a in argv if not a.startswith("-")] or names
    unknown = sorted(set(wanted) - set(names))
    if unknown:
        print(f"unknown benchmark(s) {unknown}; available: {names}", file=sys.stderr)
        return 2
    flags = [a for a in argv if a.startswith("-")]
    status = 0
    for name in wanted:
        print(f"== benchmark {name} ==", flush=True)
        module = importlib.import_module(f"benchmarks.bench_{name}")
        status |= int(module.main(flags) or 0)
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

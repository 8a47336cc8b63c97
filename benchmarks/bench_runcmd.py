"""The whole command: ``flatfloor run circle --out DIR`` (imports, planning, TVLQR
set-up, the loop, figures, bag, atomic write) against the tracking loop's own wall
time (``metrics.json`` ``wall_s``), and the bag's size. Medians over repeats, each a
fresh process (the numba cache warm: one unmeasured run first).

Targets: whole command <= 3x the loop; bag of the 200 s circle <= 10 MB.
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPEATS = 3


def _run_once(out: Path, extra: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "flatfloor", "run", "circle", "--out", str(out), *extra],
                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=os.environ.copy())
    return time.perf_counter() - start


def main(argv: list[str]) -> int:
    root = Path(tempfile.mkdtemp(prefix="flatfloor-bench-runcmd-"))
    try:
        _run_once(root / "warm", [])
        rows = []
        for k in range(REPEATS):
            out = root / f"run{k}"
            whole = _run_once(out, [])
            loop = json.loads((out / "metrics.json").read_text())["wall_s"]
            rows.append((whole, loop, (out / "bag" / "bag.mcap").stat().st_size / 1e6))
        whole = statistics.median(r[0] for r in rows)
        loop = statistics.median(r[1] for r in rows)
        bag_mb = statistics.median(r[2] for r in rows)
        ratio = statistics.median(r[0] / r[1] for r in rows)
        print(f"flatfloor run circle --out DIR: whole command {whole:.2f} s, tracking loop {loop:.2f} s: "
              f"{ratio:.1f}x (target <= 3x); bag {bag_mb:.2f} MB (target <= 10 MB); load average "
              f"{os.getloadavg()[0]:.1f}")
        return 0 if ratio <= 3.0 and bag_mb <= 10.0 else 1
    finally:
        shutil.rmtree(root, ignore_errors=True)

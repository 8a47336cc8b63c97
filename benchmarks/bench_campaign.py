"""Campaign throughput on Dask: the 200 s circle in-process against 1 and 2 local
workers, the per-task overhead, and the size of a 200-run campaign's results.

``python -m benchmarks campaign`` (throughput; ``--runs=N`` runs per setting, default 4)
and ``python -m benchmarks campaign --size`` (200 runs of a 4 s scenario, results size).

Every setting is warmed up first (numba kernels loaded, the controller set up for the
plan in each process), as a long campaign amortises those once per worker; the timed
campaign includes planning in the client, scheduling, transfer and storage. The
per-task overhead is ``(wall - sum of the batches' run time) / tasks`` on one worker.
Prints the load average: the machine may be shared.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path

from flatfloor.experiments.campaign import parse_campaign, run_campaign
from flatfloor.experiments.sweep import local_client

TARGET_SPEEDUP = 1.6
TARGET_OVERHEAD = 0.05
TARGET_SIZE_MB = 50.0


def _circle(seeds: list[int], batch_size: int | str = "auto"):
    return parse_campaign({"name": "bench", "scenarios": ["circle"], "floors": ["flat"], "seeds": seeds,
                           "batch_size": batch_size}, "bench campaign")


def _timed(campaign, out: Path, **kwargs) -> tuple[float, list[float]]:
    start = time.perf_counter()
    result = run_campaign(campaign, out, **kwargs)
    return time.perf_counter() - start, result.batch_compute_s


def _throughput(runs: int, repeats: int) -> int:
    print(f"load average before: {os.getloadavg()[0]:.2f} (2 cores: {os.cpu_count()})")
    per_min: dict[str, list[float]] = {"in-process": [], "1 worker": [], "2 workers": []}
    overheads, run_s = [], []
    with tempfile.TemporaryDirectory(prefix="campaign-bench-") as tmp:
        tmp = Path(tmp)
        seed = [1000]

        def seeds(n: int) -> list[int]:
            seed[0] += n
            return list(range(seed[0] - n, seed[0]))

        run_campaign(_circle(seeds(1)), tmp / "warm0", workers=0)
        for rep in range(repeats):
            wall, computes = _timed(_circle(seeds(runs)), tmp / f"p{rep}", workers=0)
            per_min["in-process"].append(runs / wall * 60)
            run_s.append(sum(computes) / runs)
        for n in (1, 2):
            with local_client(n) as client:
                run_campaign(_circle(seeds(n), batch_size=1), tmp / f"warm{n}", client=client)
                for rep in range(repeats):
                    wall, computes = _timed(_circle(seeds(runs)), tmp / f"w{n}-{rep}", client=client)
                    per_min["1 worker" if n == 1 else "2 workers"].append(runs / wall * 60)
                    if n == 1:
                        overheads.append((wall - sum(computes)) / len(computes))
    base = statistics.median(per_min["in-process"])
    for name, values in per_min.items():
        print(f"  {name:>10}: {statistics.median(values):6.2f} runs/min (median of {len(values)}; "
              f"{statistics.median(values) / base:.2f}x in-process)")
    run = statistics.median(run_s)
    overhead = statistics.median(overheads)
    speedup = statistics.median(per_min["2 workers"]) / base
    print(f"  one run (200 s circle) on a warm worker: {run:.2f} s; per-task overhead {overhead:.3f} s "
          f"= {overhead / run * 100:.1f} % of a run (target <= {TARGET_OVERHEAD * 100:.0f} %)")
    print(f"  2 workers: {speedup:.2f}x in-process (target >= {TARGET_SPEEDUP}x)")
    print(f"  projection, 64 single-threaded workers: {64 * 60 / (run + overhead):.0f} runs/min "
          f"(one run {run:.1f} s + overhead {overhead:.2f} s per worker, scheduler not the bottleneck)")
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0 if speedup >= TARGET_SPEEDUP and overhead <= TARGET_OVERHEAD * run else 1


def _size() -> int:
    waypoints = [{"t": 0.0, "x": 0.5, "y": 1.5}, {"t": 2.0, "x": 0.55, "y": 1.5}, {"t": 4.0, "x": 0.6, "y": 1.5}]
    with tempfile.TemporaryDirectory(prefix="campaign-size-") as tmp:
        scenario = Path(tmp) / "short.yaml"
        import yaml

        scenario.write_text(yaml.safe_dump({"waypoints": waypoints}))
        campaign = parse_campaign({"name": "size", "scenarios": [str(scenario)], "floors": ["flat", "default"],
                                   "grid": {"modulator.threshold": [0.7, 0.8]}, "seeds": "0..49",
                                   "criteria": ["diverged == 0"]}, "size campaign")
        out = Path(tmp) / "out"
        start = time.perf_counter()
        with local_client(2) as client:
            result = run_campaign(campaign, out, client=client)
        wall = time.perf_counter() - start
        from flatfloor.viz.campaign_report import write_campaign_report

        write_campaign_report(out)
        size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file()) / 1e6
        print(f"  {len(result.rows)} runs in {wall:.0f} s on 2 workers; results folder {size:.2f} MB "
              f"(table {result.table_path.stat().st_size / 1e3:.0f} kB; target < {TARGET_SIZE_MB:.0f} MB)")
    return 0 if size < TARGET_SIZE_MB else 1


def main(argv: list[str]) -> int:
    runs = next((int(a.split("=", 1)[1]) for a in argv if a.startswith("--runs=")), 4)
    repeats = next((int(a.split("=", 1)[1]) for a in argv if a.startswith("--repeats=")), 1)
    if "--size" in argv:
        return _size()
    return _throughput(runs, repeats)

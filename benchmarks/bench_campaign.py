"""Campaign throughput on Dask: the 200 s circle in-process against 1 and 2 local
workers, the per-task overhead, and the size of a 200-run campaign's results.

``python -m benchmarks campaign`` (throughput; ``--runs=N`` runs per setting, default 4;
``--plot=PATH`` draws runs/min against workers, the scaling figure of docs/campaigns.md)
and ``python -m benchmarks campaign --size`` (200 runs of a 4 s scenario over 50 drawn
hardware platforms, results size).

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


def _circle(seeds: list[int], batch_size: int | str = 1):
    return parse_campaign({"name": "bench", "scenarios": ["circle"], "floors": ["flat"], "seeds": seeds,
                           "batch_size": batch_size}, "bench campaign")


def _timed(campaign, out: Path, **kwargs):
    start = time.perf_counter()
    result = run_campaign(campaign, out, **kwargs)
    return time.perf_counter() - start, result


def _throughput(runs: int, repeats: int, plot: Path | None = None) -> int:
    print(f"load average before: {os.getloadavg()[0]:.2f} (cores: {os.cpu_count()})", flush=True)
    names = ("in-process", "1 worker", "2 workers")
    per_min: dict[str, list[float]] = {name: [] for name in names}
    overheads, run_s = [], []
    seed = [1000]

    def seeds(n: int) -> list[int]:
        seed[0] += n
        return list(range(seed[0] - n, seed[0]))

    with tempfile.TemporaryDirectory(prefix="campaign-bench-") as tmp, local_client(1) as one, \
            local_client(2) as two:
        tmp = Path(tmp)
        clients = {"in-process": None, "1 worker": one, "2 workers": two}
        for name, client in clients.items():  # warm-up: kernels loaded, controller set up in every process
            options = {"workers": 0} if client is None else {"client": client}
            run_campaign(_circle(seeds(1 if client is None else 2), batch_size=1), tmp / f"warm-{name}", **options)
        for rep in range(repeats):  # settings interleaved, so that a change of load hits all of them
            for name, client in clients.items():
                options = {"workers": 0} if client is None else {"client": client}
                wall, result = _timed(_circle(seeds(runs)), tmp / f"{name}-{rep}", **options)
                per_min[name].append(runs / (wall - result.plan_s) * 60)
                print(f"  {name}: {runs} runs in {wall:.1f} s (planning {result.plan_s:.1f} s), "
                      f"load {os.getloadavg()[0]:.1f}", flush=True)
                if client is None:
                    run_s.extend(c / 1 for c in result.batch_compute_s)
                if name == "1 worker":
                    tasks = len(result.batch_compute_s)
                    overheads.append((wall - result.plan_s - sum(result.batch_compute_s)) / tasks)
    base = statistics.median(per_min["in-process"])
    for name, values in per_min.items():
        print(f"  {name:>10}: {statistics.median(values):6.2f} runs/min (median of {len(values)}, planning "
              f"excluded; {statistics.median(values) / base:.2f}x in-process)")
    run = statistics.median(run_s)
    overhead = statistics.median(overheads)
    speedup = statistics.median(per_min["2 workers"]) / base
    print(f"  one run (200 s circle), in-process, warm: {run:.2f} s; per-task overhead on 1 worker {overhead:.3f} s "
          f"= {overhead / run * 100:.1f} % of a run (target <= {TARGET_OVERHEAD * 100:.0f} %)")
    print(f"  2 workers: {speedup:.2f}x in-process (target >= {TARGET_SPEEDUP}x)")
    print(f"  projection, 64 single-threaded workers: {64 * 60 / (run + overhead):.0f} runs/min "
          f"(one run {run:.1f} s + overhead {overhead:.2f} s per worker, scheduler not the bottleneck)")
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    if plot is not None:
        _plot_scaling(plot, {name: statistics.median(v) for name, v in per_min.items()}, run, overhead)
        print(f"  figure: {plot}")
    return 0 if speedup >= TARGET_SPEEDUP and overhead <= TARGET_OVERHEAD * run else 1


def _plot_scaling(path: Path, per_min: dict[str, float], run_s: float, overhead_s: float) -> None:
    """Runs/min against workers (measured), the in-process rate, linear scaling from it, and
    the per-task overhead and 64-worker projection in the title: the scaling figure of
    docs/campaigns.md."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    base = per_min["in-process"]
    workers = [1, 2]
    measured = [per_min["1 worker"], per_min["2 workers"]]
    fig, ax = plt.subplots(figsize=(5.5, 3.8), dpi=120)
    ax.plot(workers, measured, "o-", label="Dask LocalCluster (measured)")
    ax.plot([0.8, 2.2], [base * 0.8, base * 2.2], "--", color="0.5", label="linear from in-process")
    ax.axhline(base, color="0.3", lw=0.8, label=f"in-process, one core ({base:.2f} runs/min)")
    ax.set_xticks(workers)
    ax.set_xlabel("workers (single-threaded, one per core)")
    ax.set_ylabel("runs/min, 200 s circle")
    ax.set_title(f"per-task overhead {overhead_s:.3f} s ({overhead_s / run_s * 100:.1f} % of a {run_s:.1f} s run); "
                 f"64 workers: ~{64 * 60 / (run_s + overhead_s):.0f} runs/min", fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def _size() -> int:
    waypoints = [{"t": 0.0, "x": 0.5, "y": 1.5}, {"t": 2.0, "x": 0.55, "y": 1.5}, {"t": 4.0, "x": 0.6, "y": 1.5}]
    with tempfile.TemporaryDirectory(prefix="campaign-size-") as tmp:
        scenario = Path(tmp) / "short.yaml"
        import yaml

        scenario.write_text(yaml.safe_dump({"waypoints": waypoints}))
        campaign = parse_campaign({"name": "size", "scenarios": [str(scenario)], "floors": ["flat", "default"],
                                   "grid": {"modulator.threshold": [0.7, 0.8]}, "seeds": "0..0",
                                   "reality": {"preset": "hardware", "seeds": "0..49"},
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
    plot = next((Path(a.split("=", 1)[1]) for a in argv if a.startswith("--plot=")), None)
    if "--size" in argv:
        return _size()
    return _throughput(runs, repeats, plot)

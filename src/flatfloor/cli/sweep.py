"""``flatfloor sweep``: a parameter and seed sweep of one scenario on a local Dask cluster."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import yaml

from flatfloor.core.errors import ConfigError
from flatfloor.core.yamlio import safe_load


def parse_grid(items: list[str]) -> dict[str, list]:
    """``--grid KEY=YAMLLIST`` items into a grid ``{key: [values]}``."""
    grid: dict[str, list] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--grid {item!r}: expected KEY=YAMLLIST, e.g. --grid modulator.threshold=[0.7,0.8]")
        if key in grid:
            raise ConfigError(f"--grid {key}: given twice; list all its values in one --grid {key}=[...]")
        try:
            values = safe_load(text)
        except yaml.YAMLError as exc:
            raise ConfigError(f"--grid {key}: {text!r} is not valid YAML ({exc}); "
                              f"e.g. --grid {key}=[0.7,0.8]") from exc
        if not isinstance(values, list):
            raise ConfigError(f"--grid {key}: expected a YAML list of values, got {text!r}; "
                              f"e.g. --grid {key}=[{text}]")
        grid[key] = values
    return grid


def parse_seeds(text: str, option: str = "--seeds") -> list[int]:
    """``0,1,2`` (or ``0-4``, inclusive) into a list of seeds."""
    seeds: list[int] = []
    for part in (p.strip() for p in text.split(",")):
        lo, dash, hi = part.partition("-")
        try:
            seeds.extend(range(int(lo), int(hi) + 1) if dash else [int(part)])
        except ValueError:
            raise ConfigError(f"{option} {text!r}: expected comma-separated non-negative integers or ranges, "
                              "e.g. 0,1,2 or 0-4") from None
    if not seeds or any(s < 0 for s in seeds):
        raise ConfigError(f"{option} {text!r}: expected non-negative seeds, e.g. 0,1,2")
    if len(set(seeds)) != len(seeds):
        raise ConfigError(f"{option} {text!r}: a seed is listed twice; list each seed once")
    return seeds


def format_summary(summary: list[dict], keys: list[str]) -> str:
    """One line per parameter point: its values and the medians over seeds
    (e_xy in mm, e_theta in deg, firings per s)."""
    from flatfloor.experiments.sweep import format_value

    columns = [(k, [format_value(s[k]) if not isinstance(s[k], str) else s[k] for s in summary]) for k in keys]
    columns.append(("seeds", [str(s["n"]) for s in summary]))
    metrics = [("e_xy [mm]", "e_xy", 1000.0), ("e_theta [deg]", "e_theta_deg", 1.0),
               ("firings [1/s]", "firings_per_s", 1.0)]
    for title, name, scale in metrics:
        columns.append((title, [f"{s[name]['median'] * scale:.3f}" for s in summary]))
    widths = [max(len(title), *(len(c) for c in cells)) for title, cells in columns]
    n_text = len(keys)
    lines = ["  ".join(title.ljust(w) if i < n_text else title.rjust(w)
                       for i, ((title, _), w) in enumerate(zip(columns, widths)))]
    for r in range(len(summary)):
        lines.append("  ".join(cells[r].ljust(w) if i < n_text else cells[r].rjust(w)
                               for i, ((_, cells), w) in enumerate(zip(columns, widths))))
    return "\n".join(lines) + "\n"


def register(sub) -> None:
    p = sub.add_parser(
        "sweep",
        help="run a scenario over a grid of config values and seeds on a local Dask cluster; print medians",
        description="Run the cartesian product of --grid values (times --floors) for every seed, on a local "
        "Dask cluster of --workers processes bound to 127.0.0.1 (or in-process with --workers 0/1; same "
        "results). Prints one line per parameter point with the medians over seeds; with --out writes "
        "DIR/sweep.json (every run) and DIR/summary.json (median, mean, min, max over seeds).",
    )
    p.add_argument("scenario", help="circle, line, semicircle, or a scenario YAML (waypoints + config sections)")
    p.add_argument("--preset", help="default or paper, or a preset YAML (default: default)")
    p.add_argument("--grid", action="append", default=[], metavar="KEY=YAMLLIST",
                   help="a config path and its values, e.g. --grid modulator.threshold=[0.7,0.8] or "
                   "--grid 'controller.Q=[[30,30,0.3,1,1,0.3,0.001],[10,10,0.3,1,1,0.3,0.001]]' (repeatable); "
                   "linked keys vary together: --grid 'modulator.threshold,modulator.torque_weight=[[0.7,0.5],[0.8,1]]'")
    p.add_argument("--seeds", default="0", help="comma-separated seeds or ranges, e.g. 0,1,2 or 0-4 (default: 0)")
    p.add_argument("--floors", help="comma-separated floors, e.g. flat,default (default: the scenario's floor)")
    p.add_argument("--workers", type=int, default=2, help="worker processes; 0 or 1 runs in-process (default: 2)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one config value of every run, e.g. --set controller.rate_hz=20 (repeatable)")
    p.add_argument("--platform", metavar="FILE", help="platform YAML (default: the config's, else the ESA platform)")
    from flatfloor.cli._config import add_reality_arguments

    add_reality_arguments(p)
    p.add_argument("--out", help="folder for sweep.json and summary.json (default: write nothing)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from flatfloor.cli._config import config_from_args
    from flatfloor.experiments.sweep import expand_grid, summarize, sweep

    grid = parse_grid(args.grid)
    seeds = parse_seeds(args.seeds)
    floors = None
    if args.floors is not None:
        floors = [f.strip() for f in args.floors.split(",") if f.strip()]
        if not floors:
            raise ConfigError(f"--floors {args.floors!r}: expected comma-separated floors, e.g. flat,default")
    if args.workers < 0:
        raise ConfigError(f"--workers {args.workers}: expected 0 or more (0 or 1: in-process)")
    base = config_from_args(args)
    points = expand_grid(grid, floors)
    keys = list(points[0]) + (["floor"] if "floor" not in points[0] else [])
    start = time.perf_counter()
    total = len(points) * len(seeds)
    bar = tqdm(total=total, desc="sweep", unit="run", file=sys.stderr, leave=False)

    def tick(done: int, _total: int, _row: dict) -> None:
        bar.update(done - bar.n)

    try:
        rows = sweep(base, grid, seeds, floors, workers=args.workers, progress=tick)
    finally:
        bar.close()
    wall = time.perf_counter() - start
    out = None if args.out is None else Path(args.out)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        record = {"format": "flatfloor.sweep", "scenario": args.scenario, "preset": base["preset"],
                  "grid": grid, "floors": floors, "seeds": seeds, "config": base, "rows": rows}
        (out / "sweep.json").write_text(json.dumps(record, indent=2) + "\n")
    summary = summarize(rows, by=keys)
    print(f"sweep of {base['scenario']} (preset {base['preset']}), medians over seeds {','.join(map(str, seeds))}")
    print(format_summary(summary, keys), end="")
    workers = "in-process" if args.workers <= 1 else f"{args.workers} workers"
    print(f"{len(rows)} runs in {wall:.1f} s wall ({workers})")
    if out is not None:
        (out / "summary.json").write_text(json.dumps({"by": keys, "seeds": seeds, "rows": summary}, indent=2) + "\n")
        print(f"sweep.json and summary.json in {out}/")
    return 0

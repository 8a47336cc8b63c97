"""``flatfloor reproduce``: the paper's simulated experiments beside its Table 2."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser(
        "reproduce",
        help="run the paper's experiments for the paper and default presets; print Table 2 side by side",
        description="Run the 40-state circle on the flat floor and on the default map, the straight line and the "
        "semicircle on the map, for each preset; write a run folder per run, DIR/table2.json, and print the "
        "table beside the paper's Table 2.",
    )
    p.add_argument("--out", default="runs", help="folder for the runs and table2.json (default: runs)")
    p.add_argument("--seed", type=int, help="seed of every run (default: 0)")
    p.add_argument("--seeds", help="several seeds, e.g. 0,1,2: run every case for each on a local Dask cluster "
                   "and print the medians; writes DIR/table2_seeds.json and no run folders")
    p.add_argument("--workers", type=int, default=2,
                   help="with --seeds: worker processes; 0 or 1 runs in-process (default: 2)")
    p.add_argument("--presets", default="paper,default", help="comma-separated presets (default: paper,default)")
    p.add_argument("--cases", help="comma-separated subset of circle_flat,circle_map,line_map,semicircle_map")
    p.add_argument("--no-figures", action="store_true", help="skip drawing the figures")
    p.add_argument("--no-bag", action="store_true", help="do not write the runs' ROS 2 bags")
    p.add_argument("--overwrite", action="store_true", help="replace existing run folders under --out whole")
    p.add_argument("--reality", metavar="PRESET|FILE",
                   help="run on a drawn reality (hardware, or a reality YAML): the line, semicircle and circle on "
                        "the map, beside Table 2's hardware columns (default: ideal, the paper's simulated cases)")
    p.add_argument("--reality-seed", type=int, metavar="N", help="seed of the reality's draw (default: 0)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from flatfloor.core.errors import ConfigError
    from flatfloor.experiments.reproduce import cases_for, format_table, reproduce

    presets = tuple(p for p in args.presets.split(",") if p)
    reality = _reality(args)
    hardware = reality is not None and reality["preset"] != "ideal"
    all_cases = cases_for(reality)
    cases = all_cases
    if args.cases:
        wanted = args.cases.split(",")
        unknown = sorted(set(wanted) - {c.name for c in all_cases})
        if unknown:
            raise ConfigError(f"--cases: unknown {unknown}; choose from {[c.name for c in all_cases]}")
        cases = tuple(c for c in all_cases if c.name in wanted)
    if args.seeds is not None:
        from flatfloor.cli.sweep import parse_seeds

        if args.seed is not None:
            raise ConfigError("--seed and --seeds: give one of them (--seeds 0,1,2 for several seeds)")
        seeds = parse_seeds(args.seeds)
        if len(seeds) > 1:
            return _run_seeds(args, presets, cases, seeds, reality)
        args.seed = seeds[0]
    if args.seed is None:
        args.seed = 0
    bar = tqdm(total=len(presets) * len(cases), desc="runs", unit="run", file=sys.stderr, leave=False)

    def done(preset, case, result):
        m = result.metrics
        bar.update(1)
        bar.write(f"{preset:>8} {case:<15} e_xy {m['e_xy'] * 100:6.2f} cm  e_theta {m['e_theta_deg']:5.2f} deg  "
                  f"{m['firings_per_s']:4.2f} firings/s  ({m['real_time_factor']:.0f}x real time)", file=sys.stderr)

    table = reproduce(args.out, presets=presets, cases=cases, seed=args.seed, figures=not args.no_figures,
                      on_result=done, overwrite=args.overwrite, bag=not args.no_bag, reality=reality)
    bar.close()
    if hardware:
        assert reality is not None
        print(f"Table 2's hardware columns beside flatfloor's presets on the drawn reality {reality['preset']!r} "
              f"(reality seed {reality.get('seed', 0)}, run seed {args.seed}; the circle has no hardware column)")
    else:
        print(f"Table 2 as published beside flatfloor's presets 'paper' and 'default' (seed {args.seed}; "
              "line and semicircle: the paper's are hardware runs, ours simulated on the map)")
    print(format_table(table, hardware=hardware), end="")
    print(f"runs and table2.json in {args.out}/")
    bad = [(p, c, m) for p, cs in table.items() for c, m in cs.items() if m.get("status", "ok") != "ok"]
    if bad:
        from flatfloor.cli import exit_for_status

        for preset, case, m in bad:
            code = exit_for_status("reproduce", m, str(Path(args.out) / preset / case))
        return code
    return 0


_TABLE_METRICS = ("e_x", "e_y", "e_xy", "e_theta_deg", "firings_per_s")


def _reality(args: argparse.Namespace) -> dict | None:
    """The runs' reality section from ``--reality`` / ``--reality-seed`` (None: ideal)."""
    if args.reality is None and args.reality_seed is None:
        return None
    return {"preset": args.reality or "ideal", "seed": args.reality_seed or 0}


def _run_seeds(args: argparse.Namespace, presets: tuple[str, ...], cases: tuple, seeds: list[int],
               reality: dict | None = None) -> int:
    """Every case for every preset and seed through the sweep machinery; medians."""
    import json

    from tqdm import tqdm

    from flatfloor.core.errors import ConfigError
    from flatfloor.experiments.reproduce import case_config, format_table
    from flatfloor.experiments.sweep import run_configs, summarize

    if args.workers < 0:
        raise ConfigError(f"--workers {args.workers}: expected 0 or more (0 or 1: in-process)")
    configs, labels = [], []
    for preset in presets:
        for case in cases:
            for seed in seeds:
                config = case_config(case, preset, seed, reality)
                configs.append(config)
                labels.append(f"preset {preset}, case {case.name}, seed {seed}")
    bar = tqdm(total=len(configs), desc="runs", unit="run", file=sys.stderr, leave=False)
    try:
        rows = run_configs(configs, workers=args.workers, labels=labels,
                           progress=lambda done, _total, _m: bar.update(done - bar.n))
    finally:
        bar.close()
    for config, row in zip(configs, rows):
        row["case"] = config["case"]
    summary = summarize(rows, by=["preset", "case"], metrics=_TABLE_METRICS)
    stats: dict[str, dict[str, dict]] = {}
    for entry in summary:
        stats.setdefault(entry["preset"], {})[entry["case"]] = {m: entry[m] for m in _TABLE_METRICS}
    medians = {p: {c: {m: v["median"] for m, v in ms.items()} for c, ms in cs.items()} for p, cs in stats.items()}
    runs: dict[str, dict[str, dict]] = {}
    for row in rows:
        runs.setdefault(row["preset"], {}).setdefault(row["case"], {})[str(row["seed"])] = row
    seed_text = ",".join(map(str, seeds))
    print(f"Table 2 as published beside flatfloor's presets, medians over seeds {seed_text} "
          "(line and semicircle: the paper's are hardware runs, ours simulated on the map)")
    print(format_table(medians, hardware=reality is not None and reality["preset"] != "ideal"), end="")
    print(f"range over seeds {seed_text} (min - max): e_xy [cm], e_theta [deg], firings [1/s]")
    for preset, by_case in stats.items():
        for case, ms in by_case.items():
            cells = [f"{ms[m]['min'] * k:.2f} - {ms[m]['max'] * k:.2f}"
                     for m, k in (("e_xy", 100.0), ("e_theta_deg", 1.0), ("firings_per_s", 1.0))]
            print(f"  {preset:>8} {case:<15} " + "   ".join(f"{c:>13}" for c in cells))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    record = {"seeds": seeds, "median": medians, "stats": stats, "runs": runs}
    (out / "table2_seeds.json").write_text(json.dumps(record, indent=2) + "\n")
    print(f"table2_seeds.json in {args.out}/")
    return 0

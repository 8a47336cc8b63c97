"""``flatfloor reproduce``: the paper's simulated experiments beside its Table 2."""

from __future__ import annotations

import argparse
import sys


def register(sub) -> None:
    p = sub.add_parser(
        "reproduce",
        help="run the paper's experiments for the paper and default presets; print Table 2 side by side",
        description="Run the 40-state circle on the flat floor and on the default map, the straight line and the "
        "semicircle on the map, for each preset; write a run folder per run, DIR/table2.json, and print the "
        "table beside the paper's Table 2.",
    )
    p.add_argument("--out", default="runs", help="folder for the runs and table2.json (default: runs)")
    p.add_argument("--seed", type=int, default=0, help="seed of every run (default: 0)")
    p.add_argument("--presets", default="paper,default", help="comma-separated presets (default: paper,default)")
    p.add_argument("--cases", help="comma-separated subset of circle_flat,circle_map,line_map,semicircle_map")
    p.add_argument("--no-figures", action="store_true", help="skip drawing the figures")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from ..errors import ConfigError
    from ..experiments.reproduce import CASES, format_table, reproduce

    presets = tuple(p for p in args.presets.split(",") if p)
    cases = CASES
    if args.cases:
        wanted = args.cases.split(",")
        unknown = sorted(set(wanted) - {c.name for c in CASES})
        if unknown:
            raise ConfigError(f"--cases: unknown {unknown}; choose from {[c.name for c in CASES]}")
        cases = tuple(c for c in CASES if c.name in wanted)
    bar = tqdm(total=len(presets) * len(cases), desc="runs", unit="run", file=sys.stderr, leave=False)

    def done(preset, case, result):
        m = result.metrics
        bar.update(1)
        bar.write(f"{preset:>8} {case:<15} e_xy {m['e_xy'] * 100:6.2f} cm  e_theta {m['e_theta_deg']:5.2f} deg  "
                  f"{m['firings_per_s']:4.2f} firings/s  ({m['real_time_factor']:.0f}x real time)", file=sys.stderr)

    table = reproduce(args.out, presets=presets, cases=cases, seed=args.seed, figures=not args.no_figures,
                      on_result=done)
    bar.close()
    print(f"Table 2 as published beside flatfloor's presets 'paper' and 'default' (seed {args.seed}; "
          "line and semicircle: the paper's are hardware runs, ours simulated on the map)")
    print(format_table(table), end="")
    print(f"runs and table2.json in {args.out}/")
    return 0

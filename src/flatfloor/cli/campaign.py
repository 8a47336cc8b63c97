"""``flatfloor campaign``: a Monte Carlo verification campaign on a Dask cluster."""

from __future__ import annotations

import argparse
import sys
import time

from flatfloor.core.errors import ConfigError


def register(sub) -> None:
    p = sub.add_parser(
        "campaign",
        help="run a Monte Carlo campaign file (scenarios x floors x presets x grid x seeds) on Dask; "
        "judge it by its criteria",
        description="Run every run of CAMPAIGN.yaml on a local Dask cluster bound to 127.0.0.1 (--workers "
        "processes; 0: in this process) or on an existing cluster (--scheduler tcp://HOST:PORT). Finished runs "
        "are stored in DIR as they finish; running the campaign again into DIR skips them. Writes "
        "DIR/results.parquet (one row per run), DIR/summary.json, DIR/figures/ and DIR/report.html. Exit code 1 "
        "when a criterion fails or a run raised, 2 for a bad file, 130 when interrupted. See docs/campaigns.md.",
    )
    p.add_argument("campaign", help="the campaign YAML file (see examples/verify_default.yaml)")
    p.add_argument("--out", required=True, metavar="DIR", help="result folder (created; resumed if it holds runs)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="address of a running Dask scheduler")
    p.add_argument("--workers", type=int, default=2,
                   help="worker processes of the local cluster; 0 runs in this process (default: 2)")
    p.add_argument("--keep-runs", action="store_true",
                   help="write a full run folder for every run (default: only for runs that fail)")
    p.add_argument("--no-report", action="store_true", help="skip the figures and report.html")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from flatfloor.experiments.campaign import load_campaign, run_campaign

    if args.workers < 0:
        raise ConfigError(f"--workers {args.workers}: expected 0 or more (0: in this process)")
    campaign = load_campaign(args.campaign)
    where = args.scheduler or ("in this process" if args.workers == 0 else f"{args.workers} local workers")
    print(f"campaign {campaign.name}: {len(campaign.runs)} runs in {len(campaign.groups)} groups, on {where}",
          file=sys.stderr)
    bar = tqdm(total=len(campaign.runs), desc=campaign.name, unit="run", file=sys.stderr, dynamic_ncols=True,
               bar_format="{desc}: {n}/{total} runs |{bar}| {postfix} [{elapsed}<{remaining}]")
    start = time.perf_counter()

    def tick(p) -> None:
        if not p.rows:  # the first call: what DIR already holds
            if p.skipped:
                bar.set_description_str(f"{campaign.name} ({p.skipped} stored)")
                bar.reset(total=p.total - p.skipped)
            return
        ran = p.done - p.skipped
        bar.update(ran - bar.n)
        rate = ran / max(time.perf_counter() - start, 1e-9) * 60.0
        bar.set_postfix_str(f"{rate:.1f} runs/min, {p.failures} failed", refresh=True)

    try:
        result = run_campaign(campaign, args.out, workers=args.workers, scheduler=args.scheduler,
                              keep_runs=args.keep_runs, progress=tick)
    finally:
        bar.close()
    if not args.no_report:
        from flatfloor.viz.campaign_report import write_campaign_report

        page = write_campaign_report(result.path)
    print(f"campaign {campaign.name}: {result.ran} runs in {result.wall_s:.1f} s, {result.skipped} already stored")
    for group in result.summary:
        m = group["metrics"]["e_xy"]
        verdicts = ", ".join(f"{v['text']}: {'ok' if v['passed'] else 'FAIL'}" for v in group["criteria"])
        print(f"  {group['group']}: {group['n']} runs, e_xy median {m['median'] * 1000:.2f} mm, "
              f"p95 {m['p95'] * 1000:.2f} mm, worst {m['max'] * 1000:.2f} mm; {group['failures']} failed, "
              f"{group['diverged']} diverged, {group['errors']} raised" + (f"; {verdicts}" if verdicts else ""))
    print(f"results: {result.table_path}" + ("" if args.no_report else f", report: {page}"))
    print("PASSED" if result.passed else "FAILED: a criterion failed or a run raised (see summary.json)")
    return 0 if result.passed else 1

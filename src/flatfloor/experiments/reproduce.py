"""The paper's simulated experiments, for the shipped presets, side by side with its
Table 2.

Cases: the 40-state circle on the flat floor and on the default map, the straight line
and the semicircle on the map. (The paper flew the last two on hardware; here they
run in simulation on the map, which is the closest we can get without the platform.)
Each preset runs every case with the same seed; one plan per waypoint set is shared
by all runs that use it.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from flatfloor.experiments.paper import PAPER_TABLE2
from flatfloor.experiments.run import RunResult, build_setup, plan_waypoints, run_experiment
from flatfloor.system.config import resolve_config

__all__ = ["CASES", "Case", "reproduce", "format_table"]


@dataclass(frozen=True)
class Case:
    """One column of Table 2: a built-in scenario on a floor."""

    name: str
    scenario: str
    floor: str


CASES: tuple[Case, ...] = (
    Case("circle_flat", "circle", "flat"),
    Case("circle_map", "circle", "default"),
    Case("line_map", "line", "default"),
    Case("semicircle_map", "semicircle", "default"),
)

RunProgress = Callable[[str, str, float, float], None]
"""``progress(preset, case, sim_s, total_s)``."""


def reproduce(
    out: str | Path | None,
    *,
    presets: tuple[str, ...] = ("paper", "default"),
    cases: tuple[Case, ...] = CASES,
    seed: int = 0,
    figures: bool = True,
    progress: RunProgress | None = None,
    on_result: Callable[[str, str, RunResult], None] | None = None,
    overwrite: bool = False,
    bag: bool = True,
) -> dict[str, dict[str, dict]]:
    """Run every case for every preset; returns ``{preset: {case: metrics}}`` and
    writes ``out/<preset>/<case>/`` run folders (existing ones only replaced with
    ``overwrite``; ``bag=False``: without bags) and ``out/table2.json``."""
    plans = {}
    table: dict[str, dict[str, dict]] = {}
    for preset in presets:
        table[preset] = {}
        for case in cases:
            config = resolve_config(case.scenario, preset=preset, overrides={"floor": case.floor, "seed": seed})
            config["case"] = case.name
            if not bag:
                config["bag"] = {**(config.get("bag") or {}), "enabled": False}
            key = (case.scenario, json.dumps(config["planner"], sort_keys=True))
            if key not in plans:
                plans[key] = plan_waypoints(build_setup(config))
            plan, plan_s = plans[key]
            run_dir = None if out is None else Path(out) / preset / case.name
            if run_dir is not None:
                run_dir.parent.mkdir(parents=True, exist_ok=True)
            tick = None if progress is None else (lambda s, t, p=preset, c=case.name: progress(p, c, s, t))
            result = run_experiment(config, run_dir, plan=plan, plan_s=plan_s, progress=tick, figures=figures,
                                    overwrite=overwrite)
            table[preset][case.name] = result.metrics
            if on_result is not None:
                on_result(preset, case.name, result)
    if out is not None:
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / "table2.json").write_text(json.dumps(table, indent=2) + "\n")
    return table


def format_table(table: dict[str, dict[str, dict]]) -> str:
    """Table 2 as text: per case, the paper's published figures ("Table 2") beside
    each preset's run."""
    rows = [("e_x", "m", 100.0, "cm"), ("e_y", "m", 100.0, "cm"), ("e_xy", "m", 100.0, "cm"),
            ("e_theta_deg", "deg", 1.0, "deg"), ("firings_per_s", "1/s", 1.0, "1/s")]
    presets = list(table)
    lines = []
    for case in CASES:
        if not any(case.name in table[p] for p in presets):
            continue
        paper = PAPER_TABLE2.get(case.name, {})
        header = f"{case.name:<16}" + f"{'Table 2':>10}" + "".join(f"{p:>10}" for p in presets)
        lines.append(header)
        for key, _, scale, unit in rows:
            cells = [f"{paper[key] * scale:10.2f}" if key in paper else f"{'-':>10}"]
            for p in presets:
                m = table[p].get(case.name)
                cells.append(f"{m[key] * scale:10.2f}" if m and key in m else f"{'-':>10}")
            label = {"e_theta_deg": "e_theta", "firings_per_s": "firings"}.get(key, key)
            lines.append(f"  {label + ' [' + unit + ']':<14}" + "".join(cells))
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"

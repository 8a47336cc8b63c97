"""The paper's simulated experiments, for the shipped presets, side by side with its
Table 2.

Cases: the 40-state circle on the flat floor and on the default map, the straight line
and the semicircle on the map. (The paper flew the last two on hardware; here they
run in simulation on the map, which is the closest we can get without the platform.)
Each preset runs every case with the same seed; one plan per waypoint set is shared
by all runs that use it.

On a drawn reality (``reality={"preset": "hardware", "seed": N}``) the cases are the
ones the paper flew, on the map (:data:`HARDWARE_CASES`: the line, the semicircle and
the circle), and the table puts them beside Table 2's hardware columns, with the
mechanisms the paper names (wheel saturation at each end, the heading limit cycle,
loops of the ground track).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from flatfloor.core.errors import ConfigError
from flatfloor.experiments.paper import PAPER_TABLE2
from flatfloor.experiments.run import RunResult, build_setup, plan_waypoints, run_experiment
from flatfloor.system.config import resolve_config

__all__ = ["CASES", "HARDWARE_CASES", "Case", "reproduce", "format_table", "cases_for", "case_config", "HARDWARE_GUARDS"]


@dataclass(frozen=True)
class Case:
    """One column of Table 2: a built-in scenario on a floor; ``start_angle_deg`` (the
    circle and semicircle only) starts it elsewhere on the same circle than the
    scenario's default (0 deg, counter-clockwise)."""

    name: str
    scenario: str
    floor: str
    start_angle_deg: float | None = None

    def __post_init__(self) -> None:
        if self.start_angle_deg is not None and self.scenario not in ("circle", "semicircle"):
            raise ConfigError(f"case {self.name!r}: start_angle_deg applies to the circle and the semicircle, "
                              f"not to the scenario {self.scenario!r}; drop it")

    def scenario_config(self) -> str | dict:
        """The scenario as :func:`~flatfloor.system.config.resolve_config` takes it."""
        if self.start_angle_deg is None:
            return self.scenario
        from flatfloor.planning.waypoints import SCENARIOS

        builder = SCENARIOS[self.scenario]
        waypoints = builder(start_angle=math.radians(self.start_angle_deg))  # type: ignore[call-arg]
        return {"scenario": self.scenario, "waypoints": waypoints.to_dict()["waypoints"]}


CASES: tuple[Case, ...] = (
    Case("circle_flat", "circle", "flat"),
    Case("circle_map", "circle", "default"),
    Case("line_map", "line", "default"),
    Case("semicircle_map", "semicircle", "default"),
)

HARDWARE_SEMICIRCLE_START_DEG = 90.0
"""Where the hardware semicircle starts on the circle: at its top, (0.5, 2.5), so that it
passes the steep minimum near (0, 2) half way and goes on to (0.5, 1.5). The paper's
platform "slides down a steep slope (approximately at the local blue minimum at (0, 2))
and gets ahead of the trajectory [...] it returns to a previous location. It then follows
the trajectory": the minimum is inside its semicircle, with trajectory after it. The
scenario's default half (from (1, 2), 0 deg) ends at that minimum (docs/reality.md)."""

HARDWARE_CASES: tuple[Case, ...] = (
    Case("line_map", "line", "default"),
    Case("semicircle_map", "semicircle", "default", start_angle_deg=HARDWARE_SEMICIRCLE_START_DEG),
    Case("circle_map", "circle", "default"),
)
"""The cases of a run on a drawn reality: the paper's two hardware runs, and the circle."""


#: Divergence guards of the runs on a drawn reality: the paper's hardware errors (mean
#: 32-44 cm, 24-51 deg) are beyond the simulation's default guards (0.25 m, 90 deg),
#: and are what is to be measured; leaving the floor still ends a run.
HARDWARE_GUARDS = {"max_position_error_m": 2.0, "max_heading_error_deg": 720.0}


def cases_for(reality: dict | None) -> tuple[Case, ...]:
    """The cases of :func:`reproduce` for a ``reality`` section (None: the ideal)."""
    return HARDWARE_CASES if reality and reality.get("preset", "ideal") != "ideal" else CASES


def case_config(case: Case, preset: str, seed: int, reality: dict | None = None) -> dict:
    """The resolved config of one case for one preset and seed, on ``reality``
    (a drawn one with :data:`HARDWARE_GUARDS`)."""
    overrides: dict = {"floor": case.floor, "seed": seed}
    if reality is not None:
        overrides["reality"] = dict(reality)
        if reality.get("preset", "ideal") != "ideal":
            overrides["guards"] = dict(HARDWARE_GUARDS)
    config = resolve_config(case.scenario_config(), preset=preset, overrides=overrides)
    config["case"] = case.name
    return config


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
    reality: dict | None = None,
) -> dict[str, dict[str, dict]]:
    """Run every case for every preset; returns ``{preset: {case: metrics}}`` and
    writes ``out/<preset>/<case>/`` run folders (existing ones only replaced with
    ``overwrite``; ``bag=False``: without bags) and ``out/table2.json``. ``reality``
    is the runs' reality section (e.g. ``{"preset": "hardware", "seed": 0}``)."""
    plans = {}
    table: dict[str, dict[str, dict]] = {}
    for preset in presets:
        table[preset] = {}
        for case in cases:
            config = case_config(case, preset, seed, reality)
            if not bag:
                config["bag"] = {**(config.get("bag") or {}), "enabled": False}
            key = (case.scenario, case.start_angle_deg, json.dumps(config["planner"], sort_keys=True))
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


def format_table(table: dict[str, dict[str, dict]], *, hardware: bool = False) -> str:
    """Table 2 as text: per case, the paper's published figures ("Table 2") beside
    each preset's run. ``hardware``: runs on a drawn reality, beside the paper's
    hardware columns only, with the mechanism metrics below each case."""
    rows = [("e_x", "m", 100.0, "cm"), ("e_y", "m", 100.0, "cm"), ("e_xy", "m", 100.0, "cm"),
            ("e_theta_deg", "deg", 1.0, "deg"), ("firings_per_s", "1/s", 1.0, "1/s")]
    if hardware:
        rows += [("wheel_saturated_s", "s", 1.0, "s"), ("wheel_saturated_high_s", "s", 1.0, "s"),
                 ("wheel_saturated_low_s", "s", 1.0, "s"), ("wheel_first_saturation_s", "s", 1.0, "s"),
                 ("limit_cycle_amplitude_deg", "deg", 1.0, "deg"), ("limit_cycle_period_s", "s", 1.0, "s"),
                 ("limit_cycle_cycles", "", 1.0, ""), ("loops", "", 1.0, "")]
    labels = {"e_theta_deg": "e_theta", "firings_per_s": "firings", "wheel_saturated_s": "wheel sat",
              "wheel_saturated_high_s": " at +limit", "wheel_saturated_low_s": " at -limit",
              "wheel_first_saturation_s": " first at", "limit_cycle_amplitude_deg": "cycle ampl",
              "limit_cycle_period_s": "cycle period", "limit_cycle_cycles": "cycles"}
    presets = list(table)
    lines = []
    for case in HARDWARE_CASES if hardware else CASES:
        if not any(case.name in table[p] for p in presets):
            continue
        paper = PAPER_TABLE2.get(case.name, {}) if not hardware or case.name in _PAPER_HARDWARE else {}
        header = f"{case.name:<16}" + f"{'Table 2':>10}" + "".join(f"{p:>10}" for p in presets)
        lines.append(header)
        for key, _, scale, unit in rows:
            cells = [f"{paper[key] * scale:10.2f}" if key in paper else f"{'-':>10}"]
            for p in presets:
                m = table[p].get(case.name)
                value = m.get(key) if m else None
                if isinstance(value, int) and not isinstance(value, bool):
                    cells.append(f"{value:10d}")  # counts: loops, cycles
                else:
                    cells.append(f"{value * scale:10.2f}" if isinstance(value, float) else f"{'-':>10}")
            label = labels.get(key, key)
            lines.append(f"  {label + (' [' + unit + ']' if unit else ''):<14}" + "".join(cells))
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


#: The cases of Table 2 that are hardware runs.
_PAPER_HARDWARE = ("line_map", "semicircle_map")

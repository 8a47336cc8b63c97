"""Campaign files: what a Monte Carlo verification runs, read and checked up front.

A campaign file (YAML)::

    name: verify_default
    scenarios: [circle]                # built-in names or scenario YAMLs (relative to this file)
    floors: [flat, default]
    presets: [default]
    set: {controller.rate_hz: 50}      # --set-style overrides of every run
    grid:                              # dotted config paths and their values (flatfloor sweep's grid)
      modulator.threshold: [0.7, 0.8]
    seeds: 0..19                       # run seeds: a range a..b (inclusive), a list, or both
    reality: {preset: hardware, seeds: 0..19}   # the true platform: ideal, hardware or a reality YAML
    faults: [none, {t: 60, thruster: T2, mode: stuck_closed}]   # fault cases: each item one case
    criteria: ["e_xy_p95 <= 0.02", "firings_per_s_max <= 4"]
    diverged_e_xy: 0.5                 # m: a run whose largest error exceeds it diverged
    batch_size: auto                   # runs per task (auto: a few tasks per worker and group)

Every run is the product scenario x preset x floor x grid point x fault case x reality
seed x run seed. A fault case is ``none`` (fault-free), one fault event
``{t, thruster, mode[, scale]}`` or a list of them (:mod:`flatfloor.sim.faults`); it
becomes the run config's ``faults``. :func:`load_campaign` resolves each run's config with
:func:`flatfloor.system.config.resolve_config` and builds one run of every group, so
a bad file is refused, field by field, before anything is dispatched.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from flatfloor import __version__
from flatfloor.core.errors import ConfigError
from flatfloor.experiments.campaign_criteria import Criterion, parse_criteria
from flatfloor.experiments.sweep import (
    _apply,
    _check_buildable,
    _check_grid,
    _overrides,
    _points,
    _refuse,
    format_value,
)
from flatfloor.sim.faults import FAULT_MODES, parse_faults
from flatfloor.sim.reality import REALITY_PRESETS
from flatfloor.system.config import deep_merge, resolve_config

__all__ = ["CAMPAIGN_KEYS", "FAULT_MODES", "REALITY_PRESETS", "Campaign", "RunSpec", "load_campaign",
           "parse_campaign", "parse_seeds"]

CAMPAIGN_KEYS = ("name", "description", "scenarios", "floors", "presets", "set", "grid", "seeds", "reality",
                 "faults", "criteria", "diverged_e_xy", "batch_size")

_RANGE = re.compile(r"^\s*(\d+)\s*\.\.\s*(\d+)\s*$")
_SEEDS_FIX = "e.g. seeds: 0..199, seeds: [0, 1, 2] or seeds: ['0..9', 20]"


@dataclass(frozen=True)
class RunSpec:
    """One run of a campaign.

    ``params`` are the values that place it (scenario, preset, floor, grid values,
    reality, seed); ``group`` names its group (every param but the seeds);
    ``run_id`` is a hash of its resolved config, reality and the flatfloor version,
    the key by which a resumed campaign skips it.
    """

    run_id: str
    group: str
    params: dict
    config: dict


@dataclass
class Campaign:
    """A checked campaign file and the runs it expands to."""

    name: str
    source: str
    raw: dict
    grid_keys: list[str]
    criteria: list[Criterion]
    diverged_e_xy: float
    batch_size: int | None
    runs: list[RunSpec] = field(default_factory=list)

    @property
    def groups(self) -> list[str]:
        """Group names in order of first appearance."""
        return list(dict.fromkeys(r.group for r in self.runs))


def parse_seeds(value: Any, where: str = "seeds") -> list[int]:
    """Seeds from ``0..199`` (inclusive), an integer, or a list of integers and ranges."""
    items = value if isinstance(value, list) else [value]
    seeds: list[int] = []
    for item in items:
        if isinstance(item, bool):
            raise ConfigError(f"{where}: {item!r} is not a seed; {_SEEDS_FIX}")
        if isinstance(item, int):
            if item < 0:
                raise ConfigError(f"{where}: {item} is negative; seeds are non-negative integers, {_SEEDS_FIX}")
            seeds.append(item)
            continue
        match = _RANGE.match(item) if isinstance(item, str) else None
        if match is None:
            raise ConfigError(f"{where}: {item!r} is neither a non-negative integer nor a range a..b; {_SEEDS_FIX}")
        lo, hi = int(match.group(1)), int(match.group(2))
        if hi < lo:
            raise ConfigError(f"{where}: range {item!r} is empty (end before start); write it as {hi}..{lo}")
        seeds.extend(range(lo, hi + 1))
    if not seeds:
        raise ConfigError(f"{where}: no seeds; {_SEEDS_FIX}")
    if len(set(seeds)) != len(seeds):
        twice = sorted({s for s in seeds if seeds.count(s) > 1})[:5]
        raise ConfigError(f"{where}: seed(s) {twice} listed twice; list each seed once")
    return seeds


def _names(raw: Mapping, key: str, default: list[str]) -> list[str]:
    value = raw.get(key, default)
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not value or not all(isinstance(v, str) and v for v in value):
        raise ConfigError(f"field '{key}': expected a non-empty list of names, got {format_value(value)}; "
                          f"e.g. {key}: {default or ['circle']}")
    if len(set(value)) != len(value):
        raise ConfigError(f"field '{key}': {value} lists a name twice; list each once")
    return list(value)


def _reality(raw: Mapping, base_dir: Path | None) -> tuple[str, list[int]] | None:
    """The campaign's reality axis ``(preset or file, seeds)``, or None when the file
    has no ``reality`` field (each scenario's own reality then applies)."""
    if "reality" not in raw:
        return None
    value = raw["reality"]
    if isinstance(value, str):
        value = {"preset": value}
    if not isinstance(value, Mapping):
        raise ConfigError(f"field 'reality': expected a mapping {{preset: NAME, seeds: RANGE}}, got "
                          f"{format_value(value)}; e.g. reality: {{preset: hardware, seeds: 0..19}}")
    unknown = sorted(set(value) - {"preset", "seeds"})
    if unknown:
        raise ConfigError(f"field 'reality': unknown key(s) {unknown}; allowed: ['preset', 'seeds']")
    preset = value.get("preset", "ideal")
    if not isinstance(preset, str) or not preset:
        raise ConfigError(f"field 'reality.preset': expected a preset name {list(REALITY_PRESETS)} or a reality "
                          f"YAML file, got {format_value(preset)}")
    if preset not in REALITY_PRESETS:
        if not preset.endswith((".yaml", ".yml")):
            raise ConfigError(f"field 'reality.preset': unknown reality preset {preset!r}; give one of "
                              f"{list(REALITY_PRESETS)} or a reality YAML file (docs/reality.md)")
        candidate = base_dir / preset if base_dir is not None else Path(preset)
        if not candidate.is_file() and not Path(preset).is_file():
            raise ConfigError(f"field 'reality.preset': reality file {preset!r} not found (looked in "
                              f"{base_dir or '.'} and the working directory)")
        preset = str(candidate if candidate.is_file() else Path(preset))
    seeds = parse_seeds(value.get("seeds", 0), "field 'reality.seeds'")
    if preset == "ideal" and len(seeds) > 1:
        raise ConfigError(f"field 'reality.seeds': the 'ideal' reality draws nothing, so {len(seeds)} reality "
                          "seeds would repeat identical runs; give one seed or leave 'reality.seeds' out")
    return preset, seeds


def _faults(raw: Mapping) -> list[list[dict] | None]:
    """The fault cases: None (the scenario's own faults) when the file has no
    ``faults``, else one list of events per case (``[]`` fault-free)."""
    if "faults" not in raw:
        return [None]
    value = raw["faults"]
    if not isinstance(value, list) or not value:
        raise ConfigError(f"field 'faults': expected a non-empty list of fault cases, got {format_value(value)}; "
                          "e.g. faults: [none, {t: 60, thruster: T2, mode: stuck_closed}]")
    cases: list[list[dict] | None] = []
    for i, case in enumerate(value):
        events = [] if case in (None, "none") else [case] if isinstance(case, Mapping) else case
        if not isinstance(events, list):
            raise ConfigError(f"field 'faults[{i}]': expected none, a fault event {{t, thruster, mode}} or a list of "
                              f"them, got {format_value(case)}")
        try:
            parse_faults(events)  # the fields; thruster names are checked against the platform with each run
        except ConfigError as exc:
            raise ConfigError(f"field 'faults[{i}]': {exc}") from exc
        cases.append([dict(e) for e in events])
    return cases


def _fault_label(case: list[dict] | None) -> str | None:
    """A fault case as a short label (``T2 stuck_closed @60s``), None for the scenario's own."""
    if case is None:
        return None
    if not case:
        return "none"
    return "; ".join(f"{e['thruster']} {e['mode']}" + (f" x{e['scale']:g}" if "scale" in e else "") + f" @{e['t']:g}s"
                     for e in case)


def _dotted(raw: Mapping) -> dict:
    value = raw.get("set", {})
    if not isinstance(value, Mapping):
        raise ConfigError(f"field 'set': expected a mapping of dotted config paths to values, got "
                          f"{format_value(value)}; e.g. set: {{controller.rate_hz: 50}}")
    for key in value:
        if not isinstance(key, str) or not key or any(not p for p in key.split(".")):
            raise ConfigError(f"field 'set': {key!r} is not a dotted config path; e.g. controller.rate_hz")
        if key.split(".")[0] in ("seed", "preset", "floor", "scenario"):
            raise ConfigError(f"field 'set': {key!r} is an axis of the campaign; give it as "
                              f"'{ {'seed': 'seeds'}.get(key, key + 's') }' instead")
    return _overrides(value)


def _batch_size(raw: Mapping) -> int | None:
    value = raw.get("batch_size", "auto")
    if value == "auto":
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError(f"field 'batch_size': expected a positive integer or 'auto', got {format_value(value)}")
    return value


def _diverged(raw: Mapping) -> float:
    value = raw.get("diverged_e_xy", 0.5)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
        raise ConfigError(f"field 'diverged_e_xy': expected a distance > 0 in metres, got {format_value(value)}; "
                          "e.g. diverged_e_xy: 0.5")
    return float(value)


def _scenario(name: str, base_dir: Path | None) -> str:
    if base_dir is not None and name.endswith((".yaml", ".yml")):
        candidate = base_dir / name
        if candidate.is_file():
            return str(candidate)
        if not Path(name).is_file():
            raise ConfigError(f"field 'scenarios': scenario file {name!r} not found (looked in {base_dir} and the "
                              "working directory); give a built-in name (circle, line, semicircle) or a YAML path")
    return name


def run_id(config: Mapping, reality: Mapping) -> str:
    """A hash of a run's resolved config, its reality and the flatfloor version (16 hex digits)."""
    text = json.dumps({"config": config, "reality": reality, "flatfloor": __version__}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def parse_campaign(raw: Any, source: str = "campaign", base_dir: str | Path | None = None) -> Campaign:
    """Check a campaign mapping and expand it into runs (see the module docstring).

    Raises
    ------
    ConfigError
        ``"<source>: field '<name>': <what is wrong>; <the fix>"``, before anything runs.
    """
    try:
        return _parse(raw, source, None if base_dir is None else Path(base_dir))
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from exc


def _parse(raw: Any, source: str, base_dir: Path | None) -> Campaign:
    if not isinstance(raw, Mapping):
        raise ConfigError(f"expected a mapping of campaign fields {list(CAMPAIGN_KEYS)}, got {format_value(raw)}")
    unknown = sorted(set(raw) - set(CAMPAIGN_KEYS))
    if unknown:
        raise ConfigError(f"unknown field(s) {unknown}; allowed: {list(CAMPAIGN_KEYS)}")
    if "seeds" not in raw:
        raise ConfigError(f"field 'seeds' is missing; {_SEEDS_FIX}")
    name = raw.get("name", Path(source).stem)
    if not isinstance(name, str) or not name:
        raise ConfigError(f"field 'name': expected a non-empty string, got {format_value(name)}")
    scenarios = {s: _scenario(s, base_dir) for s in _names(raw, "scenarios", ["circle"])}
    floors = _names(raw, "floors", ["default"])
    presets = _names(raw, "presets", ["default"])
    overrides = _dotted(raw)
    grid = raw.get("grid", {})
    if isinstance(grid, Mapping) and any(isinstance(k, str) and "floor" in [p.strip() for p in k.split(",")]
                                         for k in grid):
        raise ConfigError("field 'grid': 'floor' is an axis of the campaign; list the floors in 'floors', "
                          "not in the grid")
    seeds = parse_seeds(raw["seeds"], "field 'seeds'")
    reality_axis = _reality(raw, base_dir)
    reality_preset, reality_seeds = reality_axis or ("scenario", [-1])  # -1: the scenario's own reality
    faults = _faults(raw)
    criteria = parse_criteria(raw.get("criteria", []))
    campaign = Campaign(name=name, source=source, raw=dict(raw), grid_keys=[], criteria=criteria,
                        diverged_e_xy=_diverged(raw), batch_size=_batch_size(raw))
    ids: dict[str, str] = {}
    for scenario_name, scenario in scenarios.items():
        for preset in presets:
            where = f"scenario {scenario!r}, preset {preset!r}"
            try:
                base = resolve_config(scenario, preset=preset, overrides=overrides)
            except ConfigError as exc:
                raise ConfigError(f"{where} with 'set' {format_value(raw.get('set', {}))}: {exc}") from exc
            try:
                checked = _check_grid(grid, None, base)
            except ConfigError as exc:
                raise ConfigError(f"field 'grid': {exc}") from exc
            points = _points(checked)
            campaign.grid_keys = list(points[0])
            for floor in floors:
                for point in points:
                    params = {"scenario": scenario_name, "preset": preset, "floor": floor,
                              **{k: v for k, v in point.items()}}
                    label = ", ".join(f"{k}={format_value(v)}" for k, v in params.items())
                    config = _apply(base, {**point, "floor": floor})
                    try:
                        _check_buildable(config)
                    except Exception as exc:  # noqa: BLE001 - any failure to build is the file's fault
                        raise _refuse(f"group {label}", exc) from exc
                    for case, r_seed in ((c, r) for c in faults for r in reality_seeds):
                        drawn: dict[str, Any] = {} if reality_axis is None else {
                            "reality": {"preset": reality_preset, "seed": r_seed}}
                        if case is not None:
                            drawn["faults"] = case
                        reality = {"preset": reality_preset, "seed": r_seed}
                        fault_label = _fault_label(case)
                        group = label + (f", reality={Path(reality_preset).stem}"
                                         if reality_axis is not None and reality_preset != "ideal" else "")
                        group += f", faults={fault_label}" if fault_label is not None else ""
                        for seed in seeds:
                            run_config = resolve_config(scenario, preset=preset,
                                                        overrides=deep_merge(overrides, _overrides(
                                                            {**point, "floor": floor, "seed": seed}) | drawn))
                            rid = run_id(run_config, reality)
                            if rid in ids:
                                raise ConfigError(f"runs {ids[rid]!r} and {group!r} seed {seed} resolve to the same "
                                                  "config; remove the duplicate value")
                            ids[rid] = f"{group} seed {seed}"
                            campaign.runs.append(RunSpec(rid, group, {**params, "faults": fault_label or "scenario",
                                                                      "reality": run_config["reality"]["preset"],
                                                                      "reality_seed": run_config["reality"]["seed"],
                                                                      "seed": seed}, run_config))
    return campaign


def load_campaign(path: str | Path) -> Campaign:
    """Read and check a campaign YAML file (:func:`parse_campaign`)."""
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ConfigError(f"campaign file {path}: cannot be read ({exc.strerror})") from exc
    except yaml.YAMLError as exc:
        raise ConfigError(f"campaign file {path}: not valid YAML ({exc})") from exc
    return parse_campaign(raw, f"campaign file {path}", base_dir=path.parent)

"""Run configs: built-in defaults, a preset, a scenario file and command-line
overrides, merged in that order into one fully resolved mapping.

A run config (YAML)::

    scenario: circle          # built-in waypoint set (circle | line | semicircle) ...
    waypoints: [...]          # ... or the waypoints themselves (see `flatfloor plan`)
    floor: default            # flat | default | path/to/map.png
    seed: 0
    platform: default         # or a path to a platform YAML
    plant: {dt: 0.001, backend: native}     # backend: native | mujoco
    sensors: {rate_hz: 100, sigma_position: 0.001, ...}
    planner: {name: collocation, knots_per_segment: 21, R: 1.0}
    controller: {name: tvlqr, ...}          # from the preset unless given
    allocator: {name: pairs}
    modulator: {name: sigma_delta, ...}
    observer: {name: kalman, ...}
    guards: {max_position_error_m: 0.25, ...}   # divergence and size limits (flatfloor.system.guards)
    bag: {enabled: true, epoch: start}          # the run's ROS 2 bag (flatfloor.io.bagoptions)
"""

from __future__ import annotations

import copy
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from flatfloor.core.errors import ConfigError

__all__ = ["PRESETS", "BASE_CONFIG", "TOP_LEVEL_KEYS", "load_preset", "resolve_config", "deep_merge"]

PRESETS = ("default", "paper")

BASE_CONFIG: dict[str, Any] = {
    "scenario": "circle",
    "floor": "default",
    "seed": 0,
    "platform": "default",
    "plant": {"dt": 0.001, "backend": "native"},
    "sensors": {},
    "planner": {"name": "collocation", "knots_per_segment": 21},
}

TOP_LEVEL_KEYS = frozenset(
    {"scenario", "waypoints", "floor", "seed", "platform", "plant", "sensors", "planner", "controller",
     "allocator", "modulator", "observer", "preset", "description", "case", "guards", "bag",
     "platform_source", "flatfloor_version", "run_format"}
)
SECTIONS = ("plant", "sensors", "planner", "controller", "allocator", "modulator", "observer", "guards", "bag")


def deep_merge(base: dict, override: dict) -> dict:
    """``base`` updated by ``override``; nested mappings merge, a ``name`` change in a
    component section replaces the section (options of one class mean nothing to another)."""
    out = copy.deepcopy(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            if "name" in value and value["name"] != out[key].get("name"):
                out[key] = copy.deepcopy(value)
            else:
                out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def load_preset(name: str) -> dict:
    """A shipped preset (``default`` or ``paper``) or a YAML file of sections."""
    if name in PRESETS:
        ref = resources.files("flatfloor") / "data" / "presets" / f"{name}.yaml"
        return yaml.safe_load(ref.read_text())
    path = Path(name)
    if not path.is_file():
        raise ConfigError(f"preset {name!r}: not a shipped preset {list(PRESETS)} nor a YAML file")
    return _read_yaml(path, "preset")


def _read_yaml(path: Path, what: str) -> dict:
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ConfigError(f"{what} file {path}: cannot be read ({exc.strerror})") from exc
    except yaml.YAMLError as exc:
        raise ConfigError(f"{what} file {path}: not valid YAML ({exc})") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{what} file {path}: expected a mapping of config sections")
    return data


def _check(config: dict, where: str) -> None:
    unknown = sorted(set(config) - TOP_LEVEL_KEYS)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(TOP_LEVEL_KEYS)}")
    for section in SECTIONS:
        if section in config and not isinstance(config[section], dict):
            raise ConfigError(f"{where}: '{section}' must be a mapping of options, got {config[section]!r}")


def resolve_config(
    scenario: str | Path | dict = "circle",
    *,
    preset: str | None = None,
    overrides: dict | None = None,
) -> dict:
    """Merge defaults, the preset, the scenario (a built-in name, a YAML path or a
    mapping) and ``overrides`` (e.g. ``{"floor": "flat", "seed": 3}``)."""
    if isinstance(scenario, dict):
        scen = dict(scenario)
        where = "scenario"
    elif str(scenario).endswith((".yaml", ".yml")) or Path(str(scenario)).is_file():
        path = Path(scenario)
        scen = _read_yaml(path, "scenario")
        scen.setdefault("scenario", str(path))
        where = f"scenario file {path}"
    else:
        scen = {"scenario": str(scenario)}
        where = "scenario"
    _check(scen, where)
    overrides = dict(overrides or {})
    _check(overrides, "overrides")
    preset_name = overrides.get("preset") or preset or scen.get("preset") or "default"
    preset_data = load_preset(preset_name)
    preset_data.pop("description", None)
    _check(preset_data, f"preset {preset_name!r}")
    config = deep_merge(BASE_CONFIG, preset_data)
    config = deep_merge(config, scen)
    config = deep_merge(config, overrides)
    config["preset"] = preset_name
    if "waypoints" in config:
        config["scenario"] = scen.get("scenario", "custom")
    seed = config["seed"]
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"seed must be a non-negative integer, got {seed!r}")
    return config

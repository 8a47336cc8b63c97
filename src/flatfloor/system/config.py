"""Run configs: a preset, a scenario file and command-line overrides, merged in that
order and validated into one fully resolved mapping (:func:`resolve_config`).

A run config (YAML)::

    scenario: circle          # built-in waypoint set (circle | line | semicircle | square) ...
    waypoints: [...]          # ... or the waypoints themselves (see `flatfloor plan`)
    floor: default            # flat | default | path/to/map.png
    seed: 0
    platform: default         # a shipped name (freeflyer, hex12, nowheel8) or a platform YAML path
    plant: {dt: 0.001, backend: native}     # PlantConfig's keys; backend: native | mujoco
    reality: {preset: hardware, seed: 3}    # the true platform, drawn (flatfloor.sim.reality); default ideal
    sensors: {rate_hz: 100, sigma_position: 0.001, ...}   # SensorConfig's keys
    planner: {name: collocation, knots_per_segment: 21, R: 1.0}
    controller: {name: tvlqr, ...}          # from the preset unless given
    allocator: {name: auto}                 # optional; auto: pairs or bounded, from the thruster layout
    modulator: {name: sigma_delta, ...}
    observer: {name: kalman, ...}
    detector: {name: residual, ...}         # optional: thruster fault detection (estimation/fault_detector.py)
    faults: [{t: 60.0, thruster: T2, mode: stuck_closed}]   # faults of the true platform (sim/faults.py)
    guards: {max_position_error_m: 0.25, ...}   # divergence and size limits (flatfloor.system.guards)
    bag: {enabled: true, epoch: start}          # the run's ROS 2 bag (flatfloor.io.bagoptions)

Every default has one home: the plant's and the sensors' in their settings
dataclasses (:class:`~flatfloor.sim.plant.PlantConfig`,
:class:`~flatfloor.sim.sensors.SensorConfig`), a component's in its options model
(:mod:`flatfloor.system.registry`), the tracker's choice of components in the presets
(``data/presets/*.yaml``), the rest in :class:`RunConfig`. After resolution the config
holds every block's rate (``plant.dt``, ``sensors.rate_hz``, ``controller.rate_hz``,
``modulator.rate_hz``), each checked to divide the plant rate.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from flatfloor.core.errors import ConfigError
from flatfloor.core.yamlio import load_yaml, read_yaml
from flatfloor.sim.reality.spec import reality_section
from flatfloor.system.config_model import config_error, model_from_dataclass, validate_options
from flatfloor.system.registry import BUILTINS, KINDS, RATED_KINDS, check_rate, validate_section

__all__ = ["PRESETS", "PLANT_BACKENDS", "SECTIONS", "TOP_LEVEL_KEYS", "RunConfig", "load_preset",
           "resolve_config", "validate_config", "deep_merge", "platform_of"]

PRESETS = ("default", "paper")
PLANT_BACKENDS = ("native", "mujoco")
SECTIONS = ("plant", "sensors", *KINDS)
"""Top-level keys that are mappings of options."""
REQUIRED_KINDS = ("planner", "controller", "modulator", "observer")
"""Component kinds every run names (the allocator is optional)."""


class RunConfig(BaseModel):
    """The top level of a run config: what to run, where, with which seed. The
    sections (plant, sensors, components) are checked by their own models."""

    model_config = ConfigDict(extra="forbid")

    scenario: str = "circle"
    """A built-in waypoint set (circle | line | semicircle), a file's name, or a label."""
    waypoints: list[Any] | None = None
    """Waypoints given in the config itself (``[{t, x, y, ...}, ...]``)."""
    floor: str = "default"
    """``flat``, ``default`` or the path of a map PNG/YAML."""
    seed: int = 0
    """Seed of the run's one generator (non-negative)."""
    platform: str | dict[str, Any] = "default"
    """``default`` (the ESA platform), a platform YAML path, or its parameters (run folders)."""
    plant: dict[str, Any] = Field(default_factory=dict)
    sensors: dict[str, Any] = Field(default_factory=dict)
    planner: dict[str, Any] = Field(default_factory=lambda: {"name": "collocation"})
    controller: dict[str, Any] | None = None
    allocator: dict[str, Any] | None = None
    modulator: dict[str, Any] | None = None
    observer: dict[str, Any] | None = None
    detector: dict[str, Any] | None = None
    """The thruster fault detector (optional; :mod:`flatfloor.estimation.fault_detector`)."""
    faults: list[Any] | None = None
    """Thruster faults of the true platform: ``[{t, thruster, mode[, scale]}, ...]`` (:mod:`flatfloor.sim.faults`)."""
    preset: str | None = None
    description: str | None = None
    case: str | None = None
    platform_source: str | None = None
    flatfloor_version: str | None = None
    run_format: int | str | None = None
    schedule: dict[str, Any] | None = None
    """Every block's rate and period, as a run folder records it (derived, never an input)."""
    pulses: list[Any] | None = None
    """The open-loop pulse table a ``simulate`` run folder records."""
    guards: dict[str, Any] | None = None
    """Divergence bounds and size limits (:class:`flatfloor.system.guards.GuardConfig`)."""
    bag: dict[str, Any] | None = None
    """The run's ROS 2 bag: ``enabled``, ``epoch`` (:class:`flatfloor.io.bagoptions.BagOptions`)."""
    reality: str | dict[str, Any] | None = None
    """The reality the plant runs (:mod:`flatfloor.sim.reality`): a preset (``ideal``,
    ``hardware``), a reality YAML file, or a mapping ``{preset, seed, <effect>: ...}``."""

    @field_validator("seed", mode="before")
    @classmethod
    def _seed(cls, value: Any) -> Any:
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ValueError(f"seed must be a non-negative integer, got {value!r}")
        return value


TOP_LEVEL_KEYS = frozenset(RunConfig.model_fields)


def _base_config() -> dict[str, Any]:
    """The defaults of the top level (RunConfig's), before a preset."""
    defaults = RunConfig().model_dump(exclude_none=True)
    return {k: v for k, v in defaults.items() if not (isinstance(v, dict) and not v)}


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
        return load_yaml(ref.read_text(encoding="utf-8"), f"preset {name!r}")
    path = Path(name)
    if not path.is_file():
        raise ConfigError(f"preset {name!r}: not a shipped preset {list(PRESETS)} nor a YAML file")
    return _read_mapping(path, "preset")


def _read_mapping(path: Path, what: str) -> dict:
    data = read_yaml(path, what)
    if not isinstance(data, dict):
        raise ConfigError(f"{what} file {path}: expected a mapping of config sections")
    return data


def _check(config: Mapping[str, Any], where: str) -> None:
    """Top-level keys known, sections mappings (before merging)."""
    unknown = sorted(set(config) - TOP_LEVEL_KEYS)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(TOP_LEVEL_KEYS)}")
    for section in SECTIONS:
        if section in config and config[section] is not None and not isinstance(config[section], dict):
            raise ConfigError(f"{where}: '{section}' must be a mapping of options, got {config[section]!r}")


# --------------------------------------------------------------------------- sections


def _plant_model():
    from flatfloor.sim.plant import PlantConfig

    return PlantConfig, model_from_dataclass(PlantConfig, "PlantOptions")


def _sensors_model():
    from flatfloor.sim.sensors import SensorConfig

    return SensorConfig, model_from_dataclass(SensorConfig, "SensorOptions")


def _settings_section(section: Mapping[str, Any] | None, name: str, models, extra: dict[str, Any]) -> dict:
    """A plant or sensors section: types by the model derived from the settings
    dataclass, ranges by the dataclass's own ``from_dict``; ``extra`` are keys
    the section adds to the dataclass's (name -> allowed values)."""
    settings_cls, model = models
    options = dict(section or {})
    own = {k: options.pop(k) for k in list(options) if k in extra}
    unknown = sorted(set(options) - set(model.model_fields))
    if unknown:
        raise ConfigError(f"{name}: unknown key(s) {unknown}; allowed: {sorted([*model.model_fields, *extra])}")
    checked = validate_options(model, options, name)
    settings_cls.from_dict(checked)  # the dataclass's range checks, with its messages
    for key, allowed in extra.items():
        value = own.get(key, allowed[0])
        if value not in allowed:
            raise ConfigError(f"{name}.{key}: must be one of {list(allowed)}, got {value!r}")
        own[key] = value
    return {**checked, **own}


def _fill(section: dict, model, key: str) -> None:
    if key not in section:
        section[key] = model.model_fields[key].get_default(call_default_factory=True)


def _check_floor(floor: str) -> None:
    from flatfloor.model.floor import SHIPPED_FLOORS  # the one list of shipped maps

    if floor != "flat" and floor not in SHIPPED_FLOORS and not Path(floor).exists():
        names = ", ".join(repr(n) for n in ("flat", *SHIPPED_FLOORS))
        raise ConfigError(f"floor {floor!r}: not {names} or an existing map file; pass one of those")


def validate_config(config: Mapping[str, Any], where: str = "config") -> dict[str, Any]:
    """``config`` checked without building anything (no numba kernel compiled, no NLP
    made), with every block's rate filled in; raises ConfigError (PluginError for an
    unknown component) naming each bad field and the fix.

    Checks the top-level keys and their types (:class:`RunConfig`), the plant and
    sensors sections (their settings dataclasses), each component section against
    its options model (:func:`flatfloor.system.registry.validate_section`, with the
    platform for options it bounds), the platform file, and that every rate divides
    the plant rate.
    """
    from flatfloor.system.schedule import period_ticks

    if not isinstance(config, Mapping):
        raise ConfigError(f"{where}: expected a mapping of config keys, got {type(config).__name__}")
    _check(config, where)
    try:
        top = RunConfig.model_validate(dict(config))
    except ValidationError as exc:
        raise config_error(exc, where, sorted(TOP_LEVEL_KEYS), prefix="") from None
    out = {k: copy.deepcopy(v) for k, v in config.items()}
    plant_models = _plant_model()
    out["plant"] = _settings_section(config.get("plant"), "plant", plant_models, {"backend": PLANT_BACKENDS})
    _fill(out["plant"], plant_models[1], "dt")
    sensor_models = _sensors_model()
    out["sensors"] = _settings_section(config.get("sensors"), "sensors", sensor_models, {})
    out["reality"] = reality_section(config.get("reality"))
    _fill(out["sensors"], sensor_models[1], "rate_hz")
    loaded: list = []

    def platform() -> Any:  # loaded once, and only if a check needs it (the shipped one is known good)
        if not loaded:
            loaded.append(platform_of(out))
        return loaded[0]

    for kind in KINDS:
        section = config.get(kind, out.get(kind) if kind != "planner" else top.planner)
        if not section:
            if kind in REQUIRED_KINDS:
                raise ConfigError(f"{kind}: missing; name one in the preset or the config, e.g. "
                                  f"{kind}: {{name: {sorted(BUILTINS[kind])[0]}}} (built-ins: {sorted(BUILTINS[kind])})")
            out.pop(kind, None)
            continue
        out[kind] = validate_section(kind, section, platform=platform)
    dt = float(out["plant"]["dt"])
    for kind in ("sensors", *RATED_KINDS):
        rate = check_rate(out[kind]["rate_hz"], f"{kind}.rate_hz")
        period_ticks(rate, dt, kind)
    if out.get("detector"):
        _check_detector_rate(out["detector"], float(out["sensors"]["rate_hz"]))
    _check_floor(top.floor)
    if out.get("platform", "default") != "default" or out.get("faults"):
        platform()  # a platform file is checked by loading it
        if out.get("faults") is not None:
            from flatfloor.sim.faults import parse_faults

            out["faults"] = [f.to_dict() for f in parse_faults(out["faults"], platform())]
    return out


def _check_detector_rate(section: dict[str, Any], sensors_hz: float) -> None:
    """A detector updates on mocap samples: its rate must divide the sensors' rate; a
    detector whose options declare ``rate_hz`` but leave it out gets the default for
    these sensors (:func:`~flatfloor.estimation.fault_detector.default_detector_rate`),
    recorded in the config."""
    if "rate_hz" not in section:
        return
    rate = section["rate_hz"]
    if rate is None:
        from flatfloor.estimation.fault_detector import default_detector_rate

        section["rate_hz"] = default_detector_rate(sensors_hz)
        return
    rate = check_rate(rate, "detector.rate_hz")
    ratio = sensors_hz / rate
    if rate > sensors_hz or abs(ratio - round(ratio)) > 1e-9:
        raise ConfigError(f"detector.rate_hz = {rate:g} Hz must divide sensors.rate_hz = {sensors_hz:g} Hz (it "
                          f"updates on mocap samples); choose e.g. {sensors_hz / 2:g} or {sensors_hz:g} Hz")


def platform_of(config: Mapping[str, Any]):
    """The platform a config names: ``default``, a shipped short name (see
    :func:`flatfloor.model.platform.platform_names`), a YAML path, or its parameters
    (a run folder's config)."""
    from flatfloor.model.platform import Platform

    spec = config.get("platform", "default")
    if isinstance(spec, dict):
        return Platform.from_dict(spec, source=str(config.get("platform_source", "config")))
    if spec == "default":
        return Platform.default()
    return Platform.load(spec)


def resolve_config(
    scenario: str | Path | dict = "circle",
    *,
    preset: str | None = None,
    overrides: dict | None = None,
) -> dict:
    """Merge the defaults, the preset, the scenario (a built-in name, a YAML path or a
    mapping) and ``overrides`` (e.g. ``{"floor": "flat", "seed": 3}``), then validate
    (:func:`validate_config`): the result holds every block's rate."""
    if isinstance(scenario, dict):
        scen = dict(scenario)
        where = "scenario"
    elif str(scenario).endswith((".yaml", ".yml")) or Path(str(scenario)).is_file():
        path = Path(scenario)
        scen = _read_mapping(path, "scenario")
        if "name" in scen and "waypoints" in scen:  # a waypoint file's own label
            scen.setdefault("scenario", str(scen.pop("name")))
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
    if not isinstance(preset_data, dict):
        raise ConfigError(f"preset {preset_name!r}: expected a mapping of config sections")
    preset_data.pop("description", None)
    _check(preset_data, f"preset {preset_name!r}")
    config = deep_merge(_base_config(), preset_data)
    config = deep_merge(config, _reality_as_mapping(scen))
    config = deep_merge(config, _reality_as_mapping(overrides))
    config["preset"] = preset_name
    if "waypoints" in config:
        config["scenario"] = scen.get("scenario", "custom")
    return validate_config(config)


def _reality_as_mapping(layer: dict) -> dict:
    """``reality: NAME`` as ``reality: {preset: NAME}``, so that a later layer's
    ``reality.seed`` merges with an earlier layer's preset."""
    if isinstance(layer.get("reality"), str):
        return {**layer, "reality": {"preset": layer["reality"]}}
    return layer

"""Find components by name: built-ins, Python entry points, or a dotted path; and
each component's options model, so a config is validated without building anything.

A config section names its component and gives its options::

    controller: {name: tvlqr, rate_hz: 50, Q: [...]}
    observer:   {name: mypackage.filters:MyFilter, gain: 0.3}

``name`` is looked up, in order, among the built-ins of :data:`BUILTINS`, the entry
points of group ``flatfloor.<kind>s`` (e.g. ``flatfloor.observers``, declared in a
user's own ``pyproject.toml``), and finally as ``module:attr`` or ``module.attr``.
The class (or factory) is called as ``factory(context, **options)``.

Options models (:func:`options_model`), one source of truth per component:

- a built-in names its settings dataclass (or the class whose signature holds the
  options) in :data:`BUILTIN_OPTIONS`;
- a plug-in may declare ``Options``: a pydantic model or a settings dataclass;
- otherwise the model is derived from the constructor's signature after ``context``
  (type hints and defaults); a ``**options`` catch-all leaves the keys to the plug-in.

Importing a component's module is all validation does: nothing is built, no numba
kernel compiled, no NLP made.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable, Mapping
from functools import cache
from importlib.metadata import entry_points
from typing import Any

from pydantic import BaseModel

from flatfloor.core.errors import ConfigError, FlatfloorError, PluginError
from flatfloor.core.interfaces import BuildContext
from flatfloor.core.options import check_rate
from flatfloor.system.config_model import (
    OptionsModel,
    model_from_dataclass,
    model_from_signature,
    validate_options,
)

__all__ = ["KINDS", "TRACKER_KINDS", "RATED_KINDS", "BUILTINS", "BUILTIN_OPTIONS", "resolve_component",
           "options_model", "validate_section", "build_component", "check_rate"]

KINDS = ("planner", "controller", "allocator", "modulator", "observer", "detector")
"""Every kind of component a config names (the sections with a ``name``); the
allocator and the (fault) detector are optional."""

TRACKER_KINDS = ("controller", "allocator", "modulator", "observer")
"""The kinds of the tracker (closed loop), the ones ``flatfloor check`` checks."""

RATED_KINDS = ("controller", "modulator")
"""Component kinds that run at their own rate (``rate_hz``, Hz)."""

BUILTINS: dict[str, dict[str, str]] = {
    "planner": {"collocation": "flatfloor.system.factories:collocation_planner"},
    "controller": {"tvlqr": "flatfloor.control.tvlqr:TVLQRController", "mpc": "flatfloor.control.mpc:MPCController"},
    "allocator": {
        "clip": "flatfloor.control.allocation:ClipAllocator",
        "pairs": "flatfloor.control.allocation:PairAllocator",
        "nnls": "flatfloor.control.allocation:NNLSAllocator",
        "bounded": "flatfloor.control.allocation:BoundedAllocator",
        "auto": "flatfloor.control.allocation:auto_allocator",
    },
    "modulator": {
        "sigma_delta": "flatfloor.control.sigma_delta:SigmaDeltaModulator",
        "wrench_sigma_delta": "flatfloor.control.wrench_sigma_delta:WrenchSigmaDeltaModulator",
        "excitation": "flatfloor.control.excitation:ExcitationModulator",
    },
    "observer": {
        "kalman": "flatfloor.estimation.kalman:KalmanObserver",
        "raw": "flatfloor.estimation.raw:MeasurementObserver",
    },
    "detector": {"residual": "flatfloor.estimation.fault_detector:FaultDetector"},
}

BUILTIN_OPTIONS: dict[str, dict[str, str | None]] = {
    "planner": {"collocation": "flatfloor.planning.collocation:CollocationPlanner"},  # its signature after platform
    "controller": {"tvlqr": "flatfloor.control.tvlqr:TVLQRConfig", "mpc": "flatfloor.control.mpc:MPCConfig"},
    "allocator": {"clip": None, "pairs": "flatfloor.control.allocation:WheelShareConfig",
                  "nnls": "flatfloor.control.allocation:WheelShareConfig",
                  "bounded": "flatfloor.control.allocation:BoundedAllocator",  # its signature, then WheelShareConfig
                  "auto": "flatfloor.control.allocation:WheelShareConfig"},  # what pairs and bounded share
    "modulator": {"sigma_delta": "flatfloor.control.sigma_delta:SigmaDeltaConfig",
                  "wrench_sigma_delta": "flatfloor.control.wrench_sigma_delta:WrenchSigmaDeltaConfig",
                  "excitation": "flatfloor.control.excitation:ExcitationConfig"},
    "observer": {"kalman": "flatfloor.estimation.kalman:KalmanConfig", "raw": None},
    "detector": {"residual": "flatfloor.estimation.fault_detector:FaultDetectorConfig"},
}
"""Where each built-in's options are declared: a settings dataclass, a class whose
signature (after its first parameter) holds them, or None (no options)."""

_METHODS = {
    "planner": ("plan",),
    "controller": ("reset", "command"),
    "allocator": ("reset", "allocate"),
    "modulator": ("reset", "modulate"),
    "observer": ("reset", "predict", "update"),
    "detector": ("reset", "predict", "update"),
}


def _import(target: str, kind: str, name: str) -> Any:
    module_name, sep, attr = target.partition(":")
    if not sep:
        module_name, _, attr = target.rpartition(".")
    if not module_name or not attr:
        raise PluginError(f"{kind} '{name}': not a built-in ({sorted(BUILTINS[kind])}) nor 'module:Class'")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise PluginError(f"{kind} '{name}': cannot import module '{module_name}' ({exc}); is it installed?") from exc
    except Exception as exc:  # a plug-in module that fails on import is a finding, not a traceback
        raise PluginError(f"{kind} '{name}': importing module '{module_name}' failed "
                          f"({type(exc).__name__}: {exc})") from exc
    try:
        return getattr(module, attr)
    except AttributeError as exc:
        raise PluginError(f"{kind} '{name}': module '{module_name}' has no '{attr}'") from exc


def _check_kind(kind: str) -> None:
    if kind not in KINDS:
        raise PluginError(f"unknown component kind '{kind}'; kinds: {list(KINDS)}")


def resolve_component(kind: str, name: str) -> Callable[..., Any]:
    """The factory for component ``name`` of ``kind`` (see the module docstring)."""
    _check_kind(kind)
    if not isinstance(name, str) or not name:
        raise PluginError(f"{kind}.name must be a string: a built-in {sorted(BUILTINS[kind])}, an entry point or 'module:Class'")
    builtin = BUILTINS[kind].get(name)
    if builtin:
        return _import(builtin, kind, name)
    for ep in entry_points(group=f"flatfloor.{kind}s"):
        if ep.name == name:
            try:
                return ep.load()
            except Exception as exc:  # a broken plug-in must not look like a missing one
                raise PluginError(f"{kind} '{name}': entry point {ep.value} failed to load ({exc})") from exc
    if ":" not in name and "." not in name:
        raise PluginError(
            f"{kind} '{name}' is unknown: use a built-in {sorted(BUILTINS[kind])}, an entry point of group "
            f"'flatfloor.{kind}s', or a dotted path 'package.module:Class'"
        )
    return _import(name, kind, name)


def _model_of(source: Any, name: str) -> OptionsModel:
    if isinstance(source, type) and issubclass(source, BaseModel):
        return source
    if dataclasses.is_dataclass(source) and isinstance(source, type):
        return model_from_dataclass(source)
    return model_from_signature(source, skip=1, name=f"{name}Options")


@cache
def options_model(kind: str, name: str) -> OptionsModel:
    """The pydantic model of the options of component ``name`` of ``kind``."""
    _check_kind(kind)
    if name in BUILTIN_OPTIONS.get(kind, {}):
        target = BUILTIN_OPTIONS[kind][name]
        if target is None:
            return _model_of(lambda context: None, f"{kind}_{name}")
        return _model_of(_import(target, kind, name), f"{kind}_{name}")
    factory = resolve_component(kind, name)
    declared = getattr(factory, "Options", None)
    if declared is not None and (dataclasses.is_dataclass(declared) or
                                 (isinstance(declared, type) and issubclass(declared, BaseModel))):
        return _model_of(declared, name)
    return _model_of(factory, name)


def _class_rate(kind: str, name: str) -> float | None:
    """A plug-in's rate declared as a class attribute (``rate_hz = 10.0``)."""
    if name in BUILTINS[kind]:
        return None
    rate = getattr(resolve_component(kind, name), "rate_hz", None)
    return float(rate) if isinstance(rate, (int, float)) and not isinstance(rate, bool) else None


def validate_section(kind: str, section: Mapping[str, Any] | None, *, need_rate: bool = True,
                     platform: Callable[[], Any] | None = None) -> dict[str, Any]:
    """Section ``{name, **options}`` checked against the component's options model,
    without building it: the options converted to their types, ``name`` first, and
    for :data:`RATED_KINDS` a ``rate_hz`` (the model's default when not given; with
    ``need_rate`` a component whose rate is unknown before it is built is refused).
    A built-in's settings dataclass runs its own range checks, and with ``platform``
    (a loader of the platform, called only if needed) its ``check_platform(platform)``
    too, if it has one (options bounded by the platform, e.g. a pulse no shorter than
    the valves' minimum on-time).

    Raises PluginError (unknown component) or ConfigError (a bad option, by field)."""
    _check_kind(kind)
    if section is not None and not isinstance(section, Mapping):
        raise ConfigError(f"'{kind}' must be a mapping of options, got {section!r}")
    options = dict(section or {})
    name = options.pop("name", None)
    if name is None:
        raise PluginError(f"{kind}: the config section needs a 'name' (built-ins: {sorted(BUILTINS[kind])})")
    where = kind if name in BUILTINS[kind] else f"{kind} '{name}'"
    model = options_model(kind, name)
    given_rate = options.get("rate_hz")
    class_rate = _class_rate(kind, name) if kind in RATED_KINDS and "rate_hz" not in model.model_fields else None
    if class_rate is not None:
        options.pop("rate_hz", None)
    checked = validate_options(model, options, where)
    source = BUILTIN_OPTIONS[kind].get(name) if name in BUILTINS[kind] else None
    if source is not None:
        settings: type = _import(source, kind, name)
        if dataclasses.is_dataclass(settings):
            from flatfloor.core.options import make_config

            made = make_config(settings, checked, kind)  # the dataclass's own range checks, if it has any
            check_platform = getattr(made, "check_platform", None)
            if platform is not None and callable(check_platform):
                check_platform(platform)
    out: dict[str, Any] = {"name": name, **checked}
    if kind in RATED_KINDS:
        if class_rate is not None:
            if given_rate is not None and given_rate != class_rate:
                raise ConfigError(f"{kind}.rate_hz: {where} runs at its fixed {class_rate:g} Hz, got {given_rate!r}; "
                                  "leave rate_hz out or give that rate")
            out["rate_hz"] = class_rate
        elif "rate_hz" not in out:
            info = model.model_fields.get("rate_hz")
            if (info is None or info.is_required()) and not need_rate:
                return out
            if info is None or info.is_required():
                raise ConfigError(f"{kind}.rate_hz: {where} declares no rate; give {kind}.rate_hz (Hz), or declare "
                                  "rate_hz as a constructor option with a default or a class attribute")
            out["rate_hz"] = float(info.get_default(call_default_factory=True))
        check_rate(out["rate_hz"], f"{kind}.rate_hz")
    return out


def _factory_options(kind: str, name: str, section: dict[str, Any]) -> dict[str, Any]:
    """The keyword options the factory is called with (a class-attribute rate is not one)."""
    options = {k: v for k, v in section.items() if k != "name"}
    model = options_model(kind, name)
    if kind in RATED_KINDS and "rate_hz" not in model.model_fields and _class_rate(kind, name) is not None:
        options.pop("rate_hz", None)
    return options


def build_component(kind: str, section: dict | None, context: BuildContext) -> Any:
    """Build the component a config section names; ``section`` is ``{name: ..., **options}``,
    validated first (:func:`validate_section`)."""
    checked = validate_section(kind, section, need_rate=False, platform=lambda: context.platform)
    name = checked["name"]
    factory = resolve_component(kind, name)
    try:
        component = factory(context, **_factory_options(kind, name, checked))
    except FlatfloorError:
        raise
    except Exception as exc:  # a plug-in's constructor failing is reported, not a traceback
        raise PluginError(f"{kind} '{name}': its constructor raised {type(exc).__name__}: {exc}") from exc
    missing = [m for m in _METHODS[kind] if not callable(getattr(component, m, None))]
    if missing:
        raise PluginError(f"{kind} '{name}' lacks method(s) {missing} of the {kind} interface "
                          f"(has {sorted(m for m in dir(component) if not m.startswith('_'))})")
    if kind in RATED_KINDS:
        rate = getattr(component, "rate_hz", None)
        if not isinstance(rate, (int, float)) or rate <= 0:
            raise PluginError(f"{kind} '{name}' must have a positive 'rate_hz' attribute (Hz)")
        if "rate_hz" in checked and abs(rate - checked["rate_hz"]) > 1e-9 * checked["rate_hz"]:
            raise PluginError(f"{kind} '{name}' runs at {rate:g} Hz but its config says rate_hz = "
                              f"{checked['rate_hz']:g}; make the component honour its rate_hz option")
    return component

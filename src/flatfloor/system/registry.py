"""Find components by name: built-ins, Python entry points, or a dotted path.

A config section names its component and gives its options::

    controller: {name: tvlqr, rate_hz: 50, Q: [...]}
    observer:   {name: mypackage.filters:MyFilter, gain: 0.3}

``name`` is looked up, in order, among the built-ins of :data:`BUILTINS`, the entry
points of group ``flatfloor.<kind>s`` (e.g. ``flatfloor.observers``, declared in a
user's own ``pyproject.toml``), and finally as ``module:attr`` or ``module.attr``.
The class (or factory) is called as ``factory(context, **options)``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from importlib.metadata import entry_points
from typing import Any

from flatfloor.core.errors import PluginError
from flatfloor.core.interfaces import Allocator, BuildContext, Controller, Modulator, Observer

__all__ = ["KINDS", "BUILTINS", "resolve_component", "build_component"]

KINDS = ("planner", "controller", "allocator", "modulator", "observer")

BUILTINS: dict[str, dict[str, str]] = {
    "planner": {"collocation": "flatfloor.system.factories:collocation_planner"},
    "controller": {"tvlqr": "flatfloor.control.tvlqr:TVLQRController", "mpc": "flatfloor.control.mpc:MPCController"},
    "allocator": {
        "clip": "flatfloor.control.allocation:ClipAllocator",
        "pairs": "flatfloor.control.allocation:PairAllocator",
        "nnls": "flatfloor.control.allocation:NNLSAllocator",
    },
    "modulator": {
        "sigma_delta": "flatfloor.control.sigma_delta:SigmaDeltaModulator",
        "wrench_sigma_delta": "flatfloor.control.wrench_sigma_delta:WrenchSigmaDeltaModulator",
    },
    "observer": {
        "kalman": "flatfloor.estimation.kalman:KalmanObserver",
        "raw": "flatfloor.estimation.raw:MeasurementObserver",
    },
}

_PROTOCOLS = {"controller": Controller, "allocator": Allocator, "modulator": Modulator, "observer": Observer}
_METHODS = {
    "planner": ("plan",),
    "controller": ("reset", "command"),
    "allocator": ("reset", "allocate"),
    "modulator": ("reset", "modulate"),
    "observer": ("reset", "predict", "update"),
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
    try:
        return getattr(module, attr)
    except AttributeError as exc:
        raise PluginError(f"{kind} '{name}': module '{module_name}' has no '{attr}'") from exc


def resolve_component(kind: str, name: str) -> Callable[..., Any]:
    """The factory for component ``name`` of ``kind`` (see the module docstring)."""
    if kind not in KINDS:
        raise PluginError(f"unknown component kind '{kind}'; kinds: {KINDS}")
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


def build_component(kind: str, section: dict | None, context: BuildContext) -> Any:
    """Build the component a config section names; ``section`` is ``{name: ..., **options}``."""
    section = dict(section or {})
    name = section.pop("name", None)
    if name is None:
        raise PluginError(f"{kind}: the config section needs a 'name' (built-ins: {sorted(BUILTINS[kind])})")
    factory = resolve_component(kind, name)
    component = factory(context, **section)
    missing = [m for m in _METHODS[kind] if not callable(getattr(component, m, None))]
    if missing:
        raise PluginError(f"{kind} '{name}' lacks method(s) {missing} of the {kind} interface")
    if kind in ("controller", "modulator"):
        rate = getattr(component, "rate_hz", None)
        if not isinstance(rate, (int, float)) or rate <= 0:
            raise PluginError(f"{kind} '{name}' must have a positive 'rate_hz' attribute (Hz)")
    return component

"""Options models: the typed, pydantic form of a component's or a section's options.

One source of truth per component: a model is *derived* from what the component
already declares, never written a second time:

- a settings dataclass (``TVLQRConfig``, ``PlantConfig``, ...): its fields, type hints
  and defaults;
- a constructor signature (``CollocationPlanner``, a plug-in's ``__init__(context,
  gain: float = 0.3)``): its keyword parameters, hints and defaults;
- a pydantic model a plug-in declares as ``Options``, used as it is.

Validation turns pydantic's ``ValidationError`` into one :class:`ConfigError` whose
message names each field by its dotted path and what to give instead, e.g.
``controller.rate_hz: must be a number, got 'fast'``.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import typing
from collections.abc import Callable, Mapping
from typing import Any

import pydantic
from pydantic import BaseModel, ConfigDict, ValidationError

from flatfloor.core.errors import ConfigError

__all__ = ["OptionsModel", "model_from_dataclass", "model_from_signature", "validate_options", "config_error",
           "field_names", "plain"]

OptionsModel = type[BaseModel]
"""A pydantic model class whose fields are a section's options."""

_STRICT_FORBID = ConfigDict(extra="forbid", arbitrary_types_allowed=True, protected_namespaces=())
_OPEN = ConfigDict(extra="allow", arbitrary_types_allowed=True, protected_namespaces=())


def _loosen(hint: Any) -> Any:
    """A hint pydantic can check without refusing valid config values: arrays and
    other non-config types (``np.ndarray``, ``Platform``) accept anything, and are
    left to the component's own checks."""
    if dataclasses.is_dataclass(hint) and isinstance(hint, type):  # a nested settings block, e.g. sensors.imu
        return model_from_dataclass(hint)
    text = repr(hint)
    if "ndarray" in text or "numpy" in text:
        return Any
    try:
        pydantic.TypeAdapter(hint, config=ConfigDict(arbitrary_types_allowed=True))
    except (pydantic.PydanticSchemaGenerationError, pydantic.PydanticUserError, TypeError, NameError):
        return Any
    return hint


@functools.cache
def model_from_dataclass(cls: type, name: str | None = None) -> OptionsModel:
    """The options model of a settings dataclass: its fields, hints and defaults;
    unknown keys refused."""
    hints = typing.get_type_hints(cls)
    fields: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = pydantic.Field(default_factory=f.default_factory)
        else:
            default = ...
        hint = _loosen(hints.get(f.name, Any))
        if isinstance(hint, type) and issubclass(hint, BaseModel) and default is not ...:
            default = pydantic.Field(default_factory=hint)  # a nested block's defaults, as its own model fills them
        fields[f.name] = (hint, default)
    return pydantic.create_model(name or f"{cls.__name__}Options", __config__=_STRICT_FORBID, **fields)


def model_from_signature(factory: Callable[..., Any], skip: int = 1, name: str | None = None) -> OptionsModel:
    """The options model of ``factory(context, **options)`` (or ``cls(platform, ...)``):
    its parameters after the first ``skip`` positional ones, with hints and defaults.
    A ``**options`` catch-all makes the model open (keys checked by the component)."""
    target = factory.__init__ if inspect.isclass(factory) else factory
    try:
        signature = inspect.signature(target)
        hints = typing.get_type_hints(target)
    except (TypeError, ValueError, NameError):
        return pydantic.create_model(name or "Options", __config__=_OPEN)
    params = list(signature.parameters.values())
    if inspect.isclass(factory) and params and params[0].name == "self":
        params = params[1:]
    params = params[skip:]
    fields: dict[str, Any] = {}
    open_ = False
    for p in params:
        if p.kind is p.VAR_KEYWORD:
            open_ = True
            continue
        if p.kind is p.VAR_POSITIONAL:
            continue
        default = ... if p.default is p.empty else p.default
        fields[p.name] = (_loosen(hints.get(p.name, Any)), default)
    config = _OPEN if open_ else _STRICT_FORBID
    return pydantic.create_model(name or f"{getattr(factory, '__name__', 'Factory')}Options", __config__=config,
                                 **fields)


def field_names(model: OptionsModel) -> list[str]:
    """The options a model declares, sorted."""
    return sorted(model.model_fields)


def plain(value: Any) -> Any:
    """``value`` as plain config data: tuples become lists, recursively."""
    if isinstance(value, BaseModel):  # a nested block (e.g. sensors.imu) as its options
        return plain({k: getattr(value, k) for k in type(value).model_fields})
    if isinstance(value, Mapping):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    return value


_TAGS = {"float", "int", "str", "bool", "none", "list", "tuple", "dict", "literal", "function-after", "is-instance"}


def _is_union_tag(part: Any) -> bool:
    """A ``loc`` element naming a union member (``tuple[float, ...]``), not a field."""
    return isinstance(part, str) and ("[" in part or part in _TAGS)


def _describe(error: Mapping[str, Any]) -> str:
    kind = error["type"]
    ctx = error.get("ctx") or {}
    if kind in ("float_type", "float_parsing", "int_from_float"):
        return "must be a number" if kind != "int_from_float" else "must be a whole number"
    if kind in ("int_type", "int_parsing"):
        return "must be an integer"
    if kind in ("bool_type", "bool_parsing"):
        return "must be true or false"
    if kind in ("string_type",):
        return "must be a string"
    if kind in ("dict_type", "model_type", "mapping_type"):
        return "must be a mapping of options"
    if kind in ("list_type", "tuple_type", "sequence_type"):
        return "must be a list"
    if kind in ("value_error", "assertion_error") and ctx.get("error") is not None:
        return str(ctx["error"])  # a validator's own message
    if kind == "missing":
        return "is required; give it"
    if kind == "literal_error":
        return f"must be one of {ctx.get('expected')}"
    for op, word in (("greater_than", ">"), ("greater_than_equal", ">="), ("less_than", "<"),
                     ("less_than_equal", "<=")):
        if kind == op:
            bound = next(iter(ctx.values()), "?")
            return f"must be {word} {bound:g}" if isinstance(bound, (int, float)) else f"must be {word} {bound}"
    message = str(error.get("msg", kind))
    return message[0].lower() + message[1:] if message else kind


def config_error(exc: ValidationError, where: str, allowed: list[str] | None = None,
                 prefix: str | None = None) -> ConfigError:
    """``exc`` as one ConfigError: unknown keys with the allowed list, then each bad
    field as ``where.field: what it must be, got VALUE``; ``where`` is the section
    (``controller``, ``plant``, ``controller 'mypkg:Ctrl'``); field paths start with
    ``prefix`` (default: the section's kind; ``""`` for the top level)."""
    unknown: list[str] = []
    by_path: dict[str, tuple[list[str], Any, bool]] = {}
    section = where.split(" ")[0] if prefix is None else prefix
    for error in exc.errors():
        loc = [str(p) for p in error["loc"] if not _is_union_tag(p)]
        if error["type"] == "extra_forbidden":
            unknown.append(".".join(loc))
            continue
        path = ".".join(p for p in [section, *loc] if p) or where
        wants, got, missing = by_path.setdefault(path, ([], error.get("input"), error["type"] == "missing"))
        text = _describe(error)
        if text not in wants:  # a union: "must be a list or must be a number"
            wants.append(text)
    problems = []
    for path, (wants, got, missing) in by_path.items():
        if len(wants) == 1 and wants[0].startswith(path + " "):  # a validator's message that names the field
            problems.append(wants[0])
        else:
            problems.append(f"{path}: {' or '.join(wants)}" + ("" if missing else f", got {got!r}"))
    parts = []
    if unknown:
        noun = "option" if section in ("planner", "controller", "allocator", "modulator", "observer") else "key"
        parts.append(f"{where}: unknown {noun}(s) {sorted(unknown)}; allowed: {allowed or []}")
    parts.extend(problems)
    return ConfigError("; ".join(parts))


def validate_options(model: OptionsModel, options: Mapping[str, Any], where: str,
                     complete: bool = True) -> dict[str, Any]:
    """``options`` checked by ``model`` and converted to the field types (``50`` ->
    ``50.0`` for a float, tuples as lists): every field, defaults filled in
    (``complete``), or only the keys given. A ConfigError names every bad field."""
    try:
        checked = model.model_validate(dict(options))
    except ValidationError as exc:
        raise config_error(exc, where, field_names(model)) from None
    names = model.model_fields if complete else [k for k in model.model_fields if k in checked.model_fields_set]
    out = {k: getattr(checked, k) for k in names}
    out.update(checked.model_extra or {})
    return plain(out)

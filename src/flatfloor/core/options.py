"""Config sections turned into validated settings dataclasses (components, sensors, plant)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, TypeVar

from flatfloor.core.errors import ConfigError

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

__all__ = ["make_config"]

_T = TypeVar("_T", bound="DataclassInstance")


def make_config(cls: type[_T], options: Mapping[str, Any], section: str, noun: str = "option") -> _T:
    """Build a settings dataclass from config options, refusing unknown keys by name
    (``noun`` names them in the message: "option" for components, "key" for sections)."""
    allowed = set(cls.__dataclass_fields__)
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise ConfigError(f"{section}: unknown {noun}(s) {unknown}; allowed: {sorted(allowed)}")
    values: dict[str, Any] = {}
    for key, value in options.items():
        values[key] = tuple(value) if isinstance(value, list) else value
    try:
        return cls(**values)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{section}: {exc}") from exc

"""Config sections turned into validated settings dataclasses (components, sensors, plant)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, TypeVar

from flatfloor.core.errors import ConfigError

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

__all__ = ["make_config", "section_config"]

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
    except ConfigError:
        raise  # the dataclass's own check, which names the field already
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{section}: {exc}") from exc


def section_config(cls: type[_T], config: Mapping[str, Any], section: str) -> _T:
    """The settings dataclass ``cls`` of top-level section ``section`` of a resolved run
    config (defaults where it is absent); refuses a non-mapping and unknown keys by name."""
    value = config.get(section) or {}
    if not isinstance(value, Mapping):
        options = ", ".join(cls.__dataclass_fields__)
        raise ConfigError(f"{section} must be a mapping of options ({options}), got {value!r}")
    return make_config(cls, value, section, "key")

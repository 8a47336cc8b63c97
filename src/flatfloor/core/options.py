"""Config sections turned into validated settings dataclasses (components, sensors, plant)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, TypeVar

from flatfloor.core.errors import ConfigError

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

__all__ = ["check_rate", "is_number", "make_config", "section_config"]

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


def is_number(value: object) -> bool:
    """True for a finite real number (an int or float, not a bool)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def check_rate(rate: Any, where: str) -> float:
    """A block rate (Hz): a positive, finite number."""
    if not (is_number(rate) and rate > 0):
        raise ConfigError(f"{where}: must be > 0 (a rate in Hz that divides the plant rate, e.g. 10, 50, 100), "
                          f"got {rate!r}")
    return float(rate)

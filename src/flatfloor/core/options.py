"""Config sections turned into validated settings dataclasses (components, sensors, plant)."""

from __future__ import annotations

from flatfloor.core.errors import ConfigError

__all__ = ["make_config"]


def make_config(cls, options: dict, section: str, noun: str = "option"):
    """Build a settings dataclass from config options, refusing unknown keys by name
    (``noun`` names them in the message: "option" for components, "key" for sections)."""
    allowed = set(cls.__dataclass_fields__)
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise ConfigError(f"{section}: unknown {noun}(s) {unknown}; allowed: {sorted(allowed)}")
    values = {}
    for key, value in options.items():
        values[key] = tuple(value) if isinstance(value, list) else value
    try:
        return cls(**values)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{section}: {exc}") from exc

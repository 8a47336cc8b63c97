"""Component options: config sections turned into validated settings dataclasses."""

from __future__ import annotations

from ..errors import ConfigError

__all__ = ["make_config"]


def make_config(cls, options: dict, section: str):
    """Build a settings dataclass from config options, refusing unknown keys by name."""
    allowed = set(cls.__dataclass_fields__)
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise ConfigError(f"{section}: unknown option(s) {unknown}; allowed: {sorted(allowed)}")
    values = {}
    for key, value in options.items():
        values[key] = tuple(value) if isinstance(value, list) else value
    try:
        return cls(**values)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{section}: {exc}") from exc

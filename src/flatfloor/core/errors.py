"""Exceptions raised by flatfloor.

Every error a user can cause subclasses a builtin, so ``except ValueError`` still
works, and carries a message that names the field and the fix.
"""

from __future__ import annotations


class FlatfloorError(Exception):
    """Base class of all flatfloor errors."""


class ConfigError(FlatfloorError, ValueError):
    """A configuration file or value is malformed or out of range."""


class MapError(ConfigError):
    """A floor elevation map (PNG + YAML) cannot be used."""


class OutOfMapError(FlatfloorError, ValueError):
    """A point was queried outside the area an elevation map covers."""


class InfeasiblePlanError(FlatfloorError, ValueError):
    """A planning request cannot be met (refused before solving, or the solver failed)."""


class PluginError(ConfigError):
    """A component named in a config cannot be found or does not fit its interface."""

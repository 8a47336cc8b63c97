"""flatfloor: simulate an air-bearing platform on a flat floor and develop its controllers.

Public parts (more in the subpackages):

- :class:`Platform`: parameters and dynamics of the floating platform.
"""

from __future__ import annotations

from .errors import ConfigError, FlatfloorError, InfeasiblePlanError, MapError, OutOfMapError, PluginError
from .platform import Platform
from .signals import STATE_NAMES, U, X

__version__ = "0.1.0"

__all__ = [
    "Platform",
    "STATE_NAMES",
    "X",
    "U",
    "ConfigError",
    "FlatfloorError",
    "InfeasiblePlanError",
    "MapError",
    "OutOfMapError",
    "PluginError",
    "__version__",
]

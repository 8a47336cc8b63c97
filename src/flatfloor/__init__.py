"""flatfloor: simulate an air-bearing platform on a flat floor and develop its controllers.

Public parts (each also in its own module):

- :class:`Platform` (``flatfloor.platform``): parameters and dynamics of the platform.
- :class:`Floor` (``flatfloor.floor``): flat floor or elevation map, and its push.
- :class:`Plant`, :class:`PlantConfig` (``flatfloor.plant``): the true-state simulation.
- :class:`Sensors`, :class:`SensorConfig` (``flatfloor.sensors``): mocap and encoder.
- :class:`Trajectory` (``flatfloor.trajectory``) and the planners in
  :mod:`flatfloor.planning`; the tracker's components in :mod:`flatfloor.control`;
  the closed loop in :mod:`flatfloor.runtime`; runs in :mod:`flatfloor.experiments`.

The modules that compile numba kernels are imported on first use, so that
``import flatfloor`` and the command line start quickly.
"""

from __future__ import annotations

import importlib
from typing import Any

from .errors import ConfigError, FlatfloorError, InfeasiblePlanError, MapError, OutOfMapError, PluginError
from .platform import Platform
from .signals import STATE_NAMES, U, X

__version__ = "0.1.0"

_LAZY = {
    "Floor": "flatfloor.floor",
    "Plant": "flatfloor.plant",
    "PlantConfig": "flatfloor.plant",
    "Sensors": "flatfloor.sensors",
    "SensorConfig": "flatfloor.sensors",
    "Trajectory": "flatfloor.trajectory",
}

__all__ = [
    "Platform",
    *_LAZY,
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


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'flatfloor' has no attribute {name!r}")

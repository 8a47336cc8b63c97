"""flatfloor: simulate an air-bearing platform on a flat floor and develop its controllers.

Public parts (each also in its own module):

- :class:`Platform` (``flatfloor.model.platform``): parameters and dynamics of the platform.
- :class:`Floor` (``flatfloor.model.floor``): flat floor or elevation map, and its push.
- :class:`Plant`, :class:`PlantConfig` (``flatfloor.sim.plant``): the true-state simulation.
- :class:`Sensors`, :class:`SensorConfig` (``flatfloor.sim.sensors``): mocap and encoder.
- :class:`Trajectory` (``flatfloor.core.trajectory``) and the planners in
  :mod:`flatfloor.planning`; the tracker's components in :mod:`flatfloor.control`;
  the closed loop in :mod:`flatfloor.system`; runs in :mod:`flatfloor.experiments`.

The modules that compile numba kernels are imported on first use, so that
``import flatfloor`` and the command line start quickly.
"""

from __future__ import annotations

import importlib
from typing import Any

from flatfloor.core.errors import ConfigError, FlatfloorError, InfeasiblePlanError, MapError, OutOfMapError, PluginError
from flatfloor.core.signals import STATE_NAMES, U, X
from flatfloor.model.platform import Platform

__version__ = "0.1.0"

_LAZY = {
    "Floor": "flatfloor.model.floor",
    "Plant": "flatfloor.sim.plant",
    "PlantConfig": "flatfloor.sim.plant",
    "Sensors": "flatfloor.sim.sensors",
    "SensorConfig": "flatfloor.sim.sensors",
    "Trajectory": "flatfloor.core.trajectory",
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

"""Trajectory planning: waypoints in, a planned trajectory out.

Public parts:

- :class:`Planner` (protocol), :class:`Plan`, :class:`SegmentResult`: the interface any
  planner implements, and what it returns.
- :class:`CollocationPlanner`: the paper's planner (eq. (5)): minimum ``sum u'Ru``,
  Hermite-Simpson collocation, IPOPT through CasADi.
- :class:`Waypoints` and the paper's sets :func:`circle`, :func:`semicircle`,
  :func:`line`; :func:`from_yaml` for a user's list.
- :func:`scenario_waypoints` (``"circle"``, ``"line"``, ``"semicircle"``): the built-in
  sets by name.
"""

from __future__ import annotations

from flatfloor.planning.collocation import CollocationPlanner, min_time_double_integrator
from flatfloor.planning.protocol import Plan, Planner, ProgressCallback, SegmentFailedError, SegmentResult
from flatfloor.planning.waypoints import (
    SCENARIOS,
    Waypoints,
    circle,
    from_yaml,
    line,
    scenario_names,
    scenario_waypoints,
    semicircle,
)

__all__ = [
    "Planner",
    "Plan",
    "SegmentResult",
    "SegmentFailedError",
    "ProgressCallback",
    "CollocationPlanner",
    "min_time_double_integrator",
    "Waypoints",
    "circle",
    "semicircle",
    "line",
    "from_yaml",
    "SCENARIOS",
    "scenario_names",
    "scenario_waypoints",
]

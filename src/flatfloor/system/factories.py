"""Factories that adapt built-in classes to the registry's ``factory(context, **options)``."""

from __future__ import annotations

from flatfloor.core.errors import ConfigError
from flatfloor.core.interfaces import BuildContext
from flatfloor.planning.collocation import CollocationPlanner

__all__ = ["collocation_planner"]

_PLANNER_OPTIONS = (
    "knots_per_segment", "R", "cost_quadrature", "edge_margin", "warm_start", "ipopt_options", "floor_area",
)


def collocation_planner(context: BuildContext, **options) -> CollocationPlanner:
    """The Hermite-Simpson planner on the context's platform, bounded by its floor area."""
    unknown = sorted(set(options) - set(_PLANNER_OPTIONS))
    if unknown:
        raise ConfigError(f"planner 'collocation': unknown option(s) {unknown}; allowed: {sorted(_PLANNER_OPTIONS)}")
    floor_area = options.pop("floor_area", None)
    if floor_area is None and context.floor is not None:
        floor_area = context.floor.floor_area
    return CollocationPlanner(context.platform, floor_area, **options)

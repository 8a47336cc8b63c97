"""Factories that adapt built-in classes to the registry's ``factory(context, **options)``."""

from __future__ import annotations

from typing import Any

from flatfloor.core.interfaces import BuildContext
from flatfloor.planning.collocation import CollocationPlanner

__all__ = ["collocation_planner"]


def collocation_planner(context: BuildContext, **options: Any) -> CollocationPlanner:
    """The Hermite-Simpson planner on the context's platform, bounded by its floor area
    (unless ``floor_area`` is given). The options are :class:`CollocationPlanner`'s
    keyword parameters; the registry has checked them against its signature."""
    floor_area = options.pop("floor_area", None)
    if floor_area is None and context.floor is not None:
        floor_area = context.floor.floor_area
    return CollocationPlanner(context.platform, floor_area, **options)

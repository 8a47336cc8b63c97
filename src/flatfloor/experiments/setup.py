"""What a run config resolves to before anything is planned or run, and its planning:
the platform, floor, waypoints, sensor config and reality (:func:`build_setup`), and
the plan (:func:`plan_waypoints`).

Apart from :mod:`flatfloor.experiments.run` (which re-exports them) so that a process
that only plans (the output worker of ``flatfloor run``,
:mod:`flatfloor.experiments.outputs`) does not import the tracker.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from flatfloor.core.errors import ConfigError
from flatfloor.core.interfaces import BuildContext
from flatfloor.model.floor import Floor
from flatfloor.model.platform import Platform
from flatfloor.planning.protocol import Plan
from flatfloor.planning.waypoints import Waypoints, scenario_waypoints
from flatfloor.sim.reality import Reality, draw_reality, reality_spec
from flatfloor.sim.sensors.config import SensorConfig
from flatfloor.system.config import platform_of, validate_config
from flatfloor.system.registry import build_component

__all__ = ["Setup", "build_setup", "plan_figure_data", "plan_waypoints", "recorded_waypoints"]


@dataclass
class Setup:
    """The pieces a run config resolves to (before anything is planned or run)."""

    config: dict
    platform: Platform
    floor: Floor
    waypoints: Waypoints
    sensor_config: SensorConfig
    context: BuildContext
    reality: Reality
    """The true platform, floor and effects the plant and sensors run (never the tracker's)."""


def build_setup(config: dict) -> Setup:
    """Load the platform, the floor, the waypoints and the sensor config of a run.

    ``config`` is validated first (:func:`~flatfloor.system.config.validate_config`;
    a resolved config passes unchanged), so ``setup.config`` holds every block's rate.
    """
    config = validate_config(config)
    platform = platform_of(config)
    floor = Floor.load(str(config["floor"]))
    if config.get("waypoints") is not None:
        waypoints = Waypoints.from_dict({"name": config["scenario"], "waypoints": config["waypoints"]},
                                        source="config")
    else:
        waypoints = scenario_waypoints(str(config["scenario"]))
    sensor_config = SensorConfig.from_dict(config["sensors"])
    context = BuildContext(platform, sensor_config, float(config["plant"]["dt"]), floor)
    spec = reality_spec(config["reality"])
    base = platform if spec.platform is None else Platform.load(spec.platform)
    if spec.ideal and base != platform:
        raise ConfigError(f"reality.platform = {spec.platform!r} differs from the run's platform, but the reality "
                          "is ideal (the plant would run the tracker's platform); draw a reality or drop reality.platform")
    reality = draw_reality(spec, base, floor)
    return Setup(config, platform, floor, waypoints, sensor_config, context, reality)


def recorded_waypoints(setup: Setup) -> object:
    """The ``waypoints`` a run folder's config records: the config's own entry when it
    has one, else the scenario's rows."""
    if "waypoints" in setup.config:
        return setup.config["waypoints"]
    return setup.waypoints.to_dict()["waypoints"]


def plan_waypoints(setup: Setup, progress: Callable | None = None) -> tuple[Plan, float]:
    """Plan with the configured planner; returns the plan and its wall time (s)."""
    planner = build_component("planner", setup.config.get("planner"), setup.context)
    start = time.perf_counter()
    plan = planner.plan(setup.waypoints, progress=progress)
    return plan, time.perf_counter() - start


def plan_figure_data(plan: Plan) -> dict:
    """What the plan figure is drawn from, as ``plan.json`` holds it (arrays, not lists)."""
    data = {"t": plan.trajectory.t, "x": plan.trajectory.x, "u": plan.trajectory.u}
    if plan.waypoints is not None:
        data["waypoints"] = plan.waypoints.states
    return data

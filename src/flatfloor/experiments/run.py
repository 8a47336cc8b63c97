"""One experiment: plan the waypoints, track the plan in closed loop, write the run folder.

Everything is built from the resolved config (:func:`flatfloor.experiments.resolve_config`);
one seeded generator per run feeds every random draw, so a config and a seed give the
same run, bit for bit.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flatfloor.core.errors import ConfigError
from flatfloor.core.interfaces import BuildContext
from flatfloor.io.runfolder import write_metrics, write_run
from flatfloor.model.floor import Floor
from flatfloor.model.platform import Platform
from flatfloor.planning.protocol import Plan
from flatfloor.planning.waypoints import Waypoints, scenario_waypoints
from flatfloor.sim.plant import Plant, PlantConfig
from flatfloor.sim.sensors import SensorConfig, Sensors
from flatfloor.system.executor import LoopResult, run_closed_loop
from flatfloor.system.metrics import actuation_metrics, tracking_errors
from flatfloor.system.registry import build_component

__all__ = [
    "RunResult", "Setup", "build_setup", "make_plant", "plan_waypoints", "run_experiment", "run_metrics",
    "run_folder_config", "PLANT_BACKENDS",
]

PLANT_BACKENDS = ("native", "mujoco")


@dataclass
class Setup:
    """The pieces a run config resolves to (before anything is planned or run)."""

    config: dict
    platform: Platform
    floor: Floor
    waypoints: Waypoints
    sensor_config: SensorConfig
    context: BuildContext


@dataclass
class RunResult:
    """A finished run: where it was written, its metrics, its plan and logged series."""

    path: Path | None
    metrics: dict
    plan: Plan
    loop: LoopResult


def build_setup(config: dict) -> Setup:
    """Load the platform, the floor, the waypoints and the sensor config of a run."""
    spec = config.get("platform", "default")
    if isinstance(spec, dict):  # a run folder's config.yaml holds the parameters themselves
        platform = Platform.from_dict(spec, source=str(config.get("platform_source", "config")))
    elif spec == "default":
        platform = Platform.default()
    else:
        platform = Platform.from_file(spec)
    floor = Floor.load(str(config.get("floor", "default")))
    if "waypoints" in config:
        waypoints = Waypoints.from_dict({"waypoints": config["waypoints"]}, source="config")
    else:
        waypoints = scenario_waypoints(str(config.get("scenario", "circle")))
    sensor_config = SensorConfig.from_dict(config.get("sensors"))
    plant_dt = float(config.get("plant", {}).get("dt", 1e-3))
    context = BuildContext(platform, sensor_config, plant_dt, floor)
    return Setup(config, platform, floor, waypoints, sensor_config, context)


def make_plant(setup: Setup, rng: np.random.Generator | None = None):
    """The plant backend the config names (``plant.backend``: native | mujoco);
    ``rng`` is the run's generator (for per-pulse thrust noise)."""
    options = dict(setup.config.get("plant", {}))
    backend = options.pop("backend", "native")
    plant_config = PlantConfig.from_dict(options)
    if backend == "native":
        return Plant(setup.platform, setup.floor, plant_config, rng=rng)
    if backend == "mujoco":
        try:
            from flatfloor.sim.mujoco_plant import MujocoPlant
        except ImportError as exc:
            raise ConfigError(f"plant.backend 'mujoco' needs the 'viz' extra (pip install flatfloor[viz]): {exc}") from exc
        return MujocoPlant(setup.platform, setup.floor, plant_config)
    raise ConfigError(f"plant.backend must be one of {PLANT_BACKENDS}, got {backend!r}")


def run_metrics(config: dict, series: dict, stats, trajectory, wall_s: float, duration_s: float) -> dict:
    """The metrics of a tracking run: Table 2 errors over the trajectory, actuation
    counts, times, and what was run (seed, preset, scenario, floor)."""
    return {
        **tracking_errors(series["t"], series["x_true"], series["x_ref"], trajectory.t0, trajectory.tf),
        **actuation_metrics(stats, duration_s),
        "duration_s": duration_s,
        "plan_s": None,
        "controller_setup_s": None,
        "wall_s": wall_s,
        "real_time_factor": duration_s / wall_s if wall_s > 0 else float("inf"),
        "seed": int(config.get("seed", 0)),
        "preset": config.get("preset"),
        "scenario": config.get("scenario"),
        "floor": str(config.get("floor")),
        "plan_cost": None,
    }


def run_folder_config(setup: Setup) -> dict:
    """The config a run folder records: the resolved config with the platform's
    parameters, the floor's name and the waypoints written out."""
    resolved = dict(setup.config)
    resolved["platform"] = setup.platform.to_dict()
    resolved["platform_source"] = setup.platform.source
    resolved["floor"] = setup.floor.name if not setup.floor.is_flat else "flat"
    resolved.setdefault("waypoints", setup.waypoints.to_dict()["waypoints"])
    return resolved


def plan_waypoints(setup: Setup, progress: Callable | None = None) -> tuple[Plan, float]:
    """Plan with the configured planner; returns the plan and its wall time (s)."""
    planner = build_component("planner", setup.config.get("planner"), setup.context)
    start = time.perf_counter()
    plan = planner.plan(setup.waypoints, progress=progress)
    return plan, time.perf_counter() - start


def run_experiment(
    config: dict,
    out: str | Path | None = None,
    *,
    plan: Plan | None = None,
    plan_progress: Callable | None = None,
    progress: Callable[[float, float], None] | None = None,
    figures: bool = True,
) -> RunResult:
    """Plan (unless ``plan`` is given), track, and write the run folder ``out``.

    Parameters
    ----------
    config : dict
        A resolved config (:func:`~flatfloor.experiments.resolve_config`).
    out : path or None
        Run folder to write; None keeps everything in memory.
    plan : Plan, optional
        A plan made earlier for the same waypoints (its time is then reported as 0).
    plan_progress, progress : callables, optional
        Progress of planning ``(i, n, segment)`` and of tracking ``(sim_s, total_s)``.
    figures : bool
        Draw the figures into ``out/figures``.
    """
    setup = build_setup(config)
    plan_s = 0.0
    if plan is None:
        plan, plan_s = plan_waypoints(setup, plan_progress)
    trajectory = plan.trajectory
    ctx = setup.context
    controller = build_component("controller", config.get("controller"), ctx)
    allocator = build_component("allocator", config["allocator"], ctx) if config.get("allocator") else None
    modulator = build_component("modulator", config.get("modulator"), ctx)
    observer = build_component("observer", config.get("observer"), ctx)
    start = time.perf_counter()
    controller.reset(trajectory)
    controller_s = time.perf_counter() - start

    rng = np.random.default_rng(int(config.get("seed", 0)))
    sensors = Sensors(setup.sensor_config, rng)
    plant = make_plant(setup, rng)
    loop = run_closed_loop(plant, sensors, observer, controller, modulator, trajectory,
                           allocator=allocator, progress=progress)
    s = loop.series
    metrics = run_metrics(config, s, loop.stats, trajectory, loop.wall_s, loop.duration_s)
    metrics.update(plan_s=plan_s, controller_setup_s=controller_s, plan_cost=plan.total_cost)
    if isinstance(getattr(controller, "stats", None), dict):  # e.g. MPC: solves, fallbacks, solve times
        metrics["controller_stats"] = controller.stats
    path = None
    if out is not None:
        path = Path(out)
        write_run(path, run_folder_config(setup), s, metrics)
        plan.save(path / "plan.json")
        try:  # the run as a ROS 2 bag, RUN_DIR/bag (needs the 'ros' extra)
            from flatfloor.ros.bag import write_run_bag
        except ImportError as exc:
            import warnings

            warnings.warn(f"{path}: no ROS 2 bag written, the 'ros' extra is missing ({exc}); "
                          "pip install flatfloor[ros]", stacklevel=2)
        else:
            write_run_bag(path)
        if figures:
            from flatfloor.io.runfolder import read_run
            from flatfloor.viz.figures import plot_run

            plot_run(read_run(path))
        write_metrics(path, metrics)
    return RunResult(path, metrics, plan, loop)

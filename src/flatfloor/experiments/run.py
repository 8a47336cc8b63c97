"""One experiment: plan the waypoints, track the plan in closed loop, write the run folder.

Everything is built from the resolved config (:func:`flatfloor.experiments.resolve_config`);
the run's seed is split into one random stream per component
(:class:`flatfloor.sim.streams.RandomStreams`), so a config and a seed give the same
run, bit for bit, and one component's noise never shifts another's draws.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from flatfloor.core.errors import ConfigError
from flatfloor.core.messages import FaultDetection
from flatfloor.experiments.outputs import OutputWorker, bag_function, write_outputs
from flatfloor.experiments.setup import Setup, build_setup, plan_figure_data, plan_waypoints, recorded_waypoints
from flatfloor.io.bagoptions import BagOptions
from flatfloor.io.runfolder import check_out_path, staged_run, write_events, write_run
from flatfloor.model.platform import Platform, ReactionWheel
from flatfloor.planning.protocol import Plan
from flatfloor.sim.faults import FaultSchedule, ThrusterFault, parse_faults
from flatfloor.sim.plant import Plant, PlantConfig
from flatfloor.sim.reality import PlantEffects
from flatfloor.sim.sensors import Sensors
from flatfloor.sim.sensors.imu import floor_gravity
from flatfloor.sim.streams import RandomStreams
from flatfloor.system.config import PLANT_BACKENDS
from flatfloor.system.executor import LoopResult, run_closed_loop
from flatfloor.system.fault_response import FaultResponse
from flatfloor.system.guards import DivergenceGuard, GuardConfig, check_limits
from flatfloor.system.metrics import actuation_metrics, backtracking, mechanism_metrics, tracking_errors, wheel_metrics
from flatfloor.system.registry import build_component
from flatfloor.system.schedule import Schedule, check_block_rate

__all__ = [
    "RunResult", "Setup", "build_setup", "make_plant", "make_sensors", "plan_waypoints", "run_experiment", "run_metrics",
    "run_folder_config", "preflight", "fault_metrics", "PLANT_BACKENDS",
]

@dataclass
class RunResult:
    """A finished run: where it was written, its metrics, its plan and logged series."""

    path: Path | None
    metrics: dict
    plan: Plan
    loop: LoopResult


def make_plant(setup: Setup, rng: np.random.Generator | None = None):
    """The plant backend the config names (``plant.backend``: native | mujoco) on the
    setup's reality (true platform, floor and effects); ``rng`` is the run's ``plant``
    stream (for per-pulse thrust noise)."""
    options = dict(setup.config["plant"])
    backend = options.pop("backend")
    plant_config = PlantConfig.from_dict(options)
    reality = setup.reality
    faults = FaultSchedule(parse_faults(setup.config.get("faults"), setup.platform), reality.platform, plant_config.dt)
    if backend == "native":
        return Plant(reality.platform, reality.floor, plant_config, rng=rng, effects=reality.plant, faults=faults)
    if backend == "mujoco":
        try:
            from flatfloor.sim.mujoco_plant import MujocoPlant
        except ImportError as exc:
            raise ConfigError(f"plant.backend 'mujoco' needs the 'viz' extra (pip install flatfloor[viz]): {exc}") from exc
        if reality.plant != PlantEffects():
            raise ConfigError(f"plant.backend 'mujoco' does not model {reality.plant} (reality "
                              f"{reality.spec.preset!r}); use the native plant")
        return MujocoPlant(reality.platform, reality.floor, plant_config, faults=faults)
    raise ConfigError(f"plant.backend must be one of {PLANT_BACKENDS}, got {backend!r}")


def make_sensors(setup: Setup, streams: RandomStreams) -> Sensors:
    """The run's sensor suite, each sensor on its own stream of ``streams``, sampling the
    setup's reality (its motion-capture effects; the IMU's accelerometer does not sense
    the true floor's push, gravity along the slope)."""
    reality = setup.reality
    return Sensors(setup.sensor_config, streams, gravity=floor_gravity(reality.floor, reality.platform),
                   mocap_effects=reality.mocap)


def run_metrics(config: dict, series: dict, stats, trajectory, wall_s: float, duration_s: float,
                wheel: ReactionWheel) -> dict:
    """The metrics of a tracking run: Table 2 errors over the trajectory, loops back
    along the path, actuation counts, the reaction ``wheel``'s momentum and limits (the
    plant's wheel), times, and what was run (seed, preset, scenario, floor)."""
    return {
        **tracking_errors(series["t"], series["x_true"], series["x_ref"], trajectory.t0, trajectory.tf),
        **backtracking(series["t"], series["x_true"], trajectory),
        **actuation_metrics(stats, duration_s),
        **mechanism_metrics(series["t"], series["x_true"], series["x_ref"], wheel.max_speed),
        **wheel_metrics(series["t"], series["x_true"][:, 6], series["tau"], wheel),
        "duration_s": duration_s,
        "plan_s": None,
        "controller_setup_s": None,
        "wall_s": wall_s,
        "real_time_factor": duration_s / wall_s if wall_s > 0 else None,
        "seed": int(config.get("seed", 0)),
        "preset": config.get("preset"),
        "scenario": config.get("scenario"),
        "floor": str(config.get("floor")),
        "reality": (config.get("reality") or {}).get("preset", "ideal"),
        "reality_seed": (config.get("reality") or {}).get("seed", 0),
        "plan_cost": None,
    }


def fault_metrics(faults: tuple[ThrusterFault, ...], found: list[FaultDetection], safe_stop: dict | None,
                  series: dict, names: list[str]) -> dict:
    """What a run's metrics say of its faults: each detection ``found`` with the true
    fault it matches (the latest fault of that thruster before it; ``t_fault`` None: a
    false alarm) and, for a thruster that shows its fault only when fired (stuck closed,
    weak), when it was first commanded open after the fault (``t_first_command``); the
    false-alarm count, the faults never detected, and the ``safe_stop`` (if one ran)."""
    t, valves = series["t"], series["valves"]
    detected = []
    for d in found:
        true = [f for f in faults if f.thruster == d.name and f.t <= d.t_detected + 1e-9]
        match = true[-1] if true else None
        first = None
        if match is not None and match.mode != "stuck_open":
            fired = np.flatnonzero((t >= match.t - 1e-9) & valves[:, names.index(d.name)])
            first = float(t[fired[0]]) if fired.size else None
        detected.append({"thruster": d.name, "mode": d.mode, "t_fault": match.t if match else None,
                         "t_detected": d.t_detected, "true_mode": match.mode if match else None,
                         "delay_s": d.t_detected - match.t if match else None, "t_first_command": first,
                         "scale": d.scale})
    hit = {(d["thruster"], d["t_fault"]) for d in detected}
    missed = [f.to_dict() for f in faults if (f.thruster, f.t) not in hit]
    stop = dict(safe_stop) if safe_stop is not None else None
    if stop is not None:  # how well the hold held: drift from the pose held, largest turn rate
        held = t >= stop["t_start"] - 1e-9
        x = series["x_true"][held]
        stop["drift_m"] = float(np.max(np.hypot(x[:, 0] - stop["x_start"][0], x[:, 1] - stop["x_start"][1]),
                                       initial=0.0))
        stop["max_rate_deg_s"] = float(np.degrees(np.max(np.abs(x[:, 5]), initial=0.0)))
    return {"faults": [f.to_dict() for f in faults], "faults_detected": detected,
            "false_alarms": sum(d["t_fault"] is None for d in detected), "faults_missed": missed,
            "safe_stop": stop}


def fault_events(metrics: dict) -> list[dict]:
    """The run's fault events for ``events.jsonl`` (t, level, node, message)."""
    events = []
    for f in metrics.get("faults") or []:
        scale = f" (scale {f['scale']:g})" if f.get("scale") is not None else ""
        events.append({"t": f["t"], "level": "warn", "node": "plant", "kind": "fault",
                       "message": f"thruster {f['thruster']} fails {f['mode']}{scale}", **f})
    for d in metrics.get("faults_detected") or []:
        events.append({"t": d["t_detected"], "level": "warn", "node": "detector", "kind": "fault_detected",
                       "message": f"fault detected: thruster {d['thruster']} {d['mode']}", **d})
    stop = metrics.get("safe_stop")
    if stop:
        events.append({"t": stop["t_start"], "level": "error", "node": "executor", "kind": "safe_stop",
                       "message": stop["reason"], "t_end": stop["t_end"]})
    return sorted(events, key=lambda e: e["t"])


def run_folder_config(setup: Setup, schedule: Schedule) -> dict:
    """The config a run folder records: the resolved config with the platform's
    parameters, the floor's name, the waypoints and the loop's ``schedule`` (every
    block's rate and period in ticks) written out."""
    resolved = dict(setup.config)
    resolved["schedule"] = schedule.to_dict()
    resolved["platform"] = setup.platform.to_dict()
    resolved["platform_source"] = setup.platform.source
    resolved["floor"] = setup.floor.name if not setup.floor.is_flat else "flat"
    resolved["waypoints"] = recorded_waypoints(setup)
    return resolved


def preflight(setup: Setup, out: str | Path | None = None, *, overwrite: bool = False) -> None:
    """Checks made before any planning: the run folder can be written (``out``) and
    the run is within the limits of ``guards`` (duration, memory)."""
    if out is not None:
        check_out_path(out, overwrite=overwrite)
    guards = GuardConfig.from_config(setup.config)
    BagOptions.from_config(setup.config)
    controller_hz = float((setup.config.get("controller") or {}).get("rate_hz", 10.0))
    times = setup.waypoints.times
    k = int(np.argmin(np.diff(times)))
    if times[k + 1] - times[k] < 1.0 / controller_hz - 1e-12:
        raise ConfigError(
            f"waypoints: segment {k} (t = {times[k]:g} s to {times[k + 1]:g} s) lasts {times[k + 1] - times[k]:g} s, "
            f"shorter than one controller period {1.0 / controller_hz:g} s (controller.rate_hz = {controller_hz:g}); "
            "space the waypoint times further apart"
        )
    check_limits(guards, setup.waypoints.tf - setup.waypoints.t0, setup.sensor_config.rate_hz, controller_hz)


def run_experiment(
    config: dict,
    out: str | Path | None = None,
    *,
    plan: Plan | None = None,
    plan_s: float | None = None,
    controller=None,
    plan_progress: Callable | None = None,
    progress: Callable[[float, float], None] | None = None,
    figures: bool = True,
    overwrite: bool = False,
    model: Platform | None = None,
    outputs: OutputWorker | None = None,
) -> RunResult:
    """Plan (unless ``plan`` is given), track, and write the run folder ``out``.

    The folder is written atomically (:func:`flatfloor.io.runfolder.staged_run`),
    also when the run ends early: ``metrics['status']`` says how it ended (``ok``,
    ``diverged``, ``interrupted``; see :data:`flatfloor.system.guards.RUN_STATUSES`)
    and ``metrics['status_reason']`` why.

    Parameters
    ----------
    config : dict
        A resolved config (:func:`~flatfloor.experiments.resolve_config`).
    out : path or None
        Run folder to write; None keeps everything in memory.
    plan : Plan, optional
        A plan made earlier for the same waypoints, with its wall time ``plan_s``
        (default 0).
    controller : Controller, optional
        The configured controller, already reset on ``plan.trajectory`` (shared by runs
        of one plan, :func:`flatfloor.experiments.sweep.shared_controller`; its set-up
        time is then reported as 0). Needs ``plan``.
    plan_progress, progress : callables, optional
        Progress of planning ``(i, n, segment)`` and of tracking ``(sim_s, total_s)``.
    figures : bool
        Draw the figures into ``out/figures``.
    overwrite : bool
        Replace an existing non-empty ``out`` whole (else it is refused).
    model : Platform, optional
        The platform the planner and tracker are built with, in place of the config's;
        the reality is still drawn around the config's (e.g. an identified platform file
        tracking the same hardware instance as the nominal one).
    outputs : OutputWorker, optional
        A worker started before the run (:func:`flatfloor.experiments.outputs.output_worker`)
        to write the bag and draw the figures; by default they are made in this process
        (and one it forks) once the run is done.
    """
    started_ns = time.time_ns()
    if controller is not None and plan is None:
        raise ConfigError("run_experiment: a shared controller needs the plan it was reset on; pass plan= too")
    setup = build_setup(config)
    if model is not None:
        setup = replace(setup, platform=model, context=replace(setup.context, platform=model))
    Schedule.from_config(config, 0.0)  # refuse bad rates before planning
    preflight(setup, out, overwrite=overwrite)
    if plan is None:
        plan, plan_s = plan_waypoints(setup, plan_progress)
    trajectory = plan.trajectory
    ctx = setup.context
    shared = controller is not None
    if not shared:
        controller = build_component("controller", config.get("controller"), ctx)
    allocator = build_component("allocator", config["allocator"], ctx) if config.get("allocator") else None
    modulator = build_component("modulator", config.get("modulator"), ctx)
    observer = build_component("observer", config.get("observer"), ctx)
    detector = build_component("detector", config["detector"], ctx) if config.get("detector") else None
    start = time.perf_counter()
    if not shared:
        controller.reset(trajectory)
    controller_s = time.perf_counter() - start

    schedule = Schedule.from_config(config, trajectory.duration)
    check_block_rate(schedule, "controller", controller)
    check_block_rate(schedule, "modulator", modulator)
    streams = RandomStreams(int(config.get("seed", 0)))
    sensors = make_sensors(setup, streams)
    plant = make_plant(setup, streams.generator("plant"))
    guard = DivergenceGuard(GuardConfig.from_config(config), trajectory, 1.0 / setup.sensor_config.rate_hz,
                            setup.floor.floor_area)
    response = None
    if detector is not None:
        cfg = getattr(detector, "config", None)
        response = FaultResponse(detector, setup.platform, (allocator, modulator, observer),
                                 max_counter_duty=getattr(cfg, "max_counter_duty", 0.7),
                                 hold_s=getattr(cfg, "safe_stop_hold_s", 10.0),
                                 on_hold=lambda hold: guard.retarget(hold, position=False))
    on_rows = None
    if outputs is not None and out is not None:
        if figures:  # plan.png drawn while the loop runs
            outputs.draw_plan(plan_figure_data(plan), recorded_waypoints(setup))
        if BagOptions.from_config(setup.config).enabled:  # and the bag written from its rows
            on_rows = outputs.stream_bag(out, run_folder_config(setup, schedule), trajectory, started_ns)
    loop = run_closed_loop(plant, sensors, observer, controller, modulator, trajectory, schedule,
                           allocator=allocator, progress=progress,
                           stop=guard, response=response, on_rows=on_rows)
    s = loop.series
    metrics = run_metrics(config, s, loop.stats, trajectory, loop.wall_s, loop.duration_s, plant.platform.wheel)
    if detector is not None or config.get("faults"):
        metrics.update(fault_metrics(parse_faults(config.get("faults"), setup.platform),
                                     response.detections if response is not None else [],
                                     response.safe_stop if response is not None else None, s,
                                     [t.name for t in setup.platform.thrusters]))
    metrics.update(plan_s=plan_s or 0.0, controller_setup_s=controller_s, plan_cost=plan.total_cost,
                   status=loop.status, status_reason=loop.reason, started_unix_ns=started_ns)
    if isinstance(getattr(controller, "stats", None), dict):  # e.g. MPC: solves, fallbacks, solve times
        metrics["controller_stats"] = controller.stats
    path = None
    if out is not None:
        path = Path(out)
        write_run_folder(path, setup, schedule, plan, s, metrics, figures=figures, overwrite=overwrite,
                         outputs=outputs)
    return RunResult(path, metrics, plan, loop)


def write_run_folder(path: Path, setup: Setup, schedule: Schedule, plan: Plan, series: dict, metrics: dict, *,
                     figures: bool = True, overwrite: bool = False, outputs: OutputWorker | None = None) -> None:
    """Write a tracking run's folder atomically: series, config, plan, bag (unless
    ``bag.enabled`` is false), figures and metrics. The bag and the figures are made
    from the staged folder's files (:func:`flatfloor.experiments.outputs.write_outputs`),
    by ``outputs`` when given (a worker started before the run), else here."""
    bag = BagOptions.from_config(setup.config)
    want_bag = bag.enabled and len(series["t"]) > 0
    want_figures = figures and len(series["t"]) > 0
    with staged_run(path, overwrite=overwrite) as tmp:
        write_run(tmp, run_folder_config(setup, schedule), series, metrics)
        events = fault_events(metrics)
        if events:
            write_events(tmp, events)
        if not setup.reality.ideal:  # truth/: the drawn platform, for the record (no controller reads it)
            setup.reality.write_truth(tmp, setup.platform)
        plan.save(tmp / "plan.json")
        if outputs is not None:
            if want_bag or want_figures:
                missing = outputs.write(tmp, bag=want_bag, figures=want_figures)
                if missing:
                    warnings.warn(f"{path}: {missing}", stacklevel=3)
            return
        write_bag = None
        if want_bag:  # the run as a ROS 2 bag, RUN_DIR/bag (needs the 'ros' extra)
            write_bag, missing = bag_function()
            if missing:
                warnings.warn(f"{path}: {missing}", stacklevel=3)
        write_outputs(tmp, write_bag, want_figures)

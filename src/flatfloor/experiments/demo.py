"""The simulator demo (``flatfloor simulate``): fire a couple of thrusters, spin the
wheel, drift on the floor; written as a run folder."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

import numpy as np

from flatfloor.core.errors import ConfigError
from flatfloor.core.signals import STATE_NAMES
from flatfloor.experiments.run import build_setup, make_plant, make_sensors
from flatfloor.io.runfolder import check_out_path, read_run, staged_run, write_run
from flatfloor.sim.streams import RandomStreams
from flatfloor.system.config import resolve_config
from flatfloor.system.executor import LoopResult
from flatfloor.system.open_loop import DEMO_SCHEDULE, open_loop_schedule, simulate_schedule

__all__ = ["DEMO_START", "run_demo"]

DEMO_START = (0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0)
"""Start state of the demo: at rest at (0, 1) m, on the default floor."""


def run_demo(
    out: str | Path | None,
    *,
    config: dict | None = None,
    floor: str | None = None,
    seed: int | None = None,
    duration: float = 30.0,
    figures: bool = True,
    progress: Callable[[float, float], None] | None = None,
    overwrite: bool = False,
) -> tuple[LoopResult, dict]:
    """Run the demo schedule on the platform, floor, plant and sensors of ``config``
    (a resolved config; default: the default one), ``floor`` and ``seed`` overriding
    it, for ``duration`` s (> 0); returns the logged run and its metrics, and writes
    ``out`` atomically (an existing non-empty folder only with ``overwrite``)."""
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not (
            math.isfinite(duration) and duration > 0):
        raise ConfigError(f"duration must be a positive number of seconds, got {duration!r}; e.g. --duration 30")
    if out is not None:
        check_out_path(out, overwrite=overwrite)
    overrides = {k: v for k, v in (("floor", floor), ("seed", seed)) if v is not None}
    config = resolve_config(overrides=overrides) if config is None else {**config, **overrides}
    setup = build_setup(config)
    seed = int(setup.config["seed"])
    streams = RandomStreams(seed)
    platform, the_floor = setup.platform, setup.floor
    plant = make_plant(setup, streams.generator("plant"))
    sensors = make_sensors(setup, streams)
    result = simulate_schedule(plant, sensors, np.array(DEMO_START), duration, DEMO_SCHEDULE, progress)
    x = result.series["x_true"]
    h = platform.angular_momentum(x)
    metrics = {
        "duration_s": result.duration_s,
        "wall_s": result.wall_s,
        "real_time_factor": result.duration_s / result.wall_s if result.wall_s > 0 else None,
        "final_state": dict(zip(STATE_NAMES, x[-1].tolist())),
        "distance_m": float(np.sum(np.hypot(*np.diff(x[:, :2], axis=0).T))),
        "angular_momentum_start": float(h[0]),
        "angular_momentum_end": float(h[-1]),
        "openings": int(result.stats.openings.sum()),
        "impulse_Ns": result.stats.impulse,
        "valve_violations": int(result.stats.valve_violations.sum()),
        "wheel_saturated_s": result.stats.wheel_saturated_s,
        "seed": seed,
        "status": "ok",
        "status_reason": None,
    }
    if out is not None:
        config = {
            "scenario": "simulate-demo",
            "description": "open-loop demo: +x push (T3+T6), spin (T0+T4), wheel torque, T1 alone, drift",
            "floor": the_floor.name if not the_floor.is_flat else "flat",
            "seed": seed,
            "platform": platform.to_dict(),
            "platform_source": platform.source,
            "sensors": asdict(setup.sensor_config),
            "plant": setup.config["plant"],
            "reality": setup.config["reality"],
            "pulses": [asdict(p) for p in DEMO_SCHEDULE],
            # No controller or modulator: the pulse table's command is sampled at the sensor rate.
            "schedule": open_loop_schedule(plant.dt, setup.sensor_config.rate_hz, duration).to_dict(),
        }
        with staged_run(out, overwrite=overwrite) as tmp:
            write_run(tmp, config, result.series, metrics)
            if not setup.reality.ideal:  # truth/: the drawn platform, as run_experiment writes it
                setup.reality.write_truth(tmp, platform)
            if figures:
                from flatfloor.viz.figures import plot_run

                plot_run(read_run(tmp))
    return result, metrics


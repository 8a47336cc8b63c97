"""The loop's schedule for a run config (what the nodes and the bag converter share;
no DDS here)."""

from __future__ import annotations

from flatfloor.core.interfaces import BuildContext
from flatfloor.core.trajectory import Trajectory
from flatfloor.experiments.run import Setup
from flatfloor.system.executor import Schedule
from flatfloor.system.registry import build_component

__all__ = ["block_rates", "loop_schedule"]


def block_rates(config: dict, context: BuildContext) -> tuple[float, float]:
    """Rates (Hz) of the controller and the modulator the config names (built to ask
    them: a block declares its own rate)."""
    controller = build_component("controller", config.get("controller"), context)
    modulator = build_component("modulator", config.get("modulator"), context)
    return float(controller.rate_hz), float(modulator.rate_hz)


def loop_schedule(setup: Setup, trajectory: Trajectory, rates: tuple[float, float]) -> Schedule:
    """The loop's schedule for tracking ``trajectory``, as
    :func:`flatfloor.system.executor.run_closed_loop` makes it."""
    ctx = setup.context
    return Schedule.for_blocks(ctx.plant_dt, setup.sensor_config.rate_hz, rates[0], rates[1], trajectory.duration)

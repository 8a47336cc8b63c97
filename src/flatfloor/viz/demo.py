"""A small synthetic run folder, for tests, benchmarks and trying the tools out.

The series are made up, not simulated: a reference on a circle, a "true" path that
wobbles about it, valve pulses on a fixed pattern and wheel torque steps. Only the
floor push is physical (the floor's wrench along the made-up path). The config says
so (``synthetic: true``).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from flatfloor.io.runfolder import write_run
from flatfloor.model.floor import Floor
from flatfloor.model.platform import Platform
from flatfloor.system.metrics import tracking_errors

__all__ = ["synthetic_circle_run"]


def synthetic_circle_run(
    path: str | Path,
    *,
    duration: float = 6.0,
    rate: float = 50.0,
    floor: str = "default",
    radius: float = 0.5,
    centre: tuple[float, float] = (0.5, 2.0),
    period: float = 20.0,
    scenario: str | None = "circle_map",
    platform: Platform | None = None,
) -> Path:
    """Write a synthetic run folder of a platform going round a circle.

    Parameters
    ----------
    path : path
        Run folder to write (created).
    duration : float, s
    rate : float, Hz
        Sample rate of the series.
    floor : str
        Floor spec (``"flat"``, ``"default"``, a map path), stored in the config.
    radius, centre, period : m, m, s
        The reference circle and the time for one lap.
    scenario : str or None
        ``config.scenario`` (e.g. ``"circle_map"`` to compare with the paper's Table 2).
    platform : Platform, optional
        Default: :meth:`Platform.default`.

    Returns
    -------
    Path
        The run folder.
    """
    platform = platform or Platform.default()
    fl = Floor.load(floor)
    n = int(round(duration * rate)) + 1
    t = np.arange(n) / rate
    w = 2 * math.pi / period
    ang = w * t
    ref = np.zeros((n, 7))
    ref[:, 0] = centre[0] + radius * np.cos(ang)
    ref[:, 1] = centre[1] + radius * np.sin(ang)
    ref[:, 2] = ang + math.pi / 2
    ref[:, 3] = -radius * w * np.sin(ang)
    ref[:, 4] = radius * w * np.cos(ang)
    ref[:, 5] = w
    true = ref.copy()
    true[:, 0] += 0.02 * np.sin(0.9 * t) * (1 - np.exp(-t))
    true[:, 1] += 0.015 * np.sin(1.3 * t + 0.5) * (1 - np.exp(-t))
    true[:, 2] += math.radians(3.0) * np.sin(0.7 * t)
    tau = np.where((t % 4.0) < 2.0, 0.6, -0.4)
    tau[t < 0.5] = 0.0
    true[:, 6] = np.cumsum(tau) / rate / platform.wheel.inertia * 0.05
    m = platform.n_thrusters
    phase = 2 * math.pi * np.arange(m) / m
    valves = np.sin(2 * math.pi * t[:, None] / 1.5 + phase[None, :]) > 0.85
    valves[t < 0.5] = False
    meas = true.copy()
    meas[:, 2] = (meas[:, 2] + math.pi) % (2 * math.pi) - math.pi
    u_cmd = np.zeros((n, 1 + m))
    u_cmd[:, 0] = tau
    u_cmd[:, 1:] = np.clip(4.0 * np.sin(2 * math.pi * t[:, None] / 1.5 + phase[None, :]), 0.0, None)
    series = {
        "t": t,
        "x_true": true,
        "y_meas": meas,
        "x_est": true + 0.002 * np.sin(5 * t)[:, None],
        "x_ref": ref,
        "u_cmd": u_cmd,
        "valves": valves,
        "tau": tau,
        "floor_wrench": fl.wrench(true, platform),
    }
    openings = int(np.count_nonzero(np.diff(valves.astype(np.int8), axis=0) == 1))
    metrics = {
        **tracking_errors(t, true, ref, 0.0, duration),
        "firings_per_s": openings / duration,
        "impulse_Ns": float(valves.sum() / rate * platform.thrust[0]),
        "wheel_saturated_s": 0.0,
        "plan_s": 0.0,
        "wall_s": 0.0,
        "seed": 0,
    }
    config = {"synthetic": True, "platform": platform.to_dict(), "floor": floor}
    if scenario is not None:
        config["scenario"] = scenario
    return write_run(path, config, series, metrics)

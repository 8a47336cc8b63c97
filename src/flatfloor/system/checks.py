"""Conformance checks for tracker components: run them on any implementation, a
user's plug-in included, before trusting it in a run.

    from flatfloor.system.checks import check_component
    problems = check_component("modulator", {"name": "mypkg.mod:MyModulator"})
    assert not problems, problems
    problems = check_component("modulator", {"name": "sigma_delta"}, check_context(my_platform))

Each check builds the component twice from the same section and drives both with the
same seeded inputs: the outputs must have the interface's shapes and types, respect
the platform's limits (thrust in [0, f_max], wheel torque within its limit, valve
dwell times for modulators), stay finite, and be the same both times (no hidden
global randomness or state shared between instances).
"""

from __future__ import annotations

import math

import numpy as np

from flatfloor.core.errors import FlatfloorError
from flatfloor.core.interfaces import DEFAULT_PLANT_DT, BuildContext
from flatfloor.core.messages import Estimate, Measurement, ValveCommand
from flatfloor.core.signals import NX
from flatfloor.core.trajectory import Trajectory
from flatfloor.model.floor import Floor
from flatfloor.model.platform import Platform
from flatfloor.sim.sensors import SensorConfig
from flatfloor.system.registry import TRACKER_KINDS, build_component

__all__ = ["check_component", "check_context", "CHECKED_KINDS"]

CHECKED_KINDS = TRACKER_KINDS
_STEPS = 300


def check_context(platform: Platform | None = None) -> BuildContext:
    """What a checked component is built with: ``platform`` (default: the ESA one),
    the default sensors and plant step, a flat floor."""
    return BuildContext(platform or Platform.default(), SensorConfig(), DEFAULT_PLANT_DT, Floor.flat())


def _trajectory(platform: Platform) -> Trajectory:
    t = np.linspace(0.0, 10.0, 11)
    x = np.zeros((11, NX))
    x[:, 0] = 0.5 + 0.01 * t
    x[:, 3] = 0.01
    x[:, 1] = 1.5
    return Trajectory.from_knots(t, x, np.zeros((11, platform.nu)), platform.dynamics)


def _estimate(rng: np.random.Generator, t: float) -> Estimate:
    x = np.array([0.5, 1.5, 0.0, 0.01, 0.0, 0.0, 0.0]) + rng.normal(0, [0.01, 0.01, 0.02, 0.005, 0.005, 0.01, 1.0])
    return Estimate(t, x, np.eye(NX) * 1e-4, rng.normal(0, 0.2, 3))


def _drive(kind: str, component, context: BuildContext, seed: int) -> list:
    """Feed the component seeded inputs; returns what it produced."""
    rng = np.random.default_rng(seed)
    platform = context.platform
    out: list = []
    if kind == "controller":
        component.reset(_trajectory(platform))
        for k in range(_STEPS):
            t = k / component.rate_hz % 10.0
            out.append(np.asarray(component.command(t, _estimate(rng, t)), dtype=float))
    elif kind == "allocator":
        component.reset()
        for k in range(_STEPS):
            u = np.concatenate([[rng.normal(0, 1.0)], rng.normal(0, 4.0, platform.n_thrusters)])
            out.append(np.asarray(component.allocate(u, _estimate(rng, 0.01 * k)), dtype=float))
    elif kind == "modulator":
        component.reset()
        for k in range(_STEPS):
            u = np.concatenate([[rng.normal(0, 1.0)], rng.uniform(0, 1.2, platform.n_thrusters) * platform.thrust
                                * (rng.random(platform.n_thrusters) < 0.3)])
            out.append(component.modulate(k / component.rate_hz, u))
    elif kind == "observer":
        x = np.array([0.5, 1.5, 0.3, 0.01, 0.0, 0.0, 0.0])
        sigmas = context.sensors.sigmas
        out.append(component.reset(Measurement(0.0, x + rng.normal(0, sigmas))))
        for k in range(1, _STEPS):
            command = ValveCommand(rng.random(platform.n_thrusters) < 0.05, float(rng.normal(0, 0.2)))
            out.append(component.predict(0.01, command))
            out.append(component.update(Measurement(0.01 * k, x + rng.normal(0, sigmas))))
    return out


def _problems(kind: str, outputs: list, component, context: BuildContext) -> list[str]:
    platform = context.platform
    problems: list[str] = []
    tol = 1e-9
    for k, item in enumerate(outputs):
        if kind in ("controller", "allocator"):
            if item.shape != (platform.nu,):
                return [f"{kind} output {k} has shape {item.shape}, expected ({platform.nu},) = [tau, f_0..]"]
            if not np.all(np.isfinite(item)):
                return [f"{kind} output {k} is not finite: {item}"]
            if kind == "allocator" and (np.any(item[1:] < -tol) or np.any(item[1:] > platform.thrust + tol)
                                        or abs(item[0]) > platform.wheel.max_torque + tol):
                return [f"allocator output {k} is outside the limits (thrust in [0, f_max], |tau| <= max): {item}"]
        elif kind == "modulator":
            if not isinstance(item, ValveCommand):
                return [f"modulator output {k} is a {type(item).__name__}, expected a ValveCommand"]
            valves = np.asarray(item.valves)
            if valves.shape != (platform.n_thrusters,) or valves.dtype != np.bool_:
                return [f"modulator output {k}: valves must be {platform.n_thrusters} bools, got {valves!r}"]
            if not (math.isfinite(item.tau) and abs(item.tau) <= platform.wheel.max_torque + tol):
                return [f"modulator output {k}: tau {item.tau} is beyond the motor limit"]
        elif kind == "observer":
            if not isinstance(item, Estimate) or np.asarray(item.x).shape != (NX,):
                return [f"observer output {k} must be an Estimate with x of shape ({NX},)"]
            if not np.all(np.isfinite(item.x)) or np.asarray(item.disturbance).shape != (3,):
                return [f"observer output {k}: x must be finite and disturbance of shape (3,)"]
    if kind == "modulator":
        valves = np.array([np.asarray(c.valves) for c in outputs])
        period = 1.0 / component.rate_hz
        need_on = math.ceil(platform.valves.min_on_time / period - 1e-9)
        need_off = math.ceil(platform.valves.min_off_time / period - 1e-9)
        for i in range(platform.n_thrusters):
            edges = np.flatnonzero(np.diff(valves[:, i].astype(int))) + 1
            runs = np.split(valves[:, i], edges)[1:-1]  # complete runs only
            short = [r for r in runs if (r[0] and len(r) < need_on) or (not r[0] and len(r) < need_off)]
            if short:
                problems.append(f"modulator: thruster {i} switched faster than the valve dwell times allow "
                                f"(min on {need_on}, min off {need_off} periods)")
    if kind == "observer":
        last = outputs[-1].x
        if np.hypot(last[0] - 0.5, last[1] - 1.5) > 0.01:
            problems.append(f"observer: after {_STEPS} samples of a platform at rest the estimate is off by "
                            f"more than 1 cm ({last[:2]})")
    return problems


def _same(a, b) -> bool:
    if isinstance(a, ValveCommand):
        return np.array_equal(a.valves, b.valves) and a.tau == b.tau
    if isinstance(a, Estimate):
        return np.array_equal(a.x, b.x) and np.array_equal(a.disturbance, b.disturbance)
    return np.array_equal(a, b)


def check_component(kind: str, section: dict, context: BuildContext | None = None) -> list[str]:
    """Problems found with the component a config section names (empty: it conforms).

    ``kind`` is one of :data:`CHECKED_KINDS`; ``section`` is ``{name: ..., **options}``;
    ``context`` (default :func:`check_context`) holds the platform it is checked on.
    """
    if kind not in CHECKED_KINDS:
        raise ValueError(f"kind must be one of {list(CHECKED_KINDS)}, got {kind!r}")
    context = context or check_context()
    try:
        first = build_component(kind, section, context)
        second = build_component(kind, section, context)
        a = _drive(kind, first, context, seed=11)
        b = _drive(kind, second, context, seed=11)
    except FlatfloorError:
        raise
    except Exception as exc:  # a plug-in's own failure is a finding, not a crash
        return [f"{kind} raised {type(exc).__name__}: {exc}"]
    problems = _problems(kind, a, first, context)
    if not problems and not all(_same(x, y) for x, y in zip(a, b)):
        problems.append(f"{kind}: two instances given the same inputs gave different outputs "
                        "(hidden global state or unseeded randomness?)")
    return problems

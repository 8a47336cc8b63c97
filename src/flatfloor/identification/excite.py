"""The excitation scenario: a run (``flatfloor run`` accepts it) whose log makes every
parameter the identification estimates observable, while the platform stays on the floor.

The platform keeps station at one point of the floor under the default tracker, and
turns on the spot through four headings (0, 90, 180, 270 deg), holding each for a
quarter of the run. At every heading the excitation modulator
(:mod:`flatfloor.control.excitation`) fires a scripted program over the station keeping:

- **thruster blocks** (:func:`pulse_blocks`): four thrusters one after another, each
  alone, ``gap`` s apart, whose pulses cancel in force and torque (a thruster, its
  torque partner, the two pushing the other way), so the block leaves little for the
  station keeping to undo (gas: the tank blows down); every thruster leads a block in
  turn, and the blocks cycle through the pulse lengths of :data:`PULSE_LENGTHS`
  (lengths apart separate the thrust from the valve delays: the impulse is
  ``F (L + d_close - d_open)``, the curvature during a pulse ``F / m``);
- **wheel block**: spin up, coast, spin the other way faster, coast, spin back to
  rest (motor gain from the spin-ups, viscous and Coulomb friction from coasting at
  two speeds, the stack inertia from the momentum exchange).

Pulses at four headings separate the body-frame thrust vectors from the world-frame
floor push, and the turns (with the wheel block's swing) move the marker about the
centre of mass, which shows the CoM offset. The floor push is handled by the estimator:
the map's push is subtracted, the rest is a constant per short window (see
:mod:`flatfloor.identification.estimator`); keeping station keeps that rest nearly
constant.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np

from flatfloor.core.errors import ConfigError
from flatfloor.model.platform import Platform

__all__ = ["PULSE_LENGTHS", "torque_partners", "pulse_blocks", "excitation_program", "excitation_scenario"]

PULSE_LENGTHS = (0.5, 0.1, 0.5, 0.5, 0.5, 0.1, 0.5, 0.4)
"""Scripted pulse lengths (s), used in this order: mostly long pulses, a quarter at the
valves' shortest on-time. A pulse's impulse is ``F (1 + eps) (L + d_close - d_open)``
with ``eps`` its own 3 % thrust noise, so ``F`` is the slope of the impulse over the
length and the delays' difference its intercept: two lengths far apart pin both (a
spread of lengths between them adds little leverage), and the long ones carry ``F``
(the fraction of short ones near the optimum of that two-point design, 1/6-1/4). At
most 0.5 s: a 1 s pulse of one ESA thruster turns the platform by ~20 deg before its
partner stops it (0.7 s pulses: 0.38 m excursion on hardware seed 6). Measured on
hardware seeds 5-7 (``docs/identification.md``): with 1 s to settle and 0.15 s gaps,
the thrust's 1-sigma 0.62-0.64 % against 0.72-0.80 % with the earlier
(0.2, 0.4, 0.3, 0.1, 0.5, 0.24, 0.36, 0.14), 2 s and 0.3 s; 60 scripted pulses per
thruster instead of 46; excursion 0.07-0.09 m (0.12-0.16 before)."""

HEADINGS_DEG = (0.0, 90.0, 180.0, 270.0)

GAP = 0.15
"""Seconds between the steps of a block."""

SETTLE = 1.0
"""Seconds of station keeping after each block."""


def torque_partners(platform: Platform) -> list[int]:
    """For each thruster, the one that pushes most nearly the same way with the most
    opposite torque (the partner that cancels a pulse's spin)."""
    w = platform.wrench_matrix[:, 1:]
    arm = float(np.mean(np.abs(w[2]))) or 1.0
    out = []
    for i in range(platform.n_thrusters):
        score = [(-np.inf if j == i else float(w[0, i] * w[0, j] + w[1, i] * w[1, j] - abs(w[2, i] + w[2, j]) / arm))
                 for j in range(platform.n_thrusters)]
        out.append(int(np.argmax(score)))
    return out


def pulse_blocks(platform: Platform) -> list[tuple[int, ...]]:
    """Blocks of four thrusters whose pulses of one length cancel in force and torque:
    a thruster, its torque partner, the thruster pushing most nearly the other way, and
    that one's partner. Every thruster leads a block; the other three follow in the
    order that keeps the block's running wrench smallest (:func:`_calm_order`: on the
    ESA layout T0, T1, T5, T4, each pair cancelling at once), so the platform moves
    and turns least during a block: the floor's push then changes least within it,
    and the station keeping has least to undo."""
    w = platform.wrench_matrix[:, 1:]
    partners = torque_partners(platform)
    blocks: list[tuple[int, ...]] = []
    for i in range(platform.n_thrusters):
        j = partners[i]
        dots = [np.inf if k in (i, j) else float(w[0, i] * w[0, k] + w[1, i] * w[1, k]) for k in range(w.shape[1])]
        k = int(np.argmin(dots))
        blocks.append(_calm_order(w, (i, j, k, partners[k])))
    return blocks


def _calm_order(w: np.ndarray, block: tuple[int, ...]) -> tuple[int, ...]:
    """``block`` with its leader first and the rest in the order whose running sum of
    wrenches (force over the mean thrust, torque over the mean thruster torque) is
    smallest in square over the block: the velocity and spin the platform has between
    the pulses, which its excursion integrates."""
    scale = np.array([np.mean(np.hypot(w[0], w[1])), np.mean(np.hypot(w[0], w[1])), np.mean(np.abs(w[2]))])
    scale[scale <= 0] = 1.0

    def excursion(order: tuple[int, ...]) -> float:
        run = np.cumsum(w[:, list(order)], axis=1) / scale[:, None]
        return float(np.sum(run**2))

    lead, rest = block[0], block[1:]
    return min(((lead, *perm) for perm in itertools.permutations(rest)), key=excursion)


def excitation_program(platform: Platform, duration: float, *, gap: float = GAP, settle: float = SETTLE,
                       wheel_torque: float | None = None, guard: float = 0.3,
                       lengths: tuple[float, ...] = PULSE_LENGTHS) -> list[dict[str, Any]]:
    """The excitation modulator's program for a run of ``duration`` s (see module notes)."""
    blocks = pulse_blocks(platform)
    quarter = duration / len(HEADINGS_DEG)
    turn = _turn_time(platform)
    program: list[dict[str, Any]] = []
    k = 0
    for h in range(len(HEADINGS_DEG)):
        t = h * quarter + (turn if h else 0.0) + settle
        end = (h + 1) * quarter - 1.0
        if platform.has_wheel:
            t = _wheel_block(program, platform, t, wheel_torque) + settle
        while True:
            block = blocks[k % len(blocks)]
            length = lengths[(k + h) % len(lengths)]
            span = guard + len(block) * length + (len(block) - 1) * gap + guard
            if t + span + settle > end:
                break
            a = t + guard
            for i in block:
                program.append({"start": _r(a), "stop": _r(a + length), "thrusters": [i]})
                a += length + gap
            t += span + settle
            k += 1
    return program


def _turn_time(platform: Platform) -> float:
    """Seconds given to a 90 degree turn on the spot (the planner's segment)."""
    return 20.0


def _wheel_block(program: list[dict[str, Any]], platform: Platform, t: float, torque: float | None) -> float:
    """Append a wheel block from ``t``: spin up to 30 % of the speed limit, coast, spin the
    other way to 60 %, coast, spin back to rest (two coasting speeds separate viscous
    from Coulomb friction); returns its end."""
    w = platform.wheel
    tau = torque if torque is not None else 0.35 * w.max_torque
    spin = 0.3 * w.max_speed * w.inertia / tau  # to 30 % of the speed limit
    coast = 5.0
    for dt_, torque_ in ((spin, tau), (coast, 0.0), (3 * spin, -tau), (coast, 0.0), (2 * spin, tau), (1.0, 0.0)):
        program.append({"start": _r(t), "stop": _r(t + dt_), "tau": float(torque_)})
        t += dt_
    return t


def _r(t: float) -> float:
    """Times on the 20 ms modulator grid (the edges fall on its ticks)."""
    return round(round(t / 0.02) * 0.02, 6)


def excitation_scenario(platform: Platform | str = "default", duration: float = 600.0,
                        station: tuple[float, float] = (0.0, 0.0), floor: str = "default") -> dict[str, Any]:
    """The scenario mapping (YAML-ready) for ``flatfloor run``: station keeping at
    ``station`` through four headings, the excitation modulator's program over it."""
    if not (duration >= 120.0 and math.isfinite(duration)):
        raise ConfigError(f"--duration {duration:g}: the excitation needs at least 120 s (four headings); "
                          "10 minutes (600) is the design length")
    p = platform if isinstance(platform, Platform) else Platform.load(platform)
    quarter = duration / len(HEADINGS_DEG)
    turn = _turn_time(p)
    x, y = float(station[0]), float(station[1])
    waypoints = [{"t": 0.0, "x": x, "y": y, "theta": 0.0}]
    for h, deg in enumerate(HEADINGS_DEG):
        th = math.radians(deg)
        if h:
            waypoints.append({"t": round(h * quarter + turn, 6), "x": x, "y": y, "theta": th})
        waypoints.append({"t": round((h + 1) * quarter, 6), "x": x, "y": y, "theta": th})
    scenario: dict[str, Any] = {
        "scenario": "excitation",
        "description": f"identification excitation: station keeping at ({x:g}, {y:g}) through four headings, "
                       "scripted single-thruster pulses and wheel spin-ups (flatfloor identify --excite)",
        "waypoints": waypoints,
        "floor": floor,
        "modulator": {"name": "excitation", "rate_hz": 50, "guard": 0.3,
                      "base": {"threshold": 0.8, "torque_weight": 0.5, "wheel_absorbs_torque": True},
                      "program": excitation_program(p, duration)},
        "guards": {"max_position_error_m": 1.0, "max_heading_error_deg": 180.0},
        # no fault detector: its model is the nominal platform the excitation exists to
        # correct, and its residual reads the scripted lone pulses on a drawn hardware
        # platform as stuck-open thrusters (safe stop at t = 60-63 s on hardware seeds 5, 6)
        "detector": None,
    }
    if not isinstance(platform, str) or platform != "default":
        scenario["platform"] = p.source if p.source and p.source not in ("dict",) else p.to_dict()
    return scenario

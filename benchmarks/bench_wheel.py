"""The reaction wheel under the default preset: momentum, limits and torque smoothness.

Cases (default map unless ``--floor=NAME``; seed 0 unless ``--seed=N``): the 40-state
circle, the square, a fast rotation (one turn on the spot in 10 s, then a 20 s hold)
and a 60 s hold where the default map, scaled by 3, twists the platform by 0.8 N m
(the wheel alone would fill in 4 s). For each: mean e_xy and e_theta, firings/s, the
wheel's peak speed as a fraction of its limit, the time it spends at either end of its
speed range and with its torque at the motor limit (share of the run), torque
reversals beyond 10 % of the limit per second, and loops back along the path.

Targets (issue 12): no time at either end of the speed range, peak speed <= 0.96 of
the limit (the unloading band ends at 0.95) and no loops; except on the hold (floor x3,
4 firings/s), the torque at the limit for <= 25 % of the run (the wheel counters lone
pulses at its limit while they fire; before issue 12 it was 22-41 %). Exit status 1 if
one is missed.

    python -m benchmarks wheel
    python -m benchmarks wheel --floor=flat --seed=3 --cases=circle,rotation
"""

from __future__ import annotations

import math

from flatfloor.experiments import resolve_config, run_experiment

ROTATION = {"scenario": "rotation", "waypoints": [
    {"t": 0.0, "x": 0.5, "y": 2.0}, {"t": 10.0, "x": 0.5, "y": 2.0, "theta": 2 * math.pi},
    {"t": 30.0, "x": 0.5, "y": 2.0, "theta": 2 * math.pi}]}
HOLD = {"scenario": "hold", "waypoints": [{"t": 0.0, "x": 0.0, "y": 1.7}, {"t": 60.0, "x": 0.0, "y": 1.7}]}
CASES = ("circle", "square", "rotation", "hold")


def _option(argv: list[str], name: str, default: str) -> str:
    for arg in argv:
        if arg.startswith(f"--{name}="):
            return arg.split("=", 1)[1]
    return default


def _config(case: str, floor: str, seed: int) -> dict:
    overrides: dict = {"floor": floor, "seed": seed}
    if case == "rotation":
        return resolve_config(dict(ROTATION), preset="default", overrides=overrides)
    if case == "hold":
        return resolve_config(dict(HOLD), preset="default", overrides={**overrides, "reality": {"floor_scale": 3.0}})
    return resolve_config(case, preset="default", overrides=overrides)


def main(argv: list[str]) -> int:
    floor = _option(argv, "floor", "default")
    seed = int(_option(argv, "seed", "0"))
    cases = _option(argv, "cases", ",".join(CASES)).split(",")
    print(f"floor {floor}, seed {seed}, preset default (hold: floor x3)")
    print(f"{'case':<9} {'e_xy cm':>8} {'e_th deg':>8} {'fire/s':>7} {'peak w':>7} {'at ends s':>9} "
          f"{'tau@lim':>8} {'rev/s':>6} {'backtr':>5}  target")
    status = 0
    for case in cases:
        m = run_experiment(_config(case, floor, seed), None, figures=False).metrics
        ends = m["wheel_saturated_high_s"] + m["wheel_saturated_low_s"]
        at_limit = m["wheel_torque_at_limit_s"] / m["duration_s"]
        ok = ends == 0.0 and m["wheel_speed_peak_frac"] <= 0.96 and m["backtracks"] == 0
        ok = ok and (at_limit <= 0.25 or case == "hold")
        status |= 0 if ok else 1
        print(f"{case:<9} {100 * m['e_xy']:8.3f} {m['e_theta_deg']:8.3f} {m['firings_per_s']:7.2f} "
              f"{m['wheel_speed_peak_frac']:7.2f} {ends:9.2f} {100 * at_limit:7.1f}% "
              f"{m['wheel_torque_reversals_per_s']:6.2f} {m['backtracks']:5d}  {'ok' if ok else 'MISSED'}", flush=True)
    return status

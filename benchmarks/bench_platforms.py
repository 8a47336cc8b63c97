"""Any platform with the default preset untouched: circle and square on the default map.

For each platform (the shipped examples by default, or files/names given with
``--platforms a,b``) and scenario, plan once, track once (seed 0) and report the mean
errors and the valve openings per second against the targets of docs/platforms.md:
with a reaction wheel e_xy <= 0.3 cm, e_theta <= 0.3 deg, <= 3 firings/s; without
one <= 0.5 cm, <= 0.5 deg, <= 5 firings/s. Exit status 1 if a target is missed.

    python -m benchmarks platforms
    python -m benchmarks platforms --platforms=freeflyer,/tmp/my.yaml --scenarios=square --floor=flat
    python -m benchmarks platforms --heldout        # three held-out files, written to /tmp/platforms-heldout

The held-out files (:func:`write_heldout_platforms`) were made after the preset was
fixed and never tuned on: other masses, thrusts, valve times and layouts (one of them
random).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml

from flatfloor.core.errors import ConfigError
from flatfloor.experiments import resolve_config, run_experiment
from flatfloor.model.platform import Platform

PLATFORMS = ("esa_orgl", "freeflyer", "hex12", "nowheel8")
SCENARIOS = ("circle", "square")
#: (e_xy m, e_theta deg, firings/s): with a wheel, without one.
TARGETS = {True: (0.003, 0.3, 3.0), False: (0.005, 0.5, 5.0)}


HELDOUT_DIR = Path("/tmp/platforms-heldout")


def _bearings(r: float) -> list[list[float]]:
    return [[r, 0.0], [-r / 2, r * math.sqrt(3) / 2], [-r / 2, -r * math.sqrt(3) / 2]]


def write_heldout_platforms(folder: Path = HELDOUT_DIR) -> list[str]:
    """Write the three held-out platform files into ``folder``; returns their paths.

    ``tri6``: 40 kg, three mounts of tangential pairs (3 N), wheel, valves 0.05 / 0.1 s.
    ``random10``: 30 kg, ten thrusters at seeded random positions and directions
    (1-2 N), no wheel (the first draw whose layout makes every wrench).
    ``mini8``: 6 kg, corner layout with other offsets than ``freeflyer``, 0.2 N, wheel.
    """
    folder.mkdir(parents=True, exist_ok=True)
    limits = {"speed": 0.3, "rate": 0.5}
    tri = []
    for m in range(3):
        a = 2 * math.pi * m / 3
        p, t = [0.3 * math.cos(a), 0.3 * math.sin(a)], [-math.sin(a), math.cos(a)]
        tri += [{"position": p, "direction": t, "force": 3.0}, {"position": p, "direction": [-t[0], -t[1]], "force": 3.0}]
    files = {"tri6": dict(name="held-out tri6", mass=40.0, inertia=1.8, thrusters=tri,
                          reaction_wheel={"inertia": 0.03, "max_torque": 0.5, "max_speed": 50.0},
                          valves={"min_on_time": 0.05, "min_off_time": 0.1}, limits=limits, air_bearings=_bearings(0.2))}
    rng = np.random.default_rng(11)
    while True:
        thrusters = []
        for _ in range(10):
            ang, r, d = rng.uniform(0, 2 * math.pi), rng.uniform(0.2, 0.35), rng.uniform(0, 2 * math.pi)
            thrusters.append({"position": [round(r * math.cos(ang), 4), round(r * math.sin(ang), 4)],
                              "direction": [math.cos(d), math.sin(d)], "force": round(float(rng.uniform(1.0, 2.0)), 2)})
        random10 = dict(name="held-out random10 no wheel", mass=30.0, inertia=1.1, thrusters=thrusters,
                        valves={"min_on_time": 0.1, "min_off_time": 0.2}, limits=limits, air_bearings=_bearings(0.18))
        try:
            Platform.from_dict(random10)
        except ConfigError:  # this draw cannot make every wrench: draw again
            continue
        files["random10"] = random10
        break
    d1, d2 = 0.10, 0.06
    pos = [(d2, d1), (-d2, d1), (-d1, d2), (-d1, -d2), (-d2, -d1), (d2, -d1), (d1, -d2), (d1, d2)]
    dirs = [(-1, 0), (1, 0), (0, -1), (0, 1), (1, 0), (-1, 0), (0, 1), (0, -1)]
    files["mini8"] = dict(name="held-out mini8", mass=6.0, inertia=0.05,
                          thrusters=[{"position": list(p), "direction": list(d), "force": 0.2} for p, d in zip(pos, dirs)],
                          reaction_wheel={"inertia": 0.005, "max_torque": 0.02, "max_speed": 60.0},
                          valves={"min_on_time": 0.1, "min_off_time": 0.1}, limits={"speed": 0.2, "rate": 0.5},
                          air_bearings=_bearings(0.08))
    paths = []
    for name, data in files.items():
        path = folder / f"{name}.yaml"
        path.write_text(yaml.safe_dump(data))
        paths.append(str(path))
    return paths


def _option(argv: list[str], name: str, default: str) -> str:
    for arg in argv:
        if arg.startswith(f"--{name}="):
            return arg.split("=", 1)[1]
    return default


def main(argv: list[str]) -> int:
    if "--heldout" in argv:
        platforms = write_heldout_platforms()
    else:
        platforms = _option(argv, "platforms", ",".join(PLATFORMS)).split(",")
    scenarios = _option(argv, "scenarios", ",".join(SCENARIOS)).split(",")
    floor = _option(argv, "floor", "default")
    seed = int(_option(argv, "seed", "0"))
    print(f"floor {floor}, seed {seed}, preset default")
    print(f"{'platform':<14} {'mass':>7} {'wheel':>5} {'scenario':<8} {'e_xy cm':>8} {'e_th deg':>8} "
          f"{'fire/s':>7} {'max cm':>7}  target")
    status = 0
    for spec in platforms:
        platform = Platform.load(spec)
        for scenario in scenarios:
            config = resolve_config(scenario, preset="default",
                                    overrides={"floor": floor, "seed": seed, "platform": spec})
            m = run_experiment(config, None, figures=False).metrics
            e_max, th_max, fire_max = TARGETS[platform.has_wheel]
            ok = m["e_xy"] <= e_max and m["e_theta_deg"] <= th_max and m["firings_per_s"] <= fire_max
            status |= 0 if ok else 1
            print(f"{spec.rsplit('/', 1)[-1]:<14} {platform.mass:7.1f} {'yes' if platform.has_wheel else 'no':>5} "
                  f"{scenario:<8} {100 * m['e_xy']:8.3f} {m['e_theta_deg']:8.3f} {m['firings_per_s']:7.2f} "
                  f"{100 * m['e_xy_max']:7.2f}  {'met' if ok else 'MISSED'}", flush=True)
    return status

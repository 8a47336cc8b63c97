"""Any platform with the default preset untouched: circle and square on the default map.

For each platform (the shipped examples by default, or files/names given with
``--platforms a,b``) and scenario, plan once, track once (seed 0) and report the mean
errors and the valve openings per second against the targets of docs/platforms.md:
with a reaction wheel e_xy <= 0.3 cm, e_theta <= 0.3 deg, <= 3 firings/s; without
one <= 0.5 cm, <= 0.5 deg, <= 5 firings/s. Exit status 1 if a target is missed.

    python -m benchmarks platforms
    python -m benchmarks platforms --platforms=freeflyer,/tmp/my.yaml --scenarios=square --floor=flat
"""

from __future__ import annotations

from flatfloor.experiments import resolve_config, run_experiment
from flatfloor.model.platform import Platform

PLATFORMS = ("esa_orgl", "freeflyer", "hex12", "nowheel8")
SCENARIOS = ("circle", "square")
#: (e_xy m, e_theta deg, firings/s): with a wheel, without one.
TARGETS = {True: (0.003, 0.3, 3.0), False: (0.005, 0.5, 5.0)}


def _option(argv: list[str], name: str, default: str) -> str:
    for arg in argv:
        if arg.startswith(f"--{name}="):
            return arg.split("=", 1)[1]
    return default


def main(argv: list[str]) -> int:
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

"""MPC speed and tracking: the paper's 200 s circle with ``controller.name = mpc``.

    python -m benchmarks mpc [--floor=flat|default] [--set=KEY=VALUE ...] [--tvlqr]
    python -m benchmarks mpc --compare-solvers

(flags with "=": the benchmark runner takes bare words for benchmark names)

Runs the default preset's closed loop (plant 1 ms, mocap 100 Hz, Kalman filter,
pair allocation, wrench Sigma-Delta) with the receding-horizon controller in place of
TVLQR (its Q, R and disturbance feed-forward kept; ``--set`` overrides controller
options, e.g. ``--set=rate_hz=10 --set=knots=11``), and prints the solve times (wall
and CPU, median and p99), fallbacks, e_xy, e_theta, firings/s and the loop's real-time
factor. ``--tvlqr`` runs the default TVLQR too, for comparison. Targets (issue 12):
solve median <= 10 ms, p99 <= 30 ms; loop >= 20x real time.

``--compare-solvers`` instead times 40 ticks on the first 15 s of the circle (estimate
= plan + seeded noise, 2 mm / 0.5 mm/s) for each NLP method and knot count: the
measurement behind the default ``solver``.
"""

from __future__ import annotations

import argparse

import numpy as np
import yaml

from flatfloor.experiments import resolve_config, run_experiment
from flatfloor.experiments.run import build_setup, plan_waypoints

DEFAULT_MPC = {"name": "mpc", "rate_hz": 10}
"""The options benchmarked unless ``--set`` changes them (others: MPCConfig defaults)."""


def _parse(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m benchmarks mpc")
    p.add_argument("--floor", default="flat", help="floor: flat (default) or default (the map)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="controller option (YAML value)")
    p.add_argument("--tvlqr", action="store_true", help="also run the default TVLQR")
    p.add_argument("--compare-solvers", action="store_true", help="time the NLP methods on 40 ticks instead")
    return p.parse_args(argv)


def _line(label: str, m: dict) -> str:
    return (f"{label}: e_xy {m['e_xy'] * 100:.2f} cm, e_theta {m['e_theta_deg']:.2f} deg, firings "
            f"{m['firings_per_s']:.1f}/s, loop wall {m['wall_s']:.1f} s = {m['real_time_factor']:.1f}x real time")


def _compare_solvers() -> int:
    from flatfloor.control.mpc import MPCController
    from flatfloor.core.messages import Estimate
    from flatfloor.planning import CollocationPlanner, Waypoints, circle

    config = resolve_config("circle", preset="default", overrides={"floor": "flat"})
    setup = build_setup(config)
    wp = circle()
    traj = CollocationPlanner(setup.platform).plan(Waypoints(wp.times[:4], wp.states[:4], name="circle 15 s")).trajectory
    q, r = config["controller"]["Q"], config["controller"]["R"]
    for solver, knots in (("ipopt", 11), ("sqp", 11), ("ipopt", 21), ("sqp", 21)):
        rng = np.random.default_rng(0)
        mpc = MPCController(setup.context, Q=q, R=r, rate_hz=10, solver=solver, knots=knots, time_budget_s=5.0)
        mpc.reset(traj)
        for k in range(40):
            t = 0.1 * k
            x = traj.state_at(t) + np.r_[rng.normal(0, 0.002, 3), rng.normal(0, 0.0005, 3), 0.0]
            mpc.command(t, Estimate(t, x, np.eye(7), np.zeros(3)))
        s = mpc.stats
        print(f"{solver:>5}, {knots} knots: CPU median {s['solve_cpu_s_median'] * 1e3:.2f} ms, p99 "
              f"{s['solve_cpu_s_p99'] * 1e3:.2f} ms; wall median {s['solve_s_median'] * 1e3:.2f} ms; iterations "
              f"{s['iterations_mean']:.2f}; fallbacks {s['fallbacks']}")
    return 0


def main(argv: list[str]) -> int:
    args = _parse(argv)
    if args.compare_solvers:
        return _compare_solvers()
    options = dict(DEFAULT_MPC)
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep:
            print(f"--set {item!r}: expected KEY=VALUE")
            return 2
        options[key] = yaml.safe_load(value)
    base = resolve_config("circle", preset="default", overrides={"floor": args.floor})
    plan, _ = plan_waypoints(build_setup(base))
    status = 0
    if args.tvlqr:
        print(_line(f"tvlqr (default preset), {args.floor} floor", run_experiment(base, None, plan=plan,
                                                                                 figures=False).metrics))
    config = resolve_config("circle", preset="default", overrides={"floor": args.floor, "controller": options})
    m = run_experiment(config, None, plan=plan, figures=False).metrics
    s = m["controller_stats"]
    shown = {k: v for k, v in config["controller"].items() if k not in ("Q", "R")}
    print(_line(f"mpc {shown}, {args.floor} floor", m))
    print(f"  solves {s['solves']}, fallbacks {s['fallbacks']} (failures {s['failures']}), iterations mean "
          f"{s['iterations_mean']:.2f}; solve wall median {s['solve_s_median'] * 1e3:.2f} ms, p99 "
          f"{s['solve_s_p99'] * 1e3:.2f} ms, max {s['solve_s_max'] * 1e3:.1f} ms; CPU median "
          f"{s['solve_cpu_s_median'] * 1e3:.2f} ms, p99 {s['solve_cpu_s_p99'] * 1e3:.2f} ms")
    met = s["solve_s_median"] <= 0.010 and s["solve_s_p99"] <= 0.030
    print(f"  targets: solve median <= 10 ms and p99 <= 30 ms (wall): {'met' if met else 'NOT met'}; "
          f"loop >= 20x real time: {'met' if m['real_time_factor'] >= 20 else 'NOT met'}")
    return status

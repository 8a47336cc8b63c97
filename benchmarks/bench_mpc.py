"""MPC speed and tracking: the paper's 200 s circle with ``controller.name = mpc``.

    python -m benchmarks mpc [--floor=flat|default] [--seed=N] [--set=KEY=VALUE ...] [--tvlqr]
    python -m benchmarks mpc --compare-solvers

(flags with "=": the benchmark runner takes bare words for benchmark names)

Runs the default preset's closed loop (plant 1 ms, mocap 100 Hz, Kalman filter,
pair allocation, wrench Sigma-Delta) with the receding-horizon controller in place of
TVLQR (the preset's weights and disturbance feed-forward kept; ``--set`` overrides
controller options, e.g. ``--set=rate_hz=25 --set=knots=4``), and prints the solve
times (wall and CPU, median and p99), fallbacks, e_xy, e_theta, firings/s and the
loop's real-time factor, by wall time and by CPU time (the process's own, which a
loaded machine inflates less). ``--tvlqr`` runs the default TVLQR first, in the same
minutes, for comparison. Targets (issue 12): solve median <= 10 ms, p99 <= 30 ms;
loop >= 20x real time.

``--compare-solvers`` instead times 40 ticks on the first 15 s of the circle (estimate
= plan + seeded noise, 2 mm / 0.5 mm/s) for each NLP method: the measurement behind
the default ``solver``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import yaml

from flatfloor.experiments import resolve_config, run_experiment
from flatfloor.experiments.run import build_setup, plan_waypoints
from flatfloor.system.registry import build_component

DEFAULT_MPC = {"name": "mpc", "rate_hz": 10, "disturbance_feedforward": True}
"""The options benchmarked unless ``--set`` changes them (others: MPCConfig defaults);
the feed-forward as the default preset's TVLQR has it."""


def _parse(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m benchmarks mpc")
    p.add_argument("--floor", default="flat", help="floor: flat (default) or default (the map)")
    p.add_argument("--seed", type=int, default=0, help="run seed (default 0)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="controller option (YAML value)")
    p.add_argument("--tvlqr", action="store_true", help="also run the default TVLQR")
    p.add_argument("--compare-solvers", action="store_true", help="time the NLP methods on 40 ticks instead")
    return p.parse_args(argv)


def _run(config: dict, plan) -> tuple[dict, float]:
    """Metrics of the closed loop and its CPU time (s): the controller is reset first,
    so the CPU time is the loop's."""
    controller = build_component("controller", config["controller"], build_setup(config).context)
    controller.reset(plan.trajectory)
    cpu = time.process_time()
    metrics = run_experiment(config, None, plan=plan, controller=controller, figures=False).metrics
    cpu = time.process_time() - cpu
    if isinstance(getattr(controller, "stats", None), dict):
        metrics["controller_stats"] = controller.stats
    return metrics, cpu


def _line(label: str, m: dict, cpu: float) -> str:
    return (f"{label}: e_xy {m['e_xy'] * 100:.3f} cm, e_theta {m['e_theta_deg']:.3f} deg, firings "
            f"{m['firings_per_s']:.3f}/s; loop wall {m['wall_s']:.1f} s = {m['real_time_factor']:.1f}x real time, "
            f"CPU {cpu:.1f} s = {m['duration_s'] / cpu:.1f}x")


def _compare_solvers() -> int:
    from flatfloor.control.mpc import MPCController
    from flatfloor.core.messages import Estimate
    from flatfloor.planning import CollocationPlanner, Waypoints, circle

    config = resolve_config("circle", preset="default", overrides={"floor": "flat"})
    setup = build_setup(config)
    wp = circle()
    traj = CollocationPlanner(setup.platform).plan(Waypoints(wp.times[:4], wp.states[:4], name="circle 15 s")).trajectory
    weights = {k: config["controller"][k] for k in ("position_tolerance", "angle_tolerance", "velocity_tolerance",
                                                     "rate_tolerance", "wheel_speed_tolerance", "wheel_cost")}
    for solver, extra in (("rti", {}), ("rti", {"max_iter": 10}), ("ipopt", {})):
        rng = np.random.default_rng(0)
        mpc = MPCController(setup.context, **weights, rate_hz=10, solver=solver, time_budget_s=5.0, **extra)
        mpc.reset(traj)
        for k in range(40):
            t = 0.1 * k
            x = traj.state_at(t) + np.r_[rng.normal(0, 0.002, 3), rng.normal(0, 0.0005, 3), 0.0]
            mpc.command(t, Estimate(t, x, np.eye(7), np.zeros(3)))
        s = mpc.stats
        print(f"{solver:>5} {extra or ''}: CPU median {s['solve_cpu_s_median'] * 1e3:.2f} ms, p99 "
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
    overrides = {"floor": args.floor, "seed": args.seed}
    base = resolve_config("circle", preset="default", overrides=overrides)
    plan, _ = plan_waypoints(build_setup(base))
    if args.tvlqr:
        print(_line(f"tvlqr (default preset), {args.floor} floor, seed {args.seed}", *_run(base, plan)))
    config = resolve_config("circle", preset="default", overrides={**overrides, "controller": options})
    m, cpu = _run(config, plan)
    s = m["controller_stats"]
    shown = {k: v for k, v in config["controller"].items() if k not in ("Q", "R") and not k.endswith(("tolerance",
                                                                                                      "cost"))}
    print(_line(f"mpc {shown}, {args.floor} floor, seed {args.seed}", m, cpu))
    print(f"  solves {s['solves']}, fallbacks {s['fallbacks']} (failures {s['failures']}, state boxes dropped "
          f"{s['state_boxes_dropped']}), iterations mean {s['iterations_mean']:.2f}; solve wall median "
          f"{s['solve_s_median'] * 1e3:.2f} ms, p99 {s['solve_s_p99'] * 1e3:.2f} ms, max {s['solve_s_max'] * 1e3:.1f} ms;"
          f" CPU median {s['solve_cpu_s_median'] * 1e3:.2f} ms, p99 {s['solve_cpu_s_p99'] * 1e3:.2f} ms")
    wall = s["solve_s_median"] <= 0.010 and s["solve_s_p99"] <= 0.030
    cpu_met = s["solve_cpu_s_median"] <= 0.010 and s["solve_cpu_s_p99"] <= 0.030
    print(f"  targets: solve median <= 10 ms and p99 <= 30 ms: wall {'met' if wall else 'NOT met'}, CPU "
          f"{'met' if cpu_met else 'NOT met'}; loop >= 20x real time: wall "
          f"{'met' if m['real_time_factor'] >= 20 else 'NOT met'}, CPU "
          f"{'met' if m['duration_s'] / cpu >= 20 else 'NOT met'}")
    return 0

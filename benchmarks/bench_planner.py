"""Planner speed: the paper's 40-segment circle at 21 knots per segment.

    python -m benchmarks planner [--repeats N] [--drake-segments N] [--no-drake]

Measures :class:`flatfloor.planning.CollocationPlanner` (CasADi + IPOPT, exact
Hessians, MUMPS), warm-started (the default) and cold, as the median solve time per
segment and the total over the 40 segments (medians over ``--repeats`` plans). If
``pydrake`` is importable (``pip install flatfloor[drake]``), it also solves the same
segments with Drake's ``DirectCollocation`` and its IPOPT (the paper's toolchain, with
Drake's default solver options), checks that the optima agree and prints the speed
ratio. Targets (issue 3): at most 15 ms per segment and under 1 s for all 40; at least
30x faster than Drake, with the same optimum.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from flatfloor import Platform
from flatfloor.model.platform import rigid_body_rhs
from flatfloor.planning import CollocationPlanner, circle

KNOTS = 21


def _parse(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m benchmarks planner")
    p.add_argument("--repeats", type=int, default=3, help="plans of the whole circle per variant (default 3)")
    p.add_argument("--drake-segments", type=int, default=40, help="circle segments to solve with Drake (default 40)")
    p.add_argument("--no-drake", action="store_true", help="skip Drake even if installed")
    return p.parse_args(argv)


def _ours(platform: Platform, warm: bool, repeats: int):
    start = time.perf_counter()
    planner = CollocationPlanner(platform, knots_per_segment=KNOTS, warm_start=warm)
    build = time.perf_counter() - start
    waypoints = circle()
    plans, walls = [], []
    for _ in range(repeats):
        start = time.perf_counter()
        plans.append(planner.plan(waypoints))
        walls.append(time.perf_counter() - start)
    per_segment = np.array([p.segment_times for p in plans])  # (repeats, segments)
    iters = np.array([[s.iterations for s in p.segments] for p in plans])
    return planner, plans[-1], build, per_segment, iters, np.array(walls)


class _DrakeCircle:
    """The same segments in Drake: DirectCollocation on a SymbolicVectorSystem made
    from the same :func:`rigid_body_rhs`, fixed time step, cost ``u_k' R u_k`` at each
    knot, the planner's box bounds; built once, bounds updated per segment."""

    def __init__(self, platform: Platform, planner: CollocationPlanner, duration: float) -> None:
        import pydrake.symbolic as sym
        from pydrake.all import DirectCollocation, IpoptSolver, MakeVectorVariable, SymbolicVectorSystem

        x = MakeVectorVariable(7, "x")
        u = MakeVectorVariable(platform.nu, "u")
        rhs = rigid_body_rhs(x, u, 0.0, 0.0, 0.0, sym.sin(x[2]), sym.cos(x[2]), *platform._params())
        self.system = SymbolicVectorSystem(state=x, input=u, dynamics=np.array(rhs, dtype=object), time_period=0.0)
        self.context = self.system.CreateDefaultContext()
        dt = duration / (KNOTS - 1)
        self.dircol = DirectCollocation(self.system, self.context, KNOTS, dt, dt)
        prog = self.dircol.prog()
        for k in range(KNOTS):
            prog.AddBoundingBoxConstraint(planner.x_min, planner.x_max, self.dircol.state(k))
            prog.AddBoundingBoxConstraint(planner.u_min, planner.u_max, self.dircol.input(k))
            prog.AddQuadraticCost(2.0 * np.asarray(planner.R), np.zeros(platform.nu), self.dircol.input(k), is_convex=True)
        x_nan = np.zeros(7)
        self.start = prog.AddBoundingBoxConstraint(x_nan, x_nan, self.dircol.initial_state())
        self.end = prog.AddBoundingBoxConstraint(x_nan, x_nan, self.dircol.final_state())
        self.prog = prog
        self.solver = IpoptSolver()
        self.planner = planner
        self.duration = duration

    def solve(self, x0: np.ndarray, xf: np.ndarray, ipopt_options: dict | None = None):
        from pydrake.all import PiecewisePolynomial, SolverOptions

        self.start.evaluator().set_bounds(x0, x0)
        self.end.evaluator().set_bounds(xf, xf)
        xg, ug = self.planner.initial_guess(x0, xf, self.duration)  # the same cold guess as ours
        tt = np.linspace(0.0, self.duration, KNOTS)
        self.dircol.SetInitialTrajectory(
            PiecewisePolynomial.FirstOrderHold(tt, np.zeros_like(ug).T), PiecewisePolynomial.FirstOrderHold(tt, xg.T)
        )
        start = time.perf_counter()
        options = SolverOptions()
        for key, value in (ipopt_options or {}).items():
            options.SetOption(self.solver.solver_id(), key, value)
        result = self.solver.Solve(self.prog, None, options)
        elapsed = time.perf_counter() - start
        xs = np.array([result.GetSolution(self.dircol.state(k)) for k in range(KNOTS)])
        us = np.array([result.GetSolution(self.dircol.input(k)) for k in range(KNOTS)])
        return result.is_success(), result.get_optimal_cost(), elapsed, xs, us


def main(argv: list[str]) -> int:
    args = _parse(argv)
    platform = Platform.default()
    waypoints = circle()
    n = waypoints.n_segments
    print(f"circle: {n} segments of {waypoints.segment(0)[3]:g} s, {KNOTS} knots each; {args.repeats} plans per variant")
    medians = {}
    reference = None
    for warm in (True, False):
        planner, plan, build, per_seg, iters, walls = _ours(platform, warm, args.repeats)
        label = "CasADi+IPOPT " + ("warm-started" if warm else "cold        ")
        med = float(np.median(per_seg)) * 1e3
        total = float(np.median(per_seg.sum(axis=1)))
        medians[warm] = med
        print(
            f"{label}: per segment median {med:6.2f} ms (p90 {np.percentile(per_seg, 90) * 1e3:.2f} ms), "
            f"total {total:.3f} s (plan() wall {np.median(walls):.3f} s), IPOPT iterations median "
            f"{np.median(iters):g} (max {iters.max()}), NLP build {build * 1e3:.0f} ms, cost {plan.total_cost:.9g}"
        )
        if warm:
            reference = plan
        else:
            rel = abs(plan.total_cost - reference.total_cost) / reference.total_cost
            print(f"  warm vs cold total cost: relative difference {rel:.1e}")
    target = "met" if medians[True] <= 15.0 and medians[False] <= 15.0 else "NOT met"
    print(f"target <= 15 ms per segment: {target}")

    if args.no_drake:
        return 0
    try:
        import pydrake  # noqa: F401
    except ImportError:
        print("pydrake not installed: Drake comparison skipped (pip install 'flatfloor[drake]')")
        return 0
    m = max(1, min(args.drake_segments, n))
    start = time.perf_counter()
    drake = _DrakeCircle(platform, planner, waypoints.segment(0)[3])
    build = time.perf_counter() - start
    d_times, d_costs, ours_costs, dx, status_ok = [], [], [], [], True
    for i in range(m):
        x0, xf, _, _ = waypoints.segment(i)
        ok, cost, elapsed, xs, _ = drake.solve(x0, xf)
        status_ok &= ok
        d_times.append(elapsed)
        d_costs.append(cost)
        ours_costs.append(reference.segments[i].cost)
        dx.append(np.abs(xs - reference.segments[i].trajectory.x).max())
    d_costs, ours_costs = np.array(d_costs), np.array(ours_costs)
    rel = np.abs(d_costs - ours_costs) / np.abs(ours_costs)
    d_med = float(np.median(d_times)) * 1e3
    print(
        f"Drake DirectCollocation+IPOPT ({m} segments): per segment median {d_med:.1f} ms, total {sum(d_times):.2f} s, "
        f"all solved: {status_ok}, build {build * 1e3:.0f} ms"
    )
    print(f"  optima agree: cost relative difference max {rel.max():.1e}, state difference max {max(dx):.1e}")
    # Drake's IPOPT keeps its default bound_relax_factor 1e-8: thrust may go 1e-8 N below 0,
    # which lowers the cost by a few 1e-7; without the relaxation the optima coincide
    x0, xf, _, _ = waypoints.segment(0)
    _, strict, _, _, _ = drake.solve(x0, xf, {"bound_relax_factor": 0.0})
    print(f"  segment 0 with Drake's IPOPT bound_relax_factor = 0: relative difference "
          f"{abs(strict - ours_costs[0]) / ours_costs[0]:.1e} (default 1e-8: {rel[0]:.1e})")
    print(
        f"  speed ratio (Drake median / ours median): {d_med / medians[True]:.0f}x warm-started, "
        f"{d_med / medians[False]:.0f}x cold (target >= 30x)"
    )
    return 0 if status_ok and rel.max() < 1e-5 else 1

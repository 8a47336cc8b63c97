"""The Hermite-Simpson planner, checked independently of its solver.

Defects and bounds are recomputed in numpy with ``Platform.dynamics``; optimality is
certified against an independent QP (theta fixed: linear dynamics, built here from
``Platform.dynamics`` columns, KKT solved with numpy on the active set); plans are
simulated open-loop with scipy's ``solve_ivp``.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flatfloor import InfeasiblePlanError, Platform, X
from flatfloor.cli import main as cli_main
from flatfloor.core.errors import ConfigError
from flatfloor.core.trajectory import Trajectory
from flatfloor.planning import (
    CollocationPlanner,
    Plan,
    Planner,
    SegmentFailedError,
    Waypoints,
    circle,
    from_yaml,
    line,
    min_time_double_integrator,
    scenario_names,
    scenario_waypoints,
    semicircle,
)
from flatfloor.planning.collocation import KAPPA_HERMITE_SIMPSON

N = 21
CIRCLE_TOTAL_COST = 4.909717185052981
"""Total cost of the warm-started 21-knot circle plan before problem.py/transcription.py
split the planner (IPOPT, exact Hessians, MUMPS; cold: 4.909717182981596)."""


@pytest.fixture(scope="module")
def platform() -> Platform:
    return Platform.default()


@pytest.fixture(scope="module")
def planner(platform) -> CollocationPlanner:
    return CollocationPlanner(platform, knots_per_segment=N, warm_start=False)


@pytest.fixture(scope="module")
def circle_segment(planner):
    x0, xf, t0, duration = circle().segment(0)
    return x0, xf, duration, planner.solve_segment(x0, xf, duration, t0=t0)


def _rest(x, y, theta=0.0):
    s = np.zeros(7)
    s[[X.x, X.y, X.theta]] = (x, y, theta)
    return s


# ---------------------------------------------------------------------- independent checks
def hs_defects(platform: Platform, traj: Trajectory) -> np.ndarray:
    """Eq. (5) recomputed in numpy: x_{k+1} - x_k - dt/6 (f_k + 4 f_mid + f_{k+1})."""
    out = []
    for k in range(traj.n_knots - 1):
        h = traj.t[k + 1] - traj.t[k]
        fk, fk1 = platform.dynamics(traj.x[k], traj.u[k]), platform.dynamics(traj.x[k + 1], traj.u[k + 1])
        x_mid = 0.5 * (traj.x[k] + traj.x[k + 1]) + h / 8 * (fk - fk1)
        f_mid = platform.dynamics(x_mid, 0.5 * (traj.u[k] + traj.u[k + 1]))
        out.append(traj.x[k + 1] - traj.x[k] - h / 6 * (fk + 4 * f_mid + fk1))
    return np.array(out)


def qp_certificate(platform, planner, x0, xf, duration, u_guess):
    """Minimum of the segment with theta frozen at 0 in the rotation (dynamics linear:
    an exact convex QP), by KKT linear solves on an active set (started from the
    bounds ``u_guess`` touches), certified by primal feasibility and the signs of the
    bound multipliers.

    Returns (cost, u (N, nu), certified: bool)."""
    nx, nu = 7, platform.nu
    A = np.column_stack([platform.dynamics(np.eye(nx)[j] * (j != X.theta), np.zeros(nu)) for j in range(nx)])
    B = np.column_stack([platform.dynamics(np.zeros(nx), np.eye(nu)[j]) for j in range(nu)])
    dt = duration / (N - 1)
    nz = (nx + nu) * N
    ix = lambda k: slice(k * nx, (k + 1) * nx)  # noqa: E731
    iu = lambda k: slice(N * nx + k * nu, N * nx + (k + 1) * nu)  # noqa: E731
    rows, rhs = [], []
    eye = np.eye(nx)
    for k in range(N - 1):
        # x_mid = M0 x_k + M1 x_k1 + P0 u_k + P1 u_k1, all linear
        m0, m1 = 0.5 * eye + dt / 8 * A, 0.5 * eye - dt / 8 * A
        p0, p1 = dt / 8 * B, -dt / 8 * B
        # defect = x_k1 - x_k - dt/6 (A x_k + B u_k + 4 (A x_mid + B u_mid) + A x_k1 + B u_k1)
        g = np.zeros((nx, nz))
        g[:, ix(k)] = -eye - dt / 6 * (A + 4 * A @ m0)
        g[:, ix(k + 1)] = eye - dt / 6 * (A + 4 * A @ m1)
        g[:, iu(k)] = -dt / 6 * (B + 4 * (A @ p0 + 0.5 * B))
        g[:, iu(k + 1)] = -dt / 6 * (B + 4 * (A @ p1 + 0.5 * B))
        rows.append(g)
        rhs.append(np.zeros(nx))
    for k, xk in ((0, x0), (N - 1, xf)):
        g = np.zeros((nx, nz))
        g[:, ix(k)] = eye
        rows.append(g)
        rhs.append(xk)
    lo = np.concatenate([np.tile(planner.x_min, N), np.tile(planner.u_min, N)])
    hi = np.concatenate([np.tile(planner.x_max, N), np.tile(planner.u_max, N)])
    H = np.zeros((nz, nz))
    weights = planner.knot_weights(duration)
    for k in range(N):
        H[iu(k), iu(k)] = 2 * weights[k] * np.asarray(planner.R)
    aeq0, beq0 = np.vstack(rows), np.concatenate(rhs)

    # start from the bounds the planner's controls sit on, then a plain primal-dual
    # active-set loop; whatever set it ends on, the KKT sign conditions certify it
    u_flat = np.asarray(u_guess, dtype=float).ravel()
    is_u = np.arange(nz) >= nx * N
    z_guess = np.concatenate([np.zeros(nx * N), u_flat])
    at_lo = set(np.flatnonzero(is_u & (z_guess - lo < 1e-7)).tolist())
    at_hi = set(np.flatnonzero(is_u & (hi - z_guess < 1e-7)).tolist())
    for _ in range(50):
        lo_idx, hi_idx = sorted(at_lo), sorted(at_hi)
        active = np.array(lo_idx + hi_idx, dtype=int)
        fix = np.zeros((active.size, nz))
        fix[np.arange(active.size), active] = 1.0
        aeq = np.vstack([aeq0, fix])
        beq = np.concatenate([beq0, lo[lo_idx], hi[hi_idx]])
        m = aeq.shape[0]
        kkt = np.block([[H, aeq.T], [aeq, np.zeros((m, m))]])
        sol = np.linalg.solve(kkt, np.concatenate([np.zeros(nz), beq]))
        z, lam = sol[:nz], sol[nz:]
        nu_fix = lam[m - active.size:]  # H z + A' lam = 0 gives bound multipliers mu = -nu (lower), +nu (upper)
        mu = np.concatenate([-nu_fix[: len(lo_idx)], nu_fix[len(lo_idx):]])
        below = [i for i in np.flatnonzero(z < lo - 1e-12) if i not in at_lo]
        above = [i for i in np.flatnonzero(z > hi + 1e-12) if i not in at_hi]
        if below or above:
            at_lo.update(below)
            at_hi.update(above)
            continue
        if mu.size and mu.min() < -1e-12:
            worst = int(active[np.argmin(mu)])
            at_lo.discard(worst)
            at_hi.discard(worst)
            continue
        cost = 0.5 * z @ H @ z
        return cost, z[nx * N:].reshape(N, nu), True
    return math.nan, None, False


def simulate_open_loop(platform, traj: Trajectory, n_eval: int = 201):
    """Integrate the continuous model with the plan's piecewise-linear control."""
    sol = solve_ivp(
        lambda t, x: platform.dynamics(x, traj.control_at(t)), (traj.t0, traj.tf), traj.x[0],
        method="DOP853", rtol=1e-11, atol=1e-12, t_eval=np.linspace(traj.t0, traj.tf, n_eval),
    )
    assert sol.success
    return sol.t, sol.y.T


# ---------------------------------------------------------------------- one segment
def test_segment_solves_and_reports(circle_segment, planner):
    _, _, duration, res = circle_segment
    assert res.success and res.status == "Solve_Succeeded"
    assert 0 < res.iterations < 100 and res.solve_time > 0
    assert res.trajectory.n_knots == N and res.trajectory.duration == pytest.approx(duration)
    u = res.trajectory.u
    assert res.cost == pytest.approx(float(np.einsum("ki,ij,kj->", u, planner.R, u)), rel=1e-12)


def test_segment_satisfies_collocation_defects(platform, circle_segment):
    *_, res = circle_segment
    assert np.abs(hs_defects(platform, res.trajectory)).max() < 1e-10


def test_segment_hits_endpoints_and_bounds(circle_segment, planner):
    x0, xf, _, res = circle_segment
    traj = res.trajectory
    np.testing.assert_allclose(traj.x[0], x0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(traj.x[-1], xf, rtol=0, atol=1e-12)
    assert np.all(traj.x >= planner.x_min - 1e-9) and np.all(traj.x <= planner.x_max + 1e-9)
    assert np.all(traj.u >= planner.u_min - 1e-9) and np.all(traj.u <= planner.u_max + 1e-9)


def test_segment_is_optimal_against_independent_qp(platform, planner, circle_segment):
    x0, xf, duration, res = circle_segment
    # with a constant heading the optimum keeps theta at 0, so the frozen-theta QP is the same problem
    assert np.abs(res.trajectory.x[:, X.theta]).max() < 1e-8
    cost, u_qp, certified = qp_certificate(platform, planner, x0, xf, duration, res.trajectory.u)
    assert certified, "KKT conditions of the independent QP not met on the planner's active set"
    assert res.cost == pytest.approx(cost, rel=1e-6)
    # thrust along the cost's flat directions (a counter-firing quartet adds no force or
    # torque and only second-order cost) is settled by IPOPT to about 1e-6 N
    np.testing.assert_allclose(res.trajectory.u, u_qp, rtol=0, atol=1e-5)


def test_line_is_optimal_against_independent_qp(platform, planner):
    x0, xf, _, duration = line().segment(0)
    res = planner.solve_segment(x0, xf, duration)
    cost, _, certified = qp_certificate(platform, planner, x0, xf, duration, res.trajectory.u)
    assert certified and res.cost == pytest.approx(cost, rel=1e-6)


def test_trapezoid_cost_has_no_dip_at_the_waypoints(platform):
    planner = CollocationPlanner(platform, knots_per_segment=N, cost_quadrature="trapezoid", warm_start=False)
    x0, xf, _, duration = circle().segment(0)
    res = planner.solve_segment(x0, xf, duration)
    thrust = np.abs(res.trajectory.u[:, 1:]).sum(axis=1)
    assert thrust[0] == pytest.approx(thrust[1], rel=0.05) and thrust[-1] == pytest.approx(thrust[-2], rel=0.05)
    plain = CollocationPlanner(platform, knots_per_segment=N, warm_start=False).solve_segment(x0, xf, duration)
    plain_thrust = np.abs(plain.trajectory.u[:, 1:]).sum(axis=1)
    assert plain_thrust[0] < 0.6 * plain_thrust[1]  # eq. (5) as printed: the end knots get about half
    cost, _, certified = qp_certificate(platform, planner, x0, xf, duration, res.trajectory.u)
    assert certified and res.cost == pytest.approx(cost, rel=1e-6)


def test_open_loop_simulation_follows_the_plan(platform, circle_segment):
    *_, res = circle_segment
    t, x = simulate_open_loop(platform, res.trajectory)
    err = np.abs(x - res.trajectory.state_at(t))
    assert err[:, [X.x, X.y]].max() < 1e-4  # well below a millimetre (here ~1e-12: HS is exact for this case)


def test_open_loop_simulation_with_rotation(platform, planner):
    """Turning 90 degrees on the line makes the dynamics nonlinear; HS is no longer
    exact, but the continuous model still follows the plan to a fraction of a mm."""
    x0, xf = _rest(0.5, 1.5, 0.0), _rest(1.75, 1.5, math.pi / 2)
    res = planner.solve_segment(x0, xf, 30.0)
    assert res.success
    assert np.abs(hs_defects(platform, res.trajectory)).max() < 1e-10
    t, x = simulate_open_loop(platform, res.trajectory)
    err = np.abs(x - res.trajectory.state_at(t))
    assert err[:, [X.x, X.y]].max() < 1e-4
    assert err[:, X.theta].max() < 1e-4


def test_transcription_defects_vanish_at_a_solution_and_only_there(platform, planner, circle_segment):
    """The transcription's own defect function against the numpy recomputation above."""
    x0, xf, duration, res = circle_segment
    hs = planner.transcription
    p = hs.parameters(duration)
    z = hs.pack(res.trajectory.x, res.trajectory.u)
    g = np.asarray(hs.defects(z, p)).ravel()
    assert g.shape == ((N - 1) * 7,) and np.abs(g).max() < 1e-10
    rng = np.random.default_rng(0)
    u = res.trajectory.u + rng.uniform(0.0, 0.05, res.trajectory.u.shape)
    traj = Trajectory(res.trajectory.t, res.trajectory.x, u, res.trajectory.xdot)
    g_bad = np.asarray(hs.defects(hs.pack(traj.x, u), p)).ravel()
    assert np.abs(g_bad).max() > 1e-4
    np.testing.assert_allclose(g_bad, hs_defects(platform, traj).ravel(), rtol=0, atol=1e-12)
    xs, us = hs.unpack(z)
    assert np.array_equal(xs, res.trajectory.x) and np.array_equal(us, res.trajectory.u)
    lbz, ubz = hs.bounds(x0, xf)
    assert np.array_equal(lbz[:7], x0) and np.array_equal(ubz[-7 - N * platform.nu:-N * platform.nu], xf)


# ---------------------------------------------------------------------- plans
def test_plan_passes_through_waypoints(platform):
    planner = CollocationPlanner(platform, knots_per_segment=11)  # warm-started
    wp = Waypoints(circle().times[:4], circle().states[:4], name="quarter")
    calls = []
    plan = planner.plan(wp, progress=lambda i, n, r: calls.append((i, n, r.index)))
    assert calls == [(0, 3, 0), (1, 3, 1), (2, 3, 2)]
    assert isinstance(plan, Plan) and plan.n_segments == 3
    np.testing.assert_allclose(plan.trajectory.state_at(wp.times), wp.states, rtol=0, atol=1e-12)
    assert plan.total_cost == pytest.approx(sum(s.cost for s in plan.segments))
    assert plan.solve_time == pytest.approx(sum(s.solve_time for s in plan.segments))
    assert plan.trajectory.t0 == wp.t0 and plan.trajectory.tf == pytest.approx(wp.tf)
    # warm-started and cold solves agree
    cold = CollocationPlanner(platform, knots_per_segment=11, warm_start=False).plan(wp)
    np.testing.assert_allclose([s.cost for s in plan.segments], [s.cost for s in cold.segments], rtol=1e-7)
    for seg in plan.segments:
        assert np.abs(hs_defects(platform, seg.trajectory)).max() < 1e-10


def test_full_circle(platform):
    """The paper's 40 segments (the one test that plans them all): every segment
    solves, the plan closes on its start and passes every waypoint at its time."""
    wp = circle()
    plan = CollocationPlanner(platform, knots_per_segment=N).plan(wp)
    assert plan.n_segments == 40 and all(s.success for s in plan.segments)
    np.testing.assert_allclose(plan.trajectory.state_at(wp.times), wp.states, rtol=0, atol=1e-12)
    costs = np.array([s.cost for s in plan.segments])
    np.testing.assert_allclose(costs, costs.mean(), rtol=1e-5)  # the segments are alike up to rotation
    # the optimum saved before the problem was split from its transcription (same IPOPT path)
    assert plan.total_cost == pytest.approx(CIRCLE_TOTAL_COST, rel=1e-9)
    assert plan.trajectory.n_knots == 40 * N  # each boundary kept as a break: the control jumps (a little)


def test_plan_save_load(tmp_path, platform):
    plan = CollocationPlanner(platform, knots_per_segment=5).plan(Waypoints(circle().times[:3], circle().states[:3]))
    path = plan.save(tmp_path / "plan.json")
    data = json.loads(path.read_text())
    assert np.array(data["u"]).shape == (plan.trajectory.n_knots, 9)
    assert [s["status"] for s in data["segments"]] == ["Solve_Succeeded"] * 2
    back = Plan.load(path)
    assert back.total_cost == plan.total_cost and back.n_segments == 2
    np.testing.assert_array_equal(back.segments[1].trajectory.x, plan.segments[1].trajectory.x)
    np.testing.assert_array_equal(back.waypoints.states, plan.waypoints.states)


def test_planner_is_a_planner(planner):
    assert isinstance(planner, Planner)


# ---------------------------------------------------------------------- refusals
def test_refuses_waypoint_off_the_floor(planner):
    wp = Waypoints(np.array([0.0, 10.0]), np.array([_rest(0.0, 0.0), _rest(3.0, 0.0)]))
    msg = r"segment 0 .*end state \(waypoint 1\): x = 3 m is outside \[-2\.4, 2\.4\].*floor area"
    with pytest.raises(InfeasiblePlanError, match=msg):
        planner.plan(wp)


def test_refuses_state_outside_limits(planner):
    fast = _rest(0.0, 0.0)
    fast[X.ydot] = 0.8
    with pytest.raises(InfeasiblePlanError, match=r"waypoint 0\): ydot = 0\.8 m/s .* limits\.speed"):
        planner.solve_segment(fast, _rest(0.0, 4.0), 20.0)
    spin = _rest(0.0, 0.0)
    spin[X.omega_rw] = 100.0
    with pytest.raises(InfeasiblePlanError, match="omega_rw = 100 rad/s .*max_speed"):
        planner.solve_segment(_rest(0.0, 0.0), spin, 20.0)


def test_edge_margin_shrinks_the_floor(platform):
    planner = CollocationPlanner(platform, knots_per_segment=3, edge_margin=0.35)
    with pytest.raises(InfeasiblePlanError, match=r"x = 2\.3 m is outside \[-2\.05, 2\.05\]"):
        planner.check_segment(_rest(0.0, 0.0), _rest(2.3, 0.0), 20.0)


def test_refuses_segment_too_short(planner):
    msg = r"segment 0 .*2 s is too short for the thrust available: changing x .* at least 6\.027 s"
    with pytest.raises(InfeasiblePlanError, match=msg):
        planner.plan(line(duration=2.0))


def test_refuses_times_not_increasing_and_bad_shapes(planner):
    states = np.array([_rest(0, 0), _rest(0.1, 0), _rest(0.2, 0)])
    with pytest.raises(InfeasiblePlanError, match=r"strictly increasing, but waypoint 2 \(t = 5 s\)"):
        Waypoints(np.array([0.0, 10.0, 5.0]), states)
    with pytest.raises(InfeasiblePlanError, match=r"shape \(K, 7\) = \(2, 7\)"):
        Waypoints(np.array([0.0, 10.0]), np.zeros((2, 6)))
    with pytest.raises(InfeasiblePlanError, match="must have shape"):
        planner.solve_segment(np.zeros(6), np.zeros(7), 10.0)
    with pytest.raises(InfeasiblePlanError, match="duration must be positive"):
        planner.solve_segment(np.zeros(7), np.zeros(7), 0.0)


def test_duration_bound_is_necessary_not_sufficient(platform):
    """Just above the refusal threshold the check lets the request through (it only
    refuses what no solution can meet); IPOPT then reports the failure, with the
    segment inspectable on the exception."""
    planner = CollocationPlanner(platform, knots_per_segment=11, ipopt_options={"max_iter": 100})
    x0, xf = _rest(0.0, 0.0), _rest(1.0, 0.0)
    t_min = planner.min_duration(x0, xf)
    assert t_min == pytest.approx(2 * math.sqrt(1.0 / planner._a_max))
    wp = Waypoints(np.array([0.0, 1.01 * t_min]), np.array([x0, xf]))
    with pytest.raises(SegmentFailedError, match=r"segment 0 \(t = 0 \.\. .* s\): the solver failed with status") as info:
        planner.plan(wp)
    assert isinstance(info.value, InfeasiblePlanError)
    assert info.value.index == 0 and not info.value.result.success
    assert info.value.result.trajectory.n_knots == 11
    # the bound assumes the best direction, |F| = 20 sqrt(2) N; along the body's x axis
    # only 20 N: a rest-to-rest move takes 2^(1/4) = 1.19 times the continuous bound
    res = planner.solve_segment(x0, xf, 1.25 * t_min * math.sqrt(KAPPA_HERMITE_SIMPSON))
    assert res.success


@pytest.mark.parametrize(
    "dp, v0, vf, a, expected",
    [
        (1.0, 0.0, 0.0, 1.0, 2.0),  # rest to rest: 2 sqrt(d / a)
        (0.5, 1.0, 0.0, 1.0, 1.0),  # pure braking: v0 / a
        (0.0, 1.0, -1.0, 1.0, 2.0),  # turn around in place
        (-1.0, 0.0, 0.0, 4.0, 1.0),
    ],
)
def test_min_time_double_integrator(dp, v0, vf, a, expected):
    assert min_time_double_integrator(dp, v0, vf, a) == pytest.approx(expected)


# ---------------------------------------------------------------------- waypoint sets
def test_circle_waypoints():
    wp = circle()
    assert len(wp) == 41 and wp.n_segments == 40 and wp.tf == 200.0
    np.testing.assert_allclose(wp.states[-1], wp.states[0])
    r = np.hypot(wp.states[:, X.x] - 0.5, wp.states[:, X.y] - 2.0)
    np.testing.assert_allclose(r, 0.5)
    speed = np.hypot(wp.states[:, X.xdot], wp.states[:, X.ydot])
    np.testing.assert_allclose(speed, 2 * math.pi * 0.5 / 200.0)
    radial = (wp.states[:, X.x] - 0.5) * wp.states[:, X.xdot] + (wp.states[:, X.y] - 2.0) * wp.states[:, X.ydot]
    np.testing.assert_allclose(radial, 0.0, atol=1e-15)
    assert np.all(wp.states[:, X.theta] == 0.0)
    turning = circle(heading="tangent", n_states=4, closed=False)
    np.testing.assert_allclose(turning.states[:, X.theta], [0, math.pi / 2, math.pi, 3 * math.pi / 2])
    np.testing.assert_allclose(turning.states[:, X.thetadot], 2 * math.pi / 200.0)
    assert len(circle(closed=False)) == 40


def test_semicircle_and_line():
    half = semicircle()
    assert len(half) == 21 and half.tf == 100.0
    np.testing.assert_allclose(half.states[-1, [X.x, X.y]], [0.0, 2.0], atol=1e-12)
    ln = line()
    assert len(ln) == 2 and np.all(ln.states[:, X.xdot:] == 0)
    np.testing.assert_allclose(ln.states[:, [X.x, X.y]], [[0.5, 1.5], [1.75, 1.5]])


def test_scenario_registry():
    assert scenario_names() == ("circle", "line", "semicircle", "square")
    assert scenario_waypoints("semicircle").n_segments == 20
    msg = r"unknown scenario 'hexagon'; built-in scenarios: \['circle', 'line', 'semicircle', 'square'\]"
    with pytest.raises(ConfigError, match=msg):
        scenario_waypoints("hexagon")


def test_yaml_round_trip_and_errors(tmp_path):
    wp = Waypoints(circle().times[:3], circle().states[:3], name="arc")
    import yaml

    path = tmp_path / "arc.yaml"
    path.write_text(yaml.safe_dump({**wp.to_dict(), "planner": {"knots_per_segment": 5}}))
    back = from_yaml(path)
    np.testing.assert_array_equal(back.states, wp.states)
    np.testing.assert_array_equal(back.times, wp.times)
    path.write_text("waypoints:\n  - {t: 0, x: 0, y: 0}\n  - {t: 1, x: 0, y: 0, yaw: 1}\n")
    with pytest.raises(ConfigError, match=r"waypoints\[1\]: unknown key\(s\) \['yaw'\]"):
        from_yaml(path)
    path.write_text("waypoints:\n  - {t: 0, x: 0, y: 0}\n  - {t: 1, y: 0}\n")
    with pytest.raises(ConfigError, match=r"waypoints\[1\]: 'x' is missing"):
        from_yaml(path)


def test_planner_config_errors(platform):
    with pytest.raises(ConfigError, match="R must have 9 entries"):
        CollocationPlanner(platform, R=[1, 2, 3])
    with pytest.raises(ConfigError, match="knots_per_segment must be an integer >= 2"):
        CollocationPlanner(platform, knots_per_segment=1)
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['knots'\]"):
        CollocationPlanner.from_config(platform, {"knots": 5})
    with pytest.raises(ConfigError, match="x_min < x_max"):
        CollocationPlanner(platform, floor_area=(1, 0, 0, 1))
    with pytest.raises(ConfigError, match="name 'ilqr' is not this planner; use 'collocation'"):
        CollocationPlanner.from_config(platform, {"name": "ilqr"})
    with pytest.raises(ConfigError, match="positive semi-definite"):
        CollocationPlanner(platform, R=-1.0)


def test_planner_config_forms(platform):
    planner = CollocationPlanner.from_config(platform, {"name": "collocation", "R": 2.0, "knots_per_segment": 5},
                                             knots_per_segment=3)
    assert planner.knots == 3 and np.array_equal(planner.R, 2.0 * np.eye(9))
    assert planner.floor_area == (-2.4, 2.4, -4.5, 4.5)  # the default floor's
    assert planner.info["name"] == "collocation" and planner.info["R"][0][0] == 2.0


# ---------------------------------------------------------------------- command line
def test_cli_plan_builtin(tmp_path, capsys):
    out = tmp_path / "plan.json"
    assert cli_main(["plan", "line", "-o", str(out), "--knots", "11"]) == 0
    printed = capsys.readouterr().out
    assert "planned 'line': 1 segment(s)" in printed and "total cost" in printed
    data = json.loads(out.read_text())
    assert np.array(data["t"]).shape == (11,) and np.array(data["x"]).shape == (11, 7)
    assert np.array(data["u"]).shape == (11, 9) and "total_cost" in data
    assert data["segments"][0]["status"] == "Solve_Succeeded" and data["segments"][0]["solve_time"] > 0
    assert Trajectory.load(out).n_knots == 11


def test_cli_plan_yaml_and_refusal(tmp_path, capsys):
    import yaml

    wp = Waypoints(circle().times[:3], circle().states[:3])
    path = tmp_path / "arc.yaml"
    path.write_text(yaml.safe_dump({**wp.to_dict(), "planner": {"knots_per_segment": 7, "R": [1] * 9}}))
    out = tmp_path / "arc.npz"
    assert cli_main(["plan", str(path), "-o", str(out), "--no-progress"]) == 0
    assert Trajectory.load(out).n_knots in (13, 14)  # two segments of 7 knots, one boundary (kept as a break or not)
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"waypoints": [{"t": 0.0, "x": 0.0, "y": 0.0}, {"t": 1.0, "x": 2.0, "y": 0.0}]}))
    assert cli_main(["plan", str(bad), "-o", str(tmp_path / "bad.json")]) == 2
    assert "too short for the thrust available" in capsys.readouterr().err

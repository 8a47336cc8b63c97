"""The receding-horizon controller (control/mpc.py) and the reference re-timing
(control/retime.py), checked against TVLQR and by closed-loop simulation."""

from __future__ import annotations

import numpy as np
import pytest

from flatfloor import ConfigError, Platform
from flatfloor.control import PairAllocator, TVLQRController
from flatfloor.control.mpc import MPCController
from flatfloor.control.retime import ReferenceClock
from flatfloor.core.interfaces import BuildContext
from flatfloor.core.messages import Estimate
from flatfloor.core.trajectory import Trajectory
from flatfloor.model.floor import Floor
from flatfloor.sim.sensors import SensorConfig
from flatfloor.system.registry import build_component

P = Platform.default()
CTX = BuildContext(P, SensorConfig(), 1e-3, Floor.flat())
Q = [100.0, 100.0, 100.0, 10.0, 10.0, 10.0, 0.01]
Q_PRESET = [15000.0, 15000.0, 5000.0, 20.0, 20.0, 250.0, 0.01]  # the default preset's


def _estimate(x, d=None, t=0.0):
    return Estimate(t, np.asarray(x, float), np.eye(7), np.zeros(3) if d is None else np.asarray(d, float))


def _line(bias: float = 0.0) -> Trajectory:
    """0.5 m along x in 20 s (smooth step), thrust on the +x / -x pairs; ``bias`` N more
    on every thruster (counter-facing pairs: no net wrench) keeps thrust bounds inactive."""
    t = np.linspace(0.0, 20.0, 41)
    s = t / 20.0
    x = np.zeros((41, 7))
    x[:, 0] = 0.5 * (3 * s**2 - 2 * s**3)
    x[:, 3] = 0.5 * (6 * s - 6 * s**2) / 20.0
    acc = 0.5 * (6 - 12 * s) / 400.0
    u = np.zeros((41, 9))
    u[:, [4, 7]] = np.maximum(acc, 0)[:, None] * P.mass / 2
    u[:, [3, 8]] = np.maximum(-acc, 0)[:, None] * P.mass / 2
    u[:, 1:] += bias
    return Trajectory.from_knots(t, x, u, P.dynamics)


def _rk4(x, u, seconds, h=0.01):
    for _ in range(int(round(seconds / h))):
        f = lambda z: P.dynamics(z, u)  # noqa: E731
        k1 = f(x); k2 = f(x + h / 2 * k1); k3 = f(x + h / 2 * k2); k4 = f(x + h * k3)  # noqa: E702
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def _track(ctrl, traj, offset, seconds=20.0, allocate=True):
    """Closed loop at the controller's rate on the continuous model; returns the final
    state, the position errors per tick and the commands."""
    alloc = PairAllocator(CTX) if allocate else None
    x = traj.state_at(0.0) + offset
    period = 1.0 / ctrl.rate_hz
    errors, commands = [], []
    for k in range(int(round(seconds * ctrl.rate_hz))):
        t = k * period
        est = _estimate(x, t=t)
        u = ctrl.command(t, est)
        commands.append(u)
        if alloc is not None:
            u = alloc.allocate(u, est)
        x = _rk4(x, u, period)
        errors.append(np.hypot(*(x[:2] - traj.state_at(t + period)[:2])))
    return x, np.array(errors), np.array(commands)


# ---------------------------------------------------------------------- against TVLQR
def test_mpc_and_tvlqr_commands_agree_where_no_bound_is_active():
    """Both minimise the same quadratic cost: on the default short horizon (0.6 s, 4
    knots) the terminal cost is TVLQR's cost-to-go, and the input is charged by the
    wrench it makes, so the body wrench they ask for agrees (measured: within 4-5 % of
    the feedback, the rest the knot spacing and the first-order hold)."""
    traj = _line()
    tvlqr = TVLQRController(CTX, rate_hz=10.0, Q=Q, R=1.0)
    mpc = MPCController(CTX, rate_hz=10.0, Q=Q, R=1.0, time_budget_s=10.0)
    tvlqr.reset(traj)
    mpc.reset(traj)
    w = P.wrench_matrix
    for t, dx in ((2.0, [0.02, -0.01, 0.03, 0, 0, 0, 0]), (8.0, [-0.01, 0.02, -0.02, 0.002, 0, 0.001, 0])):
        x = traj.state_at(t) + np.array(dx)
        w_lqr = w @ tvlqr.command(t, _estimate(x, t=t))
        w_mpc = w @ mpc.command(t, _estimate(x, t=t))
        feedback = np.linalg.norm(w_lqr - w @ traj.control_at(t))
        assert feedback > 0.05  # the offset asks for a real correction
        assert np.linalg.norm(w_mpc - w_lqr) < 0.1 * feedback
    assert mpc.stats["fallbacks"] == 0
    without = MPCController(CTX, rate_hz=10.0, Q=Q, R=1.0, time_budget_s=10.0, terminal_cost=False)
    without.reset(traj)
    x = traj.state_at(2.0) + np.array([0.02, -0.01, 0.03, 0, 0, 0, 0])
    w_short = w @ without.command(2.0, _estimate(x, t=2.0))
    tvlqr.reset(traj)
    w_lqr = w @ tvlqr.command(2.0, _estimate(x, t=2.0))
    # without the cost-to-go a 0.6 s horizon is too short to see the error's cost (measured 92 % off)
    assert np.linalg.norm(w_short - w_lqr) > 0.5 * np.linalg.norm(w_lqr - w @ traj.control_at(2.0))


def test_mpc_and_tvlqr_track_the_plan_to_a_similar_error():
    traj = _line()
    offset = np.array([0.05, -0.03, 0.05, 0, 0, 0, 0])
    tvlqr = TVLQRController(CTX, rate_hz=10.0, Q=Q, R=1.0)
    mpc = MPCController(CTX, rate_hz=10.0, Q=Q, R=1.0, time_budget_s=10.0)
    tvlqr.reset(traj)
    mpc.reset(traj)
    x_l, e_l, _ = _track(tvlqr, traj, offset)
    x_m, e_m, u_m = _track(mpc, traj, offset, allocate=False)
    start = np.hypot(0.05, -0.03)
    for x in (x_l, x_m):
        err = x - traj.state_at(20.0)
        assert np.hypot(err[0], err[1]) < 0.05 * start and abs(err[2]) < 0.05 * 0.05  # 5.8 cm -> under 3 mm
    rms_l, rms_m = np.sqrt(np.mean(e_l**2)), np.sqrt(np.mean(e_m**2))
    assert 0.9 < rms_m / rms_l < 1.1  # measured: 2.430 cm and 2.434 cm
    # the MPC's own command is realisable as it stands: no allocator needed
    assert np.all(u_m >= P.u_min) and np.all(u_m <= P.u_max)


def test_mpc_respects_the_thrust_bounds_when_it_saturates():
    """A push the thrusters cannot cancel (25 N against two 10 N thrusters per
    direction, 30 N m against four 3.5 N m thrusters and the 1.44 N m wheel): commands
    stay within bounds and oppose the push with all the authority there is."""
    traj = _line()
    mpc = MPCController(CTX, rate_hz=10.0, Q=Q_PRESET, R=1.0, disturbance_feedforward=True, time_budget_s=10.0)
    mpc.reset(traj)
    x = traj.state_at(2.0)
    most = {0: 20.0, 1: 20.0, 2: 4 * 0.35 * 10.0 + P.wheel.max_torque}
    for t, d in ((2.0, [25.0, 0.0, 0.0]), (2.1, [0.0, -25.0, 0.0]), (2.2, [0.0, 0.0, 30.0])):
        u = mpc.command(t, _estimate(x, d, t=t))
        assert np.all(u >= P.u_min) and np.all(u <= P.u_max)
        axis = int(np.flatnonzero(d)[0])
        against = -np.sign(d[axis]) * (P.wrench_matrix @ u)[axis]  # heading 0: body axes are world axes
        assert against > 0.99 * most[axis]
    assert mpc.stats["solves"] == 3 and mpc.stats["fallbacks"] == 0


def test_mpc_without_a_wheel_keeps_its_state_boxes():
    """Without a wheel ``omega_rw`` is pinned to 0 (its box is one value no input moves):
    the QP must not count that as a box it cannot meet."""
    platform = Platform.load("nowheel8")
    ctx = BuildContext(platform, SensorConfig(), 1e-3, Floor.flat())
    traj = _line()
    mpc = MPCController(ctx, rate_hz=10.0, time_budget_s=10.0)
    mpc.reset(traj)
    for k in range(5):
        t = 1.0 + 0.1 * k
        u = mpc.command(t, _estimate(traj.state_at(t) + np.r_[0.01, -0.01, 0.02, 0, 0, 0, 0], t=t))
        assert u[0] == 0.0 and np.all(u >= platform.u_min) and np.all(u <= platform.u_max)
    assert mpc.stats["state_boxes_dropped"] == 0 and mpc.stats["fallbacks"] == 0


def test_mpc_predicts_with_the_estimated_disturbance():
    traj = _line(bias=2.0)
    d = np.array([0.4, -0.2, 0.05])
    plain = MPCController(CTX, rate_hz=10.0, Q=Q_PRESET, R=1.0, time_budget_s=10.0)
    aware = MPCController(CTX, rate_hz=10.0, Q=Q_PRESET, R=1.0, disturbance_feedforward=True, time_budget_s=10.0)
    plain.reset(traj)
    aware.reset(traj)
    x = traj.state_at(0.0)
    planned = np.mean(traj.control_at(np.linspace(0.0, 0.1, 101)), axis=0)  # the plan's input over the period
    nominal = P.dynamics(x, planned)[3:6]
    push = np.abs(d / np.array([P.mass, P.mass, P.body_inertia]))
    # without the estimate the push goes unopposed on the first tick; with it, the
    # input that cancels it is free, so it is cancelled as TVLQR's feed-forward does
    # (measured: the force to 1e-8, the torque to 4 %: the wheel's share spins it up)
    off_plain = np.abs(P.dynamics(x, plain.command(0.0, _estimate(x, d)), d)[3:6] - nominal)
    off_aware = np.abs(P.dynamics(x, aware.command(0.0, _estimate(x, d)), d)[3:6] - nominal)
    np.testing.assert_allclose(off_plain, push, rtol=1e-3)
    assert np.all(off_aware < 0.06 * push)


def _heading_off_ticks(traj, n=20):
    """Estimates near the plan with the heading 0.3 rad off: the thrusters' directions
    differ from the plan's, so the transcription is nonlinear where it is solved."""
    rng = np.random.default_rng(1)
    ticks = []
    for k in range(n):
        t = 2.0 + 0.1 * k
        x = traj.state_at(t) + np.r_[rng.normal(0, 0.01, 2), 0.3 + rng.normal(0, 0.01), rng.normal(0, 0.002, 3), 0]
        ticks.append((t, _estimate(x, t=t)))
    return ticks


def test_warm_start_reduces_iterations():
    """From the previous solution shifted, IPOPT needs about half the iterations
    (measured 6.3 against 11.6 a tick), and the real-time iteration's one QP lands
    next to the converged solution (measured 0.001 N against 0.038 N from the plan)."""
    traj = _line()
    ticks = _heading_off_ticks(traj)

    def run(**options):
        mpc = MPCController(CTX, rate_hz=10.0, Q=Q, R=1.0, time_budget_s=10.0, **options)
        mpc.reset(traj)
        commands = np.array([mpc.command(t, est) for t, est in ticks])
        assert mpc.stats["fallbacks"] == 0
        return commands, mpc.iterations

    _, warm = run(solver="ipopt", warm_start=True)
    _, cold = run(solver="ipopt", warm_start=False)
    assert warm.mean() < 0.7 * cold.mean()
    converged, iterations = run(max_iter=30)
    assert np.all(iterations > 1)  # converging takes several QPs: the problem is nonlinear here
    error = {}
    for warm_start in (True, False):
        commands, iterations = run(warm_start=warm_start)  # one QP a tick
        assert np.all(iterations == 1)
        error[warm_start] = np.median(np.linalg.norm(P.wrench_matrix @ (commands - converged).T, axis=0))
    assert error[True] < 0.1 * error[False]


# ---------------------------------------------------------------------- fallback and errors
def test_a_solve_over_budget_falls_back_and_is_counted():
    traj = _line()
    mpc = MPCController(CTX, rate_hz=10.0, Q=Q, R=1.0, time_budget_s=1e-9)
    mpc.reset(traj)
    x = traj.state_at(0.0) + np.array([0.01, 0, 0, 0, 0, 0, 0])
    u = mpc.command(0.0, _estimate(x))
    np.testing.assert_allclose(u, np.clip(traj.control_at(0.0), P.u_min, P.u_max))  # no solution yet: the plan's input
    assert mpc.stats["fallbacks"] == 1 and mpc.stats["solves"] == 1


def test_fallback_uses_the_previous_solution_shifted():
    traj = _line()
    mpc = MPCController(CTX, rate_hz=10.0, Q=Q, R=1.0, time_budget_s=10.0)
    mpc.reset(traj)
    x = traj.state_at(0.0) + np.array([0.02, 0, 0, 0, 0, 0, 0])
    mpc.command(0.0, _estimate(x))
    _, _, planned = mpc.last_solution
    mpc.time_budget_s = 1e-9
    u = mpc.command(0.2, _estimate(x, t=0.2))  # knots are 0.2 s apart: from the second knot of the last solve
    # the mean of the last solve's first-order hold over the next period, [0.2 s, 0.3 s]
    np.testing.assert_allclose(u, planned[1] + 0.25 * (planned[2] - planned[1]), atol=1e-12)
    assert mpc.fallbacks == 1 and mpc.failures == 0


def test_mpc_options_are_checked_by_name():
    with pytest.raises(ConfigError, match=r"controller: unknown option\(s\) \['gain'\]"):
        MPCController(CTX, gain=1)
    with pytest.raises(ConfigError, match="controller.knots must be an integer >= 2"):
        MPCController(CTX, knots=1)
    with pytest.raises(ConfigError, match="controller.solver must be one of"):
        MPCController(CTX, solver="newton")
    with pytest.raises(ConfigError, match="controller.horizon_s must be a positive"):
        MPCController(CTX, horizon_s=0)
    with pytest.raises(ConfigError, match="controller.retime_rate must be in"):
        MPCController(CTX, retime=True, retime_rate=2.0).reset(_line())
    with pytest.raises(ConfigError, match="call reset"):
        MPCController(CTX).command(0.0, _estimate(np.zeros(7)))


def test_mpc_is_a_registered_controller():
    ctrl = build_component("controller", {"name": "mpc", "rate_hz": 10, "horizon_s": 1.0, "knots": 6}, CTX)
    assert isinstance(ctrl, MPCController) and ctrl.rate_hz == 10
    ctrl.reset(_line())
    u = ctrl.command(0.0, _estimate(_line().state_at(0.0)))
    assert u.shape == (P.nu,)


# ---------------------------------------------------------------------- retiming
def test_retiming_holds_when_held_back_and_advances_when_ahead():
    traj = _line()
    start = traj.state_at(5.0)
    held = ReferenceClock(traj)
    held.reset(5.0)
    for k in range(1, 21):  # the platform is held at its t = 5 s position for 2 s
        tau = held.update(5.0 + 0.1 * k, start)
    assert tau == pytest.approx(5.0, abs=1e-3)
    ahead = ReferenceClock(traj, max_rate_change=0.5)
    ahead.reset(5.0)
    taus = [ahead.update(5.0 + 0.1 * k, traj.state_at(5.0 + 0.3 * k)) for k in range(1, 11)]  # moving 3x faster
    assert np.allclose(np.diff([5.0, *taus]), 0.15)  # advanced at the bounded rate 1.5
    on_plan = ReferenceClock(traj)
    on_plan.reset(5.0)
    taus = [on_plan.update(5.0 + 0.1 * k, traj.state_at(5.0 + 0.1 * k)) for k in range(1, 11)]
    np.testing.assert_allclose(taus, 5.0 + 0.1 * np.arange(1, 11), atol=1e-6)  # on the plan: the clock


def test_retimed_mpc_does_not_drive_back_to_a_stale_point():
    """Held back for 3 s, a clock-indexed tracker's reference runs away and it then
    rushes; the retimed one resumes from where the platform is."""
    traj = _line()
    results = {}
    for retime in (False, True):
        mpc = MPCController(CTX, rate_hz=10.0, Q=Q, R=1.0, retime=retime, time_budget_s=10.0)
        mpc.reset(traj)
        x = traj.state_at(4.0)
        for k in range(30):  # the platform is held still at its t = 4 s position
            mpc.command(4.0 + 0.1 * k, _estimate(x, t=4.0 + 0.1 * k))
        held = x.copy()
        held[3:6] = 0.0
        results[retime] = (mpc.reference_time(7.0, _estimate(held, t=7.0)), P.wrench_matrix @ mpc.command(7.1, _estimate(held, t=7.1)))
    tau_clock, w_clock = results[False]
    tau_retimed, w_retimed = results[True]
    assert tau_clock == 7.0 and tau_retimed < 4.5
    gap = {tau: abs(traj.state_at(tau)[0] - traj.state_at(4.0)[0]) for tau in (tau_clock, tau_retimed)}
    assert gap[tau_retimed] < 0.005 < 0.05 < gap[tau_clock]  # the reference waits by the platform
    assert 0 < w_retimed[0] < 0.8 * w_clock[0]  # so it only asks for the plan's speed back (measured: 0.66x)


def test_the_compiled_condensing_is_the_dense_products_it_replaces():
    """control/mpc_kernels.condense against the same condensing written as numpy products,
    at a linearisation point off the plan, with a state-input Hessian block made up (the
    tracking cost's is zero) so that every term is exercised."""
    from flatfloor.control.mpc_kernels import condense

    mpc = MPCController(CTX, Q=Q, R=[1.0] * 9, rate_hz=10, disturbance_feedforward=True)
    traj = _line(bias=0.5)
    mpc.reset(traj)
    hs, n, nx, nu = mpc.transcription, mpc.transcription.knots, 7, P.nu
    rng = np.random.default_rng(3)
    times, x_ref, u_ref = mpc._horizon_reference(4.0, _estimate(traj.state_at(4.0), [0.3, -0.2, 0.01]))
    p = hs.parameters(mpc.config.horizon_s, x_ref, u_ref, np.array([0.3, -0.2, 0.01]), mpc.terminal_weight(times[-1]))
    z = hs.pack(x_ref + rng.normal(0, 0.01, x_ref.shape), u_ref + rng.uniform(0, 1, u_ref.shape))
    lbz, ubz = hs.bounds(z[:nx])
    m = {k: v.copy() for k, v in mpc._model(z=z, p=p).items()}
    nxz, n_u, width = n * nx, n * nu, nx + 2 * nu + 1
    m["hess_xu"] = rng.normal(0, 1, nxz * n_u)  # the tracking cost has none: exercise the kernel's cross terms
    steps = m["steps"].reshape(nx, -1, order="F")
    lift, offset = np.zeros((nxz, n_u)), np.zeros(nxz)
    for k in range(n - 1):
        block, now, prev = steps[:, k * width:(k + 1) * width], slice(nx * (k + 1), nx * (k + 2)), slice(nx * k, nx * (k + 1))
        lift[now] = block[:, :nx] @ lift[prev]
        lift[now, nu * k:nu * (k + 2)] += block[:, nx:nx + 2 * nu]
        offset[now] = block[:, :nx] @ offset[prev] + block[:, -1]
    h_xx, h_xu = m["hess_xx"].reshape(nxz, nxz), m["hess_xu"].reshape(nxz, n_u, order="F")
    cross = lift.T @ h_xu
    h = lift.T @ h_xx @ lift + m["hess_uu"].reshape(n_u, n_u) + cross + cross.T
    g = (h_xx @ lift).T @ offset + lift.T @ m["grad_f"][:nxz] + h_xu.T @ offset + m["grad_f"][nxz:]
    rows = mpc._box_rows
    out = {"lift": np.full((nxz, n_u), np.nan), "offset": np.full(nxz, np.nan), "h": np.zeros(n_u * n_u),
           "g": np.zeros(n_u), "a": np.zeros(rows.size * n_u), "lba": np.zeros(rows.size), "uba": np.zeros(rows.size),
           "lbx": np.zeros(n_u), "ubx": np.zeros(n_u)}
    condense(m["steps"], m["grad_f"], m["hess_xx"], m["hess_uu"], m["hess_xu"], z, lbz, ubz, rows, n, nx, nu,
             *out.values())
    assert np.abs(lift).max() > 0.1 and np.abs(cross).max() > 0  # the blocks are not trivial
    np.testing.assert_allclose(out["lift"], lift, atol=1e-12)
    np.testing.assert_allclose(out["offset"], offset, atol=1e-12)
    np.testing.assert_allclose(out["h"].reshape(n_u, n_u, order="F"), h, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(out["g"], g, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(out["a"].reshape(rows.size, n_u, order="F"), lift[rows], atol=1e-12)
    np.testing.assert_allclose(out["lba"], lbz[rows] - z[rows] - offset[rows], atol=1e-12)
    np.testing.assert_allclose(out["ubx"], ubz[nxz:] - z[nxz:], atol=1e-12)

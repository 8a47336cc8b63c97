"""Wheel momentum management, a smooth wheel torque, the planner's wheel margin, the
wheel metrics and re-timing of the reference for TVLQR (issue 12, item 1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flatfloor import ConfigError, Platform, X
from flatfloor.control import PairAllocator, TVLQRController
from flatfloor.control.allocation import WheelShareConfig, wheel_share
from flatfloor.control.wrench_sigma_delta import WrenchSigmaDeltaModulator
from flatfloor.core.interfaces import BuildContext
from flatfloor.core.messages import Estimate
from flatfloor.core.trajectory import Trajectory
from flatfloor.experiments import resolve_config, run_experiment
from flatfloor.model.floor import Floor
from flatfloor.planning import CollocationPlanner
from flatfloor.sim.sensors import SensorConfig
from flatfloor.system.metrics import backtracking, sign_reversals, wheel_metrics

P = Platform.default()
CTX = BuildContext(P, SensorConfig(), 1e-3, Floor.flat())
W = P.wheel


def _estimate(x=None):
    return Estimate(0.0, np.zeros(7) if x is None else np.asarray(x, float), np.eye(7), np.zeros(3))


# ---------------------------------------------------------------------- allocator: wheel share and unloading
def test_wheel_share_is_continuous_and_never_spins_the_wheel_past_its_margin():
    cfg = WheelShareConfig()
    omegas = np.linspace(-W.max_speed, W.max_speed, 4001)
    for wanted in (-3.0, -0.5, 0.0, 0.4, 3.0):
        tau = np.array([wheel_share(wanted, w, W.max_torque, W.max_speed, cfg) for w in omegas])
        assert np.all(np.abs(tau) <= W.max_torque)
        step = omegas[1] - omegas[0]
        slope = W.max_torque * (1.0 + cfg.unload_torque) / ((cfg.speed_margin - cfg.unload_start) * W.max_speed)
        assert np.max(np.abs(np.diff(tau))) <= slope * step * 1.01  # no switch at a threshold
        beyond = np.abs(omegas) >= cfg.speed_margin * W.max_speed
        assert np.all(tau[beyond] * np.sign(omegas[beyond]) <= 0.0)  # never spins it further there
        inside = np.abs(omegas) <= cfg.unload_start * W.max_speed
        np.testing.assert_allclose(tau[inside], np.clip(wanted, -W.max_torque, W.max_torque))


def test_unloading_keeps_the_wheel_off_its_limit_on_a_long_hold_and_keeps_the_wrench():
    """A constant body-torque demand (a floor torque held for 10 minutes) fills the
    wheel in 12 s; with unloading the thrusters take it over and the wheel settles
    inside the band, the body torque delivered unchanged. Without a band the wheel
    runs to its limit."""
    demand = -0.25  # N m on the body: the wheel (body torque -tau) spins up positive

    def hold(**options):
        alloc = PairAllocator(CTX, **options)
        omega, peak, dt, wrench_error = 0.0, 0.0, 0.05, 0.0
        u = np.zeros(9)
        u[0] = -demand
        for _ in range(int(600 / dt)):
            x = np.zeros(7)
            x[X.omega_rw] = omega
            out = alloc.allocate(u, _estimate(x))
            wrench_error = max(wrench_error, float(np.max(np.abs(P.wrench_matrix @ (out - u)))))
            omega = min(omega + out[0] / W.inertia * dt, W.max_speed)  # the rotor (relative speed, body held)
            peak = max(peak, abs(omega))
        assert wrench_error < 1e-9
        return peak

    assert hold() <= WheelShareConfig().speed_margin * W.max_speed
    assert hold(unload_start=1.0, speed_margin=1.0) == pytest.approx(W.max_speed)


def test_unloading_options_are_checked_by_name():
    with pytest.raises(ConfigError, match="unload_start"):
        PairAllocator(CTX, unload_start=0.99)  # above speed_margin 0.95
    with pytest.raises(ConfigError, match="unload_torque"):
        PairAllocator(CTX, unload_torque=2.0)


# ---------------------------------------------------------------------- modulator: smooth wheel torque
def test_the_wheel_counters_a_lone_pulse_only_while_it_fires():
    """The wheel takes a lone pulse's torque while the valve is open and returns to the
    commanded torque the period the valve closes (no hold at the limit afterwards)."""
    mod = WrenchSigmaDeltaModulator(CTX, rate_hz=50.0)
    u = np.zeros(9)
    u[0] = 0.2
    u[4] = u[7] = 1.5  # T3 + T6: a pure +x force, which comes as lone pulses
    rows = []
    for k in range(250):
        cmd = mod.modulate(k / 50, u)
        rows.append((cmd.valves.copy(), cmd.tau))
    valves = np.array([r[0] for r in rows])
    tau = np.array([r[1] for r in rows])
    torque = valves.astype(float) @ (P.thrust * P.wrench_matrix[2, 1:])
    assert np.any(valves.any(axis=1))
    firing = valves.any(axis=1)
    # While firing, the wheel opposes the pulses' torque (its body torque is -tau).
    assert np.all(np.sign(tau[firing]) == np.sign(torque[firing]))
    # Off, it passes the command through.
    np.testing.assert_allclose(tau[~firing], 0.2)


def test_mirror_image_pulses_keep_the_wheel_momentum_small():
    """A pure force can come from either end of a pair; the modulator picks the one
    whose torque brings the wheel's momentum back, so over a long run it stays within
    about one pulse's torque impulse."""
    mod = WrenchSigmaDeltaModulator(CTX, rate_hz=50.0)
    alloc = PairAllocator(CTX)
    pulse = 10.0 * 0.35 * 0.1  # N m s
    peak = 0.0
    pinv = np.linalg.pinv(P.wrench_matrix[:, 1:])
    for k in range(50 * 120):
        a = 2 * math.pi * k / (50 * 60)  # the force turns once a minute, as on the circle
        body = np.array([1.5 * math.cos(a), 1.5 * math.sin(a), 0.0])
        u = alloc.allocate(np.concatenate([[0.0], pinv @ body]), _estimate())
        mod.modulate(k / 50, u)
        peak = max(peak, abs(mod.momentum))
    assert peak < 2.0 * pulse


# ---------------------------------------------------------------------- closed loop: a long hold on the map
def test_a_long_hold_against_the_floor_torque_keeps_the_wheel_off_its_limits_and_smooth():
    """Held for 40 s where the default map, scaled by 3, twists the platform by 0.8 N m
    (the wheel alone would fill in 4 s): no saturation, the wheel held inside its
    unloading band (before unloading it saturated for 13.6 s of a 60 s hold), the torque
    at its limit only while lone pulses fire, reversing rarely."""
    hold = {"scenario": "hold", "waypoints": [{"t": 0.0, "x": 0.0, "y": 1.7}, {"t": 40.0, "x": 0.0, "y": 1.7}]}
    config = resolve_config(hold, preset="default", overrides={"floor": "default", "reality": {"floor_scale": 3.0}})
    m = run_experiment(config, None, figures=False).metrics
    assert m["status"] == "ok" and m["e_xy"] < 0.003
    assert m["wheel_saturated_s"] == 0.0 and m["wheel_saturated_high_s"] == 0.0 and m["wheel_saturated_low_s"] == 0.0
    assert m["wheel_speed_peak_frac"] < WheelShareConfig().speed_margin + 0.01


def test_the_wheel_torque_is_at_its_limit_only_while_lone_pulses_fire():
    """Held on the default map: before the fix the wheel sat at its torque limit for
    30 % of the samples, 18 % with no valve open (draining a wound-up accumulator after
    each pulse, then jumping limit to limit); now mostly while a valve is open (the rest,
    about 6 %, is the controller's own heading feedback saturating)."""
    hold = {"scenario": "hold", "waypoints": [{"t": 0.0, "x": 0.0, "y": 1.7}, {"t": 20.0, "x": 0.0, "y": 1.7}]}
    run = run_experiment(resolve_config(hold, preset="default", overrides={"floor": "default"}), None, figures=False)
    m, s = run.metrics, run.loop.series
    assert m["wheel_torque_at_limit_s"] / m["duration_s"] < 0.2
    at_limit = np.abs(s["tau"]) >= (1 - 1e-3) * W.max_torque
    firing = s["valves"].any(axis=1)
    assert np.mean(at_limit & ~firing) < 0.1


# ---------------------------------------------------------------------- planner: wheel-speed margin
@pytest.mark.parametrize("margin", [0.7, 1.0])
def test_the_planner_keeps_its_wheel_speed_margin(margin):
    """A quarter turn in 4 s needs more than the wheel: the plan uses it to the margin,
    not beyond (at margin 1 it goes past 0.85, so the bound is what holds it)."""
    planner = CollocationPlanner(P, knots_per_segment=15, warm_start=False, wheel_speed_margin=margin)
    x0, xf = np.zeros(7), np.zeros(7)
    x0[[X.x, X.y]] = xf[[X.x, X.y]] = (0.5, 2.0)
    xf[X.theta] = math.pi / 2
    result = planner.solve_segment(x0, xf, 4.0)
    result.check()
    peak = np.max(np.abs(result.trajectory.sample(np.linspace(0.0, 4.0, 401))[0][:, X.omega_rw])) / W.max_speed
    assert peak <= margin + 1e-3
    if margin == 1.0:
        assert peak > 0.85


def test_a_bad_wheel_speed_margin_is_refused():
    with pytest.raises(ConfigError, match="wheel_speed_margin"):
        CollocationPlanner(P, wheel_speed_margin=1.5)


# ---------------------------------------------------------------------- metrics
def test_wheel_metrics_mean_what_they_say():
    t = np.arange(1000) * 0.01  # 10 s
    omega = np.zeros(1000)
    omega[100:150] = W.max_speed  # 0.5 s at +max
    omega[300:320] = -W.max_speed  # 0.2 s at -max
    tau = np.zeros(1000)
    tau[500:530] = W.max_torque  # 0.3 s at the limit
    tau[600:610] = -0.999 * W.max_torque  # within the tolerance: 0.1 s more
    tau[700:800] = 0.9 * W.max_torque  # below it
    m = wheel_metrics(t, omega, tau, W)
    assert m["wheel_speed_peak_frac"] == pytest.approx(1.0)
    assert m["wheel_torque_at_limit_s"] == pytest.approx(0.4)
    assert m["wheel_momentum_peak_Nms"] == pytest.approx(W.inertia * W.max_speed)
    assert m["wheel_momentum_rms_Nms"] == pytest.approx(W.inertia * W.max_speed * math.sqrt(0.07))
    assert m["wheel_torque_reversals_per_s"] == pytest.approx(2 / 10.0)  # + to - to +
    assert all(v is None for v in wheel_metrics(t, omega, tau, Platform.load("nowheel8").wheel).values())


def test_sign_reversals_ignore_wandering_inside_the_band():
    x = np.array([0.05, -0.05, 0.05, 0.5, 0.05, -0.05, -0.5, 0.02, 0.6])
    assert sign_reversals(x, 0.1) == 2


# ---------------------------------------------------------------------- TVLQR: heading feedback by the wheel
def test_heading_feedback_goes_to_the_wheel_and_the_wrench_is_kept():
    """With ``wheel_feedback_torque`` the feedback's torque on heading and rate errors is
    the wheel's (no thruster torque), its torque on the wheel-speed error stays with the
    thrusters (momentum management), and the body wrench commanded is unchanged."""
    traj = _slow_line()
    plain = TVLQRController(CTX, rate_hz=10.0)
    wheel = TVLQRController(CTX, rate_hz=10.0, wheel_feedback_torque=True)
    plain.reset(traj)
    wheel.reset(traj)
    x_ref, u_ref = plain.reference(12.0)
    w = P.wrench_matrix
    for error in ([0.01, -0.02, 0.05, 0.0, 0.01, -0.02, 0.0], [0, 0, 0, 0, 0, 0, 20.0]):
        x = x_ref + np.array(error)
        a, b = plain.command(12.0, _estimate(x)), wheel.command(12.0, _estimate(x))
        np.testing.assert_allclose(w @ b, w @ a, atol=1e-9)
        thruster_torque = w[2, 1:] @ (b - u_ref)[1:]
        if error[6] == 0.0:
            assert abs(thruster_torque) < 1e-9 and abs(w[2, 1:] @ (a - u_ref)[1:]) > 1e-3
        else:
            assert thruster_torque == pytest.approx(w[2, 1:] @ (a - u_ref)[1:])


# ---------------------------------------------------------------------- re-timing
def _slow_line() -> Trajectory:
    """1 m along +x in 40 s (smooth start and stop), heading 0."""
    t = np.linspace(0.0, 40.0, 81)
    s = t / 40.0
    x = np.zeros((81, 7))
    x[:, 0] = 3 * s**2 - 2 * s**3
    x[:, 3] = (6 * s - 6 * s**2) / 40.0
    acc = (6 - 12 * s) / 1600.0
    u = np.zeros((81, 9))
    u[:, 4] = u[:, 7] = np.maximum(acc, 0) * P.mass / 2  # T3, T6: +x
    u[:, 3] = u[:, 8] = np.maximum(-acc, 0) * P.mass / 2  # T2, T7: -x
    return Trajectory.from_knots(t, x, u, P.dynamics)


def _pushed(traj: Trajectory, **options) -> dict:
    """Continuous-thrust closed loop on the slow line with a 40 N push along +x from
    t = 5 s to 9 s (more than the thrusters can hold back: the platform slides ahead)."""
    ctrl = TVLQRController(CTX, rate_hz=10.0, **options)
    ctrl.reset(traj)
    alloc = PairAllocator(CTX)
    x = traj.state_at(0.0)
    ts, xs = [], []
    for k in range(400):
        t = 0.1 * k
        u = alloc.allocate(ctrl.command(t, _estimate(x)), _estimate(x))
        push = np.array([40.0 if 5.0 <= t < 9.0 else 0.0, 0.0, 0.0])
        for _ in range(10):  # RK4 at 10 ms
            def f(z, u=u, push=push):
                return P.dynamics(z, u, push)
            k1 = f(x)
            k2 = f(x + 0.005 * k1)
            k3 = f(x + 0.005 * k2)
            k4 = f(x + 0.01 * k3)
            x = x + 0.01 / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        ts.append(t + 0.1)
        xs.append(x.copy())
    return backtracking(np.array(ts), np.array(xs), traj)


def test_retiming_removes_the_loop_back_when_the_platform_is_pushed_ahead():
    traj = _slow_line()
    plain = _pushed(traj)
    retimed = _pushed(traj, retime=True)
    assert plain["backtracks"] >= 1 and plain["backtrack_m"] > 0.1  # drove back to the stale point
    assert retimed["backtracks"] == 0


def test_retiming_changes_nothing_on_the_plan():
    """On the plan the along-track projection is the clock: the same commands."""
    traj = _slow_line()
    plain = TVLQRController(CTX, rate_hz=10.0)
    retimed = TVLQRController(CTX, rate_hz=10.0, retime=True)
    plain.reset(traj)
    retimed.reset(traj)
    for t in np.arange(0.0, 40.0, 0.1):
        x = traj.state_at(t)
        np.testing.assert_allclose(retimed.command(t, _estimate(x)), plain.command(t, _estimate(x)), atol=1e-9)


def test_backtracking_counts_a_loop_on_a_ground_track():
    traj = _slow_line()
    t = np.linspace(0.0, 40.0, 4001)
    x = traj.state_at(t)
    assert backtracking(t, x, traj) == {"backtracks": 0, "backtrack_m": 0.0}
    x = x.copy()
    x[(t > 10) & (t < 14), 0] -= 0.1 * np.sin(np.pi * (t[(t > 10) & (t < 14)] - 10) / 4)  # 10 cm back and forth
    out = backtracking(t, x, traj)
    # The plan moves on 12 cm meanwhile: the platform goes back about 5 cm from its farthest.
    assert out["backtracks"] == 1 and 0.03 < out["backtrack_m"] < 0.1

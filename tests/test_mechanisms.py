"""The paper's hardware mechanisms as metrics (system/metrics.py), on constructed series
whose answer is known, and the TVLQR designed on the paper's printed eq. (3)."""

from __future__ import annotations

import numpy as np
import pytest

from flatfloor.core.errors import ConfigError
from flatfloor.core.trajectory import Trajectory
from flatfloor.model.platform import Platform, printed_rhs
from flatfloor.system.metrics import mechanism_metrics, oscillation

P = Platform.default()


def test_oscillation_measures_a_sine_through_ripple():
    t = np.arange(0.0, 100.0, 0.01)
    ripple = 0.8 * np.sin(2 * np.pi * 3.0 * t)  # a pulse's wobble: no cycle of its own
    y = 5.0 + 12.0 * np.sin(2 * np.pi * t / 20.0) + ripple
    o = oscillation(t, y)
    assert o["period"] == pytest.approx(20.0, rel=0.01)
    assert o["amplitude"] == pytest.approx(12.0, rel=0.08)
    assert o["cycles"] == 4  # five periods, the first half-swing before a crossing not counted


def test_a_drift_or_one_swing_is_no_limit_cycle():
    t = np.linspace(0.0, 50.0, 5001)
    for y in (3.0 * t, 20.0 * np.sin(np.pi * t / 50.0), np.zeros_like(t)):
        o = oscillation(t, y)
        assert o["amplitude"] is None and o["period"] is None and o["cycles"] == 0


def _series(duration=120.0, dt=0.01):
    t = np.arange(0.0, duration, dt)
    ref = np.zeros((len(t), 7))
    ref[:, 0] = 0.01 * t  # a straight reference
    return t, ref


def test_limit_cycle_is_measured_after_the_first_saturation_only():
    t, ref = _series()
    x = ref.copy()
    w_max = P.wheel.max_speed
    x[:, 6] = np.minimum(w_max * t / 40.0, w_max)  # the wheel reaches its limit at t = 40 s
    after = t >= 40.0
    x[after, 2] = np.radians(30.0) * np.sin(2 * np.pi * (t[after] - 40.0) / 16.0)
    x[~after, 2] = np.radians(2.0) * np.sin(2 * np.pi * t[~after] / 3.0)  # before: a small, fast wobble
    m = mechanism_metrics(t, x, ref, w_max)
    assert m["wheel_first_saturation_s"] == pytest.approx(40.0, abs=0.05)  # at 0.999 of the limit
    assert m["limit_cycle_period_s"] == pytest.approx(16.0, rel=0.02)
    assert m["limit_cycle_amplitude_deg"] == pytest.approx(30.0, rel=0.02)
    assert m["limit_cycle_cycles"] == 4


def test_no_saturation_means_no_limit_cycle_whatever_the_heading_does():
    t, ref = _series()
    x = ref.copy()
    x[:, 6] = 0.9 * P.wheel.max_speed
    x[:, 2] = np.radians(30.0) * np.sin(2 * np.pi * t / 16.0)
    m = mechanism_metrics(t, x, ref, P.wheel.max_speed)
    assert m["wheel_first_saturation_s"] is None and m["limit_cycle_amplitude_deg"] is None
    assert m["limit_cycle_cycles"] == 0


def test_sliding_ahead_and_driving_back_draws_one_loop_beyond_the_references_own():
    t = np.linspace(0.0, 100.0, 4001)
    phi = np.pi * t / 100.0
    ref = np.zeros((len(t), 7))
    ref[:, 0], ref[:, 1] = 0.5 + 0.5 * np.cos(phi), 2.0 + 0.5 * np.sin(phi)  # the semicircle
    m = mechanism_metrics(t, ref.copy(), ref, P.wheel.max_speed)
    assert m["loops"] == 0
    x = ref.copy()
    # near the top the platform runs 15 cm ahead along the tangent and curls back to the reference
    s = np.clip((t - 40.0) / 20.0, 0.0, 1.0)
    bump = np.sin(np.pi * s)
    curl = 2 * np.pi * s
    x[:, 0] += -0.15 * bump * np.sin(phi) * np.cos(curl) + 0.08 * bump * np.sin(curl) * np.cos(phi)
    x[:, 1] += 0.15 * bump * np.cos(phi) * np.cos(curl) + 0.08 * bump * np.sin(curl) * np.sin(phi)
    x[:, 0] += 0.12 * bump * np.sin(2 * curl)
    assert mechanism_metrics(t, x, ref, P.wheel.max_speed)["loops"] >= 1


def test_the_printed_model_is_eq_3_as_printed():
    x = np.array([0.3, -0.2, 0.7, 0.01, 0.02, 0.03, 12.0])
    u = np.array([0.5, 10.0, 0, 0, 0, 0, 0, 0, 0])  # wheel torque 0.5 N m and thruster 0 (+y at (r, 0))
    rhs = np.array(printed_rhs(x, u, 0.0, 0.0, 0.0, np.sin(x[2]), np.cos(x[2]), P.wrench_matrix, P.mass, P.inertia,
                               P.wheel.inertia))
    r = 0.35
    assert rhs[3] == pytest.approx(-np.sin(x[2]) * 10.0 / P.mass)  # eq. (3): -s_theta / m on f_0
    assert rhs[4] == pytest.approx(np.cos(x[2]) * 10.0 / P.mass)
    assert rhs[5] == pytest.approx(-0.5 / P.wheel.inertia + r * 10.0 / P.inertia)  # -1/I_w on tau, r/I_b on f_0
    assert rhs[6] == 0.0  # the zero row
    a, b = P.jacobians_along(x[None], u[None], "printed")
    assert b[0, 5, 0] == pytest.approx(-1.0 / P.wheel.inertia) and not np.any(a[0, 6]) and not np.any(b[0, 6])
    a_rb, b_rb = P.jacobians_along(x[None], u[None])
    assert b_rb[0, 5, 0] == pytest.approx(-1.0 / P.body_inertia)  # the rigid body: the wheel ~260x weaker
    with pytest.raises(ConfigError, match="design model"):
        P.jacobians_along(x[None], u[None], "paper")


def _hold(duration=20.0):
    """A hover at the origin: the reference every TVLQR tracks in these tests."""
    times = np.array([0.0, duration])
    return Trajectory.from_knots(times, np.zeros((2, 7)), np.zeros((2, P.nu)), P.dynamics)


def _controller(**options):
    from flatfloor.control.tvlqr import TVLQRController
    from flatfloor.core.interfaces import BuildContext
    from flatfloor.sim.sensors import SensorConfig

    c = TVLQRController(BuildContext(P, SensorConfig()), rate_hz=10.0, Q=[30, 30, 0.3, 1, 1, 0.3, 1e-9], R=1.0, **options)
    c.reset(_hold())
    return c


def test_a_tvlqr_on_the_printed_model_holds_the_heading_with_the_wheel_alone_and_ignores_its_speed():
    printed, rigid = _controller(design_model="printed"), _controller()
    k_p, k_r = printed.gains[0], rigid.gains[0]
    torque = P.wrench_matrix[2]
    assert not np.any(k_p[:, 6])  # no wheel-speed feedback: eq. (3) cannot see it
    # u = -K dx: the body torque is -k dtheta - c dthetadot, k = torque_row K[:, theta]
    stiffness = lambda k: torque @ k[:, 2]  # noqa: E731
    # the printed model's wheel is ~260x too strong: the thrusters' share of the heading all but vanishes
    assert stiffness(k_p) > 0.1 and abs(torque[1:] @ k_p[1:, 2]) < 0.01 * stiffness(k_p)
    assert abs(torque[1:] @ k_r[1:, 2]) > 0.2 * stiffness(k_r)
    # and the heading loop it closes on the real body is under-damped: zeta = c / (2 sqrt(k I_b))
    zeta = lambda k: (torque @ k[:, 5]) / (2 * np.sqrt(stiffness(k) * P.body_inertia))  # noqa: E731
    assert zeta(k_p) < 0.2 < 0.6 < zeta(k_r)
    np.testing.assert_allclose(k_p[1:, :2], k_r[1:, :2], rtol=0.05, atol=0.05)  # position loop about the same


def test_design_model_is_checked_by_name():
    with pytest.raises(ConfigError, match="controller.design_model"):
        _controller(design_model="eq3")


def test_the_paper_preset_designs_on_the_printed_model_and_the_default_on_the_rigid_body():
    from flatfloor.system.config import resolve_config

    paper, default = resolve_config("line", preset="paper"), resolve_config("line", preset="default")
    assert paper["controller"]["design_model"] == "printed" and paper["planner"]["design_model"] == "printed"
    assert default["controller"].get("design_model", "rigid_body") == "rigid_body"
    assert default["planner"]["design_model"] == "rigid_body"


def test_the_hardware_table_shows_the_mechanisms_with_counts_as_counts():
    from flatfloor.experiments.reproduce import HARDWARE_CASES, format_table

    m = {"e_xy": 0.3, "e_theta_deg": 40.0, "wheel_saturated_s": 5.0, "wheel_saturated_high_s": 3.0,
         "wheel_saturated_low_s": 2.0, "wheel_first_saturation_s": 12.5, "limit_cycle_amplitude_deg": 30.0,
         "limit_cycle_period_s": 16.0, "limit_cycle_cycles": 3, "loops": 1}
    text = format_table({"paper": {c.name: m for c in HARDWARE_CASES}}, hardware=True)
    line = text.split("semicircle_map")[0]
    rows = {r.split("  ")[1].strip(): r.split()[-1] for r in line.splitlines()[1:] if r.strip()}
    assert rows["first at [s]"] == "12.50" and rows["cycle period [s]"] == "16.00"
    assert rows["cycles"] == "3" and rows["loops"] == "1"
    assert rows["at +limit [s]"] == "3.00" and rows["at -limit [s]"] == "2.00"


def _rest(x, y, theta, omega=0.0):
    return np.array([x, y, theta, 0.0, 0.0, 0.0, omega])


def test_a_plan_on_the_printed_model_obeys_eq_3_and_turns_with_the_wheel_alone():
    from scipy.integrate import solve_ivp

    from flatfloor.core.errors import InfeasiblePlanError
    from flatfloor.planning.collocation import CollocationPlanner

    printed = CollocationPlanner(P, design_model="printed", warm_start=False)
    rigid = CollocationPlanner(P, warm_start=False)
    x0, xf = _rest(0.5, 1.5, 0.0), _rest(1.0, 1.5, 0.5)  # half a metre and half a radian in 30 s
    res_p, res_r = printed.solve_segment(x0, xf, 30.0), rigid.solve_segment(x0, xf, 30.0)
    assert res_p.success and res_r.success
    t = np.linspace(0.0, 30.0, 301)
    xp, up = res_p.trajectory.sample(t)
    xr, _ = res_r.trajectory.sample(t)
    assert np.abs(xp[:, 6]).max() < 1e-9  # eq. (3): the wheel speed never changes
    assert np.abs(xr[:, 6]).max() > 1.0  # the rigid body's wheel spins up to turn the body
    # open loop on eq. (3) itself, the plan is followed: the planner and its interpolation use that model
    sim = solve_ivp(lambda s, x: P.dynamics(x, res_p.trajectory.sample(np.array([s]))[1][0], model="printed"),
                    (0.0, 30.0), x0, t_eval=t, rtol=1e-10, atol=1e-12, max_step=0.05)
    assert np.abs(sim.y.T[:, :3] - xp[:, :3]).max() < 1e-3
    # its wheel torque is I_w / I_b of the rigid body's need: tiny on the real platform
    assert np.abs(up[:, 0]).max() < 0.02 * P.wheel.max_torque
    assert printed.info["design_model"] == "printed"
    with pytest.raises(InfeasiblePlanError, match="keeps omega_rw constant"):
        printed.check_segment(x0, _rest(1.0, 1.5, 0.5, omega=5.0), 30.0)
    with pytest.raises(ConfigError, match="planner: design_model"):
        CollocationPlanner(P, design_model="eq3")

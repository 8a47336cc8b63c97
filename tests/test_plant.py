"""The plant: integration accuracy, valve dwell times, wheel limits, floor push, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flatfloor import ConfigError, Platform
from flatfloor.core.errors import OutOfMapError
from flatfloor.model.floor import GRAVITY, Floor
from flatfloor.sim.plant import Plant, PlantConfig
from flatfloor.sim.reality import PlantEffects, draw_reality, reality_spec
from flatfloor.sim.sensors import SensorConfig, Sensors
from flatfloor.system.open_loop import DEMO_SCHEDULE, Pulse, simulate_schedule

P = Platform.default()
CLOSED = np.zeros(8, dtype=bool)


def valves(*open_ones: int) -> np.ndarray:
    v = CLOSED.copy()
    v[list(open_ones)] = True
    return v


def test_single_pulse_gives_its_impulse_and_velocity():
    plant = Plant(P, Floor.flat())
    plant.reset(np.zeros(7))
    plant.advance(valves(3, 6), 0.0, 100)  # T3 + T6: pure +x force, 20 N for 0.1 s
    x = plant.advance(CLOSED, 0.0, 900)
    assert x[3] == pytest.approx(20.0 * 0.1 / P.mass, rel=1e-9)  # 9.02 mm/s
    assert x[4] == pytest.approx(0.0, abs=1e-15)
    assert x[5] == pytest.approx(0.0, abs=1e-15)  # the pair's torques cancel
    # x(1 s) = a t1^2 / 2 + a t1 (1 - t1) with t1 = 0.1 s
    a = 20.0 / P.mass
    assert x[0] == pytest.approx(a * 0.1**2 / 2 + a * 0.1 * 0.9, rel=1e-9)
    stats = plant.stats
    assert stats.impulse == pytest.approx(2.0)
    assert list(stats.openings) == [0, 0, 0, 1, 0, 0, 1, 0]


def test_lone_thruster_rotates_and_translates_exactly():
    """Thruster 0 alone from rest: constant torque, a force that turns with the body.
    Compare to the closed form: theta = alpha t^2 / 2, v = (F/m) (sin th, cos th)-integral."""
    plant = Plant(P, Floor.flat())
    plant.reset(np.zeros(7))
    x = plant.advance(valves(0), 0.0, 1000)
    alpha = 0.35 * 10.0 / P.body_inertia
    assert x[2] == pytest.approx(alpha / 2, rel=1e-9)
    assert x[5] == pytest.approx(alpha, rel=1e-9)
    # Velocity: integral of R(theta(t)) [0, F/m] dt, by fine quadrature.
    t = np.linspace(0.0, 1.0, 200001)
    th = alpha * t**2 / 2
    vx = np.trapezoid(-np.sin(th), t) * 10.0 / P.mass
    vy = np.trapezoid(np.cos(th), t) * 10.0 / P.mass
    assert x[3] == pytest.approx(vx, rel=1e-7)
    assert x[4] == pytest.approx(vy, rel=1e-7)
    # The rotor keeps its absolute speed: relative speed is minus the body's.
    assert x[6] == pytest.approx(-x[5], rel=1e-12)


def test_wheel_torque_conserves_angular_momentum_on_the_flat_floor():
    plant = Plant(P, Floor.flat())
    x0 = np.array([0, 0, 0.2, 0, 0, 0.03, 5.0])
    plant.reset(x0)
    h0 = P.angular_momentum(x0)
    for k in range(20):
        x = plant.advance(CLOSED, 1.2 if k < 5 else -0.7, 250)
        assert P.angular_momentum(x) == pytest.approx(h0, abs=1e-12)
    assert x[5] == pytest.approx(0.03 - (1.2 * 1.25 - 0.7 * 3.75) / P.body_inertia, rel=1e-9)


def test_valve_minimum_on_and_off_times_are_enforced_and_counted():
    plant = Plant(P, Floor.flat())
    plant.reset(np.zeros(7))
    plant.advance(valves(2), 0.0, 30)  # opened for 30 ms only ...
    plant.advance(CLOSED, 0.0, 170)  # ... but the valve holds 100 ms
    assert plant.stats.impulse == pytest.approx(10.0 * 0.1)
    assert plant.stats.valve_violations[2] == 1
    plant.advance(valves(2), 0.0, 50)  # reopen 100 ms after closing: held off until 200 ms
    assert plant.stats.valve_violations[2] == 2
    assert plant.stats.impulse == pytest.approx(1.0)  # not yet open again at t = 250 ms
    plant.advance(valves(2), 0.0, 100)  # the valve opens at 300 ms (closed 100..300 ms)
    assert plant.stats.impulse == pytest.approx(1.5)
    assert plant.stats.openings[2] == 2


def test_dwell_times_can_be_switched_off():
    plant = Plant(P, Floor.flat(), PlantConfig(enforce_valve_timing=False))
    plant.reset(np.zeros(7))
    plant.advance(valves(2), 0.0, 30)
    plant.advance(CLOSED, 0.0, 10)
    assert plant.stats.impulse == pytest.approx(0.3)
    assert plant.stats.valve_violations.sum() == 0


def test_wheel_torque_is_clipped_and_a_saturated_wheel_stops_spinning_up():
    plant = Plant(P, Floor.flat())
    plant.reset(np.zeros(7))
    x = plant.advance(CLOSED, 5.0, 100)  # asks 5 N m, the motor gives 1.44
    rel_accel = 1.44 / P.wheel.inertia + 1.44 / P.body_inertia
    assert x[6] == pytest.approx(rel_accel * 0.1, rel=1e-9)
    assert plant.stats.wheel_torque_clipped_s == pytest.approx(0.1)
    x = plant.advance(CLOSED, 1.44, 5000)  # long enough to reach 62.8 rad/s
    assert x[6] == pytest.approx(P.wheel.max_speed, abs=rel_accel * 1e-3)
    assert plant.stats.wheel_saturated_s > 2.0
    x = plant.advance(CLOSED, -1.0, 100)  # spinning down is always allowed
    assert x[6] < P.wheel.max_speed - 1.0


def test_tilted_floor_pushes_downhill_with_m_g_slope():
    slope = 2e-4  # rad: 0.8 mm over 4 m
    n = 65
    cell = 0.1
    axis = cell * np.arange(n)
    heights = np.tile(slope * axis, (n, 1))  # h = slope * x
    floor = Floor.from_array(heights, cell, origin=(0.0, 0.0))
    plant = Plant(P, floor)
    plant.reset(np.array([3.2, 3.2, 0.4, 0, 0, 0, 0]))
    np.testing.assert_allclose(plant.floor_wrench, [-P.mass * GRAVITY * slope, 0.0, 0.0], atol=1e-9)
    x = plant.advance(CLOSED, 0.0, 2000)
    a = -GRAVITY * slope
    assert x[3] == pytest.approx(a * 2.0, rel=1e-6)
    assert x[0] == pytest.approx(3.2 + a * 2.0**2 / 2, rel=1e-9)
    assert x[5] == pytest.approx(0.0, abs=1e-9)  # a plane gives no torque about the centre of mass


def test_a_run_that_leaves_the_map_is_reported():
    floor = Floor.from_array(np.zeros((9, 9)), 0.1, origin=(0.0, 0.0))
    plant = Plant(P, floor)
    plant.reset(np.array([0.4, 0.4, 0, 0.5, 0, 0, 0]))
    with pytest.raises(OutOfMapError, match=r"an air bearing left the floor map array between t = 0.000 s and "
                                            r"t = 2.000 s, from \(x = 0.400 m"):
        plant.advance(CLOSED, 0.0, 2000)


def test_same_seed_same_run_bit_for_bit():
    def run(seed):
        plant = Plant(P, Floor.default())
        sensors = Sensors(SensorConfig(), np.random.default_rng(seed))
        return simulate_schedule(plant, sensors, np.array([0, 1.0, 0, 0, 0, 0, 0]), 14.0, DEMO_SCHEDULE).series

    a, b, c = run(3), run(3), run(4)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    np.testing.assert_array_equal(a["x_true"], c["x_true"])  # the truth does not depend on the noise
    assert not np.array_equal(a["y_meas"], c["y_meas"])


def test_demo_schedule_logs_at_the_sensor_rate():
    plant = Plant(P, Floor.flat())
    sensors = Sensors(SensorConfig(), np.random.default_rng(0))
    res = simulate_schedule(plant, sensors, np.zeros(7), 4.0, (Pulse(0.0, 0.2, (0,)), Pulse(1.0, 2.0, (), 0.5)))
    t = res.series["t"]
    assert len(t) == 401 and t[-1] == pytest.approx(4.0)
    np.testing.assert_allclose(np.diff(t), 0.01)
    assert res.series["valves"][:20, 0].all() and not res.series["valves"][20:, 0].any()
    assert res.stats.impulse == pytest.approx(2.0)


def test_bad_plant_input():
    with pytest.raises(ConfigError, match="plant.dt must be a positive step"):
        PlantConfig(dt=0.0)
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['step'\]"):
        PlantConfig.from_dict({"step": 0.001})
    plant = Plant(P, Floor.flat())
    with pytest.raises(RuntimeError, match=r"before reset\(x0\)"):
        plant.advance(CLOSED, 0.0)
    plant.reset(np.zeros(7))
    with pytest.raises(ValueError, match="valves must be 8 booleans"):
        plant.advance(np.zeros(3, bool), 0.0)
    with pytest.raises(ConfigError, match="initial state must be 7 finite numbers"):
        plant.reset(np.full(7, math.nan))


def test_per_pulse_thrust_noise_has_the_configured_spread():
    plant = Plant(P, Floor.flat(), rng=np.random.default_rng(0), effects=PlantEffects(thrust_noise=0.05))
    plant.reset(np.zeros(7))
    impulses = []
    for _ in range(400):
        before = plant.stats.impulse
        plant.advance(valves(3), 0.0, 100)
        plant.advance(CLOSED, 0.0, 200)
        impulses.append(plant.stats.impulse - before)
    factors = np.array(impulses) / 1.0  # nominal 10 N x 0.1 s
    assert factors.mean() == pytest.approx(1.0, abs=4 * 0.05 / 20)
    assert factors.std() == pytest.approx(0.05, rel=0.15)
    with pytest.raises(ConfigError, match="needs the run's random generator"):
        Plant(P, Floor.flat(), effects=PlantEffects(thrust_noise=0.05))


def test_a_drawn_mass_and_inertia_error_acts_on_the_true_platform_only():
    spec = reality_spec({"preset": "x", "mass_error": 0.1, "inertia_error": -0.1})
    reality = draw_reality(spec, P, Floor.flat())
    assert reality.platform.mass == pytest.approx(1.1 * P.mass) and P.mass == 221.67
    plant = Plant(reality.platform, reality.floor)
    plant.reset(np.zeros(7))
    x = plant.advance(valves(0), 0.0, 1)
    # One thruster for 1 ms: the true (heavier, less inert) body responds.
    assert x[5] == pytest.approx(3.5e-3 / (0.9 * P.inertia - P.wheel.inertia), rel=1e-6)
    assert np.hypot(x[3], x[4]) == pytest.approx(10.0e-3 / (1.1 * P.mass), rel=1e-6)
    with pytest.raises(ConfigError, match="mass or inertia is not physical"):
        draw_reality(reality_spec({"mass_error": -1.0}), P, Floor.flat())


def test_floor_scale_multiplies_the_push():
    floor = Floor.default()
    x0 = np.array([0.5, 1.5, 0.0, 0, 0, 0, 0])
    doubled_floor = draw_reality(reality_spec({"floor_scale": 2.0}), P, floor).floor
    base, doubled = Plant(P, floor), Plant(P, doubled_floor)
    base.reset(x0)
    doubled.reset(x0)
    np.testing.assert_allclose(doubled.floor_wrench, 2 * base.floor_wrench)
    a = base.advance(CLOSED, 0.0, 1000)
    b = doubled.advance(CLOSED, 0.0, 1000)
    np.testing.assert_allclose(b[3:5], 2 * a[3:5], rtol=5e-3)  # not exact: the paths part a little


def test_latency_delays_commands_by_whole_steps():
    plant = Plant(P, Floor.flat(), effects=PlantEffects(command_latency=0.02))
    plant.reset(np.zeros(7))
    plant.advance(valves(3, 6), 0.0, 10)  # ordered at t = 0, acts from t = 20 ms
    plant.advance(CLOSED, 0.0, 10)  # ordered at 10 ms, acts from 30 ms: held by the dwell time
    assert plant.stats.impulse == 0.0
    plant.advance(CLOSED, 0.0, 200)
    assert plant.stats.impulse == pytest.approx(2.0)  # one 0.1 s pulse on two thrusters
    assert plant.stats.valve_violations[3] == 1
    undelayed = Plant(P, Floor.flat())
    undelayed.reset(np.zeros(7))
    undelayed.advance(valves(3, 6), 0.0, 100)
    x_late = plant.state
    x_now = undelayed.advance(CLOSED, 0.0, 120)
    assert x_late[3] == pytest.approx(x_now[3])
    assert x_late[0] == pytest.approx(x_now[0] - x_now[3] * 0.02, rel=1e-9)


def test_shared_actuator_rules_switch_at_the_first_allowed_tick():
    from flatfloor.sim.actuators import NEVER, ValveBank, apply_valve_switches, clip_torque, limit_wheel_speed
    from flatfloor.sim.actuators import plan_valve_switches as plan

    bank = ValveBank.closed(2)
    on = np.array([True, False])
    plan(on, bank.valve_on, bank.last_cmd, bank.last_switch, bank.violations, 0, 100, 200, True, bank.switch_at)
    assert bank.switch_at.tolist() == [0, NEVER]
    assert apply_valve_switches(0, on, bank.switch_at, bank.valve_on, bank.last_switch, bank.openings, bank.opened) == 1
    assert bank.opened.tolist() == [True, False] and bank.openings.tolist() == [1, 0]
    off = np.array([False, False])
    for tick in (30, 60):  # an early close, then the same command again: one violation
        plan(off, bank.valve_on, bank.last_cmd, bank.last_switch, bank.violations, tick, 100, 200, True, bank.switch_at)
        assert bank.switch_at[0] == 100
    assert bank.violations.tolist() == [1, 0]
    plan(off, bank.valve_on, bank.last_cmd, bank.last_switch, bank.violations, 40, 100, 200, False, bank.switch_at)
    assert bank.switch_at[0] == 40  # dwell off: at once
    assert clip_torque(2.0, 1.44) == (1.44, True) and clip_torque(-0.5, 1.44) == (-0.5, False)
    assert limit_wheel_speed(0.3, 62.9, 62.8) == (0.0, True)
    assert limit_wheel_speed(-0.3, 62.9, 62.8) == (-0.3, False)  # braking a saturated wheel is allowed

"""The true platform's effects in the plant: centre-of-mass offset, valve delays and
thrust rise, wheel friction and gain, tank blowdown (each checked against its physics)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from flatfloor import ConfigError, Platform
from flatfloor.model.floor import Floor
from flatfloor.sim.plant import Plant

P = Platform.default()
CLOSED = np.zeros(8, dtype=bool)


def valves(*open_ones: int) -> np.ndarray:
    v = CLOSED.copy()
    v[list(open_ones)] = True
    return v


def with_com(c: tuple[float, float]) -> Platform:
    data = P.to_dict()
    data["center_of_mass"] = list(c)
    return Platform.from_dict(data)


def with_thruster(i: int, **timing: float) -> Platform:
    return replace(P, thrusters=tuple(replace(t, **timing) if k == i else t for k, t in enumerate(P.thrusters)))


def test_center_of_mass_offset_gives_torque_r_x_f_about_it():
    c = (0.04, -0.03)
    p = with_com(c)
    for i, t in enumerate(p.thrusters):
        u = np.zeros(9)
        u[1 + i] = 10.0
        xdot = p.dynamics(np.zeros(7), u)
        r = (t.position[0] - c[0], t.position[1] - c[1])
        torque = (r[0] * t.direction[1] - r[1] * t.direction[0]) * 10.0
        assert xdot[5] == pytest.approx(torque / p.body_inertia, rel=1e-12)
        # the centre of mass (not the marker) accelerates with F / m
        acc_com = xdot[3:5] + xdot[5] * np.array([-c[1], c[0]])
        assert acc_com == pytest.approx(10.0 * np.array(t.direction) / p.mass, abs=1e-12)


def test_a_free_spin_turns_the_marker_about_the_fixed_centre_of_mass():
    c = np.array([0.05, 0.02])
    p = with_com(tuple(c))
    w = 0.4  # rad/s; the marker velocity that goes with a still centre of mass: -w S c
    x0 = np.array([0.0, 0.0, 0.0, w * c[1], -w * c[0], w, 0.0])
    plant = Plant(p, Floor.flat())
    plant.reset(x0)
    for _ in range(10):
        x = plant.advance(CLOSED, 0.0, 500)
        rot = np.array([[math.cos(x[2]), -math.sin(x[2])], [math.sin(x[2]), math.cos(x[2])]])
        assert x[:2] + rot @ c == pytest.approx(c, abs=1e-9)
    assert x[2] == pytest.approx(w * 5.0, rel=1e-9)


def test_center_of_mass_round_trips_through_the_platform_file(tmp_path):
    p = with_com((0.01, 0.002))
    back = Platform.load(p.save(tmp_path / "p.yaml"))
    assert back == p and back.center_of_mass == (0.01, 0.002)
    assert back.wrench_matrix[2, 1] == pytest.approx((0.35 - 0.01) * 1.0 - (0.0 - 0.002) * 0.0)
    data = P.to_dict()
    data["center_of_mass"] = [0.1]
    with pytest.raises(ConfigError, match="center_of_mass"):
        Platform.from_dict(data)


def _onset_and_end(p: Platform, open_ticks: int, closed_ticks: int = 400) -> tuple[int, int, float]:
    """Ticks at which T0's thrust starts and stops, and its impulse, from a pulse of ``open_ticks``."""
    plant = Plant(p, Floor.flat())
    plant.reset(np.zeros(7))
    speeds = []
    for k in range(open_ticks + closed_ticks):
        x = plant.advance(valves(0) if k < open_ticks else CLOSED, 0.0, 1)
        speeds.append(x[4])
    acc = np.diff(np.concatenate([[0.0], speeds]))
    on = np.nonzero(np.abs(acc) > 1e-12)[0]
    return int(on[0]), int(on[-1]) + 1, plant.stats.impulse


def test_valve_delays_shift_thrust_onset_and_end_by_their_value():
    start, end, impulse = _onset_and_end(P, 150)
    assert (start, end) == (0, 150) and impulse == pytest.approx(1.5)
    start, end, impulse = _onset_and_end(with_thruster(0, open_delay=0.023, close_delay=0.011), 150)
    assert (start, end) == (23, 161)
    assert impulse == pytest.approx(10.0 * (0.150 - 0.023 + 0.011))


def test_finite_rise_and_fall_cost_and_return_f_tau_of_impulse():
    _, _, impulse = _onset_and_end(with_thruster(0, rise_time=0.008), 150)
    assert impulse == pytest.approx(10.0 * (0.150 - 0.008), rel=2e-3)  # first order: a deficit of F tau
    _, _, impulse = _onset_and_end(with_thruster(0, fall_time=0.006), 150)
    assert impulse == pytest.approx(10.0 * (0.150 + 0.006), rel=2e-3)


def test_a_delay_longer_than_the_dwell_time_is_refused():
    with pytest.raises(ConfigError, match="open_delay"):
        Plant(with_thruster(2, open_delay=0.2), Floor.flat())


def test_free_wheel_decelerates_as_viscous_plus_coulomb():
    b, c = 2e-3, 5e-3  # N m s/rad, N m
    p = replace(P, wheel=replace(P.wheel, viscous_friction=b, coulomb_friction=c))
    plant = Plant(p, Floor.flat())
    w0 = 30.0
    plant.reset(np.array([0, 0, 0, 0, 0, 0, w0], float))
    i_eff = p.wheel.inertia * p.body_inertia / p.inertia  # the body turns back as the rotor slows
    for t in (0.5, 1.0, 2.0):
        x = plant.advance(CLOSED, 0.0, 500 if t == 0.5 else int(1000 * (t - (0.5 if t == 1.0 else 1.0))))
        expected = (w0 + c / b) * math.exp(-b * t / i_eff) - c / b
        assert x[6] == pytest.approx(expected, rel=1e-5)  # friction is held over each 1 ms step
        assert p.angular_momentum(x) == pytest.approx(p.wheel.inertia * w0, rel=1e-9)  # friction is internal


def test_motor_torque_gain_scales_the_delivered_torque():
    p = replace(P, wheel=replace(P.wheel, torque_gain=0.9))
    plant = Plant(p, Floor.flat())
    plant.reset(np.zeros(7))
    x = plant.advance(CLOSED, 1.0, 100)
    assert x[5] == pytest.approx(-0.9 * 1.0 * 0.1 / p.body_inertia, rel=1e-9)


def test_wheel_saturation_time_is_split_by_end():
    plant = Plant(P, Floor.flat())
    plant.reset(np.array([0, 0, 0, 0, 0, 0, 62.0]))
    plant.advance(CLOSED, 1.44, 1000)
    plant.advance(CLOSED, -1.44, 5000)
    s = plant.stats
    assert s.wheel_saturated_high_s > 0.5 and s.wheel_saturated_low_s > 0.5
    assert s.wheel_saturated_high_s + s.wheel_saturated_low_s == pytest.approx(s.wheel_saturated_s)

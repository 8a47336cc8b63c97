"""Physics of the platform model: thrusters, wheel, the three forms of the dynamics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flatfloor import ConfigError, Platform
from flatfloor.core.signals import X

P = Platform.default()
R = 0.35
M = 221.67
I_BODY = 12.223 - 0.047

# FACTS.md table: mount, force direction (body), torque sign.
THRUSTER_TABLE = [
    ((R, 0), (0, 1), +R),
    ((R, 0), (0, -1), -R),
    ((0, R), (-1, 0), +R),
    ((0, R), (1, 0), -R),
    ((-R, 0), (0, -1), +R),
    ((-R, 0), (0, 1), -R),
    ((0, -R), (1, 0), +R),
    ((0, -R), (-1, 0), -R),
]


def test_default_platform_matches_table_1():
    assert P.mass == pytest.approx(221.67)
    assert P.inertia == pytest.approx(12.223)
    assert P.n_thrusters == 8 and P.nu == 9
    assert P.wheel.inertia == pytest.approx(0.047)
    assert P.wheel.max_torque == pytest.approx(1.44)
    assert P.wheel.max_speed == pytest.approx(62.8)
    assert (P.valves.min_on_time, P.valves.min_off_time) == (0.1, 0.2)
    assert np.allclose(np.hypot(*P.bearing_positions.T), 0.25, atol=1e-5)


@pytest.mark.parametrize("i", range(8))
@pytest.mark.parametrize("heading", [0.0, 0.7, -2.3, math.pi])
def test_single_thruster_acceleration_direction_and_torque(i, heading):
    mount, direction, torque = THRUSTER_TABLE[i]
    x = np.zeros(7)
    x[X.theta] = heading
    u = np.zeros(9)
    u[1 + i] = 10.0
    xdot = P.dynamics(x, u)
    c, s = math.cos(heading), math.sin(heading)
    world_dir = np.array([c * direction[0] - s * direction[1], s * direction[0] + c * direction[1]])
    np.testing.assert_allclose(xdot[3:5], 10.0 / M * world_dir, atol=1e-12)
    assert np.hypot(*xdot[3:5]) == pytest.approx(0.0451121, rel=1e-5)  # 10 N / 221.67 kg
    assert xdot[5] == pytest.approx(torque * 10.0 / I_BODY)
    # The rotor keeps its absolute speed, so its speed relative to the body drops.
    assert xdot[6] == pytest.approx(-xdot[5])
    np.testing.assert_allclose(P.thrusters[i].position, mount)


def test_wheel_torque_conserves_total_angular_momentum():
    x = np.array([0.3, -0.2, 0.4, 0.0, 0.0, 0.05, 3.0])
    u = np.zeros(9)
    u[0] = 1.2
    xdot = P.dynamics(x, u)
    hdot = P.inertia * xdot[5] + P.wheel.inertia * xdot[6]
    assert hdot == pytest.approx(0.0, abs=1e-12)
    assert xdot[5] < 0 < xdot[6]  # body turns opposite to the rotor
    assert xdot[5] == pytest.approx(-1.2 / I_BODY)


def test_external_wrench_enters_as_force_and_torque():
    x = np.zeros(7)
    xdot = P.dynamics(x, np.zeros(9), wrench=[1.0, -2.0, 0.5])
    np.testing.assert_allclose(xdot[3:6], [1 / M, -2 / M, 0.5 / I_BODY])
    # An external torque changes total angular momentum by exactly that torque.
    assert P.inertia * xdot[5] + P.wheel.inertia * xdot[6] == pytest.approx(0.5)


def test_casadi_and_numpy_forms_agree():
    rng = np.random.default_rng(1)
    f = P.casadi_dynamics
    for _ in range(20):
        x = rng.normal(size=7)
        u = np.concatenate([[rng.uniform(-1.44, 1.44)], rng.uniform(0, 10, 8)])
        w = rng.normal(size=3)
        np.testing.assert_allclose(np.array(f(x, u, w)).ravel(), P.dynamics(x, u, w), rtol=1e-13, atol=1e-13)


def test_jacobians_match_finite_differences():
    rng = np.random.default_rng(2)
    x = rng.normal(size=7)
    u = np.concatenate([[0.3], rng.uniform(0, 10, 8)])
    a, b = P.jacobians(x, u)
    eps = 1e-6
    a_fd = np.column_stack([(P.dynamics(x + eps * e, u) - P.dynamics(x - eps * e, u)) / (2 * eps) for e in np.eye(7)])
    b_fd = np.column_stack([(P.dynamics(x, u + eps * e) - P.dynamics(x, u - eps * e)) / (2 * eps) for e in np.eye(9)])
    np.testing.assert_allclose(a, a_fd, atol=1e-8)
    np.testing.assert_allclose(b, b_fd, atol=1e-8)


@pytest.mark.parametrize("name", ["esa_orgl", "freeflyer", "hex12", "nowheel8"])
def test_jacobians_along_are_the_pointwise_jacobians_bit_for_bit(name):
    """The blocked, buffer-evaluated ``jacobians_along`` against the pointwise CasADi
    call, for counts below, at and across its block size (a padded tail)."""
    platform = Platform.load(name)
    rng = np.random.default_rng(3)
    for n in (1, 255, 256, 257, 600):
        xs = rng.normal(size=(n, 7))
        us = rng.uniform(0.0, 1.0, (n, platform.nu))
        a, b = platform.jacobians_along(xs, us)
        assert a.shape == (n, 7, 7) and b.shape == (n, 7, platform.nu)
        for k in {0, n // 2, 254, 255, 256, n - 1} & set(range(n)):
            a_k, b_k = platform.jacobians(xs[k], us[k])
            np.testing.assert_array_equal(a[k], a_k)
            np.testing.assert_array_equal(b[k], b_k)


def test_printed_jacobians_along_match_finite_differences_of_the_printed_model():
    rng = np.random.default_rng(4)
    xs = rng.normal(size=(300, 7))
    us = np.column_stack([rng.uniform(-0.3, 0.3, 300), rng.uniform(0, 10, (300, 8))])
    a, b = P.jacobians_along(xs, us, "printed")
    eps = 1e-6
    for k in (0, 299):
        x, u = xs[k], us[k]
        f = lambda x, u: P.dynamics(x, u, model="printed")  # noqa: E731
        a_fd = np.column_stack([(f(x + eps * e, u) - f(x - eps * e, u)) / (2 * eps) for e in np.eye(7)])
        b_fd = np.column_stack([(f(x, u + eps * e) - f(x, u - eps * e)) / (2 * eps) for e in np.eye(9)])
        np.testing.assert_allclose(a[k], a_fd, atol=1e-8)
        np.testing.assert_allclose(b[k], b_fd, atol=1e-8)


def test_jacobians_along_refuses_mismatched_shapes():
    with pytest.raises(ValueError, match=r"xs must have shape \(N, 7\) and us \(N, 9\)"):
        P.jacobians_along(np.zeros((5, 7)), np.zeros((4, 9)))
    with pytest.raises(ValueError, match="xs must have shape"):
        P.jacobians_along(np.zeros((5, 6)), np.zeros((5, 9)))


def test_another_facility_with_four_thrusters(tmp_path):
    data = P.to_dict()
    data["name"] = "small lab"
    data["mass"] = 15.0
    data["inertia"] = 0.4
    data["reaction_wheel"]["inertia"] = 0.01
    data["thrusters"] = [
        {"position": [0.1, 0.0], "direction": [0.0, 1.0], "force": 0.5},
        {"position": [-0.1, 0.0], "direction": [0.0, -1.0], "force": 0.5},
        {"position": [0.0, 0.1], "direction": [-1.0, 0.0], "force": 0.5},
        {"position": [0.0, -0.1], "direction": [1.0, 0.0], "force": 0.5},
    ]
    import yaml

    path = tmp_path / "small.yaml"
    path.write_text(yaml.safe_dump(data))
    small = Platform.from_file(path)
    assert small.nu == 5
    u = np.zeros(5)
    u[1] = 0.5
    xdot = small.dynamics(np.zeros(7), u)
    assert xdot[4] == pytest.approx(0.5 / 15.0)
    assert xdot[5] == pytest.approx(0.05 / (0.4 - 0.01))
    a, b = small.jacobians(np.zeros(7), u)
    assert b.shape == (7, 5)


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda d: d.pop("mass"), "'mass' is missing"),
        (lambda d: d.update(mass=-1), "'mass' must be positive"),
        (lambda d: d.update(thrusters=[]), "'thrusters' must be a non-empty list"),
        (lambda d: d["thrusters"][2].update(direction=[1.0, 1.0]), r"thrusters\[2\].direction: must be a unit vector"),
        (lambda d: d["thrusters"][0].update(position=[1.0]), r"thrusters\[0\].position: must be a list of two"),
        (lambda d: d["reaction_wheel"].update(inertia=50.0), "must be below the stack inertia"),
        (lambda d: d.update(colour="red"), r"unknown key\(s\) \['colour'\]"),
        (lambda d: d["valves"].update(min_on_time="long"), "'min_on_time' must be a finite number"),
    ],
)
def test_bad_platform_files_are_refused_by_field(change, message):
    data = P.to_dict()
    change(data)
    with pytest.raises(ConfigError, match=message):
        Platform.from_dict(data)


def test_unreadable_platform_file(tmp_path):
    with pytest.raises(ConfigError, match="cannot be read"):
        Platform.from_file(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("mass: [1,\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        Platform.from_file(bad)

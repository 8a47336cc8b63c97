"""Trajectory: Hermite interpolation, controls, breaks, concatenation, files."""

from __future__ import annotations

import numpy as np
import pytest

from flatfloor import Platform
from flatfloor.core.trajectory import Trajectory, concatenate

RNG_SEED = 7


def _cubic_trajectory(t: np.ndarray, nu: int = 3, seed: int = RNG_SEED):
    """Knots of one cubic per state component (any cubic is reproduced exactly)."""
    rng = np.random.default_rng(seed)
    coef = rng.normal(size=(4, 7))  # x(t) = c0 + c1 t + c2 t^2 + c3 t^3

    def x_of(tt):
        tt = np.asarray(tt)[..., None]
        return coef[0] + coef[1] * tt + coef[2] * tt**2 + coef[3] * tt**3

    def dx_of(tt):
        tt = np.asarray(tt)[..., None]
        return coef[1] + 2 * coef[2] * tt + 3 * coef[3] * tt**2

    u = rng.normal(size=(t.size, nu))
    return Trajectory(t, x_of(t), u, dx_of(t)), x_of, dx_of


def test_hermite_reproduces_cubics_and_knots():
    t = np.array([0.0, 0.4, 1.1, 2.0])
    traj, x_of, dx_of = _cubic_trajectory(t)
    tq = np.linspace(0.0, 2.0, 57)
    np.testing.assert_allclose(traj.state_at(tq), x_of(tq), rtol=0, atol=1e-12)
    np.testing.assert_allclose(traj.state_derivative_at(tq), dx_of(tq), rtol=0, atol=1e-12)
    np.testing.assert_allclose(traj.state_at(t), traj.x, rtol=0, atol=1e-14)
    np.testing.assert_allclose(traj.state_derivative_at(t), traj.xdot, rtol=0, atol=1e-12)


def test_midpoint_is_the_hermite_simpson_midpoint():
    t = np.array([0.0, 0.5, 1.5])
    traj, _, _ = _cubic_trajectory(t)
    for k in range(2):
        h = t[k + 1] - t[k]
        hs_mid = 0.5 * (traj.x[k] + traj.x[k + 1]) + h / 8 * (traj.xdot[k] - traj.xdot[k + 1])
        np.testing.assert_allclose(traj.state_at(t[k] + h / 2), hs_mid, rtol=0, atol=1e-14)
        np.testing.assert_allclose(traj.control_at(t[k] + h / 2), 0.5 * (traj.u[k] + traj.u[k + 1]), atol=1e-14)


def test_control_is_piecewise_linear_and_shapes():
    t = np.array([0.0, 1.0, 3.0])
    traj, _, _ = _cubic_trajectory(t, nu=2)
    np.testing.assert_allclose(traj.control_at(2.0), 0.5 * (traj.u[1] + traj.u[2]))
    np.testing.assert_allclose(traj.control_at(t), traj.u)
    assert traj.state_at(0.3).shape == (7,)
    assert traj.control_at(0.3).shape == (2,)
    xs, us = traj.sample(np.array([0.0, 0.5, 3.0]))
    assert xs.shape == (3, 7) and us.shape == (3, 2)
    assert traj.t0 == 0.0 and traj.tf == 3.0 and traj.duration == 3.0 and traj.n_knots == 3 and traj.nu == 2


def test_sampling_outside_the_span_is_refused():
    traj, _, _ = _cubic_trajectory(np.array([0.0, 1.0]))
    traj.state_at(1.0 + 1e-12)  # rounding is tolerated
    with pytest.raises(ValueError, match=r"outside the trajectory \[0, 1\] s; clip"):
        traj.state_at([0.5, 1.5])
    with pytest.raises(ValueError, match="outside"):
        traj.control_at(-0.1)


def test_validation_messages():
    with pytest.raises(ValueError, match=r"Trajectory.x must have shape \(K, 7\)"):
        Trajectory(np.array([0.0, 1.0]), np.zeros((2, 6)), np.zeros((2, 9)), np.zeros((2, 7)))
    with pytest.raises(ValueError, match="non-decreasing"):
        Trajectory(np.array([0.0, 2.0, 1.0]), np.zeros((3, 7)), np.zeros((3, 9)), np.zeros((3, 7)))
    with pytest.raises(ValueError, match="non-finite"):
        Trajectory(np.array([0.0, 1.0]), np.full((2, 7), np.nan), np.zeros((2, 9)), np.zeros((2, 7)))


def test_from_knots_uses_the_model():
    p = Platform.default()
    rng = np.random.default_rng(RNG_SEED)
    x = rng.normal(size=(3, 7))
    u = rng.uniform(0, 1, size=(3, p.nu))
    traj = Trajectory.from_knots(np.array([0.0, 1.0, 2.0]), x, u, p.dynamics)
    for k in range(3):
        np.testing.assert_array_equal(traj.xdot[k], p.dynamics(x[k], u[k]))


def test_concatenate_dedupes_equal_boundaries_and_keeps_breaks():
    a, _, _ = _cubic_trajectory(np.array([0.0, 0.5, 1.0]), seed=1)
    # a second piece starting exactly where a ends, with the same boundary knot
    b_same = Trajectory(np.array([1.0, 1.5, 2.0]), np.vstack([a.x[-1], a.x[-1] + 1, a.x[-1] + 2]),
                        np.vstack([a.u[-1], a.u[-1], a.u[-1]]), np.vstack([a.xdot[-1], a.xdot[-1], a.xdot[-1]]))
    joined = concatenate([a, b_same])
    assert joined.n_knots == 5 and joined.breaks.size == 0
    np.testing.assert_array_equal(joined.t, [0.0, 0.5, 1.0, 1.5, 2.0])

    # the same, but the control jumps at the boundary: both knots are kept
    u_jump = b_same.u.copy()
    u_jump[0] += 1.0
    b_jump = Trajectory(b_same.t, b_same.x, u_jump, b_same.xdot)
    joined = concatenate([a, b_jump])
    assert joined.n_knots == 6
    np.testing.assert_array_equal(joined.breaks, [2])
    np.testing.assert_allclose(joined.control_at(1.0), u_jump[0])  # right-continuous
    np.testing.assert_allclose(joined.control_at(1.0 - 1e-9), a.u[-1], atol=1e-6)
    np.testing.assert_allclose(joined.state_at(1.0), a.x[-1])
    np.testing.assert_allclose(joined.state_at(np.array([0.25, 1.75])), [a.state_at(0.25), b_jump.state_at(1.75)])


def test_concatenate_refuses_gaps():
    a, _, _ = _cubic_trajectory(np.array([0.0, 1.0]), seed=1)
    b, _, _ = _cubic_trajectory(np.array([1.0, 2.0]), seed=2)
    with pytest.raises(ValueError, match="different state"):
        concatenate([a, b])
    with pytest.raises(ValueError, match=r"starts at t = 3 s .* ends at 1 s"):
        concatenate([a, a.shifted(3.0)])
    with pytest.raises(ValueError, match="at least one"):
        concatenate([])


@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_save_load_round_trip(tmp_path, suffix):
    a, _, _ = _cubic_trajectory(np.array([0.0, 0.5, 1.0]), seed=1)
    u = a.u.copy()
    b = Trajectory(np.array([1.0, 2.0]), np.vstack([a.x[-1], a.x[-1] + 1]), u[:2] + 1, a.xdot[:2])
    traj = concatenate([a, b])  # with a break
    path = traj.save(tmp_path / f"traj{suffix}", extra={"note": "hello"})
    back = Trajectory.load(path)
    for name in ("t", "x", "u", "xdot"):
        np.testing.assert_array_equal(getattr(back, name), getattr(traj, name))
    assert back.breaks.tolist() == traj.breaks.tolist()


def test_load_errors(tmp_path):
    with pytest.raises(ValueError, match="cannot be read"):
        Trajectory.load(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"t": [0, 1]}')
    with pytest.raises(ValueError, match=r"missing key\(s\) \['x', 'u', 'xdot'\]"):
        Trajectory.load(bad)

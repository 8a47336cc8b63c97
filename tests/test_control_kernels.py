"""The controller's compiled hot path against the numpy formulations it replaced
(random, seeded inputs): the trajectory cursor, the reference clock, the TVLQR law, the
allocator's wheel share and pair thrusts, the ZOH discretisation and the Riccati
recursion."""

from __future__ import annotations

import math

import numba.core.registry
import numpy as np
import pytest
import scipy.linalg

from flatfloor import Platform
from flatfloor.control import PairAllocator, TVLQRController, allocation, retime, tvlqr
from flatfloor.control.allocation import WheelShareConfig, wheel_share
from flatfloor.control.retime import ReferenceClock
from flatfloor.core import jit, trajectory
from flatfloor.core.interfaces import BuildContext
from flatfloor.core.messages import Estimate
from flatfloor.core.signals import X
from flatfloor.core.trajectory import Trajectory
from flatfloor.model.floor import Floor
from flatfloor.sim.sensors import SensorConfig

P = Platform.default()
CTX = BuildContext(P, SensorConfig(), 1e-3, Floor.flat())


def _random_trajectory(rng, knots=60, breaks=(12, 40)):
    t = np.cumsum(rng.uniform(0.05, 1.0, knots))
    for b in breaks:  # two knots at one time: a break
        t[b] = t[b - 1]
    return Trajectory(t, rng.standard_normal((knots, 7)), rng.standard_normal((knots, 9)),
                      rng.standard_normal((knots, 7)))


def _circle(speed=0.2, radius=1.0, knots=81, duration=40.0):
    """A planned-like circle: knot states on it, with the derivative of the motion."""
    t = np.linspace(0.0, duration, knots)
    w = speed / radius
    x = np.zeros((knots, 7))
    x[:, 0], x[:, 1] = radius * np.cos(w * t), radius * np.sin(w * t)
    x[:, 3], x[:, 4] = -speed * np.sin(w * t), speed * np.cos(w * t)
    xdot = np.zeros((knots, 7))
    xdot[:, 0], xdot[:, 1] = x[:, 3], x[:, 4]
    xdot[:, 3], xdot[:, 4] = -w * speed * np.cos(w * t), -w * speed * np.sin(w * t)
    return Trajectory(t, x, np.zeros((knots, 9)), xdot)


def test_every_kernel_here_uses_the_dependency_keyed_cache():
    for module in (trajectory, retime, tvlqr, allocation):
        kernels = [v for v in vars(module).values()
                   if isinstance(v, numba.core.registry.CPUDispatcher) and v.__module__ == module.__name__]
        assert kernels, module.__name__
        for kernel in kernels:
            assert kernel._cache._impl._locator.__class__ in jit.LOCATORS, kernel.__name__


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_cursor_equals_state_at_at_any_time_in_any_order(seed):
    rng = np.random.default_rng(seed)
    traj = _random_trajectory(rng)
    cursor = traj.cursor()
    forward = np.sort(rng.uniform(traj.t0, traj.tf, 500))
    anywhere = rng.uniform(traj.t0, traj.tf, 500)
    jumps = np.concatenate([forward[::50], forward[::-50]])
    for t in np.concatenate([forward, anywhere, traj.t, jumps, [traj.t0, traj.tf]]):
        np.testing.assert_array_equal(cursor.state_at(t), traj.state_at(t))  # bit for bit
    # the hinted search is the bisection, for every hint
    for t in anywhere[:50]:
        want = int(np.clip(np.searchsorted(traj.t, t, side="right") - 1, 0, traj.n_knots - 2))
        assert {trajectory.locate(traj.t, t, hint) for hint in range(-1, traj.n_knots + 1)} == {want}


def test_the_cursor_refuses_times_outside_the_trajectory_as_state_at_does():
    traj = _random_trajectory(np.random.default_rng(3))
    cursor = traj.cursor()
    with pytest.raises(ValueError, match="outside the trajectory"):
        cursor.state_at(traj.tf + 1.0)
    with pytest.raises(ValueError, match="finite"):
        cursor.state_at(float("nan"))
    np.testing.assert_array_equal(cursor.state_at(traj.tf + 1e-12), traj.state_at(traj.tf))


class _NumpyClock:
    """The reference clock's numpy formulation (before it was compiled)."""

    def __init__(self, traj, max_rate_change, max_ahead, deadband, min_speed=1e-4):
        self.traj, self.rate, self.ahead, self.deadband, self.min_speed = traj, max_rate_change, max_ahead, deadband, \
            min_speed
        self._t, self._tau = traj.t0, traj.t0

    def _beyond(self, tau, p):
        traj = self.traj
        ref = traj.state_at(min(max(tau, traj.t0), traj.tf))
        v = np.array([ref[X.xdot], ref[X.ydot]])
        speed = float(np.hypot(v[0], v[1]))
        if speed < self.min_speed:
            return None
        along = float((p - ref[[X.x, X.y]]) @ v) / speed
        if abs(along) <= self.deadband:
            return None
        return p - math.copysign(self.deadband, along) * v / speed

    def update(self, t, x):
        traj = self.traj
        dt = max(float(t) - self._t, 0.0)
        nominal = self._tau + dt
        tau = nominal
        p = np.array([x[X.x], x[X.y]])
        target = self._beyond(nominal, p) if self.deadband > 0.0 else p
        for _ in range(2 if target is not None else 0):
            ref = traj.state_at(min(max(tau, traj.t0), traj.tf))
            v = np.array([ref[X.xdot], ref[X.ydot]])
            speed2 = float(v @ v)
            if speed2 < self.min_speed**2:
                break
            tau += float((target - ref[[X.x, X.y]]) @ v) / speed2
        tau = min(max(tau, self._tau + (1.0 - self.rate) * dt), self._tau + (1.0 + self.ahead) * dt)
        if not math.isfinite(tau):
            tau = nominal
        self._t = float(t)
        self._tau = float(min(max(tau, traj.t0), traj.tf))
        return self._tau


@pytest.mark.parametrize("deadband", [0.0, 0.01])
@pytest.mark.parametrize("seed", [0, 1])
def test_the_compiled_reference_clock_is_the_numpy_one(deadband, seed):
    rng = np.random.default_rng(seed)
    traj = _circle()
    clock = ReferenceClock(traj, 1.0, max_ahead=4.0, deadband=deadband)
    reference = _NumpyClock(traj, 1.0, 4.0, deadband)
    shift, moved = 0.0, 0
    for k in range(1, 2000):
        t = 0.02 * k
        shift += rng.normal(0.0, 0.02)  # the platform drifts ahead and behind along the path
        x = traj.state_at(min(t + shift, traj.tf)) + np.r_[rng.normal(0.0, 0.005, 2), np.zeros(5)]
        tau = clock.update(t, x)
        assert tau == reference.update(t, x)
        moved += tau != min(t, traj.tf)
    assert moved > 100  # the re-timing acted (this is not the clock passed through)


def _numpy_command(ctrl, t, est):
    """The TVLQR law's numpy formulation (before it was compiled)."""
    k = ctrl._step(ctrl.reference_time(t, est))
    dx = est.x - ctrl._x_ref[k]
    dx[X.theta] = (dx[X.theta] + math.pi) % (2.0 * math.pi) - math.pi
    u = -ctrl._gains[k] @ dx
    if ctrl.config.wheel_feedback_torque and ctrl.platform.has_wheel:
        heading = -ctrl._gains[k][1:, :X.omega_rw] @ dx[:X.omega_rw]
        torque = float(ctrl._torque_row @ heading)
        u[1:] -= torque * ctrl._unit_torque_thrust
        u[0] -= torque
    if ctrl.config.feedforward:
        u += ctrl._u_ref[k]
    if ctrl.config.disturbance_feedforward:
        d = est.disturbance
        c, s = math.cos(est.x[X.theta]), math.sin(est.x[X.theta])
        u += ctrl._wrench_to_input @ np.array([-(c * d[0] + s * d[1]), -(-s * d[0] + c * d[1]), -d[2]])
    if ctrl.config.clip:
        u = np.clip(u, ctrl.platform.u_min, ctrl.platform.u_max)
    return u


@pytest.mark.parametrize("options", [
    {},
    {"wheel_feedback_torque": True, "disturbance_feedforward": True},
    {"clip": True, "feedforward": False, "disturbance_feedforward": True},
])
def test_the_compiled_tvlqr_law_is_the_numpy_one_bit_for_bit(options):
    rng = np.random.default_rng(4)
    traj = _circle(duration=10.0, knots=21)
    ctrl = TVLQRController(CTX, rate_hz=50.0, **options)
    ctrl.reset(traj)
    for k in range(400):
        t = 0.02 * k + rng.uniform(-0.004, 0.004)
        x = traj.state_at(min(max(t, 0.0), traj.tf)) + rng.normal(0.0, 1.0, 7) * [0.01, 0.01, 2.0, 0.01, 0.01, 0.1, 5.0]
        est = Estimate(t, x, np.eye(7), rng.normal(0.0, 0.3, 3))
        np.testing.assert_array_equal(ctrl.command(t, est), _numpy_command(ctrl, t, est))


def _numpy_wheel_share(tau_wanted, omega, max_torque, max_speed, config):
    if max_torque <= 0.0:
        return 0.0
    lo, hi = config.unload_start * max_speed, config.speed_margin * max_speed
    if abs(omega) >= hi:
        share = 1.0
    elif hi > lo:
        share = max(abs(omega) - lo, 0.0) / (hi - lo)
    else:
        share = 0.0
    spin = 1.0 if omega >= 0.0 else -1.0
    tau = tau_wanted - spin * share * config.unload_torque * max_torque
    tau = min(max(tau, -max_torque), max_torque)
    cap = (1.0 - share) * max_torque
    return min(tau, cap) if spin > 0 else max(tau, -cap)


def test_the_compiled_pair_allocator_is_the_numpy_one_bit_for_bit():
    rng = np.random.default_rng(5)
    alloc = PairAllocator(CTX)
    wheel = P.wheel
    configs = [WheelShareConfig(), WheelShareConfig(0.9, 0.9, 0.0), WheelShareConfig(1.0, 0.5, 1.0)]
    for k in range(600):
        u = np.r_[rng.normal(0.0, 1.5), rng.normal(0.0, 6.0, 8)]
        omega = rng.uniform(-1.1, 1.1) * wheel.max_speed
        est = Estimate(0.0, np.r_[np.zeros(6), omega], np.eye(7), np.zeros(3))
        config = configs[k % 3]
        alloc.config = config
        want = _numpy_wheel_share(float(u[0]), omega, wheel.max_torque, wheel.max_speed, config)
        assert wheel_share(float(u[0]), omega, wheel.max_torque, wheel.max_speed, config) == want
        body = alloc._w_thr @ u[1:]
        body[2] += want - float(u[0])
        s = alloc._pinv @ body
        over = np.max(np.abs(s) / alloc._pair_max)
        s = s / over if over > 1.0 else s
        f = np.zeros(P.n_thrusters)
        f[alloc._plus], f[alloc._minus] = np.maximum(s, 0.0), np.maximum(-s, 0.0)
        np.testing.assert_array_equal(alloc.allocate(u, est), np.r_[want, f])


def _horner_zoh(a, b, period, order):
    """The batched numpy Horner on the (n + m) block, ``discretize_zoh_batch``'s former form."""
    steps, n, m = b.shape
    block = np.zeros((steps, n + m, n + m))
    block[:, :n, :n], block[:, :n, n:] = a * period, b * period
    result = np.broadcast_to(np.eye(n + m), block.shape).copy()
    for term in range(order, 0, -1):
        result = np.eye(n + m) + block @ result / term
    return result[:, :n, :n], result[:, :n, n:]


def _numpy_riccati(ad, bd, q, r, p_final):
    """The plain numpy recursion: gains (N, m, n) and costs (N + 1, n, n)."""
    steps, n, m = bd.shape
    gains, costs = np.empty((steps, m, n)), np.empty((steps + 1, n, n))
    p = costs[steps] = p_final
    for k in range(steps - 1, -1, -1):
        pb = p @ bd[k]
        gains[k] = np.linalg.solve(r + bd[k].T @ pb, pb.T @ ad[k])
        p = q + ad[k].T @ p @ (ad[k] - bd[k] @ gains[k])
        costs[k] = p = 0.5 * (p + p.T)
    return gains, costs


def _assert_close_per_step(got, want, rtol):
    """Each step's matrix to ``rtol`` of its largest entry (entries near zero carry the
    rounding of the large ones)."""
    scale = np.abs(want).max(axis=(1, 2))
    assert np.all(np.abs(got - want).max(axis=(1, 2)) <= rtol * scale)


def test_the_compiled_zoh_matches_expm_and_the_horner_series_on_a_dense_a():
    rng = np.random.default_rng(6)
    steps, n, m, period = 300, 7, 9, 0.02
    a = rng.standard_normal((steps, n, n))  # no zero power: the series runs to its order
    b = rng.standard_normal((steps, n, m))
    ad, bd = tvlqr.discretize_zoh_batch(a, b, period)
    h_ad, h_bd = _horner_zoh(a, b, period, 12)
    np.testing.assert_allclose(ad, h_ad, rtol=0, atol=2e-15)
    np.testing.assert_allclose(bd, h_bd, rtol=0, atol=2e-16)
    for k in (0, 150, steps - 1):
        ad_k, bd_k = tvlqr.discretize_zoh(a[k], b[k], period)
        np.testing.assert_allclose(ad[k], ad_k, rtol=0, atol=1e-14)
        np.testing.assert_allclose(bd[k], bd_k, rtol=0, atol=1e-14)
    for order in (1, 2, 3):  # a truncated series is that series (not expm), term for term
        o_ad, o_bd = tvlqr.discretize_zoh_batch(a, b, 5 * period, order)
        h_ad, h_bd = _horner_zoh(a, b, 5 * period, order)
        np.testing.assert_allclose(o_ad, h_ad, rtol=0, atol=1e-14)
        np.testing.assert_allclose(o_bd, h_bd, rtol=0, atol=1e-14)
    assert np.abs(tvlqr.discretize_zoh_batch(a, b, 5 * period, 2)[0] - h_ad).max() > 1e-6  # the orders differ
    with pytest.raises(ValueError, match="order must be at least 1"):
        tvlqr.discretize_zoh_batch(a, b, period, 0)
    with pytest.raises(ValueError, match="a must have shape"):
        tvlqr.discretize_zoh_batch(a[:, :6], b, period)


def test_the_compiled_zoh_is_exact_on_a_nilpotent_a_whatever_the_step():
    """A strictly upper-triangular A (nilpotent of index 7) with ``|A| T`` far from small,
    where a series cut short would be far off: the sum stops at the zero power only."""
    rng = np.random.default_rng(7)
    steps, n, m = 40, 7, 9
    a = np.triu(rng.standard_normal((steps, n, n)), 1)
    b = rng.standard_normal((steps, n, m))
    ad, bd = tvlqr.discretize_zoh_batch(a, b, 3.0)
    for k in range(steps):
        ad_k, bd_k = tvlqr.discretize_zoh(a[k], b[k], 3.0)
        np.testing.assert_allclose(ad[k], ad_k, rtol=1e-12, atol=1e-12 * np.abs(ad_k).max())
        np.testing.assert_allclose(bd[k], bd_k, rtol=1e-12, atol=1e-12 * np.abs(bd_k).max())
    long_ad, long_bd = tvlqr.discretize_zoh_batch(a, b, 3.0, order=40)  # nothing past the zero power
    np.testing.assert_array_equal(long_ad, ad)
    np.testing.assert_array_equal(long_bd, bd)


def test_the_compiled_riccati_matches_the_numpy_recursion():
    rng = np.random.default_rng(6)
    steps, n, m, period = 300, 7, 9, 0.02
    ad, bd = tvlqr.discretize_zoh_batch(rng.standard_normal((steps, n, n)), rng.standard_normal((steps, n, m)),
                                        period)
    q = np.diag(rng.uniform(1.0, 10.0, n))
    r = np.diag(rng.uniform(0.1, 1.0, m))
    p_final = 10.0 * np.eye(n)
    costs = np.empty((steps + 1, n, n))
    gains = tvlqr.riccati_backward(ad, bd, q, r, p_final, costs=costs)
    want_gains, want_costs = _numpy_riccati(ad, bd, q, r, p_final)
    np.testing.assert_array_equal(costs[steps], p_final)
    _assert_close_per_step(gains, want_gains, 1e-13)
    _assert_close_per_step(costs, want_costs, 1e-13)
    np.testing.assert_array_equal(tvlqr.riccati_backward(ad, bd, q, r, p_final), gains)  # costs or not
    with pytest.raises(np.linalg.LinAlgError, match="not positive definite at step 299 of 300"):
        tvlqr.riccati_backward(ad, bd, q, -r, p_final)


@pytest.mark.parametrize(("platform", "model"), [("esa_orgl", "rigid_body"), ("esa_orgl", "printed"),
                                               ("nowheel8", "rigid_body")])
def test_the_tvlqr_gains_are_those_of_expm_and_a_numpy_riccati(platform, model):
    """The set-up end to end on a circle at 50 Hz against an independent pipeline:
    pointwise Jacobians, scipy's expm, scipy's DARE and the numpy recursion; the states
    and inputs out of the problem (the printed model's wheel speed, a wheel-less
    platform's wheel speed and torque) get zero gains."""
    plant = Platform.load(platform)
    traj = _circle(duration=10.0, knots=21)
    traj = Trajectory(traj.t, traj.x, np.zeros((len(traj.t), plant.nu)), traj.xdot)
    ctrl = TVLQRController(BuildContext(plant, SensorConfig(), 1e-3, Floor.flat()), rate_hz=50.0, design_model=model)
    ctrl.reset(traj)
    times = traj.t0 + 0.02 * np.arange(501)
    x_ref, u_ref = traj.sample(times)
    states = slice(0, 7 if model == "rigid_body" and plant.has_wheel else 6)
    inputs = slice(0 if plant.has_wheel else 1, plant.nu)
    ads, bds = [], []
    for x, u in zip(x_ref, u_ref):
        if model == "printed":
            a, b = plant.jacobians_along(x[None], u[None], "printed")
            a, b = a[0], b[0]
        else:
            a, b = plant.jacobians(x, u)
        ad, bd = tvlqr.discretize_zoh(a[states, states], b[states, inputs], 0.02)
        ads.append(ad)
        bds.append(bd)
    ad, bd = np.array(ads), np.array(bds)
    q, r = ctrl._q[states, states], ctrl._r[inputs, inputs]
    want, _ = _numpy_riccati(ad, bd, q, r, scipy.linalg.solve_discrete_are(ad[-1], bd[-1], q, r))
    assert ctrl.gains.shape == (501, plant.nu, 7)
    _assert_close_per_step(ctrl.gains[:, inputs, states], want, 1e-12)
    untouched = np.ones(ctrl.gains.shape, dtype=bool)
    untouched[:, inputs, states] = False
    assert np.all(ctrl.gains[untouched] == 0.0) and untouched.any() == (platform == "nowheel8" or model == "printed")


_WARM = """
import json
from flatfloor.core import jit
from flatfloor.control import tvlqr
from tests.test_control_kernels import CTX, _circle
kernels = ("_discretize_kernel", "_riccati_kernel")
def loaded():
    return {k: sorted(map(str, getattr(tvlqr, k).signatures)) for k in kernels}
before = loaded()
jit.prepare()
prepared = loaded()
tvlqr.TVLQRController(CTX, rate_hz=50.0).reset(_circle(duration=4.0, knots=9))
print(json.dumps({"before": before, "prepared": prepared, "after": loaded()}))
"""


def test_prepare_loads_the_tvlqr_set_up_kernels_with_the_types_reset_passes():
    """In a fresh process: ``jit.prepare`` loads both set-up kernels, and ``reset``
    then needs no other overload (the warm-up's types are a run's)."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root / "src"), str(root)])}
    done = subprocess.run([sys.executable, "-c", _WARM], env=env, capture_output=True, text=True, timeout=300,
                          cwd=root)
    assert done.returncode == 0, done.stderr
    seen = json.loads(done.stdout.strip().splitlines()[-1])
    assert seen["before"] == {"_discretize_kernel": [], "_riccati_kernel": []}
    assert all(len(sigs) == 1 for sigs in seen["prepared"].values()), seen
    assert seen["after"] == seen["prepared"]

"""The loop's compiled kernels against their reference formulations, on seeded random
inputs: the plant's packed kernel against the same rules stepped from Python, the
Kalman filter's kernels against dense numpy."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from flatfloor import Platform
from flatfloor.estimation import kalman
from flatfloor.model.floor import Floor
from flatfloor.model.kernels import NO_FLOOR, rk4_step
from flatfloor.sim.actuators import (
    ThrusterSettings,
    ValveBank,
    apply_valve_switches,
    blowdown_factor,
    clip_torque,
    limit_wheel_speed,
    plan_valve_switches,
    thrust_level,
    wheel_friction,
)
from flatfloor.sim.plant import Plant
from flatfloor.sim.reality import PlantEffects, draw_reality, reality_spec
from flatfloor.sim.reality.spec import reality_section

P = Platform.default()


class _ReferencePlant:
    """The plant's rules stepped one base step at a time from Python, each array kept
    on its own (the formulation before the kernel took its state packed)."""

    def __init__(self, platform: Platform, floor: Floor, dt: float, blowdown: float) -> None:
        self.p, self.dt, self.blowdown = platform, dt, blowdown
        self.v = ThrusterSettings.of(platform, dt)
        self.floor = (1.0, *floor.kernel_data(), np.ascontiguousarray(platform.bearing_positions))
        n = platform.n_thrusters
        self.bank = ValveBank.closed(n)
        self.pulse, self.level, self.impulse = np.ones(n), np.zeros(n), 0.0
        self.sat = self.clip = 0

    def advance(self, x, cmd, tau_cmd, n_steps, tick0, fresh):
        p, v, b, w = self.p, self.v, self.bank, self.p.wheel
        tau, clipped = clip_torque(tau_cmd, w.max_torque)
        plan_valve_switches(cmd, b.valve_on, b.last_cmd, b.last_switch, b.violations, tick0, v.min_on_ticks,
                            v.min_off_ticks, True, b.switch_at)
        u = np.zeros(p.n_thrusters + 1)
        for s in range(n_steps):
            tick = tick0 + s
            apply_valve_switches(tick, cmd, b.switch_at, b.valve_on, b.last_switch, b.openings, b.opened)
            self.pulse[b.opened] = fresh[b.opened]
            tank = blowdown_factor(self.blowdown, self.impulse)
            for i in range(p.n_thrusters):
                u[1 + i] = thrust_level(i, tick, b.valve_on, b.last_switch, v.open_ticks, v.close_ticks, v.rise, v.fall,
                                        self.level, v.thrust[i] * self.pulse[i] * tank)
                self.impulse += u[1 + i] * self.dt
            t_eff, saturated = limit_wheel_speed(tau, x[6], w.max_speed)
            self.sat += saturated
            self.clip += clipped
            u[0] = t_eff * w.torque_gain - wheel_friction(x[6], w.viscous_friction, w.coulomb_friction)
            x = rk4_step(x, u, 0.0, 0.0, 0.0, self.dt, np.ascontiguousarray(p.wrench_matrix), p.mass, p.body_inertia,
                         w.inertia, *p.center_of_mass, *self.floor)
        return x


@pytest.mark.parametrize("seed", [0, 3])
def test_the_packed_plant_kernel_steps_as_the_reference_does(seed):
    """Valve delays, rise and fall, per-pulse noise, blowdown, CoM offset, wheel
    friction, a bumpy floor: the kernel's state and counters equal the reference's."""
    spec = reality_spec({**reality_section({"preset": "hardware", "seed": seed}), "floor_error": 0.0,
                         "command_latency": 0.0})
    reality = draw_reality(spec, P, Floor.default())
    rng = np.random.default_rng(seed)
    plant = Plant(reality.platform, reality.floor, rng=np.random.default_rng(seed + 10),
                  effects=PlantEffects(thrust_noise=0.03, blowdown=reality.plant.blowdown))
    noise = np.random.default_rng(seed + 10)
    ref = _ReferencePlant(reality.platform, reality.floor, plant.dt, reality.plant.blowdown)
    x0 = np.array([1.0, 1.5, 0.3, 0.01, -0.02, 0.01, 5.0])
    x, xr = plant.reset(x0), x0.copy()
    tick = 0
    for _ in range(150):
        cmd = rng.random(P.n_thrusters) < 0.2
        tau, steps = float(rng.normal(0.0, 0.1)), int(rng.integers(1, 25))
        fresh = 1.0 + 0.03 * noise.standard_normal(P.n_thrusters)
        x = plant.advance(cmd, tau, steps)
        xr = np.asarray(ref.advance(xr, cmd, tau, steps, tick, fresh))
        tick += steps
        np.testing.assert_array_equal(x, xr)
    stats = plant.stats
    assert stats.impulse == ref.impulse > 0
    np.testing.assert_array_equal(stats.openings, ref.bank.openings)
    np.testing.assert_array_equal(stats.valve_violations, ref.bank.violations)
    assert stats.wheel_torque_clipped_s == pytest.approx(ref.clip * plant.dt)
    assert stats.wheel_saturated_s == pytest.approx(ref.sat * plant.dt)
    fx, fy, mz = reality.floor.wrench(x, reality.platform)
    np.testing.assert_allclose(plant.floor_wrench, [fx, fy, mz], rtol=1e-12, atol=1e-15)


def _step_args(platform=P):
    return (np.ascontiguousarray(platform.wrench_matrix), platform.mass, platform.body_inertia,
            platform.wheel.inertia, *platform.center_of_mass)


def _central_difference_jacobian(z, u, dt, n_dyn, platform=P, eps_scale=1e-6):
    """``d rk4_step / d z`` (7, n_dyn) by central differences, the filter's Jacobian
    before the analytic one (21 steps)."""
    wrench, mass, ib, iw, cx, cy = _step_args(platform)

    def step(zz):
        d = zz[7:10] if n_dyn == 10 else (0.0, 0.0, 0.0)
        return np.asarray(rk4_step(zz[:7].copy(), u, d[0], d[1], d[2], dt, wrench, mass, ib, iw, cx, cy, *NO_FLOOR))

    jac = np.empty((7, n_dyn))
    for j in range(n_dyn):
        eps = eps_scale * max(1.0, abs(z[j]))
        plus, minus = z.copy(), z.copy()
        plus[j] += eps
        minus[j] -= eps
        jac[:, j] = (step(plus) - step(minus)) / (2 * eps)
    return jac


@pytest.mark.parametrize("n_dyn", [7, 10])
@pytest.mark.parametrize("platform", ["default", "offset", "no wheel"])
def test_the_analytic_step_jacobian_matches_central_differences(n_dyn, platform):
    """The filter's Phi (analytic, through the RK4 stages) against the central
    difference it replaced, at random states, inputs and wrenches, with the centre of
    mass at the marker and away from it (the thetadot^2 and lever terms), with and
    without a wheel. Tolerance: the central difference's own error is its rounding,
    about 1e-16 |step| / eps (eps = 1e-6 max(1, |z|)) times a few, up to 1.1e-9 at
    these states (measured); 1e-8 absolute leaves a margin of 10, and a wrong term (a
    sign, a missed lever factor: 1e-4 and more at these states) fails by orders of
    magnitude."""
    from flatfloor.estimation.linearization import rk4_step_jacobian

    plat = {"default": P, "offset": replace(P, center_of_mass=(0.03, -0.02)),
            "no wheel": replace(P, wheel=replace(P.wheel, inertia=0.0))}[platform]
    rng = np.random.default_rng(n_dyn)
    wrench, mass, ib, iw, cx, cy = _step_args(plat)
    scale = np.r_[1.0, 1.0, 3.0, 0.3, 0.3, 0.5, 20.0, 2.0, 2.0, 0.5][:n_dyn]
    heading_terms = 0.0
    for _ in range(10):
        z = rng.normal(size=n_dyn) * scale
        u = np.r_[rng.normal(0.0, 0.1), np.where(rng.random(plat.n_thrusters) < 0.5, plat.thrust, 0.0)]
        d = z[7:10] if n_dyn == 10 else np.zeros(3)
        dt = float(rng.choice([0.01, 0.02, 0.05]))
        got = rk4_step_jacobian(z, u, d[0], d[1], d[2], dt, n_dyn, wrench, mass, ib, iw, cx, cy)
        ref = _central_difference_jacobian(z, u, dt, n_dyn, plat)
        np.testing.assert_allclose(got, ref, rtol=0.0, atol=1e-8)
        heading_terms = max(heading_terms, np.abs(got[3:6, 2]).max())
    assert heading_terms > 1e-4  # the heading terms are exercised


def _dense_predict(z, p, thrust, valves, tau, dt, q_rate, n_dyn, jacobian="analytic"):
    """Phi P Phi' + Q dt with the dense Phi (numpy): the step's analytic Jacobian, or
    the central-difference one the filter used before."""
    from flatfloor.estimation.linearization import rk4_step_jacobian

    u = np.concatenate([[tau], np.where(valves, thrust, 0.0)])
    wrench, mass, ib, iw, cx, cy = _step_args()
    d = z[7:10] if n_dyn == 10 else (0.0, 0.0, 0.0)
    phi = np.eye(len(z))
    if jacobian == "analytic":
        phi[:7, :n_dyn] = rk4_step_jacobian(z, u, d[0], d[1], d[2], dt, n_dyn, wrench, mass, ib, iw, cx, cy)
    else:
        phi[:7, :n_dyn] = _central_difference_jacobian(z, u, dt, n_dyn)
    out = z.copy()
    out[:7] = rk4_step(z[:7].copy(), u, d[0], d[1], d[2], dt, wrench, mass, ib, iw, cx, cy, *NO_FLOOR)
    return out, phi @ p @ phi.T + q_rate * dt


def _random_covariance(rng, n):
    a = rng.normal(size=(n, n))
    return a @ a.T + n * np.eye(n)


@pytest.mark.parametrize("nz, n_dyn", [(7, 7), (10, 10), (13, 10)])
def test_kalman_predict_equals_the_dense_formulation(nz, n_dyn):
    """The kernel's structured products against dense Phi P Phi' + Q dt with the same
    (analytic) Phi: rounding only, and P stays exactly symmetric. Against the
    central-difference Phi the filter used before, P moves by the Jacobians' difference
    (under 1e-8) times P (entries up to about 30): 1e-6 relative is ample, and a wrong
    product fails by far more."""
    rng = np.random.default_rng(nz)
    model = np.array([P.mass, P.body_inertia, P.wheel.inertia, *P.center_of_mass])
    for _ in range(5):
        z, p = rng.normal(size=nz), _random_covariance(rng, nz)
        q = np.diag(rng.random(nz))
        valves = rng.random(P.n_thrusters) < 0.5
        z_ref, p_ref = _dense_predict(z, p, P.thrust, valves, 0.05, 0.01, q, n_dyn)
        _, p_cd = _dense_predict(z, p, P.thrust, valves, 0.05, 0.01, q, n_dyn, jacobian="central")
        kalman._predict(z, p, P.thrust, valves, 0.05, 0.01, q, n_dyn, np.ascontiguousarray(P.wrench_matrix), model)
        np.testing.assert_array_equal(z, z_ref)  # the mean is the plant model's step, bit for bit
        np.testing.assert_allclose(p, p_ref, rtol=1e-12, atol=1e-12 * np.abs(p_ref).max())
        np.testing.assert_array_equal(p, p.T)
        np.testing.assert_allclose(p, p_cd, rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("measured, angle_row", [([0, 1, 2, 3, 4, 5, 6], 2), ([0, 1, 2, 6], 2), ([3, 4, 5], -1)])
def test_kalman_update_equals_the_dense_joseph_form(measured, angle_row):
    rng = np.random.default_rng(len(measured))
    nz = 10
    m = np.array(measured, dtype=np.int64)
    h = np.zeros((len(m), nz))
    h[np.arange(len(m)), m] = 1.0
    for _ in range(5):
        z, p = rng.normal(size=nz), _random_covariance(rng, nz)
        r = np.diag(rng.random(len(m)) + 0.1)
        y = rng.normal(size=7) * 4.0  # angle innovations beyond pi, wrapped
        innovation = y[m] - z[m]
        if angle_row >= 0:
            innovation[angle_row] = (innovation[angle_row] + math.pi) % (2 * math.pi) - math.pi
        gain = p @ h.T @ np.linalg.inv(h @ p @ h.T + r)
        z_ref = z + gain @ innovation
        i_kh = np.eye(nz) - gain @ h
        p_ref = i_kh @ p @ i_kh.T + gain @ r @ gain.T
        kalman._update(z, p, y, m, r, angle_row)
        np.testing.assert_allclose(z, z_ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(p, p_ref, rtol=1e-10, atol=1e-12)


def test_nearest_in_window_equals_numpy_argmin():
    """The backtracking metric's window search against the vectorised numpy form it
    replaced (windows clipped at both ends; equal distances pick the first)."""
    from flatfloor.system.metrics import _nearest_in_window

    rng = np.random.default_rng(2)
    ref = np.round(rng.normal(size=(300, 2)), 1)  # rounded: equal distances occur
    pos = np.round(rng.normal(size=(500, 2)), 1)
    centre = rng.integers(0, 300, size=500)
    half = 40
    idx = np.clip(centre[:, None] + np.arange(-half, half + 1)[None, :], 0, len(ref) - 1)
    d2 = ((ref[idx] - pos[:, None, :]) ** 2).sum(axis=2)
    expected = idx[np.arange(len(idx)), np.argmin(d2, axis=1)]
    np.testing.assert_array_equal(_nearest_in_window(ref, pos, centre, half), expected)


def _numpy_loops(p, gap, min_size):
    """count_loops' scan in the vectorised numpy form the compiled one replaced."""
    a, b = p[:-1], p[1:]
    loops, i = 0, 0
    while i < len(a) - gap:
        j = np.arange(i + gap, len(a))
        d1, d2 = b[i] - a[i], b[j] - a[j]
        den = d1[0] * d2[:, 1] - d1[1] * d2[:, 0]
        off = a[j] - a[i]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = (off[:, 0] * d2[:, 1] - off[:, 1] * d2[:, 0]) / den
            v = (off[:, 0] * d1[1] - off[:, 1] * d1[0]) / den
        hit = (den != 0) & (u >= 0) & (u < 1) & (v >= 0) & (v < 1)
        big = [k for k in j[hit] if np.hypot(*np.ptp(p[i:k + 1], axis=0)) >= min_size]
        if big:
            loops += 1
            i = int(big[0]) + 1
        else:
            i += 1
    return loops


def test_the_compiled_loop_scan_equals_the_numpy_one():
    """Random walks (many crossings, of every size) and curls, on a grid so that
    parallel and collinear segments (den = 0) and crossings at segment ends occur."""
    from flatfloor.system.metrics import _crossing_loops

    rng = np.random.default_rng(5)
    counts = []
    for trial in range(12):
        steps = rng.normal(0.0, 0.01, (400, 2))
        if trial % 3 == 0:
            steps = np.round(steps, 2)  # a grid: den = 0 and end-point crossings
        p = np.cumsum(steps, axis=0)
        if trial % 4 == 1:
            p[rng.integers(0, 400)] = np.nan  # NaN in the box, as numpy.ptp keeps it
        for gap, size in ((3, 0.0), (10, 0.02), (20, 0.05)):
            want = _numpy_loops(p, gap, size)
            assert _crossing_loops(p, gap, size) == want
            counts.append(want)
    assert max(counts) > 5  # the cases do cross


def test_the_compiled_backtrack_episodes_equal_the_python_loop():
    from flatfloor.system.metrics import _backtrack_episodes

    def python(along, threshold):
        loops, depth_sum, reached, depth, inside = 0, 0.0, -np.inf, 0.0, False
        for s in along:
            reached = max(reached, s)
            behind = reached - s
            if not inside and behind > threshold:
                inside, depth, loops = True, behind, loops + 1
            elif inside:
                depth = max(depth, behind)
                if behind < 0.5 * threshold:
                    inside = False
                    depth_sum += depth
        if inside:
            depth_sum += depth
        return loops, depth_sum

    rng = np.random.default_rng(6)
    episodes = 0
    for trial in range(20):
        along = np.cumsum(rng.normal(0.002, 0.01, 2000))
        if trial % 2:
            along = along[:rng.integers(1, 2000)]  # ending inside an episode too
        want = python(along, 0.02)
        assert _backtrack_episodes(along, 0.02) == want
        episodes += want[0]
    assert episodes > 20

"""The tracker's components: modulator, allocators, Kalman filter, TVLQR, registry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flatfloor import ConfigError, Platform, PluginError
from flatfloor.control import ClipAllocator, NNLSAllocator, PairAllocator, SigmaDeltaModulator, TVLQRController
from flatfloor.control.allocation import find_counter_facing_pairs
from flatfloor.core.interfaces import BuildContext
from flatfloor.core.messages import Estimate, Measurement
from flatfloor.core.trajectory import Trajectory
from flatfloor.estimation import KalmanObserver, MeasurementObserver
from flatfloor.model.floor import Floor
from flatfloor.sim.plant import Plant
from flatfloor.sim.sensors import SensorConfig, Sensors
from flatfloor.system.executor import run_closed_loop
from flatfloor.system.log import SeriesLog
from flatfloor.system.open_loop import DEMO_SCHEDULE, simulate_schedule
from flatfloor.system.registry import build_component
from flatfloor.system.schedule import Schedule, check_block_rate
from flatfloor.system.ticks import predict_intervals

P = Platform.default()
CTX = BuildContext(P, SensorConfig(), 1e-3, Floor.flat())


def _estimate(x=None, d=None):
    return Estimate(0.0, np.zeros(7) if x is None else np.asarray(x, float), np.eye(7), np.zeros(3) if d is None else d)


# ---------------------------------------------------------------------- modulator
def _modulate(mod, u, seconds):
    steps = int(round(seconds * mod.rate_hz))
    return np.array([mod.modulate(k / mod.rate_hz, u).valves for k in range(steps)])


@pytest.mark.parametrize("rate", [10.0, 50.0])
@pytest.mark.parametrize("force", [0.3, 2.5, 7.0])
def test_sigma_delta_mean_force_follows_the_command(rate, force):
    mod = SigmaDeltaModulator(CTX, rate_hz=rate)
    u = np.zeros(9)
    u[3] = force
    on = _modulate(mod, u, 100.0)
    delivered = on[:, 2].mean() * 10.0
    # The accumulator bounds the impulse error by one pulse: over 100 s, < 0.01 N.
    assert delivered == pytest.approx(force, abs=0.015)
    assert not on[:, [0, 1, 3, 4, 5, 6, 7]].any()


def _runs(column):
    """Lengths of the on and off runs of a boolean series."""
    edges = np.flatnonzero(np.diff(column.astype(int))) + 1
    pieces = np.split(column, edges)
    return [len(p) for p in pieces if p[0]], [len(p) for p in pieces[1:-1] if not p[0]]


@pytest.mark.parametrize("pairs", [False, True])
def test_sigma_delta_honours_the_valve_dwell_times(pairs):
    mod = SigmaDeltaModulator(CTX, rate_hz=50.0, pairs=pairs)
    rng = np.random.default_rng(0)
    rows = []
    for k in range(5000):
        u = np.concatenate([[0.0], rng.uniform(0, 10, 8) * (rng.random(8) < 0.3)])
        rows.append(mod.modulate(k / 50, u).valves)
    on = np.array(rows)
    for i in range(8):
        on_runs, off_runs = _runs(on[:, i])
        assert min(on_runs) >= 5  # 0.1 s at 50 Hz
        assert min(off_runs) >= 10  # 0.2 s
    if pairs:
        for i, j in find_counter_facing_pairs(P):
            assert not np.any(on[:, i] & on[:, j])


def test_pair_modulation_cancels_zero_mean_noise():
    """Noise on a pair's signed command fires a per-thruster modulator but mostly cancels
    in a signed pair accumulator."""
    rng = np.random.default_rng(1)
    noise = rng.normal(0.0, 1.5, size=(3000, 8))
    counts = {}
    for pairs in (False, True):
        mod = SigmaDeltaModulator(CTX, rate_hz=50.0, pairs=pairs)
        on = []
        for k in range(3000):
            s = noise[k, ::2]  # one signed demand per pair
            f = np.zeros(8)
            f[0::2] = np.maximum(s, 0)
            f[1::2] = np.maximum(-s, 0)
            on.append(mod.modulate(k / 50, np.concatenate([[0.0], f])).valves)
        on = np.array(on)
        counts[pairs] = int(np.sum(np.diff(on.astype(int), axis=0) == 1))
    assert counts[True] < 0.5 * counts[False]


def _wrench_modulator(**options):
    from flatfloor.control.wrench_sigma_delta import WrenchSigmaDeltaModulator

    return WrenchSigmaDeltaModulator(CTX, **options)


@pytest.mark.parametrize("force", [(0.4, 0.0), (0.3, -0.8), (-2.0, 1.0)])
def test_wrench_sigma_delta_delivers_the_commanded_body_force(force):
    """The thrust command for a pure body force (from the pair allocator) is delivered
    on average, with the wheel taking the torque of lone pulses."""
    mod = _wrench_modulator(rate_hz=50.0)
    alloc = PairAllocator(CTX)
    u = alloc.allocate(np.concatenate([[0.0], np.linalg.pinv(P.wrench_matrix[:2, 1:]) @ np.array(force)]), _estimate())
    w = P.wrench_matrix
    delivered = np.zeros(3)
    seconds = 100.0
    for k in range(int(seconds * 50)):
        cmd = mod.modulate(k / 50, u)
        delivered += w @ np.concatenate([[cmd.tau], P.thrust * cmd.valves]) / 50
    np.testing.assert_allclose(delivered[:2] / seconds, force, atol=0.02)
    assert abs(delivered[2] / seconds) < 0.01  # no net torque: the wheel cleaned up


def test_wrench_sigma_delta_honours_dwell_times_and_fires_single_thrusters():
    mod = _wrench_modulator(rate_hz=50.0)
    u = np.zeros(9)
    u[4], u[7] = 0.25, 0.25  # T3 + T6: 0.5 N along +x, no torque
    rows = [mod.modulate(k / 50, u).valves for k in range(5000)]
    on = np.array(rows)
    for i in range(8):
        on_runs, off_runs = _runs(on[:, i])
        assert not on_runs or min(on_runs) >= 5
        assert not off_runs or min(off_runs) >= 10
    starts = np.diff(on.astype(int), axis=0) == 1
    # A pure force comes mostly as lone pulses (the wheel absorbs their torque): a
    # per-thruster modulator would open T3 and T6 together every time.
    assert np.sum(starts.sum(axis=1) > 1) < 0.5 * np.sum(starts.sum(axis=1) == 1)
    assert on[:, [3, 6]].mean() * 10 == pytest.approx(0.5 / 2, abs=0.01)


def test_wheel_torque_passes_through_within_its_limit():
    mod = SigmaDeltaModulator(CTX, rate_hz=10.0)
    assert mod.modulate(0.0, np.concatenate([[0.7], np.zeros(8)])).tau == pytest.approx(0.7)
    assert mod.modulate(0.1, np.concatenate([[-9.0], np.zeros(8)])).tau == pytest.approx(-1.44)


# ---------------------------------------------------------------------- allocators
def test_pair_allocator_keeps_the_body_wrench_with_pushing_thrusters():
    alloc = PairAllocator(CTX)
    rng = np.random.default_rng(2)
    w = P.wrench_matrix
    for _ in range(50):
        u = np.concatenate([[rng.uniform(-1, 1)], rng.normal(0, 2.0, 8)])  # negative thrusts too
        out = alloc.allocate(u, _estimate())
        assert np.all(out[1:] >= 0) and np.all(out[1:] <= 10.0)
        np.testing.assert_allclose(w @ out, w @ u, atol=1e-9)
        for i, j in find_counter_facing_pairs(P):
            assert min(out[1 + i], out[1 + j]) == 0.0


def test_pair_allocator_hands_torque_to_thrusters_when_the_wheel_is_saturated():
    alloc = PairAllocator(CTX)
    u = np.concatenate([[1.0], np.zeros(8)])
    x = np.zeros(7)
    x[6] = 0.95 * P.wheel.max_speed
    out = alloc.allocate(u, _estimate(x))
    assert out[0] == 0.0
    np.testing.assert_allclose(P.wrench_matrix @ out, P.wrench_matrix @ u, atol=1e-9)


def test_nnls_allocator_works_for_any_layout_and_clip_just_clips():
    u = np.concatenate([[0.2], [3.0, -1.0, 0.0, 2.0, -4.0, 0.5, 0.0, 1.0]])
    out = NNLSAllocator(CTX).allocate(u, _estimate())
    assert np.all(out[1:] >= 0)
    np.testing.assert_allclose(P.wrench_matrix @ out, P.wrench_matrix @ u, atol=1e-8)
    clipped = ClipAllocator(CTX).allocate(u, _estimate())
    np.testing.assert_allclose(clipped, np.clip(u, P.u_min, P.u_max))


def test_pair_allocator_refuses_a_layout_without_pairs():
    data = P.to_dict()
    data["thrusters"] = data["thrusters"][::2]  # one of each pair
    ctx = BuildContext(Platform.from_dict(data), SensorConfig())
    with pytest.raises(ConfigError, match="use allocator 'auto'"):
        PairAllocator(ctx)


# ---------------------------------------------------------------------- Kalman filter
def _filter_demo(observer_name, **options):
    plant = Plant(P, Floor.default())
    rng = np.random.default_rng(5)
    sensors = Sensors(SensorConfig(), rng)
    run = simulate_schedule(plant, sensors, np.array([0, 1.0, 0, 0, 0, 0, 0]), 20.0, DEMO_SCHEDULE)
    obs = build_component("observer", {"name": observer_name, **options}, CTX)
    s = run.series
    est = [obs.reset(Measurement(s["t"][0], s["y_meas"][0])).x]
    for k in range(1, len(s["t"])):
        command = type("C", (), {"valves": s["valves"][k - 1], "tau": float(s["tau"][k - 1])})()
        obs.predict(s["t"][k] - s["t"][k - 1], command)
        est.append(obs.update(Measurement(s["t"][k], s["y_meas"][k])).x)
    return s, np.array(est), obs


def test_kalman_filter_beats_the_raw_measurement():
    s, est, _ = _filter_demo("kalman")
    late = slice(200, None)  # after 2 s
    err_kf = est[late] - s["x_true"][late]
    err_raw = s["y_meas"][late] - s["x_true"][late]
    rms = lambda e: np.sqrt(np.mean(e**2, axis=0))  # noqa: E731
    kf, raw = rms(err_kf), rms(err_raw)
    assert kf[0] < 0.7 * raw[0] and kf[1] < 0.7 * raw[1]  # position
    assert kf[3] < 0.5 * raw[3] and kf[4] < 0.5 * raw[4]  # velocity
    assert kf[2] < raw[2]


def test_kalman_filter_estimates_the_floor_push():
    s, _, obs = _filter_demo("kalman", estimate_disturbance=True)
    # Compare the estimate with the floor's push over the last 10 s of drift.
    mask = s["t"] > 10.0
    true = s["floor_wrench"][mask, :2].mean(axis=0)
    assert np.hypot(*true) > 0.1  # there is a push to find
    d = obs._estimate().disturbance[:2]
    assert np.hypot(*(d - s["floor_wrench"][-1, :2])) < 0.35 * np.hypot(*s["floor_wrench"][-1, :2]) + 0.05


def test_kalman_filter_handles_angles_across_pi():
    obs = KalmanObserver(CTX)
    obs.reset(Measurement(0.0, np.array([0, 0, math.pi - 0.01, 0, 0, 0, 0])))
    est = obs.update(Measurement(0.01, np.array([0, 0, -math.pi + 0.01, 0, 0, 0, 0])))
    # The innovation is +0.02 rad, not -2 pi + 0.02: the estimate moves a little, forward.
    assert math.pi - 0.01 < est.x[2] < math.pi + 0.01


def test_raw_observer_passes_the_measurement():
    obs = MeasurementObserver(CTX)
    y = np.arange(7.0)
    assert np.array_equal(obs.update(Measurement(1.0, y)).x, y)


# ---------------------------------------------------------------------- TVLQR
def _line_trajectory():
    t = np.linspace(0.0, 20.0, 41)
    s = t / 20.0
    x = np.zeros((41, 7))
    x[:, 0] = 0.5 * (3 * s**2 - 2 * s**3)
    x[:, 3] = 0.5 * (6 * s - 6 * s**2) / 20.0
    acc = 0.5 * (6 - 12 * s) / 400.0
    u = np.zeros((41, 9))
    u[:, 4] = np.maximum(acc, 0) * P.mass / 2  # T3 (+x) and T6 (+x)
    u[:, 7] = np.maximum(acc, 0) * P.mass / 2
    u[:, 3] = np.maximum(-acc, 0) * P.mass / 2  # T2 (-x) and T7 (-x)
    u[:, 8] = np.maximum(-acc, 0) * P.mass / 2
    return Trajectory.from_knots(t, x, u, P.dynamics)


def test_tvlqr_closed_loop_is_stable_along_the_plan():
    traj = _line_trajectory()
    ctrl = TVLQRController(CTX, rate_hz=10.0, Q=[100, 100, 100, 10, 10, 10, 0.01], R=1.0)
    ctrl.reset(traj)
    from flatfloor.control.tvlqr import discretize_zoh

    # Discrete closed-loop transition along the whole plan: it must contract.
    phi = np.eye(7)
    times = traj.t0 + np.arange(len(ctrl.gains)) * 0.1
    for k, t in enumerate(times[:-1]):
        a, b = P.jacobians(*traj.sample(t))
        ad, bd = discretize_zoh(a, b, 0.1)
        phi = (ad - bd @ ctrl.gains[k]) @ phi
    assert np.max(np.abs(np.linalg.eigvals(phi))) < 0.5


def test_tvlqr_tracks_from_an_offset_with_continuous_thrust():
    traj = _line_trajectory()
    ctrl = TVLQRController(CTX, rate_hz=10.0, Q=[100, 100, 100, 10, 10, 10, 0.01], R=1.0)
    ctrl.reset(traj)
    alloc = PairAllocator(CTX)
    x = traj.state_at(0.0) + np.array([0.05, -0.03, 0.05, 0, 0, 0, 0])
    start_error = np.hypot(0.05, -0.03)
    for k in range(200):
        t = 0.1 * k
        u = alloc.allocate(ctrl.command(t, _estimate(x)), _estimate(x))
        for _ in range(10):  # RK4 at 10 ms
            f = lambda z, u=u: P.dynamics(z, u)  # noqa: E731
            k1 = f(x); k2 = f(x + 0.005 * k1); k3 = f(x + 0.005 * k2); k4 = f(x + 0.01 * k3)  # noqa: E702
            x = x + 0.01 / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    err = x - traj.state_at(20.0)
    assert np.hypot(err[0], err[1]) < 0.03 * start_error  # 5.8 cm -> under 2 mm in 20 s
    assert abs(err[2]) < 0.03 * 0.05


def test_tvlqr_cancels_an_estimated_disturbance():
    traj = _line_trajectory()
    ctrl = TVLQRController(CTX, rate_hz=10.0, disturbance_feedforward=True, feedforward=False)
    ctrl.reset(traj)
    d = np.array([0.4, -0.2, 0.05])
    x = traj.state_at(0.0)
    u = ctrl.command(0.0, _estimate(x, d))
    xdot = P.dynamics(x, u, d)
    np.testing.assert_allclose(xdot[3:6], 0.0, atol=1e-12)


def test_bad_component_options_are_refused_by_name():
    with pytest.raises(ConfigError, match=r"controller: unknown option\(s\) \['gain'\]"):
        TVLQRController(CTX, gain=3)
    with pytest.raises(ConfigError, match="controller.Q: must list 7"):
        TVLQRController(CTX, Q=[1, 2], R=1.0)
    with pytest.raises(ConfigError, match="modulator.pair_threshold must be in"):
        SigmaDeltaModulator(CTX, pairs=True, pair_threshold=0.2)


# ---------------------------------------------------------------------- registry
class CountingModulator:
    """A user's plug-in: bang-bang on the first thruster, for the registry tests."""

    def __init__(self, context, threshold=1.0):
        self.rate_hz = 10.0
        self.threshold = threshold
        self.n = context.platform.n_thrusters

    def reset(self):
        pass

    def modulate(self, t, u):
        from flatfloor.core.messages import ValveCommand

        return ValveCommand(np.asarray(u[1:]) > self.threshold, 0.0)


def test_a_users_component_plugs_in_by_dotted_path():
    mod = build_component("modulator", {"name": "tests.test_control:CountingModulator", "threshold": 2.0}, CTX)
    assert isinstance(mod, CountingModulator) and mod.threshold == 2.0


def test_registry_errors_name_the_fix():
    with pytest.raises(PluginError, match=r"observer 'kalmann' is unknown: use a built-in \['kalman', 'raw'\]"):
        build_component("observer", {"name": "kalmann"}, CTX)
    with pytest.raises(PluginError, match="cannot import module 'no_such_pkg.filters' .No module named 'no_such_pkg'.; is it installed"):
        build_component("observer", {"name": "no_such_pkg.filters:F"}, CTX)
    with pytest.raises(PluginError, match="needs a 'name'"):
        build_component("controller", {"rate_hz": 5}, CTX)
    with pytest.raises(PluginError, match=r"lacks method\(s\) \['predict', 'update'\]"):
        build_component("observer", {"name": "tests.test_control:CountingModulator"}, CTX)


# ---------------------------------------------------------------------- the loop
MULTI = Schedule.for_rates(1e-3, 125.0, 25.0, 50.0, 20.0)
"""Mocap every 8 ticks, controller every 40, modulator every 20, over 20 s."""


def test_schedule_comes_from_the_config_and_names_what_is_missing_or_wrong():
    config = {"plant": {"dt": 1e-3}, "sensors": {"rate_hz": 125}, "controller": {"rate_hz": 25},
              "modulator": {"rate_hz": 50}}
    assert Schedule.from_config(config, 20.0) == MULTI
    assert Schedule.from_dict(MULTI.to_dict()) == MULTI
    assert MULTI.to_dict()["controller"] == {"rate_hz": 25.0, "period_ticks": 40}
    with pytest.raises(ConfigError, match=r"no modulator\.rate_hz; set it"):
        Schedule.from_config({**config, "modulator": {"name": "sigma_delta"}}, 1.0)
    with pytest.raises(ConfigError, match=r"controller\.rate_hz = 300 Hz does not divide the plant rate 1000 Hz"):
        Schedule.from_config({**config, "controller": {"rate_hz": 300}}, 1.0)
    with pytest.raises(ConfigError, match=r"sensors\.rate_hz must be a positive number"):
        Schedule.from_config({**config, "sensors": {"rate_hz": "fast"}}, 1.0)
    with pytest.raises(ConfigError, match=r"plant\.dt must be a positive number"):
        Schedule.from_config({**config, "plant": {"dt": 0}}, 1.0)


def _stepped_events(schedule):
    """The event ticks by :meth:`Schedule.next_tick`, with their flags and gaps."""
    out, tick = [], 0
    while True:
        nxt = schedule.next_tick(tick) if tick < schedule.n_total else tick
        out.append((tick, schedule.measures(tick), schedule.controls(tick), schedule.modulates(tick), nxt - tick))
        if tick == schedule.n_total:
            return out
        tick = nxt


@pytest.mark.parametrize("periods", [(8, 40, 20), (10, 20, 20), (3, 4, 7), (1, 1, 1), (997, 991, 983)])
@pytest.mark.parametrize("n_total", [0, 1, 39, 40, 41, 1003, 20_000])
def test_the_tabulated_event_cycle_gives_the_ticks_of_stepping_event_by_event(periods, n_total):
    # the executor's hot loop iterates Schedule.events(); it must be the schedule itself,
    # also for a run that ends inside a cycle and for a cycle too long to tabulate
    schedule = Schedule(1e-3, *periods, n_total)
    assert list(schedule.events()) == _stepped_events(schedule)


def test_the_observer_predicts_between_event_ticks_with_the_command_applied_there():
    # event ticks 16, 20 (modulator), 24, 32 (mocap), 40 (all): each stretch with the
    # command of the latest modulator tick at its start
    assert predict_intervals(MULTI, 16, 40) == [(4, 0), (4, 20), (8, 20), (8, 20)]
    assert predict_intervals(MULTI, 40, 40) == []


def test_a_control_fills_the_rows_up_to_the_next_controller_tick():
    log = SeriesLog(MULTI, P.n_thrusters, P.nu)
    log.put_control(40, np.ones(P.nu))
    log.put_control(40, np.full(P.nu, 2.0))  # a repeated tick: the first message wins
    log.put_control(44, np.full(P.nu, 3.0))  # not a controller tick
    filled = ~np.isnan(log.u_cmd[:, 0])
    assert np.flatnonzero(filled).tolist() == [5, 6, 7, 8, 9]  # ticks 40, 48, ..., 72
    assert np.all(log.u_cmd[filled] == 1.0)
    log.put_estimate(44, np.ones(7), np.zeros(3))  # not a mocap tick: no row
    log.put_estimate(48, np.ones(7), np.zeros(3))
    assert np.flatnonzero(~np.isnan(log.x_est[:, 0])).tolist() == [6]


def _tracker():
    traj = _line_trajectory()
    ctrl = TVLQRController(CTX, rate_hz=25.0, Q=[100, 100, 100, 10, 10, 10, 0.01], R=1.0)
    ctrl.reset(traj)
    mod = SigmaDeltaModulator(CTX, rate_hz=50.0)
    obs = build_component("observer", {"name": "kalman"}, CTX)
    sensors = Sensors(SensorConfig(rate_hz=125.0), np.random.default_rng(2))
    return Plant(P, Floor.flat()), sensors, obs, ctrl, mod, traj


def test_multi_rate_loop_holds_each_block_output_until_its_next_tick():
    run = run_closed_loop(*_tracker(), MULTI)
    s = run.series
    ticks_ = np.rint(s["t"] / 1e-3).astype(int)
    assert len(ticks_) == MULTI.n_samples and np.array_equal(ticks_, np.arange(0, 20001, 8))
    for period, key in ((40, "u_cmd"), (20, "valves")):
        held = ticks_ // period
        for k in np.unique(held)[:100]:
            rows = s[key][held == k]
            assert np.all(rows == rows[0]), (key, k)
    assert np.any(s["valves"][1:] != s["valves"][:-1])  # the modulator did switch
    assert np.abs(s["x_true"][-1, 0] - 0.5) < 0.02  # and the line was tracked
    assert not run.stopped and run.duration_s == pytest.approx(20.0)


def test_a_stop_check_ends_the_run_at_the_row_it_saw():
    seen = []

    def stop(log, row):
        seen.append(row)
        return log.t[row] >= 1.0

    run = run_closed_loop(*_tracker(), MULTI, stop=stop)
    assert run.stopped and seen == list(range(126))  # 1.0 s = tick 1000 = row 125
    assert len(run.series["t"]) == 126 and run.duration_s == pytest.approx(1.0)


@pytest.mark.parametrize("stop_at", [None, 1.0])
def test_the_rows_callback_sees_every_row_once_final_and_is_told_when_the_run_ends(stop_at):
    """on_rows (what the output worker streams the bag from): counts never go back, the
    last call says done with every logged row, and the rows it was shown then are the
    run's series (a stopped run too)."""
    calls, shown = [], []

    def on_rows(log, n, done):
        lo = calls[-1][0] if calls else 0
        calls.append((n, done))
        shown.append(log.rows(lo, n))

    stop = None if stop_at is None else (lambda log, row: log.t[row] >= stop_at)
    run = run_closed_loop(*_tracker(), MULTI, stop=stop, on_rows=on_rows)
    counts = [n for n, _ in calls]
    assert counts == sorted(counts) and len(calls) > 10
    assert [done for _, done in calls] == [False] * (len(calls) - 1) + [True]
    assert counts[-1] == len(run.series["t"])
    for key in ("t", "x_true", "y_meas", "x_est", "u_cmd", "valves", "tau", "floor_wrench"):
        assert np.array_equal(np.concatenate([block[key] for block in shown]), run.series[key], equal_nan=True), key


def test_a_component_running_at_another_rate_than_scheduled_is_refused():
    ctrl = TVLQRController(CTX, rate_hz=10.0)
    with pytest.raises(ConfigError, match=r"controller TVLQRController runs at rate_hz = 10 Hz but the config "
                                          r"schedules it at controller\.rate_hz = 25 Hz"):
        check_block_rate(MULTI, "controller", ctrl)
    check_block_rate(MULTI, "modulator", SigmaDeltaModulator(CTX, rate_hz=50.0))

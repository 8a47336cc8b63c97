"""Thruster faults: config, the plant's faulty valves, detection and isolation, the
tracker's reconfiguration, safe stop, metrics and events."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import yaml

from flatfloor import ConfigError
from flatfloor.cli import main
from flatfloor.control.allocation import BoundedAllocator, NNLSAllocator, PairAllocator, counter_duty
from flatfloor.control.wrench_sigma_delta import WrenchSigmaDeltaModulator
from flatfloor.core.interfaces import BuildContext
from flatfloor.core.messages import Estimate, FaultDetection, Measurement, ThrusterHealth, ValveCommand
from flatfloor.estimation.fault_detector import FaultDetector
from flatfloor.experiments import resolve_config, run_experiment
from flatfloor.io.runfolder import read_run
from flatfloor.model.floor import Floor
from flatfloor.model.platform import Platform
from flatfloor.sim.faults import FaultSchedule, parse_fault_flag, parse_faults
from flatfloor.sim.plant import Plant
from flatfloor.sim.sensors import SensorConfig, Sensors
from flatfloor.sim.streams import RandomStreams
from flatfloor.system.fault_response import FaultResponse
from flatfloor.system.registry import validate_section

PLATFORM = Platform.default()
NAMES = [t.name for t in PLATFORM.thrusters]
SHORT = {
    "scenario": "short-line",
    "waypoints": [{"t": 0.0, "x": 0.5, "y": 1.5}, {"t": 8.0, "x": 0.7, "y": 1.6}, {"t": 16.0, "x": 0.9, "y": 1.5}],
}


# --------------------------------------------------------------------------- config


@pytest.mark.parametrize("faults, message", [
    ([{"t": 1.0, "thruster": "T9", "mode": "stuck_open"}],
     r"faults\[0\]\.thruster: 'T9' is not a thruster of the platform; its thrusters are \['T0', 'T1'"),
    ([{"t": 1.0, "thruster": "T2", "mode": "broken"}], r"faults\[0\]\.mode: must be one of \['stuck_closed'"),
    ([{"t": 1.0, "thruster": "T2", "mode": "weak"}], r"faults\[0\]\.scale: a weak thruster needs its thrust factor"),
    ([{"t": 1.0, "thruster": "T2", "mode": "weak", "scale": 1.5}], r"faults\[0\]\.scale"),
    ([{"t": 1.0, "thruster": "T2", "mode": "stuck_closed", "scale": 0.5}], "only a 'weak' fault takes a scale"),
    ([{"t": -1.0, "thruster": "T2", "mode": "stuck_closed"}], r"faults\[0\]\.t: must be a time >= 0"),
    ([{"t": 1.0, "thruster": "T2", "mode": "stuck_closed", "when": 3}], r"unknown key\(s\) \['when'\]"),
    ([{"thruster": "T2", "mode": "stuck_closed"}], r"faults\[0\]: missing \['t'\]"),
    ("T2", "faults: must be a list"),
])
def test_bad_faults_are_refused_by_field(faults, message):
    with pytest.raises(ConfigError, match=message):
        resolve_config(dict(SHORT), overrides={"faults": faults})


def test_faults_resolve_sorted_and_from_the_flag():
    config = resolve_config(dict(SHORT), overrides={"faults": [parse_fault_flag("9:T1:weak:0.5"),
                                                               parse_fault_flag("3:T2:stuck_open")]})
    assert config["faults"] == [{"t": 3.0, "thruster": "T2", "mode": "stuck_open"},
                                {"t": 9.0, "thruster": "T1", "mode": "weak", "scale": 0.5}]
    with pytest.raises(ConfigError, match="expected TIME:THRUSTER:MODE"):
        parse_fault_flag("T2:stuck_open")
    with pytest.raises(ConfigError, match="must be numbers"):
        parse_fault_flag("soon:T2:stuck_open")
    with pytest.raises(ConfigError, match=r"detector.rate_hz = 30 Hz must divide sensors.rate_hz"):
        resolve_config(dict(SHORT), overrides={"detector": {"name": "residual", "rate_hz": 30}})
    with pytest.raises(ConfigError, match="closed_below < weak_below"):
        resolve_config(dict(SHORT), overrides={"detector": {"name": "residual", "closed_below": 0.9}})


# --------------------------------------------------------------------------- plant


def _plant(faults, backend=Plant, platform=PLATFORM):
    schedule = FaultSchedule(parse_faults(faults, platform), platform, 1e-3)
    plant = backend(platform, Floor.flat(), faults=schedule)
    plant.reset(np.array([1.0, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0]))
    return plant


def test_the_plant_forces_and_scales_faulty_valves_from_their_tick():
    closed = np.zeros(8, dtype=bool)
    # T1 stuck open at 0.05 s: 0.35 s of 10 N, in the middle of one advance call.
    plant = _plant([{"t": 0.05, "thruster": "T1", "mode": "stuck_open"}])
    plant.advance(closed, 0.0, 400)
    assert plant.stats.impulse == pytest.approx(10.0 * 0.35, rel=1e-9)
    x = plant.state  # T1 at (0.35, 0) pushes -y: a torque of -3.5 N m on the stack
    assert PLATFORM.inertia * x[5] + PLATFORM.wheel.inertia * x[6] == pytest.approx(-3.5 * 0.35, rel=1e-9)
    # T0 stuck closed: commanded open, gives nothing; T3 weak at half thrust.
    plant = _plant([{"t": 0.0, "thruster": "T0", "mode": "stuck_closed"},
                    {"t": 0.0, "thruster": "T3", "mode": "weak", "scale": 0.5}])
    cmd = np.zeros(8, dtype=bool)
    cmd[[0, 3]] = True
    plant.advance(cmd, 0.0, 200)
    assert plant.stats.impulse == pytest.approx(0.5 * 10.0 * 0.2, rel=1e-9)
    assert plant.stats.openings[0] == 0 and plant.stats.openings[3] == 1


def test_both_plants_apply_the_same_faults():
    mujoco_plant = pytest.importorskip("flatfloor.sim.mujoco_plant")
    faults = [{"t": 0.03, "thruster": "T5", "mode": "stuck_open"}, {"t": 0.0, "thruster": "T2", "mode": "weak",
                                                                     "scale": 0.3}]
    a, b = _plant(faults), _plant(faults, mujoco_plant.MujocoPlant)
    cmd = np.zeros(8, dtype=bool)
    cmd[2] = True
    for plant in (a, b):
        plant.advance(cmd, 0.2, 150)
        plant.advance(np.zeros(8, dtype=bool), 0.0, 250)
    assert a.stats.impulse == pytest.approx(b.stats.impulse, rel=1e-12)
    assert np.allclose(a.state, b.state, atol=1e-9)


# --------------------------------------------------------------------------- detector


def _hardware_like(thrust_scale, delay=0.032):
    """The default platform with other thrusts and valves that open ``delay`` s late and
    close 4 ms sooner than that, with a thrust rise and fall: what the detector, told the
    nominal platform, does not know (the command path's latency lumped into the delay)."""
    data = PLATFORM.to_dict()
    for t, k in zip(data["thrusters"], thrust_scale, strict=True):
        t.update(force=t["force"] * k, open_delay=delay, close_delay=delay - 0.004, rise_time=0.005, fall_time=0.01)
    return Platform.from_dict(data)


def _open_loop_detection(faults, seed=0, duration=12.0, true_platform=PLATFORM, **options):
    """Drive the plant (of ``true_platform``) with a seeded pulse pattern (a random
    thruster, or a torque-free pair, every 0.4 s), the detector fed the commands and the
    mocap samples."""
    rng = np.random.default_rng(seed)
    plant = _plant(faults, platform=true_platform)
    sensors = Sensors(SensorConfig(), RandomStreams(seed))
    context = BuildContext(PLATFORM, SensorConfig())
    detector = FaultDetector(context, **options)
    x = plant.state
    detector.reset(sensors.measure(0.0, x))
    found = []
    cmd = np.zeros(8, dtype=bool)
    for k in range(1, int(duration / 0.01) + 1):
        t = k * 0.01
        if k % 40 == 1:
            cmd = np.zeros(8, dtype=bool)
            cmd[rng.choice(8, size=int(rng.integers(1, 3)), replace=False)] = True
        elif k % 40 == 11:
            cmd = np.zeros(8, dtype=bool)
        command = ValveCommand(cmd.copy(), 0.0)
        x = plant.advance(command.valves, 0.0, 10)
        detector.predict(0.01, command)
        meas = sensors.measure(t, x)
        if k % 2 == 0:
            found += detector.update(t, meas, None)
    return found, detector


@pytest.mark.parametrize("fault, mode", [
    ({"t": 3.0, "thruster": "T2", "mode": "stuck_closed"}, "stuck_closed"),
    ({"t": 3.0, "thruster": "T5", "mode": "stuck_open"}, "stuck_open"),
    ({"t": 3.0, "thruster": "T6", "mode": "weak", "scale": 0.5}, "weak"),
])
def test_the_detector_isolates_the_thruster_and_the_mode(fault, mode):
    found, detector = _open_loop_detection([fault], seed=4)
    assert [(d.name, d.mode) for d in found] == [(fault["thruster"], mode)]
    assert fault["t"] <= found[0].t_detected <= fault["t"] + 5.0
    i = NAMES.index(fault["thruster"])
    health = detector.health
    if mode == "weak":
        assert found[0].scale == pytest.approx(0.5, abs=0.12)
        assert health.efficiency[i] == pytest.approx(found[0].scale)
    assert health.stuck_open[i] == (mode == "stuck_open")
    assert health.usable[i] == (mode == "weak")


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_no_false_alarm_on_fault_free_pulses(seed):
    found, _ = _open_loop_detection([], seed=seed, duration=20.0)
    assert found == []


TRUE_SCALE = (0.9, 1.08, 0.8, 1.1, 0.92, 1.0, 1.05, 0.85)


@pytest.mark.parametrize("seed", [0, 1])
def test_no_false_alarm_with_unknown_thrust_errors_and_valve_lags(seed):
    # Thrusts off by up to 20 % and pulses 32 ms late: the detector tracks each
    # thruster's efficiency and declares only a change of it.
    found, detector = _open_loop_detection([], seed=seed, duration=20.0, true_platform=_hardware_like(TRUE_SCALE))
    assert found == []
    efficiency, sigma = detector.efficiency_estimate()
    assert np.all(sigma < 0.08)  # learnt: the prior sigma is 0.1
    assert np.all(np.abs(efficiency - TRUE_SCALE) < 0.08)  # the thrusts are off by up to 20 %


@pytest.mark.parametrize("fault, mode", [
    ({"t": 6.0, "thruster": "T2", "mode": "stuck_closed"}, "stuck_closed"),
    ({"t": 6.0, "thruster": "T5", "mode": "stuck_open"}, "stuck_open"),
    ({"t": 6.0, "thruster": "T6", "mode": "weak", "scale": 0.5}, "weak"),
])
def test_faults_are_found_against_the_tracked_efficiency(fault, mode):
    found, _ = _open_loop_detection([fault], seed=3, duration=14.0, true_platform=_hardware_like(TRUE_SCALE))
    assert [(d.name, d.mode) for d in found] == [(fault["thruster"], mode)]
    assert fault["t"] <= found[0].t_detected <= fault["t"] + 5.0
    if mode == "weak":  # half of a thruster that gave 1.05 of its nominal thrust
        assert found[0].scale == pytest.approx(0.5 * 1.05, abs=0.12)


def test_the_level_test_declares_a_loss_the_filter_took_as_drift():
    # With the likelihood-ratio test out of the way (threshold 1e12) only the level test can
    # declare: T6 at half thrust from 3 s, on hardware-like thrusters the detector does not know.
    fault = {"t": 3.0, "thruster": "T6", "mode": "weak", "scale": 0.5}
    found, detector = _open_loop_detection([fault], seed=3, duration=45.0, true_platform=_hardware_like(TRUE_SCALE),
                                           threshold=1e12)
    assert [(d.name, d.mode) for d in found] == [("T6", "weak")]
    assert 3.0 < found[0].t_detected < 3.0 + 30.0
    assert found[0].scale == pytest.approx(0.5 * 1.05, abs=0.12)  # half of a thruster that gave 1.05
    assert detector.health.efficiency[6] == pytest.approx(found[0].scale)
    found, _ = _open_loop_detection([fault], seed=3, duration=45.0, true_platform=_hardware_like(TRUE_SCALE),
                                    threshold=1e12, level_window_s=0.0)
    assert found == []  # what the level test found, nothing else did


@pytest.mark.parametrize("fell_s_ago, declared", [(2.0, False), (6.0, True)])
def test_the_level_test_leaves_a_fresh_loss_to_the_likelihood_ratio(fell_s_ago, declared):
    # A tracked efficiency that fell from 1.0 to 0.5 within the likelihood ratio's window
    # (window_s = 4 s) is still the ratio's to judge (it sees the change itself: a stuck
    # valve caught mid-transient by the level test was believed weak 0.54, and found dead
    # 30 s later); one that fell before it is the level test's.
    detector = FaultDetector(BuildContext(PLATFORM, SensorConfig()))
    detector.reset(Measurement(0.0, np.array([1.0, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0])))
    t = 40.0
    var = np.full(8, 0.05 ** 2)
    for k in range(31):  # the tracked efficiencies once a second over the last 30 s
        tk = t - 30.0 + k
        e = np.ones(8)
        e[2] = 0.5 if tk >= t - fell_s_ago else 1.0
        detector._history.append((tk, e, var))
    detector._x[6:14] = 0.5 * np.eye(8)[2] + (1 - np.eye(8)[2])
    detector._p[6:14, 6:14] = np.diag(var)
    detector._history.pop()  # the level test appends the value now itself
    found = detector._level_test(t)
    assert [(d.name, d.mode, d.scale) for d in found] == ([("T2", "weak", 0.5)] if declared else [])


@pytest.mark.parametrize("seed", [0, 1, 2, 4])
def test_a_second_fault_soon_after_the_first_is_isolated(seed):
    # T3 sticks closed, then its partner T2 sticks open 0.3 s after T3 is declared: the
    # leak must not hide in the floor-push states, which a declaration used to re-loosen
    # to their prior (then T2 was missed or blamed on T0 on all four seeds).
    true = _hardware_like(TRUE_SCALE)
    first = {"t": 3.0, "thruster": "T3", "mode": "stuck_closed"}
    (found,), _ = _open_loop_detection([first], seed=seed, duration=8.0, true_platform=true)
    second = {"t": round(found.t_detected + 0.3, 2), "thruster": "T2", "mode": "stuck_open"}
    found, detector = _open_loop_detection([first, second], seed=seed, duration=second["t"] + 5.0, true_platform=true)
    assert [(d.name, d.mode) for d in found] == [("T3", "stuck_closed"), ("T2", "stuck_open")]
    assert found[1].t_detected - second["t"] < 1.5
    assert detector.health.stuck_open[2] and detector.health.efficiency[3] == 0.0


@pytest.mark.parametrize("seed, gap", [(0, 0.6), (1, 0.6), (2, 0.45), (4, 0.75)])
def test_a_second_fault_between_onset_slots_leaves_no_false_alarm(seed, gap):
    # T2 sticks open ``gap`` s after T3 is declared, between two onset slots (they restart at the
    # declaration and come every 1 s), so the correction by the chosen slot's signature is off by
    # the fault's effect before it. Without that onset uncertainty in the covariance, seed 0 at
    # 0.6 s declared a false "T6 stuck closed" 3.1 s after T2 stuck, once the platform had turned
    # (the floor push's torque 0.39 N m off at a sigma of 0.04).
    true = _hardware_like(TRUE_SCALE)
    first = {"t": 3.0, "thruster": "T3", "mode": "stuck_closed"}
    (found,), _ = _open_loop_detection([first], seed=seed, duration=8.0, true_platform=true)
    second = {"t": round(found.t_detected + gap, 2), "thruster": "T2", "mode": "stuck_open"}
    found, _ = _open_loop_detection([first, second], seed=seed, duration=second["t"] + 8.0, true_platform=true)
    assert [(d.name, d.mode) for d in found] == [("T3", "stuck_closed"), ("T2", "stuck_open")]
    assert found[1].t_detected - second["t"] < 2.0


@pytest.mark.parametrize("spin, wheel_torque", [(0.0, 0.0), (3.0, 0.0), (0.0, 0.5)])
def test_one_pulse_of_a_stuck_closed_thruster_is_enough(spin, wheel_torque):
    # T2 dead from 1 s, commanded once, for 0.1 s, at 4 s, on hardware-like thrusters the
    # detector does not know: at rest, spinning at 3 rad/s, or with the wheel driven.
    true = _hardware_like(TRUE_SCALE)
    plant = _plant([{"t": 1.0, "thruster": "T2", "mode": "stuck_closed"}], platform=true)
    plant.reset(np.array([1.0, 1.5, 0.0, 0.0, 0.0, spin, 0.0]))
    sensors = Sensors(SensorConfig(), RandomStreams(0))
    detector = FaultDetector(BuildContext(PLATFORM, SensorConfig()))
    x = plant.state
    detector.reset(sensors.measure(0.0, x))
    found = []
    for k in range(1, 601):
        valves = np.zeros(8, dtype=bool)
        valves[2] = 400 <= k - 1 < 410
        command = ValveCommand(valves, wheel_torque if 300 <= k < 500 else 0.0)
        x = plant.advance(command.valves, command.tau, 10)
        detector.predict(0.01, command)
        if k % 2 == 0:
            found += detector.update(k * 0.01, sensors.measure(k * 0.01, x), None)
    assert [(d.name, d.mode) for d in found] == [("T2", "stuck_closed")]
    assert 4.0 < found[0].t_detected < 5.5


def _health_changes(monkeypatch, **options):
    """Run the open-loop pulses on hardware-like thrusters; the detector, and the health it
    believed after each update."""
    seen = []
    update = FaultDetector.update

    def recording(self, t, measurement, estimate=None):
        out = update(self, t, measurement, estimate)
        seen.append(self.health.efficiency)
        return out

    monkeypatch.setattr(FaultDetector, "update", recording)
    found, detector = _open_loop_detection([], seed=0, duration=30.0, true_platform=_hardware_like(TRUE_SCALE),
                                           **options)
    assert found == []
    return detector, seen


def test_online_efficiency_hands_the_tracked_thrusts_on_with_hysteresis(monkeypatch):
    detector, seen = _health_changes(monkeypatch, online_efficiency=True)
    believed = detector.health.efficiency
    assert np.all(np.abs(believed - TRUE_SCALE) < 0.15)  # within the hysteresis and the tracking error
    assert np.abs(believed - TRUE_SCALE).max() > 0.0 and not detector.health.healthy
    changes = [k for k in range(1, len(seen)) if not np.array_equal(seen[k], seen[k - 1])]
    assert 1 <= len(changes) <= 10  # 1500 updates: the tracker is not reconfigured at each
    assert detector.health_revision == len(changes)  # what the loop reconfigures on
    for k in changes:  # each change is one of at least online_min_change
        assert np.abs(seen[k] - seen[k - 1]).max() >= 0.1 - 1e-12
    tracked, _ = detector.efficiency_estimate()
    assert np.abs(tracked - believed).max() < 0.1  # the last hand-on is within the hysteresis
    detector, seen = _health_changes(monkeypatch)  # off (the default): only declarations count
    assert all(np.array_equal(e, np.ones(8)) for e in seen)


@pytest.mark.parametrize("seed", [0, 1])
def test_the_level_test_raises_no_false_alarm_on_unknown_thrusts(seed):
    found, _ = _open_loop_detection([], seed=seed, duration=90.0, true_platform=_hardware_like(TRUE_SCALE))
    assert found == []


def test_the_detector_coasts_over_mocap_dropouts():
    context = BuildContext(PLATFORM, SensorConfig())
    detector = FaultDetector(context)
    y = np.array([1.0, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    detector.reset(Measurement(0.0, y))
    held = y.copy()
    held[5] = 0.5  # a held (stale) angular rate would be a huge momentum residual
    for k in range(1, 200):
        detector.predict(0.02, ValveCommand(np.zeros(8, dtype=bool), 0.0))
        assert detector.update(0.02 * k, Measurement(0.02 * k, held, {"wheel_speed": np.zeros(1)})) == []
    assert detector.statistics()[0].max() == 0.0


# --------------------------------------------------------------------------- reconfiguration


def test_reconfigured_allocator_and_modulator_never_use_a_failed_thruster():
    context = BuildContext(PLATFORM, SensorConfig())
    health = ThrusterHealth(np.array([1, 1, 0, 1, 1, 1, 1, 1.0]), np.eye(8, dtype=bool)[5])
    allocator = PairAllocator(context)
    allocator.set_health(health)
    est = Estimate(0.0, np.zeros(7), np.eye(7), np.zeros(3))
    rng = np.random.default_rng(0)
    modulator = WrenchSigmaDeltaModulator(context, rate_hz=50)
    modulator.set_health(health)
    w = PLATFORM.wrench_matrix[:, 1:]
    for _ in range(50):
        u = np.concatenate([[0.0], rng.uniform(0, 4, 8)])
        out = allocator.allocate(u, est)
        assert out[1 + 2] == 0.0 and out[1 + 5] == PLATFORM.thrust[5]
        # What the usable thrusters give, plus the stuck one, is the wrench asked for (when reachable).
        wanted = w @ u[1:]
        got = w @ out[1:]
        if np.all(out[1:] < PLATFORM.thrust - 1e-9):
            assert np.allclose(got[:2], wanted[:2], atol=1e-3)
        valves = modulator.modulate(0.0, out).valves
        assert not valves[2] and not valves[5]  # dead, and stuck open (commanded closed: it may yet close)


def test_allocators_keep_their_own_method_at_the_believed_thrusts_while_all_are_usable():
    context = BuildContext(PLATFORM, SensorConfig())
    efficiency = np.array([1.0, 0.9, 0.5, 1.1, 1.0, 0.8, 1.0, 0.7])
    health = ThrusterHealth(efficiency, np.zeros(8, dtype=bool))
    est = Estimate(0.0, np.zeros(7), np.eye(7), np.zeros(3))
    w = PLATFORM.wrench_matrix[:, 1:]
    bound = PLATFORM.thrust * efficiency
    rng = np.random.default_rng(1)
    for name in ("pairs", "bounded", "nnls"):
        allocator = {"pairs": PairAllocator, "bounded": BoundedAllocator, "nnls": NNLSAllocator}[name](context)
        allocator.set_health(health)
        assert allocator._faulty is None  # no bounded problem over a subset: every thruster is usable
        for top in (2.0, 12.0):  # a wrench within reach of the weakest, then beyond
            for _ in range(30):
                u = np.concatenate([[0.0], rng.uniform(0, top, 8)])
                out = allocator.allocate(u, est)
                assert np.all(out[1:] <= bound + 1e-9), name  # a weak thruster is asked at most its believed thrust
                if top == 2.0:
                    assert np.allclose(w @ out[1:], w @ u[1:], atol=1e-3), name
        allocator.set_health(ThrusterHealth.nominal(8))
        out = allocator.allocate(np.concatenate([[0.0], np.full(8, 20.0)]), est)
        assert np.all(out[1:] <= PLATFORM.thrust + 1e-9)


def test_the_loop_reconfigures_on_a_health_handed_on_without_a_detection():
    class Detector:
        health = ThrusterHealth.nominal(8)
        health_revision = 0  # how many times the health changed

    class Component:
        def __init__(self):
            self.given = []

        def set_health(self, health):
            self.given.append(health)

    detector, component = Detector(), Component()
    response = FaultResponse(detector, PLATFORM, (component,))
    est = Estimate(0.0, np.zeros(7), np.eye(7), np.zeros(3))
    response.handle([], 1.0, est, None)
    assert component.given == [] and response.reconfigurations == 0  # nominal, as at the start
    detector.health = ThrusterHealth(np.array([1, 1, 0.8, 1, 1, 1, 1, 1.0]), np.zeros(8, dtype=bool))
    detector.health_revision = 1
    response.handle([], 2.0, est, None)
    response.handle([], 3.0, est, None)  # no change since: nothing to do
    assert len(component.given) == 1 and component.given[0].efficiency[2] == 0.8
    assert response.reconfigurations == 1 and response.detections == [] and response.safe_stop is None
    # A detector that does not count its changes reconfigures the tracker on detections only.
    del Detector.health_revision
    plain = Component()
    response = FaultResponse(Detector(), PLATFORM, (plain,))
    response.handle([], 4.0, est, None)
    assert plain.given == []
    found = [FaultDetection(2, "T2", "weak", 5.0, 4.0, 0.8)]
    response.handle(found, 5.0, est, None)
    assert len(plain.given) == 1 and response.detections == found


def test_counter_duty_says_which_stuck_open_thruster_can_be_countered():
    nominal = np.ones(8)
    t2_open = np.eye(8, dtype=bool)[2]
    # T3 faces T2 on the same mount; with it and the others the wrench cancels at half duty.
    assert counter_duty(PLATFORM, ThrusterHealth(nominal, t2_open)) == pytest.approx(0.5, abs=1e-6)
    # With T3 dead too, T6 and the pair T1 + T5 must stay fully open.
    no_t3 = nominal.copy()
    no_t3[3] = 0.0
    assert counter_duty(PLATFORM, ThrusterHealth(no_t3, t2_open)) == pytest.approx(1.0, abs=1e-6)
    assert counter_duty(PLATFORM, ThrusterHealth(nominal, np.zeros(8, dtype=bool))) == 0.0


# --------------------------------------------------------------------------- closed loop


def test_a_stuck_open_thruster_is_detected_and_countered_in_closed_loop(tmp_path):
    config = resolve_config(dict(SHORT), overrides={"faults": [{"t": 6.0, "thruster": "T5", "mode": "stuck_open"}],
                                                    "floor": "flat", "bag": {"enabled": False}})
    result = run_experiment(config, tmp_path / "run", figures=False)
    m = result.metrics
    assert m["status"] == "ok" and m["false_alarms"] == 0 and m["faults_missed"] == []
    (d,) = m["faults_detected"]
    assert (d["thruster"], d["mode"], d["t_fault"]) == ("T5", "stuck_open", 6.0) and d["delay_s"] < 5.0
    assert m["e_xy"] < 0.05
    saved = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert saved["faults_detected"] == m["faults_detected"]
    events = [json.loads(line) for line in (tmp_path / "run" / "events.jsonl").read_text().splitlines()]
    assert [e["kind"] for e in events] == ["fault", "fault_detected"]
    assert events[1]["thruster"] == "T5" and events[1]["t"] == d["t_detected"]


def test_an_uncounterable_stuck_open_thruster_ends_in_a_safe_stop(tmp_path, capsys):
    # A duty limit below the 50 % the ESA layout needs makes T5 uncounterable.
    (tmp_path / "short.yaml").write_text(yaml.safe_dump(SHORT))
    code = main(["run", str(tmp_path / "short.yaml"), "--out", str(tmp_path / "run"), "--fault", "6:T5:stuck_open",
                 "--set", "detector.max_counter_duty=0.3", "--set", "detector.safe_stop_hold_s=5", "--no-figures",
                 "--no-bag", "--floor", "flat"])
    assert code == 5
    err = capsys.readouterr().err
    assert "run safe_stop: safe stop at t = " in err and "stuck-open thruster(s) ['T5']" in err
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    stop = m["safe_stop"]
    assert m["status"] == "safe_stop" and stop["t_end"] - stop["t_start"] == pytest.approx(5.0)
    run = read_run(tmp_path / "run")
    s = run.series
    held = s["t"] >= stop["t_start"]
    drift = np.hypot(s["x_true"][held, 0] - stop["x_start"][0], s["x_true"][held, 1] - stop["x_start"][1])
    assert drift.max() < 0.05  # held within 5 cm
    assert np.abs(s["x_true"][held, 5]).max() < 0.1  # no spin (rad/s)
    assert s["t"][-1] == pytest.approx(stop["t_end"], abs=0.02)


# --------------------------------------------------------------------------- health checks


def _idle_modulator(**options):
    return WrenchSigmaDeltaModulator(BuildContext(PLATFORM, SensorConfig()), rate_hz=50, threshold=0.8,
                                     torque_weight=0.5, **options)


def test_health_checks_fire_each_idle_thruster_with_the_pulse_that_cancels_it():
    modulator = _idle_modulator(health_check_s=2.0)
    w = PLATFORM.wrench_matrix[:, 1:] * PLATFORM.thrust
    rows = np.array([modulator.modulate(k / 50, np.zeros(9)).valves for k in range(500)])  # 10 s, nothing asked
    starts = np.diff(np.vstack([np.zeros(8, dtype=bool), rows]).astype(int), axis=0) == 1
    pairs = {(0, 1), (2, 3), (4, 5), (6, 7)}  # the counter-facing pairs on one mount
    for k in np.flatnonzero(starts.any(axis=1)):
        opened = tuple(np.flatnonzero(starts[k]))
        assert opened in pairs, (k, opened)  # a test pulse and its partner, together
    gap = 0.24  # tests start at least health_check_s / 8 apart (in whole periods): one detection at a time
    for i in range(8):  # each thruster tested within the interval, plus its pulse and the stagger
        t_on = np.flatnonzero(starts[:, i]) / 50
        assert t_on[0] == pytest.approx(2.0 + gap * (i // 2), abs=1e-9) and np.all(np.diff(t_on) <= 2.0 + 4 * gap)
    t_test = np.flatnonzero(starts.any(axis=1)) / 50
    assert np.all(np.diff(t_test) >= gap - 1e-9)
    assert np.allclose(w @ rows.sum(axis=0), 0.0) and np.allclose(modulator.owed, 0.0)  # no net wrench
    assert not _idle_modulator().modulate(0.0, np.zeros(9)).valves.any()
    assert not any(_idle_modulator().modulate(k / 50, np.zeros(9)).valves.any() for k in range(500))


def test_health_checks_skip_failed_thrusters_and_use_the_test_pulse_length():
    modulator = _idle_modulator(health_check_s=1.0, health_check_pulse_s=0.2)
    modulator.set_health(ThrusterHealth(np.array([1, 1, 0, 1, 1, 1, 1, 1.0]), np.eye(8, dtype=bool)[5]))
    rows = np.array([modulator.modulate(k / 50, np.zeros(9)).valves for k in range(300)])
    assert not rows[:, 2].any() and not rows[:, 5].any()  # dead, stuck open: never tested
    first = np.flatnonzero(rows[:, 0])
    assert first[0] == 50 and np.array_equal(first[:10], np.arange(50, 60))  # T0's test: 0.2 s open


BAD_HEALTH_CHECKS = [
    ({"health_check_s": -1.0}, r"^modulator\.health_check_s must be zero \(no health checks\) or positive \(s\), "
                               r"got -1\.0$"),
    ({"health_check_s": float("nan")}, r"^modulator\.health_check_s must be zero \(no health checks\) or positive"),
    ({"health_check_s": 4.0, "health_check_pulse_s": -0.1}, r"^modulator\.health_check_pulse_s must be a positive time"),
    ({"health_check_s": 1.0, "health_check_pulse_s": 2.0},
     r"^modulator\.health_check_s \(1 s\) must exceed the test pulse \(modulator\.health_check_pulse_s = 2 s\); "
     r"raise it or shorten the pulse$"),
    ({"health_check_s": 4.0, "health_check_pulse_s": 0.05},
     r"^modulator\.health_check_pulse_s must be at least the valves' minimum on-time \(0\.1 s\), got 0\.05; "
     r"leave it out for that minimum$"),
    ({"health_check_s": 0.2}, r"^modulator\.health_check_s \(0\.2 s\) must exceed a test pulse and the valves' "
                              r"minimum off-time \(0\.\d+ s\); raise it$"),
]


@pytest.mark.parametrize("options, message", [
    *BAD_HEALTH_CHECKS,
    ({"health_check_s": "4"}, r"^modulator\.health_check_s must be zero \(no health checks\) or positive"),
    ({"health_check_s": True}, r"^modulator\.health_check_s must be zero"),
])
def test_bad_health_check_options_are_refused_by_field(options, message):
    with pytest.raises(ConfigError, match=message):
        _idle_modulator(**options)


@pytest.mark.parametrize("options, message", BAD_HEALTH_CHECKS)
def test_config_resolution_and_check_refuse_bad_health_checks_without_building(options, message, monkeypatch, capsys):
    # The options model checks them (the platform-bound ones against the config's platform):
    # nothing is built, so a modulator constructed here would be a failure.
    def built(*args, **kwargs):
        raise AssertionError("a modulator was built")

    monkeypatch.setattr(WrenchSigmaDeltaModulator, "__init__", built)
    with pytest.raises(ConfigError, match=message):
        resolve_config("circle", overrides={"modulator": options})
    with pytest.raises(ConfigError, match=message):
        validate_section("modulator", {"name": "wrench_sigma_delta", **options}, platform=lambda: PLATFORM)
    args = [arg for key, value in options.items() for arg in ("--option", f"{key}={value}")]
    assert main(["check", "modulator", "wrench_sigma_delta", *args]) != 0
    assert re.search(message[1:].rstrip("$"), capsys.readouterr().err)


def test_a_health_check_finds_a_stuck_closed_thruster_the_tracker_does_not_use(tmp_path):
    # On this line T5 is first commanded 7.8 s after it sticks closed; a 3 s health check fires it sooner.
    delays = {}
    for interval in (0.0, 3.0):
        config = resolve_config(dict(SHORT), overrides={"faults": [{"t": 6.0, "thruster": "T5", "mode": "stuck_closed"}],
                                                        "floor": "flat", "bag": {"enabled": False},
                                                        "modulator": {"health_check_s": interval}})
        m = run_experiment(config, None, figures=False).metrics
        assert m["status"] == "ok" and m["false_alarms"] == 0 and m["e_xy"] < 0.01
        (d,) = m["faults_detected"]
        assert (d["thruster"], d["mode"]) == ("T5", "stuck_closed")
        delays[interval] = d["delay_s"]
    assert delays[0.0] > 5.0 and delays[3.0] < 5.0

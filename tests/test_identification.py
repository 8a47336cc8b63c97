"""Identification from logs: a known (synthetic) platform is recovered; a log without
excitation or with missing data is refused by name; nothing is written on failure; a
run folder and its bag give the same estimate."""

from __future__ import annotations

import math
from dataclasses import asdict

import numpy as np
import pytest

from flatfloor.identification.data import IdentificationError, IdentLog
from flatfloor.identification.estimator import IdentifyConfig, identify
from flatfloor.identification.sources import log_from_bag, log_from_run
from flatfloor.model.floor import Floor
from flatfloor.model.platform import Platform
from flatfloor.sim.plant import Plant
from flatfloor.sim.sensors import SensorConfig, Sensors
from flatfloor.sim.streams import RandomStreams
from flatfloor.system.open_loop import Pulse, open_loop_schedule, simulate_schedule

NOMINAL = Platform.default()
DURATION = 150.0
FAST = IdentifyConfig(window=20.0, bootstrap=50)
"""On a flat floor (no push to absorb) longer windows than the default keep more of each pulse."""
BLOWDOWN = 2e-4
"""Thrust lost per N s spent (the test's tank blows down ~5 % over the log)."""


def _truth() -> Platform:
    """The nominal platform with every identified parameter off its nominal value."""
    d = NOMINAL.to_dict()
    d["mass"] *= 1.015
    d["inertia"] *= 0.97
    d["center_of_mass"] = [0.006, -0.004]
    rng = np.random.default_rng(7)
    for t in d["thrusters"]:
        t["force"] *= 1.0 + 0.04 * rng.standard_normal()
        a = math.atan2(t["direction"][1], t["direction"][0]) + math.radians(1.5 * rng.standard_normal())
        t["direction"] = [math.cos(a), math.sin(a)]
        t["open_delay"] = float(rng.uniform(0.010, 0.030))
        t["close_delay"] = float(rng.uniform(0.005, 0.020))
    d["reaction_wheel"].update(torque_gain=1.03, viscous_friction=1e-4, coulomb_friction=5e-3)
    return Platform.from_dict(d, source="test truth")


def _schedule() -> list[Pulse]:
    """Open loop on a flat floor: blocks of four pulses whose forces and torques cancel
    (T0 +y+r, T5 +y-r, T1 -y-r, T4 -y+r, and the x pairs), lengths varied; a spin and
    its stop (the heading sweeps ~80 deg); a wheel spin-up, coast, reversal."""
    out: list[Pulse] = []
    t = 1.0
    blocks = ((0, 5, 1, 4), (3, 6, 2, 7), (5, 0, 4, 1), (6, 3, 7, 2))
    lengths = (0.2, 0.5, 0.3, 0.8, 0.1, 0.6, 0.4)
    k = 0
    for rep in range(4):
        for blk in blocks:
            for i in blk:
                length = lengths[k % len(lengths)]
                out.append(Pulse(round(t, 2), round(t + length, 2), thrusters=(i,)))
                t += length + 0.4
                k += 1
            t += 1.0
        if rep == 1:  # spin up (T0 + T4, +torque), coast, stop (T1 + T5)
            out.append(Pulse(round(t, 2), round(t + 0.5, 2), thrusters=(0, 4)))
            out.append(Pulse(round(t + 5.0, 2), round(t + 5.5, 2), thrusters=(1, 5)))
            t += 7.0
    for dt, tau in ((2.0, 0.5), (5.0, 0.0), (6.0, -0.5), (5.0, 0.0), (4.0, 0.5)):  # coasts at two speeds
        out.append(Pulse(round(t, 2), round(t + dt, 2), tau=tau))
        t += dt
    assert t < DURATION
    return out


def _simulate(truth: Platform, schedule: list[Pulse], seed: int = 0):
    from flatfloor.sim.reality.draw import PlantEffects

    plant = Plant(truth, Floor.flat(), effects=PlantEffects(blowdown=BLOWDOWN))
    sensors = Sensors(SensorConfig(), RandomStreams(seed))
    return simulate_schedule(plant, sensors, np.zeros(7), DURATION, schedule).series


def _log(series: dict, source: str = "synthetic") -> IdentLog:
    t = series["t"]
    return IdentLog(t=t, pose=series["y_meas"][:, :3], wheel_t=t, wheel_speed=series["y_meas"][:, 6], cmd_t=t,
                    valves=series["valves"], tau=series["tau"], source=source)


@pytest.fixture(scope="module")
def truth() -> Platform:
    return _truth()


@pytest.fixture(scope="module")
def series(truth):
    return _simulate(truth, _schedule())


@pytest.fixture(scope="module")
def result(series):
    return identify(_log(series), NOMINAL, None, FAST)


def test_identification_recovers_a_known_platform(truth, result):
    assert result.mass == pytest.approx(truth.mass, rel=0.01)
    assert result.inertia == pytest.approx(truth.inertia, rel=0.02)
    assert np.hypot(*(result.center_of_mass - truth.center_of_mass)) < 0.002
    thrust = np.array([t.force for t in truth.thrusters])
    np.testing.assert_allclose(result.thrust, thrust, rtol=0.01)
    ang = np.array([math.atan2(t.direction[1], t.direction[0]) for t in truth.thrusters])
    err = np.angle(np.exp(1j * (np.arctan2(result.force[:, 1], result.force[:, 0]) - ang)))
    assert np.degrees(np.abs(err)).max() < 0.5
    torque = np.array([t.force * t.torque_arm for t in truth.thrusters])
    assert np.abs(result.torque - torque).max() < 0.02 * np.abs(torque).max()
    np.testing.assert_allclose(result.open_delay, [t.open_delay for t in truth.thrusters], atol=0.005)
    np.testing.assert_allclose(result.close_delay, [t.close_delay for t in truth.thrusters], atol=0.005)
    assert result.blowdown == pytest.approx(BLOWDOWN, rel=0.2)
    assert result.torque_gain == pytest.approx(1.03, rel=0.02)
    assert result.coulomb_friction == pytest.approx(5e-3, rel=0.3)
    assert result.viscous_friction == pytest.approx(1e-4, rel=0.5)
    # the uncertainties are honest: every error within 4 sigma (plus the integration grid's share)
    assert abs(result.mass - truth.mass) < 4 * float(result.sigma["mass"]) + 1e-3 * truth.mass
    assert np.all(np.abs(result.thrust - thrust) < 4 * np.asarray(result.sigma["thrust"]) + 0.002 * thrust)


def test_identified_platform_file_loads_with_the_estimates(result, tmp_path):
    from flatfloor.identification.output import write_platform

    path = write_platform(result, NOMINAL, tmp_path / "identified.yaml")
    p = Platform.load(path)
    assert p.mass == pytest.approx(result.mass)
    assert p.center_of_mass == pytest.approx(tuple(result.center_of_mass))
    assert [t.force for t in p.thrusters] == pytest.approx(result.thrust.tolist())
    assert [t.open_delay for t in p.thrusters] == pytest.approx(np.maximum(result.open_delay, 0).tolist())
    assert p.wheel.torque_gain == pytest.approx(result.torque_gain)
    assert [t.torque_arm * t.force for t in p.thrusters] == pytest.approx(result.torque.tolist(), abs=0.05)


def test_a_thruster_that_never_fires_is_named(truth):
    schedule = [p for p in _schedule() if 3 not in p.thrusters]
    with pytest.raises(IdentificationError, match=r"thruster 3 \(T3\) never fires"):
        identify(_log(_simulate(truth, schedule)), NOMINAL, None, FAST)


def test_a_log_without_rotation_is_refused(series):
    s = dict(series)
    y = s["y_meas"].copy()
    y[:, 2] = 0.01 * np.sin(s["t"])  # the heading never turns
    s["y_meas"] = y
    with pytest.raises(IdentificationError, match="no rotation"):
        identify(_log(s), NOMINAL, None, FAST)


def test_a_log_without_wheel_coasting_is_refused(series):
    s = dict(series)
    s["tau"] = np.zeros_like(s["tau"])
    y = s["y_meas"].copy()
    y[:, 6] = 0.0
    s["y_meas"] = y
    with pytest.raises(IdentificationError, match="wheel is driven only"):
        identify(_log(s), NOMINAL, None, FAST)


@pytest.fixture(scope="module")
def run_dir(series, tmp_path_factory):
    """The synthetic log as a run folder with its bag."""
    from flatfloor.io.runfolder import write_run
    from flatfloor.ros.bag import write_run_bag

    path = tmp_path_factory.mktemp("ident") / "run"
    config = {"scenario": "identify-test", "floor": "flat", "seed": 0, "platform": NOMINAL.to_dict(),
              "sensors": asdict(SensorConfig()),
              "schedule": open_loop_schedule(0.001, 100.0, DURATION).to_dict()}
    write_run(path, config, series, {"status": "ok"})
    write_run_bag(path)
    return path


def test_bag_and_run_folder_give_the_same_estimate(run_dir, result):
    from_run = identify(log_from_run(run_dir)[0], NOMINAL, None, FAST)
    from_bag = identify(log_from_bag(run_dir / "bag"), NOMINAL, None, FAST)
    assert from_run.mass == pytest.approx(result.mass, rel=1e-12)
    assert from_bag.mass == pytest.approx(from_run.mass, rel=1e-6)
    np.testing.assert_allclose(from_bag.force, from_run.force, rtol=1e-6)
    np.testing.assert_allclose(from_bag.open_delay, from_run.open_delay, atol=1e-6)


def test_a_bag_missing_a_topic_is_named(run_dir, tmp_path):
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer

    from flatfloor.ros.typestore import typestore

    out = tmp_path / "partial"
    store = typestore()
    with AnyReader([run_dir / "bag"], default_typestore=store) as reader, \
            Writer(out, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {}
        for c in reader.connections:
            if c.topic != "/joint_states":
                conns[c.id] = writer.add_connection(c.topic, c.msgtype, typestore=store)
        for c, stamp, data in reader.messages():
            if c.id in conns:
                writer.write(conns[c.id], stamp, data)
    with pytest.raises(IdentificationError, match=r"missing topic\(s\) /joint_states"):
        log_from_bag(out)


def test_cli_writes_nothing_when_the_estimate_is_incomplete(truth, tmp_path, run_dir):
    from flatfloor.cli import main
    from flatfloor.io.runfolder import read_run, write_run

    run = read_run(run_dir)
    s = dict(run.series)
    v = s["valves"].copy()
    v[:, 6] = False  # thruster 6 never fires
    s["valves"] = v
    bad = tmp_path / "bad"
    write_run(bad, run.config, s, run.metrics)
    out = tmp_path / "platform.yaml"
    assert main(["identify", str(bad), "-o", str(out), "--window", "20"]) == 2
    assert not out.exists() and not list(tmp_path.glob(".platform.yaml*"))
    assert main(["identify", str(run_dir), "-o", str(out), "--bootstrap", "20", "--window", "20"]) == 0
    assert Platform.load(out).mass == pytest.approx(truth.mass, rel=0.01)


def test_excitation_scenario_is_a_valid_run_config(tmp_path):
    from flatfloor.cli import main
    from flatfloor.core.yamlio import read_yaml
    from flatfloor.system.config import resolve_config

    out = tmp_path / "excite.yaml"
    assert main(["identify", "--excite", "-o", str(out), "--duration", "600"]) == 0
    config = resolve_config(str(out))
    program = config["modulator"]["program"]
    fired = {i for e in program for i in e.get("thrusters", [])}
    assert fired == set(range(NOMINAL.n_thrusters))
    # two lengths far apart, every thruster with many of each: the impulse's slope over
    # the length is the thrust, its intercept the delays' difference (excite.PULSE_LENGTHS)
    for i in range(NOMINAL.n_thrusters):
        lengths = [round(e["stop"] - e["start"], 2) for e in program if i in e.get("thrusters", [])]
        assert len(lengths) >= 55
        short = sum(x <= NOMINAL.valves.min_on_time + 1e-9 for x in lengths)
        assert 0.15 * len(lengths) <= short <= 0.35 * len(lengths)
        assert sum(x >= 0.5 - 1e-9 for x in lengths) >= 0.5 * len(lengths)
    assert any(e.get("tau") == 0.0 for e in program) and any((e.get("tau") or 0) < 0 for e in program)
    assert max(e["stop"] for e in program) <= 600.0
    assert sorted({w["theta"] for w in read_yaml(out, "scenario")["waypoints"]}) == pytest.approx(
        [0.0, math.pi / 2, math.pi, 3 * math.pi / 2])


def test_excitation_modulator_fires_the_program_alone_and_obeys_the_dwell_times():
    from flatfloor.control.excitation import ExcitationModulator
    from flatfloor.core.interfaces import BuildContext

    program = [{"start": 1.0, "stop": 1.4, "thrusters": [3]}, {"start": 1.5, "stop": 1.7, "thrusters": [3]},
               {"start": 3.0, "stop": 4.0, "tau": -0.3}]
    mod = ExcitationModulator(BuildContext(NOMINAL, SensorConfig()), rate_hz=50, program=program, guard=0.3)
    u = np.concatenate([[0.5], [10.0], np.zeros(NOMINAL.n_thrusters - 1)])  # the controller wants T0
    log = {round(k * 0.02, 2): mod.modulate(k * 0.02, u) for k in range(250)}
    on = {t: np.flatnonzero(c.valves).tolist() for t, c in log.items()}
    assert all(on[t] == [] for t in on if 0.7 <= t < 1.0 or 1.4 <= t < 1.5)  # guard: all closed
    assert all(on[t] == [3] for t in on if 1.0 <= t < 1.4)                   # the pulse, alone
    # the second pulse comes 0.1 s after the first closed: held until the 0.2 s off-time allows
    assert on[1.5] == [] and on[1.58] == [] and on[1.6] == [3] and on[1.68] == [3] and on[1.7] == []
    assert any(on[t] for t in on if t < 0.7)                                  # station keeping before
    assert all(log[t].tau == -0.3 for t in log if 3.0 <= t < 4.0)
    assert all(log[t].tau == 0.5 for t in log if 0.7 <= t < 1.7)  # the controller's torque while valves are scripted


def test_excitation_runs_without_the_fault_detector():
    """The detector's model is the nominal platform the excitation corrects: on drawn
    hardware platforms it safe-stopped the excitation (lone pulses read as stuck open)."""
    from flatfloor.identification.excite import excitation_scenario
    from flatfloor.system.config import resolve_config

    assert resolve_config("circle").get("detector")  # the default preset has one
    assert resolve_config(excitation_scenario("default", 120.0)).get("detector") is None


@pytest.mark.parametrize("own_heading_shape", [False, True])
def test_pulse_gls_is_the_dense_generalised_least_squares(own_heading_shape):
    """The sparse low-rank pass equals the dense GLS with C_w = I + var U_w U_w' per window,
    also when the heading's rows see each pulse through a shape of their own (its windows'
    nuisance polynomial differing from the translation's: ``push_drift``)."""
    from scipy.sparse import csr_matrix

    from flatfloor.identification.gls import pulse_gls
    from flatfloor.identification.regressors import PulseResponses
    from flatfloor.identification.windows import Windows

    rng = np.random.default_rng(4)
    t = np.arange(0.0, 6.0, 0.05)
    valid = rng.random(t.size) > 0.1
    win = Windows(t, valid, 2.0, 1, 0.0)
    n, n_par = win.rows.size, 5
    tcols, rcols = np.array([0, 1, 2, 4]), np.array([3, 4])
    jx, zx = rng.standard_normal((2 * n, 4)), rng.standard_normal(2 * n)
    jr, zt = rng.standard_normal((n, 2)), rng.standard_normal(n)
    k = 7
    w = rng.integers(0, win.n_windows, k)
    shape = np.zeros((k, n))
    for i in range(k):
        rows = np.arange(win.bounds[w[i]], win.bounds[w[i] + 1])
        shape[i, rows] = rng.standard_normal(rows.size)
    shape_rot = shape * rng.standard_normal(shape.shape) if own_heading_shape else shape
    gain, var = rng.standard_normal((k, 3)), 0.3
    x, _, _, new_var = pulse_gls([(jx, zx, tcols, 2), (jr, zt, rcols, 1)], win, n_par,
                                 PulseResponses(w, csr_matrix(shape), gain,
                                                csr_matrix(shape_rot) if own_heading_shape else None), var)
    a = np.zeros((3 * n, n_par))
    a[:2 * n, tcols], a[2 * n:, rcols] = jx, jr
    z = np.concatenate([zx, zt])
    u = np.hstack([gain[:, c:c + 1] * sh for c, sh in enumerate((shape, shape, shape_rot))])  # (k, 3n)
    c_inv = np.linalg.inv(np.eye(3 * n) + var * u.T @ u)
    x_dense = np.linalg.solve(a.T @ c_inv @ a, a.T @ c_inv @ z)
    assert np.allclose(x, x_dense, rtol=1e-9, atol=1e-12)
    # EM: posterior mean and variance of each pulse's factor
    r = z - a @ x_dense
    post = np.linalg.inv(np.eye(k) / var + u @ u.T)
    eps = post @ u @ r
    assert math.isclose(new_var, float(np.mean(eps**2 + np.diag(post))), rel_tol=1e-9)


def _bowl(curvature: float) -> Floor:
    """A bowl ``h = curvature (x^2 + y^2)`` (m): a push towards its centre, growing with
    the distance (0.87 N per m at curvature 2e-4 on the ESA platform)."""
    cell = 0.05
    x = np.arange(-2.0, 2.0 + cell / 2, cell)
    xx, yy = np.meshgrid(x, x)
    return Floor.from_array(curvature * (xx**2 + yy**2), cell, (-2.0, -2.0), (-1.8, 1.8, -1.8, 1.8), name="bowl")


@pytest.fixture(scope="module")
def bowl_series(truth):
    """The test schedule on a floor whose relief is 1.6 times its map's (the hardware
    reality's kind of unmapped relief)."""
    from flatfloor.sim.reality.draw import PlantEffects

    plant = Plant(truth, _bowl(1.6 * 2e-4), effects=PlantEffects(blowdown=BLOWDOWN))
    sensors = Sensors(SensorConfig(), RandomStreams(0))
    return simulate_schedule(plant, sensors, np.zeros(7), DURATION, _schedule()).series


def test_a_floor_steeper_than_its_map_is_estimated_jointly(truth, bowl_series):
    """The map's push is right up to a gain: estimated with the thrusters, the thrust is
    recovered; taking the map as exact leaves the push the pulses' motion samples
    (a restoring force) in the thrust estimates."""
    thrust = np.array([t.force for t in truth.thrusters])
    ang = np.array([math.atan2(t.direction[1], t.direction[0]) for t in truth.thrusters])
    errors = {}
    for gain in (True, False):
        r = identify(_log(bowl_series), NOMINAL, _bowl(2e-4), IdentifyConfig(window=20.0, bootstrap=20, floor_gain=gain))
        err_dir = np.angle(np.exp(1j * (np.arctan2(r.force[:, 1], r.force[:, 0]) - ang)))
        errors[gain] = (np.abs(r.thrust / thrust - 1).max(), np.degrees(np.abs(err_dir)).max(), r)
    thrust_err, dir_err, r = errors[True]
    assert r.info["floor_gain_xy"] == pytest.approx(1.6, abs=0.05)
    assert thrust_err < 0.01 and dir_err < 0.5
    assert np.hypot(*(r.center_of_mass - truth.center_of_mass)) < 0.002
    assert errors[False][0] > 2 * thrust_err  # the map taken as exact is measurably worse
    assert "floor_gain_xy" not in identify(_log(bowl_series), NOMINAL, _bowl(2e-4),
                                           IdentifyConfig(window=20.0, bootstrap=5, floor_gain=False)).info


def test_excitation_blocks_cancel_pair_by_pair_on_the_esa_layout():
    """Each block's pulses cancel in force and torque, and on the ESA layout every pair
    of consecutive pulses already does (T0 then T1, T5 then T4): the platform is at rest
    between pairs, so it moves and turns least during a block."""
    from flatfloor.identification.excite import pulse_blocks

    w = NOMINAL.wrench_matrix[:, 1:]
    blocks = pulse_blocks(NOMINAL)
    assert sorted(b[0] for b in blocks) == list(range(NOMINAL.n_thrusters))  # every thruster leads one
    for b in blocks:
        run = np.cumsum(w[:, list(b)], axis=1)
        np.testing.assert_allclose(run[:, -1], 0.0, atol=1e-9)
        np.testing.assert_allclose(run[:, 1], 0.0, atol=1e-9)


def test_the_motion_captures_latency_behind_the_encoder_is_estimated(truth, series):
    """Poses 10 ms old against the encoder's wheel speed (the hardware reality's motion
    capture latency): the momentum balance pairs each heading with the wheel angle of
    its own time, so the stack inertia stays unbiased and the latency is measured."""
    t = series["t"][1:]
    y = series["y_meas"]
    log = IdentLog(t=t, pose=y[:-1, :3], wheel_t=t, wheel_speed=y[1:, 6], cmd_t=t, valves=series["valves"][1:],
                   tau=series["tau"][1:], source="poses 10 ms late")
    r = identify(log, NOMINAL, None, IdentifyConfig(window=20.0, bootstrap=20))
    assert r.info["pose_lag_s"] == pytest.approx(0.010, abs=0.002)
    # without the latency in the model the inertia came out 0.075 % high here (115 sigma)
    assert r.inertia == pytest.approx(truth.inertia, rel=3e-4)
    assert abs(r.inertia - truth.inertia) < 4 * float(r.sigma["inertia"]) + 2e-4 * truth.inertia


def test_the_rigid_body_constraint_is_imposed_by_minimum_distance():
    """rigid_body moves the fit onto q_i = mu (p_i - c) x g_i: exactly satisfied after,
    a fit already on it is left alone (chi-square zero), and the parameters the fit
    measured precisely move least."""
    from flatfloor.identification.rigid import rigid_body

    rng = np.random.default_rng(3)
    n = 4
    positions = rng.normal(0.0, 0.3, (n, 2))
    g = rng.normal(0.0, 0.05, (n, 2))
    c = np.array([0.01, -0.02])
    mu = 20.0
    arm = (positions[:, 0] - c[0]) * g[:, 1] - (positions[:, 1] - c[1]) * g[:, 0]
    ig, ic, iq = 0, 2 * n, 2 * n + 2
    p = np.concatenate([g.ravel(), c, mu * arm, [0.5]])  # one parameter outside the constraint
    active = np.arange(p.size)
    cov = np.diag(np.r_[np.full(2 * n, 1e-6), 1e-6, 1e-6, np.full(n, 1e-4), 1.0])
    same, _, mu_same, chi2_same = rigid_body(p, cov, active, ig, ic, iq, positions)
    np.testing.assert_allclose(same, p, atol=1e-12)
    assert mu_same == pytest.approx(mu) and chi2_same == pytest.approx(0.0, abs=1e-12)
    off = p.copy()
    off[iq:iq + n] += np.array([0.05, -0.05, 0.05, 0.0])  # the torques 5 sigma off the constraint
    fixed, cov_c, mu_c, chi2 = rigid_body(off, cov, active, ig, ic, iq, positions)
    gf, cf = fixed[ig:ic].reshape(n, 2), fixed[ic:ic + 2]
    arm_f = (positions[:, 0] - cf[0]) * gf[:, 1] - (positions[:, 1] - cf[1]) * gf[:, 0]
    np.testing.assert_allclose(fixed[iq:iq + n], mu_c * arm_f, rtol=1e-9, atol=1e-12)
    assert chi2 > 20.0  # about (5 sigma)^2 per thruster off, less what mu absorbs
    # q (variance 1e-4) takes the correction, g and c (1e-6) hardly move
    assert np.abs(fixed[iq:iq + n] - off[iq:iq + n]).max() > 10 * np.abs(fixed[:iq] - off[:iq]).max()
    assert np.all(np.diag(cov_c) <= np.diag(cov) + 1e-15)

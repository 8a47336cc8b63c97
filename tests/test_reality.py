"""The drawn reality: deterministic per seed and apart from the run seed, the ideal
reality is the model bit for bit, blowdown and mocap effects act as stated, truth/ is
written and loadable, bad reality input names the field."""

from __future__ import annotations

import numpy as np
import pytest

from flatfloor import ConfigError, Platform
from flatfloor.core.messages import Measurement
from flatfloor.model.floor import Floor
from flatfloor.sim.plant import Plant
from flatfloor.sim.reality import MocapEffects, PlantEffects, draw_reality, reality_section, reality_spec
from flatfloor.sim.sensors import SensorConfig
from flatfloor.sim.sensors.mocap import Mocap
from flatfloor.system.config import resolve_config
from flatfloor.system.metrics import count_loops

P = Platform.default()
CLOSED = np.zeros(8, dtype=bool)


def hardware(seed: int):
    return draw_reality(reality_spec(reality_section({"preset": "hardware", "seed": seed})), P, Floor.load("default"))


def test_the_draw_is_deterministic_per_seed_and_differs_between_seeds():
    a, b, c = hardware(3), hardware(3), hardware(4)
    assert a.platform == b.platform and a.to_dict(P) == b.to_dict(P)
    assert np.array_equal(a.floor.heights, b.floor.heights)
    assert a.platform != c.platform
    forces = np.array([t.force for t in a.platform.thrusters])
    assert 0.02 < np.std(forces / 10.0) < 0.12  # the preset's 5 % spread, roughly
    assert a.platform.center_of_mass != (0.0, 0.0) and a.platform.thrusters[0].open_delay > 0


def test_the_draw_is_independent_of_the_run_seed():
    from flatfloor.experiments.run import build_setup

    one = build_setup(resolve_config("line", overrides={"seed": 1, "reality": {"preset": "hardware", "seed": 7}}))
    two = build_setup(resolve_config("line", overrides={"seed": 2, "reality": {"preset": "hardware", "seed": 7}}))
    assert one.reality.platform == two.reality.platform
    assert one.platform == two.platform == P  # the tracker keeps the nominal platform


def test_ideal_reality_is_the_model_itself():
    spec = reality_spec(reality_section(None))
    assert spec.ideal and spec.preset == "ideal"
    floor = Floor.load("default")
    r = draw_reality(spec, P, floor)
    assert r.platform is P and r.floor is floor and r.plant == PlantEffects() and r.mocap.ideal


def test_blowdown_lowers_the_thrust_as_impulse_is_spent():
    plant = Plant(P, Floor.flat(), effects=PlantEffects(blowdown=0.01))  # 1 % per N s
    plant.reset(np.zeros(7))
    pulses = []
    for _ in range(5):
        before = plant.stats.impulse
        plant.advance(np.array([0, 0, 0, 1, 0, 0, 1, 0], bool), 0.0, 100)
        plant.advance(CLOSED, 0.0, 200)
        pulses.append(plant.stats.impulse - before)
    assert pulses[0] == pytest.approx(2.0 * (1 - 0.01 * 1.0), rel=0.01)  # mean thrust over the first pulse
    assert np.all(np.diff(pulses) < 0)
    spent = np.cumsum([0.0, *pulses[:-1]])
    np.testing.assert_allclose(pulses, 2.0 * (1 - 0.01 * (spent + np.array(pulses) / 2)), rtol=2e-3)


def _frames(effects: MocapEffects, n: int, seed: int = 0):
    config = SensorConfig()
    mocap = Mocap(config, np.random.default_rng(seed), effects, np.random.default_rng(seed + 1))
    out = []
    for k in range(n):
        x = np.array([0.001 * k, 0, 0, 0, 0, 0, 0], float)
        out.append(mocap.measure(0.01 * k, x))
    return mocap, out


def test_dropouts_lose_frames_at_the_stated_rate_in_bursts():
    mocap, frames = _frames(MocapEffects(dropout_rate=0.05, dropout_burst=4.0), 40_000)
    lost = np.array([not f for f in frames])
    assert lost.mean() == pytest.approx(0.05, rel=0.15)
    starts = np.count_nonzero(lost[1:] & ~lost[:-1])
    assert lost.sum() / starts == pytest.approx(4.0, rel=0.15)  # mean burst length
    assert mocap.dropped == lost.sum()


def test_mocap_latency_reports_the_pose_of_frames_ago_and_outliers_are_rare_and_large():
    _, frames = _frames(MocapEffects(latency=0.03), 200)
    pose = np.array([f["pose"][0] for f in frames])
    truth = 0.001 * np.arange(200)
    assert np.median(pose[10:] - truth[10:]) == pytest.approx(-0.003, abs=3e-4)  # 3 frames = 3 mm behind
    _, frames = _frames(MocapEffects(outlier_rate=0.01, outlier_position=0.05), 20_000)
    err = np.array([f["pose"][1] for f in frames])
    big = np.abs(err) > 0.01  # 10 sigma of the 1 mm noise
    assert big.mean() == pytest.approx(0.01 * 0.84, rel=0.3)  # |N(0, 5 cm)| > 1 cm: 84 %


def test_kalman_coasts_on_prediction_through_a_dropout():
    from flatfloor.core.interfaces import BuildContext
    from flatfloor.core.messages import ValveCommand
    from flatfloor.estimation.kalman import KalmanObserver

    config = SensorConfig()
    kf = KalmanObserver(BuildContext(P, config, 0.001, Floor.flat()))
    x0 = np.array([0, 0, 0, 0.01, 0, 0, 0], float)
    kf.reset(Measurement(0.0, x0.copy()))
    cmd = ValveCommand(CLOSED, 0.0)
    for k in range(1, 50):
        kf.predict(0.01, cmd)
        est = kf.update(Measurement(0.01 * k, x0 + [0.0001 * k, 0, 0, 0, 0, 0, 0]))
    p_before = est.covariance[0, 0]
    kf.predict(0.01, cmd)
    est = kf.update(Measurement(0.5, np.full(7, 99.0), {}))  # a lost frame: no channels, a junk y
    assert est.x[0] == pytest.approx(0.005, abs=5e-4)  # the prediction, not the junk
    assert est.covariance[0, 0] > p_before


def test_a_run_on_the_hardware_reality_writes_a_loadable_truth(tmp_path):
    from flatfloor.experiments.run import run_experiment
    from flatfloor.io.runfolder import read_run

    config = resolve_config("line", overrides={"reality": {"preset": "hardware", "seed": 2}, "bag": {"enabled": False}})
    result = run_experiment(config, tmp_path / "run", figures=False)
    truth = tmp_path / "run" / "truth"
    drawn = Platform.load(truth / "platform.yaml")
    assert drawn == hardware(2).platform and drawn != P
    assert drawn.center_of_mass == hardware(2).platform.center_of_mass
    record = read_run(tmp_path / "run")
    assert record.config["reality"]["preset"] == "hardware" and record.config["reality"]["seed"] == 2
    assert result.metrics["reality"] == "hardware" and result.metrics["status"] == "ok"
    assert "wheel_saturated_high_s" in result.metrics and "loops" in result.metrics
    ideal = run_experiment(resolve_config("line", overrides={"bag": {"enabled": False}}), tmp_path / "ideal",
                           figures=False)
    assert not (tmp_path / "ideal" / "truth").exists() and ideal.metrics["reality"] == "ideal"


def test_bad_reality_input_names_the_field(tmp_path):
    with pytest.raises(ConfigError, match="reality.mocap_dropout_rate must be below 1"):
        reality_section({"mocap_dropout_rate": 1.5})
    with pytest.raises(ConfigError, match=r"reality: unknown key\(s\) \['thrust_eror'\]"):
        reality_section({"thrust_eror": 0.1})
    with pytest.raises(ConfigError, match="reality.open_delay must be a finite number"):
        reality_section({"open_delay": "fast"})
    with pytest.raises(ConfigError, match="not a preset"):
        reality_section("nosuch")
    lab = tmp_path / "lab.yaml"
    lab.write_text("preset: hardware\nseed: 5\ncom_offset_sigma: -1\n")
    with pytest.raises(ConfigError, match="reality.com_offset_sigma must be zero or positive"):
        reality_section(str(lab))
    with pytest.raises(ConfigError, match="thrust_error must be one number or 8"):
        draw_reality(reality_spec({"thrust_error": (0.1, 0.2)}), P, Floor.flat())


def test_a_lab_file_starts_from_its_preset_and_cli_flags_merge():
    from argparse import Namespace

    from flatfloor.cli._config import overrides_from_args

    merged = reality_section({"preset": "hardware", "seed": 4, "mocap_latency": 0.0})
    assert merged["mocap_latency"] == 0.0 and merged["thrust_error_sigma"] == 0.05 and merged["seed"] == 4
    args = Namespace(set=["reality.mocap_latency=0.005"], reality="hardware", reality_seed=9)
    config = resolve_config("line", overrides=overrides_from_args(args))
    assert config["reality"]["preset"] == "hardware" and config["reality"]["seed"] == 9
    assert config["reality"]["mocap_latency"] == 0.005
    seed_only = resolve_config({"scenario": "line", "reality": "hardware"},
                               overrides=overrides_from_args(Namespace(reality=None, reality_seed=3)))
    assert seed_only["reality"]["preset"] == "hardware" and seed_only["reality"]["seed"] == 3


def test_loops_count_self_crossings_of_the_ground_track():
    t = np.linspace(0, 1, 400)
    line = np.column_stack([t, 0 * t])
    assert count_loops(line) == 0
    a = np.linspace(0, 2 * np.pi, 300)
    loop = np.column_stack([np.linspace(0, 1, 300) + 0.2 * np.sin(a), 0.2 - 0.2 * np.cos(a)])  # a curl, crossing once
    assert count_loops(np.vstack([line[:100] * 0.3, loop + [0.3, 0]])) == 1
    jitter = np.random.default_rng(0).normal(0, 1e-3, (500, 2))  # a hover: crossings without a loop
    assert count_loops(jitter) == 0


def test_the_hardware_table_sits_beside_table_2s_hardware_columns():
    from flatfloor.experiments.reproduce import HARDWARE_CASES, case_config, format_table

    m = {"e_x": 0.1, "e_y": 0.1, "e_xy": 0.2, "e_theta_deg": 20.0, "firings_per_s": 1.5, "wheel_saturated_s": 3.0,
         "wheel_saturated_high_s": 2.0, "wheel_saturated_low_s": 1.0, "limit_cycle_amplitude_deg": None, "loops": 1}
    text = format_table({"paper": {c.name: m for c in HARDWARE_CASES}}, hardware=True)
    line = text.split("semicircle_map")[0]
    assert "32.50" in line and "23.80" in line and "wheel sat" in line and " at -limit" in line
    circle = text.split("circle_map")[-1]
    assert "7.59" not in circle  # the circle has no hardware column: not the simulated DEM figure
    config = case_config(HARDWARE_CASES[0], "paper", 0, {"preset": "hardware", "seed": 1})
    assert config["guards"]["max_position_error_m"] == 2.0 and config["reality"]["seed"] == 1


def test_a_pinned_reality_platform_keeps_the_drawn_instance_whatever_the_tracker_is_given(tmp_path):
    from flatfloor.experiments.run import build_setup

    other = tmp_path / "identified.yaml"
    data = P.to_dict()
    data["mass"] = 230.0  # e.g. an identified file
    Platform.from_dict(data).save(other)
    reality = {"preset": "hardware", "seed": 5, "platform": "default"}
    nominal = build_setup(resolve_config("line", overrides={"reality": reality}))
    identified = build_setup(resolve_config("line", overrides={"reality": reality, "platform": str(other)}))
    assert identified.platform.mass == 230.0 and nominal.platform.mass == P.mass
    assert identified.reality.platform == nominal.reality.platform


#: sha256 of the series of the open-loop demo below, computed with the code before the
#: reality existed (commit 5dff2c9: ``Plant(Platform.default(), Floor.load("default"))``
#: and ``Sensors(SensorConfig(), RandomStreams(3))``): the ideal reality must give it
#: bit for bit.
IDEAL_DEMO_SHA256 = "a9dc26de7d99950037b88199339370b784699a4140761369eb21364963d45175"


def test_the_ideal_reality_reproduces_the_series_of_before_bit_for_bit():
    import hashlib

    from flatfloor.experiments.run import build_setup, make_plant, make_sensors
    from flatfloor.sim.streams import RandomStreams
    from flatfloor.system.open_loop import DEMO_SCHEDULE, simulate_schedule

    setup = build_setup(resolve_config("line", overrides={"floor": "default", "seed": 3, "reality": "ideal"}))
    streams = RandomStreams(3)
    sensors = make_sensors(setup, streams)
    plant = make_plant(setup, streams.generator("plant"))
    series = simulate_schedule(plant, sensors, np.array([0, 1.0, 0, 0, 0, 0, 0]), 14.0, DEMO_SCHEDULE).series
    digest = hashlib.sha256()
    for key in sorted(series):
        digest.update(key.encode())
        digest.update(np.ascontiguousarray(series[key]).tobytes())
    assert digest.hexdigest() == IDEAL_DEMO_SHA256


def test_a_lost_frame_crosses_ros_as_nan_and_comes_back_as_a_missing_channel():
    from flatfloor.ros import codec

    y = np.arange(7, dtype=float)
    lost = Measurement(1.0, y, {"wheel_speed": y[6:]})
    back = codec.measurement_from(*codec.measurement_messages(lost, 10**9), 1.0)
    assert not back.fresh("pose") and not back.fresh("velocity") and back.fresh("wheel_speed")
    assert back.y[6] == 6.0
    whole = codec.measurement_from(*codec.measurement_messages(Measurement(1.0, y), 10**9), 1.0)
    assert whole.channels is None and np.allclose(whole.y, y)


def test_the_open_loop_demo_on_a_drawn_reality_writes_its_truth(tmp_path):
    from flatfloor.experiments.demo import run_demo
    from flatfloor.io.runfolder import read_run

    config = resolve_config(overrides={"reality": {"preset": "hardware", "seed": 1}})
    run_demo(tmp_path / "demo", config=config, duration=1.0, figures=False)
    assert Platform.load(tmp_path / "demo" / "truth" / "platform.yaml") == hardware(1).platform
    assert read_run(tmp_path / "demo").config["reality"]["seed"] == 1



def _ramp(sx: float, sy: float) -> Floor:
    axis = (np.arange(41) - 20) * 0.1
    xx, yy = np.meshgrid(axis, axis)
    return Floor.from_array(1e-3 + sx * xx + sy * yy, 0.1, name="ramp")


def test_the_floor_push_acts_through_the_centre_of_mass_not_the_pads_centroid():
    # On frictionless pads the loads balance the weight about the centre of mass, so a
    # plane pushes through it: a platform whose CoM is off the marker (the pads'
    # centroid) slides down without turning (with the weight spread evenly it would turn
    # with -(R c) x F), and thrusters whose force passes through the marker turn it with
    # -(R c) x F_thrust alone: the torque its wheel must absorb when they hold it.
    c = np.array([0.03, -0.02])
    data = P.to_dict()
    data["center_of_mass"] = list(c)
    p = Platform.from_dict(data)
    slope = np.array([2e-4, -1e-4])
    push = -p.mass * 9.80665 * slope
    plant = Plant(p, _ramp(*slope))
    plant.reset(np.zeros(7))
    x = plant.advance(CLOSED, 0.0, 2000)
    assert abs(x[2]) < 1e-12 and abs(x[5]) < 1e-12
    assert x[3:5] == pytest.approx(push / p.mass * 2.0, rel=1e-6)
    # The logged floor wrench is the push the platform felt: through the CoM, so about the
    # marker its moment is c x F (the even spread would give zero here), in the plant's log
    # and from Floor.wrench alike.
    felt = np.array([push[0], push[1], c[0] * push[1] - c[1] * push[0]])
    assert plant.floor_wrench == pytest.approx(felt, rel=1e-6)
    assert _ramp(*slope).wrench(x, p) == pytest.approx(felt, rel=1e-6)
    plant.reset(np.zeros(7))
    x = plant.advance(valves(3, 6), 0.0, 100)  # +x from (0, r) and (0, -r): 20 N through the marker
    torque = -(c[0] * 0.0 - c[1] * 20.0)
    assert x[5] == pytest.approx(torque / p.body_inertia * 0.1, rel=1e-3)


def valves(*open_ones: int) -> np.ndarray:
    v = CLOSED.copy()
    v[list(open_ones)] = True
    return v


def test_the_wheel_window_narrows_the_true_wheels_range_and_the_tracker_keeps_the_model():
    """``wheel_speed_window``: the true wheel saturates at the window, each way from its
    start, while the nominal platform (what the tracker is given) keeps 600 rpm."""
    assert reality_spec(reality_section("hardware")).wheel_speed_window == 0.0  # off in the preset
    spec = reality_spec(reality_section({"preset": "hardware", "seed": 2, "wheel_speed_window": 250 * np.pi / 30}))
    true = draw_reality(spec, P, Floor.flat()).platform  # DFKI's 100-600 rpm window, started at 350 rpm
    assert true.wheel.max_speed == spec.wheel_speed_window and P.wheel.max_speed == 62.8
    without = draw_reality(reality_spec(reality_section({"preset": "hardware", "seed": 2, "wheel_speed_window": 0})),
                           P, Floor.flat()).platform
    assert without.wheel.max_speed == 62.8
    assert without.thrusters == true.thrusters and without.center_of_mass == true.center_of_mass  # same draw
    for sign in (1.0, -1.0):  # full torque one way: the rotor stops at the window's end
        plant = Plant(true, Floor.flat())
        plant.reset(np.zeros(7))
        plant.advance(CLOSED, sign * 1.0, 3000)
        assert sign * plant.state[6] == pytest.approx(spec.wheel_speed_window, rel=1e-3)
        assert (plant.stats.wheel_saturated_high_s if sign > 0 else plant.stats.wheel_saturated_low_s) > 1.0
    with pytest.raises(ConfigError, match="wheel_speed_window .* beyond the wheel's speed limit"):
        draw_reality(reality_spec({"wheel_speed_window": 70.0}), P, Floor.flat())


def test_the_hardware_semicircle_passes_the_minimum_near_0_2_half_way():
    """The paper's platform slid into the minimum near (0, 2) and then followed the rest
    of its semicircle: the hardware case passes (0, 2) at mid-run, not at its end."""
    from flatfloor.experiments.reproduce import CASES, HARDWARE_CASES, case_config

    semi = next(c for c in HARDWARE_CASES if c.scenario == "semicircle")
    w = case_config(semi, "paper", 0, {"preset": "hardware", "seed": 0})["waypoints"]
    assert len(w) == 21 and (w[0]["x"], w[0]["y"]) == pytest.approx((0.5, 2.5))
    assert (w[10]["x"], w[10]["y"], w[10]["t"]) == pytest.approx((0.0, 2.0, 50.0), abs=1e-12)
    assert (w[-1]["x"], w[-1]["y"]) == pytest.approx((0.5, 1.5))
    sim = next(c for c in CASES if c.scenario == "semicircle")  # the simulated columns keep the scenario's own
    assert sim.scenario_config() == "semicircle"
    from flatfloor.experiments.reproduce import Case

    with pytest.raises(ConfigError, match="start_angle_deg applies to the circle and the semicircle"):
        Case("line_map", "line", "default", start_angle_deg=90.0)

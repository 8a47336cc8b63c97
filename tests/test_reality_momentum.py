"""The momentum split of a run (flatfloor.sim.reality.momentum): its causes add up to the
platform's change of angular momentum on the plant's own runs, each cause appears only
when its effect is drawn, and wheel friction moves no momentum in or out."""

from __future__ import annotations

import numpy as np
import pytest

from flatfloor import Platform
from flatfloor.experiments.reproduce import HARDWARE_CASES, case_config
from flatfloor.experiments.run import build_setup, run_experiment
from flatfloor.sim.reality.momentum import MOMENTUM_CAUSES, momentum_split

LINE = HARDWARE_CASES[0]


def split_of(seed: int = 4, **reality) -> dict[str, float]:
    """The paper preset's line on the default map, on the ideal reality plus ``reality``."""
    config = case_config(LINE, "paper", 0, {"preset": "ideal", "seed": seed, **reality})
    config["bag"] = {"enabled": False}
    setup = build_setup(config)
    result = run_experiment(config, None, figures=False)
    assert result.metrics["status"] == "ok"
    return momentum_split(result.loop.series, setup.reality.platform, setup.platform)


def scale(split: dict[str, float]) -> float:
    return sum(abs(split[k]) for k in MOMENTUM_CAUSES)


@pytest.fixture(scope="module")
def thrust_side():
    """CoM offset, thrust magnitude and direction errors: no transients, noise or latency."""
    return split_of(com_offset_sigma=0.03, thrust_error_sigma=0.05, direction_error_deg=2.0)


def test_the_causes_add_up_to_the_change_of_angular_momentum(thrust_side):
    s = thrust_side
    # each drawn effect leaves an impulse of the order of the wheel's range (2.95 N m s)
    assert abs(s["CoM lever on thrust"]) > 0.3 and abs(s["thrust-vector errors"]) > 0.2
    assert abs(s["floor"]) > 0.3 and s["thrusters as modelled"] == pytest.approx(0.0, abs=1e-9)
    assert s["valve timing"] == 0.0  # no delays drawn
    assert abs(s["rest"]) < 0.03 * scale(s), s  # the plant's torque is the split's: nothing missing
    assert s["wheel_min"] <= 0.0 <= s["wheel_max"] and s["capacity"] == pytest.approx(0.047 * 62.8)
    # the body's momentum: the heading turned (line seed 4 saturates the wheel), within the
    # platform's whole momentum budget (the wheel's range plus the impulse the run got)
    assert 0.0 < s["body_peak"] < s["capacity"] + scale(s)


def test_without_a_drawn_effect_its_cause_is_zero():
    s = split_of(thrust_error_sigma=0.05)
    assert s["CoM lever on thrust"] == 0.0 and s["valve timing"] == 0.0
    assert abs(s["thrust-vector errors"]) > 0.2
    assert abs(s["rest"]) < 0.03 * scale(s)


def test_valve_timing_is_each_openings_impulse_beyond_its_on_time():
    s = split_of(open_delay=0.012, close_delay=0.008, rise_time=0.005, fall_time=0.010, valve_spread=0.3)
    assert abs(s["valve timing"]) > 0.1
    assert abs(s["rest"]) < 0.1 * scale(s), s  # the rest: the log's 10 ms against 1 ms valve edges


def test_wheel_friction_moves_no_momentum_in_or_out():
    s = split_of(wheel_viscous=0.001, wheel_coulomb=0.02)  # 10x and 4x the hardware preset's
    assert s["thrust-vector errors"] == 0.0 and s["CoM lever on thrust"] == 0.0
    # the rotor spins (friction acts on it all run) yet H changes by the floor's torque alone
    assert max(s["wheel_max"], -s["wheel_min"]) > 0.1
    assert abs(s["rest"]) < 0.03 * scale(s), s


def test_a_split_against_another_layout_is_refused():
    from flatfloor.experiments.run import build_setup as setup_of

    setup = setup_of(case_config(LINE, "paper", 0, None))
    series = {"t": np.arange(3) * 0.01, "x_true": np.zeros((3, 7)), "valves": np.zeros((3, 8)),
              "floor_wrench": np.zeros((3, 3))}
    with pytest.raises(ValueError, match="thrusters"):
        momentum_split(series, Platform.load("hex12"), setup.platform)
    with pytest.raises(ValueError, match="x_true"):
        momentum_split({**series, "x_true": np.zeros((3, 6))}, setup.platform, setup.platform)

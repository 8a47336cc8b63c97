"""MuJoCo plant against the reference plant: same commands, same trajectory.

Tolerances (measured on this machine, then given a margin of 10-20x):

- flat floor, 20 s: both integrate the same equations with classical RK4 and the
  thruster forces turn with the body at every stage in both, so they agree to rounding
  (measured ~1e-15 m); asserted 1e-11 in every state entry.
- default map, 60 s of valve pulses and wheel torque steps (clipped and saturating):
  MuJoCo holds the floor push over a step, evaluated at the predicted mid-step pose,
  where :class:`Plant` re-evaluates it at each RK4 stage. Measured: 2.3e-8 m position,
  6.8e-8 rad heading, 3e-9 m/s velocity (push up to 0.5 N). Asserted 1e-6 m,
  2e-6 rad, 1e-7 m/s. (Holding the start-of-step push instead gave 8.5e-5 m on a
  similar run: the mid-step evaluation is needed.)
- counters (openings, violations, impulse, saturation and clip time) agree exactly.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco", reason="mujoco is not installed (pip install -e '.[viz]')")

from flatfloor.model.floor import Floor  # noqa: E402
from flatfloor.model.platform import Platform  # noqa: E402
from flatfloor.sim.mujoco_plant import MujocoPlant  # noqa: E402
from flatfloor.sim.plant import Plant, PlantConfig  # noqa: E402

P = Platform.default()
PERIOD = 100  # ticks of 1 ms: the command changes every 0.1 s


def pulse_schedule(n_periods: int, seed: int = 7) -> tuple[np.ndarray, np.ndarray]:
    """Valve commands (n_periods, 8) that respect the dwell times (a pulse is 1-3
    periods on, then at least 2 periods off) and wheel torque steps (N m) that include
    a clipped command (2.0 > 1.44) and run the wheel into its speed limit."""
    rng = np.random.default_rng(seed)
    valves = np.zeros((n_periods, 8), dtype=bool)
    for i in range(8):
        k = int(rng.integers(0, 10))
        while k < n_periods:
            on = int(rng.integers(1, 4))
            valves[k : k + on, i] = True
            k += on + 2 + int(rng.integers(0, 12))
    steps = np.array([0.4, -0.6, 2.0, 2.0, 0.0, -1.0])
    tau = steps[(np.arange(n_periods) // 50) % len(steps)]
    return valves, tau


def run_both(floor: Floor, seconds: float, x0: np.ndarray, valves=None, tau=None):
    cfg = PlantConfig(dt=1e-3)
    ref, mj = Plant(P, floor, cfg), MujocoPlant(P, floor, cfg)
    ref.reset(x0)
    mj.reset(x0)
    n = int(round(seconds / (PERIOD * cfg.dt)))
    if valves is None:
        valves, tau = pulse_schedule(n)
    err = np.zeros(7)
    push = np.zeros(3)
    for k in range(n):
        xa = ref.advance(valves[k], tau[k], PERIOD)
        xb = mj.advance(valves[k], tau[k], PERIOD)
        err = np.maximum(err, np.abs(xa - xb))
        push = np.maximum(push, np.abs(ref.floor_wrench))
        np.testing.assert_allclose(mj.floor_wrench, ref.floor_wrench, atol=1e-5)
    ref.max_push = push
    return ref, mj, err


def assert_same_counters(ref, mj):
    a, b = ref.stats, mj.stats
    np.testing.assert_array_equal(a.openings, b.openings)
    np.testing.assert_array_equal(a.valve_violations, b.valve_violations)
    assert a.impulse == pytest.approx(b.impulse, abs=1e-9)
    assert a.wheel_saturated_s == pytest.approx(b.wheel_saturated_s, abs=1e-12)
    assert a.wheel_torque_clipped_s == pytest.approx(b.wheel_torque_clipped_s, abs=1e-12)
    assert ref.tick == mj.tick and ref.time == mj.time
    np.testing.assert_array_equal(ref.valves, mj.valves)


def test_model_mass_and_inertia_match_the_platform():
    import mujoco

    plant = MujocoPlant(P, Floor.flat())
    m = plant.model
    body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "platform")
    rotor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "rotor")
    assert m.body_subtreemass[body] == pytest.approx(P.mass, rel=1e-12)
    assert m.body_inertia[body][2] + m.body_inertia[rotor][2] == pytest.approx(P.inertia, rel=1e-12)
    assert m.body_inertia[rotor][2] == pytest.approx(P.wheel.inertia, rel=1e-12)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 and m.opt.timestep == 1e-3


def test_agrees_with_plant_to_rounding_on_a_flat_floor():
    x0 = np.array([0.3, -0.2, 0.4, 0.01, 0.02, 0.05, 3.0])
    ref, mj, err = run_both(Floor.flat(), 20.0, x0)
    assert err.max() < 1e-11, err
    assert_same_counters(ref, mj)
    assert ref.stats.valve_violations.sum() == 0 and ref.stats.openings.sum() > 50


def test_agrees_with_plant_on_the_default_map_for_60_s():
    x0 = np.array([-1.0, -2.5, 0.3, 0.0, 0.0, 0.01, 5.0])  # ends near (-1.5, -0.25), on the floor
    ref, mj, err = run_both(Floor.default(), 60.0, x0)
    assert err[:2].max() < 1e-6, err
    assert err[2] < 2e-6, err
    assert err[3:5].max() < 1e-7, err
    assert_same_counters(ref, mj)
    s = ref.stats
    assert s.wheel_saturated_s > 0 and s.wheel_torque_clipped_s > 0  # both limits exercised
    assert ref.max_push[:2].max() > 0.3  # the map pushed (N; measured 0.52 N)
    assert np.all(np.abs(ref.state[:2]) < 2.4)  # and the platform stayed on the floor


def test_dwell_time_violations_are_held_and_counted_like_plant():
    # Commands that flip every 50 ms: most switches come too early.
    n = 100
    valves = np.zeros((n, 8), dtype=bool)
    valves[::2, :4] = True
    valves[1::2, 4:] = True
    ref, mj, err = run_both(Floor.flat(), n * 0.1, np.zeros(7), valves, np.zeros(n))
    assert err.max() < 1e-11
    assert_same_counters(ref, mj)
    assert mj.stats.valve_violations.sum() > 0


def test_wheel_torque_conserves_angular_and_linear_momentum():
    plant = MujocoPlant(P, Floor.flat())
    x0 = np.array([0.0, 0.0, 0.0, 0.01, -0.02, 0.1, 0.0])
    plant.reset(x0)
    h0 = P.angular_momentum(x0)
    for tau in (1.0, -1.44, 0.5, 5.0):  # the last one is clipped and saturates the wheel
        x = plant.advance(np.zeros(8, bool), tau, 10000)
        assert P.angular_momentum(x) == pytest.approx(h0, abs=1e-10)
        np.testing.assert_allclose(x[3:5], x0[3:5], atol=1e-14)
    assert x[6] == pytest.approx(P.wheel.max_speed, abs=0.05)
    assert plant.stats.wheel_saturated_s > 0


def test_bad_input_is_refused():
    plant = MujocoPlant(P, Floor.flat())
    with pytest.raises(ValueError, match="valves must be 8 booleans"):
        plant.advance(np.zeros(7, bool), 0.0)
    with pytest.raises(ValueError, match="initial state must be 7 finite numbers"):
        plant.reset(np.zeros(6))
    with pytest.raises(ValueError, match="centre-of-mass offset"):
        MujocoPlant(Platform.from_dict({**P.to_dict(), "center_of_mass": [0.01, 0.0]}), Floor.flat())


def test_both_plants_count_dwell_violations_the_same_way():
    from flatfloor import Platform
    from flatfloor.model.floor import Floor
    from flatfloor.sim.mujoco_plant import MujocoPlant
    from flatfloor.sim.plant import Plant

    platform = Platform.default()
    counts = []
    for cls in (Plant, MujocoPlant):
        plant = cls(platform, Floor.flat())
        plant.reset(np.zeros(7))
        on = np.zeros(8, dtype=bool)
        on[2] = True
        plant.advance(on, 0.0, 30)
        for _ in range(5):  # the same early "close" command, repeated: one violation
            plant.advance(np.zeros(8, dtype=bool), 0.0, 10)
        counts.append((plant.stats.valve_violations.tolist(), plant.stats.impulse))
    assert counts[0] == counts[1]
    assert counts[0][0][2] == 1

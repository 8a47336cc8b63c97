"""Any platform: shipped example files, an optional wheel, layouts refused at load,
Bryson weights, the layout-chosen allocator and the square scenario."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import yaml

from flatfloor import ConfigError, Platform
from flatfloor.control.allocation import (
    BoundedAllocator,
    PairAllocator,
    auto_allocator,
    find_counter_facing_pairs,
)
from flatfloor.control.tvlqr import TVLQRConfig, TVLQRController, discretize_zoh
from flatfloor.control.weights import Tolerances, bryson_weights
from flatfloor.control.wrench_sigma_delta import WrenchSigmaDeltaModulator
from flatfloor.core.interfaces import BuildContext
from flatfloor.core.messages import Estimate
from flatfloor.core.trajectory import Trajectory
from flatfloor.model.floor import Floor
from flatfloor.model.platform import NO_WHEEL, platform_names
from flatfloor.planning.waypoints import scenario_waypoints, square
from flatfloor.sim.sensors import SensorConfig

ESA = Platform.default()


def _ctx(platform: Platform) -> BuildContext:
    return BuildContext(platform, SensorConfig(), 1e-3, Floor.flat())


def _estimate(x=None) -> Estimate:
    return Estimate(0.0, np.zeros(7) if x is None else np.asarray(x, float), np.eye(7), np.zeros(3))


def _without_wheel(platform: Platform) -> Platform:
    data = platform.to_dict()
    data.pop("reaction_wheel")
    return Platform.from_dict(data, source="test")


# ---------------------------------------------------------------------- files and names
def test_shipped_platforms_load_by_short_name_and_by_path(tmp_path):
    assert {"esa_orgl", "freeflyer", "hex12", "nowheel8"} <= set(platform_names())
    ff = Platform.load("freeflyer")
    assert ff.mass == pytest.approx(12.0) and ff.n_thrusters == 8 and ff.has_wheel
    assert Platform.load("hex12").n_thrusters == 12
    assert not Platform.load("nowheel8").has_wheel
    assert Platform.load("default") == Platform.load("esa_orgl") == ESA
    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump(ff.to_dict()))
    assert Platform.load(path) == ff
    with pytest.raises(ConfigError, match="not a shipped platform .*freeflyer"):
        Platform.load("freeflier")


# ---------------------------------------------------------------------- no wheel
def test_a_platform_without_wheel_keeps_the_layout_and_the_wheel_at_rest():
    p = Platform.load("nowheel8")
    assert p.wheel == NO_WHEEL and p.nu == 9 and p.body_inertia == p.inertia
    assert p.u_min[0] == p.u_max[0] == 0.0
    assert np.all(p.wrench_matrix[:, 0] == 0.0)
    x = np.array([0.1, 0.2, 0.3, 0.0, 0.0, 0.05, 0.0])
    u = np.concatenate([[0.7], p.thrust])  # a torque command is ignored, thrusters turn the body
    xdot = p.dynamics(x, u)
    assert xdot[6] == 0.0
    assert xdot[5] == pytest.approx(float(p.wrench_matrix[2, 1:] @ p.thrust) / p.inertia)
    assert "reaction_wheel" not in {k for k, v in p.to_dict().items() if v is not None}
    assert Platform.from_dict(p.to_dict()) == p


# ---------------------------------------------------------------------- refused layouts
def test_a_layout_that_cannot_push_one_way_is_refused_naming_the_direction():
    data = ESA.to_dict()
    data["thrusters"] = [t for t in data["thrusters"] if t["direction"] != [-1.0, 0.0]]  # no -x thruster
    with pytest.raises(ConfigError, match=r"thrusters cannot make a -x force;"):
        Platform.from_dict(data)


def test_torque_of_one_sign_needs_the_wheel():
    data = ESA.to_dict()
    data["thrusters"] = data["thrusters"][::2]  # one of each pair: every torque arm is +r
    assert Platform.from_dict(data).n_thrusters == 4  # the wheel makes the negative torque
    data.pop("reaction_wheel")
    with pytest.raises(ConfigError, match=r"cannot make .*a negative \(clockwise\) torque"):
        Platform.from_dict(data)


def test_the_wrench_check_agrees_with_non_negative_least_squares_on_random_layouts():
    """The exact subset test of missing_wrenches against scipy's NNLS (the check it
    replaced): 400 seeded layouts of 1-9 thrusters, axis-aligned and skew, with and
    without a wheel, covering every count of missing wrenches."""
    import scipy.optimize

    from flatfloor.model.platform import _AXES, missing_wrenches

    rng = np.random.default_rng(7)
    counts = set()
    for _ in range(400):
        layout = []
        for _ in range(int(rng.integers(1, 10))):
            angle = rng.integers(0, 4) * math.pi / 2 if rng.random() < 0.3 else rng.uniform(0, 2 * math.pi)
            layout.append((tuple(rng.normal(size=2) * 0.3), (math.cos(angle), math.sin(angle))))
        wheel = bool(rng.random() < 0.5)
        cols = np.array([(d[0], d[1], p[0] * d[1] - p[1] * d[0]) for p, d in layout]).T
        arms = np.abs(cols[2])[np.abs(cols[2]) > 1e-6]
        cols[2] /= arms.mean() if arms.size else 1.0
        if wheel:
            cols = np.hstack([cols, [[0.0, 0.0], [0.0, 0.0], [1.0, -1.0]]])
        expected = [label for k, label in enumerate(_AXES)
                    if scipy.optimize.nnls(cols, np.eye(3)[k // 2] * (1.0 if k % 2 == 0 else -1.0))[1] > 1e-6]
        got = missing_wrenches(layout, wheel_torque=wheel)
        assert got == expected
        counts.add(len(got))
    assert counts == set(range(7))


# ---------------------------------------------------------------------- Bryson weights
def test_bryson_weights_reproduce_the_esa_tuning_up_to_scale():
    from flatfloor.experiments import resolve_config

    options = {k: v for k, v in resolve_config("circle")["controller"].items() if k.endswith(("_tolerance", "_cost"))}
    tol = Tolerances(**{k.removesuffix("_tolerance"): v for k, v in options.items()})
    q, r = bryson_weights(ESA, tol)
    tuned_q = np.array([15000.0, 15000.0, 5000.0, 20.0, 20.0, 250.0, 0.01])
    tuned_r = np.array([0.1] + [1.0] * 8)
    np.testing.assert_allclose(q[:6] / tuned_q[:6], 0.01, rtol=2e-6)
    np.testing.assert_allclose(r / tuned_r, 0.01, rtol=2e-6)
    # the wheel speed is weighted less than the ESA tuning did (momentum management,
    # docs/tuning.md): Bryson's rule on the preset's tolerance, a fraction of the limit
    assert q[6] == pytest.approx(1.0 / (tol.wheel_speed * ESA.wheel.max_speed) ** 2)
    assert tol.wheel_speed > 1.0
    assert TVLQRConfig().position_tolerance == tol.position  # the class default is the preset's


def test_bryson_weights_follow_each_thrusters_own_limit():
    data = ESA.to_dict()
    data["thrusters"][3]["force"] = 5.0
    q, r = bryson_weights(Platform.from_dict(data), Tolerances(0.1, 0.1, 1.0, 1.0, 1.0, 0.01))
    assert r[4] == pytest.approx(1 / 25.0) and r[1] == pytest.approx(1 / 100.0)
    assert r[0] == pytest.approx(0.01 / 1.44**2) and q[6] == pytest.approx(1 / 62.8**2)
    q, r = bryson_weights(_without_wheel(ESA), Tolerances(0.1, 0.1, 1.0, 1.0, 1.0, 0.01))
    assert q[6] == 0.0


def test_bad_tolerance_is_refused_by_option_name():
    with pytest.raises(ConfigError, match="controller.position_tolerance must be a positive number"):
        TVLQRController(_ctx(ESA), position_tolerance=0.0)
    with pytest.raises(ConfigError, match="controller.Q is given without controller.R: give both"):
        TVLQRController(_ctx(ESA), Q=[1.0] * 7)


def test_explicit_weights_equal_to_the_bryson_ones_give_the_same_gains():
    p = Platform.load("freeflyer")
    q, r = bryson_weights(p, Tolerances(0.08, 0.14, 2.2, 0.63, 1.6, 0.002))
    traj = _hold_trajectory(p)
    bryson = TVLQRController(_ctx(p), rate_hz=50.0, position_tolerance=0.08, angle_tolerance=0.14,
                             velocity_tolerance=2.2, rate_tolerance=0.63, wheel_speed_tolerance=1.6, wheel_cost=0.002)
    explicit = TVLQRController(_ctx(p), rate_hz=50.0, Q=list(100 * q), R=list(100 * r))  # scale is irrelevant
    bryson.reset(traj)
    explicit.reset(traj)
    np.testing.assert_allclose(explicit.gains, bryson.gains, rtol=1e-6, atol=1e-9)


def _hold_trajectory(platform: Platform, seconds: float = 10.0) -> Trajectory:
    t = np.linspace(0.0, seconds, 11)
    x = np.zeros((11, 7))
    x[:, :2] = (0.5, 1.5)
    return Trajectory.from_knots(t, x, np.zeros((11, platform.nu)), platform.dynamics)


@pytest.mark.parametrize("name", ["freeflyer", "nowheel8", "hex12"])
def test_tvlqr_with_bryson_weights_is_stable_on_every_shipped_platform(name):
    p = Platform.load(name)
    ctrl = TVLQRController(_ctx(p), rate_hz=50.0)
    traj = _hold_trajectory(p)
    ctrl.reset(traj)
    a, b = p.jacobians(*traj.sample(0.0))
    ad, bd = discretize_zoh(a, b, 0.02)
    keep = slice(0, 7) if p.has_wheel else slice(0, 6)
    closed = (ad - bd @ ctrl.gains[0])[keep, keep]
    assert np.max(np.abs(np.linalg.eigvals(closed))) < 1.0
    if not p.has_wheel:  # no wheel: no torque command, no feedback from omega_rw
        assert np.all(ctrl.gains[:, 0, :] == 0.0) and np.all(ctrl.gains[:, :, 6] == 0.0)
    # Gains scale with the platform: the closed-loop position bandwidth sqrt(a_max / tol)
    # is the same order on every platform, whatever its mass.
    slowest = np.min(np.abs(np.log(np.abs(np.linalg.eigvals(closed))))) / 0.02
    assert 0.05 < slowest < 2.0


# ---------------------------------------------------------------------- allocators
def test_auto_allocator_picks_pairs_or_bounded_from_the_layout():
    assert isinstance(auto_allocator(_ctx(ESA)), PairAllocator)
    ff = Platform.load("freeflyer")
    assert find_counter_facing_pairs(ff) == [(0, 1), (2, 3), (4, 5), (6, 7)]  # one line of action each
    assert isinstance(auto_allocator(_ctx(ff)), PairAllocator)
    assert isinstance(auto_allocator(_ctx(Platform.load("nowheel8"))), BoundedAllocator)


@pytest.mark.parametrize("name", ["nowheel8", "esa_orgl"])
def test_bounded_allocator_makes_the_wrench_within_the_thrust_limits(name):
    p = Platform.load(name)
    alloc = BoundedAllocator(_ctx(p))
    w = p.wrench_matrix
    rng = np.random.default_rng(4)
    for _ in range(40):
        u = np.concatenate([[0.0], rng.normal(0.0, 0.2, p.n_thrusters) * p.thrust])
        out = alloc.allocate(u, _estimate())
        assert np.all(out[1:] >= 0.0) and np.all(out[1:] <= p.thrust + 1e-12)
        np.testing.assert_allclose(w @ out, w @ u, atol=2e-4 * p.thrust.max())
    # Too large a wrench is scaled down whole: same direction, one thruster at its limit.
    body = np.array([50.0, -20.0, 0.0])
    u = np.concatenate([[0.0], np.linalg.pinv(w[:, 1:]) @ body])
    out = alloc.allocate(u, _estimate())
    made = w[:, 1:] @ out[1:]
    assert np.max(out[1:] / p.thrust) == pytest.approx(1.0)
    np.testing.assert_allclose(made / np.linalg.norm(made), body / np.linalg.norm(body), atol=1e-3)


def test_bounded_allocator_never_fires_opposing_thrusters_on_the_esa_layout():
    alloc = BoundedAllocator(_ctx(ESA))
    rng = np.random.default_rng(1)
    for _ in range(30):
        out = alloc.allocate(np.concatenate([[0.0], rng.normal(0, 2.0, 8)]), _estimate())
        for i, j in find_counter_facing_pairs(ESA):
            assert min(out[1 + i], out[1 + j]) < 1e-3


def test_wrench_sigma_delta_delivers_a_body_force_on_a_layout_without_wheel_or_pairs():
    p = Platform.load("nowheel8")
    ctx = _ctx(p)
    alloc = BoundedAllocator(ctx)
    mod = WrenchSigmaDeltaModulator(ctx, rate_hz=50.0)
    force = np.array([0.15, -0.1, 0.0])
    u = alloc.allocate(np.concatenate([[0.0], np.linalg.pinv(p.wrench_matrix[:, 1:]) @ force]), _estimate())
    delivered = np.zeros(3)
    seconds = 100.0
    for k in range(int(seconds * 50)):
        cmd = mod.modulate(k / 50, u)
        assert cmd.tau == 0.0
        delivered += p.wrench_matrix @ np.concatenate([[cmd.tau], p.thrust * cmd.valves]) / 50
    np.testing.assert_allclose(delivered / seconds, force, atol=0.01)


# ---------------------------------------------------------------------- square
def test_square_turns_ninety_degrees_at_rest_at_each_corner():
    wp = scenario_waypoints("square")
    assert wp.n_segments == 8 and wp.tf - wp.t0 == pytest.approx(120.0)
    assert np.all(wp.states[:, 3:] == 0.0)
    moves = np.diff(wp.states[:, :3], axis=0)
    for k, step in enumerate(moves):
        if k % 2 == 0:  # a side: 1 m along the heading, no turn
            heading = wp.states[k, 2]
            np.testing.assert_allclose(step[:2], [math.cos(heading), math.sin(heading)], atol=1e-12)
            assert step[2] == 0.0
        else:  # a corner: turn on the spot
            np.testing.assert_allclose(step, [0.0, 0.0, math.pi / 2], atol=1e-12)
    np.testing.assert_allclose(wp.states[-1, :2], wp.states[0, :2], atol=1e-12)
    cw = square(direction=-1)
    assert cw.states[-1, 2] == pytest.approx(-2 * math.pi)
    with pytest.raises(ConfigError, match="square: side must be positive"):
        square(side=0.0)


# ---------------------------------------------------------------------- paper comparison
def test_only_the_esa_platform_is_compared_with_table_2():
    from flatfloor.viz.report import no_paper_case_reason, paper_case

    esa_run = {"scenario": "circle", "floor": "flat", "platform": ESA.to_dict()}  # as a run folder records it
    assert paper_case(esa_run)[0] == "circle_flat"
    assert paper_case({"scenario": "line", "platform": "esa_orgl"})[0] == "line_map"
    ff_run = {"scenario": "circle", "floor": "flat", "platform": Platform.load("freeflyer").to_dict()}
    assert paper_case(ff_run) is None
    assert re.search(r"platform 'small free-flyer.*12 kg.*not the paper's ESA platform", no_paper_case_reason(ff_run))
    heavier = ESA.to_dict()
    heavier["mass"] = 230.0
    assert paper_case({"scenario": "circle", "platform": heavier}) is None
    assert "none of the paper's cases" in no_paper_case_reason({"scenario": "square", "floor": "default"})


# ---------------------------------------------------------------------- floor push for the platform
def _push_figures(text: str) -> list[float]:
    line = next(s for s in text.splitlines() if s.startswith("push along the generator's circle"))
    return [float(v) for v in re.findall(r"(?:rms|max) ([0-9.e+-]+) N\b", line)]


def test_floor_info_quotes_the_push_for_the_platform_given(capsys, tmp_path):
    from flatfloor.cli import main as cli_main

    assert cli_main(["floor", "info"]) == 0
    esa_text = capsys.readouterr().out
    assert "(221.67 kg)" in esa_text
    esa = _push_figures(esa_text)
    assert esa[0] == pytest.approx(0.553, abs=0.002)  # the map generator's own figure for this platform
    half = ESA.to_dict()
    half["mass"] = ESA.mass / 2
    path = tmp_path / "half.yaml"
    path.write_text(yaml.safe_dump(half))
    assert cli_main(["floor", "info", "--platform", str(path)]) == 0
    half_text = capsys.readouterr().out
    assert "(110.835 kg)" in half_text and "push_rms_N" not in half_text
    np.testing.assert_allclose(_push_figures(half_text), np.array(esa) / 2, rtol=0.01)  # m g |slope|
    assert cli_main(["floor", "info", "--platform", "freeflyer"]) == 0
    assert "(12 kg)" in capsys.readouterr().out
    assert cli_main(["floor", "info", "--platform", "nope"]) == 2
    assert "not a shipped platform" in capsys.readouterr().err

"""Counter-facing pairs within a physical tolerance: an identified (or measured) platform
file, whose directions and mounts are never exact, keeps its pairs and the `auto`
allocator's choice of the pair allocator; a thruster misaligned beyond the tolerance, or
off its partner's line of action, is no pair."""

from __future__ import annotations

import math

import numpy as np

from flatfloor.control.allocation import (
    PAIR_ANGLE_TOL_DEG,
    PAIR_OFFSET_TOL,
    BoundedAllocator,
    PairAllocator,
    auto_allocator,
    find_counter_facing_pairs,
)
from flatfloor.core.interfaces import BuildContext
from flatfloor.model.floor import Floor
from flatfloor.model.platform import Platform
from flatfloor.sim.sensors import SensorConfig

ESA = Platform.default()
ESA_PAIRS = [(0, 1), (2, 3), (4, 5), (6, 7)]


def _edited(turn_deg: dict[int, float] | None = None, shift: dict[int, float] | None = None,
            com: tuple[float, float] = (0.0, 0.0)) -> Platform:
    """The ESA platform with thrusters turned (deg) or moved across their line of action (m)."""
    d = ESA.to_dict()
    d["center_of_mass"] = list(com)
    for i, t in enumerate(d["thrusters"]):
        a = math.atan2(t["direction"][1], t["direction"][0])
        if turn_deg and i in turn_deg:
            a += math.radians(turn_deg[i])
            t["direction"] = [math.cos(a), math.sin(a)]
        if shift and i in shift:  # perpendicular to the force: the line of action moves
            t["position"] = [t["position"][0] - math.sin(a) * shift[i], t["position"][1] + math.cos(a) * shift[i]]
    return Platform.from_dict(d, source="test")


def _auto(platform: Platform):
    return auto_allocator(BuildContext(platform, SensorConfig(), 1e-3, Floor.flat()))


def test_exact_pairs_unchanged():
    assert find_counter_facing_pairs(ESA) == ESA_PAIRS
    assert isinstance(_auto(ESA), PairAllocator)


def test_identified_like_file_keeps_its_pairs():
    """Directions off by up to 1 deg, lines of action by up to 4 mm, a centre of mass
    off the marker: every pair found, and `auto` still picks the pair allocator."""
    rng = np.random.default_rng(3)
    turns = {i: float(v) for i, v in enumerate(rng.uniform(-1.0, 1.0, 8))}
    shifts = {i: float(v) for i, v in enumerate(rng.uniform(-0.002, 0.002, 8))}
    p = _edited(turns, shifts, com=(0.004, -0.003))
    assert find_counter_facing_pairs(p) == ESA_PAIRS
    assert isinstance(_auto(p), PairAllocator)


def test_misaligned_beyond_tolerance_is_no_pair():
    over = PAIR_ANGLE_TOL_DEG + 0.5
    p = _edited({2: over / 2 + 0.01, 3: -over / 2})  # the pair's directions differ by `over` from opposite
    assert (2, 3) not in find_counter_facing_pairs(p)
    assert isinstance(_auto(p), BoundedAllocator)
    within = _edited({2: 0.45 * PAIR_ANGLE_TOL_DEG, 3: -0.45 * PAIR_ANGLE_TOL_DEG})
    assert find_counter_facing_pairs(within) == ESA_PAIRS


def test_off_the_line_of_action_is_no_pair():
    assert (4, 5) not in find_counter_facing_pairs(_edited(shift={5: 1.5 * PAIR_OFFSET_TOL}))
    assert find_counter_facing_pairs(_edited(shift={5: 0.8 * PAIR_OFFSET_TOL})) == ESA_PAIRS


def test_tolerances_are_arguments():
    p = _edited({0: 0.5})
    assert (0, 1) in find_counter_facing_pairs(p)
    assert (0, 1) not in find_counter_facing_pairs(p, angle_tol_deg=0.1)
    assert find_counter_facing_pairs(ESA, angle_tol_deg=0.0, offset_tol=0.0) == ESA_PAIRS


def test_closest_partner_wins():
    """Two thrusters facing one within tolerance: it pairs with the better aligned one."""
    d = ESA.to_dict()
    t0 = d["thrusters"][0]
    a = math.atan2(-t0["direction"][1], -t0["direction"][0])
    for k, turn in ((1, 2.0), (3, 0.2)):  # thruster 3 moved onto thruster 0's mount, nearly opposite
        d["thrusters"][k]["position"] = list(t0["position"])
        d["thrusters"][k]["direction"] = [math.cos(a + math.radians(turn)), math.sin(a + math.radians(turn))]
    pairs = find_counter_facing_pairs(Platform.from_dict(d, source="test"))
    assert (0, 3) in pairs and all(0 not in pr or pr == (0, 3) for pr in pairs)

"""The conformance checker passes every built-in component and catches broken plug-ins."""

from __future__ import annotations

import numpy as np
import pytest

from flatfloor.core.messages import ValveCommand
from flatfloor.system.checks import check_component

BUILT_INS = [
    ("controller", {"name": "tvlqr", "rate_hz": 10}),
    ("controller", {"name": "tvlqr", "rate_hz": 50, "disturbance_feedforward": True}),
    ("allocator", {"name": "clip"}),
    ("allocator", {"name": "pairs"}),
    ("allocator", {"name": "nnls"}),
    ("allocator", {"name": "bounded"}),
    ("allocator", {"name": "auto"}),
    ("modulator", {"name": "sigma_delta", "rate_hz": 10}),
    ("modulator", {"name": "sigma_delta", "rate_hz": 50, "pairs": True}),
    ("modulator", {"name": "wrench_sigma_delta", "rate_hz": 50}),
    ("modulator", {"name": "excitation", "rate_hz": 50,
                   "program": [{"start": 0.5, "stop": 0.9, "thrusters": [2]}, {"start": 1.0, "stop": 2.0, "tau": 0.2}]}),
    ("observer", {"name": "kalman"}),
    ("observer", {"name": "kalman", "estimate_disturbance": True, "use_velocity": False}),
    ("observer", {"name": "raw"}),
]


@pytest.mark.parametrize("kind, section", BUILT_INS, ids=lambda v: v if isinstance(v, str) else v["name"])
def test_built_in_components_conform(kind, section):
    assert check_component(kind, section) == []


class ChatteringModulator:
    """Opens and closes every valve on alternate periods: breaks the dwell times."""

    def __init__(self, context):
        self.rate_hz = 50.0
        self.k = 0
        self.n = context.platform.n_thrusters

    def reset(self):
        self.k = 0

    def modulate(self, t, u):
        self.k += 1
        return ValveCommand(np.full(self.n, self.k % 2 == 0), 0.0)


_shared = np.random.default_rng(0)


class GlobalNoiseController:
    """Uses a module-level generator: two instances disagree."""

    rate_hz = 10.0

    def __init__(self, context):
        self.nu = context.platform.nu

    def reset(self, trajectory):
        pass

    def command(self, t, estimate):
        return np.abs(_shared.normal(size=self.nu))


class WrongShapeAllocator:
    def __init__(self, context):
        pass

    def reset(self):
        pass

    def allocate(self, u, estimate):
        return u[:3]


@pytest.mark.parametrize(
    "kind, name, message",
    [
        ("modulator", "ChatteringModulator", "switched faster than the valve dwell times allow"),
        ("controller", "GlobalNoiseController", "two instances given the same inputs gave different outputs"),
        ("allocator", "WrongShapeAllocator", r"has shape \(3,\), expected \(9,\)"),
    ],
)
def test_broken_plugins_are_caught(kind, name, message):
    problems = check_component(kind, {"name": f"tests.test_checks:{name}"})
    assert problems and any(__import__("re").search(message, p) for p in problems), problems

"""Names of the state and input vectors (the paper's eqs. (1) and (2)).

Index the vectors through these names rather than bare numbers::

    x[X.theta], u[U.tau]
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

STATE_NAMES: tuple[str, ...] = ("x", "y", "theta", "xdot", "ydot", "thetadot", "omega_rw")
"""State ``x = [x, y, theta, xdot, ydot, thetadot, omega_rw]`` (m, m, rad, m/s, m/s,
rad/s, rad/s). ``omega_rw`` is the wheel speed relative to the body (what the encoder
measures)."""

STATE_UNITS: tuple[str, ...] = ("m", "m", "rad", "m/s", "m/s", "rad/s", "rad/s")

NX = len(STATE_NAMES)


class _StateIndex(NamedTuple):
    x: int = 0
    y: int = 1
    theta: int = 2
    xdot: int = 3
    ydot: int = 4
    thetadot: int = 5
    omega_rw: int = 6


class _InputIndex(NamedTuple):
    tau: int = 0
    first_thruster: int = 1


X = _StateIndex()
"""Indices into the state vector, by name."""

U = _InputIndex()
"""Indices into the input vector ``u = [tau, f_0, ..., f_{n-1}]``: wheel motor torque
(N m), then thruster forces (N)."""


def input_names(n_thrusters: int) -> tuple[str, ...]:
    """Names of the input vector for a platform with ``n_thrusters`` thrusters."""
    return ("tau",) + tuple(f"f_{i}" for i in range(n_thrusters))


def wrap_angle(angle: ArrayLike) -> np.ndarray:
    """Wrap an angle (rad, scalar or array) to ``[-pi, pi)``."""
    return np.asarray((np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi)

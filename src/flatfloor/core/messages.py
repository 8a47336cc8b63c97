"""The messages the loop's blocks exchange: a measurement, an estimate, a valve command.

Each has an obvious ROS 2 counterpart (see :mod:`flatfloor.ros.codec`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Measurement", "Estimate", "ValveCommand"]


@dataclass(frozen=True)
class Measurement:
    """One sample of the sensors: ``y = x + v`` (paper eq. (4)), at time ``t`` (s).

    ``y`` has the state's order and units, shape (7,); its angle is wrapped.
    """

    t: float
    y: np.ndarray


@dataclass(frozen=True)
class Estimate:
    """Observer output.

    Attributes
    ----------
    t : float
        Time of the estimate (s).
    x : (7,) array
        Estimated state, paper order (theta unwrapped, continuous).
    covariance : (7, 7) array
        Covariance of ``x``.
    disturbance : (3,) array
        Estimated external world wrench ``[F_x, F_y, M_z]`` (N, N, N m), e.g. the
        floor's push; zeros when the observer does not estimate it.
    """

    t: float
    x: np.ndarray
    covariance: np.ndarray
    disturbance: np.ndarray


@dataclass(frozen=True)
class ValveCommand:
    """Modulator output: what goes to the hardware.

    ``valves`` (n,) bool: open/closed per thruster; ``tau`` wheel motor torque (N m).
    """

    valves: np.ndarray
    tau: float

"""The messages the loop's blocks exchange: a measurement, an estimate, a valve command.

Each has an obvious ROS 2 counterpart (see :mod:`flatfloor.ros.codec`).

The three the loop makes at every tick (:class:`Measurement`, :class:`Estimate`,
:class:`ValveCommand`) are frozen dataclasses with their own ``__init__``, which fills
the instance's ``__dict__`` directly: the generated frozen one calls
``object.__setattr__`` per field, about twice the cost (``python -m timeit -s "from
flatfloor.core.messages import Estimate; import numpy as np; a = np.zeros(3)"
"Estimate(1.0, a, a, a)"``: 1.08 against 2.24 us on a loaded machine; some 50 000
messages in the 200 s circle). Same fields, same immutability, ``repr``, equality and
:func:`dataclasses.replace`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

__all__ = ["Measurement", "Estimate", "ValveCommand", "ThrusterHealth", "FaultDetection", "Y_CHANNELS"]


@dataclass(frozen=True, init=False)
class Measurement:
    """One sample of the sensor suite at time ``t`` (s).

    Attributes
    ----------
    t : float
        Sample time (s).
    y : (7,) array
        Mocap pose and velocity and the encoder's wheel speed, ``y = x + v`` (paper
        eq. (4)) in the state's order and units; the angle is wrapped. Each entry holds
        its sensor's latest sample, so with a sensor slower than the suite an entry may
        be held from an earlier call: ``channels`` says which are fresh.
    channels : mapping of str to array, or None
        The channels sampled *at this call* (fresh), by name: ``"pose"`` (3,) and
        ``"velocity"`` (3,) from mocap, ``"wheel_speed"`` (1,) from the encoder,
        ``"gyro"`` (1,) and ``"accel"`` (2,) from the IMU, and any plug-in sensor's.
        A channel absent here was not sampled now (a slower sensor, or an IMU's first
        call, which has no increment yet). None (the default, for producers that only
        know ``y``, such as a ROS subscriber) means every entry of ``y`` is fresh.
    """

    t: float
    y: np.ndarray
    channels: Mapping[str, np.ndarray] | None = None

    def __init__(self, t: float, y: np.ndarray, channels: Mapping[str, np.ndarray] | None = None) -> None:
        fields = self.__dict__  # frozen: the fields are set once, here (module notes)
        fields["t"], fields["y"], fields["channels"] = t, y, channels

    def fresh(self, name: str) -> bool:
        """True when channel ``name`` was sampled at this call (``y``'s channels always,
        when ``channels`` is None)."""
        if self.channels is None:
            return name in Y_CHANNELS
        return name in self.channels


#: The channels that make up ``Measurement.y``, with the state entries each fills.
Y_CHANNELS: dict[str, tuple[int, ...]] = {"pose": (0, 1, 2), "velocity": (3, 4, 5), "wheel_speed": (6,)}


@dataclass(frozen=True, init=False)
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

    def __init__(self, t: float, x: np.ndarray, covariance: np.ndarray, disturbance: np.ndarray) -> None:
        fields = self.__dict__  # frozen: the fields are set once, here (module notes)
        fields["t"], fields["x"], fields["covariance"], fields["disturbance"] = t, x, covariance, disturbance


@dataclass(frozen=True, init=False)
class ValveCommand:
    """Modulator output: what goes to the hardware.

    ``valves`` (n,) bool: open/closed per thruster; ``tau`` wheel motor torque (N m).
    """

    valves: np.ndarray
    tau: float

    def __init__(self, valves: np.ndarray, tau: float) -> None:
        fields = self.__dict__  # frozen: the fields are set once, here (module notes)
        fields["valves"], fields["tau"] = valves, tau


@dataclass(frozen=True)
class ThrusterHealth:
    """What the tracker believes of its thrusters (a fault detector's output).

    ``efficiency`` (n,) float: the share of its nominal thrust a thruster gives when
    opened (1 healthy, a weak thruster's scale, 0 stuck closed); ``stuck_open`` (n,)
    bool: the valve is open whatever the command (a constant wrench to counter).
    Components with a ``set_health(health)`` method (allocator, modulator, observer)
    reconfigure on it.
    """

    efficiency: np.ndarray
    stuck_open: np.ndarray

    @classmethod
    def nominal(cls, n: int) -> ThrusterHealth:
        """All ``n`` thrusters healthy."""
        return cls(np.ones(n), np.zeros(n, dtype=bool))

    @property
    def usable(self) -> np.ndarray:
        """(n,) bool: thrusters the tracker may command (neither stuck nor dead)."""
        usable: np.ndarray = (np.asarray(self.efficiency) > 0.0) & ~np.asarray(self.stuck_open, dtype=bool)
        return usable

    @property
    def healthy(self) -> bool:
        """True when every thruster is as the model says."""
        return bool(np.all(self.efficiency == 1.0) and not np.any(self.stuck_open))


@dataclass(frozen=True)
class FaultDetection:
    """A thruster fault a detector declared: thruster index ``thruster`` and ``name``,
    ``mode`` (``stuck_closed``, ``stuck_open``, ``weak``), the time it was declared
    ``t_detected`` (s), the time its evidence first became significant ``t_onset`` (s),
    and a weak thruster's estimated thrust factor ``scale`` (else None)."""

    thruster: int
    name: str
    mode: str
    t_detected: float
    t_onset: float
    scale: float | None = None

"""The interfaces of the tracker's components (the paper's Fig. 4), and the messages
they exchange.

Every block has one job and one step verb, so the loop reads like the block diagram::

    estimate = observer.update(measurement)            # at the mocap rate
    u        = controller.command(t, estimate)         # continuous [tau, f_0..f_n-1]
    u        = allocator.allocate(u, estimate)         # optional: body wrench -> thrusters
    command  = modulator.modulate(t, u, estimate)      # valves (n bools) + wheel torque
    observer.predict(dt, command)                      # with the input actually applied

Every component is built as ``cls(context, **options)``, where ``context`` is a
:class:`BuildContext` (the platform, the sensor config, the plant step) and
``options`` are the keys of its config section. A user's own component implements the
same methods (structural typing, no base class needed) and is named in the config by
entry point or dotted path; see :mod:`flatfloor.system.registry`.

Sensors are blocks too (:class:`Sensor`): each declares its rate and named channels and
draws from its own generator; :class:`flatfloor.sim.sensors.Sensors` composes them into
the :class:`~flatfloor.core.messages.Measurement` the loop hands the observer.
:func:`flatfloor.system.checks.check_component` (``flatfloor check``) runs the
conformance checks every built-in passes on any implementation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from flatfloor.core.messages import Estimate, FaultDetection, Measurement, ThrusterHealth, ValveCommand

if TYPE_CHECKING:  # annotations only: core sits below model and sim
    from flatfloor.core.trajectory import Trajectory
    from flatfloor.model.platform import Platform
    from flatfloor.sim.sensors.config import SensorConfig

__all__ = ["DEFAULT_PLANT_DT", "BuildContext", "Channel", "Sensor", "Estimate", "ValveCommand", "Controller", "Allocator", "Modulator", "Observer",
           "FaultDetector"]


DEFAULT_PLANT_DT = 1e-3
"""The plant's base step (s) when a config does not give ``plant.dt``: 1 kHz. The one
home of this default (``PlantConfig.dt`` and :class:`BuildContext` use it)."""


@dataclass(frozen=True)
class BuildContext:
    """What every component is built with: the platform model, the sensors'
    configuration (rates and sigmas, for observers), the plant base step (s) and the
    floor (for planners' position bounds; None = the default floor's area)."""

    platform: Platform
    sensors: SensorConfig
    plant_dt: float = DEFAULT_PLANT_DT
    floor: Any = None


@dataclass(frozen=True)
class Channel:
    """One named output of a sensor: ``name``, ``unit`` (SI, e.g. ``"rad/s"``) and
    ``size`` (entries per sample)."""

    name: str
    unit: str
    size: int


@runtime_checkable
class Sensor(Protocol):
    """A sensor: noisy samples of the true state at its own rate.

    Built as ``cls(config, rng)`` with its own :class:`numpy.random.Generator`
    (:class:`flatfloor.sim.streams.RandomStreams` hands each one a separate stream), so
    one sensor's draws never shift another's. ``rate_hz`` must divide the suite's rate
    (``sensors.rate_hz``); the suite calls :meth:`measure` at every multiple of its period.
    """

    rate_hz: float
    channels: tuple[Channel, ...]

    def measure(self, t: float, x: np.ndarray) -> dict[str, np.ndarray]:
        """Sample at time ``t`` (s) given the true state ``x`` (7,): a value of shape
        ``(channel.size,)`` per channel, or an empty dict when there is none yet (an
        IMU's first call)."""


@runtime_checkable
class Controller(Protocol):
    """Feedback controller: estimate in, continuous input ``u`` (nu,) out."""

    rate_hz: float

    def reset(self, trajectory: Trajectory) -> None:
        """Prepare to track ``trajectory`` (a :class:`flatfloor.core.trajectory.Trajectory`)."""

    def command(self, t: float, estimate: Estimate) -> np.ndarray:
        """Continuous input ``[tau, f_0, ..., f_{n-1}]`` at time ``t`` (s)."""


@runtime_checkable
class Allocator(Protocol):
    """Maps a continuous input onto realisable thrusts (non-negative, within limits)."""

    def reset(self) -> None: ...

    def allocate(self, u: np.ndarray, estimate: Estimate) -> np.ndarray:
        """Input ``u`` (nu,) -> input (nu,) with each thrust in ``[0, f_max]``."""


@runtime_checkable
class Modulator(Protocol):
    """Continuous thrusts -> binary valve states; wheel torque through within limits."""

    rate_hz: float

    def reset(self) -> None: ...

    def modulate(self, t: float, u: np.ndarray) -> ValveCommand: ...


@runtime_checkable
class Observer(Protocol):
    """State estimator from measurements and the inputs actually applied."""

    def reset(self, measurement: Measurement) -> Estimate:
        """Start from a first measurement."""

    def predict(self, dt: float, command: ValveCommand) -> Estimate:
        """Propagate by ``dt`` seconds with ``command`` held."""

    def update(self, measurement: Measurement) -> Estimate:
        """Fuse one measurement."""


@runtime_checkable
class FaultDetector(Protocol):
    """Thruster fault detector: fed the commands applied (as the observer) and, at
    ``rate_hz``, the measurement and the estimate; declares faults and keeps the
    thrusters' believed :class:`~flatfloor.core.messages.ThrusterHealth`."""

    rate_hz: float

    def reset(self, measurement: Measurement) -> None:
        """Start from a first measurement, every thruster believed healthy."""

    def predict(self, dt: float, command: ValveCommand) -> None:
        """An interval of ``dt`` seconds with ``command`` held."""

    def update(self, t: float, measurement: Measurement, estimate: Estimate | None) -> list[FaultDetection]:
        """Fuse a measurement at time ``t`` (s); the faults declared now."""

    @property
    def health(self) -> ThrusterHealth:
        """The thrusters' health believed now."""

"""The sensor suite: the sensors of a run composed into one :class:`Measurement` per call."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from flatfloor.core.errors import ConfigError
from flatfloor.core.interfaces import Sensor
from flatfloor.core.messages import Y_CHANNELS, Measurement
from flatfloor.core.signals import NX
from flatfloor.sim.sensors.config import SensorConfig, decimation, samples_at
from flatfloor.sim.sensors.encoder import Encoder
from flatfloor.sim.sensors.frame import add_noise
from flatfloor.sim.sensors.imu import GravityField, Imu
from flatfloor.sim.sensors.mocap import Mocap
from flatfloor.sim.streams import RandomStreams

if TYPE_CHECKING:
    from flatfloor.sim.reality.draw import MocapEffects

__all__ = ["Sensors"]


class Sensors:
    """Mocap, encoder, the IMU when enabled, and any plug-in sensors, sampled together.

    The loop calls :meth:`measure` once per suite period (``config.rate_hz``), the
    first time at the run's start. A sensor whose rate is the suite's divided by ``k``
    samples at calls ``0, k, 2k, ...``. The common case, the mocap (ideal or with a
    reality's effects) and the encoder at every call and no other sensor, runs as one
    compiled call a frame (:mod:`flatfloor.sim.sensors.frame`): the values of sampling
    them one by one, bit for bit.

    Parameters
    ----------
    config : SensorConfig
    rng : RandomStreams or numpy.random.Generator
        The run's random streams: each sensor draws from its own named stream
        (``mocap``, ``encoder``, ``imu``). A generator stands for the streams of the
        seed it was made from (``default_rng(s)`` = ``RandomStreams(s)``).
    gravity : callable, optional
        In-plane gravity at a true state, for the IMU's accelerometer
        (:data:`flatfloor.sim.sensors.imu.GravityField`); None = level floor.
    extra : sequence of (name, Sensor)
        Plug-in sensors (:class:`flatfloor.core.interfaces.Sensor`), built by the
        caller with their own generators; their channels appear in
        ``Measurement.channels`` under their names.
    mocap_effects : MocapEffects, optional
        A drawn reality's motion-capture latency, dropouts and outliers (stream
        ``mocap_gaps``).
    """

    def __init__(
        self,
        config: SensorConfig,
        rng: RandomStreams | np.random.Generator,
        *,
        gravity: GravityField | None = None,
        extra: Sequence[tuple[str, Sensor]] = (),
        mocap_effects: MocapEffects | None = None,
    ) -> None:
        self.config = config
        self.streams = rng if isinstance(rng, RandomStreams) else RandomStreams.from_generator(rng)
        parts: list[tuple[str, Sensor]] = [
            ("mocap", Mocap(config, self.streams.generator("mocap"), mocap_effects,
                            self.streams.generator("mocap_gaps") if mocap_effects is not None else None)),
            ("encoder", Encoder(config, self.streams.generator("encoder"))),
        ]
        if config.imu.enabled:
            rate = config.imu.rate_hz or config.rate_hz
            parts.append(("imu", Imu(config.imu, self.streams.generator("imu"), rate, gravity)))
        parts.extend(extra)
        self.sensors: dict[str, Sensor] = {}
        self._every: dict[str, int] = {}
        names: set[str] = set()
        for name, sensor in parts:
            if name in self.sensors:
                raise ConfigError(f"two sensors are named {name!r}; give each plug-in sensor its own name")
            for channel in sensor.channels:
                if channel.name in names:
                    raise ConfigError(f"sensor {name!r}: channel {channel.name!r} is already produced by another sensor")
                names.add(channel.name)
            self.sensors[name] = sensor
            self._every[name] = decimation(f"sensor {name!r} rate_hz", sensor.rate_hz, config.rate_hz)
        self._y = np.zeros(NX)
        self._calls = 0
        # Y_CHANNELS' rows are contiguous: slices, not index lists, on the hot path.
        self._y_slices = [(name, slice(rows[0], rows[-1] + 1)) for name, rows in Y_CHANNELS.items()]
        self._schedule = [(sensor, self._every[name]) for name, sensor in self.sensors.items()]
        self._frames = self._common_frames()

    def _common_frames(self) -> Frames | None:
        """The one-call frames of the common case (:mod:`flatfloor.sim.sensors.frame`):
        the mocap and the encoder, both at every call, and no other sensor."""
        mocap, encoder = self.sensors["mocap"], self.sensors["encoder"]
        if (len(self.sensors) != 2 or type(mocap) is not Mocap or type(encoder) is not Encoder
                or self._every["mocap"] != 1 or self._every["encoder"] != 1
                or mocap.noise.block != encoder.noise.block):
            return None
        # the frame is y in the state's order, mocap's channels then the encoder's
        names = [c.name for c in (*mocap.channels, *encoder.channels)]
        if names != list(Y_CHANNELS) or [i for rows in Y_CHANNELS.values() for i in rows] != list(range(NX)):
            return None
        return Frames(mocap, encoder)

    @property
    def rate_hz(self) -> float:
        """The suite's rate (Hz), the loop's measure period."""
        return self.config.rate_hz

    @property
    def channels(self) -> dict[str, tuple]:
        """Every channel of the suite: name -> (sensor name, unit, size)."""
        return {c.name: (name, c.unit, c.size) for name, s in self.sensors.items() for c in s.channels}

    def measure(self, t: float, x: np.ndarray) -> Measurement:
        """Sample every sensor due at this call from the true state ``x`` (7,) at ``t`` (s).

        ``Measurement.channels`` holds the channels sampled now; ``Measurement.y`` the
        latest mocap and encoder values (held between their samples).
        """
        frames = self._frames
        if frames is not None:
            y = frames.next(x, self._y)
            if y is not None:  # the common frame in one call; channels are views of y
                self._calls += 1
                self._y = y
                (pose, p), (velocity, v), (wheel, w) = self._y_slices
                if frames.lost:  # a dropout: the mocap's entries held, only the wheel speed fresh
                    return Measurement(t, y, {wheel: y[w]})
                return Measurement(t, y, {pose: y[p], velocity: y[v], wheel: y[w]})
        fresh: dict[str, np.ndarray] = {}
        calls = self._calls
        for sensor, every in self._schedule:
            if samples_at(calls, every):
                fresh.update(sensor.measure(t, x))
        self._calls = calls + 1
        y = self._y.copy()  # the last y with the fresh channels written over (a new array: the last was handed out)
        for name, rows in self._y_slices:
            part = fresh.get(name)
            if part is not None:
                y[rows] = part
        self._y = y
        return Measurement(t, y, fresh)


class Frames:
    """Frames of the mocap (noise width 6, effects or none) and the encoder (width 1),
    both sampled at every frame; see :mod:`flatfloor.sim.sensors.frame`.

    Parameters
    ----------
    mocap : Mocap
    encoder : Encoder
        The two sensors, their noise blocks of one size.
    """

    def __init__(self, mocap: Mocap, encoder: Encoder) -> None:
        if mocap.noise.scale.size != 6 or encoder.noise.scale.size != 1 or mocap.noise.block != encoder.noise.block:
            raise ValueError("Frames needs the mocap's six-wide and the encoder's one-wide noise blocks of one size")
        self._mocap, self._encoder = mocap, encoder
        self._real = mocap.effects is not None
        self._rows = np.empty((0, 7))
        self._n = self._k = 0
        self.lost = False
        """Whether the last frame's mocap was lost (a dropout): its ``y[:6]`` is held."""

    def next(self, x: np.ndarray, held: np.ndarray) -> np.ndarray | None:
        """The next frame's ``y`` (7,) from the true state ``x`` (7,), ``held`` (7,) the
        last frame's (for a lost mocap frame): a new row each call (handed out, never
        written again); None when the sensors' blocks are out of step (the caller
        samples them one by one)."""
        k = self._k
        if k == self._n:
            if not self._join():
                return None
            k = 0
        self._k = k + 1
        y = self._rows[k]
        if self._real:
            self.lost = self._mocap.apply_effects(y, x, held)
        else:
            add_noise(y, x)
        return y

    def _join(self) -> bool:
        """Claim the two sensors' unread noise as one ``(n, 7)`` block (a copy: the
        frames write into it); False when their blocks are out of step."""
        mocap, encoder = self._mocap.noise, self._encoder.noise
        if mocap.unread != encoder.unread:
            return False
        self._rows = np.concatenate((mocap.claim(), encoder.claim()), axis=1)
        self._n, self._k = len(self._rows), 0
        return True

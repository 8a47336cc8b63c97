"""Motion capture: pose and velocity with AWGN (paper section 3.1).

Position and linear velocity get 2-D noise added in the plane, the angular velocity
additive noise, and the orientation is perturbed the way the paper does it: a noise
angle is turned into a unit quaternion about z and composed with the true orientation,
so the measured angle stays on the circle (wrapped to [-pi, pi)).

A drawn reality (:class:`flatfloor.sim.reality.MocapEffects`) adds what real motion
capture does beyond noise, from its own stream (``mocap_gaps``), so the noise draws
stay those of the ideal sensor:

- **latency**: each frame reports the state of ``round(latency * rate)`` frames ago;
- **dropouts**: frames are lost in bursts (a two-state Markov chain: a burst starts
  with probability ``rate / (burst (1 - rate))`` and ends with ``1 / burst`` per frame,
  so the long-run loss is ``rate`` with a mean burst of ``burst`` frames). A lost
  frame has no channels: the observer coasts on its prediction;
- **outliers**: a fraction of frames gets a gross pose error (normal, the outlier
  sigmas), e.g. a marker swapped or a reflection.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from flatfloor.core.interfaces import Channel
from flatfloor.sim.sensors.config import SensorConfig
from flatfloor.sim.sensors.frame import add_noise, mocap_frame
from flatfloor.sim.streams import NormalBlocks, UniformBlocks

if TYPE_CHECKING:
    from flatfloor.sim.reality.draw import MocapEffects

__all__ = ["Mocap"]

_NO_GROSS = np.zeros(3)
_NOTHING = np.zeros(0)


class Mocap:
    """Motion-capture pose ``[x, y, theta]`` and velocity ``[xdot, ydot, thetadot]``.

    Parameters
    ----------
    config : SensorConfig
        ``sigma_position``, ``sigma_angle``, ``sigma_velocity``, ``sigma_rate`` and
        ``mocap_rate_hz`` (None = the suite's rate).
    rng : numpy.random.Generator
        This sensor's own stream (six normals per sample, in channel order, drawn in
        blocks of samples: :class:`~flatfloor.sim.streams.NormalBlocks`).
    effects : MocapEffects, optional
        Latency, dropouts and outliers (a drawn reality's; default none).
    gaps_rng : numpy.random.Generator, optional
        The stream of the dropouts and outliers; needed with ``effects``.
    """

    channels: tuple[Channel, ...] = (Channel("pose", "m, m, rad", 3), Channel("velocity", "m/s, m/s, rad/s", 3))

    def __init__(self, config: SensorConfig, rng: np.random.Generator, effects: MocapEffects | None = None,
                 gaps_rng: np.random.Generator | None = None) -> None:
        self.rate_hz = config.mocap_rate_hz or config.rate_hz
        self.rng = rng
        self.noise = NormalBlocks(rng, config.sigmas[:6])  # the six noise values of each frame, in channel order
        self.effects = effects if effects is not None and not effects.ideal else None
        self.dropped = 0
        self.frames = 0
        if self.effects is not None:
            if gaps_rng is None:
                raise ValueError("Mocap with effects needs gaps_rng, the stream of its dropouts and outliers")
            e = self.effects
            self._gaps = gaps_rng
            self._uniforms = UniformBlocks(gaps_rng, 2)  # per frame: burst chain, outlier
            self._lag = int(round(e.latency * self.rate_hz))
            # the last lag + 1 frames' true pose and velocity, a ring; row ring[0] is the newest
            self.past = np.empty((self._lag + 1, 6))
            self.ring = np.full(1, -1, dtype=np.int64)
            self.outlier_sigmas = np.array([e.outlier_position, e.outlier_angle])
            self._p_start = e.dropout_rate / (e.dropout_burst * (1.0 - e.dropout_rate)) if e.dropout_rate else 0.0
            self._p_end = 1.0 / e.dropout_burst
            self._outlier_rate = e.outlier_rate
            self._in_burst = False

    def measure(self, t: float, x: np.ndarray) -> dict[str, np.ndarray]:
        """Noisy pose and velocity of the true state ``x`` (7,); no channels for a lost frame."""
        if self.effects is not None:
            return self._measure_real(x)
        sample = self.noise.next().copy()
        add_noise(sample, x)
        return {"pose": sample[:3], "velocity": sample[3:]}

    def gaps(self) -> tuple[bool, np.ndarray | None]:
        """The reality's draws of the next frame (with ``effects``): whether it is lost
        (the burst chain), and an outlier's three gross normals (None: no outlier);
        counts the frame. The suite's one-call frame (:mod:`flatfloor.sim.sensors.frame`)
        draws through this too."""
        u_burst, u_outlier = self._uniforms.next()
        self._in_burst = lost = (u_burst >= self._p_end) if self._in_burst else (u_burst < self._p_start)
        self.frames += 1
        if lost:
            self.dropped += 1
            return True, None
        return False, self._uniforms.standard_normal(3) if u_outlier < self._outlier_rate else None

    def apply_effects(self, y: np.ndarray, x: np.ndarray, held: np.ndarray = _NOTHING) -> bool:
        """The next frame with the reality's effects, in place on its noise ``y`` (6, or
        7 with the encoder's wheel-speed noise), from the true state ``x``
        (:func:`~flatfloor.sim.sensors.frame.mocap_frame`; ``held``: what a lost frame
        reports); returns whether the frame was lost. :meth:`measure` and the suite's
        one-call frame both run this."""
        lost, gross = self.gaps()
        mocap_frame(y, x, self.past, self.ring, lost, gross is not None, _NO_GROSS if gross is None else gross,
                    self.outlier_sigmas, held)
        return lost

    def _measure_real(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """:meth:`measure` with the reality's latency, dropouts and outliers."""
        sample = self.noise.next().copy()  # drawn for every frame, lost or not: the noise stays frame-aligned
        if self.apply_effects(sample, x):
            return {}
        return {"pose": sample[:3], "velocity": sample[3:]}

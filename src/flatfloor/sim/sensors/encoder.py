"""The wheel motor's encoder: rotor speed relative to the body, with AWGN."""

from __future__ import annotations

import numpy as np

from flatfloor.core.interfaces import Channel
from flatfloor.core.signals import X
from flatfloor.sim.sensors.config import SensorConfig
from flatfloor.sim.streams import NormalBlocks

__all__ = ["Encoder"]


class Encoder:
    """Wheel speed ``omega_rw`` (rad/s) plus ``N(0, sigma_wheel^2)``.

    Parameters
    ----------
    config : SensorConfig
        ``sigma_wheel`` and ``encoder_rate_hz`` (None = the suite's rate).
    rng : numpy.random.Generator
        This sensor's own stream (one normal per sample, drawn in blocks of samples:
        :class:`~flatfloor.sim.streams.NormalBlocks`).
    """

    channels: tuple[Channel, ...] = (Channel("wheel_speed", "rad/s", 1),)

    def __init__(self, config: SensorConfig, rng: np.random.Generator) -> None:
        self.rate_hz = config.encoder_rate_hz or config.rate_hz
        self.rng = rng
        self.noise = NormalBlocks(rng, config.sigma_wheel)  # the wheel-speed noise of each sample

    def measure(self, t: float, x: np.ndarray) -> dict[str, np.ndarray]:
        """Noisy wheel speed of the true state ``x`` (7,)."""
        return {"wheel_speed": self.noise.next() + x[X.omega_rw]}

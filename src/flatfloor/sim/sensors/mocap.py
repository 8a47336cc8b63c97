"""Motion capture: pose and velocity with AWGN (paper section 3.1).

Position and linear velocity get 2-D noise added in the plane, the angular velocity
additive noise, and the orientation is perturbed the way the paper does it: a noise
angle is turned into a unit quaternion about z and composed with the true orientation,
so the measured angle stays on the circle (wrapped to [-pi, pi)).
"""

from __future__ import annotations

import numpy as np

from flatfloor.core.interfaces import Channel
from flatfloor.sim.sensors.config import SensorConfig
from flatfloor.sim.sensors.quaternion import compose_yaw
from flatfloor.sim.streams import NormalBlocks

__all__ = ["Mocap"]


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
    """

    channels: tuple[Channel, ...] = (Channel("pose", "m, m, rad", 3), Channel("velocity", "m/s, m/s, rad/s", 3))

    def __init__(self, config: SensorConfig, rng: np.random.Generator) -> None:
        self.rate_hz = config.mocap_rate_hz or config.rate_hz
        self.rng = rng
        self._noise = NormalBlocks(rng, config.sigmas[:6])

    def measure(self, t: float, x: np.ndarray) -> dict[str, np.ndarray]:
        """Noisy pose and velocity of the true state ``x`` (7,)."""
        noise = self._noise.next()
        sample = noise + x[:6]
        sample[2] = compose_yaw(float(x[2]), float(noise[2]))
        return {"pose": sample[:3], "velocity": sample[3:]}

"""The suite's common frame in one compiled call: ideal motion capture and the wheel
encoder, both sampled at every call of :meth:`flatfloor.sim.sensors.Sensors.measure`.

Per frame the suite needs the mocap's six noise values plus the true pose and velocity,
the orientation composed as a rotation (:func:`~flatfloor.sim.sensors.quaternion.compose_yaw`),
and the wheel noise plus the true wheel speed. Done one sensor at a time in Python,
with the channels merged into ``y``, that cost about three times what the suite now
spends a frame, and the 200 s circle's closed loop (20001 frames) a fifth more CPU time
(``python -m benchmarks speed``, this tree against the one before). Here the two sensors'
noise blocks (each drawn from the sensor's own stream by its
:class:`~flatfloor.sim.streams.NormalBlocks`) are joined into one ``(n, 7)`` array and
row ``k`` becomes frame ``k``'s ``y`` in place (:func:`add_noise`), one compiled call
a frame. It is not a second sensor model: the noise is the sensors' own, and the values
are those of :meth:`Mocap.measure <flatfloor.sim.sensors.Mocap.measure>` and
:meth:`Encoder.measure <flatfloor.sim.sensors.Encoder.measure>`, bit for bit (the same
additions, and the compiled form of the same scalar angle formula: ``tests/test_sensors.py``).

The frames claim the sensors' noise a block at a time (:meth:`NormalBlocks.claim`), so a
sensor of the suite sampled on its own meanwhile draws after the claimed block; when the
two sensors' blocks are out of step (:attr:`NormalBlocks.unread` differs) the suite
samples them one by one instead.
"""

from __future__ import annotations

import numpy as np

from flatfloor.core.jit import njit
from flatfloor.sim.sensors.quaternion import compose_yaw
from flatfloor.sim.streams import NormalBlocks

__all__ = ["IdealFrames", "add_noise"]

_compose_yaw = njit(compose_yaw)


@njit
def add_noise(y, x):  # pragma: no cover - compiled
    """Noise ``y`` -> the measurement of the true state ``x``, in place, for the entries
    ``y`` has (6: the mocap's pose and velocity; 7: and the encoder's wheel speed):
    ``y + x[:len(y)]`` with the angle entry ``compose_yaw(x[2], noise[2])``."""
    n = y.shape[0]
    if n < 3 or x.shape[0] < n:
        raise ValueError("add_noise: the noise needs at least the 3 pose entries and the true state x as many")
    angle = y[2]
    for i in range(n):
        y[i] += x[i]
    y[2] = _compose_yaw(x[2], angle)


class IdealFrames:
    """Frames of an ideal mocap (noise ``mocap``, width 6) and the encoder (``encoder``,
    width 1), both sampled at every frame; see the module docstring.

    Parameters
    ----------
    mocap, encoder : NormalBlocks
        The two sensors' noise (``Mocap.noise``, ``Encoder.noise``), the same block size.
    """

    def __init__(self, mocap: NormalBlocks, encoder: NormalBlocks) -> None:
        if mocap.scale.size != 6 or encoder.scale.size != 1 or mocap.block != encoder.block:
            raise ValueError("IdealFrames needs the mocap's six-wide and the encoder's one-wide noise blocks of one size")
        self._mocap, self._encoder = mocap, encoder
        self._rows = np.empty((0, 7))
        self._n = self._k = 0

    def next(self, x: np.ndarray) -> np.ndarray | None:
        """The next frame's ``y`` (7,) from the true state ``x`` (7,): a new row each call
        (handed out, never written again); None when the sensors' blocks are out of step
        (the caller samples them one by one)."""
        k = self._k
        if k == self._n:
            if not self._join():
                return None
            k = 0
        self._k = k + 1
        y = self._rows[k]
        add_noise(y, x)
        return y

    def _join(self) -> bool:
        """Claim the two sensors' unread noise as one ``(n, 7)`` block (a copy: the
        frames write into it); False when their blocks are out of step."""
        mocap, encoder = self._mocap, self._encoder
        if mocap.unread != encoder.unread:
            return False
        self._rows = np.concatenate((mocap.claim(), encoder.claim()), axis=1)
        self._n, self._k = len(self._rows), 0
        return True

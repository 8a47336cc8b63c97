"""The suite's common frame in one compiled call: motion capture (ideal, or with a drawn
reality's latency, dropouts and outliers) and the wheel encoder, both sampled at every
call of :meth:`flatfloor.sim.sensors.Sensors.measure`.

Per frame the suite needs the mocap's six noise values plus the true pose and velocity
(or, with a latency, the ones of ``lag`` frames ago), the orientation composed as a
rotation (:func:`~flatfloor.sim.sensors.quaternion.compose_yaw`), and the wheel noise
plus the true wheel speed. Done one sensor at a time in Python, with the channels
merged into ``y``, that cost about three times what the suite now spends a frame, and
the 200 s circle's closed loop (20001 frames) a fifth more CPU time (``python -m
benchmarks speed``, this tree against the one before); with a reality's mocap effects
the hardware run's loop took 0.76x the CPU time once its frames came here too
(``python -m benchmarks reality``, docs/reality.md). Here the two sensors' noise blocks
(each drawn from the sensor's own stream by its :class:`~flatfloor.sim.streams.NormalBlocks`)
are joined into one ``(n, 7)`` array and row ``k`` becomes frame ``k``'s ``y`` in place,
one compiled call a frame (:func:`add_noise`; with effects :func:`mocap_frame`, which
:meth:`Mocap.measure <flatfloor.sim.sensors.Mocap.measure>` runs too). It is not a
second sensor model: the noise, the latency ring, the burst chain and the outlier draws
are the sensors' own (:meth:`Mocap.gaps <flatfloor.sim.sensors.Mocap.gaps>`), and the
values are those of :meth:`Mocap.measure <flatfloor.sim.sensors.Mocap.measure>` and
:meth:`Encoder.measure <flatfloor.sim.sensors.Encoder.measure>`, bit for bit (the same
additions, and the compiled form of the same scalar angle formula: ``tests/test_sensors.py``).

The suite's :class:`~flatfloor.sim.sensors.suite.Frames` joins the blocks and calls these
kernels (kept here, below the sensors, so that :mod:`~flatfloor.sim.sensors.mocap` can
run :func:`mocap_frame` too). The frames claim the sensors' noise a block at a time (:meth:`NormalBlocks.claim`), so a
sensor of the suite sampled on its own meanwhile draws after the claimed block; when the
two sensors' blocks are out of step (:attr:`NormalBlocks.unread` differs) the suite
samples them one by one instead.
"""

from __future__ import annotations

from flatfloor.core.jit import njit
from flatfloor.sim.sensors.quaternion import compose_yaw

__all__ = ["add_noise", "mocap_frame"]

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


@njit
def mocap_frame(y, x, past, ring, lost, outlier, gross, effects, held):  # pragma: no cover - compiled
    """One frame of a motion capture with a reality's effects, in place on the noise
    ``y`` (6: the mocap's; 7: and the encoder's wheel-speed noise, which gets ``x[6]``).

    ``past`` (lag + 1, 6) is the ring of the last frames' true pose and velocity and
    ``ring`` (1,) its newest row (-1 before the first frame, which fills the ring with
    ``x``): the frame reports row ``ring + 1``, the state ``lag`` frames ago. A
    ``lost`` frame reports nothing: ``y[:6]`` becomes ``held`` (the suite's last
    values; left as it is when ``held`` is empty). An ``outlier`` adds ``effects[0]``
    times ``gross[:2]`` to the position noise and ``effects[1]`` times ``gross[2]`` to
    the angle noise before the noise is added (:func:`add_noise`)."""
    n = past.shape[0]
    if ring[0] < 0:
        for r in range(n):
            for i in range(6):
                past[r, i] = x[i]
    slot = (ring[0] + 1) % n
    ring[0] = slot
    for i in range(6):
        past[slot, i] = x[i]
    if lost:
        for i in range(min(6, held.shape[0])):
            y[i] = held[i]
    else:
        if outlier:
            y[0] += effects[0] * gross[0]
            y[1] += effects[0] * gross[1]
            y[2] += effects[1] * gross[2]
        add_noise(y[:6], past[(slot + 1) % n])
    for i in range(6, y.shape[0]):
        y[i] += x[i]

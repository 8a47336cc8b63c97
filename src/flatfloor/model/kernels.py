"""Compiled (numba) forms of the model shared by the hot loops: the plant and the
Kalman filter call these, so the equations still exist once, in
:func:`flatfloor.model.platform.rigid_body_rhs`."""

from __future__ import annotations

import math

import numpy as np

from flatfloor.core.jit import njit
from flatfloor.model.floor import floor_push_at
from flatfloor.model.platform import rigid_body_rhs

rhs = njit(rigid_body_rhs)

#: The trailing arguments of :func:`rk4_step` for "no floor": scale 0, flat, a dummy grid.
NO_FLOOR = (0.0, True, np.zeros((4, 4)), 0.0, 0.0, 1.0, np.zeros((1, 2)))


@njit
def rk4_step(
    x, u, wx, wy, wz, dt, wrench, mass, body_inertia, wheel_inertia, com_x, com_y,
    floor_scale, flat, heights, gx0, gy0, cell, bearings,
):  # pragma: no cover - compiled
    """One RK4 step of the rigid-body model with input ``u`` held; returns the new
    state (7,) (:func:`rk4_step_into` a new array)."""
    out = np.empty(7)
    rk4_step_into(out, x, u, wx, wy, wz, dt, wrench, mass, body_inertia, wheel_inertia, com_x, com_y,
                  floor_scale, flat, heights, gx0, gy0, cell, bearings)
    return out


@njit
def rk4_step_into(
    out, x, u, wx, wy, wz, dt, wrench, mass, body_inertia, wheel_inertia, com_x, com_y,
    floor_scale, flat, heights, gx0, gy0, cell, bearings,
):  # pragma: no cover - compiled
    """One RK4 step of the rigid-body model with input ``u`` held, the new state into
    ``out`` (7,), which may be ``x`` itself (the plant's step, no array made per step).

    The external world wrench is ``(wx, wy, wz)`` (constant over the step) plus
    ``floor_scale`` times the floor's push, re-evaluated at every stage from the
    air-bearing positions (``flat=True`` for none; see :func:`floor_push_at`).
    ``(com_x, com_y)`` is the centre of mass in the marker frame (``Platform._params``).
    """
    # Stage states and slopes are tuples, not arrays: no heap allocation per step.
    x0 = (x[0], x[1], x[2], x[3], x[4], x[5], x[6])
    k1 = _slope(x0, u, wx, wy, wz, wrench, mass, body_inertia, wheel_inertia, com_x, com_y,
                floor_scale, flat, heights, gx0, gy0, cell, bearings)
    k2 = _slope(_axpy(x0, 0.5 * dt, k1), u, wx, wy, wz, wrench, mass, body_inertia, wheel_inertia, com_x, com_y,
                floor_scale, flat, heights, gx0, gy0, cell, bearings)
    k3 = _slope(_axpy(x0, 0.5 * dt, k2), u, wx, wy, wz, wrench, mass, body_inertia, wheel_inertia, com_x, com_y,
                floor_scale, flat, heights, gx0, gy0, cell, bearings)
    k4 = _slope(_axpy(x0, dt, k3), u, wx, wy, wz, wrench, mass, body_inertia, wheel_inertia, com_x, com_y,
                floor_scale, flat, heights, gx0, gy0, cell, bearings)
    for j in range(7):
        out[j] = x0[j] + dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
    return out


@njit(inline="always")
def _axpy(x, h, k):  # pragma: no cover - compiled
    """``x + h k`` for 7-tuples."""
    return (x[0] + h * k[0], x[1] + h * k[1], x[2] + h * k[2], x[3] + h * k[3],
            x[4] + h * k[4], x[5] + h * k[5], x[6] + h * k[6])


@njit(inline="always")
def _slope(xs, u, wx, wy, wz, wrench, mass, body_inertia, wheel_inertia, com_x, com_y,
           floor_scale, flat, heights, gx0, gy0, cell, bearings):  # pragma: no cover - compiled
    """The state derivative at ``xs`` with the floor's push (:func:`floor_push_at`) at that pose."""
    fx, fy, mz = floor_push_at(flat, heights, gx0, gy0, cell, bearings, mass, com_x, com_y, xs[0], xs[1], xs[2])
    return rhs(xs, u, wx + floor_scale * fx, wy + floor_scale * fy, wz + floor_scale * mz,
               math.sin(xs[2]), math.cos(xs[2]), wrench, mass, body_inertia, wheel_inertia, com_x, com_y)

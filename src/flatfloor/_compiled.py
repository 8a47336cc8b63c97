"""Compiled (numba) forms of the model shared by the hot loops: the plant and the
Kalman filter call these, so the equations still exist once, in
:func:`flatfloor.platform.rigid_body_rhs`."""

from __future__ import annotations

import math

import numba
import numpy as np

from .platform import rigid_body_rhs

rhs = numba.njit(cache=True)(rigid_body_rhs)


@numba.njit(cache=True)
def rk4_step(x, u, wx, wy, wz, dt, wrench, mass, body_inertia, wheel_inertia):  # pragma: no cover - compiled
    """One RK4 step of the rigid-body model with input ``u`` and a constant external
    world wrench ``(wx, wy, wz)``; returns the new state (7,)."""
    k = np.empty((4, 7))
    xs = np.empty(7)
    for stage in range(4):
        if stage == 0:
            for j in range(7):
                xs[j] = x[j]
        else:
            h = dt if stage == 3 else 0.5 * dt
            for j in range(7):
                xs[j] = x[j] + h * k[stage - 1, j]
        d = rhs(xs, u, wx, wy, wz, math.sin(xs[2]), math.cos(xs[2]), wrench, mass, body_inertia, wheel_inertia)
        for j in range(7):
            k[stage, j] = d[j]
    out = np.empty(7)
    for j in range(7):
        out[j] = x[j] + dt / 6.0 * (k[0, j] + 2.0 * k[1, j] + 2.0 * k[2, j] + k[3, j])
    return out

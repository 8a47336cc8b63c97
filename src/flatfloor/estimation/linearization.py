"""The analytic Jacobian of one RK4 step of the rigid-body model (no floor), for the
Kalman filter's state-transition matrix.

The filter predicts with :func:`flatfloor.model.kernels.rk4_step` (the plant's own
step, the floor's push left to the disturbance states). Its state-transition matrix
``Phi = d step / d z`` was the central difference of that step, 21 steps per
prediction; here it is the step's exact derivative, carried through the four RK4
stages (forward-mode, "tangent" propagation)::

    D1 = [I 0],  dk_s = J(X_s) [D_s; E],  D2 = D1 + h/2 dk1,  D3 = D1 + h/2 dk2,
    D4 = D1 + h dk3,  Phi_top = D1 + h/6 (dk1 + 2 dk2 + 2 dk3 + dk4)

with ``X_s`` the stage states, ``J`` the Jacobian of
:func:`flatfloor.model.platform.rigid_body_rhs` with respect to the state and the
external wrench (:func:`rhs_partials`), and ``E = d(wrench)/dz`` (the disturbance states,
constant over the step). The stages' slopes are that same ``rhs``, so the equations
of motion exist once; only their derivative is written here, and it is tested against
the central difference (``tests/test_kernels.py``).
"""

from __future__ import annotations

import math

import numpy as np

from flatfloor.core.jit import njit
from flatfloor.model.kernels import rhs

__all__ = ["rhs_partials", "rk4_step_jacobian"]


@njit(inline="always")
def rhs_partials(theta, thetadot, fbx, fby, mzb, wx, wy, wz, mass, body_inertia, com_x, com_y):  # pragma: no cover
    """Partial derivatives of ``rigid_body_rhs``'s accelerations ``(xddot, yddot,
    thetaddot)`` at heading ``theta`` and rate ``thetadot``, with body force
    ``(fbx, fby)`` and body torque ``mzb`` from the inputs and world wrench
    ``(wx, wy, wz)``; a 13-tuple::

        (dxdd/dtheta, dxdd/dthetadot, dxdd/dwx, dxdd/dwy, dxdd/dwz,
         dydd/dtheta, dydd/dthetadot, dydd/dwx, dydd/dwy, dydd/dwz,
         dthdd/dtheta, dthdd/dwx, dthdd/dwy)

    (``dthdd/dthetadot = 0``, ``dthdd/dwz = 1 / I_b``); ``omegadot`` is
    ``tau / I_w - thetaddot``, so its partials are minus ``thetaddot``'s."""
    c, s = math.cos(theta), math.sin(theta)
    inv_m, inv_i = 1.0 / mass, 1.0 / body_inertia
    dxdd_th = (-s * fbx - c * fby) * inv_m
    dydd_th = (c * fbx - s * fby) * inv_m
    if com_x != 0.0 or com_y != 0.0:
        rcx = c * com_x - s * com_y
        rcy = s * com_x + c * com_y
        thdd = (mzb + wz - (rcx * wy - rcy * wx)) * inv_i
        dthdd_th = (rcy * wy + rcx * wx) * inv_i
        dthdd_wx, dthdd_wy = rcy * inv_i, -rcx * inv_i
        w2 = thetadot * thetadot
        return (dxdd_th + dthdd_th * rcy + thdd * rcx - w2 * rcy, 2.0 * thetadot * rcx,
                inv_m + rcy * dthdd_wx, rcy * dthdd_wy, rcy * inv_i,
                dydd_th - dthdd_th * rcx + thdd * rcy + w2 * rcx, 2.0 * thetadot * rcy,
                -rcx * dthdd_wx, inv_m - rcx * dthdd_wy, -rcx * inv_i,
                dthdd_th, dthdd_wx, dthdd_wy)
    return (dxdd_th, 0.0, inv_m, 0.0, 0.0,
            dydd_th, 0.0, 0.0, inv_m, 0.0,
            0.0, 0.0, 0.0)


@njit(inline="always")
def _stage(xs, d_in, u, wx, wy, wz, fbx, fby, mzb, n_dyn, wrench, mass, body_inertia, wheel_inertia, com_x, com_y,
           k, dk):  # pragma: no cover - compiled
    """Slope ``k`` (7,) at stage state ``xs`` and its tangent ``dk`` (7, n_dyn) from the
    stage state's tangent ``d_in`` (7, n_dyn); columns 7-9 (with ``n_dyn`` 10) are the
    disturbance's."""
    f = rhs(xs, u, wx, wy, wz, math.sin(xs[2]), math.cos(xs[2]), wrench, mass, body_inertia, wheel_inertia,
            com_x, com_y)
    for i in range(7):
        k[i] = f[i]
    a = rhs_partials(xs[2], xs[5], fbx, fby, mzb, wx, wy, wz, mass, body_inertia, com_x, com_y)
    inv_i = 1.0 / body_inertia
    wheel = wheel_inertia > 0.0
    for j in range(n_dyn):
        d_th, d_w = d_in[2, j], d_in[5, j]
        dk[0, j] = d_in[3, j]
        dk[1, j] = d_in[4, j]
        dk[2, j] = d_w
        dk[3, j] = a[0] * d_th + a[1] * d_w
        dk[4, j] = a[5] * d_th + a[6] * d_w
        dk[5, j] = a[10] * d_th
    if n_dyn == 10:  # d(wrench)/dz: the identity on the disturbance columns
        dk[3, 7] += a[2]
        dk[3, 8] += a[3]
        dk[3, 9] += a[4]
        dk[4, 7] += a[7]
        dk[4, 8] += a[8]
        dk[4, 9] += a[9]
        dk[5, 7] += a[11]
        dk[5, 8] += a[12]
        dk[5, 9] += inv_i
    for j in range(n_dyn):
        dk[6, j] = -dk[5, j] if wheel else 0.0


@njit
def rk4_step_jacobian(x, u, wx, wy, wz, dt, n_dyn, wrench, mass, body_inertia, wheel_inertia, com_x,
                      com_y):  # pragma: no cover - compiled
    """``d step / d [x, (wx, wy, wz)]`` (7, n_dyn) of ``rk4_step(x, u, wx, wy, wz, dt,
    ...)`` on a flat floor (no push), ``n_dyn`` 7 (state only) or 10 (the wrench as
    three more states)."""
    fbx = 0.0
    fby = 0.0
    mzb = 0.0
    for j in range(wrench.shape[1]):
        fbx += wrench[0, j] * u[j]
        fby += wrench[1, j] * u[j]
        mzb += wrench[2, j] * u[j]
    eye = np.zeros((7, n_dyn))
    for i in range(7):
        eye[i, i] = 1.0
    k = np.empty(7)
    dk = np.empty((7, n_dyn))
    xs = np.empty(7)
    d_s = np.empty((7, n_dyn))
    out = eye.copy()
    for i in range(7):
        xs[i] = x[i]
    # stage 1
    _stage(xs, eye, u, wx, wy, wz, fbx, fby, mzb, n_dyn, wrench, mass, body_inertia, wheel_inertia, com_x, com_y,
           k, dk)
    for stage in range(1, 4):
        h = dt if stage == 3 else 0.5 * dt
        weight = 1.0 if stage == 1 else 2.0
        for i in range(7):
            xs[i] = x[i] + h * k[i]
            for j in range(n_dyn):
                out[i, j] += dt / 6.0 * weight * dk[i, j]
                d_s[i, j] = eye[i, j] + h * dk[i, j]
        _stage(xs, d_s, u, wx, wy, wz, fbx, fby, mzb, n_dyn, wrench, mass, body_inertia, wheel_inertia, com_x, com_y,
               k, dk)
    for i in range(7):
        for j in range(n_dyn):
            out[i, j] += dt / 6.0 * dk[i, j]
    return out

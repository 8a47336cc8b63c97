"""Compiled kernels of the MPC's real-time iteration (:mod:`flatfloor.control.mpc`).

The condensing of one Gauss-Newton step is a few dozen small dense products; as numpy
calls each costs more in dispatch than in arithmetic (about 0.5 ms a tick on the
2-core machine against 0.05 ms compiled). They read the transcription's local model
straight from its CasADi output buffers (column-major) and write the QP's data into
the QP's input buffers, so no array is allocated a tick.
"""

from __future__ import annotations

import numpy as np

from flatfloor.core.jit import njit

__all__ = ["condense", "feasible", "expand_step"]


@njit
def condense(steps, grad, hess_xx, hess_uu, hess_xu, z, lbz, ubz, rows, n, nx, nu,
             lift, offset, h, g, a, lba, uba, lbx, ubx):  # pragma: no cover - compiled
    """The condensed QP of one SQP step, in place.

    ``steps`` is the local model's ``(7, (N-1)(7 + 2 nu + 1))`` block row column-major
    (per segment ``[A_k, B_k, C_k, c_k]``: ``dx_{k+1} = A_k dx_k + B_k du_k + C_k
    du_{k+1} + c_k``); ``hess_*`` and ``grad`` the cost's, column-major. Writes
    ``dx = lift du + offset`` (``x_0`` fixed: its rows zero), the QP's Hessian ``h``
    (n_u, n_u), gradient ``g``, the state-box rows ``a`` (rows, n_u, column-major) with
    their bounds ``lba, uba`` and the input bounds ``lbx, ubx`` of the step."""
    nxz = n * nx
    n_u = n * nu
    width = nx + 2 * nu + 1
    lift[:, :] = 0.0
    offset[:] = 0.0
    for k in range(n - 1):
        col0 = k * width
        for i in range(nx):
            r = nx * (k + 1) + i
            acc = steps[i + nx * (col0 + width - 1)]
            for m in range(nx):
                acc += steps[i + nx * (col0 + m)] * offset[nx * k + m]
            offset[r] = acc
            for j in range(n_u):
                s = 0.0
                for m in range(nx):
                    s += steps[i + nx * (col0 + m)] * lift[nx * k + m, j]
                lift[r, j] = s
            for j in range(2 * nu):
                lift[r, nu * k + j] += steps[i + nx * (col0 + nx + j)]
    # hl = H_xx L (nxz, n_u); H_xx symmetric, so its buffer reads either way
    hl = np.empty((nxz, n_u))
    for i in range(nxz):
        for j in range(n_u):
            s = 0.0
            for m in range(nxz):
                s += hess_xx[i + nxz * m] * lift[m, j]
            hl[i, j] = s
    for i in range(n_u):
        for j in range(n_u):
            s = hess_uu[i + n_u * j]
            for m in range(nxz):
                s += lift[m, i] * hl[m, j] + lift[m, i] * hess_xu[m + nxz * j] + hess_xu[m + nxz * i] * lift[m, j]
            h[i + n_u * j] = s
        s = grad[nxz + i]
        for m in range(nxz):
            s += hl[m, i] * offset[m] + lift[m, i] * grad[m] + hess_xu[m + nxz * i] * offset[m]
        g[i] = s
        lbx[i] = lbz[nxz + i] - z[nxz + i]
        ubx[i] = ubz[nxz + i] - z[nxz + i]
    nr = rows.shape[0]
    for r in range(nr):
        row = rows[r]
        base = z[row] + offset[row]
        lba[r] = lbz[row] - base
        uba[r] = ubz[row] - base
        for j in range(n_u):
            a[r + nr * j] = lift[row, j]


@njit
def feasible(du, a, lba, uba, lbx, ubx, with_rows, tol):  # pragma: no cover - compiled
    """Whether a QP answer ``du`` meets its input bounds and, with ``with_rows``, the
    rows ``lba <= a du <= uba`` (``a`` column-major), to ``tol``."""
    n_u = du.shape[0]
    for j in range(n_u):
        if not (np.isfinite(du[j]) and du[j] >= lbx[j] - tol and du[j] <= ubx[j] + tol):
            return False
    if not with_rows:
        return True
    nr = lba.shape[0]
    for r in range(nr):
        s = 0.0
        for j in range(n_u):
            s += a[r + nr * j] * du[j]
        if s < lba[r] - tol or s > uba[r] + tol:
            return False
    return True


@njit
def expand_step(lift, offset, du, out):  # pragma: no cover - compiled
    """The step of the whole decision vector, ``[lift du + offset, du]``, into ``out``."""
    nxz, n_u = lift.shape
    for i in range(nxz):
        s = offset[i]
        for j in range(n_u):
            s += lift[i, j] * du[j]
        out[i] = s
    for j in range(n_u):
        out[nxz + j] = du[j]

"""The rigid-body constraint between each thruster's force and its torque, imposed on the
fitted parameters by minimum distance (constrained generalised least squares).

The motion fit estimates each thruster's acceleration ``g_i = F_i / m`` (translation)
and angular acceleration ``q_i = tau_i / I`` (heading) as separate parameters. For a
rigid body they are not separate: ``tau_i = (p_i - c) x F_i``, with ``p_i`` the
thruster's mount point (marker frame, from the nominal file, as the mass estimate
already assumes) and ``c`` the centre of mass, so

    ``q_i = mu ((p_i - c) x g_i)``,  ``mu = m / I`` (one unknown for all thrusters).

Imposed, the heading (0.1 deg against 1 mm of position noise: per thruster the more
precise channel) measures each thrust through its torque, and the translation its
direction. The constraint is imposed on the fit's estimate ``p`` with its covariance
``C``: ``min (p' - p)' C^-1 (p' - p)`` subject to ``h(p', mu) = 0``, linearised and
iterated (the constraint is bilinear), ``mu`` free. The covariance of the result is
``C - C H' P H C`` (``P`` the constraint's precision with ``mu`` profiled out), and
``chi2 = b' P b`` (``n - 1`` degrees of freedom) says how well the unconstrained fit
agreed with the constraint: a mount point off its nominal position shows there.
"""

from __future__ import annotations

import numpy as np

__all__ = ["rigid_body"]


def rigid_body(p: np.ndarray, cov: np.ndarray, active: np.ndarray, ig: int, ic: int, iq: int,
               positions: np.ndarray, iterations: int = 4) -> tuple[np.ndarray, np.ndarray, float, float]:
    """The parameters ``p`` (full vector) with their covariance ``cov`` (over the
    ``active`` indices) moved onto the rigid-body constraint (module notes).

    ``ig``, ``ic``, ``iq``: where ``g`` ((n, 2) row by row), ``c`` (2) and ``q`` (n)
    start in ``p``; ``positions`` (n, 2) the mount points. Returns the constrained
    parameters, their covariance (over ``active``), ``mu = m / I`` and the chi-square."""
    n = positions.shape[0]
    where = {int(k): j for j, k in enumerate(active)}
    need = [ig + k for k in range(2 * n)] + [ic, ic + 1] + [iq + k for k in range(n)]
    if any(k not in where for k in need):
        raise ValueError("rigid_body: g, c and q must all be estimated")
    p0 = p.copy()
    pk = p.copy()

    def arms(pv: np.ndarray) -> np.ndarray:
        g = pv[ig:ig + 2 * n].reshape(n, 2)
        c = pv[ic:ic + 2]
        return (positions[:, 0] - c[0]) * g[:, 1] - (positions[:, 1] - c[1]) * g[:, 0]

    a = arms(pk)
    mu = float(np.dot(pk[iq:iq + n], a) / np.dot(a, a))
    proj = np.zeros((n, n))
    hm = np.zeros(n)
    hh = np.zeros((n, active.size))
    bb = np.zeros(n)
    for _ in range(iterations):
        g = pk[ig:ig + 2 * n].reshape(n, 2)
        c = pk[ic:ic + 2]
        a = arms(pk)
        h = pk[iq:iq + n] - mu * a
        hh = np.zeros((n, active.size))  # dh / dp over the active parameters
        for i in range(n):
            hh[i, where[iq + i]] = 1.0
            hh[i, where[ig + 2 * i]] = mu * (positions[i, 1] - c[1])
            hh[i, where[ig + 2 * i + 1]] = -mu * (positions[i, 0] - c[0])
            hh[i, where[ic]] = mu * g[i, 1]
            hh[i, where[ic + 1]] = -mu * g[i, 0]
        hm = -a  # dh / dmu
        # H (p' - p0) + hm dmu = b, linearised at pk
        bb = -h - hh @ (p0[active] - pk[active])
        s = hh @ cov @ hh.T
        si = np.linalg.inv(s)
        wm = float(hm @ si @ hm)
        dmu = float(hm @ si @ bb) / wm
        proj = si - np.outer(si @ hm, si @ hm) / wm
        step = cov @ hh.T @ (si @ (bb - hm * dmu))
        pk = p0.copy()
        pk[active] = p0[active] + step
        mu += dmu
    chi2 = float(bb @ proj @ bb)
    cov_c = cov - cov @ hh.T @ proj @ hh @ cov
    return pk, 0.5 * (cov_c + cov_c.T), mu, chi2

"""The weighted fits: least squares over row blocks sharing parameters, the generalised
least squares that weighs each pulse's own thrust error, and the window-clustered
(sandwich) covariance of both.

All products over the samples are single-threaded (a compiled Gram kernel, sparse
products): on a shared machine multi-threaded BLAS spends its time in contended threads
(measured 3.2 s against 0.9 s wall for 120 000 x 34 rows under load).
"""

from __future__ import annotations

import numpy as np

from flatfloor.core.jit import njit
from flatfloor.identification.regressors import PulseResponses
from flatfloor.identification.windows import Windows

__all__ = ["gram", "normal_inverse", "sandwich", "joint_lsq", "pulse_gls", "lsq"]


@njit(fastmath=True)
def _gram_kernel(a: np.ndarray, b: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    n, k = a.shape
    m = b.shape[1]
    out = np.zeros((k, m))
    for i in range(k):
        for j in range(m):
            s = 0.0
            for r in range(n):
                s += a[r, i] * b[r, j]
            out[i, j] = s
    return out


@njit(fastmath=True)
def _sym_gram_kernel(a: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    n, k = a.shape
    out = np.zeros((k, k))
    for i in range(k):
        for j in range(i + 1):
            s = 0.0
            for r in range(n):
                s += a[r, i] * a[r, j]
            out[i, j] = s
            out[j, i] = s
    return out


def gram(a: np.ndarray, b: np.ndarray | None = None) -> np.ndarray:
    """``a' b`` (``a' a`` when ``b`` is None), one thread, columns read contiguously."""
    a = np.asfortranarray(a, dtype=float)
    if b is None:
        return _sym_gram_kernel(a)
    return _gram_kernel(a, np.asfortranarray(b, dtype=float))


def normal_inverse(m: np.ndarray) -> np.ndarray:
    """Inverse of the normal matrix ``m`` over the parameters the data touch (non-zero
    diagonal), equilibrated by its diagonal for conditioning; zero rows and columns for
    the others."""
    n_par = m.shape[0]
    used = np.flatnonzero(np.diag(m) > 0)
    d = np.sqrt(np.diag(m)[used])
    minv = np.zeros((n_par, n_par))
    minv[np.ix_(used, used)] = np.linalg.inv(m[np.ix_(used, used)] / d[:, None] / d[None, :]) / d[:, None] / d[None, :]
    return minv


def sandwich(minv: np.ndarray, score: np.ndarray, win: Windows) -> np.ndarray:
    """The clustered covariance ``M^-1 (sum_g s_g s_g') M^-1``, ``s_g`` the score summed
    over a cluster of ``win.cluster`` consecutive windows, with the small-sample factor
    ``ng / (ng - 1)`` over the clusters holding a usable window, symmetrised."""
    k = max(int(win.cluster), 1)
    group = np.arange(score.shape[0]) // k
    ng = int(group[-1]) + 1 if group.size else 0
    sg = np.zeros((ng, score.shape[1]))
    np.add.at(sg, group, score)
    used = np.zeros(ng, dtype=bool)
    used[group[win.usable]] = True
    n_used = max(int(np.count_nonzero(used)), 2)
    cov = minv @ (sg.T @ sg) @ minv * (n_used / (n_used - 1))
    return 0.5 * (cov + cov.T)


Block = tuple[np.ndarray, np.ndarray, np.ndarray, int]
"""A row block ``(J, z, columns, copies)``: ``J`` holds the block's columns ``columns``
of the full parameter vector, its rows ``copies`` stacks of the valid samples."""


def _normal(blocks: list[Block], n_par: int) -> tuple[np.ndarray, np.ndarray]:
    m = np.zeros((n_par, n_par))
    v = np.zeros(n_par)
    for j, z, cols, _ in blocks:
        m[np.ix_(cols, cols)] += gram(j)
        v[cols] += gram(j, z[:, None])[:, 0]
    return m, v


def _score(blocks: list[Block], residuals: list[np.ndarray], win: Windows, n_par: int) -> np.ndarray:
    """Per window, the score ``J_w' r_w`` of each block's residuals, summed."""
    score = np.zeros((win.n_windows, n_par))
    for (j, _z, cols, copies), r in zip(blocks, residuals):
        score[:, cols] += win.window_sums(j * r[:, None], copies)
    return score


def joint_lsq(blocks: list[Block], win: Windows, n_par: int) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Least squares over several row blocks sharing parameters (:data:`Block`).
    Returns the solution (n_par,), its window-clustered covariance (:func:`sandwich`)
    and each block's residuals."""
    m, v = _normal(blocks, n_par)
    minv = normal_inverse(m)
    x = minv @ v
    residuals = [z - j @ x[cols] for j, z, cols, _ in blocks]
    return x, sandwich(minv, _score(blocks, residuals, win, n_par), win), residuals


def pulse_gls(blocks: list[Block], win: Windows, n_par: int, resp: PulseResponses,
              var: float) -> tuple[np.ndarray, np.ndarray, list[np.ndarray], float]:
    """Generalised least squares with a random impulse per pulse.

    ``blocks`` are the position block (x and y stacked) and the heading block of
    :func:`joint_lsq`. Each pulse's thrust is off by its own factor ``1 + eps_k`` (valve
    repeatability, ``eps_k ~ N(0, var)``): the residual of the window a pulse starts in
    then holds ``eps_k u_k``, ``u_k`` the pulse's response in x, y and heading
    (:func:`~flatfloor.identification.regressors.pulse_responses`: its time shape times
    its gain in each). Per window the residual's covariance is ``C = I + var U U'``,
    inverted by Woodbury, so the normal equations are the plain ones minus a low-rank
    term per window. Returns the solution, its window-clustered covariance, the
    residuals (x and y stacked; heading) and the updated ``var`` (one EM step)."""
    (jx, zx, tcols, _), (jr, zt, rcols, _) = blocks
    n = win.rows.size
    v_k, h = resp.shape, resp.gain
    v_r = resp.shape if resp.shape_rot is None else resp.shape_rot  # the heading's projection
    n_k = h.shape[0]
    m, v = _normal(blocks, n_par)

    hx, hy, ht = h[:, :1], h[:, 1:2], h[:, 2:]
    # U' J and U' z: each pulse's response against the x, y and heading rows
    ua = np.zeros((n_k, n_par))
    ua[:, tcols] = hx * (v_k @ jx[:n]) + hy * (v_k @ jx[n:])
    ua[:, rcols] += ht * (v_r @ jr)

    def along(x_rows: np.ndarray, t_rows: np.ndarray) -> np.ndarray:
        """``U' r`` for a residual vector (x and y stacked; heading)."""
        return h[:, 0] * (v_k @ x_rows[:n]) + h[:, 1] * (v_k @ x_rows[n:]) + h[:, 2] * (v_r @ t_rows)

    uz = along(zx, zt)
    # per window, the core (I / var + U_w' U_w)^-1 of Woodbury's identity
    order = np.argsort(resp.window, kind="stable")
    cuts = np.flatnonzero(np.diff(resp.window[order])) + 1
    groups = np.split(order, cuts) if n_k else []
    cores = []
    for ks in groups:
        vs, vr = v_k[ks], v_r[ks]
        hh = h[ks]
        uu = (vs @ vs.T).toarray() * (hh[:, :2] @ hh[:, :2].T) + (vr @ vr.T).toarray() * np.outer(hh[:, 2], hh[:, 2])
        cores.append(np.linalg.inv(np.eye(ks.size) / var + uu))

    def core_times(a: np.ndarray) -> np.ndarray:
        out = np.zeros_like(a)
        for ks, core in zip(groups, cores):
            out[ks] = core @ a[ks]
        return out

    m -= ua.T @ core_times(ua)
    v -= ua.T @ core_times(uz[:, None])[:, 0]
    minv = normal_inverse(m)
    x = minv @ v
    res_x = zx - jx @ x[tcols]
    res_t = zt - jr @ x[rcols]
    eps = core_times(along(res_x, res_t)[:, None])[:, 0]  # the pulses' factors (posterior means)
    # the score of each window's whitened residual: r - U eps
    rc_x = res_x - np.concatenate([v_k.T @ (h[:, 0] * eps), v_k.T @ (h[:, 1] * eps)])
    rc_t = res_t - v_r.T @ (h[:, 2] * eps)
    score = _score(blocks, [rc_x, rc_t], win, n_par)
    diag = np.zeros(n_k)
    for ks, core in zip(groups, cores):
        diag[ks] = np.diag(core)
    new_var = float(np.mean(eps**2 + diag)) if n_k else var
    return x, sandwich(minv, score, win), [res_x, res_t], new_var


def lsq(a: np.ndarray, z: np.ndarray, win: Windows, blocks: int) -> tuple[np.ndarray, np.ndarray]:
    """Least squares ``a x = z`` (columns scaled to unit norm) and the covariance of ``x``
    with residuals correlated within a window (a cluster-robust sandwich:
    ``M^-1 (sum_w s_w s_w') M^-1``, ``M = a'a``, ``s_w`` the window's score ``a_w' r_w``)."""
    d = np.sqrt(np.maximum(np.einsum("rk,rk->k", a, a), 1e-300))
    an = a / d
    m = an.T @ an
    minv = np.linalg.inv(m)
    x = minv @ (an.T @ z)
    r = z - an @ x
    score = win.window_sums(an * r[:, None], blocks)
    cov = sandwich(minv, score, win)
    return x / d, cov / d[:, None] / d[None, :]

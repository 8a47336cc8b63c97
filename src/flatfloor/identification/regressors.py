"""The regressors: thrust flows integrated twice on a fine grid, the edges' ramps (the
delays' derivatives), and each pulse's own response (for the per-pulse thrust noise)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.sparse import csr_matrix

from flatfloor.core.jit import njit
from flatfloor.identification.windows import Windows

__all__ = ["Grid", "ramps", "cumtrapz2", "PulseResponses", "pulse_responses"]


class Grid:
    """A uniform grid from the log's start; double integrals of piecewise signals,
    read at the pose sample times."""

    def __init__(self, t0: float, t1: float, dt: float, t_samples: np.ndarray) -> None:
        self.t0, self.dt = t0, dt
        self.k = int(math.ceil((t1 - t0) / dt)) + 1
        self.nodes = t0 + dt * np.arange(self.k + 1)
        self.mid = self.nodes[:-1] + 0.5 * dt
        pos = (t_samples - t0) / dt
        self.i0 = np.clip(np.floor(pos).astype(np.int64), 0, self.k - 1)
        self.frac = pos - self.i0

    def on_fraction(self, starts: np.ndarray, stops: np.ndarray) -> np.ndarray:
        """The fraction of each cell within the union of ``[starts, stops)`` (sorted, disjoint)."""
        dur = np.maximum(stops - starts, 0.0)
        cum = np.concatenate([[0.0], np.cumsum(dur)])
        t = self.nodes
        j = np.searchsorted(stops, t, side="left")
        part = np.zeros_like(t)
        ok = j < starts.size
        part[ok] = np.clip(t[ok] - starts[j[ok]], 0.0, dur[j[ok]])
        c = cum[j] + part
        return np.diff(c) / self.dt

    def double(self, a: np.ndarray) -> np.ndarray:
        """``iint a`` at the samples, ``a`` (m, k) per cell (piecewise constant) -> (m, samples)."""
        a2 = np.ascontiguousarray(np.atleast_2d(a), dtype=float)
        return _double_kernel(a2, float(self.dt), self.i0, self.frac)


@njit
def _double_kernel(a: np.ndarray, dt: float, i0: np.ndarray, frac: np.ndarray) -> np.ndarray:  # pragma: no cover
    """Rows of ``a`` per cell integrated twice (exact for piecewise constants), read at
    the samples ``i0 + frac`` (cells)."""
    m, k = a.shape
    out = np.empty((m, i0.size))
    p = np.empty(k + 1)
    for r in range(m):
        total = 0.0  # sum of a so far: the velocity over dt
        p[0] = 0.0
        for j in range(k):
            p[j + 1] = p[j] + total * dt * dt + 0.5 * a[r, j] * dt * dt
            total += a[r, j]
        for s in range(i0.size):
            lo = p[i0[s]]
            out[r, s] = lo + (p[i0[s] + 1] - lo) * frac[s]
    return out


def ramps(t: np.ndarray, edges: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``sum_k w_k max(t - e_k, 0)`` at times ``t`` (non-decreasing); ``w`` (m, K) weights -> (m, N)."""
    if edges.size == 0:
        return np.zeros((w.shape[0], t.size))
    order = np.argsort(edges)
    return _ramps_kernel(np.ascontiguousarray(t, dtype=float), np.ascontiguousarray(edges[order], dtype=float),
                         np.ascontiguousarray(w[:, order], dtype=float))


@njit
def _ramps_kernel(t: np.ndarray, e: np.ndarray, w: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """One sweep of the sorted times against the sorted edges per row."""
    m = w.shape[0]
    out = np.empty((m, t.size))
    for r in range(m):
        j = 0
        cw = 0.0
        cwe = 0.0
        for s in range(t.size):
            while j < e.size and e[j] < t[s]:
                cw += w[r, j]
                cwe += w[r, j] * e[j]
                j += 1
            out[r, s] = t[s] * cw - cwe
    return out


def cumtrapz2(t: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Double cumulative trapezoid of ``a`` (..., N) over the times ``t`` (N,)."""
    dt = np.diff(t)
    v = np.concatenate([np.zeros(a.shape[:-1] + (1,)), np.cumsum(0.5 * (a[..., 1:] + a[..., :-1]) * dt, axis=-1)], axis=-1)
    return np.concatenate([np.zeros(a.shape[:-1] + (1,)), np.cumsum(0.5 * (v[..., 1:] + v[..., :-1]) * dt, axis=-1)],
                          axis=-1)


class PulseResponses(NamedTuple):
    """Each pulse's response in the window it starts in: ``window`` (K,) its window,
    ``shape`` (K, samples) sparse, the response's time shape at the valid samples
    (projected like the translation's data), ``gain`` (K, 3) what multiplies it in x,
    y and heading (weighted by those rows' noise), and ``shape_rot`` the shape
    projected like the heading's data when its windows' nuisance differs (None: the
    same as ``shape``)."""

    window: np.ndarray
    shape: csr_matrix
    gain: np.ndarray
    shape_rot: csr_matrix | None = None


def pulse_responses(pulses: list[tuple[np.ndarray, np.ndarray]], d_open: np.ndarray, d_close: np.ndarray,
                    g: np.ndarray, q: np.ndarray, t: np.ndarray, cos_t: np.ndarray, sin_t: np.ndarray,
                    left_t: np.ndarray, win: Windows, sig_p: float, sig_th: float,
                    win_rot: Windows | None = None) -> PulseResponses:
    """The response of every pulse (x, y, heading) to its own thrust error, in the window
    it starts in: ``iint`` of its flow, at the heading and tank level of its middle, the
    window's nuisance polynomial projected out. A pulse that starts after the last valid
    sample has none."""
    tv = t[win.rows]
    s1l, e1l, gains = [], [], []
    for i, (s, e) in enumerate(pulses):
        s1 = s + d_open[i]
        e1 = np.maximum(e + d_close[i], s1)
        mid = 0.5 * (s1 + e1)
        ce, se, f = np.interp(mid, t, cos_t), np.interp(mid, t, sin_t), np.interp(mid, t, left_t)
        gx = g[i, 0] * ce - g[i, 1] * se
        gy = g[i, 0] * se + g[i, 1] * ce
        gains.append(np.column_stack([f * gx / sig_p, f * gy / sig_p, f * q[i] / sig_th]))
        s1l.append(s1)
        e1l.append(e1)
    s1 = np.concatenate(s1l) if s1l else np.zeros(0)
    e1 = np.concatenate(e1l) if e1l else np.zeros(0)
    gain = np.vstack(gains) if gains else np.zeros((0, 3))
    first = np.searchsorted(tv, s1)
    keep = first < tv.size
    s1, e1, gain = s1[keep], e1[keep], gain[keep]
    w = win.wid[first[keep]]
    lo = win.bounds[w]
    length = win.bounds[w + 1] - lo
    indptr = np.concatenate([[0], np.cumsum(length)])
    owner = np.repeat(np.arange(w.size), length)
    rows = np.arange(indptr[-1]) - indptr[owner] + lo[owner]
    tt = tv[rows]
    v0 = 0.5 * (np.maximum(tt - s1[owner], 0.0) ** 2 - np.maximum(tt - e1[owner], 0.0) ** 2)

    def projected(wn: Windows) -> csr_matrix:
        """The shapes minus their window's polynomial fit in ``wn``, pulse by pulse."""
        v = v0.copy()
        if w.size:
            basis = wn.basis[rows]
            moments = np.add.reduceat(basis * v[:, None], indptr[:-1], axis=0)
            coef = np.einsum("kab,kb->ka", wn.inv[w], moments)
            v -= np.einsum("ra,ra->r", basis, coef[owner])
            v[~wn.usable[w][owner]] = 0.0
        return csr_matrix((v, rows, indptr), shape=(w.size, tv.size))

    return PulseResponses(w, projected(win), gain, None if win_rot is None else projected(win_rot))

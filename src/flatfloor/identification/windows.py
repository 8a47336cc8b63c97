"""The windows over which the floor's unmodelled push is a constant, and the projection
that removes each window's nuisance terms (a polynomial in time) from data and regressors."""

from __future__ import annotations

import numpy as np

from flatfloor.core.jit import njit

__all__ = ["Windows"]


class Windows:
    """Windows of the valid samples, and the projection that removes a polynomial in
    time of each window (its nuisance terms) from data and regressors."""

    def __init__(self, t: np.ndarray, valid: np.ndarray, length: float, degree: int, t0: float,
                 cluster: int = 1) -> None:
        self.cluster = cluster
        """Consecutive windows whose residuals the covariance treats as correlated (one cluster)."""
        wid = np.floor((t - t0) / length).astype(np.int64)
        self.rows = np.flatnonzero(valid)
        self.wid = wid[self.rows]
        self.n_windows = int(wid.max()) + 1 if wid.size else 0
        tau = t[self.rows] - (t0 + (self.wid + 0.5) * length)
        self.basis = np.stack([tau**k for k in range(degree + 1)], axis=1) / np.array([length**k for k in range(degree + 1)])
        nb = self.basis.shape[1]
        # rows are in time order, so each window's rows are one contiguous run
        self.bounds = np.searchsorted(self.wid, np.arange(self.n_windows + 1))
        counts = np.diff(self.bounds)
        self.usable = counts > 2 * nb
        self.inv = np.empty((self.n_windows, nb, nb))
        """Per window, the inverse of the basis's Gram matrix (the identity for an unusable one)."""
        for w in range(self.n_windows):
            b = self.basis[self.bounds[w]:self.bounds[w + 1]]
            self.inv[w] = np.linalg.inv(b.T @ b) if self.usable[w] else np.eye(nb)

    def project(self, m: np.ndarray) -> np.ndarray:
        """``m`` (rows, k) at the valid samples minus its per-window polynomial fit."""
        m2 = np.ascontiguousarray(m, dtype=float)
        out = _project_kernel(m2.reshape(m2.shape[0], -1), self.basis, self.inv, self.bounds, self.usable)
        return out.reshape(m2.shape)

    def window_sums(self, m: np.ndarray, blocks: int = 1) -> np.ndarray:
        """Per-window sums (w, k) of the rows of ``m``, stacked as ``blocks`` copies of
        the valid samples (e.g. x, y and heading)."""
        n = self.rows.size
        out = np.zeros((self.n_windows, m.shape[1]))
        for blk in range(blocks):
            c = np.vstack([np.zeros((1, m.shape[1])), np.cumsum(m[blk * n:(blk + 1) * n], axis=0)])
            out += c[self.bounds[1:]] - c[self.bounds[:-1]]
        return out


@njit
def _project_kernel(m: np.ndarray, basis: np.ndarray, inv: np.ndarray, bounds: np.ndarray,
                    usable: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """Per window: ``m_w - B_w inv_w B_w' m_w`` (zero in an unusable window)."""
    n, k = m.shape
    nb = basis.shape[1]
    out = np.empty((n, k))
    mom = np.empty((nb, k))
    coef = np.empty((nb, k))
    for w in range(bounds.size - 1):
        lo, hi = bounds[w], bounds[w + 1]
        if not usable[w]:
            out[lo:hi] = 0.0
            continue
        mom[:] = 0.0
        for r in range(lo, hi):
            for b in range(nb):
                br = basis[r, b]
                for c in range(k):
                    mom[b, c] += br * m[r, c]
        for a in range(nb):
            for c in range(k):
                s = 0.0
                for b in range(nb):
                    s += inv[w, a, b] * mom[b, c]
                coef[a, c] = s
        for r in range(lo, hi):
            for c in range(k):
                s = 0.0
                for b in range(nb):
                    s += basis[r, b] * coef[b, c]
                out[r, c] = m[r, c] - s
    return out

"""The windows over which the floor's unmodelled push is a constant, and the projection
that removes each window's nuisance terms (a polynomial in time) from data and regressors."""

from __future__ import annotations

import numpy as np

__all__ = ["Windows"]


class Windows:
    """Windows of the valid samples, and the projection that removes a polynomial in
    time of each window (its nuisance terms) from data and regressors."""

    def __init__(self, t: np.ndarray, valid: np.ndarray, length: float, degree: int, t0: float) -> None:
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
        out = m.copy()
        for w in range(self.n_windows):
            sl = slice(self.bounds[w], self.bounds[w + 1])
            if not self.usable[w]:
                out[sl] = 0.0
                continue
            b = self.basis[sl]
            out[sl] -= b @ (self.inv[w] @ (b.T @ m[sl]))
        return out

    def window_sums(self, m: np.ndarray, blocks: int = 1) -> np.ndarray:
        """Per-window sums (w, k) of the rows of ``m``, stacked as ``blocks`` copies of
        the valid samples (e.g. x, y and heading)."""
        n = self.rows.size
        out = np.zeros((self.n_windows, m.shape[1]))
        for blk in range(blocks):
            c = np.vstack([np.zeros((1, m.shape[1])), np.cumsum(m[blk * n:(blk + 1) * n], axis=0)])
            out += c[self.bounds[1:]] - c[self.bounds[:-1]]
        return out

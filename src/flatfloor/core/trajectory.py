"""Planned trajectories: knot states and controls, and sampling between the knots.

A :class:`Trajectory` is what a planner hands to a tracker: knot times ``t`` (K,),
states ``x`` (K, 7), controls ``u`` (K, nu) and the state derivative ``xdot`` (K, 7)
at each knot. It needs no platform to be sampled, because the derivative the model
gives at each knot is stored with it.

Interpolation (consistent with Hermite-Simpson collocation)
-----------------------------------------------------------
Between knots ``k`` and ``k+1`` (``h = t_{k+1} - t_k``, ``s = (t - t_k) / h``) the
state is the cubic Hermite polynomial through ``x_k`` and ``x_{k+1}`` with slopes
``xdot_k = f(x_k, u_k)`` and ``xdot_{k+1}``:

    x(t) = h00(s) x_k + h10(s) h xdot_k + h01(s) x_{k+1} + h11(s) h xdot_{k+1}

with ``h00 = 2s^3 - 3s^2 + 1``, ``h10 = s^3 - 2s^2 + s``, ``h01 = -2s^3 + 3s^2``,
``h11 = s^3 - s^2``. At ``s = 1/2`` this is the Hermite-Simpson midpoint
``(x_k + x_{k+1})/2 + h/8 (xdot_k - xdot_{k+1})`` of the paper's eq. (5). The control
is linear between knots (first-order hold), ``u(t) = (1 - s) u_k + s u_{k+1}``, whose
midpoint is eq. (5)'s ``u_{k+1/2}``.

Breaks
------
Segments planned independently meet in the same state but, in general, not with the
same control (each segment's end control is free). Concatenation keeps both knots of
such a boundary at the same time (a *break*): the state is continuous there, the
control (and the acceleration part of ``xdot``) jumps. Sampling is right-continuous:
at a break time, the later segment's values are returned. Boundary knots that agree
in state, control and derivative are stored once.

Sampling in a loop
------------------
A tracker samples its plan once per tick at times that move forward. A
:class:`Cursor` (:meth:`Trajectory.cursor`) does that with compiled kernels
(:func:`locate`, :func:`hermite_state`, :func:`sample_state`) that start the segment
search at the last segment found: O(1) per sample instead of a binary search, and no
temporaries. The kernels are the same arithmetic as :meth:`Trajectory.state_at`
(tests check them against it) and can be called from other kernels.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flatfloor.core.jit import njit
from flatfloor.core.signals import NX, STATE_NAMES

__all__ = ["Trajectory", "Cursor", "concatenate", "locate", "hermite_state", "sample_state"]

FORMAT = "flatfloor.core.trajectory"
FORMAT_VERSION = 1

_TIME_RTOL = 1e-9
"""Relative tolerance (of the span) for sample times just outside ``[t0, tf]`` and
for matching boundary times on concatenation (rounding of ``t0 + k dt``)."""


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A state and control trajectory given at knots.

    Attributes
    ----------
    t : (K,) array, s
        Knot times, non-decreasing; two equal consecutive times mark a break (see
        module docstring). ``K >= 2``.
    x : (K, 7) array
        States at the knots, paper order ``[x, y, theta, xdot, ydot, thetadot,
        omega_rw]`` (m, m, rad, m/s, m/s, rad/s, rad/s).
    u : (K, nu) array
        Controls at the knots ``[tau, f_0, ..., f_{n-1}]`` (N m, N).
    xdot : (K, 7) array
        State derivative ``f(x_k, u_k)`` of the model at each knot (SI units per s);
        the slopes of the cubic Hermite state interpolation.

    The arrays are copied and made read-only on construction.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    xdot: np.ndarray

    def __post_init__(self) -> None:
        t, x, u, xdot = (_frozen(a) for a in (self.t, self.x, self.u, self.xdot))
        if t.ndim != 1 or t.size < 2:
            raise ValueError(f"Trajectory.t must be a 1-D array of at least 2 knot times, got shape {t.shape}")
        k = t.size
        if x.shape != (k, NX):
            raise ValueError(f"Trajectory.x must have shape (K, {NX}) = ({k}, {NX}) to match t, got {x.shape}")
        if xdot.shape != (k, NX):
            raise ValueError(f"Trajectory.xdot must have shape ({k}, {NX}) to match x, got {xdot.shape}")
        if u.ndim != 2 or u.shape[0] != k or u.shape[1] < 1:
            raise ValueError(f"Trajectory.u must have shape (K, nu) = ({k}, nu) to match t, got {u.shape}")
        for name, a in (("t", t), ("x", x), ("u", u), ("xdot", xdot)):
            if not np.all(np.isfinite(a)):
                raise ValueError(f"Trajectory.{name} contains non-finite values (NaN or inf); pass finite numbers")
        dt = np.diff(t)
        if np.any(dt < 0):
            i = int(np.argmax(dt < 0))
            raise ValueError(f"Trajectory.t must be non-decreasing, but t[{i + 1}] = {t[i + 1]} < t[{i}] = {t[i]}")
        if dt[0] == 0 or dt[-1] == 0:
            raise ValueError(
                "Trajectory.t: the first and last intervals must have positive length (a break needs knots on both sides)"
            )
        if np.any((dt[:-1] == 0) & (dt[1:] == 0)):
            raise ValueError("Trajectory.t: at most two knots may share a time (one break); remove the repeated knots")
        if t[-1] <= t[0]:
            raise ValueError(f"Trajectory.t must span a positive duration, got t0 = {t[0]}, tf = {t[-1]}")
        for name, a in (("t", t), ("x", x), ("u", u), ("xdot", xdot)):
            object.__setattr__(self, name, a)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_knots(
        cls,
        t: np.ndarray,
        x: np.ndarray,
        u: np.ndarray,
        dynamics: Callable[[np.ndarray, np.ndarray], np.ndarray],
    ) -> Trajectory:
        """Build a trajectory, computing ``xdot`` at each knot with ``dynamics``.

        Parameters
        ----------
        t : (K,) knot times, s; x : (K, 7) states; u : (K, nu) controls.
        dynamics : callable ``(x (7,), u (nu,)) -> xdot (7,)``
            Typically :meth:`flatfloor.Platform.dynamics` (no external wrench).
        """
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        if x.ndim != 2 or u.ndim != 2 or x.shape[0] != u.shape[0]:
            raise ValueError(f"x (K, 7) and u (K, nu) must have the same number of knots, got {x.shape} and {u.shape}")
        xdot = np.array([dynamics(xk, uk) for xk, uk in zip(x, u)])
        return cls(t, x, u, xdot)

    # ------------------------------------------------------------------ sizes
    @property
    def n_knots(self) -> int:
        """Number of knots ``K`` (break knots counted twice)."""
        return int(self.t.size)

    @property
    def nu(self) -> int:
        """Input dimension."""
        return int(self.u.shape[1])

    @property
    def t0(self) -> float:
        """Start time (s)."""
        return float(self.t[0])

    @property
    def tf(self) -> float:
        """End time (s)."""
        return float(self.t[-1])

    @property
    def duration(self) -> float:
        """``tf - t0`` (s)."""
        return self.tf - self.t0

    @property
    def breaks(self) -> np.ndarray:
        """Indices ``i`` with ``t[i] == t[i + 1]`` (control jumps between knots i and i+1)."""
        return np.flatnonzero(np.diff(self.t) == 0)

    def __len__(self) -> int:
        return self.n_knots

    def __repr__(self) -> str:
        return (
            f"Trajectory(t0={self.t0:g} s, tf={self.tf:g} s, knots={self.n_knots}, nu={self.nu}, "
            f"breaks={self.breaks.size})"
        )

    # ------------------------------------------------------------------ sampling
    def _locate(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """Interval index, its length h and the local coordinate s in [0, 1] per time."""
        tq = np.asarray(t, dtype=float)
        scalar = tq.ndim == 0
        tq = np.atleast_1d(tq)
        if not np.all(np.isfinite(tq)):
            raise ValueError("sample times must be finite numbers")
        tol = _TIME_RTOL * max(1.0, abs(self.t0), abs(self.tf))
        if tq.size and (tq.min() < self.t0 - tol or tq.max() > self.tf + tol):
            raise ValueError(
                f"sample time(s) in [{tq.min():g}, {tq.max():g}] s fall outside the trajectory "
                f"[{self.t0:g}, {self.tf:g}] s; clip the times to [t0, tf]"
            )
        tq = np.clip(tq, self.t0, self.tf)
        # side="right": at a break time the later of the two knots is taken.
        i = np.clip(np.searchsorted(self.t, tq, side="right") - 1, 0, self.n_knots - 2)
        h = self.t[i + 1] - self.t[i]
        s = (tq - self.t[i]) / h
        return i, h, s, scalar

    def state_at(self, t: float | np.ndarray) -> np.ndarray:
        """State by cubic Hermite interpolation; shape (7,) for a scalar time, (M, 7)
        for M times (any shape of ``t`` is flattened)."""
        i, h, s, scalar = self._locate(t)
        s2, s3 = s * s, s * s * s
        h00 = (2 * s3 - 3 * s2 + 1)[:, None]
        h10 = ((s3 - 2 * s2 + s) * h)[:, None]
        h01 = (-2 * s3 + 3 * s2)[:, None]
        h11 = ((s3 - s2) * h)[:, None]
        out = h00 * self.x[i] + h10 * self.xdot[i] + h01 * self.x[i + 1] + h11 * self.xdot[i + 1]
        return np.asarray(out[0] if scalar else out)

    def state_derivative_at(self, t: float | np.ndarray) -> np.ndarray:
        """Time derivative of the interpolating cubic (7,) or (M, 7): the reference
        ``xdot`` consistent with :meth:`state_at` (equals ``xdot`` at the knots)."""
        i, h, s, scalar = self._locate(t)
        s2 = s * s
        d00 = ((6 * s2 - 6 * s) / h)[:, None]
        d10 = (3 * s2 - 4 * s + 1)[:, None]
        d01 = ((-6 * s2 + 6 * s) / h)[:, None]
        d11 = (3 * s2 - 2 * s)[:, None]
        out = d00 * self.x[i] + d10 * self.xdot[i] + d01 * self.x[i + 1] + d11 * self.xdot[i + 1]
        return np.asarray(out[0] if scalar else out)

    def control_at(self, t: float | np.ndarray) -> np.ndarray:
        """Control, linear between knots; shape (nu,) for a scalar time, (M, nu) for M."""
        i, _, s, scalar = self._locate(t)
        s = s[:, None]
        out = (1.0 - s) * self.u[i] + s * self.u[i + 1]
        return np.asarray(out[0] if scalar else out)

    def sample(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(state_at(t), control_at(t))``: shapes ``(7,), (nu,)`` or ``(M, 7), (M, nu)``."""
        return self.state_at(t), self.control_at(t)

    def cursor(self) -> Cursor:
        """A :class:`Cursor` on this trajectory: fast scalar sampling at forward-moving times."""
        return Cursor(self)

    # ------------------------------------------------------------------ pieces
    def slice_knots(self, start: int, stop: int) -> Trajectory:
        """Knots ``start:stop`` as a new trajectory (at least two knots)."""
        return Trajectory(self.t[start:stop], self.x[start:stop], self.u[start:stop], self.xdot[start:stop])

    def shifted(self, dt: float) -> Trajectory:
        """The same trajectory with every time moved by ``dt`` (s)."""
        return Trajectory(self.t + dt, self.x, self.u, self.xdot)

    # ------------------------------------------------------------------ files
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready mapping: format tag, names, and the four arrays as nested lists."""
        return {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "state_names": list(STATE_NAMES),
            "t": self.t.tolist(),
            "x": self.x.tolist(),
            "u": self.u.tolist(),
            "xdot": self.xdot.tolist(),
        }

    @classmethod
    def from_dict(cls, data: Any, *, source: str = "dict") -> Trajectory:
        """Inverse of :meth:`to_dict`; extra keys (e.g. a plan's statistics) are ignored."""
        if not isinstance(data, dict):
            raise ValueError(f"trajectory ({source}): expected a mapping with keys t, x, u, xdot")
        missing = [k for k in ("t", "x", "u", "xdot") if k not in data]
        if missing:
            raise ValueError(f"trajectory ({source}): missing key(s) {missing}; a trajectory file holds t, x, u, xdot")
        fmt = data.get("format", FORMAT)
        if fmt != FORMAT:
            raise ValueError(f"trajectory ({source}): format is {fmt!r}, expected {FORMAT!r}")
        try:
            return cls(*(np.asarray(data[k], dtype=float) for k in ("t", "x", "u", "xdot")))
        except ValueError as exc:
            raise ValueError(f"trajectory ({source}): {exc}") from exc

    def save(self, path: str | Path, extra: dict[str, Any] | None = None) -> Path:
        """Write to ``path``: NPZ if the suffix is ``.npz``, JSON otherwise.

        ``extra`` adds JSON-serialisable entries (JSON: top-level keys; NPZ: one
        ``meta`` entry holding them as a JSON string). Returns the path.
        """
        path = Path(path)
        extra = dict(extra or {})
        clash = sorted(set(extra) & {"format", "version", "state_names", "t", "x", "u", "xdot", "meta"})
        if clash:
            raise ValueError(f"Trajectory.save: extra keys {clash} clash with the trajectory's own; rename them")
        if path.suffix.lower() == ".npz":
            np.savez(
                path,
                t=self.t, x=self.x, u=self.u, xdot=self.xdot,
                meta=np.array(json.dumps({"format": FORMAT, "version": FORMAT_VERSION, **extra})),
            )
        else:
            path.write_text(json.dumps({**self.to_dict(), **extra}))
        return path

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        """Read a file written by :meth:`save` (or a plan file: extra keys are ignored)."""
        path = Path(path)
        try:
            if path.suffix.lower() == ".npz":
                with np.load(path, allow_pickle=False) as z:
                    data = {k: z[k] for k in z.files}
                if "meta" in data:
                    data.update({k: v for k, v in json.loads(str(data.pop("meta"))).items() if k in ("format", "version")})
            else:
                data = json.loads(path.read_text())
        except OSError as exc:
            raise ValueError(f"trajectory file {path}: cannot be read ({exc.strerror}); pass an existing file") from exc
        except (json.JSONDecodeError, ValueError) as exc:
            raise ValueError(f"trajectory file {path}: not a trajectory file ({exc})") from exc
        return cls.from_dict(data, source=str(path))


_SCAN = 8
"""Segments :func:`locate` steps forward from its hint before it bisects instead."""


@njit
def locate(knots: np.ndarray, tq: float, hint: int) -> int:  # pragma: no cover - compiled
    """Index ``i`` of the segment holding time ``tq`` (already within ``[t0, tf]``): the
    largest ``i <= K - 2`` with ``knots[i] <= tq`` (at a break, the later segment), as
    :meth:`Trajectory.state_at` finds it by ``searchsorted(side="right")``. The search
    starts at segment ``hint`` (the last one found: time moves forward in a run) and
    bisects when ``tq`` lies before it or more than a few segments after it."""
    last: int = knots.shape[0] - 2
    i = min(max(hint, 0), last)
    if knots[i] <= tq:
        for _ in range(_SCAN):
            if i >= last or knots[i + 1] > tq:
                return i
            i += 1
        if i >= last or knots[i + 1] > tq:
            return i
    lo: int = 0
    hi: int = knots.shape[0]  # bisect: first index with knots[idx] > tq
    while lo < hi:
        mid = (lo + hi) // 2
        if knots[mid] > tq:
            hi = mid
        else:
            lo = mid + 1
    return min(max(lo - 1, 0), last)


@njit
def hermite_state(knots: np.ndarray, x: np.ndarray, xdot: np.ndarray, tq: float, i: int,
                  out: np.ndarray) -> None:  # pragma: no cover - compiled
    """Write into ``out`` (7,) the cubic Hermite state at ``tq`` on segment ``i`` (the
    arithmetic of :meth:`Trajectory.state_at`, operation for operation)."""
    h = knots[i + 1] - knots[i]
    s = (tq - knots[i]) / h
    s2 = s * s
    s3 = s * s * s
    h00 = 2 * s3 - 3 * s2 + 1
    h10 = (s3 - 2 * s2 + s) * h
    h01 = -2 * s3 + 3 * s2
    h11 = (s3 - s2) * h
    for j in range(out.shape[0]):
        out[j] = h00 * x[i, j] + h10 * xdot[i, j] + h01 * x[i + 1, j] + h11 * xdot[i + 1, j]


@njit
def sample_state(knots: np.ndarray, x: np.ndarray, xdot: np.ndarray, tq: float, hint: np.ndarray,
                 out: np.ndarray) -> None:  # pragma: no cover - compiled
    """The state at ``tq`` (clipped to ``[t0, tf]``) into ``out`` (7,), the segment
    search starting at ``hint[0]``, which is then set to the segment found."""
    t0, tf = knots[0], knots[knots.shape[0] - 1]
    if tq < t0:
        tq = t0
    if tq > tf:
        tq = tf
    i = locate(knots, tq, hint[0])
    hint[0] = i
    hermite_state(knots, x, xdot, tq, i, out)


class Cursor:
    """Scalar sampling of one trajectory at times that mostly move forward (a tracker's
    ticks): :meth:`state_at` equals :meth:`Trajectory.state_at` for a scalar time, with
    the segment search started at the last segment found. Each consumer holds its own
    cursor (the trajectory itself stays immutable)."""

    def __init__(self, trajectory: Trajectory) -> None:
        self.trajectory = trajectory
        self.knots, self.x, self.xdot = trajectory.t, trajectory.x, trajectory.xdot
        self.hint = np.zeros(1, dtype=np.int64)
        self._tol = _TIME_RTOL * max(1.0, abs(trajectory.t0), abs(trajectory.tf))

    def state_at(self, t: float, out: np.ndarray | None = None) -> np.ndarray:
        """State (7,) at time ``t`` (s), into ``out`` if given; the range check and
        the values of :meth:`Trajectory.state_at`."""
        t = float(t)
        traj = self.trajectory
        if not (traj.t0 - self._tol <= t <= traj.tf + self._tol):
            traj.state_at(t)  # raises its error (non-finite, or outside the trajectory)
        if out is None:
            out = np.empty(NX)
        sample_state(self.knots, self.x, self.xdot, t, self.hint, out)
        return out


def concatenate(trajectories: Sequence[Trajectory], *, atol: float = 1e-9) -> Trajectory:
    """Join trajectories end to start into one.

    Each piece must start at the time and in the state where the previous one ends
    (to ``atol``, absolute, per entry). A boundary knot whose state, control and
    derivative agree is stored once; otherwise both knots are kept as a break (the
    control jumps there; sampling is right-continuous).

    Parameters
    ----------
    trajectories : sequence of Trajectory, non-empty, all with the same ``nu``.
    atol : float
        Tolerance for matching boundary times (s) and values.
    """
    pieces = list(trajectories)
    if not pieces:
        raise ValueError("concatenate: pass at least one trajectory")
    nu = pieces[0].nu
    t, x, u, xd = [pieces[0].t], [pieces[0].x], [pieces[0].u], [pieces[0].xdot]
    for i, (prev, nxt) in enumerate(zip(pieces, pieces[1:]), start=1):
        if nxt.nu != nu:
            raise ValueError(f"concatenate: trajectory {i} has nu = {nxt.nu}, the first has {nu}")
        ttol = max(atol, _TIME_RTOL * max(1.0, abs(prev.tf)))
        if abs(nxt.t0 - prev.tf) > ttol:
            raise ValueError(
                f"concatenate: trajectory {i} starts at t = {nxt.t0:g} s but trajectory {i - 1} ends at "
                f"{prev.tf:g} s; shift it (Trajectory.shifted) so that they meet"
            )
        gap = np.abs(nxt.x[0] - prev.x[-1])
        if gap.max() > atol:
            j = int(np.argmax(gap))
            raise ValueError(
                f"concatenate: trajectory {i} starts in a different state from where trajectory {i - 1} ends "
                f"({STATE_NAMES[j]} differs by {gap[j]:.3g}); pieces must meet in the same state"
            )
        same = np.allclose(nxt.u[0], prev.u[-1], rtol=0, atol=atol) and np.allclose(
            nxt.xdot[0], prev.xdot[-1], rtol=0, atol=atol
        )
        first = 1 if same else 0
        tn = nxt.t[first:].copy()
        if not same:
            tn[0] = prev.tf  # exactly equal times mark the break
        t.append(tn)
        x.append(nxt.x[first:])
        u.append(nxt.u[first:])
        xd.append(nxt.xdot[first:])
    return Trajectory(np.concatenate(t), np.concatenate(x), np.concatenate(u), np.concatenate(xd))

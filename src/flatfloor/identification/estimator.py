"""Identify a platform from its log: data in (:class:`~flatfloor.identification.data.IdentLog`),
estimates out (:class:`Identification`). No I/O.

Model (the rigid-body model of :mod:`flatfloor.model.platform`, written for least squares)
------------------------------------------------------------------------------------------
Motion capture tracks the marker; the centre of mass sits at ``c`` in the marker frame,
so ``p_marker = p_com - R(theta) c``. Thruster ``i`` pushes with the body acceleration
``g_i = F_i / m`` while its thrust flows: from ``d_open,i`` after its valve command opens
to ``d_close,i`` after it closes (effective delays: a first-order rise or decay of time
constant ``T`` weighs like ``T`` more delay; pose data cannot tell the two apart). Then

    p_marker(t) = P0 + V0 t + B t^2 / 2 + sum_i  g_i-weighted  iint R(theta) a_i  - R(theta(t)) c

with ``a_i(t)`` in {0, 1} the thrust's flow. The total angular momentum
``I thetadot + I_w omega`` changes only by the thrusters' and the floor's torques (the
wheel's motor and bearing friction are internal), so with ``phi = int omega``:

    theta(t) + rho phi(t) = Theta0 + W0 t + Beta t^2 / 2 + sum_i q_i iint a_i,   rho = I_w / I,  q_i = tau_i / I

and the rotor's absolute angle ``psi = theta + phi`` obeys
``I_w psiddot = k tau_cmd - b omega - c_f sign(omega)`` (motor gain, viscous and Coulomb friction).

The floor's push
----------------
The push the map predicts (``floor``) is subtracted; what the map misses is a constant
world-frame acceleration (and angular acceleration) per window of ``window`` seconds:
the ``B`` and ``Beta`` above, one per window, with ``P0, V0, Theta0, W0``. Each window's
nuisance terms are projected out, so they cost nothing to estimate. The excitation keeps
station, so over a window the unknown rest of the push hardly changes; pulses at four
headings separate the body-frame thrust from the world-frame push.

Estimation
----------
For fixed delays the model is linear in ``g, c, rho, q``; the delays enter through the
flow's edges, so Gauss-Newton with the edge derivatives (a ramp per edge) converges in a
few iterations. The wheel's rotor equation is a separate linear fit. The rotor inertia
``I_w`` (a datasheet figure) and the thruster mount points (marker frame) are taken from
the nominal platform: they set the scales, as the mass and stack inertia cannot be told
from the forces by motion alone. Then ``I = I_w / rho``, ``tau_i = I q_i`` and
``m = argmin sum_i (tau_i - m (p_i - c) x g_i)^2``.

Each pulse's own thrust error (valve repeatability) is a random effect: the last passes
are generalised least squares, its variance estimated by EM. Uncertainty: the
window-clustered (sandwich) covariance of the last linearised step, so residuals
correlated within a window (floor, noise) count as they are, propagated to the derived
quantities (mass, thrust, direction, torque) by ``bootstrap`` random draws.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import savgol_filter

from flatfloor.identification.data import IdentificationError, IdentLog
from flatfloor.model.platform import Platform
from flatfloor.sim.actuators import COULOMB_SMOOTHING

__all__ = ["IdentifyConfig", "Identification", "identify", "check_excitation"]


@dataclass(frozen=True)
class IdentifyConfig:
    """Settings of :func:`identify`.

    Attributes
    ----------
    window : float
        Length (s) of the windows over which the unmodelled floor push is a constant.
    floor_drift : int
        0: the unmodelled push is a constant per window; 1: it may also change
        linearly over the window (a cubic in time for the position).
    fine_dt : float
        Step (s) of the grid the thrust is integrated on (edges resolved to a fraction of it).
    iterations : int
        Gauss-Newton iterations at most (stops when the delays move less than 1 us).
    bootstrap : int
        Random draws that propagate the covariance to mass, thrust, direction, torque.
    outlier_sigma : float
        Pose samples further than this many robust sigmas from their neighbours' median
        are dropped (motion-capture outliers).
    min_pulses : int
        Pulses each thruster must have fired (with two lengths or more), else an error.
    min_rotation_deg : float
        Span of headings the log must cover (the centre of mass shows in rotation).
    pulse_noise : bool
        Model each pulse's own thrust error (valve repeatability) as a random effect
        (generalised least squares, its variance estimated); else plain least squares.
    seed : int
        Seed of the generator that propagates the uncertainties.
    """

    window: float = 10.0
    floor_drift: int = 0
    fine_dt: float = 5e-3
    iterations: int = 8
    bootstrap: int = 200
    outlier_sigma: float = 6.0
    min_pulses: int = 5
    min_rotation_deg: float = 60.0
    pulse_noise: bool = True
    seed: int = 0


@dataclass
class Identification:
    """Estimates, and their 1-sigma uncertainties in ``sigma`` (by name)."""

    mass: float
    inertia: float
    center_of_mass: np.ndarray            # (2,) m, marker frame
    force: np.ndarray                     # (n, 2) N, body frame
    torque: np.ndarray                    # (n,) N m about the centre of mass
    open_delay: np.ndarray                # (n,) s, effective (delay + rise)
    close_delay: np.ndarray               # (n,) s, effective (delay + fall)
    blowdown: float                       # thrust lost per N s spent (fraction)
    torque_gain: float | None
    viscous_friction: float | None
    coulomb_friction: float | None
    sigma: dict[str, np.ndarray | float] = field(default_factory=dict)
    residual_rms: dict[str, float] = field(default_factory=dict)
    info: dict[str, float | int | str] = field(default_factory=dict)

    @property
    def thrust(self) -> np.ndarray:
        """Thrust magnitude per thruster (N)."""
        return np.hypot(self.force[:, 0], self.force[:, 1])

    @property
    def direction(self) -> np.ndarray:
        """Unit force direction per thruster, body frame, (n, 2)."""
        return self.force / self.thrust[:, None]

    def platform_dict(self, nominal: Platform) -> dict:
        """The identified platform as a platform-file mapping: ``nominal`` with the
        estimates in place (mount points, bearings, limits and modules kept)."""
        d = nominal.to_dict()
        d["name"] = f"{nominal.name} (identified)"
        d["mass"] = float(self.mass)
        d["inertia"] = float(self.inertia)
        d["center_of_mass"] = [float(v) for v in self.center_of_mass]
        for i, t in enumerate(d["thrusters"]):
            t["direction"] = [float(v) for v in self.direction[i]]
            t["force"] = float(self.thrust[i])
            t["open_delay"] = float(max(self.open_delay[i], 0.0))
            t["close_delay"] = float(max(self.close_delay[i], 0.0))
            for k in ("rise_time", "fall_time"):
                t.pop(k, None)
        if d.get("reaction_wheel") is not None and self.torque_gain is not None:
            d["reaction_wheel"]["torque_gain"] = float(self.torque_gain)
            d["reaction_wheel"]["viscous_friction"] = float(max(self.viscous_friction or 0.0, 0.0))
            d["reaction_wheel"]["coulomb_friction"] = float(max(self.coulomb_friction or 0.0, 0.0))
        return d


# ---------------------------------------------------------------------- preprocessing
def _clean_pose(log: IdentLog, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Unwrapped pose with dropouts (NaN, repeated samples) and outliers marked invalid."""
    pose = np.array(log.pose, dtype=float)
    valid = np.all(np.isfinite(pose), axis=1)
    same = np.zeros(valid.size, dtype=bool)
    same[1:] = np.all(pose[1:] == pose[:-1], axis=1)  # a held (repeated) sample is no sample
    valid &= ~same
    idx = np.flatnonzero(valid)
    if idx.size < 100:
        raise IdentificationError(f"log {log.source}: fewer than 100 valid pose samples")
    th = pose[idx, 2]
    pose[idx, 2] = np.unwrap(th)
    for k in range(3):
        v = pose[idx, k]
        dev = v - savgol_filter(v, 11, 2) if v.size > 11 else np.zeros(v.size)
        s = 1.4826 * np.median(np.abs(dev)) + 1e-12
        bad = np.abs(dev) > sigma * s
        valid[idx[bad]] = False
    idx = np.flatnonzero(valid)
    pose[idx, 2] = np.unwrap(pose[idx, 2])
    return pose, valid


def _pulses(log: IdentLog) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per thruster, the commanded open intervals ``(starts, stops)`` (s)."""
    v = np.asarray(log.valves, dtype=bool)
    t = np.asarray(log.cmd_t, dtype=float)
    end = float(max(log.t[-1], t[-1] if t.size else log.t[-1]))
    out = []
    for i in range(v.shape[1]):
        d = np.diff(np.concatenate([[False], v[:, i], [False]]).astype(np.int8))
        on = np.flatnonzero(d == 1)
        off = np.flatnonzero(d == -1)
        starts = t[on]
        stops = np.where(off < t.size, t[np.minimum(off, t.size - 1)], end)
        out.append((starts, stops))
    return out


def check_excitation(log: IdentLog, platform: Platform, config: IdentifyConfig = IdentifyConfig()) -> None:
    """Refuse a log that lacks what a parameter needs, naming it (before any fit)."""
    where = f"log {log.source}"
    if log.n_thrusters != platform.n_thrusters:
        raise IdentificationError(f"{where}: {log.n_thrusters} valve channels, the platform has "
                                  f"{platform.n_thrusters} thrusters; pass the platform file of this platform")
    problems = []
    for i, (s, e) in enumerate(_pulses(log)):
        name = platform.thrusters[i].name or f"T{i}"
        if s.size == 0:
            problems.append(f"thruster {i} ({name}) never fires")
        elif s.size < config.min_pulses:
            problems.append(f"thruster {i} ({name}) fires only {s.size} pulses (need {config.min_pulses})")
        elif np.ptp(np.round(e - s, 3)) < 0.05:
            problems.append(f"thruster {i} ({name}) fires pulses of one length only ({np.median(e - s):.3f} s): "
                            "its thrust and valve delays cannot be told apart; fire pulses of several lengths")
    th = np.asarray(log.pose[:, 2], dtype=float)
    th = np.unwrap(th[np.isfinite(th)])
    span = math.degrees(float(np.ptp(th))) if th.size else 0.0
    if span < config.min_rotation_deg:
        problems.append(f"no rotation: the heading spans {span:.1f} deg (need {config.min_rotation_deg:g}); "
                        "the centre of mass shows only when the platform turns")
    if platform.has_wheel:
        if log.wheel_t.size < 100:
            problems.append("no wheel speed samples (encoder)")
        else:
            dt_cmd = np.diff(np.append(log.cmd_t, log.cmd_t[-1]))
            driven = float(np.sum(dt_cmd[np.abs(log.tau) > 0.05 * platform.wheel.max_torque]))
            w = np.asarray(log.wheel_speed)
            coast = np.interp(log.wheel_t, log.cmd_t, np.abs(log.tau), left=0.0) < 1e-9
            coasting = float(np.sum(np.abs(w[coast]) > 0.1 * platform.wheel.max_speed)) * float(np.median(np.diff(log.wheel_t)))
            if driven < 1.0:
                problems.append(f"the wheel is driven only {driven:.2f} s (need 1 s of spin-up: the motor gain)")
            if coasting < 2.0:
                problems.append(f"the wheel coasts at speed only {coasting:.2f} s (need 2 s with zero torque above "
                                "10 % of its speed limit: the friction)")
    if problems:
        raise IdentificationError(f"{where}: not enough excitation: " + "; ".join(problems)
                                  + " (record the excitation of 'flatfloor identify --excite')")


# ---------------------------------------------------------------------- integration on a fine grid
class _Grid:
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
        """``iint a`` at the samples, ``a`` (..., k) per cell (piecewise constant)."""
        dt = self.dt
        v = np.concatenate([np.zeros(a.shape[:-1] + (1,)), np.cumsum(a, axis=-1) * dt], axis=-1)
        p = np.concatenate([np.zeros(a.shape[:-1] + (1,)), np.cumsum(v[..., :-1] * dt + 0.5 * a * dt * dt, axis=-1)],
                           axis=-1)
        lo = p[..., self.i0]
        hi = p[..., self.i0 + 1]
        return lo + (hi - lo) * self.frac


def _pulse_responses(pulses, d_open, d_close, g, q, t, cos_t, sin_t, tv, win, sig_p, sig_th, left_t):
    """Each pulse's response (x, y, heading; weighted, projected) in the window it starts
    in, for :func:`_pulse_gls`: ``(window, x_rows, y_rows, heading_rows)``."""
    out = []
    b = win.bounds
    for i, (s, e) in enumerate(pulses):
        s1, e1 = s + d_open[i], np.maximum(e + d_close[i], s + d_open[i])
        mid = 0.5 * (s1 + e1)
        ce, se, f = np.interp(mid, t, cos_t), np.interp(mid, t, sin_t), np.interp(mid, t, left_t)
        wid = np.searchsorted(tv, s1)
        for k in range(s.size):
            if wid[k] >= tv.size:
                continue
            w = int(win.wid[wid[k]])
            rows = slice(b[w], b[w + 1])
            tt = tv[rows]
            v = 0.5 * (np.maximum(tt - s1[k], 0.0) ** 2 - np.maximum(tt - e1[k], 0.0) ** 2) * f[k]
            v = win.project_window(w, v)
            gx = g[i, 0] * ce[k] - g[i, 1] * se[k]
            gy = g[i, 0] * se[k] + g[i, 1] * ce[k]
            out.append((w, v * gx / sig_p, v * gy / sig_p, v * q[i] / sig_th))
    return out


def _ramps(t: np.ndarray, edges: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``sum_k w_k max(t - e_k, 0)`` at times ``t``; ``w`` (m, K) weights -> (m, N)."""
    if edges.size == 0:
        return np.zeros((w.shape[0], t.size))
    order = np.argsort(edges)
    e, w = edges[order], w[:, order]
    cw = np.concatenate([np.zeros((w.shape[0], 1)), np.cumsum(w, axis=1)], axis=1)
    cwe = np.concatenate([np.zeros((w.shape[0], 1)), np.cumsum(w * e, axis=1)], axis=1)
    j = np.searchsorted(e, t, side="left")
    return t * cw[:, j] - cwe[:, j]


def _cumtrapz2(t: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Double cumulative trapezoid of ``a`` (..., N) over the times ``t`` (N,)."""
    dt = np.diff(t)
    v = np.concatenate([np.zeros(a.shape[:-1] + (1,)), np.cumsum(0.5 * (a[..., 1:] + a[..., :-1]) * dt, axis=-1)], axis=-1)
    return np.concatenate([np.zeros(a.shape[:-1] + (1,)), np.cumsum(0.5 * (v[..., 1:] + v[..., :-1]) * dt, axis=-1)],
                          axis=-1)


# ---------------------------------------------------------------------- windows
class _Windows:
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
        self._inv = np.empty((self.n_windows, nb, nb))
        for w in range(self.n_windows):
            b = self.basis[self.bounds[w]:self.bounds[w + 1]]
            self._inv[w] = np.linalg.inv(b.T @ b) if self.usable[w] else np.eye(nb)

    def project(self, m: np.ndarray) -> np.ndarray:
        """``m`` (rows, k) at the valid samples minus its per-window polynomial fit."""
        out = m.copy()
        for w in range(self.n_windows):
            sl = slice(self.bounds[w], self.bounds[w + 1])
            if not self.usable[w]:
                out[sl] = 0.0
                continue
            b = self.basis[sl]
            out[sl] -= b @ (self._inv[w] @ (b.T @ m[sl]))
        return out

    def project_window(self, w: int, v: np.ndarray) -> np.ndarray:
        """``v`` (the rows of window ``w``) minus its polynomial fit."""
        if not self.usable[w]:
            return np.zeros_like(v)
        bm = self.basis[self.bounds[w]:self.bounds[w + 1]]
        return v - bm @ (self._inv[w] @ (bm.T @ v))

    def window_sums(self, m: np.ndarray, blocks: int = 1) -> np.ndarray:
        """Per-window sums (w, k) of the rows of ``m``, stacked as ``blocks`` copies of
        the valid samples (e.g. x, y and heading)."""
        n = self.rows.size
        out = np.zeros((self.n_windows, m.shape[1]))
        for blk in range(blocks):
            c = np.vstack([np.zeros((1, m.shape[1])), np.cumsum(m[blk * n:(blk + 1) * n], axis=0)])
            out += c[self.bounds[1:]] - c[self.bounds[:-1]]
        return out


def _gram(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a' b`` by einsum (one thread): on a shared machine multi-threaded BLAS spends its
    time in contended threads (measured 3.2 s against 0.9 s wall for 120 000 x 34
    rows under load)."""
    return np.einsum("rk,rj->kj", a, b)


def _normal_inverse(m: np.ndarray) -> np.ndarray:
    """Inverse of the normal matrix ``m`` over the parameters the data touch (non-zero
    diagonal), equilibrated by its diagonal for conditioning; zero rows and columns for
    the others."""
    n_par = m.shape[0]
    used = np.flatnonzero(np.diag(m) > 0)
    d = np.sqrt(np.diag(m)[used])
    minv = np.zeros((n_par, n_par))
    minv[np.ix_(used, used)] = np.linalg.inv(m[np.ix_(used, used)] / d[:, None] / d[None, :]) / d[:, None] / d[None, :]
    return minv


def _sandwich(minv: np.ndarray, score: np.ndarray, win: _Windows) -> np.ndarray:
    """The window-clustered covariance ``M^-1 (sum_w s_w s_w') M^-1`` with the small-
    sample factor ``nw / (nw - 1)`` over the usable windows, symmetrised."""
    nw = max(int(np.count_nonzero(win.usable)), 2)
    cov = minv @ (score.T @ score) @ minv * (nw / (nw - 1))
    return 0.5 * (cov + cov.T)


def _pulse_gls(jx: np.ndarray, zx: np.ndarray, tcols: np.ndarray, jr: np.ndarray, zt: np.ndarray, rcols: np.ndarray,
               win: _Windows, n_par: int, pulses: list[tuple[np.ndarray, np.ndarray, np.ndarray, int]],
               var: float) -> tuple[np.ndarray, np.ndarray, list[np.ndarray], float]:
    """Generalised least squares with a random impulse per pulse.

    Each pulse's thrust is off by its own factor ``1 + eps_k`` (valve repeatability,
    ``eps_k ~ N(0, var)``): the residual of the window a pulse starts in then holds
    ``eps_k u_k`` (``u_k`` the pulse's response in x, y and heading: ``pulses`` gives
    its window, its rows' values ``(3 rows-blocks stacked)`` as ``(window, x_rows, y_rows,
    t_rows)`` per pulse). Per window, ``C = I + var U U'`` by Woodbury. Returns the
    solution, its window-clustered covariance, the residuals (x and y stacked; heading)
    and the updated ``var`` (one EM step)."""
    n = win.rows.size
    b = win.bounds
    m = np.zeros((n_par, n_par))
    v = np.zeros(n_par)
    per_window: list[tuple] = []
    by_window: dict[int, list[int]] = {}
    for k, pk in enumerate(pulses):
        by_window.setdefault(int(pk[0]), []).append(k)
    for w in range(win.n_windows):
        rx = np.r_[b[w]:b[w + 1], n + b[w]:n + b[w + 1]]
        rt = np.arange(b[w], b[w + 1])
        ax = np.zeros((rx.size, n_par))
        ax[:, tcols] = jx[rx]
        at = np.zeros((rt.size, n_par))
        at[:, rcols] = jr[rt]
        a = np.vstack([ax, at])
        z = np.concatenate([zx[rx], zt[rt]])
        ks = by_window.get(w, [])
        if ks:
            u: np.ndarray | None = np.column_stack([np.concatenate([pulses[k][1], pulses[k][2], pulses[k][3]])
                                                    for k in ks])
            assert u is not None
            core: np.ndarray | None = np.linalg.inv(np.eye(len(ks)) / var + u.T @ u)
            assert core is not None
            ua, uz = u.T @ a, u.T @ z
            m += a.T @ a - ua.T @ core @ ua
            v += a.T @ z - ua.T @ core @ uz
        else:
            u = core = None
            m += a.T @ a
            v += a.T @ z
        per_window.append((a, z, u, core, ks))
    minv = _normal_inverse(m)
    x = minv @ v
    score = np.zeros((win.n_windows, n_par))
    res_x = np.zeros(2 * n)
    res_t = np.zeros(n)
    second = []
    for w, (a, z, u, core, _ks) in enumerate(per_window):
        r = z - a @ x
        nx = 2 * (b[w + 1] - b[w])
        rx = np.r_[b[w]:b[w + 1], n + b[w]:n + b[w + 1]]
        res_x[rx] = r[:nx]
        res_t[b[w]:b[w + 1]] = r[nx:]
        if u is None or core is None:
            score[w] = a.T @ r
            continue
        eps = core @ (u.T @ r)  # the pulses' factors (posterior means)
        score[w] = a.T @ (r - u @ eps)
        second.extend(eps**2 + np.diag(core))
    new_var = float(np.mean(second)) if second else var
    return x, _sandwich(minv, score, win), [res_x, res_t], new_var


def _joint_lsq(blocks: list[tuple[np.ndarray, np.ndarray, np.ndarray, int]], win: _Windows,
               n_par: int) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Least squares over several row blocks sharing parameters: each block is
    ``(J, z, columns, copies)`` (``J`` holds the block's columns ``columns`` of the
    full parameter vector, its rows ``copies`` stacks of the valid samples). Returns
    the solution (n_par,), its window-clustered covariance (see :func:`_lsq`) and each
    block's residuals."""
    m = np.zeros((n_par, n_par))
    v = np.zeros(n_par)
    for j, z, cols, _ in blocks:
        m[np.ix_(cols, cols)] += _gram(j, j)
        v[cols] += _gram(j, z[:, None])[:, 0]
    minv = _normal_inverse(m)
    x = minv @ v
    score = np.zeros((win.n_windows, n_par))
    residuals = []
    for j, z, cols, copies in blocks:
        r = z - j @ x[cols]
        residuals.append(r)
        score[:, cols] += win.window_sums(j * r[:, None], copies)
    return x, _sandwich(minv, score, win), residuals


def _lsq(a: np.ndarray, z: np.ndarray, win: _Windows, blocks: int) -> tuple[np.ndarray, np.ndarray]:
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
    cov = _sandwich(minv, score, win)
    return x / d, cov / d[:, None] / d[None, :]


# ---------------------------------------------------------------------- the fit
def identify(log: IdentLog, nominal: Platform, floor=None, config: IdentifyConfig = IdentifyConfig()) -> Identification:
    """Estimate the platform from ``log`` (see the module notes); ``floor`` is the map
    the platform ran on (its push is subtracted), None for none."""
    check_excitation(log, nominal, config)
    n = nominal.n_thrusters
    pose, valid = _clean_pose(log, config.outlier_sigma)
    t = np.asarray(log.t, dtype=float)
    vidx = np.flatnonzero(valid)
    tv = t[vidx]
    # heading at every sample (interpolated over dropouts), smoothed for the rotation matrices
    th_all = np.interp(t, tv, pose[vidx, 2])
    th_s = savgol_filter(th_all, 11, 2) if th_all.size > 11 else th_all
    grid = _Grid(float(t[0]), float(t[-1]), config.fine_dt, tv)
    th_mid = np.interp(grid.mid, t, th_s)
    cos_m, sin_m = np.cos(th_mid), np.sin(th_mid)
    pulses = _pulses(log)
    # wheel angle phi = int omega at the valid samples
    if nominal.has_wheel:
        wt, ws = np.asarray(log.wheel_t, float), np.asarray(log.wheel_speed, float)
        ok = np.isfinite(ws)
        wt, ws = wt[ok], ws[ok]
        phi_w = np.concatenate([[0.0], np.cumsum(0.5 * (ws[1:] + ws[:-1]) * np.diff(wt))])
        phi = np.interp(tv, wt, phi_w)
    else:
        phi = np.zeros(tv.size)
    # the map's push (acceleration, angular acceleration), double-integrated
    floor_acc = np.zeros((3, tv.size))
    if floor is not None and not getattr(floor, "is_flat", True):
        states = np.zeros((tv.size, 7))
        states[:, :3] = np.column_stack([pose[vidx, 0], pose[vidx, 1], th_s[vidx]])
        w = floor.wrench(states, nominal)
        floor_acc = _cumtrapz2(tv, np.vstack([w[:, 0] / nominal.mass, w[:, 1] / nominal.mass, w[:, 2] / nominal.inertia]))
    win = _Windows(t, valid, config.window, 2 + config.floor_drift, float(t[0]))
    px, py, th = pose[vidx, 0], pose[vidx, 1], pose[vidx, 2]
    cos_s, sin_s = np.cos(th_s[vidx]), np.sin(th_s[vidx])

    n_s = tv.size
    d_open = np.zeros(n)
    d_close = np.zeros(n)
    beta = 0.0
    # parameter layout: g (2n), c (2), rho, q (n), d_open (n), d_close (n), blowdown
    ig, ic, ir, iq, io, ix, ib = 0, 2 * n, 2 * n + 2, 2 * n + 3, 3 * n + 3, 4 * n + 3, 5 * n + 3
    n_par = 5 * n + 4
    g = np.zeros((n, 2))
    q = np.zeros(n)
    thrust = nominal.thrust.copy()
    sig_p, sig_th = 1e-3, math.radians(0.1)
    pulse_var = 0.02**2
    # what does not change between iterations, projected once: data, CoM and wheel columns
    zxy = win.project(np.column_stack([px - floor_acc[0], py - floor_acc[1]]))
    zx = np.concatenate([zxy[:, 0], zxy[:, 1]])
    zt = win.project((th - floor_acc[2])[:, None])[:, 0]
    com_x = win.project(np.column_stack([-cos_s, sin_s]))
    com_y = win.project(np.column_stack([-sin_s, -cos_s]))
    phi_p = win.project(-phi[:, None])[:, 0]
    cos_t, sin_t = np.cos(th_s), np.sin(th_s)
    history = []
    gls = 0  # generalised least-squares passes done (after plain Gauss-Newton converged)
    for it in range(config.iterations + 3):
        nonlinear = it > 0  # delays and blowdown from the second pass on (they need g and q)
        tcols = np.r_[ig:ir, io:n_par] if nonlinear else np.r_[ig:ir]
        rcols = np.r_[ir:io, io:n_par] if nonlinear else np.r_[ir:io]
        jx = np.empty((2 * n_s, tcols.size), order="F")
        jr = np.empty((n_s, rcols.size), order="F")
        flows = [grid.on_fraction(s + d_open[i], np.maximum(e + d_close[i], s + d_open[i]))
                 for i, (s, e) in enumerate(pulses)]
        # impulse spent so far (N s) and the thrust left (the tank blows down)
        fresh = np.concatenate([[0.0], np.cumsum(thrust @ np.array(flows)) * grid.dt])[:-1]
        # J' = F0 a (1 - beta J): what a blowing-down tank has spent, from the fresh-tank sum
        spent = -np.expm1(-beta * fresh) / beta if beta > 1e-12 else fresh
        left = 1.0 - beta * spent
        bx = np.zeros(grid.k)
        by = np.zeros(grid.k)
        bt = np.zeros(grid.k)
        for i, a in enumerate(flows):
            pr = win.project(grid.double(np.vstack([a * left * cos_m, a * left * sin_m, a * left])).T)
            jx[:n_s, 2 * i], jx[:n_s, 2 * i + 1] = pr[:, 0], -pr[:, 1]
            jx[n_s:, 2 * i], jx[n_s:, 2 * i + 1] = pr[:, 1], pr[:, 0]
            jr[:, 1 + i] = pr[:, 2]
            if nonlinear:
                aj = a * spent
                bx -= aj * (g[i, 0] * cos_m - g[i, 1] * sin_m)
                by -= aj * (g[i, 0] * sin_m + g[i, 1] * cos_m)
                bt -= aj * q[i]
        jx[:n_s, ic:ir], jx[n_s:, ic:ir] = com_x, com_y
        jr[:, 0] = phi_p
        if nonlinear:
            left_t = np.interp(t, grid.mid, left)
            for i, (s, e) in enumerate(pulses):
                for off, edges, sign in ((0, s + d_open[i], -1.0), (n, e + d_close[i], 1.0)):
                    ce, se = np.interp(edges, t, cos_t), np.interp(edges, t, sin_t)
                    f = sign * np.interp(edges, t, left_t)
                    wx = f * (g[i, 0] * ce - g[i, 1] * se)
                    wy = f * (g[i, 0] * se + g[i, 1] * ce)
                    r = win.project(_ramps(tv, edges, np.vstack([wx, wy, f * q[i]])).T)
                    col = ir + off + i  # position of the delay column in jx (after g, c)
                    jx[:n_s, col], jx[n_s:, col] = r[:, 0], r[:, 1]
                    jr[:, 1 + n + off + i] = r[:, 2]
            rb = win.project(grid.double(np.vstack([bx, by, bt])).T)
            jx[:n_s, -1], jx[n_s:, -1], jr[:, -1] = rb[:, 0], rb[:, 1], rb[:, 2]
        # model: z = J_lin p_lin + J_nl (d - d_cur); both blocks weighted by their noise
        if gls:
            resp = _pulse_responses(pulses, d_open, d_close, g, q, t, cos_t, sin_t, tv, win, sig_p, sig_th,
                                    np.interp(t, grid.mid, left))
            sol, cov, (res_x, res_t), pulse_var = _pulse_gls(jx / sig_p, zx / sig_p, tcols, jr / sig_th, zt / sig_th,
                                                             rcols, win, n_par, resp, pulse_var)
        else:
            sol, cov, (res_x, res_t) = _joint_lsq([(jx / sig_p, zx / sig_p, tcols, 2),
                                                  (jr / sig_th, zt / sig_th, rcols, 1)], win, n_par)
        sig_p = float(np.sqrt(np.mean(res_x**2))) * sig_p or sig_p
        sig_th = float(np.sqrt(np.mean(res_t**2))) * sig_th or sig_th
        active = np.union1d(tcols, rcols)
        base = np.zeros(n_par)
        base[io:ix], base[ix:ib], base[ib] = d_open, d_close, beta
        p = base.copy()
        p[active] = sol[active] + (base[active] if nonlinear else 0.0)
        g = p[ig:ic].reshape(n, 2)
        q = p[iq:io]
        thrust = np.hypot(g[:, 0], g[:, 1]) * nominal.mass
        step = np.abs(np.concatenate([p[io:ib] - base[io:ib], [(p[ib] - beta) * 1e3]])).max() if nonlinear else np.inf
        if nonlinear:
            d_open, d_close, beta = p[io:ix].copy(), p[ix:ib].copy(), float(p[ib])
        history.append(step)
        if gls >= 2:
            break
        if gls or (it > 1 and step < 1e-5) or it >= config.iterations - 1:
            if not config.pulse_noise:
                break
            gls += 1  # the last passes weigh each pulse's own thrust error (random effects)
    cov = cov[np.ix_(active, active)]
    # uncertainty: window-clustered (sandwich) covariance of the last linearised step,
    # propagated to the derived quantities by sampling
    rng = np.random.default_rng(config.seed)
    reps = []
    for draw in rng.multivariate_normal(np.zeros(active.size), cov, size=config.bootstrap, method="eigh"):
        pb = p.copy()
        pb[active] += draw
        reps.append(pb)
    reps_a = np.array(reps) if reps else p[None, :]

    wheel = _wheel_fit(log, nominal, pose, valid, t, config, rng) if nominal.has_wheel else None

    def derive(pv: np.ndarray, wheel_pv: np.ndarray | None) -> dict[str, np.ndarray]:
        gg = pv[ig:ic].reshape(n, 2)
        cc = pv[ic:ir]
        inertia = nominal.wheel.inertia / pv[ir] if nominal.has_wheel else float("nan")
        tq = inertia * pv[iq:io]
        pos = np.array([th_.position for th_ in nominal.thrusters])
        arm = (pos[:, 0] - cc[0]) * gg[:, 1] - (pos[:, 1] - cc[1]) * gg[:, 0]
        mass = float(np.dot(tq, arm) / np.dot(arm, arm))
        return {"mass": np.array(mass), "inertia": np.array(inertia), "com": cc, "force": mass * gg, "torque": tq,
                "open": pv[io:ix], "close": pv[ix:ib], "blowdown": np.array(pv[ib])}

    if not nominal.has_wheel:
        raise IdentificationError(f"platform {nominal.name}: no reaction wheel; the stack inertia and mass need the "
                                  "rotor as their reference (see docs/identification.md)")
    est = derive(p, None)
    boot = [derive(r, None) for r in reps_a]
    sigma: dict[str, np.ndarray | float] = {k: np.std(np.array([b[k] for b in boot]), axis=0) for k in est}
    thrust_b = np.array([np.hypot(b["force"][:, 0], b["force"][:, 1]) for b in boot])
    ang_b = np.array([np.arctan2(b["force"][:, 1], b["force"][:, 0]) for b in boot])
    sigma["thrust"] = np.std(thrust_b, axis=0)
    sigma["direction_rad"] = np.std(np.unwrap(ang_b, axis=0), axis=0)
    gain = visc = coul = None
    motor_delay = 0.0
    if wheel is not None:
        (gain, visc, coul, motor_delay, _lag), wsig, wres = wheel
        sigma.update(torque_gain=wsig[0], viscous_friction=wsig[1], coulomb_friction=wsig[2])
    out = Identification(
        mass=float(est["mass"]), inertia=float(est["inertia"]), center_of_mass=np.asarray(est["com"]),
        force=np.asarray(est["force"]), torque=np.asarray(est["torque"]), open_delay=np.asarray(est["open"]),
        close_delay=np.asarray(est["close"]), blowdown=float(est["blowdown"]), torque_gain=gain, viscous_friction=visc, coulomb_friction=coul,
        sigma=sigma,
        residual_rms={"position_m": sig_p, "heading_rad": sig_th, **({"rotor_rad": wheel[2]} if wheel else {})},
        info={"iterations": len(history), "pulse_noise": math.sqrt(pulse_var), "motor_delay_s": motor_delay, "windows": int(win.n_windows), "samples": int(n_s),
              "dropped_samples": int(t.size - n_s), "duration_s": float(t[-1] - t[0])},
    )
    _check_observable(out, nominal, log.source)
    return out


def _wheel_fit(log: IdentLog, nominal: Platform, pose: np.ndarray, valid: np.ndarray, t: np.ndarray,
               config: IdentifyConfig, rng: np.random.Generator):
    """Rotor equation ``I_w psiddot = k tau(t - d) - b omega - c sign(omega)`` by linear
    least squares over windows (nuisance: angle and rate per window), the motor delay
    ``d`` by a search; returns ``((k, b, c, d), sigmas of k, b, c, residual rms)``."""
    w = nominal.wheel
    wt, ws = np.asarray(log.wheel_t, float), np.asarray(log.wheel_speed, float)
    ok = np.isfinite(ws)
    wt, ws = wt[ok], ws[ok]
    # samples where pose and encoder are both valid: the encoder interpolated to the pose times
    sat_t = wt[np.abs(ws) >= 0.97 * w.max_speed]
    use = valid.copy()
    if sat_t.size:
        near = np.abs(t[:, None] - sat_t[None, :]).min(axis=1) if sat_t.size < 2000 else np.zeros(t.size)
        use &= near > config.window
    tv = t[use]
    phi_w = np.concatenate([[0.0], np.cumsum(0.5 * (ws[1:] + ws[:-1]) * np.diff(wt))])
    phi = np.interp(tv, wt, phi_w)
    th_v = pose[use, 2]
    grid = _Grid(float(t[0]), float(t[-1]), config.fine_dt, tv)
    om = np.interp(grid.mid, wt, ws)
    sgn = om / np.maximum(np.abs(om), COULOMB_SMOOTHING)  # the plant's Coulomb ramp (sim.actuators)
    win = _Windows(t, use, config.window, 1, float(t[0]))
    fixed = win.project(grid.double(np.vstack([-om, -sgn])).T / w.inertia)
    cmd_tau = np.clip(np.asarray(log.tau, float), -w.max_torque, w.max_torque)

    def fit(delay: float, lag: float):
        """The fit with the motor acting ``delay`` s after its command and poses ``lag`` s old."""
        idx = np.searchsorted(log.cmd_t + delay, grid.mid, side="right") - 1
        tau = np.where(idx >= 0, cmd_tau[np.clip(idx, 0, cmd_tau.size - 1)], 0.0)
        a = np.column_stack([win.project(grid.double(tau[None, :]).T / w.inertia), fixed])
        # the rotor's angle: the heading the pose shows now is the one of ``lag`` ago
        b = win.project((np.interp(tv + lag, tv, th_v) + phi)[:, None])[:, 0]
        sol, cov = _lsq(a, b, win, 1)
        return sol, cov, b - a @ sol

    # the motor's delay (command path): the residual's minimum over a grid, refined by a parabola
    def best(values: np.ndarray, cost_of) -> float:
        cost = np.array([cost_of(v) for v in values])
        k = int(np.clip(np.argmin(cost), 1, values.size - 2))
        c0, c1, c2 = cost[k - 1], cost[k], cost[k + 1]
        curv = c0 - 2 * c1 + c2
        step = float(values[1] - values[0])
        x = float(values[k] + 0.5 * step * (c0 - c2) / curv) if curv > 0 else float(values[k])
        return float(np.clip(x, values[0], values[-1]))

    grid_s = np.arange(0.0, 0.0801, 0.01)
    lag = 0.0  # the motion capture's latency is not separated (it shows in the valve delays)
    delay = best(grid_s, lambda d: np.sum(fit(d, lag)[2] ** 2))
    sol, cov, res = fit(delay, lag)
    sig = np.sqrt(np.diag(cov))
    return (float(sol[0]), float(sol[1]), float(sol[2]), delay, lag), sig, float(np.sqrt(np.mean(res**2)))


def _check_observable(out: Identification, nominal: Platform, source: str) -> None:
    """Refuse an estimate that is not finite or whose uncertainty says it was not excited."""
    bad = []
    values = {"mass": out.mass, "inertia": out.inertia}
    for k, v in values.items():
        s = float(out.sigma.get(k, 0.0))
        if not (math.isfinite(v) and v > 0 and math.isfinite(s) and s < 0.2 * v):
            bad.append(f"{k} ({v:.4g} +- {s:.2g})")
    thrust = out.thrust
    for i, th in enumerate(thrust):
        s = float(np.asarray(out.sigma["thrust"])[i])
        if not (math.isfinite(th) and th > 0 and math.isfinite(s) and s < 0.2 * th):
            bad.append(f"thruster {i} thrust ({th:.4g} +- {s:.2g} N)")
    if bad:
        raise IdentificationError(f"log {source}: these estimates are not determined by the log: {', '.join(bad)}; "
                                  "record the excitation of 'flatfloor identify --excite'")

"""The reaction wheel's rotor equation: motor gain, viscous and Coulomb friction, and the
command path's delay, fitted apart from the thrusters (its own linear least squares)."""

from __future__ import annotations

import numpy as np

from flatfloor.identification.data import IdentLog
from flatfloor.identification.gls import lsq
from flatfloor.identification.regressors import Grid
from flatfloor.identification.result import IdentifyConfig
from flatfloor.identification.windows import Windows
from flatfloor.model.platform import Platform
from flatfloor.sim.actuators import COULOMB_SMOOTHING

__all__ = ["wheel_fit"]


def wheel_fit(log: IdentLog, nominal: Platform, pose: np.ndarray, valid: np.ndarray, t: np.ndarray,
              config: IdentifyConfig, lag: float = 0.0):
    """Rotor equation ``I_w psiddot = k tau(t - d) - b omega - c sign(omega)`` by linear
    least squares over windows (nuisance: angle and rate per window), the motor delay
    ``d`` by a search, the poses taken ``lag`` s old against the encoder (the motion
    capture's latency, from the main fit); returns ``((k, b, c, d, lag), sigmas of k,
    b, c, residual rms)``."""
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
    grid = Grid(float(t[0]), float(t[-1]), config.fine_dt, tv)
    om = np.interp(grid.mid, wt, ws)
    sgn = om / np.maximum(np.abs(om), COULOMB_SMOOTHING)  # the plant's Coulomb ramp (sim.actuators)
    win = Windows(t, use, config.window, 1, float(t[0]))
    fixed = win.project(grid.double(np.vstack([-om, -sgn])).T / w.inertia)
    cmd_tau = np.clip(np.asarray(log.tau, float), -w.max_torque, w.max_torque)

    def fit(delay: float, lag: float):
        """The fit with the motor acting ``delay`` s after its command and poses ``lag`` s old."""
        idx = np.searchsorted(log.cmd_t + delay, grid.mid, side="right") - 1
        tau = np.where(idx >= 0, cmd_tau[np.clip(idx, 0, cmd_tau.size - 1)], 0.0)
        a = np.column_stack([win.project(grid.double(tau[None, :]).T / w.inertia), fixed])
        # the rotor's angle: the heading the pose shows now is the one of ``lag`` ago
        b = win.project((np.interp(tv + lag, tv, th_v) + phi)[:, None])[:, 0]
        sol, cov = lsq(a, b, win, 1)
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
    delay = best(grid_s, lambda d: np.sum(fit(d, lag)[2] ** 2))
    sol, cov, res = fit(delay, lag)
    sig = np.sqrt(np.diag(cov))
    return (float(sol[0]), float(sol[1]), float(sol[2]), delay, lag), sig, float(np.sqrt(np.mean(res**2)))

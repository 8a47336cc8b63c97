"""Thruster fault detection and isolation from the residual of the platform's momentum.

The platform's momentum ``p = [m xdot, m ydot, I thetadot + I_w omega_rw]`` (world-frame
linear momentum and the stack's total angular momentum, which the wheel cannot change)
moves only by the thrusters and the world::

    dp/dt = sum_i R(theta) w_i f_i e_i v_i(t) + b + [0, 0, k tau]

with ``w_i`` thruster ``i``'s body wrench per newton, ``f_i`` its nominal thrust, ``e_i``
its *efficiency* (the share of it the real thruster gives: thrust spread, mass, inertia
and torque-arm errors of the model, the tank's blowdown), ``v_i`` its valve state, ``b``
the floor's push (world frame, a random walk) and ``k tau`` the share of the wheel's
motor torque an inertia error of the model lets show. A linear Kalman filter on
``[p, b, e, k]`` (the efficiencies slow random walks), fed the *commanded* valves and wheel
torque and the mocap velocities and encoder speed, tracks the efficiencies and gives the
innovations of the no-fault hypothesis. A pulse is modelled as the platform file states
it: its valve delays and thrust rise and fall give it ``close_delay + fall_time -
open_delay - rise_time`` more on-time than commanded; when its edges really take effect is
uncertain by ``timing_s`` more (command path, mocap latency), so while a thruster is
commanded open, and that long after, the momentum's noise includes its wrench over that
time. A sample without fresh mocap velocities (a dropout) is not fused.

Each single-fault hypothesis is a *change* against the tracked model and adds a known
signature to the innovations (Willsky and Jones' generalised likelihood ratio):

- thruster ``i``'s efficiency steps down by ``theta`` (weak; stuck closed when nothing is
  left): a unit step of its efficiency state at the onset, which the filter's dynamics
  carry into the momentum each time it is commanded open;
- thruster ``i`` leaks a share ``theta`` of its thrust when commanded closed (stuck
  open: ``theta = 1``).

For each hypothesis the filter's response to the fault is propagated alongside it (its
signature), from each of a few onset times (every ``onset_spacing_s`` over the last
``window_s``), and the least-squares ``theta`` and the likelihood ratio of the
innovations follow in closed form. A fault is declared when the best hypothesis's
ratio passes ``threshold`` with a ``theta`` in its mode's range (the efficiency after the
step below ``weak_below``) for ``confirm_s`` in a row: that names the thruster and the
mode together. The angular channel carries most of the information: one 100 ms pulse of
the ESA platform's 10 N thruster moves ``L`` by 0.35 N m s against a measurement sigma of
0.06 N m s, and its eight thrusters have eight different (force direction, torque sign)
signatures. A stuck-closed or weak thruster can only be seen when it is commanded; a
stuck-open one is seen at once.

After a detection the filter's state is corrected by the fault's estimated effect and
takes the new health (the same fault is not found twice; a weak thruster that dies
later is found again), the hypotheses restart, and :attr:`FaultDetector.health` is what
the tracker reconfigures on (:mod:`flatfloor.system.fault_response`);
:meth:`FaultDetector.efficiency_estimate` is what the filter has learnt of each thruster.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flatfloor.core.errors import ConfigError
from flatfloor.core.interfaces import BuildContext
from flatfloor.core.jit import njit
from flatfloor.core.messages import Estimate, FaultDetection, Measurement, ThrusterHealth, ValveCommand
from flatfloor.core.options import make_config
from flatfloor.core.signals import X

__all__ = ["FaultDetectorConfig", "FaultDetector", "DEFAULT_DETECTOR_HZ", "default_detector_rate"]


@dataclass(frozen=True)
class FaultDetectorConfig:
    """Settings of :class:`FaultDetector`.

    Attributes
    ----------
    rate_hz : float or None
        Update rate (Hz); must divide the sensors' rate (it fuses mocap samples). None:
        :func:`default_detector_rate` of the sensors' rate (about 50 Hz).
    force_walk, torque_walk : float
        Random-walk rates of the floor's push ``b`` (N/sqrt(s), N m/sqrt(s)).
    force_sigma, torque_sigma : float
        Prior sigma of the floor's push (N, N m).
    momentum_noise : float
        Process noise on the linear momentum (N/sqrt(Hz)): unmodelled forces.
    angular_momentum_noise : float
        Process noise on the angular momentum (N m/sqrt(Hz)).
    window_s : float
        How far back (s) a fault's onset is looked for.
    onset_spacing_s : float
        Spacing (s) of the onset times tried within the window.
    threshold : float
        Log-likelihood ratio (twice the log, chi-square with one degree of freedom)
        the best hypothesis must pass: 36 is a 6-sigma fault.
    isolation : float
        How much the best hypothesis's ratio must exceed every other's before it is
        declared: two thrusters whose signatures share the torque are told apart by the
        (noisier) force, which takes a little longer.
    open_above : float
        A leak share above which a thruster is stuck open.
    weak_below : float
        An efficiency (1 - loss) below which a thruster is weak.
    closed_below : float
        An efficiency below which a thruster is stuck closed (else weak, with that scale).
    confirm_s : float
        How long (s) a fault must stay declared-worthy before it is declared.
    efficiency_sigma : float
        Prior sigma of each thruster's efficiency (its share of the nominal thrust, 1 at
        start): thrust spread, mass and inertia errors, torque-arm errors.
    efficiency_walk : float
        Random-walk rate of the efficiencies (1/sqrt(s)): slow drifts such as the tank's
        blowdown, which a stuck-open valve draining the tank makes fast; a fault is a
        change far faster than this.
    wheel_leak_sigma, wheel_leak_walk : float
        Prior sigma and random-walk rate (1/sqrt(s)) of the share of the wheel's motor
        torque that shows in the modelled angular momentum (an inertia error of the model).
    timing_s : float
        How uncertain (s) the moment a commanded valve edge takes effect is (command
        path, valve and mocap latencies beyond the platform file's valve delays): while a
        thruster is on, and that long after, the momentum's noise includes its wrench over
        this time.
    max_counter_duty : float
        The response: a stuck-open thruster whose wrench needs more than this duty of
        the healthy thrusters to cancel ends the run in a safe stop
        (:mod:`flatfloor.system.fault_response`).
    safe_stop_hold_s : float
        How long a safe stop holds the platform before the run ends (s).
    """

    rate_hz: float | None = None
    force_walk: float = 0.1
    torque_walk: float = 0.02
    force_sigma: float = 2.0
    torque_sigma: float = 0.3
    momentum_noise: float = 0.05
    angular_momentum_noise: float = 0.01
    window_s: float = 4.0
    onset_spacing_s: float = 1.0
    threshold: float = 36.0
    isolation: float = 25.0
    open_above: float = 0.5
    weak_below: float = 0.7
    closed_below: float = 0.3
    confirm_s: float = 0.2
    efficiency_sigma: float = 0.1
    efficiency_walk: float = 0.01
    wheel_leak_sigma: float = 0.1
    wheel_leak_walk: float = 0.001
    timing_s: float = 0.05
    max_counter_duty: float = 0.7
    safe_stop_hold_s: float = 10.0

    def __post_init__(self) -> None:
        if self.rate_hz is not None and not self.rate_hz > 0:
            raise ConfigError(f"detector.rate_hz must be > 0 (or left out: about 50 Hz), got {self.rate_hz!r}")
        for name in ("window_s", "onset_spacing_s", "threshold", "max_counter_duty", "safe_stop_hold_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"detector.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("isolation", "force_walk", "torque_walk", "force_sigma", "torque_sigma", "momentum_noise",
                     "angular_momentum_noise", "confirm_s", "efficiency_sigma", "efficiency_walk", "wheel_leak_sigma",
                     "wheel_leak_walk", "timing_s"):
            if not getattr(self, name) >= 0:
                raise ConfigError(f"detector.{name} must be zero or positive, got {getattr(self, name)!r}")
        if self.onset_spacing_s > self.window_s:
            raise ConfigError(f"detector.onset_spacing_s ({self.onset_spacing_s:g} s) must not exceed "
                              f"detector.window_s ({self.window_s:g} s)")
        if not 0.0 < self.closed_below < self.weak_below < 1.0:
            raise ConfigError(f"detector: need 0 < closed_below < weak_below < 1, got closed_below = "
                              f"{self.closed_below}, weak_below = {self.weak_below}")
        if not 0.0 < self.open_above < 1.0:
            raise ConfigError(f"detector.open_above must be in (0, 1), got {self.open_above}")


@njit
def _accumulate(b_on, m, last_on, prev, w, theta, valves, stuck, usable, extra, dt):  # pragma: no cover - compiled
    """In place: add an interval of ``dt`` s with ``valves`` held to the interval's input
    matrix ``b_on`` (3, n) (momentum change per unit efficiency of each thruster: its
    world wrench times its on-time, the pulse's effective extra on-time ``extra`` added
    when it closes), to the leak signatures ``m`` (3, n) and to the time since each
    thruster was last commanded open ``last_on`` (n,); ``prev`` (n,) the valves before."""
    n = w.shape[1]
    c, s = math.cos(theta), math.sin(theta)
    for i in range(n):
        wx = c * w[0, i] - s * w[1, i]
        wy = s * w[0, i] + c * w[1, i]
        wz = w[2, i]
        on = valves[i] or stuck[i]
        on_time = dt if on else 0.0
        if prev[i] and not valves[i] and not stuck[i]:
            on_time += extra[i]  # the pulse's tail (close delay, fall) beyond its head (open delay, rise)
        b_on[0, i] += wx * on_time
        b_on[1, i] += wy * on_time
        b_on[2, i] += wz * on_time
        if usable[i]:
            m[0, i] += wx * (dt - on_time)
            m[1, i] += wy * (dt - on_time)
            m[2, i] += wz * (dt - on_time)
        last_on[i] = 0.0 if valves[i] else last_on[i] + dt
        prev[i] = valves[i]


@njit
def _update_kernel(x, p, sens, a, c, b_on, tau_dt, m, period, q_rate, r, z, fuse):  # pragma: no cover - compiled
    """In place: the no-fault filter on ``[p, b, e, k]`` (momentum, floor push,
    thruster efficiencies, wheel-torque leak) predicted over ``period`` (s) with the
    interval's input matrix ``b_on`` (3, n) and wheel impulse ``tau_dt``, then updated
    with the measured momentum ``z`` (3,) of noise ``r`` (3, 3) if ``fuse``; each
    hypothesis's signature ``sens`` (onsets, N, h), the response of the filter's error
    to a unit fault, propagated alongside, and its sums ``a``, ``c`` (onsets, h) of
    ``G' S^-1 nu`` and ``G' S^-1 G``. Hypotheses ``h < n`` are steps of the
    efficiency state (set at their onsets), ``h >= n`` leaks (driven by ``m``)."""
    N = x.shape[0]
    n = b_on.shape[1]
    f = np.eye(N)
    for i in range(3):
        f[i, 3 + i] = period
        for j in range(n):
            f[i, 6 + j] = b_on[i, j]
    f[2, N - 1] = tau_dt
    x[:] = f @ x
    p[:, :] = f @ p @ f.T
    for i in range(N):
        p[i, i] += q_rate[i] * period
    n_on, _, n_h = sens.shape
    for o in range(n_on):
        sens[o] = f @ sens[o]
        for h in range(n, n_h):
            for i in range(3):
                sens[o, i, h] += m[i, h - n]
    if not fuse:
        return
    nu = z - x[:3]
    s = p[:3, :3] + r
    s_inv = np.linalg.inv(s)
    gain = np.ascontiguousarray(p[:, :3]) @ s_inv
    x += gain @ nu
    p -= gain @ np.ascontiguousarray(p[:3, :])
    p[:, :] = 0.5 * (p + p.T)
    w_nu = s_inv @ nu
    for o in range(n_on):
        g = sens[o, :3, :].copy()  # (3, h): the innovation's response to each hypothesis
        wg = s_inv @ g
        for h in range(n_h):
            a[o, h] += g[0, h] * w_nu[0] + g[1, h] * w_nu[1] + g[2, h] * w_nu[2]
            c[o, h] += g[0, h] * wg[0, h] + g[1, h] * wg[1, h] + g[2, h] * wg[2, h]
        sens[o] -= gain @ g


@njit
def _best_onsets(a, c, llr, theta, onset):  # pragma: no cover - compiled
    """Per hypothesis, the onset with the largest likelihood ratio ``a^2 / c`` among those
    whose least-squares ``theta = a / c`` is positive: writes it, its ``theta`` and its index."""
    n_on, n_h = a.shape
    for h in range(n_h):
        llr[h] = 0.0
        theta[h] = 0.0
        onset[h] = 0
        for o in range(n_on):
            if c[o, h] > 1e-12:
                th = a[o, h] / c[o, h]
                value = a[o, h] * th if th > 0.0 else 0.0
                if o == 0 or value > llr[h]:
                    llr[h] = value
                    theta[h] = th
                    onset[h] = o


DEFAULT_DETECTOR_HZ = 50.0
"""The rate a detector aims at when its config gives none (Hz)."""


def default_detector_rate(sensors_hz: float) -> float:
    """The detector's rate when none is given: the divisor of the sensors' rate
    ``sensors_hz`` (a whole number of mocap samples per update) nearest to
    :data:`DEFAULT_DETECTOR_HZ`, e.g. 50 Hz at 100 Hz mocap, 62.5 Hz at 125 Hz."""
    return sensors_hz / max(1, round(sensors_hz / DEFAULT_DETECTOR_HZ))


class FaultDetector:
    """Thruster fault detector (module notes); build with ``FaultDetector(context, **options)``.

    Interface (:class:`flatfloor.core.interfaces.FaultDetector`): :meth:`reset` at the first
    measurement, :meth:`predict` over each interval with the command applied (as the
    observer), :meth:`update` at ``rate_hz`` with the measurement and the estimate,
    returning the faults declared now; :attr:`health` is the health believed.
    Hypothesis ``h < n`` is "thruster h loses thrust", ``h >= n`` "thruster h - n leaks".
    """

    def __init__(self, context: BuildContext, **options) -> None:
        self.config = cfg = make_config(FaultDetectorConfig, options, "detector")
        self.rate_hz = cfg.rate_hz if cfg.rate_hz is not None else default_detector_rate(context.sensors.rate_hz)
        p = self.platform = context.platform
        n = self._n = p.n_thrusters
        self._names = [t.name for t in p.thrusters]
        # Body wrench of each thruster at full thrust, on [F_x, F_y, M_z] (3, n).
        self._w = np.ascontiguousarray(p.wrench_matrix[:, 1:] * p.thrust)
        # The pulse as the platform file states it: thrust starts open_delay after the
        # command and rises with rise_time, ends close_delay after it and falls with
        # fall_time, so a pulse gives (close_delay + fall_time - open_delay - rise_time)
        # more on-time than commanded (lumped at its end), and its edges take effect up to
        # the longer of the two lags (plus ``timing_s``) late.
        th = p.thrusters
        self._extra = np.array([t.close_delay + t.fall_time - t.open_delay - t.rise_time for t in th])
        self._edge_window = cfg.timing_s + max([max(t.open_delay + t.rise_time, t.close_delay + t.fall_time)
                                                for t in th] + [0.0])
        sig = context.sensors.sigmas
        self._r = np.diag([(p.mass * sig[X.xdot]) ** 2, (p.mass * sig[X.ydot]) ** 2,
                           (p.inertia * sig[X.thetadot]) ** 2 + (p.wheel.inertia * sig[X.omega_rw]) ** 2])
        self._q_nominal = np.array([cfg.momentum_noise ** 2] * 2 + [cfg.angular_momentum_noise ** 2]
                                   + [cfg.force_walk ** 2] * 2 + [cfg.torque_walk ** 2]
                                   + [cfg.efficiency_walk ** 2] * n + [cfg.wheel_leak_walk ** 2])
        self._onsets = max(1, int(round(cfg.window_s / cfg.onset_spacing_s)))
        self.reset_health()

    # ------------------------------------------------------------------ state
    def reset_health(self) -> None:
        """Believe every thruster healthy again."""
        self._efficiency = np.ones(self._n)
        self._stuck_open = np.zeros(self._n, dtype=np.bool_)
        self._usable = np.ones(self._n, dtype=np.bool_)
        self._detections: list[FaultDetection] = []

    @property
    def health(self) -> ThrusterHealth:
        """The thrusters' health believed now (copies)."""
        return ThrusterHealth(self._efficiency.copy(), self._stuck_open.copy())

    @property
    def detections(self) -> list[FaultDetection]:
        """Every fault declared since :meth:`reset`."""
        return list(self._detections)

    def efficiency_estimate(self) -> tuple[np.ndarray, np.ndarray]:
        """The tracked efficiency of each thruster (share of its nominal thrust) and its
        sigma, (n,) each: what the no-fault filter has learnt of the true thrusters."""
        n = self._n
        return self._x[6:6 + n].copy(), np.sqrt(np.maximum(np.diag(self._p)[6:6 + n], 0.0))

    def _momentum(self, y: np.ndarray) -> np.ndarray:
        p = self.platform
        return np.array([p.mass * y[X.xdot], p.mass * y[X.ydot],
                         p.inertia * y[X.thetadot] + p.wheel.inertia * y[X.omega_rw]])

    def _restart_hypotheses(self, t: float) -> None:
        h = 2 * self._n
        self._sens = np.zeros((self._onsets, self._x.size, h))  # d(filter error)/d(theta) per onset
        for o in range(self._onsets):
            self._start_onset(o)
        self._a = np.zeros((self._onsets, h))  # sum G' S^-1 nu
        self._c = np.zeros((self._onsets, h))  # sum G' S^-1 G
        self._next_onset = t + self.config.onset_spacing_s
        self._since = np.full(h, np.nan)

    def _start_onset(self, o: int) -> None:
        """Onset slot ``o`` starts now: a loss of thrust is a unit step down of the
        efficiency state of a usable thruster (its tracked value is what it changes from)."""
        self._sens[o] = 0.0
        for i in np.flatnonzero(self._usable):
            self._sens[o, 6 + i, i] = -1.0

    def reset(self, measurement: Measurement) -> None:
        """Start at the first measurement (all thrusters believed healthy)."""
        cfg, n = self.config, self._n
        self.reset_health()
        self._x = np.zeros(7 + n)  # [p (3), b (3), efficiencies (n), wheel-torque leak]
        self._x[:3] = self._momentum(measurement.y)
        self._x[6:6 + n] = 1.0
        self._p = np.zeros((7 + n, 7 + n))
        self._p[:3, :3] = self._r
        self._p[3:5, 3:5] = np.eye(2) * cfg.force_sigma ** 2
        self._p[5, 5] = cfg.torque_sigma ** 2
        self._p[6:6 + n, 6:6 + n] = np.eye(n) * cfg.efficiency_sigma ** 2
        self._p[6 + n, 6 + n] = cfg.wheel_leak_sigma ** 2
        self._q_rate = self._q_nominal.copy()
        self._theta = float(measurement.y[X.theta])
        self._rate = float(measurement.y[X.thetadot])
        self._last_on = np.full(n, np.inf)
        self._prev = np.zeros(n, dtype=np.bool_)
        self._restart_hypotheses(measurement.t)
        self._clear_interval()

    def _clear_interval(self) -> None:
        self._b_on = np.zeros((3, self._n))  # momentum change per unit efficiency of each thruster
        self._m = np.zeros((3, self._n))  # momentum change per unit leak of each thruster
        self._tau_dt = 0.0  # wheel motor impulse (N m s)
        self._dt = 0.0

    # ------------------------------------------------------------------ steps
    def predict(self, dt: float, command: ValveCommand) -> None:
        """Accumulate an interval of ``dt`` s with ``command`` held."""
        theta = self._theta + self._rate * (self._dt + 0.5 * dt)
        _accumulate(self._b_on, self._m, self._last_on, self._prev, self._w, theta,
                    np.asarray(command.valves, dtype=np.bool_), self._stuck_open, self._usable, self._extra, float(dt))
        self._tau_dt += float(command.tau) * dt
        self._dt += dt

    def _measurement_noise(self) -> np.ndarray:
        """The momentum's noise now: the sensors', plus, for each thruster commanded open
        within the edge window, its wrench over ``timing_s`` (when its thrust starts and
        ends is that uncertain: command path, valve and mocap latencies)."""
        recent = self._last_on <= self._edge_window
        if not recent.any():
            return self._r
        c, s = math.cos(self._theta), math.sin(self._theta)
        w = self._w[:, recent] * self._x[6:6 + self._n][recent] * self.config.timing_s
        v = np.vstack([c * w[0] - s * w[1], s * w[0] + c * w[1], w[2]])
        return self._r + v @ v.T

    def update(self, t: float, measurement: Measurement, estimate: Estimate | None = None) -> list[FaultDetection]:
        """Fuse ``measurement`` (its velocities and wheel speed) at time ``t`` (s) after
        the intervals predicted since the last update; returns the faults declared now.
        A sample without fresh mocap velocities (a dropout) only predicts."""
        T = self._dt
        if T <= 0.0:
            return []
        fuse = measurement.fresh("velocity")
        _update_kernel(self._x, self._p, self._sens, self._a, self._c, self._b_on, self._tau_dt, self._m, T,
                       self._q_rate, self._measurement_noise(), self._momentum(measurement.y), fuse)
        source = estimate.x if estimate is not None else measurement.y
        self._theta, self._rate = float(source[X.theta]), float(source[X.thetadot])
        self._clear_interval()
        found = self._decide(t) if fuse else []
        if not found and t >= self._next_onset - 1e-9:  # drop the oldest onset, start a new one
            self._sens = np.roll(self._sens, -1, axis=0)
            self._a = np.roll(self._a, -1, axis=0)
            self._c = np.roll(self._c, -1, axis=0)
            self._start_onset(self._onsets - 1)
            self._a[-1] = 0.0
            self._c[-1] = 0.0
            self._next_onset += self.config.onset_spacing_s
        return found

    # ------------------------------------------------------------------ decisions
    def statistics(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per hypothesis (2n,), the best over the onsets: the likelihood ratio, its
        ``theta``, the efficiency it implies (a loss) or the leak share, and the onset slot."""
        h = 2 * self._n
        llr, theta, onset = np.empty(h), np.empty(h), np.empty(h, dtype=np.int64)
        _best_onsets(self._a, self._c, llr, theta, onset)
        n = self._n
        idx = np.arange(n)
        after = self._x[6 + idx] + self._sens[onset[:n], 6 + idx, idx] * theta[:n]
        return llr, theta, np.concatenate([after, theta[n:]]), onset

    def _decide(self, t: float) -> list[FaultDetection]:
        cfg, n = self.config, self._n
        best, th, after, onset = self.statistics()
        if best.max() <= cfg.threshold:  # the common case: nothing to look at
            self._since[:] = np.nan
            return []
        plausible = np.concatenate([(after[:n] < cfg.weak_below) & (th[:n] <= 1.5), th[n:] > cfg.open_above])
        top = int(np.argmax(best))
        second = np.full(2 * n, best[top])  # every other hypothesis's best rival ...
        second[top] = np.max(np.delete(best, top))  # ... and the top one's
        flagged = (best > cfg.threshold) & plausible & (best - second > cfg.isolation)
        if not flagged.any():
            self._since[:] = np.nan
            return []
        self._since = np.where(flagged, np.fmin(self._since, t), np.nan)
        ready = flagged & (t - self._since >= cfg.confirm_s - 1e-9)
        if not np.any(ready):
            return []
        h = int(np.argmax(np.where(ready, best, -np.inf)))
        i = h % n
        # The filter ran on the wrong model since the onset: correct its state by the
        # fault's estimated effect (the generalised likelihood ratio's state update).
        self._x += self._sens[onset[h], :, h] * th[h]
        k = 6 + i
        if h >= n:
            mode, scale = "stuck_open", None
            self._stuck_open[i] = True
            self._efficiency[i] = 1.0
            self._x[k] = min(max(th[h], cfg.open_above), 1.0 + 3.0 * cfg.efficiency_sigma)
            self._p[k, :] = self._p[:, k] = 0.0
            self._p[k, k] = cfg.efficiency_sigma ** 2
        elif after[h] < cfg.closed_below:
            mode, scale = "stuck_closed", None
            self._efficiency[i] = 0.0
            self._x[k] = 0.0
            self._p[k, :] = self._p[:, k] = 0.0
            self._q_rate[k] = 0.0
        else:
            mode, scale = "weak", float(after[h])
            self._efficiency[i] = scale
            self._x[k] = scale
            self._p[k, :] = self._p[:, k] = 0.0
            self._p[k, k] = cfg.efficiency_sigma ** 2
        self._usable = ~self._stuck_open & (self._efficiency > 0.0)
        found = FaultDetection(i, self._names[i], mode, float(t), float(self._since[h]), scale)
        self._detections.append(found)
        # The floor's push may have taken part of the fault: let it re-converge.
        self._p[3:5, 3:5] += np.eye(2) * cfg.force_sigma ** 2
        self._p[5, 5] += cfg.torque_sigma ** 2
        self._restart_hypotheses(t)
        return [found]

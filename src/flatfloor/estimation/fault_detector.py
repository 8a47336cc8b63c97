"""Thruster fault detection and isolation from the residual of the platform's momentum.

The platform's momentum ``p = [m xdot, m ydot, I thetadot + I_w omega_rw]`` (world-frame
linear momentum and the stack's total angular momentum, which the wheel cannot change)
moves only by the thrusters and the world::

    dp/dt = sum_i R(theta) w_i f_i v_i(t) + b

with ``w_i`` thruster ``i``'s body wrench per newton, ``f_i`` its thrust, ``v_i`` its
valve state and ``b`` the floor's push (world frame, a random walk). A linear Kalman
filter on ``[p, b]``, fed the *commanded* valves and the mocap velocities and wheel
speed, gives the innovations of the no-fault hypothesis. Each single-fault hypothesis
adds a known signature to them (Willsky and Jones' generalised likelihood ratio):

- thruster ``i`` loses a share ``theta`` of its thrust when it is commanded open (weak;
  stuck closed is ``theta = 1``): the momentum misses ``theta R w_i f_i`` over its
  commanded on-time;
- thruster ``i`` leaks a share ``theta`` of its thrust when commanded closed (stuck
  open: ``theta = 1``).

For each hypothesis the filter's response to the fault is propagated alongside it (its
signature), from each of a few onset times (every ``onset_spacing_s`` over the last
``window_s``), and the least-squares ``theta`` and the likelihood ratio of the
innovations follow in closed form. A fault is declared when the best hypothesis's
ratio passes ``threshold`` with a ``theta`` in its mode's range for ``confirm_s`` in a
row: that names the thruster and the mode together. The angular channel carries most
of the information: one 100 ms pulse of the ESA platform's 10 N thruster moves ``L``
by 0.35 N m s against a measurement sigma of 0.06 N m s, and its eight thrusters have
eight different (force direction, torque sign) signatures. A stuck-closed or weak
thruster can only be seen when it is commanded; a stuck-open one is seen at once.

After a detection the filter's nominal model takes the new health (the same fault is not
found twice; a weak thruster that dies later is found again), the hypotheses restart,
and :attr:`FaultDetector.health` is what the tracker reconfigures on
(:mod:`flatfloor.system.fault_response`).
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
    max_counter_duty: float = 0.7
    safe_stop_hold_s: float = 10.0

    def __post_init__(self) -> None:
        if self.rate_hz is not None and not self.rate_hz > 0:
            raise ConfigError(f"detector.rate_hz must be > 0 (or left out: about 50 Hz), got {self.rate_hz!r}")
        for name in ("window_s", "onset_spacing_s", "threshold", "max_counter_duty", "safe_stop_hold_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"detector.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("isolation", "force_walk", "torque_walk", "force_sigma", "torque_sigma", "momentum_noise",
                     "angular_momentum_noise", "confirm_s"):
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
def _accumulate(nominal, m, w, theta, valves, stuck, eff, usable, dt):  # pragma: no cover - compiled
    """In place: add an interval of ``dt`` s to the predicted momentum change ``nominal``
    (3,) and to its sensitivity ``m`` (3, 2n) to each hypothesis (module notes)."""
    n = w.shape[1]
    c, s = math.cos(theta), math.sin(theta)
    for i in range(n):
        wx = c * w[0, i] - s * w[1, i]
        wy = s * w[0, i] + c * w[1, i]
        wz = w[2, i]
        on = valves[i] or stuck[i]
        on_time = dt if on else 0.0
        e = 1.0 if stuck[i] else eff[i]
        nominal[0] += wx * e * on_time
        nominal[1] += wy * e * on_time
        nominal[2] += wz * e * on_time
        if usable[i]:
            m[0, i] -= wx * e * on_time
            m[1, i] -= wy * e * on_time
            m[2, i] -= wz * e * on_time
            m[0, n + i] += wx * (dt - on_time)
            m[1, n + i] += wy * (dt - on_time)
            m[2, n + i] += wz * (dt - on_time)


@njit
def _update_kernel(x, p, sens, a, c, nominal, m, period, q_rate, r, z):  # pragma: no cover - compiled
    """In place: the no-fault filter's prediction over ``period`` (s) and its update with
    the measured momentum ``z`` (3,); each hypothesis's signature ``sens`` (onsets, 6, h)
    propagated alongside, and its sums ``a``, ``c`` (onsets, h) of ``G' S^-1 nu`` and
    ``G' S^-1 G``."""
    # Prediction: p += nominal + b T; b a random walk.
    for i in range(3):
        x[i] += period * x[3 + i] + nominal[i]
    f = np.eye(6)
    for i in range(3):
        f[i, 3 + i] = period
    p[:, :] = f @ p @ f.T
    for i in range(6):
        p[i, i] += q_rate[i] * period
    n_on, _, n_h = sens.shape
    for o in range(n_on):
        for h in range(n_h):
            for i in range(3):
                sens[o, i, h] += period * sens[o, 3 + i, h] + m[i, h]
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
def _best_onsets(a, c, llr, theta):  # pragma: no cover - compiled
    """Per hypothesis, the onset with the largest likelihood ratio ``a^2 / c`` among those
    whose least-squares ``theta = a / c`` is positive: writes it and its ``theta``."""
    n_on, n_h = a.shape
    for h in range(n_h):
        llr[h] = 0.0
        theta[h] = 0.0
        for o in range(n_on):
            if c[o, h] > 1e-12:
                th = a[o, h] / c[o, h]
                value = a[o, h] * th if th > 0.0 else 0.0
                if o == 0 or value > llr[h]:
                    llr[h] = value
                    theta[h] = th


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
        self._n = p.n_thrusters
        self._names = [t.name for t in p.thrusters]
        # Body wrench of each thruster at full thrust, on [F_x, F_y, M_z] (3, n).
        self._w = np.ascontiguousarray(p.wrench_matrix[:, 1:] * p.thrust)
        sig = context.sensors.sigmas
        self._r = np.diag([(p.mass * sig[X.xdot]) ** 2, (p.mass * sig[X.ydot]) ** 2,
                           (p.inertia * sig[X.thetadot]) ** 2 + (p.wheel.inertia * sig[X.omega_rw]) ** 2])
        self._q_rate = np.array([cfg.momentum_noise ** 2] * 2 + [cfg.angular_momentum_noise ** 2]
                                + [cfg.force_walk ** 2] * 2 + [cfg.torque_walk ** 2])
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

    def _momentum(self, y: np.ndarray) -> np.ndarray:
        p = self.platform
        return np.array([p.mass * y[X.xdot], p.mass * y[X.ydot],
                         p.inertia * y[X.thetadot] + p.wheel.inertia * y[X.omega_rw]])

    def _restart_hypotheses(self, t: float) -> None:
        h = 2 * self._n
        self._sens = np.zeros((self._onsets, 6, h))  # d(filter state)/d(theta) per onset
        self._a = np.zeros((self._onsets, h))  # sum G' S^-1 nu
        self._c = np.zeros((self._onsets, h))  # sum G' S^-1 G
        self._next_onset = t + self.config.onset_spacing_s
        self._since = np.full(h, np.nan)

    def reset(self, measurement: Measurement) -> None:
        """Start at the first measurement (all thrusters believed healthy)."""
        cfg = self.config
        self.reset_health()
        self._x = np.zeros(6)
        self._x[:3] = self._momentum(measurement.y)
        self._p = np.zeros((6, 6))
        self._p[:3, :3] = self._r
        self._p[3:5, 3:5] = np.eye(2) * cfg.force_sigma ** 2
        self._p[5, 5] = cfg.torque_sigma ** 2
        self._theta = float(measurement.y[X.theta])
        self._rate = float(measurement.y[X.thetadot])
        self._restart_hypotheses(measurement.t)
        self._clear_interval()

    def _clear_interval(self) -> None:
        self._nominal = np.zeros(3)  # momentum change the believed model predicts
        self._m = np.zeros((3, 2 * self._n))  # its change per unit theta of each hypothesis
        self._dt = 0.0

    # ------------------------------------------------------------------ steps
    def predict(self, dt: float, command: ValveCommand) -> None:
        """Accumulate an interval of ``dt`` s with ``command`` held."""
        theta = self._theta + self._rate * (self._dt + 0.5 * dt)
        _accumulate(self._nominal, self._m, self._w, theta, np.asarray(command.valves, dtype=np.bool_),
                    self._stuck_open, self._efficiency, self._usable, float(dt))
        self._dt += dt

    def update(self, t: float, measurement: Measurement, estimate: Estimate | None = None) -> list[FaultDetection]:
        """Fuse ``measurement`` (its velocities and wheel speed) at time ``t`` (s) after
        the intervals predicted since the last update; returns the faults declared now."""
        T = self._dt
        if T <= 0.0:
            return []
        _update_kernel(self._x, self._p, self._sens, self._a, self._c, self._nominal, self._m, T, self._q_rate,
                       self._r, self._momentum(measurement.y))
        source = estimate.x if estimate is not None else measurement.y
        self._theta, self._rate = float(source[X.theta]), float(source[X.thetadot])
        self._clear_interval()
        found = self._decide(t)
        if not found and t >= self._next_onset - 1e-9:  # drop the oldest onset, start a new one
            self._sens = np.roll(self._sens, -1, axis=0)
            self._a = np.roll(self._a, -1, axis=0)
            self._c = np.roll(self._c, -1, axis=0)
            self._sens[-1] = 0.0
            self._a[-1] = 0.0
            self._c[-1] = 0.0
            self._next_onset += self.config.onset_spacing_s
        return found

    # ------------------------------------------------------------------ decisions
    def statistics(self) -> tuple[np.ndarray, np.ndarray]:
        """Per hypothesis (2n,), the best over the onsets: the likelihood ratio and its ``theta``."""
        llr, theta = np.empty(2 * self._n), np.empty(2 * self._n)
        _best_onsets(self._a, self._c, llr, theta)
        return llr, theta

    def _decide(self, t: float) -> list[FaultDetection]:
        cfg, n = self.config, self._n
        best, th = self.statistics()
        if best.max() <= cfg.threshold:  # the common case: nothing to look at
            self._since[:] = np.nan
            return []
        eff = np.concatenate([self._efficiency, self._efficiency]) * (1.0 - th)
        plausible = np.concatenate([(eff[:n] < cfg.weak_below) & (th[:n] <= 1.5), th[n:] > cfg.open_above])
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
        with np.errstate(divide="ignore", invalid="ignore"):
            ratios = np.where((self._c[:, h] > 1e-12) & (self._a[:, h] > 0), self._a[:, h] ** 2 / self._c[:, h], 0.0)
        self._x += self._sens[int(np.argmax(ratios)), :, h] * th[h]
        if h >= n:
            mode, scale = "stuck_open", None
            self._stuck_open[i] = True
            self._efficiency[i] = 1.0
        elif eff[h] < cfg.closed_below:
            mode, scale = "stuck_closed", None
            self._efficiency[i] = 0.0
        else:
            mode, scale = "weak", float(eff[h])
            self._efficiency[i] = scale
        self._usable = ~self._stuck_open & (self._efficiency > 0.0)
        found = FaultDetection(i, self._names[i], mode, float(t), float(self._since[h]), scale)
        self._detections.append(found)
        # The floor's push may have taken part of the fault: let it re-converge.
        self._p[3:5, 3:5] += np.eye(2) * cfg.force_sigma ** 2
        self._p[5, 5] += cfg.torque_sigma ** 2
        self._restart_hypotheses(t)
        return [found]

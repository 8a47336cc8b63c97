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

After a detection the filter's state is corrected by the fault's estimated effect, its
covariance grows by that estimate's uncertainty (the state's response to the fault times
theta's variance, plus the error the onset grid leaves, :meth:`FaultDetector._onset_spread`;
not a reset of the floor push to its prior, in which a second fault soon after the first
would hide), and it takes the new health (the same fault is not
found twice; a weak thruster that dies later is found again), the hypotheses restart, and :attr:`FaultDetector.health` is what
the tracker reconfigures on (:mod:`flatfloor.system.fault_response`);
:meth:`FaultDetector.efficiency_estimate` is what the filter has learnt of each thruster.
With ``online_efficiency`` the health also carries those tracked efficiencies (with a
hysteresis, ``online_min_change``), so the tracker compensates a weak or strong thruster
without a declaration; the loop reconfigures on any change of the health.

Cost: the detector runs at every sensor sample of every run, so its update is one compiled
call (:func:`_step_packed`) that takes in the intervals :meth:`FaultDetector.predict` has
buffered, predicts and fuses, and does the statistics and the decision's arithmetic;
Python runs only to declare a fault. Its state is packed in three flat arrays
(:func:`_pack`) whose named parts are views, because a numba call costs per argument.
A stuck-closed thruster the tracker leaves idle is tested by the modulator's health-check
pulses (:mod:`flatfloor.control.wrench_sigma_delta`, ``health_check_s``).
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
    level_window_s : float
        The level test: a usable thruster whose tracked efficiency is now below
        ``weak_below`` of what it was this long ago (s), by ``level_sigmas`` of the two
        values' sigmas, is declared weak (stuck closed below ``closed_below``) at its
        tracked efficiency. It catches a loss the efficiency walk has taken a pulse at a
        time as drift (a rarely fired thruster). The drop must be there ``window_s`` ago
        too: a newer loss is the likelihood ratio's, which sees the change itself. 0: no
        level test.
    level_sigmas : float
        How many sigmas the drop of the level test must be.
    online_efficiency : bool
        Hand the tracker (:attr:`FaultDetector.health`) each usable thruster's *tracked*
        efficiency, not only the declared faults' scales, so that a weak thruster is
        compensated without a declaration or an identification. Checked once per
        ``onset_spacing_s``; the believed efficiencies change (all at once) only when
        one of them is ``online_min_change`` off the tracked value, so the tracker is
        not reconfigured at every update.
    online_min_change : float
        The hysteresis of ``online_efficiency``: the smallest change of a tracked
        efficiency (share of the nominal thrust) that is handed on.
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
    level_window_s: float = 30.0
    level_sigmas: float = 4.0
    online_efficiency: bool = False
    online_min_change: float = 0.1

    def __post_init__(self) -> None:
        if self.rate_hz is not None and not self.rate_hz > 0:
            raise ConfigError(f"detector.rate_hz must be > 0 (or left out: about 50 Hz), got {self.rate_hz!r}")
        for name in ("window_s", "onset_spacing_s", "threshold", "max_counter_duty", "safe_stop_hold_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"detector.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("isolation", "force_walk", "torque_walk", "force_sigma", "torque_sigma", "momentum_noise",
                     "angular_momentum_noise", "confirm_s", "efficiency_sigma", "efficiency_walk", "wheel_leak_sigma",
                     "wheel_leak_walk", "timing_s", "level_window_s", "level_sigmas", "online_min_change"):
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
        if not isinstance(self.online_efficiency, bool):
            raise ConfigError(f"detector.online_efficiency must be true or false, got {self.online_efficiency!r}")


_IDLE = -2
"""What :func:`_update_kernel` returns when no time has passed since the last update."""


@njit
def _predict_kernel(acc, b_on, m, last_on, prev, w, valves, stuck, usable, extra, dt, tau):  # pragma: no cover - compiled
    """In place: add an interval of ``dt`` s with ``valves`` held and wheel torque ``tau``
    to the interval's input matrix ``b_on`` (3, n) (momentum change per unit efficiency
    of each thruster: its world wrench times its on-time, the pulse's effective extra
    on-time ``extra`` added when it closes), to the leak signatures ``m`` (3, n), to the
    time since each thruster was last commanded open ``last_on`` (n,) and to ``acc`` =
    ``[wheel impulse, interval length, heading at its start, turn rate]``; ``prev`` (n,)
    the valves before."""
    n = w.shape[1]
    theta = acc[2] + acc[3] * (acc[1] + 0.5 * dt)  # the heading mid-interval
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
    acc[0] += tau * dt
    acc[1] += dt


@njit
def _flush_kernel(count, valves, dts, taus, acc, b_on, m, last_on, prev, w, stuck, usable, extra):  # pragma: no cover
    """:func:`_predict_kernel` over the ``count[0]`` intervals buffered in ``valves`` (K, n),
    ``dts`` and ``taus`` (K,), in order; empties the buffer."""
    for k in range(count[0]):
        _predict_kernel(acc, b_on, m, last_on, prev, w, valves[k], stuck, usable, extra, dts[k], taus[k])
    count[0] = 0


@njit
def _statistics_kernel(x, sens, a, c, n, llr, theta, after, onset):  # pragma: no cover - compiled
    """Per hypothesis, the onset with the largest likelihood ratio ``a^2 / c`` among those
    whose least-squares ``theta = a / c`` is positive: writes it, its ``theta``, the
    efficiency it implies (``h < n``: the tracked one after the step) or the leak share
    (``h >= n``: ``theta``), and the onset slot."""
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
        if h < n:
            after[h] = x[6 + h] + sens[onset[h], 6 + h, h] * theta[h]
        else:
            after[h] = theta[h]


@njit
def _update_kernel(x, p, sens, a, c, since, llr, theta, after, onset, count, valves, dts, taus, prev, stuck, usable,
                   extra, b_on, m, acc, q_rate, r, last_on, edge_window, w, timing_s, y, body, fuse, t, heading, rate,
                   limits):  # pragma: no cover - compiled
    """One detector update, in place: the intervals still buffered (``count`` ...
    ``extra``, as :func:`_flush_kernel`'s) accumulated, the no-fault filter on ``[p, b, e,
    k]`` (momentum, floor push, thruster efficiencies, wheel-torque leak) predicted over
    the interval accumulated in ``b_on`` (3, n), ``m`` and ``acc`` (:func:`_predict_kernel`,
    cleared here for the next one), then, if ``fuse``, updated with the momentum of the measured
    state ``y`` (``body`` = [mass, inertia, wheel inertia]), of the sensors' noise ``r``
    (3, 3) plus, for each thruster commanded open within ``edge_window`` s, its wrench
    over ``timing_s``. Each hypothesis's signature ``sens`` (onsets, N, h), the response
    of the filter's error to a unit fault, is propagated alongside, with its sums ``a``,
    ``c`` (onsets, h) of ``G' S^-1 nu`` and ``G' S^-1 G``; hypotheses ``h < n`` are
    steps of the efficiency state (set at their onsets), ``h >= n`` leaks (driven by
    ``m``). Then the statistics (:func:`_statistics_kernel`, into ``llr``, ``theta``,
    ``after``, ``onset``) and the decision's arithmetic: ``limits`` = [threshold,
    isolation, weak_below, open_above, confirm_s]; ``since`` (h,) when each hypothesis
    became declare-worthy. Returns the hypothesis to declare now, or -1 (``_IDLE``, -2,
    when no time has passed since the last update: only the buffer is taken in). ``heading``
    and ``rate`` (the estimate's) start the next interval."""
    _flush_kernel(count, valves, dts, taus, acc, b_on, m, last_on, prev, w, stuck, usable, extra)
    if acc[1] <= 0.0:  # no time has passed since the last update: nothing to do
        return _IDLE
    N = x.shape[0]
    n = b_on.shape[1]
    period, tau_dt = acc[1], acc[0]
    # The momentum's noise now (before the prediction: the heading and efficiencies of the last update).
    s = r.copy()
    cth, sth = math.cos(acc[2]), math.sin(acc[2])
    for i in range(n):
        if last_on[i] <= edge_window:
            k = x[6 + i] * timing_s
            v0 = (cth * w[0, i] - sth * w[1, i]) * k
            v1 = (sth * w[0, i] + cth * w[1, i]) * k
            v2 = w[2, i] * k
            s[0, 0] += v0 * v0
            s[0, 1] += v0 * v1
            s[0, 2] += v0 * v2
            s[1, 1] += v1 * v1
            s[1, 2] += v1 * v2
            s[2, 2] += v2 * v2
    s[1, 0], s[2, 0], s[2, 1] = s[0, 1], s[0, 2], s[1, 2]
    # Prediction x <- F x, P <- F P F' + Q: F is the identity but for rows 0-2 (the
    # momentum), which take period * b, the interval's input matrix times e, and the
    # wheel impulse times k; those rows read only states 3.. (unchanged), so in place.
    for i in range(3):
        acc_i = x[i] + period * x[3 + i]
        for j in range(n):
            acc_i += b_on[i, j] * x[6 + j]
        if i == 2:
            acc_i += tau_dt * x[N - 1]
        x[i] = acc_i
    for i in range(3):  # rows: F P
        for col in range(N):
            v = p[i, col] + period * p[3 + i, col]
            for j in range(n):
                v += b_on[i, j] * p[6 + j, col]
            if i == 2:
                v += tau_dt * p[N - 1, col]
            p[i, col] = v
    for i in range(3):  # columns: (F P) F'
        for row in range(N):
            v = p[row, i] + period * p[row, 3 + i]
            for j in range(n):
                v += b_on[i, j] * p[row, 6 + j]
            if i == 2:
                v += tau_dt * p[row, N - 1]
            p[row, i] = v
    for i in range(N):
        p[i, i] += q_rate[i] * period
    n_on, _, n_h = sens.shape
    for o in range(n_on):
        for i in range(3):
            for h in range(n_h):
                v = sens[o, i, h] + period * sens[o, 3 + i, h]
                for j in range(n):
                    v += b_on[i, j] * sens[o, 6 + j, h]
                if i == 2:
                    v += tau_dt * sens[o, N - 1, h]
                sens[o, i, h] = v
            for h in range(n, n_h):
                sens[o, i, h] += m[i, h - n]
    # The next interval starts here.
    b_on[:, :] = 0.0
    m[:, :] = 0.0
    acc[0] = 0.0
    acc[1] = 0.0
    acc[2] = heading
    acc[3] = rate
    if not fuse:
        return -1
    z0 = body[0] * y[3]
    z1 = body[0] * y[4]
    z2 = body[1] * y[5] + body[2] * y[6]
    nu = np.array([z0 - x[0], z1 - x[1], z2 - x[2]])
    for i in range(3):
        for j in range(3):
            s[i, j] += p[i, j]
    s_inv = np.linalg.inv(s)
    gain = np.empty((N, 3))
    for row in range(N):
        for j in range(3):
            gain[row, j] = p[row, 0] * s_inv[0, j] + p[row, 1] * s_inv[1, j] + p[row, 2] * s_inv[2, j]
    top = p[:3, :].copy()
    for row in range(N):
        x[row] += gain[row, 0] * nu[0] + gain[row, 1] * nu[1] + gain[row, 2] * nu[2]
        for col in range(N):
            p[row, col] -= gain[row, 0] * top[0, col] + gain[row, 1] * top[1, col] + gain[row, 2] * top[2, col]
    for row in range(N):
        for col in range(row + 1, N):
            v = 0.5 * (p[row, col] + p[col, row])
            p[row, col] = v
            p[col, row] = v
    w_nu = s_inv @ nu
    g = np.empty((3, n_h))
    for o in range(n_on):
        for i in range(3):
            for h in range(n_h):
                g[i, h] = sens[o, i, h]  # the innovation's response to each hypothesis
        for h in range(n_h):
            wg0 = s_inv[0, 0] * g[0, h] + s_inv[0, 1] * g[1, h] + s_inv[0, 2] * g[2, h]
            wg1 = s_inv[1, 0] * g[0, h] + s_inv[1, 1] * g[1, h] + s_inv[1, 2] * g[2, h]
            wg2 = s_inv[2, 0] * g[0, h] + s_inv[2, 1] * g[1, h] + s_inv[2, 2] * g[2, h]
            a[o, h] += g[0, h] * w_nu[0] + g[1, h] * w_nu[1] + g[2, h] * w_nu[2]
            c[o, h] += g[0, h] * wg0 + g[1, h] * wg1 + g[2, h] * wg2
        for row in range(N):
            for h in range(n_h):
                sens[o, row, h] -= gain[row, 0] * g[0, h] + gain[row, 1] * g[1, h] + gain[row, 2] * g[2, h]
    # The decision's arithmetic: the best hypothesis, if it passes the threshold, is
    # plausible in its mode and beats every other by the isolation margin, for confirm_s.
    _statistics_kernel(x, sens, a, c, n, llr, theta, after, onset)
    threshold, isolation, weak_below, open_above, confirm_s = limits[0], limits[1], limits[2], limits[3], limits[4]
    best = 0
    for h in range(1, n_h):
        if llr[h] > llr[best]:
            best = h
    flagged = llr[best] > threshold
    if flagged:
        rival = -np.inf
        for h in range(n_h):
            if h != best and llr[h] > rival:
                rival = llr[h]
        plausible = (after[best] < weak_below and theta[best] <= 1.5) if best < n else theta[best] > open_above
        flagged = plausible and llr[best] - rival > isolation
    for h in range(n_h):  # only the best can beat every other by a positive margin
        if not (flagged and h == best):
            since[h] = np.nan
    if not flagged:
        return -1
    if not since[best] <= t:  # nan: it starts now
        since[best] = t
    return best if t - since[best] >= confirm_s - 1e-9 else -1


_BUFFER = 8
"""Intervals :meth:`FaultDetector.predict` buffers before it accumulates them itself (the
update takes in the rest; two per update at the default rates)."""

_FLOAT_PARTS = ("x", "p", "sens", "a", "c", "since", "llr", "theta", "after", "b_on", "m", "acc", "q_rate", "r",
                "last_on", "buf_dt", "buf_tau", "w", "extra", "body", "limits", "consts")
"""The detector's float state, in the order it is packed in one array (:func:`_pack`)."""
_INT_HEAD = 4  # [buffered intervals, n, onsets, buffer size], then the float parts' offsets, then ``onset``


def _float_shapes(n: int, n_on: int) -> dict[str, tuple[int, ...]]:
    big, h = 7 + n, 2 * n
    return {"x": (big,), "p": (big, big), "sens": (n_on, big, h), "a": (n_on, h), "c": (n_on, h), "since": (h,),
            "llr": (h,), "theta": (h,), "after": (h,), "b_on": (3, n), "m": (3, n), "acc": (4,), "q_rate": (big,),
            "r": (3, 3), "last_on": (n,), "buf_dt": (_BUFFER,), "buf_tau": (_BUFFER,), "w": (3, n), "extra": (n,),
            "body": (3,), "limits": (5,), "consts": (2,)}


def _pack(n: int, n_on: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """The detector's state as three flat arrays (float, int, bool), so that a compiled
    call takes a handful of arguments (a numba call costs per argument), and named views
    of their parts for the Python side (:func:`_unpack` is the compiled side's)."""
    shapes = _float_shapes(n, n_on)
    sizes = [int(np.prod(shapes[name])) for name in _FLOAT_PARTS]
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    floats = np.zeros(int(offsets[-1]))
    ints = np.zeros(_INT_HEAD + len(_FLOAT_PARTS) + 2 * n, dtype=np.int64)
    ints[1:_INT_HEAD] = n, n_on, _BUFFER
    ints[_INT_HEAD:_INT_HEAD + len(_FLOAT_PARTS)] = offsets[:-1]
    bools = np.zeros(_BUFFER * n + 3 * n, dtype=np.bool_)
    views: dict[str, np.ndarray] = {name: floats[offsets[k]:offsets[k + 1]].reshape(shapes[name])
                                    for k, name in enumerate(_FLOAT_PARTS)}
    views["onset"] = ints[_INT_HEAD + len(_FLOAT_PARTS):]
    views["buf_valves"] = bools[:_BUFFER * n].reshape(_BUFFER, n)
    for k, name in enumerate(("prev", "stuck", "usable")):
        views[name] = bools[_BUFFER * n + k * n:_BUFFER * n + (k + 1) * n]
    return floats, ints, bools, views


@njit
def _unpack(floats, ints, bools):  # pragma: no cover - compiled
    """The named parts of the packed state (:func:`_pack`), as views, in its order."""
    n, n_on, K = ints[1], ints[2], ints[3]
    big, h = 7 + n, 2 * n
    o = ints[_INT_HEAD:_INT_HEAD + 22]
    x = floats[o[0]:o[1]]
    p = floats[o[1]:o[2]].reshape((big, big))
    sens = floats[o[2]:o[3]].reshape((n_on, big, h))
    a = floats[o[3]:o[4]].reshape((n_on, h))
    c = floats[o[4]:o[5]].reshape((n_on, h))
    since, llr, theta, after = floats[o[5]:o[6]], floats[o[6]:o[7]], floats[o[7]:o[8]], floats[o[8]:o[9]]
    b_on = floats[o[9]:o[10]].reshape((3, n))
    m = floats[o[10]:o[11]].reshape((3, n))
    acc, q_rate = floats[o[11]:o[12]], floats[o[12]:o[13]]
    r = floats[o[13]:o[14]].reshape((3, 3))
    last_on, buf_dt, buf_tau = floats[o[14]:o[15]], floats[o[15]:o[16]], floats[o[16]:o[17]]
    w = floats[o[17]:o[18]].reshape((3, n))
    extra, body, limits, consts = floats[o[18]:o[19]], floats[o[19]:o[20]], floats[o[20]:o[21]], floats[o[21]:]
    onset = ints[_INT_HEAD + 22:]
    buf_valves = bools[:K * n].reshape((K, n))
    prev, stuck, usable = bools[K * n:K * n + n], bools[K * n + n:K * n + 2 * n], bools[K * n + 2 * n:]
    return (x, p, sens, a, c, since, llr, theta, after, onset, buf_valves, buf_dt, buf_tau, prev, stuck, usable, extra,
            b_on, m, acc, q_rate, r, last_on, w, body, limits, consts)


@njit
def _flush_packed(floats, ints, bools):  # pragma: no cover - compiled
    """:func:`_flush_kernel` on the packed state."""
    (_, _, _, _, _, _, _, _, _, _, buf_valves, buf_dt, buf_tau, prev, stuck, usable, extra,
     b_on, m, acc, _, _, last_on, w, _, _, _) = _unpack(floats, ints, bools)
    count = ints[:1]
    _flush_kernel(count, buf_valves, buf_dt, buf_tau, acc, b_on, m, last_on, prev, w, stuck, usable, extra)


@njit
def _step_packed(floats, ints, bools, y, fuse, t, heading, rate):  # pragma: no cover - compiled
    """:func:`_update_kernel` on the packed state: the detector's update, one call."""
    (x, p, sens, a, c, since, llr, theta, after, onset, buf_valves, buf_dt, buf_tau, prev, stuck, usable, extra,
     b_on, m, acc, q_rate, r, last_on, w, body, limits, consts) = _unpack(floats, ints, bools)
    count = ints[:1]
    return _update_kernel(x, p, sens, a, c, since, llr, theta, after, onset, count, buf_valves, buf_dt, buf_tau, prev,
                          stuck, usable, extra, b_on, m, acc, q_rate, r, last_on, consts[0], w, consts[1], y, body,
                          fuse, t, heading, rate, limits)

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
    returning the faults declared now; :attr:`health` is the health believed, and
    ``health_revision`` counts its changes (a declaration, or with ``online_efficiency``
    tracked efficiencies handed on), which the loop reconfigures on.
    Hypothesis ``h < n`` is "thruster h loses thrust", ``h >= n`` "thruster h - n leaks".
    """

    def __init__(self, context: BuildContext, **options) -> None:
        self.config = cfg = make_config(FaultDetectorConfig, options, "detector")
        self.rate_hz = cfg.rate_hz if cfg.rate_hz is not None else default_detector_rate(context.sensors.rate_hz)
        p = self.platform = context.platform
        n = self._n = p.n_thrusters
        self._names = [t.name for t in p.thrusters]
        self._onsets = max(1, int(round(cfg.window_s / cfg.onset_spacing_s)))
        # The state lives in three flat arrays; its named parts are views of them.
        self._floats, self._ints, self._bools, v = _pack(n, self._onsets)
        self._x, self._p, self._sens, self._a, self._c = v["x"], v["p"], v["sens"], v["a"], v["c"]
        self._since, self._llr, self._th, self._after, self._best_onset = (v["since"], v["llr"], v["theta"],
                                                                            v["after"], v["onset"])
        self._b_on, self._m, self._acc, self._q_rate, self._last_on = v["b_on"], v["m"], v["acc"], v["q_rate"], v["last_on"]
        self._buf_valves, self._buf_dt, self._buf_tau = v["buf_valves"], v["buf_dt"], v["buf_tau"]
        self._prev, self._stuck_open, self._usable = v["prev"], v["stuck"], v["usable"]
        self._buffered = 0  # intervals predicted since the last update, not yet accumulated
        # Body wrench of each thruster at full thrust, on [F_x, F_y, M_z] (3, n).
        v["w"][:] = self._w = p.wrench_matrix[:, 1:] * p.thrust
        # The pulse as the platform file states it: thrust starts open_delay after the
        # command and rises with rise_time, ends close_delay after it and falls with
        # fall_time, so a pulse gives (close_delay + fall_time - open_delay - rise_time)
        # more on-time than commanded (lumped at its end), and its edges take effect up to
        # the longer of the two lags (plus ``timing_s``) late.
        th = p.thrusters
        v["extra"][:] = [t.close_delay + t.fall_time - t.open_delay - t.rise_time for t in th]
        edge_window = cfg.timing_s + max([max(t.open_delay + t.rise_time, t.close_delay + t.fall_time)
                                          for t in th] + [0.0])
        v["consts"][:] = edge_window, cfg.timing_s
        sig = context.sensors.sigmas
        self._r = v["r"]
        self._r[:] = np.diag([(p.mass * sig[X.xdot]) ** 2, (p.mass * sig[X.ydot]) ** 2,
                              (p.inertia * sig[X.thetadot]) ** 2 + (p.wheel.inertia * sig[X.omega_rw]) ** 2])
        self._q_nominal = np.array([cfg.momentum_noise ** 2] * 2 + [cfg.angular_momentum_noise ** 2]
                                   + [cfg.force_walk ** 2] * 2 + [cfg.torque_walk ** 2]
                                   + [cfg.efficiency_walk ** 2] * n + [cfg.wheel_leak_walk ** 2])
        v["body"][:] = p.mass, p.inertia, p.wheel.inertia
        v["limits"][:] = cfg.threshold, cfg.isolation, cfg.weak_below, cfg.open_above, cfg.confirm_s
        self.reset_health()

    # ------------------------------------------------------------------ state
    def reset_health(self) -> None:
        """Believe every thruster healthy again."""
        self._efficiency = np.ones(self._n)
        self._stuck_open[:] = False
        self._usable[:] = True
        self._detections: list[FaultDetection] = []
        # How many times the health has changed since (a declaration, or tracked
        # efficiencies handed on): the loop reconfigures when it moves.
        self.health_revision = 0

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
        self._sens[:] = 0.0  # d(filter error)/d(theta) per onset
        for o in range(self._onsets):
            self._start_onset(o)
        self._a[:] = 0.0  # sum G' S^-1 nu
        self._c[:] = 0.0  # sum G' S^-1 G
        self._next_onset = t + self.config.onset_spacing_s
        self._onset_t = np.full(self._onsets, float(t))  # when each onset slot started
        self._since[:] = np.nan
        self._history: list[tuple[float, np.ndarray, np.ndarray]] = []  # the level test's (t, e, var)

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
        self._x[:] = 0.0  # [p (3), b (3), efficiencies (n), wheel-torque leak]
        self._x[:3] = self._momentum(measurement.y)
        self._x[6:6 + n] = 1.0
        self._p[:] = 0.0
        self._p[:3, :3] = self._r
        self._p[3:5, 3:5] = np.eye(2) * cfg.force_sigma ** 2
        self._p[5, 5] = cfg.torque_sigma ** 2
        self._p[6:6 + n, 6:6 + n] = np.eye(n) * cfg.efficiency_sigma ** 2
        self._p[6 + n, 6 + n] = cfg.wheel_leak_sigma ** 2
        self._q_rate[:] = self._q_nominal
        self._last_on[:] = np.inf
        self._prev[:] = False
        self._restart_hypotheses(measurement.t)
        # The interval since the last update (cleared by each update's kernel): momentum
        # change per unit efficiency and per unit leak of each thruster, and [wheel motor
        # impulse (N m s), interval length (s), heading at its start (rad), turn rate (rad/s)].
        self._b_on[:] = 0.0
        self._m[:] = 0.0
        self._acc[:] = 0.0, 0.0, float(measurement.y[X.theta]), float(measurement.y[X.thetadot])
        self._buffered = 0
        self._llr[:] = 0.0

    # ------------------------------------------------------------------ steps
    def predict(self, dt: float, command: ValveCommand) -> None:
        """Accumulate an interval of ``dt`` s with ``command`` held (buffered: the next
        :meth:`update` takes it in, in the same compiled call)."""
        k = self._buffered
        if k == _BUFFER:
            self._flush()
            k = 0
        self._buf_valves[k] = command.valves
        self._buf_dt[k] = dt
        self._buf_tau[k] = command.tau
        self._buffered = k + 1

    def _flush(self) -> None:
        self._ints[0] = self._buffered
        _flush_packed(self._floats, self._ints, self._bools)
        self._buffered = 0

    def update(self, t: float, measurement: Measurement, estimate: Estimate | None = None) -> list[FaultDetection]:
        """Fuse ``measurement`` (its velocities and wheel speed) at time ``t`` (s) after
        the intervals predicted since the last update; returns the faults declared now.
        A sample without fresh mocap velocities (a dropout) only predicts. The filter,
        the statistics and the decision's arithmetic are one compiled call; Python runs
        only to declare a fault and, once per ``onset_spacing_s``, to start an onset."""
        source = estimate.x if estimate is not None else measurement.y
        self._ints[0] = self._buffered
        self._buffered = 0
        h = _step_packed(self._floats, self._ints, self._bools, np.asarray(measurement.y, dtype=np.float64),
                         measurement.fresh("velocity"), float(t), float(source[X.theta]), float(source[X.thetadot]))
        if h >= 0:
            return [self._declare(h, t)]
        if h == _IDLE:
            return []
        if t >= self._next_onset - 1e-9:  # drop the oldest onset, start a new one
            self._sens[:-1] = self._sens[1:].copy()
            self._a[:-1] = self._a[1:].copy()
            self._c[:-1] = self._c[1:].copy()
            self._start_onset(self._onsets - 1)
            self._onset_t[:-1] = self._onset_t[1:].copy()
            self._onset_t[-1] = t
            self._a[-1] = 0.0
            self._c[-1] = 0.0
            self._next_onset += self.config.onset_spacing_s
            found = self._level_test(t)
            if not found and self.config.online_efficiency:
                self._hand_on_tracked()
            return found
        return []

    def _hand_on_tracked(self) -> None:
        """``online_efficiency``: believe the usable thrusters' tracked efficiencies when
        one of them has moved ``online_min_change`` from the believed value (all are
        handed on then, so the tracker reconfigures once for them). They are kept within
        ``[closed_below, 1 + 5 efficiency_sigma]``: a lower one is the detector's to
        declare, a higher one is beyond anything the prior allows."""
        cfg, n = self.config, self._n
        usable = self._usable
        tracked = np.clip(self._x[6:6 + n], cfg.closed_below, 1.0 + 5.0 * cfg.efficiency_sigma)
        if np.any(np.abs(tracked - self._efficiency)[usable] >= cfg.online_min_change):
            self._efficiency[usable] = tracked[usable]
            self.health_revision += 1

    def _level_test(self, t: float) -> list[FaultDetection]:
        """Once per onset spacing: keep the tracked efficiencies of the last
        ``level_window_s`` and declare a thruster whose efficiency fell below
        ``weak_below`` of where it was (config notes), and had already ``window_s`` ago
        (a newer loss is the likelihood ratio's to judge)."""
        cfg, n = self.config, self._n
        if cfg.level_window_s <= 0:
            return []
        e, var = self._x[6:6 + n].copy(), np.diag(self._p)[6:6 + n].copy()
        self._history.append((t, e, var))
        while self._history and self._history[0][0] < t - cfg.level_window_s - 1e-9:
            self._history.pop(0)
        t0, e0, var0 = self._history[0]
        if t - t0 < cfg.level_window_s - cfg.onset_spacing_s - 1e-9:  # not a whole window yet
            return []
        # A loss is the likelihood ratio's while it is within its window (window_s): there it
        # sees the change itself, where the tracked efficiency is still falling (a stuck-closed
        # valve caught at "weak 0.54" by this test, 0.3 s after its first command, was then
        # found stuck closed only 30 s later). So the drop must be there window_s ago already.
        _, e_old, var_old = next((h for h in reversed(self._history) if h[0] <= t - cfg.window_s + 1e-9),
                                 self._history[0])
        drop = e0 - e
        fell = (self._usable & (e < cfg.weak_below * e0) & (drop > cfg.level_sigmas * np.sqrt(var + var0))
                & (e_old < cfg.weak_below * e0) & (e0 - e_old > cfg.level_sigmas * np.sqrt(var_old + var0)))
        if not fell.any():
            return []
        i = int(np.argmax(np.where(fell, drop, -np.inf)))
        if e[i] < cfg.closed_below:
            mode, scale = "stuck_closed", None
            self._believe_closed(i)
        else:
            mode, scale = "weak", float(e[i])
            self._efficiency[i] = scale
        found = self._record(i, mode, t, t0, scale)
        self._restart_hypotheses(t)
        return [found]

    def _onset_spread(self, h: int, o: int) -> np.ndarray:
        """The state's uncertainty per unit fault that the onset grid leaves (N, N), for a
        declaration of hypothesis ``h`` on slot ``o``: the fault began somewhere between the
        slots next to ``o`` (the previous one that started earlier, the next one later),
        not at ``o`` itself, so the correction by slot ``o``'s signature is off by
        ``theta (g(onset) - g_o)``. With the signature linear in the onset between slots
        and the onset spread evenly over the two stretches, that error's second moment
        per unit ``theta^2`` is ``sum_side w d d' / 3`` (``d`` the side's signature
        difference, ``w`` its share of the time). Without it a fault between two slots
        left its effect before the chosen onset in the floor push and the efficiencies,
        with a covariance that did not cover it: open loop, T2 stuck open 0.6 s after T3
        was declared (seed 0), the floor push's torque was 0.39 N m off at a sigma of
        0.04 and, once the platform had turned, a false "T6 stuck closed" followed. No
        side beyond the newest slot (an onset between it and now): counting the whole
        signature as uncertain there loosened the filter so much at the first
        declaration that a second fault soon after hid in it (seed 1: T2 found 1.7 s
        after it stuck instead of 0.8 s, then a false "T6 weak")."""
        t_o, slots = self._onset_t[o], self._onset_t
        earlier = np.flatnonzero(slots < t_o - 1e-9)
        later = np.flatnonzero(slots > t_o + 1e-9)
        g = self._sens[o, :, h]
        sides = []
        if earlier.size:
            k = earlier[-1]
            sides.append((t_o - slots[k], self._sens[k, :, h]))
        if later.size:
            k = later[0]
            sides.append((slots[k] - t_o, self._sens[k, :, h]))
        total = sum(length for length, _ in sides)
        out = np.zeros((g.size, g.size))
        if total <= 0.0:
            return out
        for length, other in sides:
            d = other - g
            out += (length / total) * np.outer(d, d) / 3.0
        return out

    def _believe_closed(self, i: int) -> None:
        """Thruster ``i`` gives no thrust from now on: its efficiency state pinned at 0."""
        k = 6 + i
        self._efficiency[i] = 0.0
        self._x[k] = 0.0
        self._p[k, :] = self._p[:, k] = 0.0
        self._q_rate[k] = 0.0

    def _restart_state(self, i: int, value: float) -> None:
        """Thruster ``i``'s state restarted at ``value`` (the leak share of a stuck-open
        valve, or a weak one's efficiency), uncorrelated, with the prior variance."""
        k = 6 + i
        self._x[k] = value
        self._p[k, :] = self._p[:, k] = 0.0
        self._p[k, k] = self.config.efficiency_sigma ** 2

    def _record(self, i: int, mode: str, t: float, t_onset: float, scale: float | None) -> FaultDetection:
        """Keep the declaration of thruster ``i`` (the usable set follows the new health)."""
        self._usable[:] = ~self._stuck_open & (self._efficiency > 0.0)
        self.health_revision += 1
        found = FaultDetection(i, self._names[i], mode, float(t), float(t_onset), scale)
        self._detections.append(found)
        return found

    # ------------------------------------------------------------------ decisions
    def statistics(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per hypothesis (2n,), the best over the onsets now: the likelihood ratio, its
        ``theta``, the efficiency it implies (a loss) or the leak share, and the onset slot."""
        h = 2 * self._n
        llr, theta, after, onset = np.empty(h), np.empty(h), np.empty(h), np.empty(h, dtype=np.int64)
        _statistics_kernel(self._x, self._sens, self._a, self._c, self._n, llr, theta, after, onset)
        return llr, theta, after, onset

    def _declare(self, h: int, t: float) -> FaultDetection:
        """Declare hypothesis ``h`` at time ``t`` (s), with the statistics of this update."""
        cfg, n = self.config, self._n
        th, after, onset = self._th, self._after, self._best_onset
        i = h % n
        # The filter ran on the wrong model since the onset: correct its state by the
        # fault's estimated effect (the generalised likelihood ratio's state update), and
        # its covariance by that estimate's uncertainty (theta's variance is 1 / c).
        g = self._sens[onset[h], :, h]
        self._x += g * th[h]
        self._p += np.outer(g, g) / max(self._c[onset[h], h], 1e-12)
        self._p += self._onset_spread(h, int(onset[h])) * th[h] ** 2
        if h >= n:
            mode, scale = "stuck_open", None
            self._stuck_open[i] = True
            self._efficiency[i] = 1.0
            self._restart_state(i, min(max(th[h], cfg.open_above), 1.0 + 3.0 * cfg.efficiency_sigma))
        elif after[h] < cfg.closed_below:
            mode, scale = "stuck_closed", None
            self._believe_closed(i)
        else:
            mode, scale = "weak", float(after[h])
            self._efficiency[i] = scale
            self._restart_state(i, scale)
        found = self._record(i, mode, t, self._since[h], scale)
        self._restart_hypotheses(t)
        return found

"""Sigma-Delta modulation in wrench space: one accumulator for the body force and
torque the thrusters owe, and a greedy choice of which valves to open.

A per-thruster modulator (:mod:`flatfloor.control.sigma_delta`) fires every thruster
whose own accumulator fills. When a pure force needs two thrusters (on this platform a
force along x is one thruster at ``(0, r)`` and one at ``(0, -r)``, so that their
torques cancel), both fire together and every correction is a double pulse. This
modulator instead keeps the owed body impulse ``E = [J_x, J_y, L_z]`` (N s, N s,
N m s)::

    E += W f_cmd T                      (what the command asks for this period)
    E -= W f_out T                      (what the open valves deliver)

and, at each period, opens the valve whose minimum pulse reduces ``E`` most, in the
norm ``|E|^2 = J_x^2 + J_y^2 + (w L_z / r)^2`` (``r`` the mean thruster arm, ``w`` the
``torque_weight``), repeating while a pulse still helps by at least ``threshold`` of its
own size; an open valve past its minimum on-time stays open while one more period still
helps. Valve dwell times are honoured. It works for any thruster layout the platform
file accepts.

The wheel (``wheel_absorbs_torque``, on a platform with one). A lone thruster can give
a pure force when the wheel counters its torque. The wheel does so in the periods the
valve is open, within its motor limit (on the ESA platform a pulse's 3.5 N m is more
than the wheel's 1.44 N m), and the torque it could not counter is left to the
controller, which sees its effect through the observer (fed the torque applied). It is
not repaid from the accumulator afterwards: that held the wheel at its limit for
several periods after each pulse while the controller, seeing the same error, asked for
the opposite, and the torque then jumped from one limit to the other (22-41 % of the
samples at the limit, issue 12). Torque the allocator asks of the thrusters (the
wheel's unloading near its speed limit, :mod:`flatfloor.control.allocation`) stays
owed for the thrusters and is not handed back to the wheel. Of two mirror-image pulses
(the same force from either end of a pair) the one is fired whose torque, taken by the
wheel in the end, brings the wheel's momentum back towards zero (the momentum the
commanded torque has given it, :attr:`WrenchSigmaDeltaModulator.momentum`): momentum
management at no cost in pulses. On a platform without a wheel the thrusters clear the
torque too (a ``torque_weight`` below 1 then only trades heading error for fewer
pulses).

Health checks (``health_check_s``). A thruster that fails closed shows only when it is
commanded, and a tracker may not need a given thruster for tens of seconds. With
``health_check_s`` > 0 a usable thruster whose valve has not been commanded open for that
long is fired for a test pulse of ``health_check_pulse_s``. The test pulse is a pulse like
any other: its impulse is taken from the accumulator, which then owes it back, and the
greedy choice repays it in the same period with the pulse that cancels it best (on a
layout of counter-facing pairs, the partner on the same line of action: the pair gives no
net force or torque, and the partner is checked too). A fault detector fed the commands
(:mod:`flatfloor.estimation.fault_detector`) then sees whether the tested thruster gives
thrust. The tracking's own pulses count as tests (a valve's idle time restarts whenever it
is commanded open), so only valves the tracking left idle for ``health_check_s`` are
tested, the longest idle first. Tests start at least ``health_check_s / n`` apart (``n``
thrusters): two tests fired together confound the detector's hypotheses (on the hardware
reality a stuck-closed T4 tested in the same 0.1 s as the T0/T1 pair was not declared,
docs/faults.md), and a test of every valve still fits in one interval. The cost is an
opening per valve per ``health_check_s`` that the tracking leaves it idle, near the least
any schedule of test pulses can do (docs/faults.md). The options' bounds are checked by
:class:`WrenchSigmaDeltaConfig` (those set by the valves in
:meth:`~WrenchSigmaDeltaConfig.check_platform`), so config resolution and ``flatfloor
check`` refuse bad values without building a modulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from flatfloor.core.errors import ConfigError
from flatfloor.core.interfaces import BuildContext
from flatfloor.core.jit import njit
from flatfloor.core.messages import ThrusterHealth, ValveCommand
from flatfloor.core.options import check_rate, is_number, make_config

if TYPE_CHECKING:
    from collections.abc import Callable

    from flatfloor.model.platform import Platform

__all__ = ["WrenchSigmaDeltaConfig", "WrenchSigmaDeltaModulator"]


@dataclass(frozen=True)
class WrenchSigmaDeltaConfig:
    """Settings of :class:`WrenchSigmaDeltaModulator`.

    Attributes
    ----------
    rate_hz : float
        Modulator rate (Hz); must divide the plant rate.
    threshold : float
        A closed valve opens when its minimum pulse, projected on the owed impulse,
        covers at least this fraction of the pulse (0.5: whenever it reduces the error;
        larger values add hysteresis against pulse-for-pulse chatter). In [0.5, 1].
    torque_weight : float
        Weight of the torque error against the force error (1: a torque impulse of
        ``r`` N m s counts as 1 N s). Below 1, a lone thruster's pulse (its torque left
        to the wheel) beats the torque-free pair; at 1 they tie and pairs fire.
    wheel_absorbs_torque : bool
        The wheel counters, within its motor limit, the torque the open valves deliver
        beyond what was asked of the thrusters (see the module notes).
    health_check_s : float
        A usable thruster not commanded open for this long (s) is fired for a test pulse
        (module notes); 0: no health checks.
    health_check_pulse_s : float or None
        Length of a test pulse (s), at least the valves' minimum on-time; None: that
        minimum on-time.
    """

    rate_hz: float = 50.0
    threshold: float = 0.6
    torque_weight: float = 0.5
    wheel_absorbs_torque: bool = True
    health_check_s: float = 0.0
    health_check_pulse_s: float | None = None

    def __post_init__(self) -> None:
        # The options model's range checks: run by config validation and ``flatfloor check``
        # (no modulator built) and by the constructor alike.
        check_rate(self.rate_hz, "modulator.rate_hz")
        if not (is_number(self.threshold) and 0.5 <= self.threshold <= 1.0):
            raise ConfigError(f"modulator.threshold must be in [0.5, 1], got {self.threshold!r}")
        if not (is_number(self.torque_weight) and self.torque_weight >= 0):
            raise ConfigError(f"modulator.torque_weight must be zero or positive, got {self.torque_weight!r}")
        if not (is_number(self.health_check_s) and self.health_check_s >= 0):
            raise ConfigError(f"modulator.health_check_s must be zero (no health checks) or positive (s), "
                              f"got {self.health_check_s!r}")
        pulse = self.health_check_pulse_s
        if pulse is not None and not (is_number(pulse) and pulse > 0):
            raise ConfigError(f"modulator.health_check_pulse_s must be a positive time (s), at least the valves' "
                              f"minimum on-time, got {pulse!r}; leave it out for that minimum")
        if pulse is not None and 0 < self.health_check_s <= pulse:
            raise ConfigError(f"modulator.health_check_s ({self.health_check_s:g} s) must exceed the test pulse "
                              f"(modulator.health_check_pulse_s = {pulse:g} s); raise it or shorten the pulse")

    def check_platform(self, platform: Callable[[], Platform]) -> None:
        """The checks that need the platform's valves (``platform()`` loads it; called only
        with health checks configured): a test pulse is at least their minimum on-time and
        the interval exceeds a test pulse and their minimum off-time. Raises ConfigError
        naming the field."""
        if self.health_check_s > 0 or self.health_check_pulse_s is not None:
            health_check_periods(self, platform())


def health_check_periods(cfg: WrenchSigmaDeltaConfig, platform: Platform) -> tuple[int, int]:
    """``(idle periods before a test pulse is due (0: no health checks), test pulse
    periods)`` of ``cfg`` on ``platform``'s valves; raises ConfigError naming the field
    when the pulse is below the minimum on-time or the interval is too short."""
    period = 1.0 / cfg.rate_hz
    valves = platform.valves
    min_on = max(1, math.ceil(valves.min_on_time / period - 1e-9))
    min_off = max(1, math.ceil(valves.min_off_time / period - 1e-9))
    pulse = cfg.health_check_pulse_s
    if pulse is not None and pulse < valves.min_on_time - 1e-12:
        raise ConfigError(f"modulator.health_check_pulse_s must be at least the valves' minimum on-time "
                          f"({valves.min_on_time:g} s), got {pulse!r}; leave it out for that minimum")
    length = min_on if pulse is None else max(min_on, round(pulse / period))
    if cfg.health_check_s == 0:
        return 0, length
    after = max(1, round(cfg.health_check_s / period))
    if after < length + min_off:
        raise ConfigError(f"modulator.health_check_s ({cfg.health_check_s:g} s) must exceed a test pulse and the "
                          f"valves' minimum off-time ({(length + min_off) * period:g} s); raise it")
    return after, length


class WrenchSigmaDeltaModulator:
    """Vector Sigma-Delta on the body wrench, greedy valve selection, dwell times."""

    def __init__(self, context: BuildContext, **options) -> None:
        self.config = cfg = make_config(WrenchSigmaDeltaConfig, options, "modulator")
        self.platform = p = context.platform
        self.rate_hz = cfg.rate_hz
        self._period = period = 1.0 / cfg.rate_hz
        self._min_on = max(1, math.ceil(p.valves.min_on_time / period - 1e-9))
        self._min_off = max(1, math.ceil(p.valves.min_off_time / period - 1e-9))
        self._check_after, self._check_len = health_check_periods(cfg, p)
        # Test pulses start at least interval / n apart: the detector sees each on its own
        # (module notes), and a test of every valve still fits in one interval.
        self._check_gap = self._check_after // max(1, p.n_thrusters)
        self._w_thr = np.ascontiguousarray(p.wrench_matrix[:, 1:])
        arm = float(np.mean([abs(t.torque_arm) for t in p.thrusters])) or 1.0
        self._metric = np.array([1.0, 1.0, (cfg.torque_weight / arm) ** 2])
        self._bound = np.abs(self._w_thr) @ p.thrust * (self._min_on + self._min_off) * period
        self.set_health(ThrusterHealth.nominal(p.n_thrusters))
        self.reset()

    def set_health(self, health: ThrusterHealth) -> None:
        """Fire only the usable thrusters, at their believed thrust (stuck-open ones are
        commanded closed). With a stuck-open thruster the wheel stops absorbing the pulses'
        torque: the counter-torque is steady, and the wheel would saturate."""
        usable = np.asarray(health.usable, dtype=np.bool_)
        self._usable = usable
        # A stuck-open thruster's torque is steady: countered by thrusters, not by a wheel
        # that would spin up to its speed limit absorbing it.
        self._wheel_absorbs = self.config.wheel_absorbs_torque and not bool(np.any(health.stuck_open))
        self._f_max = np.where(usable, self.platform.thrust * health.efficiency, 0.0)
        # Impulse of one period with valve i open, (3, n).
        self._tick_impulse = self._w_thr * (self._f_max * self._period)
        self._tick_norm2 = (self._metric[:, None] * self._tick_impulse**2).sum(axis=0)

    def reset(self) -> None:
        n = self.platform.n_thrusters
        self._owed = np.zeros(3)
        self._momentum = np.zeros(1)
        self._on = np.zeros(n, dtype=bool)
        self._held = np.full(n, 10**6, dtype=np.int64)
        self._idle = np.zeros(n, dtype=np.int64)  # periods since each valve was last commanded open
        self._since_test = np.full(1, 10**6, dtype=np.int64)  # periods since the last test pulse started
        self._commit = np.full(n, self._min_on, dtype=np.int64)  # periods the pulse under way is committed to

    @property
    def owed(self) -> np.ndarray:
        """Body impulse still owed ``[J_x, J_y, L_z]`` (N s, N s, N m s), a copy."""
        return self._owed.copy()

    @property
    def momentum(self) -> float:
        """Angular momentum the commanded wheel torque has given the rotor since
        :meth:`reset`, ``sum tau T`` (N m s)."""
        return float(self._momentum[0])

    def modulate(self, t: float, u: np.ndarray) -> ValveCommand:
        tau_max = self.platform.wheel.max_torque
        new_on = np.empty_like(self._on)
        tau = _modulate_kernel(
            self._owed, self._momentum, self._on, self._held, new_on, np.asarray(u, dtype=np.float64),
            self._f_max, self._w_thr, self._tick_impulse, self._tick_norm2, self._metric, self._bound,
            self._period, self._min_on, self._min_off, self.config.threshold,
            self._wheel_absorbs, tau_max, self._usable, self._idle, self._commit, self._check_after, self._check_len,
            self._check_gap, self._since_test,
        )
        self._on = new_on
        return ValveCommand(new_on.copy(), tau)


@njit
def _modulate_kernel(owed, momentum, on, held, new_on, u, f_max, w_thr, tick_impulse, tick_norm2, metric, bound,
                     period, min_on, min_off, threshold, wheel_absorbs, tau_max, usable, idle, commit, check_after,
                     check_len, check_gap, since_test):  # pragma: no cover
    """One modulator period, in place on ``owed`` (3,), ``momentum`` (1,), ``held``,
    ``idle`` and ``commit`` (n,) and ``since_test`` (1,); writes the new valve states into
    ``new_on`` and returns the wheel torque (see the module notes). Only ``usable`` (n,)
    valves are opened, and only their demand counts. Health checks (``check_after`` > 0):
    a valve closed ``check_after`` periods opens for a test pulse of ``check_len`` periods,
    the one idle longest first, at most one every ``check_gap`` periods."""
    n = f_max.shape[0]
    asked_torque = 0.0  # torque impulse asked of the thrusters this period (N m s)
    for i in range(n):
        if not usable[i]:
            continue
        f = min(max(u[1 + i], 0.0), f_max[i])
        for r in range(3):
            owed[r] += w_thr[r, i] * f * period
        asked_torque += w_thr[2, i] * f * period
    free = owed.copy()
    forced = np.empty(n, dtype=np.bool_)
    candidate = np.empty(n, dtype=np.bool_)
    for i in range(n):
        forced[i] = on[i] and held[i] < commit[i] and usable[i]
        candidate[i] = (not on[i]) and held[i] >= min_off and usable[i]
        new_on[i] = forced[i]
        if forced[i]:  # the rest of a committed pulse
            for r in range(3):
                free[r] -= tick_impulse[r, i] * (commit[i] - held[i])
    # Open valves past their minimum on-time: one more period if it still helps.
    for i in range(n):
        if on[i] and not forced[i] and usable[i]:
            gain = 0.0
            for r in range(3):
                gain += metric[r] * free[r] * tick_impulse[r, i]
            if gain >= 0.5 * tick_norm2[i]:
                new_on[i] = True
                for r in range(3):
                    free[r] -= tick_impulse[r, i]
    # A health check overdue: the valve idle longest, if past check_after, opens for a test
    # pulse, which the accumulator then owes back (repaid below by the pulse that cancels it).
    checks = check_after > 0
    tested = False
    if checks and since_test[0] >= check_gap:
        test = -1
        for i in range(n):
            if candidate[i] and idle[i] >= check_after and (test < 0 or idle[i] > idle[test]):
                test = i
        if test >= 0:
            new_on[test] = True
            candidate[test] = False
            commit[test] = check_len
            tested = True
            for r in range(3):
                free[r] -= tick_impulse[r, test] * check_len
    # Closed valves: open the most helpful minimum pulse while one helps enough.
    while True:
        best = -1
        best_score = 0.0
        for i in range(n):
            if candidate[i]:
                gain = 0.0
                for r in range(3):
                    gain += metric[r] * free[r] * tick_impulse[r, i]
                score = gain / (tick_norm2[i] * min_on)  # share of the pulse that helps
                if score < threshold:
                    continue
                # Ties (mirror-image pulses, e.g. one force from either end of a pair): the one
                # whose torque, which the wheel takes in the end, turns the wheel's momentum
                # back towards zero. Free momentum management: the pulse fires anyway.
                tie = best >= 0 and abs(score - best_score) <= 1e-9 * best_score
                if best < 0 or (score > best_score and not tie) or (
                        tie and tick_impulse[2, i] * momentum[0] < tick_impulse[2, best] * momentum[0]):
                    best_score = score
                    best = i
        if best < 0:
            break
        new_on[best] = True
        candidate[best] = False
        commit[best] = min_on
        for r in range(3):
            free[r] -= tick_impulse[r, best] * min_on
    if checks:
        since_test[0] = 1 if tested else since_test[0] + 1
    for i in range(n):
        if new_on[i]:
            for r in range(3):
                owed[r] -= tick_impulse[r, i]
    tau = min(max(u[0], -tau_max), tau_max)
    if wheel_absorbs and tau_max > 0.0 and owed[2] * asked_torque <= 0.0:
        # Torque the pulses delivered beyond what was asked of the thrusters: the wheel
        # (body torque -tau) counters it in the same period, within its limit, and the
        # rest is left to the feedback (the observer is told the torque applied).
        # Repaying it later from the accumulator would fight the controller, which
        # already sees its effect, and hold the wheel at its limit long after the pulse.
        # Torque still owed in the direction asked stays for the thrusters (unloading).
        tau = min(max(tau - owed[2] / period, -tau_max), tau_max)
        owed[2] = 0.0
    for r in range(3):
        owed[r] = min(max(owed[r], -bound[r]), bound[r])
    momentum[0] += tau * period
    for i in range(n):
        held[i] = held[i] + 1 if new_on[i] == on[i] else 1
        idle[i] = 0 if new_on[i] else idle[i] + 1
    return tau

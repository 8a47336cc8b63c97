"""Sigma-Delta modulation of continuous thrust onto binary valves (after Zappulla,
NPS 2017), honouring the valves' minimum on and off times.

Per thruster, at the modulator period ``T``, an accumulator holds the impulse asked
for but not yet delivered (N s)::

    acc += (f_cmd - f_out) * T        with f_out in {0, f_max}

A closed valve opens when ``acc`` reaches half the smallest pulse it can give
(``f_max * max(min_on, T) / 2``), so the delivered impulse never runs ahead or
behind the demand by more than half a pulse; an open valve stays open while at least
half a period's impulse is still owed. Dwell times override both decisions: a valve
stays open for ``min_on`` and closed for ``min_off``. Because the accumulator
integrates what was actually delivered, the mean force follows the command.
The wheel torque passes through, clipped to the motor limit (0 on a platform without
a wheel).

With ``pairs: true`` each counter-facing pair (one line of action, opposite directions:
see :func:`~flatfloor.control.allocation.find_counter_facing_pairs`) shares
one signed accumulator of ``f_plus - f_minus``: the pair is one channel that can push
either way, never both at once. Zero-mean noise in the command then cancels in the
accumulator instead of filling both sides and firing them in turn, which saves
openings and gas at the same tracking error. A paired side opens at
``pair_threshold`` (default 0.75) of the smallest pulse, not at half of it: a pulse
then leaves the accumulator well short of the other side's threshold, so one pulse
never triggers its opposite (a half-pulse threshold would sit exactly on that edge).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flatfloor.control.allocation import find_counter_facing_pairs
from flatfloor.core.errors import ConfigError
from flatfloor.core.interfaces import BuildContext
from flatfloor.core.messages import ThrusterHealth, ValveCommand
from flatfloor.core.options import make_config

__all__ = ["SigmaDeltaConfig", "SigmaDeltaModulator"]


@dataclass(frozen=True)
class SigmaDeltaConfig:
    """Settings of :class:`SigmaDeltaModulator`.

    Attributes
    ----------
    rate_hz : float
        Modulator rate (Hz); must divide the plant rate. The paper's hardware loop
        runs at 10 Hz.
    honour_dwell_times : bool
        Respect the platform's minimum on/off valve times (the plant enforces them
        anyway, and counts a violation each time it has to).
    pairs : bool
        Modulate each counter-facing pair as one signed channel (see module notes).
    pair_threshold : float
        For paired channels: accumulated impulse, as a fraction of the smallest pulse,
        at which a side opens; in (0.5, 1].
    """

    rate_hz: float = 10.0
    honour_dwell_times: bool = True
    pairs: bool = False
    pair_threshold: float = 0.75


class SigmaDeltaModulator:
    """First-order Sigma-Delta modulator per channel (a thruster, or a counter-facing
    pair), with dwell-time logic."""

    def __init__(self, context: BuildContext, **options) -> None:
        self.config = make_config(SigmaDeltaConfig, options, "modulator")
        if not self.config.rate_hz > 0:
            raise ConfigError(f"modulator.rate_hz must be positive, got {self.config.rate_hz}")
        self.platform = context.platform
        self.rate_hz = self.config.rate_hz
        self._period = period = 1.0 / self.rate_hz
        valves = self.platform.valves
        honour = self.config.honour_dwell_times
        # Dwell times in whole modulator periods (round up: never shorter than the valve allows).
        self._min_on = math.ceil(valves.min_on_time / period - 1e-9) if honour else 1
        self._min_off = math.ceil(valves.min_off_time / period - 1e-9) if honour else 1
        n = self.platform.n_thrusters
        if self.config.pairs:
            pairs = find_counter_facing_pairs(self.platform)
            paired = {i for pair in pairs for i in pair}
            channels = pairs + [(i, -1) for i in range(n) if i not in paired]
        else:
            channels = [(i, -1) for i in range(n)]
        self._plus = np.array([c[0] for c in channels])
        self._minus = np.array([c[1] for c in channels])
        self._has_minus = self._minus >= 0
        self._minus_idx = np.where(self._has_minus, self._minus, 0)
        f_max = self.platform.thrust
        # A channel pushes as hard as its weaker side, so that +- pulses are symmetric.
        self._f_plus = f_max[self._plus]
        self._f_minus = np.where(self._has_minus, f_max[self._minus_idx], 0.0)
        self._f_max = f_max
        if not 0.5 < self.config.pair_threshold <= 1.0:
            raise ConfigError(f"modulator.pair_threshold must be in (0.5, 1], got {self.config.pair_threshold}")
        share = np.where(self._has_minus, self.config.pair_threshold, 0.5)
        self._open_plus = share * self._f_plus * max(self._min_on, 1) * period
        self._open_minus = share * self._f_minus * max(self._min_on, 1) * period
        self._stay_plus = 0.5 * self._f_plus * period
        self._stay_minus = 0.5 * self._f_minus * period
        self._bound = np.maximum(self._f_plus, self._f_minus) * (self._min_on + self._min_off) * period
        self.reset()

    def set_health(self, health: ThrusterHealth) -> None:
        """Never open a stuck or dead thruster (its demand is dropped; a stuck-open one
        is commanded closed). A weak thruster keeps its nominal pulse size here."""
        self._unusable = ~np.asarray(health.usable, dtype=bool)

    def reset(self) -> None:
        n = self.platform.n_thrusters
        if not hasattr(self, "_unusable"):
            self.set_health(ThrusterHealth.nominal(n))
        self._acc = np.zeros(len(self._plus))
        self._on = np.zeros(n, dtype=bool)
        self._periods_in_state = np.full(n, 10**6)

    @property
    def accumulator(self) -> np.ndarray:
        """Impulse owed per channel (N s; signed for pairs, + for the first thruster), a copy."""
        return self._acc.copy()

    def modulate(self, t: float, u: np.ndarray) -> ValveCommand:
        f = np.clip(u[1:], 0.0, self._f_max)
        f[self._unusable] = 0.0
        demand = f[self._plus] - np.where(self._has_minus, f[self._minus_idx], 0.0)
        acc = self._acc + demand * self._period
        on, held = self._on, self._periods_in_state
        plus_on, minus_on = on[self._plus], on[self._minus_idx] & self._has_minus
        want_plus = np.where(plus_on, acc >= self._stay_plus, acc >= self._open_plus)
        want_minus = self._has_minus & np.where(minus_on, acc <= -self._stay_minus, acc <= -self._open_minus)
        want = np.zeros_like(on)
        want[self._plus] = want_plus
        want[self._minus[self._has_minus]] = want_minus[self._has_minus]
        must_stay_on = on & (held < self._min_on)
        must_stay_off = ~on & (held < self._min_off)
        new_on = (want | must_stay_on) & ~must_stay_off & ~self._unusable
        # Never both sides of a pair: the side the accumulator does not ask for yields.
        both = new_on[self._plus] & new_on[self._minus_idx] & self._has_minus
        if np.any(both):
            for c in np.flatnonzero(both):
                yield_side = self._minus[c] if acc[c] >= 0 else self._plus[c]
                if not must_stay_on[yield_side]:
                    new_on[yield_side] = False
        delivered = self._f_plus * new_on[self._plus] - self._f_minus * (new_on[self._minus_idx] & self._has_minus)
        self._acc = np.clip(acc - delivered * self._period, -self._bound, self._bound)
        self._periods_in_state = np.where(new_on == on, held + 1, 1)
        self._on = new_on
        tau_max = self.platform.wheel.max_torque
        tau = min(max(float(u[0]), -tau_max), tau_max)
        return ValveCommand(new_on, tau)

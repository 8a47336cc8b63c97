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
The wheel torque passes through, clipped to the motor limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from .options import make_config
from .protocols import BuildContext, ValveCommand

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
    """

    rate_hz: float = 10.0
    honour_dwell_times: bool = True


class SigmaDeltaModulator:
    """First-order Sigma-Delta modulator per thruster, with dwell-time logic."""

    def __init__(self, context: BuildContext, **options) -> None:
        self.config = make_config(SigmaDeltaConfig, options, "modulator")
        if not self.config.rate_hz > 0:
            raise ConfigError(f"modulator.rate_hz must be positive, got {self.config.rate_hz}")
        self.platform = context.platform
        self.rate_hz = self.config.rate_hz
        self._period = 1.0 / self.rate_hz
        valves = self.platform.valves
        honour = self.config.honour_dwell_times
        # Dwell times in whole modulator periods (round up: never shorter than the valve allows).
        self._min_on = math.ceil(valves.min_on_time / self._period - 1e-9) if honour else 1
        self._min_off = math.ceil(valves.min_off_time / self._period - 1e-9) if honour else 1
        self._f_max = self.platform.thrust
        smallest_pulse = self._f_max * max(self._min_on, 1) * self._period
        self._open_at = 0.5 * smallest_pulse
        self._stay_at = 0.5 * self._f_max * self._period
        self.reset()

    def reset(self) -> None:
        n = self.platform.n_thrusters
        self._acc = np.zeros(n)
        self._on = np.zeros(n, dtype=bool)
        self._periods_in_state = np.full(n, 10**6)

    @property
    def accumulator(self) -> np.ndarray:
        """Impulse owed per thruster (N s), a copy."""
        return self._acc.copy()

    def modulate(self, t: float, u: np.ndarray) -> ValveCommand:
        f_cmd = np.clip(u[1:], 0.0, self._f_max)
        acc = self._acc + f_cmd * self._period
        on = self._on
        held = self._periods_in_state
        want = np.where(on, acc >= self._stay_at, acc >= self._open_at)
        must_stay_on = on & (held < self._min_on)
        must_stay_off = ~on & (held < self._min_off)
        new_on = (want | must_stay_on) & ~must_stay_off
        acc = acc - np.where(new_on, self._f_max * self._period, 0.0)
        # Bound the memory: never owe or be owed more than one long pulse.
        bound = self._f_max * (self._min_on + self._min_off) * self._period
        self._acc = np.clip(acc, -bound, bound)
        self._periods_in_state = np.where(new_on == on, held + 1, 1)
        self._on = new_on
        tau_max = self.platform.wheel.max_torque
        tau = min(max(float(u[0]), -tau_max), tau_max)
        return ValveCommand(new_on.copy(), tau)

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
helps. With ``wheel_absorbs_torque`` the wheel takes the torque the pulses leave over
(within its torque limit), so a lone thruster can give a pure force. Valve dwell times
are honoured. It works for any thruster layout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from .options import make_config
from .protocols import BuildContext, ValveCommand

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
        Add to the wheel torque what clears the owed torque impulse, within the motor
        limit.
    """

    rate_hz: float = 50.0
    threshold: float = 0.6
    torque_weight: float = 0.5
    wheel_absorbs_torque: bool = True


class WrenchSigmaDeltaModulator:
    """Vector Sigma-Delta on the body wrench, greedy valve selection, dwell times."""

    def __init__(self, context: BuildContext, **options) -> None:
        self.config = cfg = make_config(WrenchSigmaDeltaConfig, options, "modulator")
        if not cfg.rate_hz > 0:
            raise ConfigError(f"modulator.rate_hz must be positive, got {cfg.rate_hz}")
        if not 0.5 <= cfg.threshold <= 1.0:
            raise ConfigError(f"modulator.threshold must be in [0.5, 1], got {cfg.threshold}")
        if not cfg.torque_weight >= 0:
            raise ConfigError(f"modulator.torque_weight must be zero or positive, got {cfg.torque_weight}")
        self.platform = p = context.platform
        self.rate_hz = cfg.rate_hz
        self._period = period = 1.0 / cfg.rate_hz
        self._min_on = max(1, math.ceil(p.valves.min_on_time / period - 1e-9))
        self._min_off = max(1, math.ceil(p.valves.min_off_time / period - 1e-9))
        self._f_max = p.thrust
        self._w_thr = np.ascontiguousarray(p.wrench_matrix[:, 1:])
        arm = float(np.mean([abs(t.torque_arm) for t in p.thrusters])) or 1.0
        self._metric = np.array([1.0, 1.0, (cfg.torque_weight / arm) ** 2])
        # Impulse of one period with valve i open, (3, n).
        self._tick_impulse = self._w_thr * (self._f_max * period)
        self._tick_norm2 = (self._metric[:, None] * self._tick_impulse**2).sum(axis=0)
        self._bound = np.abs(self._w_thr) @ self._f_max * (self._min_on + self._min_off) * period
        self.reset()

    def reset(self) -> None:
        n = self.platform.n_thrusters
        self._owed = np.zeros(3)
        self._on = np.zeros(n, dtype=bool)
        self._held = np.full(n, 10**6)

    @property
    def owed(self) -> np.ndarray:
        """Body impulse still owed ``[J_x, J_y, L_z]`` (N s, N s, N m s), a copy."""
        return self._owed.copy()

    def modulate(self, t: float, u: np.ndarray) -> ValveCommand:
        f_cmd = np.clip(u[1:], 0.0, self._f_max)
        owed = self._owed + self._w_thr @ f_cmd * self._period
        on, held = self._on, self._held
        forced = on & (held < self._min_on)
        blocked = ~on & (held < self._min_off)
        # What is left once the pulses already committed have been delivered.
        remaining = np.where(forced, self._min_on - held, 0)
        free = owed - self._tick_impulse @ remaining
        new_on = forced.copy()
        metric = self._metric
        # Valves past their minimum on-time: one more period if it still helps.
        for i in np.flatnonzero(on & ~forced):
            j = self._tick_impulse[:, i]
            if metric @ (free * j) >= 0.5 * self._tick_norm2[i]:
                new_on[i] = True
                free = free - j
        # Closed valves: open the most helpful minimum pulse while one helps enough.
        candidates = ~on & ~blocked
        pulse_norm2 = self._tick_norm2 * self._min_on**2
        while np.any(candidates):
            gain = (metric[:, None] * free[:, None] * self._tick_impulse * self._min_on).sum(axis=0)
            score = np.where(candidates, gain / pulse_norm2, -np.inf)
            best = int(np.argmax(score))
            if score[best] < self.config.threshold:
                break
            new_on[best] = True
            candidates[best] = False
            free = free - self._tick_impulse[:, best] * self._min_on
        owed = owed - self._tick_impulse @ new_on
        tau_max = self.platform.wheel.max_torque
        tau = min(max(float(u[0]), -tau_max), tau_max)
        if self.config.wheel_absorbs_torque:
            # The wheel's body torque is -tau: clear the owed torque within the limit.
            tau_new = min(max(tau - owed[2] / self._period, -tau_max), tau_max)
            owed[2] += (tau_new - tau) * self._period
            tau = tau_new
        self._owed = np.clip(owed, -self._bound, self._bound)
        self._held = np.where(new_on == on, held + 1, 1)
        self._on = new_on
        return ValveCommand(new_on.copy(), tau)

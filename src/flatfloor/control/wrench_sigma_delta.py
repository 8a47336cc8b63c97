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
(within its torque limit), so a lone thruster can give a pure force; on a platform
without a wheel that limit is 0 and the thrusters clear the torque too (a
``torque_weight`` below 1 then only trades heading error for fewer pulses). Valve dwell
times are honoured. It works for any thruster layout the platform file accepts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flatfloor.core.errors import ConfigError
from flatfloor.core.interfaces import BuildContext
from flatfloor.core.jit import njit
from flatfloor.core.messages import ValveCommand
from flatfloor.core.options import make_config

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
        self._held = np.full(n, 10**6, dtype=np.int64)

    @property
    def owed(self) -> np.ndarray:
        """Body impulse still owed ``[J_x, J_y, L_z]`` (N s, N s, N m s), a copy."""
        return self._owed.copy()

    def modulate(self, t: float, u: np.ndarray) -> ValveCommand:
        tau_max = self.platform.wheel.max_torque
        new_on = np.empty_like(self._on)
        tau = _modulate_kernel(
            self._owed, self._on, self._held, new_on, np.asarray(u, dtype=np.float64),
            self._f_max, self._w_thr, self._tick_impulse, self._tick_norm2, self._metric, self._bound,
            self._period, self._min_on, self._min_off, self.config.threshold,
            self.config.wheel_absorbs_torque, tau_max,
        )
        self._on = new_on
        return ValveCommand(new_on.copy(), tau)


@njit
def _modulate_kernel(owed, on, held, new_on, u, f_max, w_thr, tick_impulse, tick_norm2, metric, bound,
                     period, min_on, min_off, threshold, wheel_absorbs, tau_max):  # pragma: no cover - compiled
    """One modulator period, in place on ``owed`` (3,), ``held`` (n,); writes the new
    valve states into ``new_on`` and returns the wheel torque (see the module notes)."""
    n = f_max.shape[0]
    for i in range(n):
        f = min(max(u[1 + i], 0.0), f_max[i])
        for r in range(3):
            owed[r] += w_thr[r, i] * f * period
    free = owed.copy()
    forced = np.empty(n, dtype=np.bool_)
    candidate = np.empty(n, dtype=np.bool_)
    for i in range(n):
        forced[i] = on[i] and held[i] < min_on
        candidate[i] = (not on[i]) and held[i] >= min_off
        new_on[i] = forced[i]
        if forced[i]:  # the rest of a committed pulse
            for r in range(3):
                free[r] -= tick_impulse[r, i] * (min_on - held[i])
    # Open valves past their minimum on-time: one more period if it still helps.
    for i in range(n):
        if on[i] and not forced[i]:
            gain = 0.0
            for r in range(3):
                gain += metric[r] * free[r] * tick_impulse[r, i]
            if gain >= 0.5 * tick_norm2[i]:
                new_on[i] = True
                for r in range(3):
                    free[r] -= tick_impulse[r, i]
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
                if score >= threshold and (best < 0 or score > best_score):  # ties: lowest index
                    best_score = score
                    best = i
        if best < 0:
            break
        new_on[best] = True
        candidate[best] = False
        for r in range(3):
            free[r] -= tick_impulse[r, best] * min_on
    for i in range(n):
        if new_on[i]:
            for r in range(3):
                owed[r] -= tick_impulse[r, i]
    tau = min(max(u[0], -tau_max), tau_max)
    if wheel_absorbs:
        # The wheel's body torque is -tau: clear the owed torque within the limit.
        tau_new = min(max(tau - owed[2] / period, -tau_max), tau_max)
        owed[2] += (tau_new - tau) * period
        tau = tau_new
    for r in range(3):
        owed[r] = min(max(owed[r], -bound[r]), bound[r])
    for i in range(n):
        held[i] = held[i] + 1 if new_on[i] == on[i] else 1
    return tau

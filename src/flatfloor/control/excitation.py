"""An excitation modulator: a scripted pulse program on top of station keeping, for
identifying the platform from its logs (:mod:`flatfloor.identification`).

Open-loop pulses are what identification wants (known timing, uncorrelated with the
floor's push), but an open-loop platform drifts off the floor under a push of 0.5 N
within a minute. So the tracker keeps running: between the program's entries the
wrench Sigma-Delta modulator (:mod:`flatfloor.control.wrench_sigma_delta`) turns the
controller's input into valves as usual (station keeping); inside an entry the
program owns what the entry names:

- an entry with ``thrusters`` owns every valve from ``guard`` s before ``start`` to
  ``guard`` s after ``stop``: the named valves open from ``start`` to ``stop``, all
  others stay closed (so each pulse is alone in the log);
- an entry with ``tau`` owns the wheel torque from ``start`` to ``stop`` (spin-ups,
  coasting with ``tau: 0``); the valves keep station meanwhile.

Outside what the program owns the wheel torque is the controller's. The output obeys
the valve dwell times itself (a switch is held until allowed, as the plant would), so
the commanded valves it logs are the ones the plant applies. When the program hands
the valves back the Sigma-Delta accumulator starts afresh: what the controller asked
for during the pulse is not fired in one burst afterwards.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flatfloor.control.wrench_sigma_delta import WrenchSigmaDeltaModulator
from flatfloor.core.errors import ConfigError
from flatfloor.core.interfaces import BuildContext
from flatfloor.core.messages import ValveCommand
from flatfloor.core.options import make_config

__all__ = ["ExcitationConfig", "ExcitationEntry", "ExcitationModulator"]


@dataclass(frozen=True)
class ExcitationEntry:
    """One program entry: valves ``thrusters`` open and/or wheel torque ``tau`` (N m)
    from ``start`` to ``stop`` (s, run time)."""

    start: float
    stop: float
    thrusters: tuple[int, ...] = ()
    tau: float | None = None


@dataclass(frozen=True)
class ExcitationConfig:
    """Settings of :class:`ExcitationModulator`.

    Attributes
    ----------
    rate_hz : float
        Modulator rate (Hz); must divide the plant rate. Pulse edges fall on its ticks.
    program : tuple of mappings
        Entries ``{start, stop, thrusters: [i, ...], tau: N m}`` (see the module notes).
    guard : float
        Quiet time (s) with every valve closed before and after a thruster entry.
    base : mapping
        Options of the station-keeping wrench Sigma-Delta modulator (its rate is this one's).
    """

    rate_hz: float = 50.0
    program: tuple[dict[str, Any], ...] = ()
    guard: float = 0.3
    base: dict[str, Any] = field(default_factory=dict)


def _entries(program: tuple[dict[str, Any], ...], n: int) -> tuple[ExcitationEntry, ...]:
    out = []
    for k, e in enumerate(program):
        where = f"modulator.program[{k}]"
        if not isinstance(e, dict) or not {"start", "stop"} <= set(e) or set(e) - {"start", "stop", "thrusters", "tau"}:
            raise ConfigError(f"{where}: expected a mapping with start, stop and thrusters and/or tau, got {e!r}")
        thr = tuple(int(i) for i in (e.get("thrusters") or ()))
        tau = e.get("tau")
        if not float(e["start"]) < float(e["stop"]) or any(not 0 <= i < n for i in thr) or (not thr and tau is None):
            raise ConfigError(f"{where}: needs start < stop, thrusters in 0..{n - 1} and/or a tau, got {e!r}")
        out.append(ExcitationEntry(float(e["start"]), float(e["stop"]), thr, None if tau is None else float(tau)))
    return tuple(out)


class ExcitationModulator:
    """A scripted pulse program over wrench Sigma-Delta station keeping (module notes)."""

    Options = ExcitationConfig

    def __init__(self, context: BuildContext, **options) -> None:
        self.config = cfg = make_config(ExcitationConfig, options, "modulator")
        if not cfg.rate_hz > 0:
            raise ConfigError(f"modulator.rate_hz must be positive, got {cfg.rate_hz}")
        if not cfg.guard >= 0:
            raise ConfigError(f"modulator.guard must be zero or positive (s), got {cfg.guard}")
        self.platform = p = context.platform
        self.rate_hz = cfg.rate_hz
        self.program = _entries(cfg.program, p.n_thrusters)
        self._base = WrenchSigmaDeltaModulator(context, **{**dict(cfg.base), "rate_hz": cfg.rate_hz})
        self._tol = 0.25 / cfg.rate_hz
        self.reset()

    def reset(self) -> None:
        n = self.platform.n_thrusters
        self._base.reset()
        self._on = np.zeros(n, dtype=bool)
        self._since = np.full(n, -math.inf)
        self._owned_before = False

    def _script(self, t: float) -> tuple[np.ndarray | None, float | None]:
        """The valves (None: not owned) and torque (None: not owned) the program gives at ``t``."""
        valves: np.ndarray | None = None
        tau: float | None = None
        g, eps = self.config.guard, self._tol
        for e in self.program:
            if e.thrusters and e.start - g - eps <= t < e.stop + g - eps:
                if valves is None:
                    valves = np.zeros(self.platform.n_thrusters, dtype=bool)
                if e.start - eps <= t < e.stop - eps:
                    valves[list(e.thrusters)] = True
            if e.tau is not None and e.start - eps <= t < e.stop - eps:
                tau = (tau or 0.0) + e.tau
        return valves, tau

    def modulate(self, t: float, u: np.ndarray) -> ValveCommand:
        valves, tau = self._script(t)
        if valves is None:
            if self._owned_before:
                self._base.reset()
            cmd = self._base.modulate(t, u)
            want, wheel = cmd.valves, cmd.tau
        else:
            want, wheel = valves, float(u[0])
        self._owned_before = valves is not None
        if tau is not None:
            wheel = tau
        limit = self.platform.wheel.max_torque
        wheel = min(max(wheel, -limit), limit)
        return ValveCommand(self._dwell(t, want), wheel)

    def _dwell(self, t: float, want: np.ndarray) -> np.ndarray:
        """``want`` with every switch the dwell times forbid held back."""
        vt = self.platform.valves
        out = self._on.copy()
        for i in range(out.size):
            if want[i] != out[i]:
                need = vt.min_on_time if out[i] else vt.min_off_time
                if t - self._since[i] >= need - self._tol:
                    out[i] = want[i]
                    self._since[i] = t
        self._on = out
        return out.copy()

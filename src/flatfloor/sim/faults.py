"""Thruster faults of the true platform: what breaks, when, and how the plant applies it.

A run config lists fault events (top-level ``faults``)::

    faults:
      - {t: 60.0, thruster: T2, mode: stuck_closed}   # the valve never opens again
      - {t: 80.0, thruster: T5, mode: stuck_open}     # the valve stays open whatever the command
      - {t: 30.0, thruster: T1, mode: weak, scale: 0.5}   # it opens, but gives half its thrust

or ``flatfloor run --fault 60:T2:stuck_closed --fault 30:T1:weak:0.5``. Thruster names are
the platform file's. From the event's time on (rounded to the plant step), the plant's
true valve follows :func:`flatfloor.sim.actuators.faulted_command` and its thrust is
scaled; the controller is never told (it has to detect the fault).

:class:`FaultSchedule` is what both plants hold: it splits an ``advance`` call at the
fault ticks (:meth:`FaultSchedule.segments`), so a fault acts at its own tick whatever
the loop's event ticks are.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from flatfloor.core.errors import ConfigError

if TYPE_CHECKING:
    from flatfloor.model.platform import Platform

__all__ = ["FAULT_MODES", "FREE", "ThrusterFault", "FaultSchedule", "parse_faults", "parse_fault_flag"]

FAULT_MODES = ("stuck_closed", "stuck_open", "weak")
"""``stuck_closed``: never opens; ``stuck_open``: open whatever the command; ``weak``:
opens with ``scale`` of its thrust."""

FREE = -1
"""``forced`` entry of a valve that follows its command (0: forced closed, 1: forced open)."""

_KEYS = ("t", "thruster", "mode", "scale")


@dataclass(frozen=True)
class ThrusterFault:
    """One fault event: thruster ``thruster`` (its name in the platform file) fails in
    ``mode`` at time ``t`` (s, from the start of the run); ``scale`` is the thrust factor
    of a ``weak`` thruster, in (0, 1)."""

    t: float
    thruster: str
    mode: str
    scale: float | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"t": self.t, "thruster": self.thruster, "mode": self.mode}
        if self.scale is not None:
            out["scale"] = self.scale
        return out


def _fault(item: Any, where: str, names: Sequence[str] | None) -> ThrusterFault:
    if not isinstance(item, Mapping):
        raise ConfigError(f"{where}: must be a mapping {{t, thruster, mode[, scale]}}, e.g. "
                          "{t: 60.0, thruster: T2, mode: stuck_closed}; got " + repr(item))
    unknown = sorted(set(item) - set(_KEYS))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; allowed: {list(_KEYS)}")
    missing = [k for k in ("t", "thruster", "mode") if k not in item]
    if missing:
        raise ConfigError(f"{where}: missing {missing}; give e.g. {{t: 60.0, thruster: T2, mode: stuck_closed}}")
    t = item["t"]
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not (math.isfinite(t) and t >= 0):
        raise ConfigError(f"{where}.t: must be a time >= 0 s from the start of the run, got {t!r}")
    mode = item["mode"]
    if mode not in FAULT_MODES:
        raise ConfigError(f"{where}.mode: must be one of {list(FAULT_MODES)}, got {mode!r}")
    thruster = item["thruster"]
    if not isinstance(thruster, str) or not thruster:
        raise ConfigError(f"{where}.thruster: must be a thruster's name, got {thruster!r}")
    if names is not None and thruster not in names:
        raise ConfigError(f"{where}.thruster: {thruster!r} is not a thruster of the platform; its thrusters are "
                          f"{list(names)}")
    scale = item.get("scale")
    if mode == "weak":
        if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not 0.0 < scale < 1.0:
            raise ConfigError(f"{where}.scale: a weak thruster needs its thrust factor in (0, 1), e.g. scale: 0.5; "
                              f"got {scale!r}")
        scale = float(scale)
    elif scale is not None:
        raise ConfigError(f"{where}.scale: only a 'weak' fault takes a scale (mode is {mode!r}); remove it")
    return ThrusterFault(float(t), thruster, str(mode), scale)


def parse_faults(items: Any, platform: Platform | None = None) -> tuple[ThrusterFault, ...]:
    """The ``faults`` list of a config, checked (names against ``platform``'s thrusters
    when given), sorted by time; raises ConfigError naming ``faults[i].field``."""
    if items is None:
        return ()
    if not isinstance(items, (list, tuple)):
        raise ConfigError(f"faults: must be a list of fault events, e.g. [{{t: 60.0, thruster: T2, mode: "
                          f"stuck_closed}}]; got {items!r}")
    names = [t.name for t in platform.thrusters] if platform is not None else None
    faults = [_fault(item, f"faults[{i}]", names) for i, item in enumerate(items)]
    return tuple(sorted(faults, key=lambda f: f.t))


def parse_fault_flag(text: str) -> dict[str, Any]:
    """``--fault T:NAME:MODE[:SCALE]`` (e.g. ``60:T2:stuck_open``, ``30:T1:weak:0.5``)
    as a fault event mapping (checked later with the config)."""
    parts = text.split(":")
    if len(parts) not in (3, 4):
        raise ConfigError(f"--fault {text!r}: expected TIME:THRUSTER:MODE[:SCALE], e.g. --fault 60:T2:stuck_open "
                          f"or --fault 30:T1:weak:0.5 (modes {list(FAULT_MODES)})")
    try:
        t = float(parts[0])
        scale = float(parts[3]) if len(parts) == 4 else None
    except ValueError:
        raise ConfigError(f"--fault {text!r}: TIME and SCALE must be numbers, e.g. --fault 30:T1:weak:0.5") from None
    out: dict[str, Any] = {"t": t, "thruster": parts[1], "mode": parts[2]}
    if scale is not None:
        out["scale"] = scale
    return out


class FaultSchedule:
    """The faults of a run as per-thruster arrays the plants read, switched at the
    fault ticks.

    ``forced`` (n,) int8: :data:`FREE`, 0 (stuck closed) or 1 (stuck open);
    ``factor`` (n,) float: thrust factor (a weak thruster's scale, else 1).
    """

    def __init__(self, faults: Sequence[ThrusterFault], platform: Platform, dt: float) -> None:
        self.faults = tuple(sorted(faults, key=lambda f: f.t))
        self._index = {t.name: i for i, t in enumerate(platform.thrusters)}
        self._n = platform.n_thrusters
        self._ticks = [int(round(f.t / dt)) for f in self.faults]
        for f in self.faults:
            if f.thruster not in self._index:
                raise ConfigError(f"faults: thruster {f.thruster!r} is not a thruster of the platform; its thrusters "
                                  f"are {list(self._index)}")

    @classmethod
    def none(cls, platform: Platform, dt: float) -> FaultSchedule:
        """No faults: every valve follows its command at full thrust."""
        return cls((), platform, dt)

    def __bool__(self) -> bool:
        return bool(self.faults)

    def state_at(self, tick: int) -> tuple[np.ndarray, np.ndarray]:
        """``(forced, factor)`` in force at ``tick`` (faults whose tick is <= ``tick``)."""
        forced = np.full(self._n, FREE, dtype=np.int8)
        factor = np.ones(self._n)
        for f, k in zip(self.faults, self._ticks):
            if k > tick:
                break
            i = self._index[f.thruster]
            if f.mode == "weak":
                factor[i] = float(f.scale if f.scale is not None else 1.0)
            else:
                forced[i] = 1 if f.mode == "stuck_open" else 0
        return forced, factor

    def segments(self, tick0: int, n_steps: int) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
        """Split ``n_steps`` ticks from ``tick0`` at the fault ticks: ``(steps, forced,
        factor)`` for each stretch, in order."""
        end = tick0 + n_steps
        cuts = sorted({k for k in self._ticks if tick0 < k < end})
        start = tick0
        for stop in [*cuts, end]:
            forced, factor = self.state_at(start)
            yield stop - start, forced, factor
            start = stop

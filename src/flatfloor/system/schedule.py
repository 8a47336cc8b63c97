"""When each block of the loop runs, from the run config alone.

Time is an integer count of plant base steps (ticks). A block runs at the ticks that
are multiples of its period; the plant integrates from one *event tick* (a tick at
which any block runs) to the next. The rates are config data (``plant.dt``,
``sensors.rate_hz``, ``controller.rate_hz``, ``modulator.rate_hz``): no component is
built to learn one. The in-process loop (:mod:`flatfloor.system.executor`), the ROS 2
nodes and the bag converter all follow this one schedule, and every run folder
records it (``config.yaml``, section ``schedule``).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

from flatfloor.core.errors import ConfigError

__all__ = ["Schedule", "period_ticks", "check_block_rate", "BLOCK_RATE_KEYS"]

_MAX_CYCLE_EVENTS = 4096
"""Longest event pattern :meth:`Schedule.events` tabulates (else it steps by :meth:`Schedule.next_tick`)."""

BLOCK_RATE_KEYS = (("sensors", "measure"), ("controller", "control"), ("modulator", "modulate"))
"""Config section of each block's ``rate_hz`` and the :class:`Schedule` field it sets."""


def period_ticks(rate_hz: float, dt: float, what: str) -> int:
    """Period of a block running at ``rate_hz`` (Hz) in plant ticks of ``dt`` (s);
    refuses rates that do not divide the plant rate, naming ``what.rate_hz``."""
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float)) or not rate_hz > 0:
        raise ConfigError(f"{what}.rate_hz must be a positive number of Hz, got {rate_hz!r}")
    ticks = round(1.0 / (rate_hz * dt))
    if ticks < 1 or abs(ticks * dt * rate_hz - 1.0) > 1e-9:
        raise ConfigError(
            f"{what}.rate_hz = {rate_hz:g} Hz does not divide the plant rate {1 / dt:g} Hz; "
            "choose a divisor (e.g. 10, 20, 25, 50, 100 Hz at a 1 kHz plant)"
        )
    return ticks


def _config_value(config: dict, section: str, key: str):
    """``config[section][key]``, or a ConfigError naming the missing key."""
    block = config.get(section)
    if not isinstance(block, dict) or key not in block:
        raise ConfigError(f"the run config has no {section}.{key}; set it (e.g. --set {section}.{key}=...) "
                          "or pass a config made by flatfloor.experiments.resolve_config")
    return block[key]


@dataclass(frozen=True)
class Schedule:
    """When each block of the loop runs, in plant ticks (the loop's clock).

    Tick 0 runs every block; the run ends at tick ``n_total``.

    Attributes
    ----------
    dt : float
        Plant base step (s).
    measure, control, modulate : int
        Periods of the sensors (and observer update; a series row each), the
        controller (and allocator) and the modulator, in ticks (>= 1).
    n_total : int
        Last tick of the run (duration / dt).
    """

    dt: float
    measure: int
    control: int
    modulate: int
    n_total: int

    @classmethod
    def for_rates(cls, dt: float, sensors_hz: float, controller_hz: float, modulator_hz: float,
                  duration: float) -> Schedule:
        """The schedule of blocks at these rates (Hz) on a plant step ``dt`` (s) over
        ``duration`` (s)."""
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not dt > 0:
            raise ConfigError(f"plant.dt must be a positive number of seconds, got {dt!r}")
        if not duration >= 0:
            raise ConfigError(f"the run's duration must be >= 0 s, got {duration!r}")
        return cls(float(dt), period_ticks(sensors_hz, dt, "sensors"), period_ticks(controller_hz, dt, "controller"),
                   period_ticks(modulator_hz, dt, "modulator"), int(round(duration / dt)))

    @classmethod
    def from_config(cls, config: dict, duration: float) -> Schedule:
        """The schedule a resolved run config declares, over ``duration`` (s)."""
        return cls.for_rates(_config_value(config, "plant", "dt"), _config_value(config, "sensors", "rate_hz"),
                             _config_value(config, "controller", "rate_hz"),
                             _config_value(config, "modulator", "rate_hz"), duration)

    def measures(self, tick: int) -> bool:
        """Sensors sample at ``tick`` (and the run's series logs a row)."""
        return tick % self.measure == 0

    def controls(self, tick: int) -> bool:
        """The controller (and the allocator) run at ``tick``."""
        return tick % self.control == 0

    def modulates(self, tick: int) -> bool:
        """The modulator runs at ``tick``."""
        return tick % self.modulate == 0

    def is_event(self, tick: int) -> bool:
        """Some block runs at ``tick``."""
        return self.measures(tick) or self.controls(tick) or self.modulates(tick)

    def next_tick(self, tick: int) -> int:
        """The first event tick after ``tick`` (at most ``n_total``)."""
        nxt = min(tick + p - tick % p for p in (self.measure, self.control, self.modulate))
        return min(nxt, self.n_total)

    def events(self) -> Iterator[tuple[int, bool, bool, bool, int]]:
        """Every event tick of the run in order, and ``n_total`` last, as ``(tick,
        measures, controls, modulates, steps)``: which blocks run there and the ticks to
        the next event tick (0 for ``n_total``). The same ticks and flags as stepping by
        :meth:`next_tick` and testing :meth:`measures` etc.; the pattern of one cycle
        (the periods' least common multiple) is tabulated once, for the hot loop."""
        m, c, u, n = self.measure, self.control, self.modulate, self.n_total
        cycle = math.lcm(m, c, u)
        offsets = [0]
        while offsets[-1] < cycle and len(offsets) <= _MAX_CYCLE_EVENTS:
            k = offsets[-1]
            offsets.append(min(k + p - k % p for p in (m, c, u)))
        if offsets[-1] != cycle:  # a very long cycle: step event by event
            tick = 0
            while tick < n:
                nxt = self.next_tick(tick)
                yield tick, tick % m == 0, tick % c == 0, tick % u == 0, nxt - tick
                tick = nxt
        else:
            pattern = [(k, k % m == 0, k % c == 0, k % u == 0, b - k) for k, b in zip(offsets, offsets[1:])]
            base = 0
            while base + cycle <= n:
                for k, me, co, mo, gap in pattern:
                    yield base + k, me, co, mo, gap
                base += cycle
            for k, me, co, mo, gap in pattern:  # the last, partial cycle
                if base + k >= n:
                    break
                yield base + k, me, co, mo, min(gap, n - base - k)
        yield n, n % m == 0, n % c == 0, n % u == 0, 0

    def last_control(self, tick: int) -> int:
        """The latest controller tick at or before ``tick``."""
        return tick - tick % self.control

    def last_modulation(self, tick: int) -> int:
        """The latest modulator tick at or before ``tick``."""
        return tick - tick % self.modulate

    def row(self, tick: int) -> int | None:
        """Series row of measurement tick ``tick`` (None for other ticks)."""
        return tick // self.measure if tick % self.measure == 0 else None

    @property
    def n_samples(self) -> int:
        """Rows the run logs (one per measurement tick)."""
        return self.n_total // self.measure + 1

    @property
    def duration(self) -> float:
        """Simulated time of the run (s)."""
        return self.n_total * self.dt

    def to_dict(self) -> dict:
        """The schedule as a run folder records it (rates in Hz, periods in ticks)."""
        blocks = {section: {"rate_hz": 1.0 / (getattr(self, field) * self.dt), "period_ticks": getattr(self, field)}
                  for section, field in BLOCK_RATE_KEYS}
        return {"plant_dt": self.dt, "plant_hz": 1.0 / self.dt, "n_ticks": self.n_total, **blocks}

    @classmethod
    def from_dict(cls, data: dict) -> Schedule:
        """A schedule recorded by :meth:`to_dict` (a run folder's ``schedule`` section)."""
        try:
            return cls(float(data["plant_dt"]), int(data["sensors"]["period_ticks"]),
                       int(data["controller"]["period_ticks"]), int(data["modulator"]["period_ticks"]),
                       int(data["n_ticks"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"schedule section of a run folder is malformed ({exc!r}); "
                              "expected plant_dt, n_ticks and sensors/controller/modulator.period_ticks") from exc


def check_block_rate(schedule: Schedule, section: str, component) -> None:
    """Refuse a built component whose own ``rate_hz`` is not the one the schedule runs
    its block at (e.g. a plug-in that ignores the ``rate_hz`` option it is given)."""
    field = dict(BLOCK_RATE_KEYS)[section]
    rate = getattr(component, "rate_hz", None)
    scheduled = 1.0 / (getattr(schedule, field) * schedule.dt)
    if rate is not None and abs(float(rate) - scheduled) > 1e-9 * scheduled:
        raise ConfigError(f"{section} {type(component).__name__} runs at rate_hz = {float(rate):g} Hz but the "
                          f"config schedules it at {section}.rate_hz = {scheduled:g} Hz; make the component take "
                          "its rate from the rate_hz option")

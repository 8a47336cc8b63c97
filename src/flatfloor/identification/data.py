"""The log identification reads: pose, wheel speed and the commands, as time series.

An :class:`IdentLog` is what every source (a run folder, a ROS 2 bag) is turned into;
the estimator (:mod:`flatfloor.identification.estimator`) reads nothing else.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flatfloor.core.errors import ConfigError

__all__ = ["IdentLog", "IdentificationError", "concat_logs"]


class IdentificationError(ConfigError):
    """A log identification cannot use: missing data, or data without the excitation
    a parameter needs (the message names which)."""


@dataclass(frozen=True)
class IdentLog:
    """Logged pose, wheel speed and commands.

    Attributes
    ----------
    t : (N,) s
        Motion-capture sample times, increasing.
    pose : (N, 3)
        Marker pose ``x, y`` (m) and ``theta`` (rad, any branch), world frame; a
        missing sample (dropout) is NaN.
    wheel_t, wheel_speed : (K,) s, (K,) rad/s
        Encoder samples: wheel speed relative to the body.
    cmd_t : (M,) s
        Times from which each command holds, increasing.
    valves : (M, n) bool
        Commanded valve states.
    tau : (M,) N m
        Commanded wheel torque.
    source : str
        Where the log came from (for messages).
    """

    t: np.ndarray
    pose: np.ndarray
    wheel_t: np.ndarray
    wheel_speed: np.ndarray
    cmd_t: np.ndarray
    valves: np.ndarray
    tau: np.ndarray
    source: str = "log"

    def __post_init__(self) -> None:
        where = f"log {self.source}"
        if self.t.ndim != 1 or self.pose.shape != (self.t.size, 3):
            raise IdentificationError(f"{where}: pose must be (N, 3) beside N times, got {self.pose.shape}")
        if self.t.size < 100:
            raise IdentificationError(f"{where}: only {self.t.size} pose samples; record at least a minute of "
                                      "excitation (flatfloor identify --excite)")
        if self.wheel_t.shape != self.wheel_speed.shape:
            raise IdentificationError(f"{where}: wheel times and speeds differ in length")
        if self.valves.ndim != 2 or self.valves.shape[0] != self.cmd_t.size or self.tau.shape != self.cmd_t.shape:
            raise IdentificationError(f"{where}: commands must be (M, n) valves and (M,) torques beside M times")
        for name in ("t", "wheel_t", "cmd_t"):
            v = getattr(self, name)
            if v.size and np.any(np.diff(v) < 0):
                raise IdentificationError(f"{where}: {name} is not in time order")

    @property
    def n_thrusters(self) -> int:
        return int(self.valves.shape[1])

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])


def concat_logs(logs: list[IdentLog]) -> IdentLog:
    """One log of several recordings of the same platform, one after another: each
    later one shifted to start ``gap`` after the one before it (no sample, every valve
    closed in between), so no estimation window spans two recordings."""
    if len(logs) == 1:
        return logs[0]
    gap = 20.0
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("t", "pose", "wheel_t", "wheel_speed", "cmd_t", "valves", "tau")}
    shift = 0.0
    n = logs[0].n_thrusters
    for log in logs:
        if log.n_thrusters != n:
            raise IdentificationError(f"log {log.source}: {log.n_thrusters} valve channels, the first log has {n}")
        off = shift - float(min(log.t[0], log.cmd_t[0] if log.cmd_t.size else log.t[0]))
        end = float(max(log.t[-1], log.cmd_t[-1] if log.cmd_t.size else log.t[-1])) + off
        parts["t"].append(log.t + off)
        parts["pose"].append(log.pose)
        parts["wheel_t"].append(log.wheel_t + off)
        parts["wheel_speed"].append(log.wheel_speed)
        parts["cmd_t"].append(np.append(log.cmd_t + off, end + 1e-3))
        parts["valves"].append(np.vstack([log.valves, np.zeros((1, n), dtype=bool)]))
        parts["tau"].append(np.append(log.tau, 0.0))
        shift = end + gap
    return IdentLog(**{k: np.concatenate(v) for k, v in parts.items()},
                    source=" + ".join(log.source for log in logs))

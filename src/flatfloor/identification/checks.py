"""The log before the fit: cleaned poses, the commanded pulses, and the checks that
refuse a log (or an estimate) lacking what a parameter needs, naming it."""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import savgol_filter

from flatfloor.identification.data import IdentificationError, IdentLog
from flatfloor.identification.result import Identification, IdentifyConfig
from flatfloor.model.platform import Platform

__all__ = ["clean_pose", "commanded_pulses", "check_excitation", "check_observable"]


def clean_pose(log: IdentLog, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Unwrapped pose with dropouts (NaN, repeated samples) and outliers marked invalid."""
    pose = np.array(log.pose, dtype=float)
    valid = np.all(np.isfinite(pose), axis=1)
    same = np.zeros(valid.size, dtype=bool)
    same[1:] = np.all(pose[1:] == pose[:-1], axis=1)  # a held (repeated) sample is no sample
    valid &= ~same
    idx = np.flatnonzero(valid)
    if idx.size < 100:
        raise IdentificationError(f"log {log.source}: fewer than 100 valid pose samples")
    th = pose[idx, 2]
    pose[idx, 2] = np.unwrap(th)
    for k in range(3):
        v = pose[idx, k]
        dev = v - savgol_filter(v, 11, 2) if v.size > 11 else np.zeros(v.size)
        s = 1.4826 * np.median(np.abs(dev)) + 1e-12
        bad = np.abs(dev) > sigma * s
        valid[idx[bad]] = False
    idx = np.flatnonzero(valid)
    pose[idx, 2] = np.unwrap(pose[idx, 2])
    return pose, valid


def commanded_pulses(log: IdentLog) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per thruster, the commanded open intervals ``(starts, stops)`` (s)."""
    v = np.asarray(log.valves, dtype=bool)
    t = np.asarray(log.cmd_t, dtype=float)
    end = float(max(log.t[-1], t[-1] if t.size else log.t[-1]))
    out = []
    for i in range(v.shape[1]):
        d = np.diff(np.concatenate([[False], v[:, i], [False]]).astype(np.int8))
        on = np.flatnonzero(d == 1)
        off = np.flatnonzero(d == -1)
        starts = t[on]
        stops = np.where(off < t.size, t[np.minimum(off, t.size - 1)], end)
        out.append((starts, stops))
    return out


def check_excitation(log: IdentLog, platform: Platform, config: IdentifyConfig | None = None) -> None:
    """Refuse a log that lacks what a parameter needs, naming it (before any fit)."""
    config = config or IdentifyConfig()
    where = f"log {log.source}"
    if log.n_thrusters != platform.n_thrusters:
        raise IdentificationError(f"{where}: {log.n_thrusters} valve channels, the platform has "
                                  f"{platform.n_thrusters} thrusters; pass the platform file of this platform")
    problems = []
    for i, (s, e) in enumerate(commanded_pulses(log)):
        name = platform.thrusters[i].name or f"T{i}"
        if s.size == 0:
            problems.append(f"thruster {i} ({name}) never fires")
        elif s.size < config.min_pulses:
            problems.append(f"thruster {i} ({name}) fires only {s.size} pulses (need {config.min_pulses})")
        elif np.ptp(np.round(e - s, 3)) < 0.05:
            problems.append(f"thruster {i} ({name}) fires pulses of one length only ({np.median(e - s):.3f} s): "
                            "its thrust and valve delays cannot be told apart; fire pulses of several lengths")
    th = np.asarray(log.pose[:, 2], dtype=float)
    th = np.unwrap(th[np.isfinite(th)])
    span = math.degrees(float(np.ptp(th))) if th.size else 0.0
    if span < config.min_rotation_deg:
        problems.append(f"no rotation: the heading spans {span:.1f} deg (need {config.min_rotation_deg:g}); "
                        "the centre of mass shows only when the platform turns")
    if platform.has_wheel:
        if log.wheel_t.size < 100:
            problems.append("no wheel speed samples (encoder)")
        else:
            dt_cmd = np.diff(np.append(log.cmd_t, log.cmd_t[-1]))
            driven = float(np.sum(dt_cmd[np.abs(log.tau) > 0.05 * platform.wheel.max_torque]))
            w = np.asarray(log.wheel_speed)
            coast = np.interp(log.wheel_t, log.cmd_t, np.abs(log.tau), left=0.0) < 1e-9
            coasting = float(np.sum(np.abs(w[coast]) > 0.1 * platform.wheel.max_speed)) * float(np.median(np.diff(log.wheel_t)))
            if driven < 1.0:
                problems.append(f"the wheel is driven only {driven:.2f} s (need 1 s of spin-up: the motor gain)")
            if coasting < 2.0:
                problems.append(f"the wheel coasts at speed only {coasting:.2f} s (need 2 s with zero torque above "
                                "10 % of its speed limit: the friction)")
    if problems:
        raise IdentificationError(f"{where}: not enough excitation: " + "; ".join(problems)
                                  + " (record the excitation of 'flatfloor identify --excite')")


def check_observable(out: Identification, nominal: Platform, source: str) -> None:
    """Refuse an estimate that is not finite or whose uncertainty says it was not excited."""
    bad = []
    values = {"mass": out.mass, "inertia": out.inertia}
    for k, v in values.items():
        s = float(out.sigma.get(k, 0.0))
        if not (math.isfinite(v) and v > 0 and math.isfinite(s) and s < 0.2 * v):
            bad.append(f"{k} ({v:.4g} +- {s:.2g})")
    thrust = out.thrust
    for i, th in enumerate(thrust):
        s = float(np.asarray(out.sigma["thrust"])[i])
        if not (math.isfinite(th) and th > 0 and math.isfinite(s) and s < 0.2 * th):
            bad.append(f"thruster {i} thrust ({th:.4g} +- {s:.2g} N)")
    if bad:
        raise IdentificationError(f"log {source}: these estimates are not determined by the log: {', '.join(bad)}; "
                                  "record the excitation of 'flatfloor identify --excite'")

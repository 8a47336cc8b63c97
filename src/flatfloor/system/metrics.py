"""Figures of merit of a tracking run, as in the paper's Table 2.

Errors are means over the samples of the trajectory (``t0 <= t <= tf``), of the true
state against the reference: ``e_x = mean |x - x_ref|``, ``e_y`` likewise,
``e_xy = mean ||(x, y) - (x, y)_ref||`` (euclidean), ``e_theta`` the mean absolute
heading error, in degrees, *unwrapped*: both headings are continuous (the true one
is integrated, the plan's is planned), so a platform that spun a full turn away from
its plan reads 360 deg, not 0 (wrapping made a tracker that spun the platform 8 times
read 82 deg). ``revolutions`` is the platform's net rotation over the run in turns,
``e_theta_revolutions`` the largest heading error in turns.

The paper's hardware failure mechanisms (:func:`mechanism_metrics`):

- ``wheel_first_saturation_s``: when the wheel first reached its speed limit (the
  time at each end is counted by the plant, ``wheel_saturated_high_s`` / ``_low_s``);
- ``limit_cycle_amplitude_deg``, ``limit_cycle_period_s``: the heading error's
  oscillation after that (half its peak-to-peak, and twice the mean time between
  crossings of its mean); None without a saturation;
- ``loops``: how often the ground track crossed itself around a loop at least
  :data:`LOOP_MIN_SIZE` across, less the reference's own loops (the platform sliding
  ahead and driving back to a stale reference draws a loop; hovering does not).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["tracking_errors", "actuation_metrics", "mechanism_metrics", "count_loops", "LOOP_MIN_SIZE"]

#: Size (m, the diagonal of its bounding box) a loop of the ground track must have to
#: count: a hover's millimetre crossings are not loops.
LOOP_MIN_SIZE = 0.05


def tracking_errors(t: np.ndarray, x_true: np.ndarray, x_ref: np.ndarray, t0: float, tf: float) -> dict[str, float]:
    """Table 2 errors (m, deg) plus maxima and the estimate-free final error."""
    mask = (t >= t0 - 1e-9) & (t <= tf + 1e-9)
    if not np.any(mask):
        raise ValueError(f"no samples between t0 = {t0} and tf = {tf}")
    err = x_true[mask] - x_ref[mask]
    dth = err[:, 2]
    exy = np.hypot(err[:, 0], err[:, 1])
    return {
        "e_x": float(np.mean(np.abs(err[:, 0]))),
        "e_y": float(np.mean(np.abs(err[:, 1]))),
        "e_xy": float(np.mean(exy)),
        "e_theta_deg": float(np.degrees(np.mean(np.abs(dth)))),
        "e_xy_max": float(np.max(exy)),
        "e_theta_max_deg": float(np.degrees(np.max(np.abs(dth)))),
        "e_xy_final": float(exy[-1]),
        "e_theta_revolutions": float(np.max(np.abs(dth)) / (2 * math.pi)),
        "revolutions": float((x_true[-1, 2] - x_true[0, 2]) / (2 * math.pi)),
    }


def actuation_metrics(stats, duration: float) -> dict[str, float | None]:
    """Valve openings per second, impulse (N s), wheel saturation and clipping time (s)."""
    openings = np.asarray(stats.openings)
    return {
        "firings_per_s": float(openings.sum() / duration) if duration > 0 else None,
        "openings": int(openings.sum()),
        "impulse_Ns": float(stats.impulse),
        "wheel_saturated_s": float(stats.wheel_saturated_s),
        "wheel_saturated_high_s": float(stats.wheel_saturated_high_s),
        "wheel_saturated_low_s": float(stats.wheel_saturated_low_s),
        "wheel_torque_clipped_s": float(stats.wheel_torque_clipped_s),
        "valve_violations": int(np.asarray(stats.valve_violations).sum()),
    }


def count_loops(xy: np.ndarray, min_size: float = LOOP_MIN_SIZE, spacing: float = 0.005) -> int:
    """Self-crossings of the planar track ``xy`` (K, 2) around a loop at least
    ``min_size`` across; the track is resampled every ``spacing`` m of path first."""
    xy = np.asarray(xy, dtype=float)
    if len(xy) < 4:
        return 0
    step = np.hypot(*np.diff(xy, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(step)])
    if s[-1] < 2 * min_size:
        return 0
    grid = np.arange(0.0, s[-1], spacing)
    p = np.column_stack([np.interp(grid, s, xy[:, 0]), np.interp(grid, s, xy[:, 1])])
    a, b = p[:-1], p[1:]
    gap = int(math.ceil(2 * min_size / spacing))  # a loop min_size across is at least twice that long
    loops = 0
    i = 0
    while i < len(a) - gap:
        j = np.arange(i + gap, len(a))
        d1, d2 = b[i] - a[i], b[j] - a[j]
        den = d1[0] * d2[:, 1] - d1[1] * d2[:, 0]
        off = a[j] - a[i]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = (off[:, 0] * d2[:, 1] - off[:, 1] * d2[:, 0]) / den
            v = (off[:, 0] * d1[1] - off[:, 1] * d1[0]) / den
        hit = (den != 0) & (u >= 0) & (u < 1) & (v >= 0) & (v < 1)
        big = [k for k in j[hit] if np.hypot(*np.ptp(p[i:k + 1], axis=0)) >= min_size]
        if big:
            loops += 1
            i = int(big[0]) + 1  # continue after the crossing: one loop counted once
        else:
            i += 1
    return loops


def mechanism_metrics(t: np.ndarray, x_true: np.ndarray, x_ref: np.ndarray, max_wheel_speed: float) -> dict:
    """The paper's hardware mechanisms (module docstring): first wheel saturation, the
    heading limit cycle after it, and loops of the ground track."""
    out: dict[str, float | int | None] = {"wheel_first_saturation_s": None, "limit_cycle_amplitude_deg": None,
                                          "limit_cycle_period_s": None}
    out["loops"] = max(0, count_loops(x_true[:, :2]) - count_loops(x_ref[:, :2]))
    if max_wheel_speed <= 0 or len(t) < 3:
        return out
    at_limit = np.nonzero(np.abs(x_true[:, 6]) >= 0.999 * max_wheel_speed)[0]
    if not len(at_limit):
        return out
    k = int(at_limit[0])
    out["wheel_first_saturation_s"] = float(t[k] - t[0])
    err = np.degrees(x_true[k:, 2] - x_ref[k:, 2])
    if len(err) < 3:
        return out
    out["limit_cycle_amplitude_deg"] = float(0.5 * (err.max() - err.min()))
    centred = err - err.mean()
    crossings = np.nonzero(np.signbit(centred[1:]) != np.signbit(centred[:-1]))[0]
    if len(crossings) >= 3:
        out["limit_cycle_period_s"] = float(2.0 * np.mean(np.diff(t[k:][crossings])))
    return out

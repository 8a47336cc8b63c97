"""Figures of merit of a tracking run, as in the paper's Table 2.

Errors are means over the samples of the trajectory (``t0 <= t <= tf``), of the true
state against the reference: ``e_x = mean |x - x_ref|``, ``e_y`` likewise,
``e_xy = mean ||(x, y) - (x, y)_ref||`` (euclidean), ``e_theta`` the mean absolute
heading error, in degrees, *unwrapped*: both headings are continuous (the true one
is integrated, the plan's is planned), so a platform that spun a full turn away from
its plan reads 360 deg, not 0 (wrapping made a tracker that spun the platform 8 times
read 82 deg). ``revolutions`` is the platform's net rotation over the run in turns,
``e_theta_revolutions`` the largest heading error in turns.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["tracking_errors", "actuation_metrics"]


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

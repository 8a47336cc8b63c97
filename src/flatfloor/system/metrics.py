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
- ``limit_cycle_amplitude_deg``, ``limit_cycle_period_s``, ``limit_cycle_cycles``: the
  heading error's oscillation after that (:func:`oscillation`: the median swing from its
  median, the mean period and the number of full cycles, counting only crossings of the
  median that go beyond a band, so a pulse's ripple is not a cycle); amplitude and period
  None without a saturation or without one full cycle after it (a drift is no limit
  cycle);
- ``loops``: how often the ground track crossed itself around a loop at least
  :data:`LOOP_MIN_SIZE` across, less the reference's own loops (the platform sliding
  ahead and driving back to a stale reference draws a loop; hovering does not).

The wheel's figures (:func:`wheel_metrics`) come from the logged series: its momentum
``h = I_w omega_rw`` (the rotor's momentum relative to the body, on the speed the
encoder measures and the speed limit bounds), the time at each end of its speed range
and the time its applied torque sits at the motor limit.

``backtracks`` and ``backtrack_m`` (:func:`backtracking`) say whether the platform drove
back along its path, to a point it had passed (the paper's hardware run slid ahead
and looped back to a stale reference).
"""

from __future__ import annotations

import math

import numpy as np

from flatfloor.core.jit import njit, warm_up

__all__ = ["tracking_errors", "actuation_metrics", "mechanism_metrics", "count_loops", "LOOP_MIN_SIZE", "oscillation",
           "wheel_metrics", "sign_reversals", "backtracking"]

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
    gap = int(math.ceil(2 * min_size / spacing))  # a loop min_size across is at least twice that long
    return int(_crossing_loops(np.ascontiguousarray(p), gap, float(min_size)))


@njit
def _crossing_loops(p, gap, min_size):  # pragma: no cover - compiled
    """:func:`count_loops`' scan of the resampled track ``p`` (M, 2): from segment
    ``i``, the first later segment ``j >= i + gap`` that crosses it (the two segments'
    parameters ``u, v`` in [0, 1)) with the track from ``p[i]`` to ``p[j]`` at least
    ``min_size`` across (its bounding box's diagonal) counts one loop, and the scan goes
    on after ``j``; without one, from ``i + 1``. The same arithmetic as the vectorised
    numpy form it replaced, a segment pair at a time; the bounding box grows with ``j``
    (NaN sticks, as in ``numpy.ptp``)."""
    segments = p.shape[0] - 1
    loops = 0
    i = 0
    while i < segments - gap:
        d1x, d1y = p[i + 1, 0] - p[i, 0], p[i + 1, 1] - p[i, 1]
        lo_x = hi_x = p[i, 0]
        lo_y = hi_y = p[i, 1]
        boxed = i  # the box covers p[i .. boxed]
        found = -1
        for j in range(i + gap, segments):
            d2x, d2y = p[j + 1, 0] - p[j, 0], p[j + 1, 1] - p[j, 1]
            den = d1x * d2y - d1y * d2x
            if den == 0.0:
                continue
            offx, offy = p[j, 0] - p[i, 0], p[j, 1] - p[i, 1]
            u = (offx * d2y - offy * d2x) / den
            v = (offx * d1y - offy * d1x) / den
            if not (u >= 0.0 and u < 1.0 and v >= 0.0 and v < 1.0):
                continue
            while boxed < j:
                boxed += 1
                x, y = p[boxed, 0], p[boxed, 1]
                lo_x = x if (x < lo_x or x != x) and lo_x == lo_x else lo_x
                hi_x = x if (x > hi_x or x != x) and hi_x == hi_x else hi_x
                lo_y = y if (y < lo_y or y != y) and lo_y == lo_y else lo_y
                hi_y = y if (y > hi_y or y != y) and hi_y == hi_y else hi_y
            if math.hypot(hi_x - lo_x, hi_y - lo_y) >= min_size:
                found = j
                break
        if found >= 0:
            loops += 1
            i = found + 1  # continue after the crossing: one loop counted once
        else:
            i += 1
    return loops


def oscillation(t: np.ndarray, y: np.ndarray, band: float = 0.25) -> dict[str, float | int | None]:
    """The oscillation of ``y`` (N,) about its median over times ``t`` (N,).

    A crossing is counted when ``y - median`` goes from above ``+b`` to below ``-b`` or
    back (:func:`sign_reversals`' hysteresis), ``b = band`` times the robust amplitude
    ``sqrt(2) MAD`` (the median absolute deviation from the median; a sine's amplitude):
    ripple smaller than that is not a crossing, and an excursion over less than half the
    samples (a run that spins away at its end) neither moves the centre nor widens the
    band. Between two crossings lies one swing; its size is the largest ``|y - median|``
    in it.

    Returns
    -------
    dict
        ``amplitude``: the median swing (a sine of amplitude ``A`` gives ``A``);
        ``period``: twice the mean time between crossings; ``cycles``: full cycles
        ((crossings - 1) // 2: the first full one ends at the third crossing). Amplitude
        and period are None below one full cycle (a drift or a single swing is not an
        oscillation).
    """
    y = np.asarray(y, dtype=float)
    t = np.asarray(t, dtype=float)
    out: dict[str, float | int | None] = {"amplitude": None, "period": None, "cycles": 0}
    if len(y) < 3:
        return out
    centred = y - np.median(y)
    b = band * math.sqrt(2.0) * float(np.median(np.abs(centred)))
    if not b > 0:
        return out
    side = np.where(centred > b, 1, np.where(centred < -b, -1, 0))
    where = np.nonzero(side)[0]
    flips = where[1:][side[where][1:] != side[where][:-1]]  # first sample past the band on the new side
    out["cycles"] = max(0, (len(flips) - 1) // 2)
    if len(flips) < 3:
        return out
    out["period"] = float(2.0 * np.mean(np.diff(t[flips])))
    swings = [float(np.max(np.abs(centred[a:z]))) for a, z in zip(flips[:-1], flips[1:], strict=True)]
    out["amplitude"] = float(np.median(swings))
    return out


def mechanism_metrics(t: np.ndarray, x_true: np.ndarray, x_ref: np.ndarray, max_wheel_speed: float) -> dict:
    """The paper's hardware mechanisms (module docstring): first wheel saturation, the
    heading limit cycle after it, and loops of the ground track."""
    out: dict[str, float | int | None] = {"wheel_first_saturation_s": None, "limit_cycle_amplitude_deg": None,
                                          "limit_cycle_period_s": None, "limit_cycle_cycles": 0}
    out["loops"] = max(0, count_loops(x_true[:, :2]) - count_loops(x_ref[:, :2]))
    if max_wheel_speed <= 0 or len(t) < 3:
        return out
    at_limit = np.nonzero(np.abs(x_true[:, 6]) >= 0.999 * max_wheel_speed)[0]
    if not len(at_limit):
        return out
    k = int(at_limit[0])
    out["wheel_first_saturation_s"] = float(t[k] - t[0])
    cycle = oscillation(t[k:], np.degrees(x_true[k:, 2] - x_ref[k:, 2]))
    out["limit_cycle_amplitude_deg"] = cycle["amplitude"]
    out["limit_cycle_period_s"] = cycle["period"]
    out["limit_cycle_cycles"] = cycle["cycles"]
    return out


AT_LIMIT_TOLERANCE = 1e-3
"""Relative distance to a limit that counts as at it (torque and speed)."""


def sign_reversals(x: np.ndarray, band: float) -> int:
    """How often ``x`` goes from above ``band`` to below ``-band`` or back (a sign
    change with hysteresis: wandering around zero inside the band does not count)."""
    side = np.where(x > band, 1, np.where(x < -band, -1, 0))
    side = side[side != 0]
    return int(np.count_nonzero(side[1:] != side[:-1]))


def wheel_metrics(t: np.ndarray, omega: np.ndarray, tau: np.ndarray, wheel) -> dict[str, float | None]:
    """The wheel's momentum and limits over a run, from its logged series.

    Parameters
    ----------
    t : (N,) s
        Sample times (uniform).
    omega : (N,) rad/s
        Wheel speed relative to the body (the true state's ``omega_rw``).
    tau : (N,) N m
        Wheel torque commanded to the motor (after the modulator), held over a sample.
    wheel : ReactionWheel
        Its ``inertia``, ``max_torque`` and ``max_speed``; without a wheel (zero
        limits) every figure is None.

    Returns
    -------
    dict
        ``wheel_momentum_peak_Nms`` and ``wheel_momentum_rms_Nms`` (``|I_w omega|``),
        ``wheel_speed_peak_frac`` (largest ``|omega| / max_speed``; the time at each end of
        the speed range is the plant's, ``wheel_saturated_high_s`` / ``_low_s``),
        ``wheel_torque_at_limit_s`` (time with ``|tau|`` at
        ``max_torque``) and ``wheel_torque_reversals_per_s`` (sign changes of the
        torque beyond 10 % of ``max_torque``, per second).
    """
    keys = ("wheel_momentum_peak_Nms", "wheel_momentum_rms_Nms", "wheel_speed_peak_frac", "wheel_torque_at_limit_s",
            "wheel_torque_reversals_per_s")
    if len(t) < 2 or not (wheel.max_speed > 0 and wheel.max_torque > 0):
        return dict.fromkeys(keys)
    dt = float(np.median(np.diff(t)))
    duration = dt * len(t)
    h = wheel.inertia * omega
    near = 1.0 - AT_LIMIT_TOLERANCE
    return {
        "wheel_momentum_peak_Nms": float(np.max(np.abs(h))),
        "wheel_momentum_rms_Nms": float(np.sqrt(np.mean(h**2))),
        "wheel_speed_peak_frac": float(np.max(np.abs(omega)) / wheel.max_speed),
        "wheel_torque_at_limit_s": float(np.count_nonzero(np.abs(tau) >= near * wheel.max_torque) * dt),
        "wheel_torque_reversals_per_s": sign_reversals(tau, 0.1 * wheel.max_torque) / duration,
    }


@njit
def _nearest_in_window(ref, pos, centre, half):  # pragma: no cover - compiled
    """For each point ``pos[k]`` (m, 2), the index of the nearest row of ``ref`` (n, 2)
    among ``centre[k] - half .. centre[k] + half`` (clipped to the rows): the first of
    equals, or the first NaN, as :func:`numpy.argmin` picks."""
    n = ref.shape[0]
    out = np.empty(pos.shape[0], dtype=np.int64)
    for k in range(pos.shape[0]):
        best, arg = np.inf, -1
        for o in range(-half, half + 1):
            i = min(max(centre[k] + o, 0), n - 1)
            dx = ref[i, 0] - pos[k, 0]
            dy = ref[i, 1] - pos[k, 1]
            d2 = dx * dx + dy * dy
            if math.isnan(d2):
                arg = i
                break
            if d2 < best or arg < 0:
                best, arg = d2, i
        out[k] = arg
    return out


def backtracking(t: np.ndarray, x_true: np.ndarray, trajectory, threshold: float = 0.02,
                 window: float = 10.0, step: float = 0.05) -> dict[str, float | int]:
    """Episodes of driving back along the planned path.

    Each sample's along-track position ``s`` is the arclength (m) of the nearest point
    of the planned path among the plan times within ``window`` s of the sample's time
    (so a closed path is not matched across its start). An episode starts when ``s``
    falls more than ``threshold`` m behind the farthest it had reached, and ends when it
    is back within half of that.

    Returns
    -------
    dict
        ``backtracks``: the number of episodes; ``backtrack_m``: the sum of their depths (m).
    """
    grid = np.arange(trajectory.t0, trajectory.tf + 0.5 * step, step)
    ref = trajectory.state_at(grid)[:, :2]
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(ref, axis=0).T))])
    half = int(round(window / step))
    mask = (t >= trajectory.t0 - 1e-9) & (t <= trajectory.tf + 1e-9)
    tt, pos = t[mask], x_true[mask, :2]
    centre = np.clip(np.round((tt - trajectory.t0) / step).astype(np.int64), 0, len(grid) - 1)
    along = arc[_nearest_in_window(np.ascontiguousarray(ref), np.ascontiguousarray(pos), centre, half)]
    loops, depth_sum = _backtrack_episodes(along, float(threshold))
    return {"backtracks": int(loops), "backtrack_m": float(depth_sum)}


@njit
def _backtrack_episodes(along, threshold):  # pragma: no cover - compiled
    """:func:`backtracking`'s episodes of the along-track positions ``along`` (N,): their
    number and the sum of their depths (m); the scan of the Python loop it replaced, its
    ``max`` written out (a later value is taken only if larger)."""
    loops, depth_sum, reached, depth, inside = 0, 0.0, -np.inf, 0.0, False
    for s in along:
        if s > reached:
            reached = s
        behind = reached - s
        if not inside and behind > threshold:
            inside, depth, loops = True, behind, loops + 1
        elif inside:
            if behind > depth:
                depth = behind
            if behind < 0.5 * threshold:
                inside = False
                depth_sum += depth
    if inside:
        depth_sum += depth
    return loops, depth_sum


@warm_up
def _load_kernels() -> None:
    """Load this module's kernels (:func:`flatfloor.core.jit.prepare`) with empty inputs
    of a run's types."""
    empty = np.empty((0, 2))
    _nearest_in_window(empty, empty, np.empty(0, dtype=np.int64), 1)
    _crossing_loops(empty, 1, LOOP_MIN_SIZE)
    _backtrack_episodes(np.empty(0), 0.02)

"""The planner interface: what any planner takes (waypoints) and returns (a plan).

A user's planner plugs in by implementing :class:`Planner`; it need not subclass
anything. It returns a :class:`Plan` whose :attr:`Plan.trajectory` the tracker follows,
with one :class:`SegmentResult` per consecutive pair of waypoints.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from flatfloor.core.errors import ConfigError, InfeasiblePlanError
from flatfloor.core.trajectory import Trajectory
from flatfloor.planning.waypoints import Waypoints

__all__ = ["Planner", "Plan", "SegmentResult", "SegmentFailedError", "ProgressCallback"]

PLAN_FORMAT = "flatfloor.plan"

ProgressCallback = Callable[[int, int, "SegmentResult"], None]
"""``progress(i, n, result)``: called after segment ``i`` (0-based) of ``n`` is solved."""


@dataclass(frozen=True, eq=False)
class SegmentResult:
    """The outcome of planning one segment (kept even when the solver fails).

    Attributes
    ----------
    index : int
        Segment number within the plan (0-based).
    t0 : float, s
        Start time of the segment.
    duration : float, s
    success : bool
        The solver reports a (locally) optimal, feasible solution.
    status : str
        The solver's own status text (IPOPT: ``"Solve_Succeeded"``, ...).
    iterations : int
        Solver iterations.
    cost : float
        Objective at the returned point, e.g. ``sum_k u_k' R u_k`` (units of R times
        N^2).
    solve_time : float, s
        Wall time of the solver call.
    trajectory : Trajectory
        The segment's knots (times from ``t0``); for a failed solve, the last iterate,
        for inspection only.
    max_defect : float
        Largest absolute collocation defect at the returned point (state units).
    """

    index: int
    t0: float
    duration: float
    success: bool
    status: str
    iterations: int
    cost: float
    solve_time: float
    trajectory: Trajectory
    max_defect: float = float("nan")

    def check(self) -> SegmentResult:
        """Return ``self`` if the solve succeeded, else raise :class:`SegmentFailedError`."""
        if not self.success:
            raise SegmentFailedError(self)
        return self

    def summary(self) -> dict[str, Any]:
        """Scalar fields as a JSON-ready mapping (no trajectory)."""
        return {
            "index": self.index,
            "t0": self.t0,
            "duration": self.duration,
            "success": self.success,
            "status": self.status,
            "iterations": self.iterations,
            "cost": self.cost,
            "solve_time": self.solve_time,
            "max_defect": self.max_defect,
        }


class SegmentFailedError(InfeasiblePlanError):
    """The solver did not find a feasible optimum for one segment.

    Attributes
    ----------
    result : SegmentResult
        The failed segment, with the solver's status and last iterate.
    index : int
        ``result.index``.
    completed : list of SegmentResult
        Segments of the same plan solved before this one (empty from ``solve_segment``).
    """

    def __init__(self, result: SegmentResult, completed: list[SegmentResult] | None = None) -> None:
        self.result = result
        self.index = result.index
        self.completed = list(completed or [])
        super().__init__(
            f"segment {result.index} (t = {result.t0:g} .. {result.t0 + result.duration:g} s): the solver "
            f"failed with status {result.status!r} after {result.iterations} iterations (max defect "
            f"{result.max_defect:.3g}); the segment is probably infeasible within the bounds: give it more "
            "time, move its waypoints apart from the floor's edge or lower their velocities"
        )


@dataclass(frozen=True, eq=False)
class Plan:
    """A planned trajectory through all waypoints.

    Attributes
    ----------
    trajectory : Trajectory
        All segments joined (:func:`flatfloor.core.trajectory.concatenate`).
    segments : list of SegmentResult
        One per consecutive pair of waypoints, in order.
    total_cost : float
        Sum of the segment costs.
    solve_time : float, s
        Sum of the segment solve times (checks and set-up excluded).
    waypoints : Waypoints or None
        What was asked for.
    info : dict
        Planner description (name, knots per segment, weights, ...), JSON-ready.
    """

    trajectory: Trajectory
    segments: list[SegmentResult]
    total_cost: float
    solve_time: float
    waypoints: Waypoints | None = None
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def n_segments(self) -> int:
        return len(self.segments)

    @property
    def segment_times(self) -> np.ndarray:
        """Solve time of each segment, shape (n_segments,), s."""
        return np.array([s.solve_time for s in self.segments])

    def to_dict(self) -> dict[str, Any]:
        """The trajectory's mapping plus the plan's statistics (the ``plan.json`` layout):
        ``t``, ``x``, ``u``, ``xdot`` (see :meth:`Trajectory.to_dict`), ``total_cost``,
        ``solve_time``, ``segments`` (one mapping each: index, t0, duration, success,
        status, iterations, cost, solve_time, max_defect), ``planner`` (settings),
        ``waypoints`` (K, 7), ``waypoint_times`` (K,) and ``waypoint_name``."""
        out = self.trajectory.to_dict()
        out.update(self._extra())
        return out

    def _extra(self) -> dict[str, Any]:
        extra: dict[str, Any] = {
            "plan_format": PLAN_FORMAT,
            "total_cost": self.total_cost,
            "solve_time": self.solve_time,
            "segments": [s.summary() for s in self.segments],
            "planner": dict(self.info),
        }
        if self.waypoints is not None:
            # states (K, 7) first, so readers can take columns x, y without knowing the layout
            extra["waypoints"] = self.waypoints.states.tolist()
            extra["waypoint_times"] = self.waypoints.times.tolist()
            extra["waypoint_name"] = self.waypoints.name
        return extra

    def save(self, path: str | Path) -> Path:
        """Write the plan: JSON (``t``, ``x``, ``u``, ``xdot``, ``total_cost``,
        ``segments``, ...) or NPZ by suffix. :meth:`Trajectory.load` reads either."""
        return self.trajectory.save(path, extra=self._extra())

    @classmethod
    def load(cls, path: str | Path) -> Plan:
        """Read a JSON plan written by :meth:`save`. Segment trajectories are cut from
        the joined one by their times."""
        path = Path(path)
        traj = Trajectory.load(path)
        if path.suffix.lower() == ".npz":
            with np.load(path, allow_pickle=False) as z:
                data = json.loads(str(z["meta"]))
        else:
            data = json.loads(path.read_text())
        if data.get("plan_format") != PLAN_FORMAT:
            raise ConfigError(f"plan file {path}: not a plan (no 'plan_format': {PLAN_FORMAT!r}); it may be a bare trajectory")
        segments = []
        for s in data["segments"]:
            segments.append(SegmentResult(trajectory=_cut(traj, s["t0"], s["t0"] + s["duration"]), **s))
        wp = None
        if "waypoints" in data and "waypoint_times" in data:
            name = str(data.get("waypoint_name", "waypoints"))
            wp = Waypoints(np.array(data["waypoint_times"]), np.array(data["waypoints"]), name)
        return cls(traj, segments, float(data["total_cost"]), float(data["solve_time"]), wp, dict(data.get("planner", {})))


def _cut(traj: Trajectory, t0: float, tf: float) -> Trajectory:
    """Knots of ``traj`` between ``t0`` and ``tf``, taking at a break the side that
    belongs to the segment (later knot at its start, earlier knot at its end)."""
    tol = 1e-9 * max(1.0, abs(tf))
    start = int(np.searchsorted(traj.t, t0 - tol, side="left"))
    if start + 1 < traj.n_knots and traj.t[start + 1] == traj.t[start]:
        start += 1
    stop = int(np.searchsorted(traj.t, tf + tol, side="right"))
    if stop - 2 >= 0 and traj.t[stop - 1] == traj.t[stop - 2]:
        stop -= 1
    return traj.slice_knots(start, stop)


@runtime_checkable
class Planner(Protocol):
    """Anything that turns waypoints into a plan.

    ``plan`` must return one :class:`SegmentResult` per consecutive pair of waypoints
    and a trajectory from the first waypoint's time to the last one's, passing through
    every waypoint at its time; it must raise :class:`flatfloor.InfeasiblePlanError`
    (naming the waypoint or segment and the fix) rather than return a plan that
    misses them. It may call ``progress(i, n, result)`` after each segment; it must
    not print.
    """

    def plan(self, waypoints: Waypoints, progress: ProgressCallback | None = None) -> Plan:
        ...

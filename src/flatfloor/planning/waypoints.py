"""Waypoint states with the times at which to reach them, and the paper's sets.

The planner finds one trajectory per consecutive pair of waypoints (a *segment*),
so ``K`` waypoints give ``K - 1`` segments.

The paper's sets (section 4.2, "Results"; FACTS.md):

- :func:`circle`: "a set of 40 states ... on a circle of radius 0.5 m with a constant
  tangential velocity; between each consecutive pair of states the trajectory planner
  finds an optimal trajectory". Here the 40 states are distinct points, 9 degrees
  apart, and the set is closed: a 41st waypoint repeats the first one, one period
  later, so that 40 states give **40 segments** and the platform comes back to where it
  started (the figure in the paper shows a full, closed circle).
- :func:`semicircle`: the first half of the circle, states 0 to 20 of the 40 (21
  waypoints, 20 segments), from the start point to the diametrically opposite one.
- :func:`line`: a straight line between two zero-velocity states, one segment.

Beyond the paper:

- :func:`square`: the sides of a square, each from rest to rest facing the way it goes,
  with a 90 degree turn on the spot at every corner (8 segments): straight moves and
  pure rotations, which exercise force and torque apart.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from flatfloor.core.errors import ConfigError, InfeasiblePlanError
from flatfloor.core.signals import NX, STATE_NAMES, X
from flatfloor.core.yamlio import read_yaml

__all__ = [
    "Waypoints",
    "circle",
    "semicircle",
    "line",
    "square",
    "from_yaml",
    "SCENARIOS",
    "scenario_names",
    "scenario_waypoints",
]

DEFAULT_CIRCLE_CENTRE = (0.5, 2.0)
"""m, world frame: on the default floor the circle then passes the minimum near
(0.5, 1.5) and the steep slope near (0, 2) that the paper names."""

DEFAULT_LINE_START = (0.5, 1.5)
DEFAULT_LINE_END = (1.75, 1.5)
"""m: from the minimum near (0.5, 1.5) to the local maximum near (1.75, 1.5) of the
default floor, so the line crosses the slope between the two landmarks."""


def _frozen(a: Any) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Waypoints:
    """States to pass through, each at a given time.

    Attributes
    ----------
    times : (K,) array, s
        Strictly increasing, ``K >= 2``.
    states : (K, 7) array
        Paper order ``[x, y, theta, xdot, ydot, thetadot, omega_rw]`` (m, m, rad, m/s,
        m/s, rad/s, rad/s), world frame.
    name : str
        Label for logs and run folders.

    Structure is validated here (shapes, finite values, increasing times), raising
    :class:`flatfloor.InfeasiblePlanError`; whether the states fit a floor and a
    platform's limits is the planner's check. Malformed files raise
    :class:`flatfloor.ConfigError`.
    """

    times: np.ndarray
    states: np.ndarray
    name: str = "waypoints"

    def __post_init__(self) -> None:
        times, states = _frozen(self.times), _frozen(self.states)
        where = f"waypoints {self.name!r}"
        if times.ndim != 1 or times.size < 2:
            raise InfeasiblePlanError(
                f"{where}: times must be a 1-D array of at least 2 times (one segment), got shape {times.shape}"
            )
        if states.shape != (times.size, NX):
            raise InfeasiblePlanError(
                f"{where}: states must have shape (K, {NX}) = ({times.size}, {NX}), one row per time, got {states.shape}"
            )
        if not np.all(np.isfinite(times)):
            raise InfeasiblePlanError(f"{where}: times must be finite numbers")
        bad = np.argwhere(~np.isfinite(states))
        if bad.size:
            k, j = bad[0]
            raise InfeasiblePlanError(f"{where}: waypoint {k}: {STATE_NAMES[j]} is not a finite number")
        dt = np.diff(times)
        if np.any(dt <= 0):
            k = int(np.argmax(dt <= 0))
            raise InfeasiblePlanError(
                f"{where}: times must be strictly increasing, but waypoint {k + 1} (t = {times[k + 1]:g} s) "
                f"does not come after waypoint {k} (t = {times[k]:g} s); sort the waypoints or fix their times"
            )
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "states", states)

    # ------------------------------------------------------------------ sizes
    def __len__(self) -> int:
        return int(self.times.size)

    @property
    def n_segments(self) -> int:
        """Number of consecutive pairs, ``K - 1``."""
        return len(self) - 1

    @property
    def t0(self) -> float:
        return float(self.times[0])

    @property
    def tf(self) -> float:
        return float(self.times[-1])

    def segment(self, i: int) -> tuple[np.ndarray, np.ndarray, float, float]:
        """Segment ``i``: ``(x_start (7,), x_end (7,), t_start (s), duration (s))``."""
        if not 0 <= i < self.n_segments:
            raise IndexError(f"segment index {i} out of range; there are {self.n_segments} segments")
        return self.states[i], self.states[i + 1], float(self.times[i]), float(self.times[i + 1] - self.times[i])

    def __repr__(self) -> str:
        return f"Waypoints({self.name!r}, {len(self)} states, {self.n_segments} segments, t = {self.t0:g}..{self.tf:g} s)"

    # ------------------------------------------------------------------ files
    def to_dict(self) -> dict[str, Any]:
        """Mapping in the YAML layout: ``{"name": ..., "waypoints": [{t, x, y, ...}, ...]}``."""
        rows = []
        for t, s in zip(self.times, self.states):
            rows.append({"t": float(t), **{n: float(v) for n, v in zip(STATE_NAMES, s)}})
        return {"name": self.name, "waypoints": rows}

    @classmethod
    def from_dict(cls, data: Any, *, source: str = "dict") -> Waypoints:
        """Build from a mapping with a ``waypoints`` list (see :func:`from_yaml`)."""
        where = f"waypoint file ({source})"
        if isinstance(data, list):
            data = {"waypoints": data}
        if not isinstance(data, dict) or "waypoints" not in data:
            raise ConfigError(f"{where}: expected a mapping with a 'waypoints' list of {{t, x, y, ...}} entries")
        rows = data["waypoints"]
        if not isinstance(rows, list) or len(rows) < 2:
            raise ConfigError(f"{where}: 'waypoints' must be a list of at least 2 entries, each {{t, x, y, ...}}")
        allowed = ("t",) + STATE_NAMES
        times, states = [], []
        for k, row in enumerate(rows):
            rw = f"{where}: waypoints[{k}]"
            if not isinstance(row, dict):
                raise ConfigError(f"{rw}: expected a mapping like {{t: 0.0, x: 1.0, y: 2.0, ...}}, got {row!r}")
            unknown = sorted(set(row) - set(allowed))
            if unknown:
                raise ConfigError(f"{rw}: unknown key(s) {unknown}; allowed: {list(allowed)}")
            for key in ("t", "x", "y"):
                if key not in row:
                    raise ConfigError(f"{rw}: '{key}' is missing (t, x and y are required; the others default to 0)")
            values = []
            for key in allowed:
                v = row.get(key, 0.0)
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise ConfigError(f"{rw}: '{key}' must be a finite number (SI units, radians), got {v!r}")
                values.append(float(v))
            times.append(values[0])
            states.append(values[1:])
        name = str(data.get("name", Path(source).stem if source != "dict" else "waypoints"))
        return cls(np.array(times), np.array(states), name=name)


def from_yaml(path: str | Path) -> Waypoints:
    """Read waypoints from a YAML file.

    The file holds a ``waypoints`` list, in time order, each entry a mapping with
    ``t`` (s) and the state by name (paper order, SI units, radians)::

        waypoints:
          - {t: 0.0, x: 1.0, y: 2.0, theta: 0.0, xdot: 0.0, ydot: 0.0157, thetadot: 0.0, omega_rw: 0.0}
          - {t: 5.0, x: 0.9877, y: 2.0782, ...}

    ``t``, ``x`` and ``y`` are required; ``theta``, the velocities and ``omega_rw``
    default to 0. Other top-level keys (e.g. ``planner:``) are left to their readers.
    """
    path = Path(path)
    data = read_yaml(path, "waypoint")
    return Waypoints.from_dict(data, source=str(path))


# ---------------------------------------------------------------------- the paper's sets
def circle(
    centre: tuple[float, float] = DEFAULT_CIRCLE_CENTRE,
    radius: float = 0.5,
    n_states: int = 40,
    period: float = 200.0,
    heading: Literal["constant", "tangent"] = "constant",
    theta0: float = 0.0,
    start_angle: float = 0.0,
    direction: Literal[1, -1] = 1,
    closed: bool = True,
    t0: float = 0.0,
) -> Waypoints:
    """States on a circle at constant tangential speed (the paper's simulation test).

    State ``k`` sits at polar angle ``phi_k = start_angle + direction * 2 pi k /
    n_states`` about ``centre``, at time ``t0 + k period / n_states``, with velocity
    ``2 pi radius / period`` along the tangent; the wheel is at rest relative to the
    body (``omega_rw = 0``).

    Parameters
    ----------
    centre : (2,) m
        Default (0.5, 2.0) on the default floor (crosses the paper's landmarks).
    radius : m
    n_states : int
        Distinct states on the circle (paper: 40).
    period : s
        Time for one revolution; default 200 s, i.e. 5 s per segment for 40 states.
    heading : {"constant", "tangent"}
        ``"constant"`` (default): ``theta = theta0`` and ``thetadot = 0`` throughout;
        the paper does not ask the platform to turn. ``"tangent"``: the body turns with
        the velocity vector, ``theta = theta0 + (phi - start_angle)`` and ``thetadot =
        direction * 2 pi / period``; theta is not wrapped, so it grows smoothly over
        the revolution.
    theta0 : rad
        Heading at the start.
    start_angle : rad
        Polar angle of the first state (default 0: the point (centre_x + radius,
        centre_y)).
    direction : {1, -1}
        1 counter-clockwise (default), -1 clockwise.
    closed : bool
        True (default): append the first state again at ``t0 + period`` so that there
        are ``n_states`` segments and the circle closes. False: ``n_states - 1``
        segments.
    t0 : s
        Time of the first state.
    """
    if not (isinstance(n_states, int) and n_states >= 2):
        raise ConfigError(f"circle: n_states must be an integer >= 2, got {n_states!r}")
    if not radius > 0:
        raise ConfigError(f"circle: radius must be positive (m), got {radius}")
    if not period > 0:
        raise ConfigError(f"circle: period must be positive (s), got {period}")
    if direction not in (1, -1):
        raise ConfigError(f"circle: direction must be 1 (counter-clockwise) or -1 (clockwise), got {direction!r}")
    if heading not in ("constant", "tangent"):
        raise ConfigError(f"circle: heading must be 'constant' or 'tangent', got {heading!r}")
    n_rows = n_states + 1 if closed else n_states
    k = np.arange(n_rows)
    dphi = direction * 2.0 * math.pi * k / n_states
    phi = start_angle + dphi
    speed = 2.0 * math.pi * radius / period
    states = np.zeros((n_rows, NX))
    states[:, X.x] = centre[0] + radius * np.cos(phi)
    states[:, X.y] = centre[1] + radius * np.sin(phi)
    states[:, X.xdot] = -direction * speed * np.sin(phi)
    states[:, X.ydot] = direction * speed * np.cos(phi)
    if heading == "tangent":
        states[:, X.theta] = theta0 + dphi
        states[:, X.thetadot] = direction * 2.0 * math.pi / period
    else:
        states[:, X.theta] = theta0
    if closed:
        states[-1] = states[0]
        if heading == "tangent":
            states[-1, X.theta] = theta0 + direction * 2.0 * math.pi  # one full turn, not wrapped
    times = t0 + period * k / n_states
    return Waypoints(times, states, name="circle")


def semicircle(
    centre: tuple[float, float] = DEFAULT_CIRCLE_CENTRE,
    radius: float = 0.5,
    n_states: int = 40,
    period: float = 200.0,
    heading: Literal["constant", "tangent"] = "constant",
    theta0: float = 0.0,
    start_angle: float = 0.0,
    direction: Literal[1, -1] = 1,
    t0: float = 0.0,
) -> Waypoints:
    """The first half of :func:`circle` (same arguments): states 0 to ``n_states/2``,
    i.e. 21 waypoints and 20 segments for the default 40 (the paper's hardware test)."""
    if not (isinstance(n_states, int) and n_states >= 2 and n_states % 2 == 0):
        raise ConfigError(f"semicircle: n_states must be an even integer >= 2 (states on the full circle), got {n_states!r}")
    full = circle(centre, radius, n_states, period, heading, theta0, start_angle, direction, closed=False, t0=t0)
    half = n_states // 2 + 1
    return Waypoints(full.times[:half], full.states[:half], name="semicircle")


def line(
    start: tuple[float, float] = DEFAULT_LINE_START,
    end: tuple[float, float] = DEFAULT_LINE_END,
    duration: float = 40.0,
    theta: float = 0.0,
    t0: float = 0.0,
) -> Waypoints:
    """A straight line between two zero-velocity states, one segment (the paper's
    first hardware test).

    Parameters
    ----------
    start, end : (2,) m
        Default (0.5, 1.5) -> (1.75, 1.5): 1.25 m across the slope between the default
        floor's minimum and local maximum.
    duration : s
        Default 40 s (the minimum for a rest-to-rest move of 1.25 m with the ESA
        platform's thrust is about 6 s).
    theta : rad
        Heading at both ends.
    t0 : s
    """
    if not duration > 0:
        raise ConfigError(f"line: duration must be positive (s), got {duration}")
    states = np.zeros((2, NX))
    states[0, [X.x, X.y, X.theta]] = (start[0], start[1], theta)
    states[1, [X.x, X.y, X.theta]] = (end[0], end[1], theta)
    return Waypoints(np.array([t0, t0 + duration]), states, name="line")


def square(
    centre: tuple[float, float] = DEFAULT_CIRCLE_CENTRE,
    side: float = 1.0,
    side_duration: float = 20.0,
    turn_duration: float = 10.0,
    direction: Literal[1, -1] = 1,
    t0: float = 0.0,
) -> Waypoints:
    """The sides of a square with a 90 degree turn on the spot at each corner.

    From the corner ``centre - (side/2, side/2)`` the platform moves along +x facing
    +x (``theta = 0``), stops at the next corner, turns by ``direction * 90`` degrees
    there, and so on; the fourth turn brings it back to the start facing its first way
    one full turn on (theta is not wrapped). Every waypoint is at rest. 4 sides + 4
    turns = 8 segments, ``4 (side_duration + turn_duration)`` seconds.

    Parameters
    ----------
    centre : (2,) m
        Default (0.5, 2.0): the square circumscribes the default circle.
    side : m
    side_duration, turn_duration : s
        Time per side and per turn (default 20 s and 10 s: about twice the minimum for
        the ESA platform's thrusters alone, so the tracker has authority to spare).
    direction : {1, -1}
        1 counter-clockwise (default), -1 clockwise.
    t0 : s
    """
    if not side > 0:
        raise ConfigError(f"square: side must be positive (m), got {side}")
    if not (side_duration > 0 and turn_duration > 0):
        raise ConfigError(f"square: side_duration and turn_duration must be positive (s), got "
                          f"{side_duration}, {turn_duration}")
    if direction not in (1, -1):
        raise ConfigError(f"square: direction must be 1 (counter-clockwise) or -1 (clockwise), got {direction!r}")
    h = side / 2.0
    corners = [(-h, -h), (h, -h), (h, h), (-h, h)]
    if direction == -1:
        corners = [(-h, -h), (-h, h), (h, h), (h, -h)]
    states, times = [], []
    t = t0
    for k in range(4):
        heading = direction * k * math.pi / 2.0
        start, end = corners[k], corners[(k + 1) % 4]
        if k == 0:
            states.append((centre[0] + start[0], centre[1] + start[1], heading))
            times.append(t)
        t += side_duration
        states.append((centre[0] + end[0], centre[1] + end[1], heading))
        times.append(t)
        t += turn_duration
        states.append((centre[0] + end[0], centre[1] + end[1], heading + direction * math.pi / 2.0))
        times.append(t)
    full = np.zeros((len(states), NX))
    full[:, [X.x, X.y, X.theta]] = states
    return Waypoints(np.array(times), full, name="square")


# ---------------------------------------------------------------------- built-in scenarios
SCENARIOS: dict[str, Callable[[], Waypoints]] = {
    "circle": circle,
    "line": line,
    "semicircle": semicircle,
    "square": square,
}
"""Built-in waypoint sets by name, each a builder with its defaults (FACTS.md)."""


def scenario_names() -> tuple[str, ...]:
    """Names of the built-in waypoint sets."""
    return tuple(sorted(SCENARIOS))


def scenario_waypoints(name: str) -> Waypoints:
    """The built-in waypoint set ``name`` ("circle", "line", "semicircle" or
    "square"), with its default parameters."""
    try:
        builder = SCENARIOS[name]
    except KeyError:
        raise ConfigError(
            f"unknown scenario {name!r}; built-in scenarios: {list(scenario_names())}, or pass a YAML file"
        ) from None
    return builder()

"""Minimum-effort segments by Hermite-Simpson direct collocation (the paper's eq. (5)).

For one segment of duration ``T`` from ``x_init`` to ``x_final``, with ``N`` knots
``t_k = k dt``, ``dt = T / (N - 1)``, and ``f_k = f(x_k, u_k, 0)`` the platform's own
dynamics (:attr:`flatfloor.Platform.casadi_dynamics`, no external wrench):

    min_{X, U}  sum_{k=0}^{N-1} w_k u_k' R u_k      (w_k = 1: eq. (5) as printed)
    s.t.        x_0 = x_init,  x_{N-1} = x_final
                x_min <= x_k <= x_max,  u_min <= u_k <= u_max        (knots only)
                x_{k+1} - x_k = dt/6 (f_k + 4 f_{k+1/2} + f_{k+1})    k = 0..N-2
                x_{k+1/2} = (x_k + x_{k+1})/2 + dt/8 (f_k - f_{k+1})
                u_{k+1/2} = (u_k + u_{k+1})/2,  f_{k+1/2} = f(x_{k+1/2}, u_{k+1/2}, 0)

The printed sum weights every knot alike. The end knots of a segment enter only one
interval's Simpson rule, so at the optimum their controls come out about half the
interior ones: the control dips at every waypoint. ``cost_quadrature="trapezoid"``
uses ``w = dt (1/2, 1, ..., 1, 1/2)`` instead, the trapezoidal integral of ``u'Ru``
over the segment (what Drake's ``AddRunningCost`` adds), which has no dip.

Bounds: thrust in ``[0, f_max]`` per thruster (the binary valves relaxed to a
continuous range), wheel torque within ``+-max_torque``, wheel speed within
``+-wheel_speed_margin max_speed`` (70 % of the limit by default, headroom for the
tracker), ``x, y`` inside the floor area (shrunk by ``edge_margin``), ``xdot,
ydot`` within ``+-limits.speed`` and ``thetadot`` within ``+-limits.rate``; ``theta``
is free.

The problem is a :class:`~flatfloor.planning.problem.SegmentProblem` (minimum effort,
fixed ends) and its transcription the shared
:class:`~flatfloor.planning.transcription.HermiteSimpson`, built once per planner with
the duration as its parameter; start and end states enter as bounds on the first and
last knot (IPOPT takes fixed variables out of the problem), so each segment is a
re-solve with new numbers. IPOPT runs with exact
Hessians and MUMPS, warm-started from the previous segment's controls.

Checks before solving
---------------------
A segment is refused (:class:`flatfloor.InfeasiblePlanError`) when a necessary
condition for the *transcribed* problem fails, so a solvable request is never refused:

- a waypoint outside the state bounds;
- a duration shorter than the minimum time of a double integrator, per axis ``x``,
  ``y`` and ``theta``, under the largest acceleration the actuators can give. In any
  frame, ``|world force| = |body force| <= F_max``, the largest norm of the body force
  over the thrust box (found at its vertices). Hermite-Simpson evaluates the
  acceleration at knots and midpoints only, and its update of ``(position, velocity)``
  over one interval is Simpson's rule applied to the continuous one; a short
  calculation shows that any such update is reproduced by a continuous acceleration
  bounded by ``kappa`` times the bound at the nodes, ``kappa = (1 + sqrt 5) / 3 =
  1.0787`` (the largest ratio of Simpson's rule to the exact integral of ``|linear|``
  on an interval). The bound used is therefore ``kappa F_max / m``;
- a change of total angular momentum ``H = I thetadot + I_w omega_rw`` larger than the
  thrusters' torque can give in the time (``Hdot`` is the thrusters' torque alone, and
  Simpson's rule integrates it with weights summing to ``dt``, so this bound is exact).

The paper's planner
-------------------
``design_model="printed"`` plans on the paper's eq. (3) as printed
(:func:`~flatfloor.model.platform.printed_rhs`), as the paper's planner did ("propagated
through the system dynamics as in equation (3)"): its wheel torque turns the heading
``I_b / I_w`` times as hard, and ``omega_rw`` is constant, so the checks change with it:
the heading's acceleration bound includes ``max_torque / I_w``, and instead of the
angular momentum, a segment must keep ``omega_rw`` (refused otherwise). The trajectory
between the knots is interpolated with the same model.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Mapping, Sequence
from typing import Any, Literal

import numpy as np

from flatfloor.core.errors import ConfigError, InfeasiblePlanError
from flatfloor.core.signals import NX, STATE_NAMES, STATE_UNITS, X
from flatfloor.core.trajectory import Trajectory, concatenate
from flatfloor.model.floor import Floor
from flatfloor.model.platform import DESIGN_MODELS, Platform
from flatfloor.planning.problem import SegmentProblem, state_bounds
from flatfloor.planning.protocol import Plan, ProgressCallback, SegmentFailedError, SegmentResult
from flatfloor.planning.transcription import HermiteSimpson
from flatfloor.planning.waypoints import Waypoints

__all__ = ["CollocationPlanner", "KAPPA_HERMITE_SIMPSON", "min_time_double_integrator"]


KAPPA_HERMITE_SIMPSON = (1.0 + math.sqrt(5.0)) / 3.0
"""How much faster than the continuous bound Hermite-Simpson can move (see module)."""

DEFAULT_IPOPT_OPTIONS: dict[str, Any] = {
    "print_level": 0,
    "sb": "yes",
    "linear_solver": "mumps",
    "hessian_approximation": "exact",
    "tol": 1e-10,
    "max_iter": 500,
    "bound_relax_factor": 0.0,  # IPOPT would relax bounds by 1e-8: keep thrust >= 0 exactly
}
"""IPOPT options; ``ipopt_options`` given to the planner update these."""

WARM_START_IPOPT_OPTIONS: dict[str, Any] = {
    "warm_start_init_point": "yes",
    "mu_strategy": "adaptive",
    "mu_init": 1e-5,
    "warm_start_bound_push": 1e-9,
    "warm_start_mult_bound_push": 1e-9,
    "warm_start_slack_bound_push": 1e-9,
}
"""Added for warm-started solves (primal and multipliers from the previous segment).
On the circle this cuts IPOPT from about 12 iterations to 2-5; a warm solve that
fails is retried cold."""


def min_time_double_integrator(dp: float, v0: float, vf: float, a_max: float) -> float:
    """Shortest time to move a double integrator by ``dp`` from speed ``v0`` to ``vf``
    with ``|acceleration| <= a_max`` (no speed limit); bang-bang, one switch.

    Parameters
    ----------
    dp : displacement (m or rad); v0, vf : speeds (per s); a_max : positive bound.

    Returns
    -------
    float, s. Any feasible duration is at least this long.
    """
    best = math.inf
    for sign in (1.0, -1.0):
        # accelerate at sign * a_max to the switching speed vs, then at -sign * a_max
        rhs = sign * a_max * dp + 0.5 * (v0 * v0 + vf * vf)
        if rhs < 0:
            continue
        vs = sign * math.sqrt(rhs)
        t1 = sign * (vs - v0) / a_max
        t2 = sign * (vs - vf) / a_max
        tol = 1e-12 * (1.0 + abs(v0) + abs(vf)) / a_max
        if t1 >= -tol and t2 >= -tol:
            best = min(best, max(t1, 0.0) + max(t2, 0.0))
    return best


class CollocationPlanner:
    """The paper's planner: minimum ``sum_k u_k' R u_k`` per segment, Hermite-Simpson
    collocation, IPOPT through CasADi. Implements :class:`flatfloor.planning.Planner`.

    Parameters
    ----------
    platform : Platform
        Model (its :attr:`~Platform.casadi_dynamics`) and limits.
    floor_area : (x_min, x_max, y_min, y_max), m, optional
        Where the centre of mass may go; default the default floor's
        (``Floor.default().floor_area``, the ESA floor, 4.8 m x 9 m centred on 0).
    knots_per_segment : int
        ``N >= 2`` knots per segment, both ends included (paper-like default 21).
    R : float, (nu,) or (nu, nu) array, optional
        Weights on ``[tau, f_0, ..., f_{n-1}]``: a number times the identity, a
        diagonal, or a symmetric positive semi-definite matrix; default identity.
    cost_quadrature : {"sum", "trapezoid"}
        ``"sum"`` (default): ``sum_k u_k' R u_k``, eq. (5) as printed (N^2).
        ``"trapezoid"``: the trapezoidal integral of ``u' R u`` over the segment
        (N^2 s); see the module docstring.
    edge_margin : float, m
        Keep the centre of mass this far inside ``floor_area`` (e.g. the platform's
        radius, 0.35 m, to keep its footprint on the floor); default 0.
    wheel_speed_margin : float
        Plan the wheel to at most this fraction of its speed limit (in (0, 1]; default
        0.7). The tracker needs headroom above the plan: feedback, the floor's torque and
        the torque of lone thruster pulses all spin the wheel, and the allocator unloads
        it with the thrusters from ``allocator.unload_start`` (0.85) of the limit.
    warm_start : bool
        Start each solve from the previous successful segment's controls and IPOPT
        multipliers (default True; :meth:`plan` starts afresh). Off: every solve is
        cold, and the same segment always gives the same numbers.
    ipopt_options : mapping, optional
        IPOPT options over :data:`DEFAULT_IPOPT_OPTIONS` (e.g. ``{"print_level": 5}``).
    design_model : {"rigid_body", "printed"}
        The model the plan obeys: the platform's rigid-body dynamics (default) or the
        paper's eq. (3) as printed (module docstring, "The paper's planner").

    Notes
    -----
    Building the NLP takes about 0.1 s; keep one planner and call it many times.
    """

    name = "collocation"
    """Registry name (``planner: {name: collocation, ...}``)."""

    def __init__(
        self,
        platform: Platform,
        floor_area: Sequence[float] | None = None,
        knots_per_segment: int = 21,
        R: np.ndarray | Sequence[float] | None = None,
        *,
        cost_quadrature: Literal["sum", "trapezoid"] = "sum",
        edge_margin: float = 0.0,
        wheel_speed_margin: float = 0.7,
        warm_start: bool = True,
        ipopt_options: Mapping[str, Any] | None = None,
        design_model: str = "rigid_body",
    ) -> None:
        if not isinstance(platform, Platform):
            raise ConfigError(f"CollocationPlanner: platform must be a flatfloor.Platform, got {type(platform).__name__}")
        self.platform = platform
        if design_model not in DESIGN_MODELS:
            raise ConfigError(f"planner: design_model must be one of {list(DESIGN_MODELS)} (the rigid-body model, or "
                              f"the paper's eq. (3) as printed), got {design_model!r}")
        self.design_model = design_model
        n = knots_per_segment
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
            raise ConfigError(f"planner: knots_per_segment must be an integer >= 2 (both ends count), got {n!r}")
        self.knots = int(knots_per_segment)
        self.R = _weights(R, platform.nu)
        if cost_quadrature not in ("sum", "trapezoid"):
            raise ConfigError(f"planner: cost_quadrature must be 'sum' (eq. (5)) or 'trapezoid', got {cost_quadrature!r}")
        self.cost_quadrature = cost_quadrature
        self.floor_area = _floor_area(Floor.default().floor_area if floor_area is None else floor_area)
        if not (isinstance(edge_margin, (int, float)) and math.isfinite(edge_margin) and edge_margin >= 0):
            raise ConfigError(f"planner: edge_margin must be a non-negative distance in m, got {edge_margin!r}")
        x0, x1, y0, y1 = self.floor_area
        if 2 * edge_margin >= min(x1 - x0, y1 - y0):
            raise ConfigError(f"planner: edge_margin {edge_margin} m leaves no room on the floor area {self.floor_area}")
        self.edge_margin = float(edge_margin)
        if isinstance(wheel_speed_margin, bool) or not isinstance(wheel_speed_margin, (int, float)) or not (
                0.0 < wheel_speed_margin <= 1.0):
            raise ConfigError(f"planner: wheel_speed_margin must be a fraction of the wheel's speed limit in (0, 1], "
                              f"got {wheel_speed_margin!r}")
        self.wheel_speed_margin = float(wheel_speed_margin)
        self._warm_start = bool(warm_start)
        self.ipopt_options = {**DEFAULT_IPOPT_OPTIONS, **dict(ipopt_options or {})}
        self.x_min, self.x_max = state_bounds(platform, self.floor_area, self.edge_margin,
                                                self.wheel_speed_margin)
        self.u_min, self.u_max = platform.u_min, platform.u_max
        self._a_max, self._alpha_max, self._h_rate = self._authority()
        self.problem = SegmentProblem(platform, self.x_min, self.x_max, self.R, cost_quadrature=cost_quadrature,
                                      design_model=design_model)
        """What each segment optimises (no solver)."""
        self.transcription = HermiteSimpson(self.problem, self.knots)
        """Its Hermite-Simpson NLP, built once."""
        self._cold, self._warm = self._solvers()
        self._last: dict[str, np.ndarray] | None = None

    @classmethod
    def from_config(cls, platform: Platform, config: Mapping[str, Any] | None, **overrides: Any) -> CollocationPlanner:
        """Build from a ``planner:`` mapping (keys ``name``, ``knots_per_segment``,
        ``R``, ``cost_quadrature``, ``floor_area``, ``edge_margin``, ``wheel_speed_margin``, ``warm_start``,
        ``ipopt_options``, ``design_model``); keyword ``overrides`` that are not None win over it."""
        config = dict(config or {})
        allowed = {"name", "knots_per_segment", "R", "cost_quadrature", "floor_area", "edge_margin",
                   "wheel_speed_margin", "warm_start", "ipopt_options", "design_model"}
        unknown = sorted(set(config) - allowed)
        if unknown:
            raise ConfigError(f"planner: unknown key(s) {unknown}; allowed: {sorted(allowed)}")
        kind = config.pop("name", cls.name)
        if kind != cls.name:
            raise ConfigError(f"planner: name {kind!r} is not this planner; use {cls.name!r}")
        config.update({k: v for k, v in overrides.items() if v is not None})
        return cls(platform, **config)

    @property
    def info(self) -> dict[str, Any]:
        """JSON-ready description of the planner's settings."""
        return {
            "name": self.name,
            "knots_per_segment": self.knots,
            "R": self.R.tolist(),
            "cost_quadrature": self.cost_quadrature,
            "floor_area": list(self.floor_area),
            "edge_margin": self.edge_margin,
            "wheel_speed_margin": self.wheel_speed_margin,
            "platform": self.platform.name,
            "design_model": self.design_model,
            "transcription": "Hermite-Simpson, eq. (5)",
            "solver": "ipopt",
        }

    @property
    def warm_start(self) -> bool:
        """Whether solves start from the previous segment's solution (fixed at construction)."""
        return self._warm_start

    def __repr__(self) -> str:
        return (f"CollocationPlanner(knots_per_segment={self.knots}, floor_area={self.floor_area}, "
                f"platform={self.platform.name!r})")

    # ------------------------------------------------------------------ set-up
    def _authority(self) -> tuple[float, float, tuple[float, float]]:
        """Bounds used by the duration checks: linear acceleration (m/s^2, any
        direction), angular acceleration of the body (rad/s^2) and the range of the
        thrusters' torque ``Hdot`` (N m)."""
        p = self.platform
        w = p.wrench_matrix
        fmax = p.thrust
        dirs = w[:2, 1:]
        n = p.n_thrusters
        if n <= 16:
            f_norm = max(float(np.hypot(*(dirs @ (fmax * np.array(v))))) for v in itertools.product((0.0, 1.0), repeat=n))
        else:  # 2^n vertices would be too many; the triangle inequality still bounds the norm
            f_norm = float(np.sum(fmax * np.hypot(*dirs)))
        arms = w[2, 1:]
        m_hi = float(np.sum(np.clip(arms, 0, None) * fmax))
        m_lo = float(np.sum(np.clip(arms, None, 0) * fmax))
        kappa = KAPPA_HERMITE_SIMPSON
        if self.design_model == "printed":  # eq. (3): thrusters over I, the wheel over I_w
            wheel = p.wheel.max_torque / p.wheel.inertia if p.has_wheel else 0.0
            alpha = max(m_hi, -m_lo) / p.inertia + wheel
        else:
            alpha = (max(m_hi, -m_lo) + p.wheel.max_torque) / p.body_inertia
        return kappa * f_norm / p.mass, kappa * alpha, (m_lo, m_hi)

    def _solvers(self):
        """IPOPT on the transcription: cold, and (if warm-starting) warm."""
        def ipopt(name: str, options: Mapping[str, Any]):
            return self.transcription.solver(name, "ipopt", {f"ipopt.{k}": v for k, v in options.items()})

        cold = ipopt("hermite_simpson", self.ipopt_options)
        warm = ipopt("hermite_simpson_warm", {**self.ipopt_options, **WARM_START_IPOPT_OPTIONS}) if self._warm_start else None
        return cold, warm

    def knot_weights(self, duration: Any) -> list:
        """Cost weight ``w_k`` of each knot, length N (numbers, or CasADi expressions of
        a symbolic duration)."""
        return self.problem.knot_weights(self.knots, duration)

    # ------------------------------------------------------------------ checks
    def check_state(self, x: np.ndarray, label: str = "state") -> None:
        """Raise :class:`InfeasiblePlanError` if ``x`` (7,) is outside the bounds."""
        x = np.asarray(x, dtype=float)
        if x.shape != (NX,):
            raise InfeasiblePlanError(f"{label}: must have shape ({NX},) = {list(STATE_NAMES)}, got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise InfeasiblePlanError(f"{label}: contains non-finite values; pass finite numbers")
        for i in range(NX):
            if not self.x_min[i] <= x[i] <= self.x_max[i]:
                name, unit = STATE_NAMES[i], STATE_UNITS[i]
                if i in (X.x, X.y):
                    fix = (f"keep it inside the floor area {self.floor_area} (less edge_margin "
                           f"{self.edge_margin} m), or pass a larger floor_area")
                elif i == X.omega_rw:
                    fix = ("keep the wheel within planner.wheel_speed_margin of reaction_wheel.max_speed "
                           "(the platform file)")
                else:
                    fix = "lower it, or raise limits.speed / limits.rate in the platform file"
                raise InfeasiblePlanError(
                    f"{label}: {name} = {x[i]:.6g} {unit} is outside [{self.x_min[i]:.6g}, {self.x_max[i]:.6g}] {unit}; {fix}"
                )

    def min_duration(self, x0: np.ndarray, xf: np.ndarray) -> float:
        """A lower bound on the duration of any segment from ``x0`` to ``xf`` (s) that
        the transcribed problem can meet (see the module docstring); 0 if none applies,
        ``inf`` if no duration can."""
        x0 = np.asarray(x0, dtype=float)
        xf = np.asarray(xf, dtype=float)
        return max(self._duration_needs(x0, xf).values())

    def _duration_needs(self, x0: np.ndarray, xf: np.ndarray) -> dict[str, float]:
        needs = {}
        for name, pi, vi, a in (("x", X.x, X.xdot, self._a_max), ("y", X.y, X.ydot, self._a_max),
                                ("theta", X.theta, X.thetadot, self._alpha_max)):
            needs[name] = min_time_double_integrator(xf[pi] - x0[pi], x0[vi], xf[vi], a)
        if self.design_model == "printed":  # eq. (3) keeps omega_rw: nothing can change it
            dw = float(xf[X.omega_rw] - x0[X.omega_rw])
            needs["wheel speed"] = 0.0 if abs(dw) <= 1e-12 * max(1.0, abs(x0[X.omega_rw])) else math.inf
            return needs
        dh = float(self.platform.angular_momentum(xf) - self.platform.angular_momentum(x0))
        m_lo, m_hi = self._h_rate
        rate = m_hi if dh > 0 else -m_lo
        tol = 1e-12 * max(1.0, abs(dh))
        if abs(dh) <= tol:
            needs["angular momentum"] = 0.0
        else:
            needs["angular momentum"] = abs(dh) / rate if rate > 0 else math.inf
        return needs

    def check_segment(self, x0: np.ndarray, xf: np.ndarray, duration: float, index: int = 0) -> None:
        """Refuse, before solving, a segment that cannot be met: a state outside the
        bounds, a bad duration, or a duration too short for the actuators.

        Raises
        ------
        InfeasiblePlanError naming the segment (and waypoint) and the fix.
        """
        where = f"segment {index} (waypoint {index} -> {index + 1})"
        self.check_state(x0, f"{where}: start state (waypoint {index})")
        self.check_state(xf, f"{where}: end state (waypoint {index + 1})")
        if isinstance(duration, bool) or not isinstance(duration, (int, float, np.floating)) or not math.isfinite(duration):
            raise InfeasiblePlanError(f"{where}: duration must be a finite number of seconds, got {duration!r}")
        if duration <= 0:
            raise InfeasiblePlanError(f"{where}: duration must be positive, got {duration:g} s; waypoint times must increase")
        x0 = np.asarray(x0, dtype=float)
        xf = np.asarray(xf, dtype=float)
        for what, need in self._duration_needs(x0, xf).items():
            if duration < need * (1 - 1e-9):
                if math.isinf(need) and what == "wheel speed":
                    raise InfeasiblePlanError(
                        f"{where}: the printed model (planner.design_model: printed, the paper's eq. (3)) keeps "
                        "omega_rw constant, but the waypoints ask for a change; give both states the same omega_rw"
                    )
                if math.isinf(need):
                    raise InfeasiblePlanError(
                        f"{where}: the thrusters cannot change the {what} at all, but the waypoints ask for a change; "
                        "make the two states' angular momentum I*thetadot + I_w*omega_rw equal"
                    )
                raise InfeasiblePlanError(
                    f"{where}: {duration:g} s is too short for the thrust available: changing {what} as asked "
                    f"takes at least {need:.4g} s at the actuators' limits; give the segment at least {need:.4g} s "
                    "(move the later waypoints in time) or bring the states closer"
                )

    def check(self, waypoints: Waypoints) -> None:
        """Check every segment of ``waypoints`` before solving any (see :meth:`check_segment`)."""
        if not isinstance(waypoints, Waypoints):
            raise InfeasiblePlanError(f"plan: expected flatfloor.planning.Waypoints, got {type(waypoints).__name__}")
        for i in range(waypoints.n_segments):
            x0, xf, _, duration = waypoints.segment(i)
            self.check_segment(x0, xf, duration, index=i)

    # ------------------------------------------------------------------ solving
    def initial_guess(self, x0: np.ndarray, xf: np.ndarray, duration: float) -> tuple[np.ndarray, np.ndarray]:
        """States (N, 7) and controls (N, nu) to start IPOPT from: the cubic through
        the two states whose slopes are their own velocities (positions, heading) or
        the mean rate of change (velocities, wheel speed); controls from the previous
        segment when warm-starting, else zero."""
        s = np.linspace(0.0, 1.0, self.knots)[:, None]
        slope0 = (xf - x0) / duration
        slope1 = slope0.copy()
        for p, v in ((X.x, X.xdot), (X.y, X.ydot), (X.theta, X.thetadot)):
            slope0[p], slope1[p] = x0[v], xf[v]
        h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
        xg = h00 * x0 + h10 * duration * slope0 + h01 * xf + h11 * duration * slope1
        xg = np.clip(xg, self.x_min, self.x_max)
        if self._last is not None:
            ug = self._last["x"][self.knots * NX:].reshape(self.knots, self.platform.nu)
        else:
            ug = np.zeros((self.knots, self.platform.nu))
        return xg, ug

    def solve_segment(self, x0: np.ndarray, xf: np.ndarray, duration: float, t0: float = 0.0, index: int = 0) -> SegmentResult:
        """Plan one segment from ``x0`` to ``xf`` (each (7,)) in ``duration`` s.

        The segment is checked first (:meth:`check_segment` raises
        :class:`InfeasiblePlanError`). The result is returned whether or not IPOPT
        succeeds: look at ``result.success`` / ``result.status``, or call
        ``result.check()`` to raise :class:`SegmentFailedError` on failure. A failed
        warm-started solve is retried cold; ``iterations`` and ``solve_time`` then
        count both. The trajectory of a failed solve is IPOPT's last iterate (any
        non-finite entries zeroed), for inspection.

        Parameters
        ----------
        x0, xf : (7,) start and end states; duration : s; t0 : s, start time of the
        segment's knots; index : segment number for messages and the result.
        """
        self.check_segment(x0, xf, duration, index)
        x0 = np.asarray(x0, dtype=float)
        xf = np.asarray(xf, dtype=float)
        hs = self.transcription
        lbz, ubz = hs.bounds(x0, xf)
        xg, ug = self.initial_guess(x0, xf, duration)
        z0 = hs.pack(xg, np.clip(ug, self.u_min, self.u_max))
        p = hs.parameters(duration)
        attempts: list[tuple[Any, np.ndarray | None, np.ndarray | None]] = []
        if self._warm is not None and self._last is not None:
            attempts.append((self._warm, self._last["lam_x"], self._last["lam_g"]))
        attempts.append((self._cold, None, None))
        elapsed, iterations = 0.0, 0
        for solver, lam_x0, lam_g0 in attempts:
            sol = hs.solve(solver, z0, p, lbz, ubz, lam_x0, lam_g0)
            elapsed += sol.solve_time
            iterations += sol.iterations
            if sol.success:
                break
        if sol.success and self._warm_start:
            self._last = {"x": sol.z, "lam_x": sol.lam_x, "lam_g": sol.lam_g}
        n = self.knots
        times = t0 + duration * np.linspace(0.0, 1.0, n)
        dynamics = functools.partial(self.platform.dynamics, model=self.design_model)
        traj = Trajectory.from_knots(times, sol.x, sol.u, dynamics)
        return SegmentResult(
            index=index,
            t0=float(t0),
            duration=float(duration),
            success=sol.success,
            status=sol.status,
            iterations=iterations,
            cost=sol.cost,
            solve_time=elapsed,
            trajectory=traj,
            max_defect=sol.max_defect,
        )

    def reset(self) -> None:
        """Forget the warm start (the next solve starts cold)."""
        self._last = None

    def plan(self, waypoints: Waypoints, progress: ProgressCallback | None = None) -> Plan:
        """Plan every segment of ``waypoints``, in order.

        All segments are checked before any is solved. ``progress(i, n, result)`` is
        called after each.

        Raises
        ------
        InfeasiblePlanError
            Before solving, naming the segment and the fix.
        SegmentFailedError (an InfeasiblePlanError)
            When IPOPT fails on a segment; the exception holds that segment's result
            and the ones completed before it.
        """
        self.check(waypoints)
        self.reset()
        results: list[SegmentResult] = []
        n = waypoints.n_segments
        for i in range(n):
            x0, xf, t0, duration = waypoints.segment(i)
            res = self.solve_segment(x0, xf, duration, t0=t0, index=i)
            if not res.success:
                raise SegmentFailedError(res, results)
            results.append(res)
            if progress is not None:
                progress(i, n, res)
        traj = concatenate([r.trajectory for r in results], atol=1e-9)
        return Plan(
            trajectory=traj,
            segments=results,
            total_cost=float(sum(r.cost for r in results)),
            solve_time=float(sum(r.solve_time for r in results)),
            waypoints=waypoints,
            info=self.info,
        )


# ---------------------------------------------------------------------- validation helpers
def _weights(R: Any, nu: int) -> np.ndarray:
    if R is None:
        w: np.ndarray = np.eye(nu)
    else:
        try:
            w = np.array(R, dtype=float)
        except (TypeError, ValueError):
            raise ConfigError(
                f"planner: R must be a number, {nu} numbers (a diagonal) or a {nu}x{nu} matrix, got {R!r}"
            ) from None
        if w.shape == ():
            w = float(w) * np.eye(nu)
        elif w.shape == (nu,):
            w = np.diag(w)
        elif w.shape != (nu, nu):
            raise ConfigError(
                f"planner: R must have {nu} entries, the weights on [tau, f_0..f_{nu - 2}], or be {nu}x{nu}; "
                f"got shape {w.shape}"
            )
    if not np.all(np.isfinite(w)):
        raise ConfigError("planner: R must contain finite numbers")
    if not np.allclose(w, w.T, rtol=0, atol=1e-12 * max(1.0, np.abs(w).max())):
        raise ConfigError("planner: R must be symmetric")
    if np.linalg.eigvalsh(w).min() < -1e-12 * max(1.0, np.abs(w).max()):
        raise ConfigError("planner: R must be positive semi-definite (no negative weights)")
    w.setflags(write=False)
    return w


def _floor_area(area: Any) -> tuple[float, float, float, float]:
    try:
        vals = tuple(float(v) for v in area)
    except (TypeError, ValueError):
        raise ConfigError(f"planner: floor_area must be (x_min, x_max, y_min, y_max) in m, got {area!r}") from None
    if len(vals) != 4 or not all(math.isfinite(v) for v in vals):
        raise ConfigError(f"planner: floor_area must be four finite numbers (x_min, x_max, y_min, y_max) in m, got {area!r}")
    if not (vals[0] < vals[1] and vals[2] < vals[3]):
        raise ConfigError(f"planner: floor_area {vals} must have x_min < x_max and y_min < y_max")
    return vals

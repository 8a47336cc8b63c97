"""The optimal-control problem on one segment, apart from any transcription or solver.

What is optimised (in the spirit of rockit: the problem is data, the transcription is
:mod:`flatfloor.planning.transcription`):

- dynamics ``xdot = f(x, u, w)``: the platform's own (:attr:`Platform.casadi_dynamics`),
  or the paper's printed eq. (3) (``design_model="printed"``, :meth:`Platform.casadi_model`),
  with the external world wrench ``w`` (3,) either zero (the planner) or a known,
  constant input (a controller's estimate of the floor's push);
- a stage cost, integrated by a knot quadrature ``sum_k w_k l(x_k, u_k)``:

  - minimum effort (``Q`` is None, the paper's eq. (5)): ``l = u' R u``;
  - tracking (``Q`` given, a receding-horizon controller):
    ``l = (x - x_ref)' Q (x - x_ref) + (u - u_ref)' R (u - u_ref)``, plus a terminal
    ``(x_N - x_ref,N)' Q_N (x_N - x_ref,N)``;

- box bounds on states (floor area, speeds, rate, wheel speed within a margin of its
  limit) and inputs (thrust in
  ``[0, f_max]``, wheel torque within ``+-max_torque``);
- boundary conditions: the first state always given; the last one given too
  (``fixed_end``, a planned segment) or free (a controller's horizon).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from flatfloor.core.signals import NX, X
from flatfloor.model.platform import Platform

__all__ = ["SegmentProblem", "state_bounds"]

Quadrature = Literal["sum", "trapezoid"]


def state_bounds(platform: Platform, floor_area: tuple[float, float, float, float],
                 edge_margin: float = 0.0, wheel_speed_margin: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """State box (7,), (7,): ``x, y`` inside ``floor_area`` shrunk by ``edge_margin``
    (m), ``xdot, ydot`` within ``+-limits.speed``, ``thetadot`` within ``+-limits.rate``,
    the wheel within ``+-wheel_speed_margin max_speed`` (a planner keeps headroom for
    the tracker: :class:`~flatfloor.planning.collocation.CollocationPlanner`);
    ``theta`` free. Read-only arrays."""
    x0, x1, y0, y1 = floor_area
    m = edge_margin
    lo = np.full(NX, -np.inf)
    hi = np.full(NX, np.inf)
    lo[X.x], hi[X.x] = x0 + m, x1 - m
    lo[X.y], hi[X.y] = y0 + m, y1 - m
    for i, lim in ((X.xdot, platform.limits.speed), (X.ydot, platform.limits.speed), (X.thetadot, platform.limits.rate),
                   (X.omega_rw, wheel_speed_margin * platform.wheel.max_speed)):
        lo[i], hi[i] = -lim, lim
    lo.setflags(write=False)
    hi.setflags(write=False)
    return lo, hi


@dataclass(frozen=True)
class SegmentProblem:
    """One segment's optimal-control problem (see the module docstring); no solver.

    Attributes
    ----------
    platform : Platform
        Its :attr:`~Platform.casadi_dynamics` ``f(x[7], u[nu], w[3])`` and input bounds.
    x_min, x_max : (7,) arrays
        State bounds (:func:`state_bounds`), imposed at the knots.
    R : (nu, nu) array
        Effort weight (symmetric positive semi-definite).
    cost_quadrature : {"sum", "trapezoid"}
        Knot weights ``w_k``: all 1 (eq. (5) as printed), or ``dt (1/2, 1, ..., 1/2)``,
        the trapezoidal integral over the segment (s).
    Q : (7, 7) array or None
        Tracking weight on the state error; None for the minimum-effort problem.
    Q_terminal : (7, 7) array or None
        Weight on the last knot's state error (tracking only); None for none.
    terminal_parameter : bool
        The terminal weight is a parameter of the transcription (given at each
        solve) rather than ``Q_terminal`` (tracking only).
    fixed_end : bool
        The last state is given (a planned segment) rather than free.
    known_wrench : bool
        The external world wrench ``w`` is a parameter of the problem (a constant
        over the segment, N, N, N m) rather than zero.
    design_model : {"rigid_body", "printed"}
        The model the dynamics constraints use (:data:`~flatfloor.model.platform.DESIGN_MODELS`).
    """

    platform: Platform
    x_min: np.ndarray
    x_max: np.ndarray
    R: np.ndarray
    cost_quadrature: Quadrature = "sum"
    Q: np.ndarray | None = None
    Q_terminal: np.ndarray | None = None
    fixed_end: bool = True
    known_wrench: bool = False
    terminal_parameter: bool = False
    design_model: str = "rigid_body"

    @property
    def nx(self) -> int:
        return NX

    @property
    def nu(self) -> int:
        return self.platform.nu

    @property
    def u_min(self) -> np.ndarray:
        return self.platform.u_min

    @property
    def u_max(self) -> np.ndarray:
        return self.platform.u_max

    @property
    def tracking(self) -> bool:
        """Whether the cost tracks a reference (``Q`` given)."""
        return self.Q is not None

    @property
    def dynamics(self):
        """CasADi ``f(x[7], u[nu], w[3]) -> xdot[7]`` of :attr:`design_model`."""
        return self.platform.casadi_model(self.design_model)

    def knot_weights(self, knots: int, duration: Any) -> list:
        """Quadrature weight ``w_k`` of each of ``knots`` knots (numbers, or CasADi
        expressions of a symbolic ``duration``)."""
        if self.cost_quadrature == "sum":
            return [1.0] * knots
        dt = duration / (knots - 1)
        return [0.5 * dt] + [dt] * (knots - 2) + [0.5 * dt]

    def stage_cost(self, x: Any, u: Any, x_ref: Any = None, u_ref: Any = None) -> Any:
        """``l(x, u)`` at one knot (CasADi expressions): ``u'Ru`` or the tracking form."""
        import casadi as ca

        r = ca.DM(self.R)
        if self.Q is None:
            return ca.dot(u, ca.mtimes(r, u))
        dx, du = x - x_ref, u - u_ref
        return ca.dot(dx, ca.mtimes(ca.DM(self.Q), dx)) + ca.dot(du, ca.mtimes(r, du))

    def terminal_cost(self, x: Any, x_ref: Any, weight: Any = None) -> Any:
        """Terminal cost at the last knot: ``weight`` (a symbolic (7, 7) matrix, with
        ``terminal_parameter``), else ``Q_terminal``, else 0."""
        import casadi as ca

        if not self.tracking:
            return 0.0
        if self.terminal_parameter:
            if weight is None:
                raise ValueError("SegmentProblem.terminal_cost: terminal_parameter needs the weight")
        elif self.Q_terminal is None:
            return 0.0
        else:
            weight = ca.DM(self.Q_terminal)
        dx = x - x_ref
        return ca.dot(dx, ca.mtimes(weight, dx))

"""Hermite-Simpson transcription of a :class:`~flatfloor.planning.problem.SegmentProblem`
into one NLP, built once and re-solved with new numbers.

With ``N`` knots ``t_k = k dt``, ``dt = T / (N - 1)``, ``f_k = f(x_k, u_k, w)``:

    min_{X, U}  sum_k w_k l(x_k, u_k) [+ terminal cost]
    s.t.        x_{k+1} - x_k = dt/6 (f_k + 4 f_{k+1/2} + f_{k+1})        k = 0..N-2
                x_{k+1/2} = (x_k + x_{k+1})/2 + dt/8 (f_k - f_{k+1})
                u_{k+1/2} = (u_k + u_{k+1})/2,  f_{k+1/2} = f(x_{k+1/2}, u_{k+1/2}, w)
                x_min <= x_k <= x_max,  u_min <= u_k <= u_max   (knots only)

Decision vector ``z = [x_0, ..., x_{N-1}, u_0, ..., u_{N-1}]`` (states first, knot by
knot). Boundary states enter as bounds on the first (and last) knot, so IPOPT takes
them out as fixed variables. The parameter vector ``p`` holds what may change between
solves without rebuilding: ``[T, x_ref (N*7), u_ref (N*nu), w (3), Q_N (49)]``, the
reference only for a tracking problem, ``w`` only when the problem has a known wrench
and ``Q_N`` only when its terminal weight is a parameter
(:meth:`HermiteSimpson.parameters` packs it).

Besides the NLP, :attr:`HermiteSimpson.local_model` gives the quadratic model an SQP
step solves at a point: the cost's gradient and Hessian, and the defects linearised
and solved for the next knot, ``dx_{k+1} = A_k dx_k + B_k du_k + C_k du_{k+1} + c_k``
(a receding-horizon controller's real-time iteration).

This is the codebase's one copy of the defect equations.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from flatfloor.planning.problem import SegmentProblem

__all__ = ["HermiteSimpson", "TranscriptionSolution"]

SUCCESS_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
"""IPOPT return statuses counted as success."""


@dataclass(frozen=True)
class TranscriptionSolution:
    """One solve of the transcribed NLP; a failed solve keeps its last iterate.

    Attributes
    ----------
    x : (N, 7) knot states; u : (N, nu) knot inputs; z : the raw decision vector.
    cost : objective value; success : converged; status : the solver's return status.
    iterations : solver iterations; solve_time : wall time of the call (s).
    lam_x, lam_g : multipliers of the bounds and the defects (for warm starts).
    max_defect : largest absolute collocation defect at ``z``.
    """

    x: np.ndarray
    u: np.ndarray
    z: np.ndarray
    cost: float
    success: bool
    status: str
    iterations: int
    solve_time: float
    lam_x: np.ndarray
    lam_g: np.ndarray
    max_defect: float


class HermiteSimpson:
    """The NLP of ``problem`` on ``knots`` knots (see the module docstring).

    Parameters
    ----------
    problem : SegmentProblem
    knots : int, ``N >= 2`` (both ends included).
    """

    def __init__(self, problem: SegmentProblem, knots: int) -> None:
        import casadi as ca

        self.problem = problem
        self.knots = n = int(knots)
        nx, nu = problem.nx, problem.nu
        f = problem.dynamics
        xs = ca.SX.sym("X", nx, n)
        us = ca.SX.sym("U", nu, n)
        duration = ca.SX.sym("T")
        params = [duration]
        if problem.tracking:
            x_ref = ca.SX.sym("X_ref", nx, n)
            u_ref = ca.SX.sym("U_ref", nu, n)
            params += [ca.vec(x_ref), ca.vec(u_ref)]
        wrench = ca.SX.sym("w", 3) if problem.known_wrench else ca.SX.zeros(3)
        if problem.known_wrench:
            params.append(wrench)
        terminal = ca.SX.sym("Q_N", nx, nx) if problem.tracking and problem.terminal_parameter else None
        if terminal is not None:
            params.append(ca.vec(terminal))
        dt = duration / (n - 1)
        fk = [f(xs[:, k], us[:, k], wrench) for k in range(n)]
        defects = []
        for k in range(n - 1):
            x_mid = 0.5 * (xs[:, k] + xs[:, k + 1]) + dt / 8 * (fk[k] - fk[k + 1])
            u_mid = 0.5 * (us[:, k] + us[:, k + 1])
            f_mid = f(x_mid, u_mid, wrench)
            defects.append(xs[:, k + 1] - xs[:, k] - dt / 6 * (fk[k] + 4 * f_mid + fk[k + 1]))
        weights = problem.knot_weights(n, duration)
        if problem.tracking:
            cost = sum(weights[k] * problem.stage_cost(xs[:, k], us[:, k], x_ref[:, k], u_ref[:, k]) for k in range(n))
            cost = cost + problem.terminal_cost(xs[:, n - 1], x_ref[:, n - 1], terminal)
        else:
            cost = sum(weights[k] * problem.stage_cost(xs[:, k], us[:, k]) for k in range(n))
        z = ca.veccat(xs, us)
        g = ca.vertcat(*defects) if defects else ca.SX.zeros(0)
        p = ca.vertcat(*params)
        self.nlp = {"x": z, "p": p, "f": cost, "g": g}
        self.n_z = int(z.numel())
        self.n_p = int(p.numel())
        self.defects = ca.Function("hermite_simpson_defects", [z, p], [g], ["z", "p"], ["g"])
        """CasADi ``(z, p) -> defects ((N - 1) * 7)``: zero at any feasible point."""
        self._model_expr = (z, p, cost, g)
        self._local_model: Any = None
        self._lbz = np.concatenate([np.tile(problem.x_min, n), np.tile(problem.u_min, n)])
        self._ubz = np.concatenate([np.tile(problem.x_max, n), np.tile(problem.u_max, n)])

    @property
    def local_model(self):
        """CasADi ``(z, p) -> (grad_f, hess_xx, hess_uu, hess_xu, steps)``, dense, at ``z``:

        - the cost's gradient (n_z,) and Hessian blocks: states (7N, 7N), inputs
          (nu N, nu N), states-inputs (7N, nu N);
        - ``steps`` (7, (N - 1)(7 + 2 nu + 1)): per segment ``k`` the block
          ``[A_k, B_k, C_k, c_k]`` of the defects linearised at ``z`` and solved for the
          next knot, ``dx_{k+1} = A_k dx_k + B_k du_k + C_k du_{k+1} + c_k`` (``c_k``
          undoes the defect at ``z``). The 7 x 7 solves are symbolic, so an evaluation
          needs no linear-algebra call.

        Built on first use."""
        if self._local_model is None:
            import casadi as ca

            z, p, cost, g = self._model_expr
            n, nx, nu = self.knots, self.problem.nx, self.problem.nu
            hess, grad = ca.hessian(cost, z)
            jac = ca.jacobian(g, z)
            steps = []
            for k in range(n - 1):
                rows = slice(nx * k, nx * (k + 1))
                u_k, u_next = n * nx + nu * k, n * nx + nu * (k + 1)
                coupled = ca.horzcat(jac[rows, nx * k:nx * (k + 1)], jac[rows, u_k:u_k + nu],
                                     jac[rows, u_next:u_next + nu], g[rows])
                steps.append(-ca.solve(jac[rows, nx * (k + 1):nx * (k + 2)], coupled))
            nxz = n * nx
            outputs = [grad, hess[:nxz, :nxz], hess[nxz:, nxz:], hess[:nxz, nxz:],
                       ca.horzcat(*steps) if steps else ca.SX(nx, 0)]
            self._local_model = ca.Function("hermite_simpson_local_model", [z, p], [ca.densify(o) for o in outputs],
                                            ["z", "p"], ["grad_f", "hess_xx", "hess_uu", "hess_xu", "steps"])
        return self._local_model

    # ------------------------------------------------------------------ numbers in
    def parameters(self, duration: float, x_ref: np.ndarray | None = None, u_ref: np.ndarray | None = None,
                   wrench: np.ndarray | None = None, terminal_weight: np.ndarray | None = None) -> np.ndarray:
        """The parameter vector ``p``: duration (s), reference knots ``x_ref`` (N, 7) and
        ``u_ref`` (N, nu) for a tracking problem, world wrench (3,) if the problem has one,
        terminal weight (7, 7) if it is a parameter."""
        parts = [np.array([float(duration)])]
        if self.problem.tracking:
            if x_ref is None or u_ref is None:
                raise ValueError("HermiteSimpson.parameters: a tracking problem needs x_ref and u_ref")
            parts += [np.asarray(x_ref, dtype=float).ravel(), np.asarray(u_ref, dtype=float).ravel()]
        if self.problem.known_wrench:
            parts.append(np.zeros(3) if wrench is None else np.asarray(wrench, dtype=float).ravel())
        if self.problem.tracking and self.problem.terminal_parameter:
            if terminal_weight is None:
                raise ValueError("HermiteSimpson.parameters: the terminal weight is a parameter: give terminal_weight")
            parts.append(np.asarray(terminal_weight, dtype=float).ravel(order="F"))  # CasADi's column-major vec
        return np.concatenate(parts)

    def bounds(self, x_init: np.ndarray, x_final: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Decision bounds ``(lbz, ubz)``: the problem's boxes, with the first knot fixed
        at ``x_init`` and, if given, the last at ``x_final``."""
        n, nx = self.knots, self.problem.nx
        lbz, ubz = self._lbz.copy(), self._ubz.copy()
        lbz[:nx] = ubz[:nx] = x_init
        if x_final is not None:
            lbz[(n - 1) * nx:n * nx] = ubz[(n - 1) * nx:n * nx] = x_final
        return lbz, ubz

    def pack(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Decision vector from knot states (N, 7) and inputs (N, nu)."""
        return np.concatenate([np.asarray(x, dtype=float).ravel(), np.asarray(u, dtype=float).ravel()])

    def unpack(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Knot states (N, 7) and inputs (N, nu) from a decision vector."""
        n, nx, nu = self.knots, self.problem.nx, self.problem.nu
        z = np.asarray(z, dtype=float).ravel()
        return z[:n * nx].reshape(n, nx), z[n * nx:].reshape(n, nu)

    # ------------------------------------------------------------------ solving
    def solver(self, name: str, plugin: str = "ipopt", options: Mapping[str, Any] | None = None):
        """A CasADi ``nlpsol`` on this NLP (``options`` are nlpsol options, e.g.
        ``{"ipopt.tol": 1e-10}``); build once, call many times."""
        import casadi as ca

        opts = {"print_time": False, "expand": True, "error_on_fail": False, **dict(options or {})}
        return ca.nlpsol(name, plugin, self.nlp, opts)

    def solve(self, solver, z0: np.ndarray, p: np.ndarray, lbz: np.ndarray, ubz: np.ndarray,
              lam_x0: np.ndarray | None = None, lam_g0: np.ndarray | None = None) -> TranscriptionSolution:
        """One call of ``solver`` (from :meth:`solver`), timed; non-finite entries of a
        failed solve's iterate are zeroed."""
        extra = {}
        if lam_x0 is not None:
            extra["lam_x0"] = lam_x0
        if lam_g0 is not None:
            extra["lam_g0"] = lam_g0
        start = time.perf_counter()
        sol = solver(x0=z0, p=p, lbx=lbz, ubx=ubz, lbg=0.0, ubg=0.0, **extra)
        elapsed = time.perf_counter() - start
        stats = solver.stats()
        status = str(stats.get("return_status", "unknown"))
        success = bool(stats.get("success", False)) and status in SUCCESS_STATUSES
        z = np.asarray(sol["x"]).ravel()
        if not success:
            z = np.nan_to_num(z, nan=0.0, posinf=0.0, neginf=0.0)
        x, u = self.unpack(z)
        g = np.asarray(sol["g"]).ravel()
        return TranscriptionSolution(
            x=x, u=u, z=z, cost=float(sol["f"]), success=success, status=status,
            iterations=int(stats.get("iter_count", 0)), solve_time=elapsed,
            lam_x=np.asarray(sol["lam_x"]).ravel(), lam_g=np.asarray(sol["lam_g"]).ravel(),
            max_defect=float(np.max(np.abs(g))) if g.size else 0.0,
        )

"""Receding-horizon tracking (MPC) on the planner's own Hermite-Simpson transcription.

At every controller tick ``t`` (reference time ``tau``, the clock or, with
``retime``, :class:`~flatfloor.control.retime.ReferenceClock`), solve over the horizon
``[tau, tau + H]`` on ``N`` knots, from the estimated state:

    min  sum_k w_k [(x_k - x_ref,k)' Q (x_k - x_ref,k) + (u_k - u_ref,k)' R (u_k - u_ref,k)]
         + (x_N - x_ref,N)' P (x_N - x_ref,N)
    s.t. Hermite-Simpson defects with the estimated world wrench ``w`` as a known input,
         x_0 = x_hat,  0 <= f_i <= f_max,  |tau_rw| <= max_torque,  state boxes,

with ``w_k`` the trapezoidal weights (s), so ``Q, R`` are per second like a continuous
LQR's, and ``P`` the continuous-time LQR cost-to-go at the plan's start (a terminal
cost that makes the short horizon behave like the infinite one). The problem is a
:class:`~flatfloor.planning.problem.SegmentProblem` with a free end and its NLP the
planner's :class:`~flatfloor.planning.transcription.HermiteSimpson`: one copy of the
transcription. The output is ``u_0``, within the input bounds by construction.

Each solve is warm-started from the previous solution shifted by the elapsed time
(primal and multipliers, IPOPT's warm-start options). A solve that fails or exceeds
``time_budget_s`` is not used: the previous solution, shifted, gives the command
instead (or the clipped plan input if there is none), and :attr:`MPCController.stats`
counts it (``fallbacks``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from flatfloor.control.retime import ReferenceClock
from flatfloor.control.weights import WeightOptions
from flatfloor.core.errors import ConfigError
from flatfloor.core.interfaces import BuildContext
from flatfloor.core.messages import Estimate
from flatfloor.core.options import make_config
from flatfloor.core.signals import NX, X
from flatfloor.model.floor import Floor
from flatfloor.planning.problem import SegmentProblem, state_bounds
from flatfloor.planning.transcription import HermiteSimpson

__all__ = ["MPCConfig", "MPCController", "MPC_IPOPT_OPTIONS", "SOLVERS"]

MPC_IPOPT_OPTIONS: dict = {
    "print_level": 0,
    "sb": "yes",
    "linear_solver": "mumps",
    "hessian_approximation": "exact",
    "tol": 1e-6,
    "acceptable_tol": 1e-4,
    "max_iter": 50,
    "bound_relax_factor": 0.0,
    "warm_start_init_point": "yes",
    "mu_init": 1e-4,
    "warm_start_bound_push": 1e-6,
    "warm_start_mult_bound_push": 1e-6,
    "warm_start_slack_bound_push": 1e-6,
}
"""IPOPT options of the controller's solves (warm-started, looser than the planner's:
the command is re-solved a tick later anyway)."""

SOLVERS = ("ipopt", "sqp")
"""``ipopt`` (default): interior point with :data:`MPC_IPOPT_OPTIONS`; ``sqp``: CasADi's
``sqpmethod`` with exact Hessians and the ``qrqp`` active-set QP. Warm-started, SQP
needs 2.2 QPs a tick against IPOPT's 9.7 iterations, but each QP costs more: 51 ms CPU
against 18 ms median per solve on 11 knots (docs/tuning.md, "Receding-horizon
control"). ``fatrop`` is not offered: it wants ``x_{k+1} = F(x_k, u_k)`` stage by
stage, which implicit Hermite-Simpson defects are not."""


def _nlpsol_options(solver: str, max_iter: int, budget: float) -> tuple[str, dict]:
    if solver == "ipopt":
        ipopt = {**MPC_IPOPT_OPTIONS, "max_iter": max_iter, "max_wall_time": budget}
        return "ipopt", {f"ipopt.{k}": v for k, v in ipopt.items()}
    quiet = {"print_iter": False, "print_header": False, "print_info": False, "error_on_fail": False}
    return "sqpmethod", {"qpsol": "qrqp", "qpsol_options": quiet, "max_iter": max_iter, "tol_pr": 1e-8,
                         "tol_du": 1e-6, "print_iteration": False, "print_header": False, "print_status": False}


@dataclass(frozen=True)
class MPCConfig(WeightOptions):
    """Settings of :class:`MPCController`: the tracking and effort weights of
    :class:`~flatfloor.control.weights.WeightOptions` (per second of horizon; the
    same Bryson defaults as TVLQR), and

    Attributes
    ----------
    rate_hz : float
        Controller rate (Hz): one solve per tick; must divide the plant rate.
    horizon_s : float
        Prediction horizon ``H`` (s).
    knots : int
        Knots ``N`` over the horizon (both ends), ``dt = H / (N - 1)``.
    terminal_cost : bool
        Add the continuous LQR cost-to-go ``P`` at the last knot.
    feedforward : bool
        Penalise the input's deviation from the plan's (True) or the input itself.
    disturbance_feedforward : bool
        Predict with the observer's estimated world wrench (the floor's push).
    time_budget_s : float
        A solve taking longer than this (s) is discarded (IPOPT is also stopped at it).
    solver : {"sqp", "ipopt"}
        NLP method (:data:`SOLVERS`).
    max_iter : int
        Iterations per solve (SQP steps or IPOPT iterations).
    retime : bool
        Index the plan by :class:`~flatfloor.control.retime.ReferenceClock`.
    retime_rate : float
        Its bound on ``|dtau/dt - 1|``.
    edge_margin : float, m
        Keep the predicted centre of mass this far inside the floor area.
    """

    rate_hz: float = 10.0
    horizon_s: float = 2.0
    knots: int = 11
    terminal_cost: bool = True
    feedforward: bool = True
    disturbance_feedforward: bool = False
    time_budget_s: float = 0.05
    solver: str = "ipopt"
    max_iter: int = 30
    retime: bool = False
    retime_rate: float = 1.0
    edge_margin: float = 0.0


class MPCController:
    """Receding-horizon tracking of a :class:`~flatfloor.core.trajectory.Trajectory`
    (see the module docstring). Build with ``MPCController(context, **options)``;
    options are the fields of :class:`MPCConfig`."""

    def __init__(self, context: BuildContext, **options) -> None:
        cfg = self.config = make_config(MPCConfig, options, "controller")
        self.platform = p = context.platform
        self.rate_hz = float(cfg.rate_hz)
        q, r = cfg.weights(p)
        if isinstance(cfg.knots, bool) or not isinstance(cfg.knots, int) or cfg.knots < 2:
            raise ConfigError(f"controller.knots must be an integer >= 2 (both ends of the horizon), got {cfg.knots!r}")
        if not (isinstance(cfg.horizon_s, (int, float)) and cfg.horizon_s > 0 and math.isfinite(cfg.horizon_s)):
            raise ConfigError(f"controller.horizon_s must be a positive number of seconds, got {cfg.horizon_s!r}")
        if not (isinstance(cfg.time_budget_s, (int, float)) and cfg.time_budget_s > 0):
            raise ConfigError(f"controller.time_budget_s must be a positive number of seconds, got {cfg.time_budget_s!r}")
        if cfg.solver not in SOLVERS:
            raise ConfigError(f"controller.solver must be one of {SOLVERS}, got {cfg.solver!r}")
        self._q, self._r = np.diag(q), np.diag(r)
        self.time_budget_s = float(cfg.time_budget_s)
        """Wall time (s) above which a solve is discarded (from the config; may be changed)."""
        floor = context.floor if context.floor is not None else Floor.default()
        if not (isinstance(cfg.edge_margin, (int, float)) and cfg.edge_margin >= 0):
            raise ConfigError(f"controller.edge_margin must be a non-negative distance in m, got {cfg.edge_margin!r}")
        self._x_min, self._x_max = state_bounds(p, floor.floor_area, cfg.edge_margin)
        self.problem: SegmentProblem | None = None
        """The horizon's problem (built by :meth:`reset`, whose plan sets the terminal cost)."""
        self.transcription: HermiteSimpson | None = None
        self._solver = None
        self._trajectory: Any = None
        self._clock: ReferenceClock | None = None
        self._last: dict | None = None
        self._times: list[float] = []
        self._cpu_times: list[float] = []
        self._iterations: list[int] = []
        self.fallbacks = 0
        """Ticks whose command did not come from a fresh, converged, in-budget solve."""
        self.failures = 0
        """Solves that did not converge (a subset of the fallbacks)."""

    # ------------------------------------------------------------------ set-up
    def reset(self, trajectory) -> None:
        """Build the horizon NLP (terminal cost from the plan's start) and forget the
        previous solution."""
        cfg = self.config
        self._trajectory = trajectory
        q_terminal = self._terminal_weight(trajectory) if cfg.terminal_cost else None
        self.problem = SegmentProblem(self.platform, self._x_min, self._x_max, self._r,
                                      cost_quadrature="trapezoid", Q=self._q, Q_terminal=q_terminal,
                                      fixed_end=False, known_wrench=True)
        self.transcription = HermiteSimpson(self.problem, cfg.knots)
        plugin, options = _nlpsol_options(cfg.solver, int(cfg.max_iter), float(cfg.time_budget_s))
        self._solver = self.transcription.solver("mpc_hermite_simpson", plugin, options)
        self._clock = ReferenceClock(trajectory, cfg.retime_rate) if cfg.retime else None
        self._last = None
        self._times, self._cpu_times, self._iterations = [], [], []
        self.fallbacks = self.failures = 0

    def _terminal_weight(self, trajectory) -> np.ndarray:
        x_ref, u_ref = trajectory.sample(trajectory.t0)
        a, b = self.platform.jacobians(x_ref, u_ref)
        try:
            p = scipy.linalg.solve_continuous_are(a, b, self._q, self._r)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise ConfigError(f"controller: no LQR cost-to-go at the plan's start ({exc}); check Q and R, "
                              "or set terminal_cost: false") from exc
        return 0.5 * (p + p.T)

    # ------------------------------------------------------------------ statistics
    @property
    def stats(self) -> dict:
        """Solver statistics since :meth:`reset`: solves, fallbacks, failures, solve wall
        time median / p99 / max (s), its CPU time median / p99 (s: less sensitive to a
        loaded machine), mean iterations. JSON-ready."""
        times = np.asarray(self._times)
        cpu = np.asarray(self._cpu_times)
        return {
            "solves": int(times.size),
            "fallbacks": int(self.fallbacks),
            "failures": int(self.failures),
            "solve_s_median": float(np.median(times)) if times.size else None,
            "solve_s_p99": float(np.percentile(times, 99)) if times.size else None,
            "solve_s_max": float(times.max()) if times.size else None,
            "solve_cpu_s_median": float(np.median(cpu)) if cpu.size else None,
            "solve_cpu_s_p99": float(np.percentile(cpu, 99)) if cpu.size else None,
            "iterations_mean": float(np.mean(self._iterations)) if self._iterations else None,
        }

    @property
    def last_solution(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The last accepted horizon: knot times (N,), states (N, 7), inputs (N, nu); None before one."""
        if self._last is None:
            return None
        return self._last["times"], self._last["x"], self._last["u"]

    @property
    def solve_times(self) -> np.ndarray:
        """Wall time of every solve since :meth:`reset` (s)."""
        return np.asarray(self._times)

    # ------------------------------------------------------------------ online
    def reference_time(self, t: float, estimate: Estimate) -> float:
        """The plan time tracked at clock time ``t`` (the clock itself without retime)."""
        if self._clock is None:
            return float(t)
        return self._clock.update(t, estimate.x)

    def _horizon_reference(self, tau: float, theta: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        traj, cfg = self._trajectory, self.config
        times = tau + np.linspace(0.0, cfg.horizon_s, cfg.knots)
        x_ref, u_ref = traj.sample(np.clip(times, traj.t0, traj.tf))
        after = times > traj.tf
        if np.any(after):  # past the end: hold the final state at rest
            x_ref[after, X.xdot:] = 0.0
            u_ref[after] = 0.0
        # the estimate's heading is continuous: bring the reference within pi of it
        x_ref[:, X.theta] += 2.0 * math.pi * round((theta - x_ref[0, X.theta]) / (2.0 * math.pi))
        if not cfg.feedforward:
            u_ref = np.zeros_like(u_ref)
        return times, x_ref, u_ref

    def _shifted_guess(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Previous solution (states, inputs, multipliers) interpolated at ``times``."""
        last = self._last
        if last is None:
            return None
        t_prev = last["times"]
        s = np.clip(times, t_prev[0], t_prev[-1])
        xs = np.stack([np.interp(s, t_prev, last["x"][:, i]) for i in range(NX)], axis=1)
        us = np.stack([np.interp(s, t_prev, last["u"][:, i]) for i in range(last["u"].shape[1])], axis=1)
        return xs, us, s

    def command(self, t: float, estimate: Estimate) -> np.ndarray:
        if self._trajectory is None or self.transcription is None:
            raise ConfigError("controller: call reset(trajectory) before command()")
        hs, cfg = self.transcription, self.config
        x0 = np.asarray(estimate.x, dtype=float)
        tau = self.reference_time(t, estimate)
        times, x_ref, u_ref = self._horizon_reference(tau, float(x0[X.theta]))
        wrench = np.asarray(estimate.disturbance, dtype=float) if cfg.disturbance_feedforward else np.zeros(3)
        p = hs.parameters(cfg.horizon_s, x_ref, u_ref, wrench)
        lbz, ubz = hs.bounds(x0)
        shifted = self._shifted_guess(times)
        if shifted is None or self._last is None:
            xg, ug = x_ref.copy(), u_ref.copy()
            xg[0] = x0
            lam_x = lam_g = None
        else:
            xg, ug, _ = shifted
            xg = xg.copy()
            xg[0] = x0
            lam_x, lam_g = self._last["lam_x"], self._last["lam_g"]
        z0 = np.clip(hs.pack(xg, np.clip(ug, self.platform.u_min, self.platform.u_max)), lbz, ubz)
        start, cpu = time.perf_counter(), time.process_time()
        sol = hs.solve(self._solver, z0, p, lbz, ubz, lam_x, lam_g)
        elapsed = time.perf_counter() - start
        self._times.append(elapsed)
        self._cpu_times.append(time.process_time() - cpu)
        self._iterations.append(sol.iterations)
        if sol.success and elapsed <= self.time_budget_s:
            self._last = {"times": times, "x": sol.x, "u": sol.u, "lam_x": sol.lam_x, "lam_g": sol.lam_g}
            return np.clip(sol.u[0], self.platform.u_min, self.platform.u_max)  # rounding only
        self.fallbacks += 1
        if not sol.success:
            self.failures += 1
        if shifted is not None:
            return np.clip(shifted[1][0], self.platform.u_min, self.platform.u_max)
        return np.clip(u_ref[0], self.platform.u_min, self.platform.u_max)

"""Receding-horizon tracking (MPC) on the planner's own Hermite-Simpson transcription.

At every controller tick ``t`` (reference time ``tau``, the clock or, with
``retime``, :class:`~flatfloor.control.retime.ReferenceClock`), solve over the horizon
``[tau, tau + H]`` on ``N`` knots, from the estimated state:

    min  sum_k w_k [(x_k - x_ref,k)' Q (x_k - x_ref,k) + (u_k - u_ref,k)' R_v (u_k - u_ref,k)]
         + (x_N - x_ref,N)' P (x_N - x_ref,N)
    s.t. Hermite-Simpson defects with the estimated world wrench ``w`` as a known input,
         x_0 = x_hat,  0 <= f_i <= f_max,  |tau_rw| <= max_torque,  state boxes,

with ``w_k`` the trapezoidal weights (s), so ``Q, R`` are per second like a continuous
LQR's. The problem is a :class:`~flatfloor.planning.problem.SegmentProblem` with a
free end and a terminal weight given at each solve; its NLP is the planner's
:class:`~flatfloor.planning.transcription.HermiteSimpson` (one copy of the
transcription). Three choices make the unconstrained MPC the TVLQR of the same
weights, so that the two agree wherever no bound is active:

- ``P`` is the TVLQR cost-to-go along the plan (the discrete Riccati recursion of
  :mod:`flatfloor.control.tvlqr` on the knot spacing), taken at the horizon's end;
- the input is charged through what it does to the platform, ``v = G u`` (body force,
  body torque and wheel torque): ``R_v = G' (G R^-1 G')^-1 G`` is the least ``u'Ru``
  that gives ``v``, the metric TVLQR's unbounded inputs have (plus ``1 %`` of ``R``,
  which picks the least-effort thrusts among those giving ``v``). With thrust bounds
  ``[0, f_max]`` a pair of opposed thrusters costs what TVLQR's one signed thrust does;
- with ``disturbance_feedforward`` the reference input includes the input that
  cancels the estimated push (as TVLQR adds it), so that holding the plan against the
  push costs nothing.

The output is the continuous input over the next controller period (the mean of the
first-order hold the transcription assumes), within the input bounds; the allocator
and modulator downstream treat it as TVLQR's.

``solver: rti`` (default) is a Gauss-Newton SQP on the transcription's local model
(:attr:`HermiteSimpson.local_model`: the cost's gradient and Hessian, the defects
linearised and solved for the next knot): the states are substituted out forward from
the estimate (condensing) and the QP in the inputs, with the input bounds and the
state boxes, goes to CasADi's ``daqp`` (a dual active-set solver for small dense QPs). It is linearised at the
previous solution shifted by the elapsed time (the warm start), with one QP a tick
(``max_iter = 1``: the real-time iteration, whose iterate converges over the ticks).
``solver: ipopt`` solves the same NLP to convergence with IPOPT (warm-started too;
slow, for comparison). A solve that fails or exceeds ``time_budget_s`` is not used:
the previous solution, shifted, gives the command instead (or the clipped plan input
if there is none), and :attr:`MPCController.stats` counts it (``fallbacks``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np
import scipy.linalg

from flatfloor.control.mpc_kernels import condense, expand_step, feasible
from flatfloor.control.retime import ReferenceClock
from flatfloor.control.tvlqr import discretize_zoh_batch, riccati_backward
from flatfloor.control.weights import WeightOptions
from flatfloor.core.errors import ConfigError
from flatfloor.core.interfaces import BuildContext
from flatfloor.core.messages import Estimate
from flatfloor.core.options import make_config
from flatfloor.core.signals import NX, X
from flatfloor.model.floor import Floor
from flatfloor.planning.problem import SegmentProblem, state_bounds
from flatfloor.planning.transcription import HermiteSimpson

__all__ = ["MPCConfig", "MPCController", "MPC_IPOPT_OPTIONS", "SOLVERS", "input_metric"]

MPC_IPOPT_OPTIONS: dict = {
    "print_level": 0,
    "sb": "yes",
    "linear_solver": "mumps",
    "hessian_approximation": "exact",
    "tol": 1e-6,
    "acceptable_tol": 1e-4,
    "bound_relax_factor": 0.0,
    "warm_start_init_point": "yes",
    "mu_init": 1e-4,
    "warm_start_bound_push": 1e-6,
    "warm_start_mult_bound_push": 1e-6,
    "warm_start_slack_bound_push": 1e-6,
}
"""IPOPT options of ``solver: ipopt`` (warm-started, looser than the planner's)."""

SOLVERS = ("rti", "ipopt")
"""``rti``: Gauss-Newton SQP, condensed QPs on ``daqp``, ``max_iter`` QPs a tick
(default 1); ``ipopt``: the NLP to convergence (default ``max_iter`` 30)."""

DEFAULT_MAX_ITER = {"rti": 1, "ipopt": 30}
"""``max_iter`` when the config leaves it out: SQP steps (QPs) or IPOPT iterations a tick."""

THRUST_SPLIT_WEIGHT = 0.01
"""Share of ``R`` in the input metric (:func:`input_metric`) that picks the thrusts
among those giving the same body wrench."""

QP_OPTIONS: dict = {"error_on_fail": False, "print_problem": False, "daqp": {"primal_tol": 1e-9}}
"""CasADi ``conic`` options of the condensed QPs (daqp's default primal tolerance
leaves thrusts 1e-4 N below zero)."""

FEASIBILITY_TOL = 1e-6
"""Largest bound violation (N, N m, m, m/s, ...) of a QP answer taken as a solution."""


def input_metric(platform, r: np.ndarray, split_weight: float = THRUST_SPLIT_WEIGHT) -> np.ndarray:
    """Input weight (nu, nu) charging ``u`` by what it does: ``v = G u``, ``G`` the body
    wrench rows and the wheel torque; ``G' (G R^-1 G')^-1 G`` is the least ``u' R u``
    giving ``v`` (TVLQR's metric), and ``split_weight R`` picks the least-effort ``u``
    among those; scaled by ``1 / (1 + split_weight)`` so that the least cost of ``v``
    is TVLQR's exactly."""
    r = np.asarray(r, dtype=float)
    g = np.vstack([platform.wrench_matrix, np.eye(platform.nu)[:1]])
    r_inv = np.linalg.inv(r)
    metric = g.T @ np.linalg.solve(g @ r_inv @ g.T, g) + split_weight * r
    return 0.5 * (metric + metric.T) / (1.0 + split_weight)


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
        Add the TVLQR cost-to-go at the last knot.
    feedforward : bool
        Penalise the input's deviation from the plan's (True) or the input itself.
    disturbance_feedforward : bool
        Predict with the observer's estimated world wrench (the floor's push), and
        count the input that cancels it as free.
    time_budget_s : float, optional
        A solve taking longer than this (s of wall time) is discarded (IPOPT is also
        stopped at it); default one controller period (a later answer is stale).
    solver : {"rti", "ipopt"}
        NLP method (:data:`SOLVERS`).
    max_iter : int, optional
        SQP steps (``rti``) or IPOPT iterations a tick; default
        :data:`DEFAULT_MAX_ITER` of the solver.
    warm_start : bool
        Start from the previous solution shifted (True) or from the plan.
    retime : bool
        Index the plan by :class:`~flatfloor.control.retime.ReferenceClock`.
    retime_rate : float
        Its bound on ``|dtau/dt - 1|``.
    edge_margin : float, m
        Keep the predicted centre of mass this far inside the floor area.
    """

    rate_hz: float = 10.0
    horizon_s: float = 0.6
    knots: int = 4
    terminal_cost: bool = True
    feedforward: bool = True
    disturbance_feedforward: bool = False
    time_budget_s: float | None = None
    solver: str = "rti"
    max_iter: int | None = None
    warm_start: bool = True
    retime: bool = False
    retime_rate: float = 1.0
    edge_margin: float = 0.0


def _is_int(value: Any, least: int) -> bool:
    return not isinstance(value, bool) and isinstance(value, int) and value >= least


class _Buffered:
    """A CasADi Function evaluated on numpy arrays it owns (``inputs``, ``outputs``:
    the dense nonzeros, column-major), without CasADi's conversion of every argument
    (which costs more than a small function's evaluation)."""

    def __init__(self, function) -> None:
        self.function = function
        self._buffer, self._evaluate = function.buffer()
        self.inputs = {name: np.zeros(function.nnz_in(i)) for i, name in enumerate(function.name_in())}
        self.outputs = {name: np.zeros(function.nnz_out(i)) for i, name in enumerate(function.name_out())}
        for i, name in enumerate(function.name_in()):
            self._buffer.set_arg(i, self.inputs[name].data)
        for i, name in enumerate(function.name_out()):
            self._buffer.set_res(i, self.outputs[name].data)

    def __call__(self, **values: np.ndarray) -> dict[str, np.ndarray]:
        for name, value in values.items():
            self.inputs[name][:] = value
        self._evaluate()
        return self.outputs


class MPCController:
    """Receding-horizon tracking of a :class:`~flatfloor.core.trajectory.Trajectory`
    (see the module docstring). Build with ``MPCController(context, **options)``;
    options are the fields of :class:`MPCConfig`."""

    def __init__(self, context: BuildContext, **options) -> None:
        cfg = self.config = make_config(MPCConfig, options, "controller")
        self.platform = p = context.platform
        if isinstance(cfg.rate_hz, bool) or not (isinstance(cfg.rate_hz, (int, float)) and cfg.rate_hz > 0):
            raise ConfigError(f"controller.rate_hz must be a positive number (Hz), got {cfg.rate_hz!r}")
        self.rate_hz = float(cfg.rate_hz)
        q, r = cfg.weights(p)
        if not _is_int(cfg.knots, 2):
            raise ConfigError(f"controller.knots must be an integer >= 2 (both ends of the horizon), got {cfg.knots!r}")
        if not (isinstance(cfg.horizon_s, (int, float)) and cfg.horizon_s > 0 and math.isfinite(cfg.horizon_s)):
            raise ConfigError(f"controller.horizon_s must be a positive number of seconds, got {cfg.horizon_s!r}")
        budget = 1.0 / self.rate_hz if cfg.time_budget_s is None else cfg.time_budget_s
        if isinstance(budget, bool) or not (isinstance(budget, (int, float)) and budget > 0):
            raise ConfigError(f"controller.time_budget_s must be a positive number of seconds, got {cfg.time_budget_s!r}")
        if cfg.solver not in SOLVERS:
            raise ConfigError(f"controller.solver must be one of {SOLVERS}, got {cfg.solver!r}")
        max_iter = DEFAULT_MAX_ITER[cfg.solver] if cfg.max_iter is None else cfg.max_iter
        if not _is_int(max_iter, 1):
            raise ConfigError(f"controller.max_iter must be an integer >= 1 (iterations a tick), got {cfg.max_iter!r}")
        if not (isinstance(cfg.edge_margin, (int, float)) and cfg.edge_margin >= 0):
            raise ConfigError(f"controller.edge_margin must be a non-negative distance in m, got {cfg.edge_margin!r}")
        self.max_iter = int(max_iter)
        self._u_min, self._u_max = p.u_min, p.u_max
        self._knot_offsets = np.linspace(0.0, cfg.horizon_s, cfg.knots)
        self._q, self._r = np.diag(q), np.diag(r)
        self._r_metric = input_metric(p, self._r)
        # Weighted least-norm input for a wanted body wrench (what TVLQR adds to cancel a push).
        w = p.wrench_matrix
        r_inv = np.diag(1.0 / r)
        self._wrench_to_input = r_inv @ w.T @ np.linalg.inv(w @ r_inv @ w.T)
        # Without a wheel, omega_rw and tau leave the Riccati problem (as in TVLQR).
        self._states = np.arange(NX) if p.has_wheel else np.arange(NX - 1)
        self._inputs = np.arange(p.nu) if p.has_wheel else np.arange(1, p.nu)
        self.time_budget_s = float(budget)
        """Wall time (s) above which a solve is discarded (from the config; may be changed)."""
        floor = context.floor if context.floor is not None else Floor.default()
        self._x_min, self._x_max = state_bounds(p, floor.floor_area, cfg.edge_margin)
        self.problem = SegmentProblem(p, self._x_min, self._x_max, self._r_metric, cost_quadrature="trapezoid",
                                      Q=self._q, fixed_end=False, known_wrench=True,
                                      terminal_parameter=True)
        """The horizon's problem (its terminal weight is given at each solve)."""
        self.transcription = HermiteSimpson(self.problem, cfg.knots)
        self._solver: Any = None
        self._qp: Any = None
        self._model: Any = None
        self._trajectory: Any = None
        self._clock: ReferenceClock | None = None
        self._grid: tuple[float, np.ndarray, np.ndarray] | None = None
        self._costs = np.zeros((1, NX, NX))
        self._cost_dt = 1.0
        self._last: dict | None = None
        self._times: list[float] = []
        self._cpu_times: list[float] = []
        self._iterations: list[int] = []
        self.fallbacks = 0
        """Ticks whose command did not come from a fresh, in-budget solve."""
        self.failures = 0
        """Solves that failed (a subset of the fallbacks)."""
        self.relaxed = 0
        """QPs whose state boxes could not be met from the estimate and were dropped."""

    # ------------------------------------------------------------------ set-up
    def reset(self, trajectory) -> None:
        """Compute the cost-to-go along the plan, build the solver (once) and forget
        the previous solution."""
        cfg = self.config
        self._trajectory = trajectory
        if cfg.terminal_cost:
            self._cost_to_go(trajectory)
        else:
            self._costs, self._cost_dt = np.zeros((1, NX, NX)), 1.0
        if self._solver is None and self._qp is None:
            self._build_solvers()
        self._clock = ReferenceClock(trajectory, cfg.retime_rate) if cfg.retime else None
        self._grid = None if cfg.retime else self._sample_grid(trajectory)
        self._last = None
        self._times, self._cpu_times, self._iterations = [], [], []
        self.fallbacks = self.failures = self.relaxed = 0

    def _cost_to_go(self, trajectory) -> None:
        """TVLQR's Riccati cost-to-go on the knot spacing along the plan (per-step
        weights ``Q dt``, ``R dt``: the trapezoidal sum's), from the DARE at its end."""
        dt = self.config.horizon_s / (self.config.knots - 1)
        steps = max(int(math.ceil(trajectory.duration / dt - 1e-9)), 1)
        times = np.minimum(trajectory.t0 + dt * np.arange(steps + 1), trajectory.tf)
        x_ref, u_ref = trajectory.sample(times)
        xs, us = self._states, self._inputs
        a, b = self.platform.jacobians_along(x_ref, u_ref)
        a_d, b_d = discretize_zoh_batch(a[:, xs][:, :, xs], b[:, xs][:, :, us], dt)
        q = self._q[np.ix_(xs, xs)] * dt
        r = self._r[np.ix_(us, us)] * dt
        try:
            p_final = scipy.linalg.solve_discrete_are(a_d[-1], b_d[-1], q, r)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise ConfigError(f"controller: no LQR cost-to-go at the end of the plan ({exc}); check Q and R, "
                              "or set terminal_cost: false") from exc
        costs = np.empty((steps + 1, len(xs), len(xs)))
        riccati_backward(a_d[:-1], b_d[:-1], q, r, 0.5 * (p_final + p_final.T), costs=costs)
        self._costs = np.zeros((steps + 1, NX, NX))
        self._costs[np.ix_(np.arange(steps + 1), xs, xs)] = costs
        self._cost_dt = dt

    def _build_solvers(self) -> None:
        cfg, hs = self.config, self.transcription
        if cfg.solver == "ipopt":
            ipopt = {**MPC_IPOPT_OPTIONS, "max_iter": self.max_iter, "max_wall_time": self.time_budget_s}
            self._solver = hs.solver("mpc_hermite_simpson", "ipopt", {f"ipopt.{k}": v for k, v in ipopt.items()})
            return
        import casadi as ca

        n, n_u = hs.knots, hs.knots * self.platform.nu
        # the state boxes of knots 1..N-1 (x_0 is the estimate), as rows of the QP; not a
        # state pinned to one value (a platform without a wheel: omega_rw, which no input moves)
        finite = (np.isfinite(self._x_min) | np.isfinite(self._x_max)) & (self._x_max > self._x_min)
        self._box_rows = np.array([k * NX + i for k in range(1, n) for i in range(NX) if finite[i]], dtype=int)
        sparsity = {"h": ca.Sparsity.dense(n_u, n_u), "a": ca.Sparsity.dense(self._box_rows.size, n_u)}
        self._qp = _Buffered(ca.conic("mpc_qp", "daqp", sparsity, QP_OPTIONS))
        self._model = _Buffered(hs.local_model)
        self._lift = np.zeros((n * NX, n_u))  # dx = lift @ du + offset
        self._offset = np.zeros(n * NX)
        # compile (or load) the kernels now, not in the first tick's time budget
        zero = np.zeros(hs.n_z)
        self._qp_step(zero, np.zeros(hs.n_p), zero - 1.0, zero + 1.0)
        self.relaxed = 0

    # ------------------------------------------------------------------ statistics
    @property
    def stats(self) -> dict:
        """Solver statistics since :meth:`reset`: solves, fallbacks, failures, QPs with
        the state boxes dropped, solve wall time median / p99 / max (s), its CPU time
        median / p99 (s: less sensitive to a loaded machine), mean iterations. JSON-ready."""
        times = np.asarray(self._times)
        cpu = np.asarray(self._cpu_times)
        return {
            "solver": self.config.solver,
            "solves": int(times.size),
            "fallbacks": int(self.fallbacks),
            "failures": int(self.failures),
            "state_boxes_dropped": int(self.relaxed),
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
    def iterations(self) -> np.ndarray:
        """Iterations (QPs, or IPOPT iterations) of every solve since :meth:`reset`."""
        return np.asarray(self._iterations, dtype=int)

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

    def terminal_weight(self, tau_end: float) -> np.ndarray:
        """The cost-to-go (7, 7) at plan time ``tau_end`` (interpolated on its grid; the
        end's past the plan)."""
        costs = self._costs
        s = (tau_end - self._trajectory.t0) / self._cost_dt
        if s >= len(costs) - 1:
            return costs[-1]
        if s <= 0.0:
            return costs[0]
        k = int(s)
        a = s - k
        return (1.0 - a) * costs[k] + a * costs[k + 1]

    def _horizon_reference(self, tau: float, estimate: Estimate) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        traj, cfg = self._trajectory, self.config
        times = tau + self._knot_offsets
        x_ref, u_ref = self._plan_at(np.minimum(np.maximum(times, traj.t0), traj.tf))
        if times[-1] > traj.tf:  # past the end: hold the final state at rest
            after = times > traj.tf
            x_ref[after, X.xdot:] = 0.0
            u_ref[after] = 0.0
        # the estimate's heading is continuous: bring the reference within pi of it
        theta = float(estimate.x[X.theta])
        turns = round((theta - float(x_ref[0, X.theta])) / (2.0 * math.pi))
        if turns:
            x_ref[:, X.theta] += 2.0 * math.pi * turns
        if not cfg.feedforward:
            u_ref = np.zeros_like(u_ref)
        if cfg.disturbance_feedforward:  # the input that cancels the push, in each knot's body frame
            d = estimate.disturbance
            fx, fy, mz = float(d[0]), float(d[1]), float(d[2])
            body = np.empty((times.size, 3))  # a few knots: scalar math beats numpy's dispatch
            for k, heading in enumerate(x_ref[:, X.theta].tolist()):
                c, s = math.cos(heading), math.sin(heading)
                body[k, 0] = -(c * fx + s * fy)
                body[k, 1] = -(-s * fx + c * fy)
                body[k, 2] = -mz
            u_ref = u_ref + body @ self._wrench_to_input.T
        return times, x_ref, u_ref

    def _plan_at(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``trajectory.sample(times)``, read from the samples cached at :meth:`reset`
        when every time is on their grid (the controller ticks and knot offsets, without
        retime: the same numbers, fewer operations)."""
        grid = self._grid
        if grid is not None:
            pos = (times - self._trajectory.t0) / grid[0]
            k = np.rint(pos)
            if np.all(np.abs(pos - k) < 1e-6):
                index = k.astype(int)
                return grid[1][index], grid[2][index]
        return self._trajectory.sample(times)

    def _sample_grid(self, trajectory) -> tuple[float, np.ndarray, np.ndarray] | None:
        """The plan sampled every ``g`` seconds, ``g`` the largest step dividing both the
        controller period and the knot spacing (None if that grid would be too fine)."""
        period = Fraction(1.0 / self.rate_hz).limit_denominator(10**6)
        spacing = Fraction(self.config.horizon_s / (self.config.knots - 1)).limit_denominator(10**6)
        step = Fraction(math.gcd(period.numerator * spacing.denominator, spacing.numerator * period.denominator),
                        period.denominator * spacing.denominator)
        if not (math.isclose(float(period), 1.0 / self.rate_hz, rel_tol=1e-12)
                and math.isclose(float(spacing), self.config.horizon_s / (self.config.knots - 1), rel_tol=1e-12)):
            return None
        count = int(math.floor(trajectory.duration / float(step) + 1e-9)) + 1
        if count > 2_000_000:
            return None
        times = np.minimum(trajectory.t0 + float(step) * np.arange(count), trajectory.tf)
        x, u = trajectory.sample(times)
        return float(step), x, u

    def _shifted_guess(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Previous solution (states, inputs) linearly interpolated at ``times`` (held
        past its end)."""
        last = self._last
        if last is None or not self.config.warm_start:
            return None
        t_prev = last["times"]
        n = t_prev.size
        pos = (np.clip(times, t_prev[0], t_prev[-1]) - t_prev[0]) / (t_prev[-1] - t_prev[0]) * (n - 1)
        i = np.minimum(pos.astype(int), n - 2)
        w = (pos - i)[:, None]
        xs = (1.0 - w) * last["x"][i] + w * last["x"][i + 1]
        us = (1.0 - w) * last["u"][i] + w * last["u"][i + 1]
        return xs, us

    def _period_input(self, u: np.ndarray) -> np.ndarray:
        """Mean over the next controller period of the first-order hold through the knot
        inputs ``u`` (N, nu): the constant input with the same impulse."""
        dt = self.config.horizon_s / (self.config.knots - 1)
        span = min(1.0 / self.rate_hz, self.config.horizon_s)
        full = int(span / dt + 1e-9)
        total = sum(0.5 * dt * (u[k] + u[k + 1]) for k in range(full))
        rest = span - full * dt
        if rest > 1e-12:
            end = u[full] + (rest / dt) * (u[full + 1] - u[full])
            total = total + 0.5 * rest * (u[full] + end)
        mean = total / span
        return np.clip(mean, self._u_min, self._u_max)

    def command(self, t: float, estimate: Estimate) -> np.ndarray:
        if self._trajectory is None:
            raise ConfigError("controller: call reset(trajectory) before command()")
        hs, cfg = self.transcription, self.config
        x0 = np.asarray(estimate.x, dtype=float)
        tau = self.reference_time(t, estimate)
        times, x_ref, u_ref = self._horizon_reference(tau, estimate)
        wrench = np.asarray(estimate.disturbance, dtype=float) if cfg.disturbance_feedforward else np.zeros(3)
        p = hs.parameters(cfg.horizon_s, x_ref, u_ref, wrench, self.terminal_weight(times[-1]))
        lbz, ubz = hs.bounds(x0)
        shifted = self._shifted_guess(times)
        xg, ug = (x_ref.copy(), u_ref) if shifted is None else (shifted[0].copy(), shifted[1])
        xg[0] = x0
        z0 = np.clip(hs.pack(xg, np.clip(ug, self._u_min, self._u_max)), lbz, ubz)
        start, cpu = time.perf_counter(), time.process_time()
        if cfg.solver == "rti":
            z, ok, iterations = self._sqp(z0, p, lbz, ubz)
        else:
            z, ok, iterations = self._ipopt(z0, p, lbz, ubz)
        elapsed = time.perf_counter() - start
        self._times.append(elapsed)
        self._cpu_times.append(time.process_time() - cpu)
        self._iterations.append(iterations)
        if ok and elapsed <= self.time_budget_s:
            x, u = hs.unpack(z)
            self._last = {**(self._last or {}), "times": times, "x": x, "u": u}
            return self._period_input(u)
        self.fallbacks += 1
        if not ok:
            self.failures += 1
        if shifted is not None:
            return self._period_input(shifted[1])
        return np.clip(u_ref[0], self._u_min, self._u_max)

    # ------------------------------------------------------------------ solvers
    def _ipopt(self, z0, p, lbz, ubz) -> tuple[np.ndarray, bool, int]:
        last = self._last if self.config.warm_start else None
        lam_x = last.get("lam_x") if last else None
        lam_g = last.get("lam_g") if last else None
        sol = self.transcription.solve(self._solver, z0, p, lbz, ubz, lam_x, lam_g)
        if sol.success:
            self._last = {**(self._last or {}), "lam_x": sol.lam_x, "lam_g": sol.lam_g}
        return sol.z, sol.success, sol.iterations

    def _sqp(self, z, p, lbz, ubz, tol: float = 1e-6) -> tuple[np.ndarray, bool, int]:
        """Gauss-Newton SQP from ``z``: up to ``max_iter`` condensed QPs; stops when a
        step changes no entry of ``z`` by more than ``tol``."""
        for iteration in range(1, self.max_iter + 1):
            step = self._qp_step(z, p, lbz, ubz)
            if step is None:
                return z, False, iteration
            z = z + step
            if np.max(np.abs(step)) <= tol:
                break
        return z, True, iteration

    def _qp_step(self, z, p, lbz, ubz) -> np.ndarray | None:
        """One Gauss-Newton SQP step ``dz`` at ``z``; None if its QP fails.

        The transcription's local model gives each knot's state from the one before
        and the inputs, linearised: substituted forward from the fixed ``x_0``, the
        states are ``dx = L du + l`` (condensing). The QP in ``du`` has the cost's
        Hessian and gradient through ``L``, the input bounds and the state boxes as
        rows; if the boxes cannot be met from here, it is solved without them
        (counted in ``relaxed``). Condensing and the checks are compiled
        (:mod:`flatfloor.control.mpc_kernels`), from the model's output buffers into
        the QP's input buffers."""
        n, nu = self.transcription.knots, self.platform.nu
        model = self._model(z=z, p=p)
        qp = self._qp.inputs
        condense(model["steps"], model["grad_f"], model["hess_xx"], model["hess_uu"], model["hess_xu"], z, lbz, ubz,
                 self._box_rows, n, NX, nu, self._lift, self._offset, qp["h"], qp["g"], qp["a"], qp["lba"], qp["uba"],
                 qp["lbx"], qp["ubx"])
        du = self._qp()["x"]
        tol = FEASIBILITY_TOL
        if not feasible(du, qp["a"], qp["lba"], qp["uba"], qp["lbx"], qp["ubx"], True, tol):
            # the state boxes cannot be met from here: drop them
            self.relaxed += 1
            du = self._qp(lba=-np.inf, uba=np.inf)["x"]
            if not feasible(du, qp["a"], qp["lba"], qp["uba"], qp["lbx"], qp["ubx"], False, tol):
                return None
        step = np.empty(z.size)
        expand_step(self._lift, self._offset, du, step)
        return step

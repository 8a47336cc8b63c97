"""Time-varying LQR along a planned trajectory (the paper's tracker, after Tedrake's
Underactuated Robotics), in discrete time at the controller rate.

Offline, on the controller's grid ``t_k = t0 + k T``:

1. linearise the design model at the plan, ``A_k, B_k = df/dx, df/du``
   (:meth:`flatfloor.Platform.jacobians_along`): the platform's rigid-body dynamics
   (``design_model: rigid_body``, the default), or the paper's eq. (3) as printed
   (``design_model: printed``, :func:`flatfloor.model.platform.printed_rhs`), to
   reproduce the paper's controller, which was designed on it;
2. discretise with a zero-order hold, ``[A_d B_d; 0 I] = expm([A B; 0 0] T)``;
3. run the Riccati recursion backwards from the infinite-horizon solution at the end
   of the plan, giving gains ``K_k``.

The weights come from the accuracy wanted (Bryson's rule, :mod:`flatfloor.control.weights`:
``*_tolerance`` options, scaled to the platform's thrust and wheel), unless ``Q`` and
``R`` are both given explicitly (one alone is refused: the two only mean something
against each other). A platform without a reaction wheel drops ``omega_rw`` and
``tau`` from the Riccati problem (their gains are zero); the printed model drops
``omega_rw`` (its eq. (3) row is zero, so the model cannot see or steer the wheel
speed: its gain is zero, whatever ``Q`` puts there) and keeps ``tau``.

Online: ``u = u_ref(t_k) - K_k (x_hat - x_ref(t_k))`` with the angle error wrapped
(with ``retime``, ``t_k`` is the reference time of
:class:`~flatfloor.control.retime.ReferenceClock`: the plan point the platform is at
along the path, advancing at a bounded rate, so a platform pushed ahead is not driven
back to a stale point),
plus (optionally) the input that cancels the observer's estimate of the external
wrench (the floor's push), distributed with the same input weights ``R``.
Output is the continuous input, clipped to the model's bounds only if asked
(``clip=True``); an allocator downstream usually makes it realisable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flatfloor.control.retime import ReferenceClock, RetimeOptions
from flatfloor.control.weights import WeightOptions
from flatfloor.core.errors import ConfigError
from flatfloor.core.interfaces import BuildContext
from flatfloor.core.jit import njit, warm_up
from flatfloor.core.messages import Estimate
from flatfloor.core.options import make_config
from flatfloor.core.signals import NX, X
from flatfloor.model.platform import DESIGN_MODELS

__all__ = ["TVLQRConfig", "TVLQRController", "discretize_zoh", "discretize_zoh_batch", "riccati_backward"]

_THETA, _OMEGA = X.theta, X.omega_rw
"""State indices the kernels use (plain ints: compiled in as constants)."""

_CHUNK = 2048
"""Controller steps linearised and discretised per batch in :meth:`TVLQRController.reset`:
bounds the temporaries (~40 kB a step) and lets Ctrl-C through between batches."""


@dataclass(frozen=True)
class TVLQRConfig(WeightOptions, RetimeOptions):
    """Settings of :class:`TVLQRController`: the weights of
    :class:`~flatfloor.control.weights.WeightOptions`, re-timing
    (:class:`~flatfloor.control.retime.RetimeOptions`), and

    Attributes
    ----------
    rate_hz : float
        Controller rate (Hz); must divide the plant rate.
    feedforward : bool
        Add the plan's input ``u_ref`` (the paper does).
    disturbance_feedforward : bool
        Cancel the observer's estimated external wrench.
    clip : bool
        Clip the output to the model's input bounds (thrust in [0, f_max]).
    wheel_feedback_torque : bool
        Give the feedback's body torque to the wheel: the thrusters' share of
        ``-K dx`` in torque is moved to the wheel torque (their forces kept), so that
        heading corrections cost no pulses; the plan's own split (``u_ref``) is kept. The
        wheel's momentum is then managed by the allocator's unloading and the
        modulator's choice of pulses. No effect without a wheel.
    design_model : {"rigid_body", "printed"}
        The model the gains are designed on: the platform's rigid-body dynamics (the
        plant's own), or the paper's eq. (3) as printed (its wheel ``I_b / I_w`` times
        too strong on the heading, its wheel speed constant), as the paper's TVLQR was
        (docs/reality.md, "The paper's controller"). Only the gains change; the
        reference, the feed-forward and the online law are the same.
    """

    rate_hz: float = 10.0
    feedforward: bool = True
    disturbance_feedforward: bool = False
    clip: bool = False
    wheel_feedback_torque: bool = False
    design_model: str = "rigid_body"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.design_model not in DESIGN_MODELS:
            raise ConfigError(f"controller.design_model: must be one of {list(DESIGN_MODELS)} (the plant's "
                              f"rigid-body model, or the paper's eq. (3) as printed), got {self.design_model!r}")


def discretize_zoh(a: np.ndarray, b: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation of ``xdot = A x + B u`` over ``period`` seconds."""
    import scipy.linalg  # here and in reset: importing the module (a config check does) does not pay for it

    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = a
    block[:n, n:] = b
    e = scipy.linalg.expm(block * period)
    return e[:n, :n], e[:n, n:]


def discretize_zoh_batch(a: np.ndarray, b: np.ndarray, period: float, order: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """:func:`discretize_zoh` for stacks ``a`` (N, n, n), ``b`` (N, n, m), by the Taylor
    series of the block exponential to ``order``:

        expm([A B; 0 0] T) = [Phi Gamma; 0 I],  Phi = sum_{j<=order} (A T)^j / j!,
        Gamma = Psi B T,  Psi = sum_{j<order} (A T)^j / (j + 1)!

    (the block's own series, ``[A B; 0 0]^j = [A^j  A^(j-1) B; 0 0]``, on the n x n and
    n x m blocks instead of the (n + m) square). The sum stops at the first power of
    ``A T`` that is exactly zero, past which every term is zero: the platform's ``A`` is
    nilpotent (no state feeds the heading rate or the wheel speed; ``omega -> theta ->
    v -> p`` is its longest chain), ``A^4 = 0`` on every shipped platform and both
    design models, so the series is exact after four terms (three products, the third
    checking that ``A^4`` vanishes). Otherwise it is accurate to rounding while ``|A| T``
    is small."""
    if order < 1:
        raise ValueError(f"discretize_zoh_batch: order must be at least 1, got {order}")
    steps, n, m = b.shape
    if a.shape != (steps, n, n):
        raise ValueError(f"discretize_zoh_batch: a must have shape ({steps}, {n}, {n}) to match b {b.shape}, "
                         f"got {a.shape}")
    a_d = np.empty((steps, n, n))
    b_d = np.empty((steps, n, m))
    _discretize_kernel(np.ascontiguousarray(a, dtype=np.float64), np.ascontiguousarray(b, dtype=np.float64),
                       float(period), int(order), a_d, b_d)
    return a_d, b_d


@njit
def _product_into(out, x, y):  # pragma: no cover - compiled
    """``out = x @ y`` in place, row by row (``out[i, :] += x[i, h] y[h, :]``, which the
    compiler vectorises; each entry is still summed in order of ``h``), skipping the
    rows of ``y`` that a zero entry of ``x`` multiplies (exact: a zero adds nothing):
    the set-up kernels' products, on preallocated scratch."""
    for i in range(x.shape[0]):
        out[i, :] = 0.0
        for h in range(x.shape[1]):
            v = x[i, h]
            if v != 0.0:
                for j in range(y.shape[1]):
                    out[i, j] += v * y[h, j]


@njit
def _discretize_kernel(a, b, period, order, a_d, b_d):  # pragma: no cover - compiled
    """:func:`discretize_zoh_batch`, one step at a time, in place on ``a_d`` and
    ``b_d``: the powers of ``A T`` by products that skip ``A``'s zero entries (most of
    them: exact, as a zero adds nothing to a sum), ``Phi`` and ``Psi`` summed from them,
    then ``Gamma = Psi (B T)``. No allocation per step."""
    steps, n, m = b.shape
    at = np.empty((n, n))
    power = np.empty((n, n))
    nxt = np.empty((n, n))
    psi = np.empty((n, n))
    for k in range(steps):
        for i in range(n):
            for j in range(n):
                v = a[k, i, j] * period
                at[i, j] = v
                power[i, j] = v
                a_d[k, i, j] = v
                psi[i, j] = 0.5 * v if order > 1 else 0.0
            a_d[k, i, i] += 1.0
            psi[i, i] += 1.0
        factorial = 1.0
        for j in range(2, order + 1):  # term j: (A T)^j / j! in Phi, / (j + 1)! in Psi
            _product_into(nxt, at, power)
            if not np.any(nxt):
                break
            factorial *= j
            last = j == order
            for i in range(n):
                for c in range(n):
                    v = nxt[i, c]
                    a_d[k, i, c] += v / factorial
                    if not last:
                        psi[i, c] += v / (factorial * (j + 1))
            power, nxt = nxt, power
        psi *= period
        _product_into(b_d[k], psi, b[k])


def riccati_backward(a_d: np.ndarray, b_d: np.ndarray, q: np.ndarray, r: np.ndarray, p_final: np.ndarray,
                     costs: np.ndarray | None = None) -> np.ndarray:
    """Gains ``K_k`` (N, m, n) of the finite-horizon discrete LQR with stage cost
    ``x'Qx + u'Ru`` and terminal cost ``x'P_final x``, for ``A_d, B_d`` of shape
    (N, n, n), (N, n, m). If given, ``costs`` (N + 1, n, n) receives the cost-to-go
    ``P_k`` (``P_N = P_final``).

    The recursion, from ``P_N = P_final`` down:

        K_k = (R + B'P B)^-1 B'P A,   P_k = sym(Q + A'P (A - B K_k))

    with ``R + B'P B`` factored by Cholesky (it is symmetric positive definite for
    ``R > 0``, ``P >= 0``). Raises ``numpy.linalg.LinAlgError`` naming the step if it
    is not (``R`` not positive definite, or the recursion blown up)."""
    steps, n, m = b_d.shape
    gains = np.empty((steps, m, n))
    store = costs is not None
    out = costs if costs is not None else np.empty((1, n, n))
    c = np.ascontiguousarray
    failed = _riccati_kernel(c(a_d, dtype=np.float64), c(b_d, dtype=np.float64), c(q, dtype=np.float64),
                             c(r, dtype=np.float64), c(p_final, dtype=np.float64), gains, out, store)
    if failed >= 0:
        raise np.linalg.LinAlgError(f"riccati_backward: R + B'P B is not positive definite at step {failed} of "
                                    f"{steps}; R must be positive definite")
    return gains


@njit
def _riccati_kernel(a_d, b_d, q, r, p_final, gains, costs, store):  # pragma: no cover - compiled
    """:func:`riccati_backward`'s recursion, in place on ``gains`` (and ``costs`` if
    ``store``): small dense loops on preallocated scratch (no allocation per step),
    written row by row as :func:`_product_into` (which does the plain products),
    skipping the rows that a zero entry of ``A`` multiplies (exact: a zero adds
    nothing). Returns -1, or the step at which ``R + B'P B`` was not positive definite."""
    steps, n, m = b_d.shape
    p = p_final.copy()
    pb = np.empty((n, m))  # P B
    s = np.empty((m, m))  # R + B'P B, then its Cholesky factor L in the lower triangle
    gain = np.empty((m, n))
    closed = np.empty((n, n))  # A - B K
    pc = np.empty((n, n))  # P (A - B K)
    if store:
        costs[steps] = p_final
    for k in range(steps - 1, -1, -1):
        a, b = a_d[k], b_d[k]
        _product_into(pb, p, b)
        for i in range(m):
            s[i, :i + 1] = r[i, :i + 1]  # the lower triangle is all the factorisation reads
            gain[i, :] = 0.0
            for h in range(n):
                v = b[h, i]
                for j in range(i + 1):
                    s[i, j] += v * pb[h, j]
                v = pb[h, i]  # row i of B'P is column i of P B
                for j in range(n):
                    gain[i, j] += v * a[h, j]
        for j in range(m):  # Cholesky S = L L', by rows of L
            d = s[j, j]
            for h in range(j):
                d -= s[j, h] * s[j, h]
            if not d > 0.0:
                return k
            d = math.sqrt(d)
            s[j, j] = d
            for i in range(j + 1, m):
                acc = s[i, j]
                for h in range(j):
                    acc -= s[i, h] * s[j, h]
                s[i, j] = acc / d
        for i in range(m):  # gain = L^-1 gain
            for h in range(i):
                v = s[i, h]
                for j in range(n):
                    gain[i, j] -= v * gain[h, j]
            for j in range(n):
                gain[i, j] /= s[i, i]
        for i in range(m - 1, -1, -1):  # gain = L'^-1 gain
            for h in range(i + 1, m):
                v = s[h, i]
                for j in range(n):
                    gain[i, j] -= v * gain[h, j]
            for j in range(n):
                gain[i, j] /= s[i, i]
        gains[k] = gain
        for i in range(n):
            closed[i, :] = a[i, :]
            for h in range(m):
                v = b[i, h]
                for j in range(n):
                    closed[i, j] -= v * gain[h, j]
        _product_into(pc, p, closed)
        for i in range(n):  # P = Q + A' pc, then symmetrised
            p[i, :] = q[i, :]
            for h in range(n):
                v = a[h, i]
                if v != 0.0:
                    for j in range(n):
                        p[i, j] += v * pc[h, j]
        for i in range(n):
            for j in range(i):
                v = 0.5 * (p[i, j] + p[j, i])
                p[i, j] = v
                p[j, i] = v
        if store:
            costs[k] = p
    return -1


@warm_up
def _load_setup_kernels() -> None:
    """Load the set-up's kernels (:func:`flatfloor.core.jit.prepare`) with empty inputs of
    a run's types, and import CasADi (the linearisation's) and scipy.linalg (the
    terminal cost's, and numba's own linear algebra's: the online law's products)."""
    import casadi  # noqa: F401
    import scipy.linalg  # noqa: F401

    a, b = np.empty((0, NX, NX)), np.empty((0, NX, NX))
    discretize_zoh_batch(a, b, 0.1)
    riccati_backward(a, b, np.eye(NX), np.eye(NX), np.eye(NX))


class TVLQRController:
    """Discrete-time TVLQR tracking a :class:`~flatfloor.core.trajectory.Trajectory`.

    Build with ``TVLQRController(context, **options)``; options are the fields of
    :class:`TVLQRConfig`.
    """

    def __init__(self, context: BuildContext, **options) -> None:
        self.config = make_config(TVLQRConfig, options, "controller")
        self.platform = context.platform
        self.rate_hz = self.config.rate_hz
        nu = self.platform.nu
        q, r = self.config.weights(self.platform)
        self._q = np.diag(q)
        self._r = np.diag(r)
        # Without a wheel, omega_rw and tau are out of the Riccati problem (uncontrollable, fixed at 0);
        # on the printed model omega_rw is (its row of eq. (3) is zero).
        wheel_state = self.platform.has_wheel and self.config.design_model == "rigid_body"
        # Contiguous ranges (omega_rw is last, tau first): slices index views, not copies.
        self._states = slice(0, NX if wheel_state else NX - 1)
        self._inputs = slice(0 if self.platform.has_wheel else 1, nu)
        # Weighted least-norm input for a wanted body wrench: u = W_R w, W_R = R^-1 W' (W R^-1 W')^-1.
        w = self.platform.wrench_matrix
        r_inv = np.diag(1.0 / r)
        self._wrench_to_input = r_inv @ w.T @ np.linalg.inv(w @ r_inv @ w.T)
        # Thrusts of the least-norm pure body torque of 1 N m, to move a torque off the thrusters.
        self._unit_torque_thrust = np.linalg.pinv(w[:, 1:]) @ np.array([0.0, 0.0, 1.0])
        self._torque_row = w[2, 1:].copy()
        self._period = 1.0 / self.rate_hz
        self._t0 = 0.0
        self._x_ref = np.zeros((1, NX))
        self._u_ref = np.zeros((1, nu))
        self._gains = np.zeros((1, nu, NX))
        self._clock: ReferenceClock | None = None
        self._wheel_feedback = bool(self.config.wheel_feedback_torque and self.platform.has_wheel)
        self._dx = np.empty(NX)
        self._u_min, self._u_max = self.platform.u_min, self.platform.u_max

    @property
    def gains(self) -> np.ndarray:
        """The gains ``K_k``, shape (N, nu, 7), on the controller grid."""
        return self._gains

    def reset(self, trajectory) -> None:
        """Linearise along ``trajectory`` and compute the gains (offline)."""
        period = self._period
        steps = int(math.floor(trajectory.duration / period + 1e-9))
        times = trajectory.t0 + period * np.arange(steps + 1)
        x_ref, u_ref = trajectory.sample(times)
        xs, us = self._states, self._inputs
        q = self._q[xs, xs]
        r = self._r[us, us]
        a_d = np.empty((len(times), *q.shape))
        b_d = np.empty((len(times), q.shape[0], r.shape[0]))
        for lo in range(0, len(times), _CHUNK):  # bounded memory, and Ctrl-C between chunks
            a, b = self.platform.jacobians_along(x_ref[lo:lo + _CHUNK], u_ref[lo:lo + _CHUNK],
                                                 self.config.design_model)
            a_d[lo:lo + _CHUNK], b_d[lo:lo + _CHUNK] = discretize_zoh_batch(a[:, xs, xs], b[:, xs, us], period)
        import scipy.linalg

        try:
            p_final = scipy.linalg.solve_discrete_are(a_d[-1], b_d[-1], q, r)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise ConfigError(f"controller: no stabilising LQR at the end of the plan ({exc}); check Q and R") from exc
        gains = riccati_backward(a_d, b_d, q, r, p_final)
        if gains.shape[1:] != (self.platform.nu, NX):  # the states and inputs out of the problem get zero gain
            full = np.zeros((len(times), self.platform.nu, NX))
            full[:, us, xs] = gains
            gains = full
        self._gains = gains
        self._t0 = trajectory.t0
        self._x_ref = x_ref
        self._u_ref = u_ref
        self._clock = self.config.clock(trajectory)

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Reference state and input held on the controller grid at (plan) time ``t``."""
        k = self._step(t)
        return self._x_ref[k], self._u_ref[k]

    def reference_time(self, t: float, estimate: Estimate) -> float:
        """The plan time tracked at clock time ``t`` (the clock itself without retime)."""
        return float(t) if self._clock is None else self._clock.update(t, estimate.x)

    def _step(self, t: float) -> int:
        k = int(round((t - self._t0) * self.rate_hz))
        return min(max(k, 0), len(self._x_ref) - 1)

    def command(self, t: float, estimate: Estimate) -> np.ndarray:
        k = self._step(self.reference_time(t, estimate))
        cfg = self.config
        return _command_kernel(
            self._gains, self._x_ref, self._u_ref, k, estimate.x, estimate.disturbance, self._wheel_feedback,
            cfg.feedforward, cfg.disturbance_feedforward, cfg.clip, self._unit_torque_thrust, self._torque_row,
            self._wrench_to_input, self._u_min, self._u_max, self._dx)


@njit
def _command_kernel(gains, x_ref, u_ref, k, x, disturbance, wheel_feedback, feedforward, disturbance_feedforward,
                    clip, unit_torque_thrust, torque_row, wrench_to_input, u_min, u_max, dx):  # pragma: no cover
    """The online law of the module notes at grid step ``k``: a new input (nu,);
    ``dx`` (7,) is scratch. The products are ``np.dot`` (BLAS, as numpy's ``@``), so
    the input is the numpy formulation's bit for bit."""
    for j in range(dx.shape[0]):
        dx[j] = x[j] - x_ref[k, j]
    dx[_THETA] = (dx[_THETA] + math.pi) % (2.0 * math.pi) - math.pi
    gain = gains[k]
    u = -np.dot(gain, dx)
    if wheel_feedback:
        # The thrusters' body torque in the feedback on everything but the wheel speed
        # (whose feedback is the LQR's momentum management, and stays with them).
        heading = -np.dot(np.ascontiguousarray(gain[1:, :_OMEGA]), np.ascontiguousarray(dx[:_OMEGA]))
        torque = np.dot(torque_row, heading)
        u[1:] -= torque * unit_torque_thrust
        u[0] -= torque  # the wheel's body torque is -tau
    if feedforward:
        u += u_ref[k]
    if disturbance_feedforward:
        d = disturbance
        c, s = math.cos(x[_THETA]), math.sin(x[_THETA])
        body = np.array([-(c * d[0] + s * d[1]), -(-s * d[0] + c * d[1]), -d[2]])
        u += np.dot(wrench_to_input, body)
    if clip:
        u = np.minimum(np.maximum(u, u_min), u_max)
    return u

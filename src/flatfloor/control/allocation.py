"""Allocators: make a continuous input realisable by thrusters that can only push.

A feedback law gives ``u = [tau, f_0, ...]`` whose thrusts may be negative or above
``f_max``. Clipping them (:class:`ClipAllocator`, the paper's way) changes the force
and torque the body receives. :class:`PairAllocator` instead keeps the body wrench the
input asks for: it computes that wrench, solves for one signed force per
counter-facing pair (least norm), and gives each sign to the thruster of the pair that
pushes that way. The wheel takes its share of the torque within its motor limit, the
thrusters the rest, and near its speed limit the thrusters unload it
(:class:`WheelShareConfig`).
:class:`NNLSAllocator` does the same for any layout, by non-negative least squares; :class:`BoundedAllocator` also
spreads the thrust over redundant thrusters (least thrust, each scaled by its own
``f_max``). :func:`auto_allocator` (``allocator: {name: auto}``) picks pairs when the
layout is made of counter-facing pairs and the bounded allocator otherwise.

Every wrench allocator reconfigures on a thruster fault (``set_health``, given a
:class:`~flatfloor.core.messages.ThrusterHealth`). While every thruster is usable (some
weak, or all at tracked efficiencies: ``detector.online_efficiency``) it runs its own
method with the believed thrusts as bounds. With a thruster dead or stuck open it solves
the bounded problem over the usable thrusters only, each with its believed thrust (a weak one's scale),
after taking away the constant wrench of any stuck-open thruster (which the output
reports at its full thrust: it is open). :func:`counter_duty` says whether the healthy
thrusters can cancel that wrench at all, and with what duty.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flatfloor.core.errors import ConfigError
from flatfloor.core.interfaces import BuildContext
from flatfloor.core.jit import njit
from flatfloor.core.messages import Estimate, ThrusterHealth
from flatfloor.core.options import make_config
from flatfloor.model.platform import Platform

__all__ = ["prepare_reconfiguration", "ClipAllocator", "PairAllocator", "NNLSAllocator", "BoundedAllocator", "auto_allocator",
           "find_counter_facing_pairs", "PAIR_ANGLE_TOL_DEG", "PAIR_OFFSET_TOL", "pairs_span_wrenches", "counter_duty", "WheelShareConfig", "wheel_share"]


class ClipAllocator:
    """Clip every input to its bounds (thrust in ``[0, f_max]``, torque within limit)."""

    def __init__(self, context: BuildContext, **options) -> None:
        if options:
            raise ConfigError(f"allocator 'clip' takes no options, got {sorted(options)}")
        self.platform = context.platform

    def reset(self) -> None:
        pass

    def allocate(self, u: np.ndarray, estimate: Estimate) -> np.ndarray:
        return np.clip(u, self.platform.u_min, self.platform.u_max)


PAIR_ANGLE_TOL_DEG = 3.0
"""Two thrusters are counter-facing when their force directions are opposite within this
angle (deg). A pair allocator treats them as exact opposites: at 3 deg the force it
misplaces sideways is sin(3 deg) = 5 % of the pair's, the size of a real thruster's
thrust spread (which the feedback already corrects), and far above an identified file's
direction error (0.3-0.5 deg, docs/identification.md): an identified or measured
platform file still has its pairs."""

PAIR_OFFSET_TOL = 0.01
"""... and when their lines of action pass within this distance (m) of each other: their
torques per newton about the centre of mass cancel to within it (1 cm is 3 % of the ESA
platform's 0.35 m mean arm; an identified centre of mass is within 1 mm)."""


def find_counter_facing_pairs(platform: Platform, angle_tol_deg: float = PAIR_ANGLE_TOL_DEG,
                              offset_tol: float = PAIR_OFFSET_TOL) -> list[tuple[int, int]]:
    """Pairs ``(i, j)`` of thrusters pushing in opposite directions along one line of
    action (at the same mount, or facing each other across the platform), to within
    ``angle_tol_deg`` (directions) and ``offset_tol`` (m, the torques per newton): their
    body wrenches are opposites, so one signed force per pair says all. Each thruster
    pairs with the closest match (largest misalignment, angle against offset, least)."""
    cos_tol = math.cos(math.radians(angle_tol_deg))
    candidates = []
    for i, ti in enumerate(platform.thrusters):
        for j in range(i + 1, platform.n_thrusters):
            tj = platform.thrusters[j]
            anti = -(ti.direction[0] * tj.direction[0] + ti.direction[1] * tj.direction[1])
            offset = abs(ti.torque_arm + tj.torque_arm)
            if anti >= cos_tol - 1e-12 and offset <= offset_tol + 1e-12:
                angle = math.acos(min(anti, 1.0))
                candidates.append((max(angle / max(math.radians(angle_tol_deg), 1e-300),
                                       offset / max(offset_tol, 1e-300)), i, j))
    pairs: list[tuple[int, int]] = []
    used: set[int] = set()
    for _, i, j in sorted(candidates):
        if i not in used and j not in used:
            pairs.append((i, j))
            used.update((i, j))
    return sorted(pairs)


def pairs_span_wrenches(platform: Platform) -> bool:
    """Whether every thruster is in a counter-facing pair and the pairs' signed forces
    reach every body force and torque (what :class:`PairAllocator` needs)."""
    pairs = find_counter_facing_pairs(platform)
    if 2 * len(pairs) != platform.n_thrusters:
        return False
    cols = platform.wrench_matrix[:, 1 + np.array([i for i, _ in pairs])]
    return bool(np.linalg.matrix_rank(cols) == 3)


@dataclass(frozen=True)
class WheelShareConfig:
    """How the body torque is split between the wheel and the thrusters, and how the
    wheel's momentum is unloaded (as a spacecraft dumps wheel momentum with thrusters).

    The wheel takes the torque the controller asks of it within its motor limit; the
    thrusters take the rest, and the torque asked of them. Above
    ``unload_start`` of its speed limit the wheel is unloaded, with a share ``s`` rising
    linearly from 0 there to 1 at ``speed_margin``: its torque in the direction that
    spins it further is capped at ``(1 - s) max_torque``, and ``s unload_torque
    max_torque`` is added against its spin. Either way the body wrench is kept (the
    thrusters take what the wheel gives up), so the wheel settles inside the band under a
    steady torque demand and never reaches its speed limit. The share is continuous in
    the wheel speed, so the torque does not switch at a threshold.

    Attributes
    ----------
    speed_margin : float
        Fraction of the speed limit at which the wheel takes no torque that would spin
        it further (in (0, 1]).
    unload_start : float
        Fraction of the speed limit at which unloading begins (in (0, speed_margin]).
        The planner keeps the wheel below its own margin, ``planner.wheel_speed_margin``
        (0.7 by default): the 15 % between them is the tracker's headroom above the plan,
        more than the speed one lone pulse's torque gives the wheel (``r f_max t_on /
        I_w``, 7.4 rad/s = 12 % on the ESA platform), so a run that goes to plan does
        not unload.
    unload_torque : float
        Torque against the spin at ``speed_margin``, as a fraction of ``max_torque``
        (in [0, 1]; 0: only the cap).
    """

    speed_margin: float = 0.95
    unload_start: float = 0.85
    unload_torque: float = 0.5

    def __post_init__(self) -> None:
        if not 0.0 < self.speed_margin <= 1.0:
            raise ConfigError(f"allocator.speed_margin must be in (0, 1] (fraction of the wheel's speed limit), "
                              f"got {self.speed_margin}")
        if not 0.0 < self.unload_start <= self.speed_margin:
            raise ConfigError(f"allocator.unload_start must be in (0, speed_margin = {self.speed_margin}] (fraction of "
                              f"the wheel's speed limit), got {self.unload_start}")
        if not 0.0 <= self.unload_torque <= 1.0:
            raise ConfigError(f"allocator.unload_torque must be in [0, 1] (fraction of the wheel's torque limit), "
                              f"got {self.unload_torque}")


def wheel_share(tau_wanted: float, omega: float, max_torque: float, max_speed: float,
                config: WheelShareConfig) -> float:
    """Wheel torque (N m) for a wanted wheel torque ``tau_wanted`` at wheel speed
    ``omega`` (rad/s), by the rule of :class:`WheelShareConfig`."""
    return float(_wheel_share(float(tau_wanted), float(omega), float(max_torque), float(max_speed),
                              config.unload_start, config.speed_margin, config.unload_torque))


@njit
def _wheel_share(tau_wanted, omega, max_torque, max_speed, unload_start, speed_margin,
                 unload_torque):  # pragma: no cover - compiled
    """:func:`wheel_share`, compiled (Python's ``min``/``max`` semantics spelt out)."""
    if max_torque <= 0.0:
        return 0.0
    lo, hi = unload_start * max_speed, speed_margin * max_speed
    if abs(omega) >= hi:
        share = 1.0
    elif hi > lo:
        share = abs(omega) - lo
        if 0.0 > share:
            share = 0.0
        share = share / (hi - lo)
    else:  # no band: a cut at the margin
        share = 0.0
    spin = 1.0 if omega >= 0.0 else -1.0
    tau = tau_wanted - spin * share * unload_torque * max_torque
    if -max_torque > tau:
        tau = -max_torque
    if max_torque < tau:
        tau = max_torque
    cap = (1.0 - share) * max_torque  # torque that spins the wheel further
    if spin > 0:
        return cap if cap < tau else tau
    return -cap if -cap > tau else tau


@njit
def _share_torque(w_thr, u, omega, max_torque, max_speed, unload_start, speed_margin, unload_torque,
                  body):  # pragma: no cover - compiled
    """The body wrench the input ``u`` asks of the thrusters, into ``body`` (3,), with
    the torque the wheel does not deliver moved to them; returns the wheel torque. The
    product is ``np.dot`` (BLAS, as numpy's ``@``)."""
    body[:] = np.dot(w_thr, np.ascontiguousarray(u[1:]))
    wanted = u[0]
    tau = _wheel_share(wanted, omega, max_torque, max_speed, unload_start, speed_margin, unload_torque)
    # Body torque of the wheel is -tau: what the wheel does not deliver, thrusters do.
    body[2] += tau - wanted
    return tau


@njit
def _pair_thrusts(pinv, pair_max, plus, minus, body, f):  # pragma: no cover - compiled
    """:class:`PairAllocator`'s thrusts for ``body`` (3,), into ``f`` (n,)."""
    s = np.dot(pinv, body)
    over = np.max(np.abs(s) / pair_max)
    if over > 1.0:  # keep the wrench's direction, shrink its size
        s = s / over
    f[:] = 0.0
    f[plus] = np.maximum(s, 0.0)
    f[minus] = np.maximum(-s, 0.0)


@njit
def _pair_allocate(w_thr, u, omega, max_torque, max_speed, unload_start, speed_margin, unload_torque, body, pinv,
                   pair_max, plus, minus, out):  # pragma: no cover - compiled
    """:class:`PairAllocator`'s whole allocation (healthy thrusters) in one call: the
    wheel torque (:func:`_share_torque`) into ``out[0]``, the thrusts
    (:func:`_pair_thrusts`) into ``out[1:]``."""
    out[0] = _share_torque(w_thr, u, omega, max_torque, max_speed, unload_start, speed_margin, unload_torque, body)
    _pair_thrusts(pinv, pair_max, plus, minus, body, out[1:])


def prepare_reconfiguration() -> None:
    """Import now what reconfiguring the tracker for a fault uses (scipy.optimize, for
    the bounded and NNLS allocations and :func:`counter_duty`: 0.2-0.5 s), which the
    modules here import only when it is needed: for a process that must answer a fault
    within a deadline, e.g. a ROS node in lockstep with the simulator's command timeout."""
    import scipy.optimize  # noqa: F401


def counter_duty(platform: Platform, health: ThrusterHealth) -> float:
    """The least, over the ways of doing it, of the largest duty (thrust over believed
    thrust) the usable thrusters need to cancel the stuck-open thrusters' wrench; 0
    with none stuck open, ``inf`` when they cannot. The wheel is not counted: it can
    absorb a torque only until it saturates."""
    stuck = np.asarray(health.stuck_open, dtype=bool)
    if not stuck.any():  # (asked at every reconfiguration, also of tracked efficiencies)
        return 0.0
    import scipy.optimize  # lazy: 0.2-0.5 s to import, unused by the pair allocator
    w = platform.wrench_matrix[:, 1:]
    target = -(w[:, stuck] @ platform.thrust[stuck])
    usable = health.usable
    cols = w[:, usable] * (platform.thrust * health.efficiency)[usable]
    k = cols.shape[1]
    if k == 0:
        return math.inf
    # Variables [g (k), s]: minimise s with cols g = target, 0 <= g <= s.
    cost = np.zeros(k + 1)
    cost[-1] = 1.0
    a_ub = np.hstack([np.eye(k), -np.ones((k, 1))])
    scale = _torque_scale(w)
    res = scipy.optimize.linprog(cost, A_ub=a_ub, b_ub=np.zeros(k), A_eq=np.hstack([scale[:, None] * cols,
                                 np.zeros((3, 1))]), b_eq=scale * target, bounds=[(0, None)] * (k + 1), method="highs")
    return float(res.x[-1]) if res.status == 0 else math.inf


def _bounded_thrusts(stacked: np.ndarray, rhs: np.ndarray, scale: np.ndarray, body: np.ndarray) -> np.ndarray:
    """Duties ``g`` in [0, 1] of :class:`BoundedAllocator`'s stacked problem for ``body``
    (a result above 1 scaled down whole, keeping the wrench's direction)."""
    import scipy.optimize  # lazy: 0.2-0.5 s to import, unused by the pair allocator
    rhs[:3] = scale * body
    g, _ = scipy.optimize.nnls(stacked, rhs)
    over = float(np.max(g)) if g.size else 0.0
    return g / over if over > 1.0 else g


def _stacked(w_thr: np.ndarray, f_max: np.ndarray, scale: np.ndarray, regularisation: float) -> np.ndarray:
    """The stacked least-squares matrix of duties ``g = f / f_max`` (see :class:`BoundedAllocator`)."""
    return np.vstack([scale[:, None] * w_thr * f_max, math.sqrt(regularisation) * np.eye(w_thr.shape[1])])


def _torque_scale(w_thr: np.ndarray) -> np.ndarray:
    """Row weights that make one newton and one newton-arm (mean thruster arm) weigh alike."""
    arms = np.abs(w_thr[2])
    arm = float(np.mean(arms[arms > 0])) if np.any(arms > 0) else 1.0
    return np.array([1.0, 1.0, 1.0 / arm])


class _WrenchAllocator:
    """Shared part: body wrench of the input, wheel share, then thrusters (subclass);
    after :meth:`set_health` with a fault, the bounded problem over the usable thrusters."""

    _regularisation = 1e-6

    def __init__(self, context: BuildContext, options: dict, name: str) -> None:
        self.config = make_config(WheelShareConfig, options, f"allocator '{name}'")
        self.platform = context.platform
        self._w_thr = np.ascontiguousarray(self.platform.wrench_matrix[:, 1:])
        self._f_max = self.platform.thrust  # nominal thrusts (N)
        self._bounds = self._f_max  # the believed ones, which the allocator's own method keeps to
        self._faulty: tuple | None = None
        self._body = np.zeros(3)  # scratch: the body wrench asked of the thrusters

    def reset(self) -> None:
        pass

    def set_health(self, health: ThrusterHealth) -> None:
        """Reconfigure over the thrusters ``health`` leaves usable (module notes). While
        every thruster is usable (none dead or stuck open, some perhaps weaker or stronger
        than nominal) the allocator's own method runs, with the believed thrusts as bounds
        (:meth:`_set_bounds`)."""
        f_max = self._f_max * np.asarray(health.efficiency, dtype=float)
        if np.all(health.usable):
            self._faulty = None
            self._set_bounds(f_max)
            return
        usable = np.flatnonzero(health.usable)
        stuck = np.flatnonzero(health.stuck_open)
        cols = self._w_thr[:, usable]
        scale = _torque_scale(self._w_thr)
        stuck_wrench = self._w_thr[:, stuck] @ self._f_max[stuck]
        self._faulty = (usable, stuck, f_max[usable], _stacked(cols, f_max[usable], scale, self._regularisation),
                        np.zeros(3 + len(usable)), scale, stuck_wrench)

    def _reconfigured(self, body: np.ndarray) -> np.ndarray:
        """Thrusts over the usable thrusters, each within its bounds (clipped, not
        scaled down whole: a stuck-open wrench must be countered first, even when the
        rest of the wrench asked for cannot be had)."""
        import scipy.optimize  # lazy: 0.2-0.5 s to import, unused by the pair allocator
        assert self._faulty is not None
        usable, stuck, f_max, stacked, rhs, scale, stuck_wrench = self._faulty
        f = np.zeros(self.platform.n_thrusters)
        if len(usable):
            rhs[:3] = scale * (body - stuck_wrench)
            g = scipy.optimize.lsq_linear(stacked, rhs, bounds=(0.0, 1.0), method="bvls").x
            f[usable] = np.clip(g, 0.0, 1.0) * f_max
        f[stuck] = self._f_max[stuck]
        return f

    def allocate(self, u: np.ndarray, estimate: Estimate) -> np.ndarray:
        wheel, cfg, body = self.platform.wheel, self.config, self._body
        tau = _share_torque(self._w_thr, np.asarray(u, dtype=np.float64), float(estimate.x[6]), wheel.max_torque,
                            wheel.max_speed, cfg.unload_start, cfg.speed_margin, cfg.unload_torque, body)
        out = np.empty(len(u))
        out[0] = tau
        out[1:] = self._thrusts(body) if self._faulty is None else self._reconfigured(body)
        return out

    def _thrusts(self, body: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def _set_bounds(self, f_max: np.ndarray) -> None:
        """The thrust bounds (n,) that :meth:`_thrusts` keeps to (N): the believed thrusts."""
        self._bounds = f_max


class PairAllocator(_WrenchAllocator):
    """Least-norm signed force per counter-facing pair; needs a layout made of pairs."""

    def __init__(self, context: BuildContext, **options) -> None:
        super().__init__(context, options, "pairs")
        pairs = find_counter_facing_pairs(self.platform)
        if 2 * len(pairs) != self.platform.n_thrusters:
            raise ConfigError(
                "allocator 'pairs' needs every thruster in a counter-facing pair (one line of action, opposite "
                f"directions); found {len(pairs)} pairs for {self.platform.n_thrusters} thrusters: use allocator "
                "'auto', 'bounded' or 'nnls'"
            )
        self._plus = np.array([i for i, _ in pairs])
        self._minus = np.array([j for _, j in pairs])
        pair_wrench = self._w_thr[:, self._plus]
        if np.linalg.matrix_rank(pair_wrench) < 3:
            raise ConfigError("allocator 'pairs': the thruster pairs cannot produce every body force and torque")
        self._pinv = np.linalg.pinv(pair_wrench)
        self._set_bounds(self._f_max)

    def _set_bounds(self, f_max: np.ndarray) -> None:
        super()._set_bounds(f_max)
        self._pair_max = np.minimum(f_max[self._plus], f_max[self._minus])

    def _thrusts(self, body: np.ndarray) -> np.ndarray:
        f = np.empty(self.platform.n_thrusters)
        _pair_thrusts(self._pinv, self._pair_max, self._plus, self._minus, body, f)
        return f

    def allocate(self, u: np.ndarray, estimate: Estimate) -> np.ndarray:
        if self._faulty is not None:  # the bounded problem over the usable thrusters
            return super().allocate(u, estimate)
        if len(u) != self.platform.nu:
            raise ValueError(f"allocate: u needs {self.platform.nu} entries [tau, thrusts], got {len(u)}")
        wheel, cfg = self.platform.wheel, self.config
        out = np.empty(len(u))  # the same numbers as the base class's, in one compiled call
        _pair_allocate(self._w_thr, np.asarray(u, dtype=np.float64), float(estimate.x[6]), wheel.max_torque,
                       wheel.max_speed, cfg.unload_start, cfg.speed_margin, cfg.unload_torque, self._body, self._pinv,
                       self._pair_max, self._plus, self._minus, out)
        return out


class NNLSAllocator(_WrenchAllocator):
    """Non-negative least squares for any thruster layout, then scaled to ``f_max``."""

    def __init__(self, context: BuildContext, **options) -> None:
        super().__init__(context, options, "nnls")

    def _thrusts(self, body: np.ndarray) -> np.ndarray:
        import scipy.optimize  # lazy: 0.2-0.5 s to import, unused by the pair allocator
        f, _ = scipy.optimize.nnls(self._w_thr, body)
        over = np.max(f / self._bounds)
        return f / over if over > 1.0 else f


class BoundedAllocator(_WrenchAllocator):
    """Bounded least squares for any layout: thrusts ``f`` in ``[0, f_max]`` minimising

        |S (W f - b)|^2 + eps |f / f_max|^2

    with ``b`` the body wrench asked for, ``S`` scaling the torque row by the mean
    thruster arm (so one newton and one newton-arm weigh alike) and a small ``eps``
    that picks, among the thrusts that make ``b``, the one with least thrust relative
    to each thruster's own limit (no two opposing thrusters fire against each other).
    Solved as a non-negative least-squares problem on the stacked system; a result
    above ``f_max`` is scaled down whole, keeping the wrench's direction (as
    :class:`PairAllocator` does).
    """

    def __init__(self, context: BuildContext, *, regularisation: float = 1e-6, **options) -> None:
        super().__init__(context, options, "bounded")
        if isinstance(regularisation, bool) or not isinstance(regularisation, (int, float)) or not regularisation > 0:
            raise ConfigError(f"allocator 'bounded': regularisation must be a small positive number, got {regularisation!r}")
        self._regularisation = float(regularisation)
        self._scale = _torque_scale(self._w_thr)
        self._rhs = np.zeros(3 + self.platform.n_thrusters)
        self._set_bounds(self._f_max)

    def _set_bounds(self, f_max: np.ndarray) -> None:
        super()._set_bounds(f_max)
        # Unknowns g = f / f_max in [0, 1]: columns scaled by f_max.
        self._stacked = _stacked(self._w_thr, f_max, self._scale, self._regularisation)

    def _thrusts(self, body: np.ndarray) -> np.ndarray:
        return _bounded_thrusts(self._stacked, self._rhs, self._scale, body) * self._bounds


def auto_allocator(context: BuildContext, **options):
    """The allocator the layout calls for: :class:`PairAllocator` when every thruster is
    in a counter-facing pair that together reach every wrench, else
    :class:`BoundedAllocator`. Options are those of the allocator chosen."""
    if pairs_span_wrenches(context.platform):
        return PairAllocator(context, **options)
    return BoundedAllocator(context, **options)

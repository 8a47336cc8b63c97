"""LQR weights in physical terms (Bryson's rule), scaled to the platform file.

A preset states the accuracy wanted, not numbers tuned for one mass: each state gets
the error at which it costs as much as one thruster at full thrust, and each input is
normalised by its own limit::

    Q = diag(1/tol_i^2)                         state order [x, y, theta, xdot, ydot, thetadot, omega_rw]
    R = diag(wheel_cost / tau_max^2, 1/f_0^2, ..., 1/f_{n-1}^2)

so ``x'Qx + u'Ru`` is dimensionless. On a double integrator ``m xddot = f`` this gives
the closed-loop bandwidth ``sqrt(a / tol_position)`` with ``a = f / m`` the thruster's
acceleration: a lighter platform with weaker thrusters gets the gains its own
authority supports, and pulses of the same size relative to its motion. The wheel
speed tolerance is a fraction of the wheel's speed limit. A platform without a wheel
gets no weight on ``omega_rw`` (the controller drops that state and the ``tau`` input).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flatfloor.core.errors import ConfigError
from flatfloor.core.signals import NX
from flatfloor.model.platform import Platform

__all__ = ["Tolerances", "WeightOptions", "bryson_weights"]


@dataclass(frozen=True)
class Tolerances:
    """Errors worth one thruster's full thrust (Bryson's rule).

    Attributes
    ----------
    position : float, m
    angle : float, rad
    velocity : float, m/s
    rate : float, rad/s
    wheel_speed : float
        Fraction of the wheel's speed limit ``max_speed``.
    wheel_cost : float
        Cost of the wheel's full torque relative to one thruster's full thrust (the
        wheel uses no gas, so well below 1).
    """

    position: float
    angle: float
    velocity: float
    rate: float
    wheel_speed: float
    wheel_cost: float

    def __post_init__(self) -> None:
        for name in ("position", "angle", "velocity", "rate", "wheel_speed", "wheel_cost"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                option = name if name == "wheel_cost" else f"{name}_tolerance"
                raise ConfigError(f"controller.{option} must be a positive number, got {value!r}")


def bryson_weights(platform: Platform, tol: Tolerances) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal weights ``(Q (7,), R (nu,))`` for ``platform`` from ``tol``.

    Without a wheel, ``Q[omega_rw] = 0`` and ``R[tau] = 1`` (the input is fixed at 0).
    """
    q = np.zeros(NX)
    q[0:2] = 1.0 / tol.position**2
    q[2] = 1.0 / tol.angle**2
    q[3:5] = 1.0 / tol.velocity**2
    q[5] = 1.0 / tol.rate**2
    r = np.empty(platform.nu)
    r[1:] = 1.0 / platform.thrust**2
    if platform.has_wheel:
        q[6] = 1.0 / (tol.wheel_speed * platform.wheel.max_speed) ** 2
        r[0] = tol.wheel_cost / platform.wheel.max_torque**2
    else:
        r[0] = 1.0
    return q, r


@dataclass(frozen=True)
class WeightOptions:
    """The tracking weights of a controller's config (TVLQR, MPC): explicit ``Q`` and
    ``R`` (both or neither), else Bryson weights from the tolerances.

    Attributes
    ----------
    Q : sequence of 7 floats, optional
        Diagonal state weights, ``[x, y, theta, xdot, ydot, thetadot, omega_rw]``
        in 1/m^2, 1/rad^2, (s/m)^2, ...; with ``R``, replaces the Bryson weights.
    R : sequence of nu floats, or one float, optional
        Diagonal input weights on ``[tau, f_0, ...]`` (1/(N m)^2, 1/N^2); with ``Q``,
        replaces the Bryson weights.
    position_tolerance, angle_tolerance, velocity_tolerance, rate_tolerance : float
        Bryson's rule (:class:`Tolerances`): the error (m, rad, m/s, rad/s) worth one
        thruster's full thrust.
    wheel_speed_tolerance : float
        The same for the wheel speed, as a fraction of its speed limit.
    wheel_cost : float
        Cost of the wheel's full torque relative to one thruster's full thrust.
    """

    Q: tuple[float, ...] | None = None
    R: tuple[float, ...] | float | None = None
    position_tolerance: float = 0.08164966
    angle_tolerance: float = 0.1414214
    velocity_tolerance: float = 2.236068
    rate_tolerance: float = 0.6324555
    wheel_speed_tolerance: float = 1.592357
    wheel_cost: float = 0.0020736

    def __post_init__(self) -> None:
        """The checks that need no platform, so that they run when a config is validated
        (the registry builds this dataclass) as well as when the controller is built."""
        if self.Q is not None:
            q = np.asarray(self.Q, dtype=float)
            if q.shape != (NX,) or not np.all(np.isfinite(q)) or np.any(q < 0):
                raise ConfigError(f"controller.Q: must list {NX} non-negative weights (state order x, y, theta, "
                                  f"xdot, ydot, thetadot, omega_rw), got {self.Q!r}")
        if self.R is not None:
            r = np.atleast_1d(np.asarray(self.R, dtype=float))
            if r.ndim != 1 or not np.all(np.isfinite(r)) or np.any(r <= 0):
                raise ConfigError(f"controller.R: every weight must be > 0 (a zero or negative input weight lets "
                                  f"opposing thrusters fire for free), got {self.R!r}")
        if (self.Q is None) != (self.R is None):
            given, other = ("Q", "R") if self.R is None else ("R", "Q")
            raise ConfigError(f"controller.{given} is given without controller.{other}: give both (explicit weights) "
                              "or neither (Bryson weights from the *_tolerance options)")

    def weights(self, platform: Platform) -> tuple[np.ndarray, np.ndarray]:
        """Diagonal ``(Q (7,), R (nu,))`` for ``platform``; a ConfigError names the
        option at fault (the checks without a platform ran at construction)."""
        if self.Q is None:
            tol = Tolerances(self.position_tolerance, self.angle_tolerance, self.velocity_tolerance,
                             self.rate_tolerance, self.wheel_speed_tolerance, self.wheel_cost)
            return bryson_weights(platform, tol)
        q, r = np.asarray(self.Q, dtype=float), np.asarray(self.R, dtype=float)
        r = np.full(platform.nu, float(r)) if r.ndim == 0 else r
        if r.shape != (platform.nu,):
            raise ConfigError(f"controller.R must be one positive weight or {platform.nu} (tau, f_0..), got {self.R}")
        return q, r

"""What identification is asked (:class:`IdentifyConfig`) and what it answers
(:class:`Identification`): the types shared by the estimator's modules and its callers."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flatfloor.model.platform import Platform

__all__ = ["IdentifyConfig", "Identification"]


@dataclass(frozen=True)
class IdentifyConfig:
    """Settings of :func:`identify`.

    Attributes
    ----------
    window : float
        Length (s) of the windows over which the unmodelled floor push is a constant.
    floor_drift : int
        0: the unmodelled push is a constant per window; 1: it may also change
        linearly over the window (a cubic in time for the position).
    push_drift : int
        1: the unmodelled push in translation may also change linearly over a window
        (one more degree of the translation's nuisance polynomial than ``floor_drift``
        gives, the heading's left as it is), as the platform moves through the floor's
        unmapped error field; 0 (default): as the heading's. Measured on 32 hardware
        instances (docs/identification.md): mass z rms 1.34 against 1.57, 1 % on every
        thrust on 11 against 6, ~10 % more CPU; not yet the default.
    cluster : int
        Consecutive windows the uncertainty treats as one cluster of correlated
        residuals (the unmapped floor and the station keeping's wander last longer
        than a window).
    fine_dt : float
        Step (s) of the grid the thrust is integrated on (edges resolved to a fraction of it).
    iterations : int
        Gauss-Newton iterations at most (stops when the delays move less than 1 us).
    bootstrap : int
        Random draws that propagate the covariance to mass, thrust, direction, torque.
    outlier_sigma : float
        Pose samples further than this many robust sigmas from their neighbours' median
        are dropped (motion-capture outliers).
    min_pulses : int
        Pulses each thruster must have fired (with two lengths or more), else an error.
    min_rotation_deg : float
        Span of headings the log must cover (the centre of mass shows in rotation).
    floor_gain : bool
        Estimate the map push's gain (translation and rotation apart) jointly: a floor
        whose relief differs from its map in scale, and nominal mass and inertia that
        scale the map's accelerations wrongly.
    pulse_noise : bool
        Model each pulse's own thrust error (valve repeatability) as a random effect
        (generalised least squares, its variance estimated); else plain least squares.
    rigid_body : bool
        Impose ``tau_i = (p_i - c) x F_i`` on the fitted thruster accelerations
        (:mod:`~flatfloor.identification.rigid`: the heading then measures each thrust
        too); False leaves force and torque separate parameters (a diagnostic, and for
        mount points not known).
    seed : int
        Seed of the generator that propagates the uncertainties.
    """

    window: float = 10.0
    floor_drift: int = 0
    push_drift: int = 0
    cluster: int = 1
    fine_dt: float = 5e-3
    iterations: int = 8
    bootstrap: int = 200
    outlier_sigma: float = 6.0
    min_pulses: int = 5
    min_rotation_deg: float = 60.0
    floor_gain: bool = True
    pulse_noise: bool = True
    rigid_body: bool = False
    seed: int = 0


@dataclass
class Identification:
    """Estimates, and their 1-sigma uncertainties in ``sigma`` (by name)."""

    mass: float
    inertia: float
    center_of_mass: np.ndarray            # (2,) m, marker frame
    force: np.ndarray                     # (n, 2) N, body frame
    torque: np.ndarray                    # (n,) N m about the centre of mass
    open_delay: np.ndarray                # (n,) s, effective (delay + rise)
    close_delay: np.ndarray               # (n,) s, effective (delay + fall)
    blowdown: float                       # thrust lost per N s spent (fraction)
    torque_gain: float | None
    viscous_friction: float | None
    coulomb_friction: float | None
    sigma: dict[str, np.ndarray | float] = field(default_factory=dict)
    residual_rms: dict[str, float] = field(default_factory=dict)
    info: dict[str, float | int | str] = field(default_factory=dict)

    @property
    def thrust(self) -> np.ndarray:
        """Thrust magnitude per thruster (N)."""
        return np.hypot(self.force[:, 0], self.force[:, 1])

    @property
    def direction(self) -> np.ndarray:
        """Unit force direction per thruster, body frame, (n, 2)."""
        return self.force / self.thrust[:, None]

    def platform_dict(self, nominal: Platform) -> dict:
        """The identified platform as a platform-file mapping: ``nominal`` with the
        estimates in place (mount points, bearings, limits and modules kept)."""
        d = nominal.to_dict()
        d["name"] = f"{nominal.name} (identified)"
        d["mass"] = float(self.mass)
        d["inertia"] = float(self.inertia)
        d["center_of_mass"] = [float(v) for v in self.center_of_mass]
        for i, t in enumerate(d["thrusters"]):
            t["direction"] = [float(v) for v in self.direction[i]]
            t["force"] = float(self.thrust[i])
            t["open_delay"] = float(max(self.open_delay[i], 0.0))
            t["close_delay"] = float(max(self.close_delay[i], 0.0))
            for k in ("rise_time", "fall_time"):
                t.pop(k, None)
        if d.get("reaction_wheel") is not None and self.torque_gain is not None:
            d["reaction_wheel"]["torque_gain"] = float(self.torque_gain)
            d["reaction_wheel"]["viscous_friction"] = float(max(self.viscous_friction or 0.0, 0.0))
            d["reaction_wheel"]["coulomb_friction"] = float(max(self.coulomb_friction or 0.0, 0.0))
        return d

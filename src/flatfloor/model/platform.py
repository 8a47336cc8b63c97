"""The floating platform: parameters (from a YAML file) and its rigid-body dynamics.

The platform is data. The default file is the ESA ORGL stack (ACROBAT + SATSIM +
RECAP, see ``data/platforms/esa_orgl.yaml``); another facility is another file.

Dynamics (the rigid-body form of the paper's eq. (3))
-----------------------------------------------------
State ``x = [x, y, theta, xdot, ydot, thetadot, omega_rw]``, input
``u = [tau, f_0, ..., f_{n-1}]``. ``I`` is the inertia of the whole stack about z
(rotor included), ``I_w`` the rotor's, ``I_b = I - I_w`` the rest. ``omega_rw`` is
the rotor speed relative to the body (the encoder's reading). Thruster ``i`` sits at
body position ``p_i`` and pushes along the body unit vector ``d_i``:

    body force   F_b = sum_i d_i f_i
    body torque  M_b = sum_i (p_i x d_i) f_i  -  tau        (motor reaction)
    rotor        I_w (thetaddot + omegadot_rw) = tau

so that, with an external world-frame wrench ``(F_ext, M_ext)`` (the floor's push),

    [xddot, yddot] = (R(theta) F_b + F_ext) / m
    thetaddot      = (M_b + M_ext) / I_b
    omegadot_rw    = tau / I_w - thetaddot

The total angular momentum ``H = I thetadot + I_w omega_rw`` then obeys
``Hdot = I_b thetaddot + tau = M_thrusters + M_ext``: a wheel torque alone leaves it
unchanged. (The printed eq. (3) instead puts ``-tau/I_w`` on ``thetaddot`` and keeps
``omega_rw`` constant, which conserves nothing.)

The printed model, for controllers designed on it
-------------------------------------------------
:func:`printed_rhs` is eq. (3) as the paper prints it, for any thruster layout:

    [xddot, yddot] = (R(theta) F_b + F_ext) / m
    thetaddot      = (sum_i ((p_i - c) x d_i) f_i + M_ext) / I  -  tau / I_w
    omegadot_rw    = 0

with ``I`` the whole stack's inertia (eq. (3)'s ``I_b``, "the overall system") and no
centre-of-mass coupling (eq. (3) has none). Its wheel moves the heading ``I_b / I_w``
(about 260 on the ESA platform) times as hard as the real one, and its wheel speed never
changes. The plant never runs it: it is a *design model* a controller may be told to
linearise or plan on (:data:`DESIGN_MODELS`, :meth:`Platform.jacobians_along`,
:meth:`Platform.casadi_model`), to reproduce a controller that was designed on it (the
paper's planner and TVLQR; docs/reality.md).

Centre of mass away from the marker
-----------------------------------
The state is the pose and velocity of the *marker frame* (what motion capture tracks);
thruster, bearing and centre-of-mass positions are given in that frame. With the centre
of mass at body position ``c`` (``center_of_mass``, default the origin), ``R c`` its
world offset, ``p`` the marker position:

    p_com = p + R c,    m pddot_com = R F_b + F_ext
    pddot = pddot_com - thetaddot S R c + thetadot^2 R c      (S = rotation by +90 deg)

torques are taken about the centre of mass: a thruster's arm is ``(p_i - c) x d_i``
(:attr:`Thruster.torque_arm` through :attr:`Platform.wrench_matrix`), and an external
moment given about the marker (as the floor's is) becomes ``M_ext - (R c) x F_ext``.
``inertia`` is about the centre of mass. With ``c = 0`` the extra terms are skipped
and the equations are the ones above, bit for bit.

A platform without a reaction wheel keeps the same state and input layout: its wheel
is :data:`NO_WHEEL` (zero inertia, torque and speed), so ``tau`` is bounded to 0,
``I_b = I`` and ``omega_rw`` stays 0 (``omegadot_rw = 0`` when ``I_w = 0``).

A layout is refused at load unless its thrusters (with the wheel, for torque) can make
every body wrench: each of ``+-F_x, +-F_y, +-M_z`` alone must be a non-negative
combination of the thrusters' wrench columns (:func:`missing_wrenches`).

The equations are written once, in :func:`rigid_body_rhs`, as plain arithmetic on
indexable inputs; the same function is evaluated with numpy floats, traced with
CasADi symbols (planner, Jacobians) and compiled with numba (the plant).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, replace
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from flatfloor.core.errors import ConfigError
from flatfloor.core.options import is_number
from flatfloor.core.signals import NX, input_names
from flatfloor.core.yamlio import read_yaml

__all__ = [
    "Thruster",
    "ReactionWheel",
    "ValveTiming",
    "VelocityLimits",
    "StackModule",
    "Platform",
    "NO_WHEEL",
    "platform_names",
    "missing_wrenches",
    "rigid_body_rhs",
    "printed_rhs",
    "DESIGN_MODELS",
]

#: Models a controller may linearise: ``rigid_body`` (:func:`rigid_body_rhs`, the plant's
#: own) and ``printed`` (:func:`printed_rhs`, the paper's eq. (3) as printed).
DESIGN_MODELS = ("rigid_body", "printed")


def rigid_body_rhs(x, u, fx_ext, fy_ext, mz_ext, sin_th, cos_th, wrench, mass, body_inertia, wheel_inertia,
                   com_x, com_y):
    """Time derivative of the state, as a tuple of 7 scalars.

    Parameters
    ----------
    x, u : indexable
        State (7) and input (1 + n_thrusters), paper order.
    fx_ext, fy_ext, mz_ext : scalar
        External wrench in the world frame (N, N, N m), e.g. the floor's push; the
        moment is about the marker origin.
    sin_th, cos_th : scalar
        ``sin(theta)``, ``cos(theta)``; passed in so this function needs no maths
        library and runs unchanged on numpy, CasADi and numba.
    wrench : array (3, 1 + n_thrusters)
        Body-frame force (rows 0-1, N) and torque on the body (row 2, N m) per unit of
        each input; see :attr:`Platform.wrench_matrix`.
    mass, body_inertia, wheel_inertia : float
        ``m`` (kg), ``I_b = I - I_w`` and ``I_w`` (kg m^2); ``I_w = 0`` means no wheel
        (``omega_rw`` then stays constant).
    com_x, com_y : float
        Centre of mass in the marker (body) frame (m); the state is the marker's.
    """
    fbx = 0.0
    fby = 0.0
    mzb = 0.0
    for j in range(wrench.shape[1]):
        fbx = fbx + wrench[0, j] * u[j]
        fby = fby + wrench[1, j] * u[j]
        mzb = mzb + wrench[2, j] * u[j]
    xddot = (cos_th * fbx - sin_th * fby + fx_ext) / mass
    yddot = (sin_th * fbx + cos_th * fby + fy_ext) / mass
    if com_x != 0.0 or com_y != 0.0:  # marker away from the centre of mass (module docstring)
        rcx = cos_th * com_x - sin_th * com_y
        rcy = sin_th * com_x + cos_th * com_y
        thetaddot = (mzb + mz_ext - (rcx * fy_ext - rcy * fx_ext)) / body_inertia
        w2 = x[5] * x[5]
        xddot = xddot + thetaddot * rcy + w2 * rcx
        yddot = yddot - thetaddot * rcx + w2 * rcy
    else:
        thetaddot = (mzb + mz_ext) / body_inertia
    omegadot = u[0] / wheel_inertia - thetaddot if wheel_inertia > 0.0 else 0.0
    return (x[3], x[4], x[5], xddot, yddot, thetaddot, omegadot)


def printed_rhs(x, u, fx_ext, fy_ext, mz_ext, sin_th, cos_th, wrench, mass, inertia, wheel_inertia):
    """The paper's eq. (3) as printed (module docstring), as a tuple of 7 scalars: the
    thrusters' torque over the whole stack's ``inertia``, the wheel torque on the heading
    as ``-u[0] / wheel_inertia`` (none without a wheel), ``omega_rw`` constant. Arguments
    as :func:`rigid_body_rhs` (``inertia`` is the stack's, rotor included); the moment
    ``mz_ext`` is taken as it comes (no centre-of-mass coupling)."""
    fbx = 0.0
    fby = 0.0
    mzb = 0.0
    for j in range(1, wrench.shape[1]):
        fbx = fbx + wrench[0, j] * u[j]
        fby = fby + wrench[1, j] * u[j]
        mzb = mzb + wrench[2, j] * u[j]
    xddot = (cos_th * fbx - sin_th * fby + fx_ext) / mass
    yddot = (sin_th * fbx + cos_th * fby + fy_ext) / mass
    thetaddot = (mzb + mz_ext) / inertia
    if wheel_inertia > 0.0:
        thetaddot = thetaddot - u[0] / wheel_inertia
    return (x[3], x[4], x[5], xddot, yddot, thetaddot, 0.0)


@dataclass(frozen=True)
class Thruster:
    """One binary thruster.

    Attributes
    ----------
    position : (2,) tuple, m
        Mount point in the body (marker) frame.
    direction : (2,) tuple
        Unit vector of the force on the platform, body frame.
    force : float, N
        Thrust while the valve is open (steady state).
    name : str
        Label used in plots and logs.
    open_delay, close_delay : float, s
        Dead time from the valve driver switching the valve on (off) to thrust starting
        (ending): solenoid pull-in / drop-out and line fill. Default 0.
    rise_time, fall_time : float, s
        Time constants of the thrust's first-order rise after the delay and its decay
        after closing (plenum filling and venting). Default 0 (a step).
    center_of_mass : (2,) tuple, m
        Set by :class:`Platform`: the arm is taken about it.
    """

    position: tuple[float, float]
    direction: tuple[float, float]
    force: float
    name: str = ""
    open_delay: float = 0.0
    close_delay: float = 0.0
    rise_time: float = 0.0
    fall_time: float = 0.0
    center_of_mass: tuple[float, float] = (0.0, 0.0)

    @property
    def torque_arm(self) -> float:
        """Torque about the centre of mass per newton, ``(p - c) x d`` (m)."""
        px = self.position[0] - self.center_of_mass[0]
        py = self.position[1] - self.center_of_mass[1]
        return px * self.direction[1] - py * self.direction[0]

    @property
    def has_transient(self) -> bool:
        """True when the valve has a delay or a finite rise or fall."""
        return (self.open_delay, self.close_delay, self.rise_time, self.fall_time) != (0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class ReactionWheel:
    """Reaction wheel: rotor inertia ``inertia`` (kg m^2), motor torque limit
    ``max_torque`` (N m) and speed limit ``max_speed`` (rad/s, relative to the body).
    All three zero (:data:`NO_WHEEL`) stands for a platform without a wheel.

    The bearing's friction torque on the rotor (relative to the body) is
    ``viscous_friction * omega + coulomb_friction * sign(omega)`` (N m s/rad, N m), and
    the motor delivers ``torque_gain`` times the commanded torque (torque-constant
    error); defaults 0, 0, 1 (an ideal wheel)."""

    inertia: float
    max_torque: float
    max_speed: float
    viscous_friction: float = 0.0
    coulomb_friction: float = 0.0
    torque_gain: float = 1.0

    @property
    def present(self) -> bool:
        """False for :data:`NO_WHEEL`."""
        return self.inertia > 0.0


#: The wheel of a platform that has none: no inertia, no torque, no speed.
NO_WHEEL = ReactionWheel(0.0, 0.0, 0.0)


@dataclass(frozen=True)
class ValveTiming:
    """Solenoid valve dwell times: once opened a valve stays open at least
    ``min_on_time`` (s); once closed it stays closed at least ``min_off_time`` (s)."""

    min_on_time: float
    min_off_time: float


@dataclass(frozen=True)
class VelocityLimits:
    """Bounds the planner puts on the velocities: ``speed`` (m/s, per axis) and
    ``rate`` (rad/s)."""

    speed: float
    rate: float


@dataclass(frozen=True)
class StackModule:
    """One cylinder of the stack, for drawing (paper Table 1, Fig. 1): name, mass (kg),
    inertia about z (kg m^2), height (m), radius (m) and an RGB colour in [0, 1]."""

    name: str
    mass: float
    inertia: float
    height: float
    radius: float
    color: tuple[float, ...]  # RGB; the config loader does not check the length


@dataclass(frozen=True)
class Platform:
    """A floating platform: rigid body in the plane, binary thrusters, a reaction wheel.

    Attributes
    ----------
    name : str
    mass : float, kg
        Whole stack.
    inertia : float, kg m^2
        Whole stack about z through the centre of mass, rotor included.
    thrusters : tuple of Thruster
        Any number; the input vector has ``1 + len(thrusters)`` entries.
    wheel : ReactionWheel
        :data:`NO_WHEEL` when the platform file has no ``reaction_wheel``.
    valves : ValveTiming
    air_bearings : (n_b, 2) tuple, m
        Body-frame positions of the air bearings; the floor pushes at each.
    limits : VelocityLimits
    modules : tuple of StackModule
        Geometry for drawing only; the dynamics use ``mass`` and ``inertia``.
    center_of_mass : (2,) tuple, m
        Centre of mass in the marker (body) frame; the state is the marker's pose
        (module docstring). Optional in files, default ``[0, 0]``.
    source : str
        Where the parameters came from (a path, or ``"default"``).
    """

    name: str
    mass: float
    inertia: float
    thrusters: tuple[Thruster, ...]
    wheel: ReactionWheel
    valves: ValveTiming
    air_bearings: tuple[tuple[float, float], ...]
    limits: VelocityLimits
    modules: tuple[StackModule, ...] = ()
    center_of_mass: tuple[float, float] = (0.0, 0.0)
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        # every thruster takes its torque arm about this platform's centre of mass
        thrusters = tuple(t if t.center_of_mass == self.center_of_mass else replace(t, center_of_mass=self.center_of_mass)
                          for t in self.thrusters)
        object.__setattr__(self, "thrusters", thrusters)

    # ------------------------------------------------------------------ loading
    @classmethod
    def default(cls) -> Platform:
        """The ESA ORGL platform of the paper (Table 1, FACTS.md)."""
        return cls.load("default")

    @classmethod
    def load(cls, spec: str | Path) -> Platform:
        """A shipped platform by short name (``default`` = ``esa_orgl``, or any of
        :func:`platform_names`) or a platform YAML file by path."""
        name = str(spec)
        stem = _DEFAULT_NAME if name == "default" else name
        if stem in platform_names():
            ref = resources.files("flatfloor") / "data" / "platforms" / f"{stem}.yaml"
            with resources.as_file(ref) as path:
                return cls.from_file(path, source=name)
        path = Path(spec)
        if not path.suffix and not path.exists():
            raise ConfigError(f"platform {name!r}: not a shipped platform {list(platform_names())} nor a file; "
                              "pass a short name or the path of a platform YAML file")
        return cls.from_file(path)

    @classmethod
    def from_file(cls, path: str | Path, *, source: str | None = None) -> Platform:
        """Load a platform from a YAML file (see ``data/platforms/esa_orgl.yaml``)."""
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"platform file {path}: cannot be read (no such file); pass an existing YAML file")
        return cls.from_dict(read_yaml(path, "platform"), source=source or str(path))

    @classmethod
    def from_dict(cls, data: Any, *, source: str = "dict") -> Platform:
        """Build and validate a platform from a mapping shaped like the YAML file."""
        where = f"platform ({source})"
        if not isinstance(data, dict):
            raise ConfigError(f"{where}: expected a mapping with keys mass, inertia, thrusters, ...")
        known = {"name", "mass", "inertia", "thrusters", "reaction_wheel", "valves", "air_bearings", "limits", "modules",
                 "center_of_mass"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(known)}")
        mass = _positive(data, "mass", where)
        inertia = _positive(data, "inertia", where)
        thr_list = data.get("thrusters")
        if not isinstance(thr_list, list) or not thr_list:
            raise ConfigError(f"{where}: 'thrusters' must be a non-empty list of {{position, direction, force}}")
        thrusters = []
        for i, t in enumerate(thr_list):
            tw = f"{where}: thrusters[{i}]"
            if not isinstance(t, dict):
                raise ConfigError(f"{tw}: expected a mapping with position, direction, force")
            unknown_t = sorted(set(t) - set(_THRUSTER_KEYS))
            if unknown_t:
                raise ConfigError(f"{tw}: unknown key(s) {unknown_t}; allowed: {list(_THRUSTER_KEYS)}")
            pos = _vec2(t, "position", tw)
            d = _vec2(t, "direction", tw)
            norm = math.hypot(*d)
            if abs(norm - 1.0) > 1e-6:
                raise ConfigError(f"{tw}.direction: must be a unit vector, got length {norm:.6g}; normalise it")
            od, cd, rt, ft = (_non_negative(t, k, tw) if k in t else 0.0 for k in _VALVE_TRANSIENT_KEYS)
            thrusters.append(Thruster(pos, d, _positive(t, "force", tw), str(t.get("name", f"T{i}")), od, cd, rt, ft))
        if data.get("reaction_wheel") is None:
            wheel = NO_WHEEL
        else:
            rw = _mapping(data, "reaction_wheel", where)
            rww = where + ": reaction_wheel"
            unknown_w = sorted(set(rw) - set(_WHEEL_KEYS))
            if unknown_w:
                raise ConfigError(f"{rww}: unknown key(s) {unknown_w}; allowed: {list(_WHEEL_KEYS)}")
            wheel = ReactionWheel(
                _positive(rw, "inertia", rww),
                _positive(rw, "max_torque", rww),
                _positive(rw, "max_speed", rww),
                **{k: _non_negative(rw, k, rww) for k in ("viscous_friction", "coulomb_friction") if k in rw},
                **({"torque_gain": _positive(rw, "torque_gain", rww)} if "torque_gain" in rw else {}),
            )
        if wheel.inertia >= inertia:
            raise ConfigError(f"{where}: reaction_wheel.inertia ({wheel.inertia}) must be below the stack inertia ({inertia})")
        va = _mapping(data, "valves", where)
        valves = ValveTiming(
            _non_negative(va, "min_on_time", where + ": valves"), _non_negative(va, "min_off_time", where + ": valves")
        )
        ab = data.get("air_bearings")
        if not isinstance(ab, list) or not ab:
            raise ConfigError(f"{where}: 'air_bearings' must be a non-empty list of [x, y] body positions in m")
        bearings = tuple(_vec2({"p": p}, "p", f"{where}: air_bearings[{i}]") for i, p in enumerate(ab))
        lim = _mapping(data, "limits", where)
        limits = VelocityLimits(_positive(lim, "speed", where + ": limits"), _positive(lim, "rate", where + ": limits"))
        modules = []
        for i, m in enumerate(data.get("modules") or []):
            mw = f"{where}: modules[{i}]"
            color = m.get("color", [0.5, 0.5, 0.5])
            modules.append(
                StackModule(
                    str(m.get("name", f"module{i}")),
                    _positive(m, "mass", mw),
                    _positive(m, "inertia", mw),
                    _positive(m, "height", mw),
                    _positive(m, "radius", mw),
                    tuple(float(c) for c in color),
                )
            )
        com = _vec2(data, "center_of_mass", where) if data.get("center_of_mass") is not None else (0.0, 0.0)
        missing = missing_wrenches(
            [((t.position[0] - com[0], t.position[1] - com[1]), t.direction) for t in thrusters],
            wheel_torque=wheel.present,
        )
        if missing:
            fix = "add thrusters (or a reaction_wheel, for torque) that can make them"
            raise ConfigError(f"{where}: the thrusters cannot make {' or '.join(missing)}; {fix}")
        return cls(
            name=str(data.get("name", "platform")),
            mass=mass,
            inertia=inertia,
            thrusters=tuple(thrusters),
            wheel=wheel,
            valves=valves,
            air_bearings=bearings,
            limits=limits,
            modules=tuple(modules),
            center_of_mass=com,
            source=source,
        )

    def to_dict(self) -> dict:
        """The parameters as a mapping shaped like the YAML file (for run folders)."""
        return {
            "name": self.name,
            "mass": self.mass,
            "inertia": self.inertia,
            "thrusters": [
                {"name": t.name, "position": list(t.position), "direction": list(t.direction), "force": t.force,
                 **{k: getattr(t, k) for k in _VALVE_TRANSIENT_KEYS if getattr(t, k) != 0.0}}
                for t in self.thrusters
            ],
            "reaction_wheel": {
                "inertia": self.wheel.inertia,
                "max_torque": self.wheel.max_torque,
                "max_speed": self.wheel.max_speed,
                **{k: getattr(self.wheel, k) for k in ("viscous_friction", "coulomb_friction") if getattr(self.wheel, k)},
                **({"torque_gain": self.wheel.torque_gain} if self.wheel.torque_gain != 1.0 else {}),
            } if self.wheel.present else None,
            "valves": {"min_on_time": self.valves.min_on_time, "min_off_time": self.valves.min_off_time},
            "air_bearings": [list(p) for p in self.air_bearings],
            "limits": {"speed": self.limits.speed, "rate": self.limits.rate},
            "modules": [
                {"name": m.name, "mass": m.mass, "inertia": m.inertia, "height": m.height, "radius": m.radius,
                 "color": list(m.color)}
                for m in self.modules
            ],
            **({"center_of_mass": list(self.center_of_mass)} if self.center_of_mass != (0.0, 0.0) else {}),
        }

    def save(self, path: str | Path) -> Path:
        """Write the platform as a YAML file that :meth:`load` reads back; returns the path."""
        import yaml

        path = Path(path)
        path.write_text(yaml.safe_dump(self.to_dict(), sort_keys=False, default_flow_style=None))
        return path

    # ------------------------------------------------------------------ sizes
    @property
    def n_thrusters(self) -> int:
        return len(self.thrusters)

    @property
    def nx(self) -> int:
        """State dimension (7)."""
        return NX

    @property
    def nu(self) -> int:
        """Input dimension, ``1 + n_thrusters``."""
        return 1 + self.n_thrusters

    @property
    def input_names(self) -> tuple[str, ...]:
        return input_names(self.n_thrusters)

    @property
    def body_inertia(self) -> float:
        """Inertia of everything but the rotor, ``I_b = I - I_w`` (kg m^2)."""
        return self.inertia - self.wheel.inertia

    @property
    def has_wheel(self) -> bool:
        """Whether the platform has a reaction wheel (else ``wheel`` is :data:`NO_WHEEL`)."""
        return self.wheel.present

    @cached_property
    def thrust(self) -> np.ndarray:
        """Open-valve thrust per thruster, shape (n,), N."""
        return np.array([t.force for t in self.thrusters])

    @cached_property
    def wrench_matrix(self) -> np.ndarray:
        """Body-frame wrench per unit input, shape (3, nu).

        Rows: body force x, body force y (N), torque on the body without the rotor
        (N m). Column 0 is the wheel motor (its reaction, -1 N m per N m; 0 without a
        wheel); column
        ``1 + i`` is thruster ``i`` (direction and ``p x d``).
        """
        w = np.zeros((3, self.nu))
        w[2, 0] = -1.0 if self.wheel.present else 0.0
        for i, t in enumerate(self.thrusters):
            w[0, 1 + i] = t.direction[0]
            w[1, 1 + i] = t.direction[1]
            w[2, 1 + i] = t.torque_arm
        w.setflags(write=False)
        return w

    @cached_property
    def bearing_positions(self) -> np.ndarray:
        """Air-bearing positions in the body frame, shape (n_b, 2), m."""
        p = np.array(self.air_bearings, dtype=float).reshape(-1, 2)
        p.setflags(write=False)
        return p

    @property
    def u_min(self) -> np.ndarray:
        """Lower input bounds of the continuous (relaxed) model, shape (nu,)."""
        return np.concatenate([[-self.wheel.max_torque], np.zeros(self.n_thrusters)])

    @property
    def u_max(self) -> np.ndarray:
        """Upper input bounds of the continuous (relaxed) model, shape (nu,)."""
        return np.concatenate([[self.wheel.max_torque], self.thrust])

    def _params(self) -> tuple:
        """The model's trailing arguments of :func:`rigid_body_rhs` (and the compiled steps)."""
        return (self.wrench_matrix, self.mass, self.body_inertia, self.wheel.inertia, *self.center_of_mass)

    # ------------------------------------------------------------------ dynamics
    def dynamics(self, x: np.ndarray, u: np.ndarray, wrench: np.ndarray | None = None,
                 model: str = "rigid_body") -> np.ndarray:
        """Continuous dynamics ``xdot = f(x, u, w)``, numpy.

        Parameters
        ----------
        x : (7,) state; u : (nu,) input; wrench : (3,) optional external world-frame
        wrench ``[F_x, F_y, M_z]`` (N, N, N m), zero if omitted; model : one of
        :data:`DESIGN_MODELS` (default the rigid body; ``printed``: :func:`printed_rhs`).

        Returns
        -------
        (7,) array, the state derivative.
        """
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        if x.shape != (NX,):
            raise ValueError(f"x must have shape ({NX},), got {x.shape}")
        if u.shape != (self.nu,):
            raise ValueError(f"u must have shape ({self.nu},) = [tau, f_0..f_{self.n_thrusters - 1}], got {u.shape}")
        w = np.zeros(3) if wrench is None else np.asarray(wrench, dtype=float)
        th = x[2]
        if _design_model(model) == "printed":
            return np.array(printed_rhs(x, u, w[0], w[1], w[2], math.sin(th), math.cos(th), *self._printed_params()))
        return np.array(rigid_body_rhs(x, u, w[0], w[1], w[2], math.sin(th), math.cos(th), *self._params()))

    def casadi_model(self, model: str = "rigid_body"):
        """CasADi ``f(x[7], u[nu], w[3]) -> xdot[7]`` of one of :data:`DESIGN_MODELS`:
        :attr:`casadi_dynamics` (the rigid body) or the printed eq. (3)."""
        return self.casadi_dynamics if _design_model(model) == "rigid_body" else self._casadi_printed_dynamics

    def _printed_params(self) -> tuple:
        """The trailing arguments of :func:`printed_rhs`."""
        return (self.wrench_matrix, self.mass, self.inertia, self.wheel.inertia)

    @cached_property
    def _casadi_printed_dynamics(self):
        return self._casadi_function("f_printed", printed_rhs, self._printed_params())

    @cached_property
    def casadi_dynamics(self):
        """CasADi function ``f(x[7], u[nu], w[3]) -> xdot[7]`` (SX), from :func:`rigid_body_rhs`."""
        return self._casadi_function("f", rigid_body_rhs, self._params())

    def _casadi_function(self, name: str, rhs_of, params: tuple):
        """``name(x[7], u[nu], w[3]) -> xdot[7]`` (SX) from a right-hand side written for numpy,
        CasADi and numba alike (``rhs_of(x, u, w..., sin, cos, *params)``)."""
        import casadi as ca

        x = ca.SX.sym("x", NX)
        u = ca.SX.sym("u", self.nu)
        w = ca.SX.sym("w", 3)
        rhs = rhs_of(x, u, w[0], w[1], w[2], ca.sin(x[2]), ca.cos(x[2]), *params)
        return ca.Function(name, [x, u, w], [ca.vertcat(*rhs)], ["x", "u", "w"], ["xdot"])

    @cached_property
    def _casadi_jacobians(self):
        return _jacobian_function(self.casadi_dynamics, self.nu, "platform_jacobians")

    def jacobians(self, x: np.ndarray, u: np.ndarray, wrench: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Linearisation ``(A, B) = (df/dx, df/du)`` at ``(x, u)``; shapes (7, 7), (7, nu)."""
        a, b, _ = self.full_jacobians(x, u, wrench)
        return a, b

    @cached_property
    def _mapped_jacobians(self):
        return _mapped_jacobian_function(self.casadi_dynamics, self.nu, "platform_jacobians_along")

    @cached_property
    def _printed_mapped_jacobians(self):
        return _mapped_jacobian_function(self._casadi_printed_dynamics, self.nu, "printed_jacobians_along")

    def jacobians_along(self, xs: np.ndarray, us: np.ndarray, model: str = "rigid_body") -> tuple[np.ndarray, np.ndarray]:
        """Linearisations at many points at once (no external wrench): ``xs`` (N, 7),
        ``us`` (N, nu) -> ``A`` (N, 7, 7), ``B`` (N, 7, nu), C-contiguous. ``model``
        (:data:`DESIGN_MODELS`): the rigid-body dynamics (default) or the paper's
        printed eq. (3) (:func:`printed_rhs`).

        The same CasADi Jacobians as :meth:`full_jacobians` (the same values, bit for
        bit), evaluated :data:`_JACOBIAN_BLOCK` points per call of one mapped function
        built once per platform and model, straight into the numpy results through
        CasADi's buffer interface (no ``DM`` conversions: those took most of the time).
        """
        _design_model(model)
        xs = np.ascontiguousarray(np.atleast_2d(np.asarray(xs, dtype=float)))
        us = np.ascontiguousarray(np.atleast_2d(np.asarray(us, dtype=float)))
        if xs.ndim != 2 or xs.shape[1] != NX or us.shape != (xs.shape[0], self.nu):
            raise ValueError(f"jacobians_along: xs must have shape (N, {NX}) and us (N, {self.nu}) for the same N, "
                             f"got {xs.shape} and {us.shape}")
        mapped = self._mapped_jacobians if model == "rigid_body" else self._printed_mapped_jacobians
        return _evaluate_in_blocks(mapped, xs, us)

    def full_jacobians(self, x, u, wrench=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(df/dx, df/du, df/dw)``, the last (7, 3) for an external world wrench."""
        w = np.zeros(3) if wrench is None else np.asarray(wrench, dtype=float)
        a, b, g = self._casadi_jacobians(np.asarray(x, float), np.asarray(u, float), w)
        return np.array(a), np.array(b), np.array(g)

    def angular_momentum(self, x: np.ndarray) -> np.ndarray:
        """Total angular momentum about z, ``I thetadot + I_w omega_rw`` (kg m^2/s);
        works on one state (7,) or a series (..., 7)."""
        x = np.asarray(x, dtype=float)
        return self.inertia * x[..., 5] + self.wheel.inertia * x[..., 6]


def _design_model(model: str) -> str:
    """``model`` if it is one of :data:`DESIGN_MODELS`, else a ConfigError naming them."""
    if model not in DESIGN_MODELS:
        raise ConfigError(f"design model {model!r}: not one of {list(DESIGN_MODELS)} (the rigid body, or the "
                          "paper's eq. (3) as printed)")
    return model


def _jacobians(f, nu: int) -> tuple:
    """``([x, u, w], (df/dx, df/du, df/dw))``: CasADi symbols and the Jacobians of a
    dynamics function ``f(x, u, w)`` in them."""
    import casadi as ca

    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", nu)
    w = ca.SX.sym("w", 3)
    xdot = f(x, u, w)
    return [x, u, w], (ca.jacobian(xdot, x), ca.jacobian(xdot, u), ca.jacobian(xdot, w))


def _jacobian_function(f, nu: int, name: str):
    """CasADi ``(x, u, w) -> (df/dx, df/du, df/dw)`` of a dynamics function ``f(x, u, w)``."""
    import casadi as ca

    return ca.Function(name, *_jacobians(f, nu))


_JACOBIAN_BLOCK = 256
"""Points per call of the mapped Jacobian function of :meth:`Platform.jacobians_along`:
building a CasADi ``map`` costs time about linear in its size (~1 ms for 256, 80 ms for
10 001), a call has a fixed overhead of some microseconds; the last block is padded."""


def _mapped_jacobian_function(f, nu: int, name: str):
    """``(x, u, w) -> (A, B)`` of ``f(x, u, w)`` mapped over :data:`_JACOBIAN_BLOCK`
    points, with dense transposed outputs, so that CasADi's column-major result is the
    C-ordered (block, 7, 7) and (block, 7, nu) stacks of ``A`` and ``B``. Same
    expressions as :func:`_jacobian_function` (its ``df/dw`` dropped)."""
    import casadi as ca

    symbols, (a, b, _) = _jacobians(f, nu)
    single = ca.Function(name, symbols, [ca.densify(a.T), ca.densify(b.T)])
    return single.map(_JACOBIAN_BLOCK)


def _evaluate_in_blocks(mapped, xs: np.ndarray, us: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``mapped`` (:func:`_mapped_jacobian_function`) at C-contiguous ``xs`` (N, 7),
    ``us`` (N, nu) with zero wrench: full blocks are read from and written to slices
    of the inputs and results in place; the tail goes through padded copies. A buffer
    per call, so concurrent calls share nothing. (CasADi keeps the buffers' addresses:
    the arrays bound stay referenced here until the call that reads them is done.)"""
    n, nu, block = xs.shape[0], us.shape[1], _JACOBIAN_BLOCK
    a = np.empty((n, NX, NX))
    b = np.empty((n, NX, nu))
    buffer, run = mapped.buffer()
    wrench = np.zeros((block, 3))
    buffer.set_arg(2, wrench.data)

    def evaluate(x: np.ndarray, u: np.ndarray, a_out: np.ndarray, b_out: np.ndarray) -> None:
        buffer.set_arg(0, x.data)
        buffer.set_arg(1, u.data)
        buffer.set_res(0, a_out.data)
        buffer.set_res(1, b_out.data)
        run()

    full = n - n % block
    for lo in range(0, full, block):
        evaluate(xs[lo:lo + block], us[lo:lo + block], a[lo:lo + block], b[lo:lo + block])
    if full < n:
        x_pad, u_pad = np.zeros((block, NX)), np.zeros((block, nu))
        a_pad, b_pad = np.empty((block, NX, NX)), np.empty((block, NX, nu))
        x_pad[:n - full], u_pad[:n - full] = xs[full:], us[full:]
        evaluate(x_pad, u_pad, a_pad, b_pad)
        a[full:], b[full:] = a_pad[:n - full], b_pad[:n - full]
    return a, b


# ---------------------------------------------------------------------- validation helpers
def _mapping(data: dict, key: str, where: str) -> dict:
    value = data.get(key)
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: '{key}' is missing or not a mapping")
    return value


def _number(data: dict, key: str, where: str) -> float:
    if key not in data:
        raise ConfigError(f"{where}: '{key}' is missing")
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{where}: '{key}' must be a finite number, got {value!r}")
    return float(value)


def _positive(data: dict, key: str, where: str) -> float:
    value = _number(data, key, where)
    if value <= 0:
        raise ConfigError(f"{where}: '{key}' must be positive, got {value}")
    return value


def _non_negative(data: dict, key: str, where: str) -> float:
    value = _number(data, key, where)
    if value < 0:
        raise ConfigError(f"{where}: '{key}' must be zero or positive, got {value}")
    return value


def _vec2(data: dict, key: str, where: str) -> tuple[float, float]:
    value = data.get(key)
    if (
        not isinstance(value, (list, tuple))
        or len(value) != 2
        or not all(is_number(v) for v in value)
    ):
        raise ConfigError(f"{where}.{key}: must be a list of two finite numbers [x, y], got {value!r}")
    return (float(value[0]), float(value[1]))


_DEFAULT_NAME = "esa_orgl"

#: Optional per-thruster valve timing keys of a platform file (s, default 0).
_VALVE_TRANSIENT_KEYS = ("open_delay", "close_delay", "rise_time", "fall_time")
_THRUSTER_KEYS = ("name", "position", "direction", "force", *_VALVE_TRANSIENT_KEYS)
_WHEEL_KEYS = ("inertia", "max_torque", "max_speed", "viscous_friction", "coulomb_friction", "torque_gain")

_AXES = ("a +x force", "a -x force", "a +y force", "a -y force",
         "a positive (counter-clockwise) torque", "a negative (clockwise) torque")


def platform_names() -> tuple[str, ...]:
    """Short names of the shipped platform files (``data/platforms/*.yaml``)."""
    folder = resources.files("flatfloor") / "data" / "platforms"
    return tuple(sorted(f.name[:-5] for f in folder.iterdir() if f.name.endswith(".yaml")))


def missing_wrenches(
    thrusters: list[tuple[tuple[float, float], tuple[float, float]]], *, wheel_torque: bool, tol: float = 1e-6
) -> list[str]:
    """The pure body wrenches (of ``+-F_x, +-F_y, +-M_z``) a layout cannot make.

    ``thrusters`` lists ``(position, direction)`` pairs (body frame, m and unit
    vectors). A wrench is made when it is a non-negative combination of the thrusters'
    wrench columns ``(d_x, d_y, p x d)`` (and, with ``wheel_torque``, of pure torques of
    either sign). All six made means the columns positively span the wrench space, so
    every body force and torque is possible. The torque row is scaled by the mean arm
    so that the tolerance is relative. Decided exactly by :func:`_in_cone` (numpy only:
    this runs on every platform load, and scipy.optimize costs 0.2-0.4 s to import).
    """
    cols = [(d[0], d[1], p[0] * d[1] - p[1] * d[0]) for p, d in thrusters]
    arms = [abs(c[2]) for c in cols if abs(c[2]) > tol]
    arm = float(np.mean(arms)) if arms else 1.0
    w = np.array(cols, dtype=float).T.reshape(3, -1)
    w[2] /= arm
    if wheel_torque:
        w = np.hstack([w, [[0.0, 0.0], [0.0, 0.0], [1.0, -1.0]]])
    missing = []
    for k, label in enumerate(_AXES):
        target = np.zeros(3)
        target[k // 2] = 1.0 if k % 2 == 0 else -1.0
        if not _in_cone(w, target):
            missing.append(label)
    return missing


def _in_cone(w: np.ndarray, target: np.ndarray, tol: float = 1e-9) -> bool:
    """Whether ``target`` (3,) is a non-negative combination of the columns of ``w`` (3, n).

    Conic Caratheodory: if it is, it is one of at most three linearly independent
    columns, so trying every subset of one, two and three columns (least squares, at
    most a few hundred tiny solves, batched) decides it exactly.
    """
    n = w.shape[1]
    cols = w.T
    for size in (1, 2, 3):
        if size > n:
            break
        subsets = np.array(list(itertools.combinations(range(n), size)), dtype=int)
        a = cols[subsets].transpose(0, 2, 1)  # (m, 3, size)
        gram = a.transpose(0, 2, 1) @ a
        independent = np.abs(np.linalg.det(gram)) > tol
        if not independent.any():
            continue
        a, gram = a[independent], gram[independent]
        u = np.linalg.solve(gram, (a.transpose(0, 2, 1) @ target)[..., None])[..., 0]
        residual = np.linalg.norm((a @ u[..., None])[..., 0] - target, axis=1)
        if np.any((residual <= 1e-6) & np.all(u >= -tol, axis=1)):
            return True
    return False

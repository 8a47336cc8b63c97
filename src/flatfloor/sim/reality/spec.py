"""What a reality is drawn from: :class:`RealitySpec`, a run config's ``reality`` section.

A spec names the distribution of every way the true platform, its actuators, the
motion capture and the floor differ from the model the controller is given. Each
field is one effect with a physical meaning (``docs/reality.md`` gives its source or
the assumption behind its size). Two kinds of field:

- *unit-to-unit spreads* (``..._sigma``, ``..._spread``): this platform's own values,
  drawn once per reality seed (a thruster's thrust, the centre of mass, ...);
- *fixed values*: properties of the equipment itself (per-pulse noise, tank blowdown,
  latencies, dropout statistics), and fixed biases (``mass_error``, ``thrust_error``).

A section is written as ``reality: hardware`` (a preset), ``reality: lab.yaml`` (a
file of the same keys), or a mapping ``{preset: hardware, seed: 3, mocap_latency: 0.01}``:
the preset's values, then the file's or mapping's own keys on top. The presets are
``data/realities/*.yaml``; ``ideal`` (every effect off) is the default and runs the
model itself, bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Any

from flatfloor.core.errors import ConfigError
from flatfloor.core.options import make_config
from flatfloor.core.yamlio import read_yaml

__all__ = ["RealitySpec", "REALITY_PRESETS", "reality_spec", "reality_section"]

REALITY_PRESETS = ("ideal", "hardware")


@dataclass(frozen=True)
class RealitySpec:
    """The distribution a reality is drawn from (all defaults: the ideal reality).

    Attributes
    ----------
    preset : str
        The preset the values started from (``ideal``, ``hardware`` or a file path).
    seed : int
        Seed of the draw; independent of the run's ``seed`` (one platform, many runs).
    platform : str or None
        The nominal platform the reality is drawn around (a shipped name or a platform
        file); None = the run's ``platform``. Pin it to give the tracker another platform
        file (e.g. an identified one) on the same drawn instance.
    thrust_error : float or tuple of float
        Fixed relative thrust error, one value for all thrusters or one per thruster.
    thrust_error_sigma : float
        Each thruster's relative thrust error, drawn N(0, sigma) (nozzle and valve
        tolerances, regulator setting).
    direction_error_deg : float
        Sigma of each thruster's force direction error (deg), in the plane (mounting and
        nozzle alignment).
    thrust_noise : float
        Relative sigma of each pulse's thrust (valve repeatability), per valve opening.
    open_delay, close_delay : float
        Mean valve delays (s) from the driver switching to thrust starting / ending.
    rise_time, fall_time : float
        Mean time constants of the thrust's rise and decay (s).
    valve_spread : float
        Relative spread of each thruster's delays and time constants, uniform in
        ``[1 - spread, 1 + spread]`` times the means.
    blowdown : float
        Fractional thrust lost per N s of impulse spent (tank pressure falling).
    mass_error, mass_error_sigma : float
        Fixed and drawn relative error of the total mass.
    inertia_error, inertia_error_sigma : float
        Fixed and drawn relative error of the stack's inertia about z.
    com_offset_sigma : float
        Sigma (m, per axis) of the centre of mass's offset from the marker frame origin.
    wheel_viscous, wheel_coulomb : float
        Mean wheel bearing friction: viscous (N m s/rad) and Coulomb (N m).
    wheel_friction_spread : float
        Relative spread of both (uniform).
    wheel_gain_sigma : float
        Relative sigma of the motor's torque constant (delivered / commanded torque).
    wheel_speed_window : float
        The wheel's usable speed range each way from where a run starts it (rad/s),
        when the real wheel runs in a window narrower than the model's ``max_speed``
        (a wheel kept between a minimum and a maximum speed one way, started in the
        middle); 0: the model's range.
    command_latency : float
        Delay (s) from a command to the valve driver and the motor acting on it.
    mocap_latency : float
        Age (s) of the pose the motion capture reports (rounded to its frame period).
    mocap_dropout_rate : float
        Fraction of motion-capture frames lost (occlusion), in bursts.
    mocap_dropout_burst : float
        Mean length of a burst of lost frames (frames, >= 1).
    mocap_outlier_rate : float
        Fraction of frames with a gross error (marker swap or reflection).
    mocap_outlier_position, mocap_outlier_angle : float
        Sigma of an outlier's position (m) and angle (rad) error.
    floor_scale : float
        The true floor's relief relative to the map's.
    floor_error : float
        RMS height (m) of a smooth seeded field added to the map for the true floor (the
        map's measurement error and the floor's change since it was measured).
    floor_error_length : float
        Correlation length (m) of that field.
    """

    preset: str = "ideal"
    seed: int = 0
    platform: str | None = None
    thrust_error: float | tuple[float, ...] = 0.0
    thrust_error_sigma: float = 0.0
    direction_error_deg: float = 0.0
    thrust_noise: float = 0.0
    open_delay: float = 0.0
    close_delay: float = 0.0
    rise_time: float = 0.0
    fall_time: float = 0.0
    valve_spread: float = 0.0
    blowdown: float = 0.0
    mass_error: float = 0.0
    mass_error_sigma: float = 0.0
    inertia_error: float = 0.0
    inertia_error_sigma: float = 0.0
    com_offset_sigma: float = 0.0
    wheel_viscous: float = 0.0
    wheel_coulomb: float = 0.0
    wheel_friction_spread: float = 0.0
    wheel_gain_sigma: float = 0.0
    wheel_speed_window: float = 0.0
    command_latency: float = 0.0
    mocap_latency: float = 0.0
    mocap_dropout_rate: float = 0.0
    mocap_dropout_burst: float = 1.0
    mocap_outlier_rate: float = 0.0
    mocap_outlier_position: float = 0.0
    mocap_outlier_angle: float = 0.0
    floor_scale: float = 1.0
    floor_error: float = 0.0
    floor_error_length: float = 0.3

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"reality.seed must be a non-negative integer, got {self.seed!r}")
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("preset", "seed", "platform"):
                continue
            values = value if isinstance(value, tuple) else (value,)
            for v in values:
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise ConfigError(f"reality.{f.name} must be a finite number, got {value!r}")
                if f.name not in ("thrust_error", "mass_error", "inertia_error") and v < 0:
                    raise ConfigError(f"reality.{f.name} must be zero or positive, got {value!r}")
        for name in ("mocap_dropout_rate", "mocap_outlier_rate", "valve_spread", "wheel_friction_spread"):
            if getattr(self, name) >= 1.0:
                raise ConfigError(f"reality.{name} must be below 1, got {getattr(self, name)}")
        if self.mocap_dropout_burst < 1.0:
            raise ConfigError(f"reality.mocap_dropout_burst is a mean burst length in frames, at least 1; "
                              f"got {self.mocap_dropout_burst}")
        if self.floor_error > 0 and self.floor_error_length <= 0:
            raise ConfigError("reality.floor_error_length must be a positive correlation length (m)")
        for name in ("thrust_noise", "thrust_error_sigma", "mass_error_sigma", "inertia_error_sigma",
                     "wheel_gain_sigma"):
            if getattr(self, name) >= 0.5:
                raise ConfigError(f"reality.{name} is a relative sigma and must be below 0.5, got {getattr(self, name)}")

    @property
    def ideal(self) -> bool:
        """True when every effect is off: the reality is the model."""
        base = RealitySpec()
        return all(getattr(self, f.name) == getattr(base, f.name) for f in fields(self)
                   if f.name not in ("preset", "seed", "platform"))

    def to_dict(self) -> dict[str, Any]:
        """The spec as plain config data."""
        out = asdict(self)
        if isinstance(out["thrust_error"], tuple):
            out["thrust_error"] = list(out["thrust_error"])
        return out


def _preset_values(name: str) -> dict[str, Any]:
    """The keys of a shipped preset or a reality file (with its own ``preset`` applied first)."""
    if name in REALITY_PRESETS:
        ref = resources.files("flatfloor") / "data" / "realities" / f"{name}.yaml"
        with resources.as_file(ref) as path:
            data = read_yaml(path, f"reality preset {name!r}")
    else:
        path = Path(name)
        if not path.is_file():
            raise ConfigError(f"reality {name!r}: not a preset {list(REALITY_PRESETS)} nor a reality YAML file; "
                              "pass one of those")
        data = read_yaml(path, "reality file")
    if not isinstance(data, dict):
        raise ConfigError(f"reality {name!r}: expected a mapping of reality keys")
    base = data.pop("preset", None)
    if base is not None and base != name:
        return {**_preset_values(str(base)), **data}
    return data


def reality_section(value: Any) -> dict[str, Any]:
    """A config's ``reality`` value (None, a preset name, a file path, or a mapping)
    as the full mapping of the spec's keys (preset values with the section's on top)."""
    if value is None:
        value = {}
    if isinstance(value, str):
        value = {"preset": value}
    if not isinstance(value, Mapping):
        raise ConfigError(f"reality must be a preset name {list(REALITY_PRESETS)}, a reality YAML file or a mapping "
                          f"of its keys, got {value!r}")
    own = dict(value)
    preset = str(own.get("preset", "ideal"))
    merged = {**_preset_values(preset), **own, "preset": preset}
    return reality_spec(merged).to_dict()


def reality_spec(options: Mapping[str, Any]) -> RealitySpec:
    """A :class:`RealitySpec` from its keys; unknown keys are refused with the allowed list."""
    return make_config(RealitySpec, dict(options), "reality", noun="key")

"""One drawn reality: the true platform, the true floor and the effects of the plant
and the motion capture (:class:`Reality`), from a :class:`RealitySpec` and its seed.

The draw uses its own generator, the ``reality`` stream of ``RandomStreams(spec.seed)``,
so the same spec and seed give the same platform whatever the run's seed, and the
order of draws below is fixed (append only: changing it changes every drawn reality).
Nothing that controls, estimates or plans reads a :class:`Reality`: it goes to the
plant and the sensors only, and to ``RUN_DIR/truth/`` for the record.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from flatfloor.core.errors import ConfigError
from flatfloor.model.floor import Floor
from flatfloor.model.platform import Platform, Thruster
from flatfloor.sim.reality.spec import RealitySpec
from flatfloor.sim.streams import RandomStreams

__all__ = ["PlantEffects", "MocapEffects", "Reality", "draw_reality", "TRUTH_DIR"]

#: The run folder's subfolder that records the drawn reality.
TRUTH_DIR = "truth"


@dataclass(frozen=True)
class PlantEffects:
    """What the plant does beyond the true platform's own parameters: per-pulse thrust
    noise (relative sigma), tank blowdown (fraction of thrust lost per N s) and the
    command latency (s)."""

    thrust_noise: float = 0.0
    blowdown: float = 0.0
    command_latency: float = 0.0


@dataclass(frozen=True)
class MocapEffects:
    """What the motion capture does beyond its noise: the age of a pose (s), lost
    frames (fraction, mean burst length in frames) and outliers (fraction; position
    and angle sigma, m and rad)."""

    latency: float = 0.0
    dropout_rate: float = 0.0
    dropout_burst: float = 1.0
    outlier_rate: float = 0.0
    outlier_position: float = 0.0
    outlier_angle: float = 0.0

    @property
    def ideal(self) -> bool:
        return self.latency == 0.0 and self.dropout_rate == 0.0 and self.outlier_rate == 0.0


@dataclass(frozen=True)
class Reality:
    """A drawn reality.

    Attributes
    ----------
    spec : RealitySpec
        What it was drawn from.
    platform : Platform
        The true platform (mass, inertia, centre of mass, each thruster's force vector and
        valve timing, the wheel's friction and gain).
    floor : Floor
        The true floor (the map, scaled, plus the map's error).
    plant : PlantEffects
    mocap : MocapEffects
    floor_error_seed : int or None
        Seed of the floor's error field (None: none added).
    """

    spec: RealitySpec
    platform: Platform
    floor: Floor
    plant: PlantEffects
    mocap: MocapEffects
    floor_error_seed: int | None = None

    @property
    def ideal(self) -> bool:
        """True when this is the model itself."""
        return self.spec.ideal

    def to_dict(self, nominal: Platform) -> dict[str, Any]:
        """Every drawn effect, plain data (``truth/reality.yaml``); ``nominal`` is the
        model, for the errors relative to it."""
        p = self.platform
        thrusters = []
        for t, t0 in zip(p.thrusters, nominal.thrusters):
            angle = math.degrees(math.atan2(t0.direction[0] * t.direction[1] - t0.direction[1] * t.direction[0],
                                            t0.direction[0] * t.direction[0] + t0.direction[1] * t.direction[1]))
            thrusters.append({"name": t.name, "force": t.force, "thrust_error": t.force / t0.force - 1.0,
                              "direction": list(t.direction), "direction_error_deg": angle,
                              "open_delay": t.open_delay, "close_delay": t.close_delay,
                              "rise_time": t.rise_time, "fall_time": t.fall_time})
        w = p.wheel
        return {
            "spec": self.spec.to_dict(),
            "mass": p.mass, "mass_error": p.mass / nominal.mass - 1.0,
            "inertia": p.inertia, "inertia_error": p.inertia / nominal.inertia - 1.0,
            "center_of_mass": list(p.center_of_mass),
            "thrusters": thrusters,
            "wheel": {"viscous_friction": w.viscous_friction, "coulomb_friction": w.coulomb_friction,
                      "torque_gain": w.torque_gain},
            "plant": {"thrust_noise": self.plant.thrust_noise, "blowdown": self.plant.blowdown,
                      "command_latency": self.plant.command_latency},
            "mocap": {"latency": self.mocap.latency, "dropout_rate": self.mocap.dropout_rate,
                      "dropout_burst": self.mocap.dropout_burst, "outlier_rate": self.mocap.outlier_rate,
                      "outlier_position": self.mocap.outlier_position, "outlier_angle": self.mocap.outlier_angle},
            "floor": {"map": self.floor.name, "scale": self.spec.floor_scale, "error_rms": self.spec.floor_error,
                      "error_length": self.spec.floor_error_length, "error_seed": self.floor_error_seed},
        }

    def write_truth(self, folder: str | Path, nominal: Platform) -> Path:
        """Write ``folder/truth/platform.yaml`` (platform format) and ``reality.yaml``."""
        truth = Path(folder) / TRUTH_DIR
        truth.mkdir(parents=True, exist_ok=True)
        self.platform.save(truth / "platform.yaml")
        (truth / "reality.yaml").write_text(yaml.safe_dump(self.to_dict(nominal), sort_keys=False))
        return truth


def draw_reality(spec: RealitySpec, platform: Platform, floor: Floor) -> Reality:
    """Draw the true platform and floor from ``spec`` around the model ``platform``
    and the map ``floor``; the ideal spec returns them unchanged (the same objects)."""
    plant = PlantEffects(spec.thrust_noise, spec.blowdown, spec.command_latency)
    mocap = MocapEffects(spec.mocap_latency, spec.mocap_dropout_rate, spec.mocap_dropout_burst,
                         spec.mocap_outlier_rate, spec.mocap_outlier_position, spec.mocap_outlier_angle)
    if spec.ideal:
        return Reality(spec, platform, floor, plant, mocap)
    rng = RandomStreams(spec.seed).generator("reality")
    n = platform.n_thrusters
    # 1. thrusters: magnitude and direction
    bias = np.broadcast_to(np.asarray(spec.thrust_error, float), (n,)) if not isinstance(spec.thrust_error, tuple) \
        else np.asarray(spec.thrust_error, float)
    if bias.shape != (n,):
        raise ConfigError(f"reality.thrust_error must be one number or {n} (one per thruster), got {len(bias)}")
    scale = 1.0 + bias + spec.thrust_error_sigma * rng.standard_normal(n)
    turn = np.radians(spec.direction_error_deg) * rng.standard_normal(n)
    # 2. valve timing, per thruster
    spread = 1.0 + spec.valve_spread * rng.uniform(-1.0, 1.0, (n, 4))
    # 3. body: centre of mass, mass, inertia
    com = spec.com_offset_sigma * rng.standard_normal(2)
    mass = platform.mass * (1.0 + spec.mass_error + spec.mass_error_sigma * rng.standard_normal())
    inertia = platform.inertia * (1.0 + spec.inertia_error + spec.inertia_error_sigma * rng.standard_normal())
    # 4. wheel
    friction = 1.0 + spec.wheel_friction_spread * rng.uniform(-1.0, 1.0, 2)
    gain = 1.0 + spec.wheel_gain_sigma * rng.standard_normal()
    # 5. floor error field
    floor_seed = int(rng.integers(2**31))
    if scale.min() <= 0:
        raise ConfigError("reality: a drawn thrust is not positive; lower reality.thrust_error_sigma")
    thrusters = []
    for i, t in enumerate(platform.thrusters):
        c, s = math.cos(turn[i]), math.sin(turn[i])
        d = (c * t.direction[0] - s * t.direction[1], s * t.direction[0] + c * t.direction[1])
        od, cd, rt, ft = (float(v) for v in np.array([spec.open_delay, spec.close_delay, spec.rise_time,
                                                       spec.fall_time]) * spread[i])
        thrusters.append(Thruster(t.position, d, float(t.force * scale[i]), t.name, od, cd, rt, ft))
    if inertia <= platform.wheel.inertia or mass <= 0:
        raise ConfigError("reality: the drawn mass or inertia is not physical; lower reality.mass_error / "
                          "inertia_error and their sigmas")
    wheel = platform.wheel
    if wheel.present:
        # The window: a wheel run one way between a minimum and a maximum speed, started
        # in the middle, has the half-width each way. Planar dynamics do not see the
        # bias speed (no gyroscopic coupling in 3 DoF), so the true wheel is the model's
        # with that half-width as its speed limit (its friction at the bias is not modelled).
        wheel = replace(wheel, viscous_friction=spec.wheel_viscous * float(friction[0]),
                        coulomb_friction=spec.wheel_coulomb * float(friction[1]), torque_gain=float(gain))
        if spec.wheel_speed_window > 0:
            if spec.wheel_speed_window > wheel.max_speed:
                raise ConfigError(f"reality.wheel_speed_window ({spec.wheel_speed_window} rad/s) is beyond the "
                                  f"wheel's speed limit ({wheel.max_speed} rad/s); lower it or set 0")
            wheel = replace(wheel, max_speed=float(spec.wheel_speed_window))
    true_platform = replace(platform, name=f"{platform.name} (drawn reality, seed {spec.seed})", mass=float(mass),
                            inertia=float(inertia), thrusters=tuple(thrusters), wheel=wheel,
                            center_of_mass=(float(com[0]), float(com[1])), source=f"reality seed {spec.seed}")
    true_floor = _true_floor(floor, spec, floor_seed)
    return Reality(spec, true_platform, true_floor, plant, mocap,
                   floor_seed if spec.floor_error > 0 and not floor.is_flat else None)


def _true_floor(floor: Floor, spec: RealitySpec, seed: int) -> Floor:
    """The map scaled by ``floor_scale`` plus a smooth field of rms ``floor_error`` (over
    the floor area) and correlation length ``floor_error_length``, seeded by ``seed``."""
    if floor.is_flat or (spec.floor_scale == 1.0 and spec.floor_error == 0.0):
        return floor
    heights = floor.heights * spec.floor_scale
    if spec.floor_error > 0:
        from scipy.ndimage import gaussian_filter

        field = gaussian_filter(np.random.default_rng(seed).standard_normal(heights.shape),
                                spec.floor_error_length / floor.cell, mode="wrap")
        x, y = floor.node_coordinates()
        xa, xb, ya, yb = floor.floor_area
        inside = field[np.ix_((y >= ya) & (y <= yb), (x >= xa) & (x <= xb))]
        heights = heights + field * (spec.floor_error / float(np.sqrt(np.mean(inside**2))))
    return Floor.from_array(heights, floor.cell, (floor.x0, floor.y0), floor.floor_area,
                            name=f"{floor.name} (true)")

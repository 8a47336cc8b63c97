"""The identified platform as a platform file, and the estimates as a report.

The file is the platform format (:mod:`flatfloor.model.platform`): the nominal file with
``mass``, ``inertia``, ``center_of_mass``, each thruster's ``force``, ``direction``,
``open_delay`` and ``close_delay``, and the wheel's ``torque_gain``,
``viscous_friction`` and ``coulomb_friction`` replaced by their estimates. It is
written only when complete: to a temporary sibling, checked by loading it back, then
renamed into place.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from flatfloor.core.errors import ConfigError
from flatfloor.identification.estimator import Identification
from flatfloor.io.atomic import atomic_write
from flatfloor.model.platform import Platform

__all__ = ["write_platform", "report_rows", "report_dict"]


def write_platform(result: Identification, nominal: Platform, path: str | Path) -> Path:
    """Write the identified platform file at ``path`` atomically; returns the path."""
    path = Path(path)
    parent = path.absolute().parent
    if not parent.is_dir():
        raise ConfigError(f"-o {path}: the folder {parent} does not exist; create it first")
    data = result.platform_dict(nominal)
    text = "# Identified by flatfloor identify from logs; uncertainties in the command's report.\n" + yaml.safe_dump(
        data, sort_keys=False, default_flow_style=None)
    atomic_write(path, text, check=Platform.from_file)  # it loads back, or nothing is written
    return path


def _f(v) -> float:
    return float(np.asarray(v))


def _at(v: Any, i: int) -> float:
    return float(np.asarray(v)[i])


def report_rows(r: Identification, nominal: Platform) -> list[tuple[str, float, float, float | None, str]]:
    """``(name, estimate, 1-sigma, nominal, unit)`` for every estimate."""
    s = r.sigma
    rows: list[tuple[str, float, float, float | None, str]] = [
        ("mass", r.mass, _f(s["mass"]), nominal.mass, "kg"),
        ("inertia", r.inertia, _f(s["inertia"]), nominal.inertia, "kg m^2"),
        ("center_of_mass.x", _f(r.center_of_mass[0]) * 1e3, _at(s["com"], 0) * 1e3, 0.0, "mm"),
        ("center_of_mass.y", _f(r.center_of_mass[1]) * 1e3, _at(s["com"], 1) * 1e3, 0.0, "mm"),
    ]
    for i, t in enumerate(nominal.thrusters):
        name = t.name or f"T{i}"
        ang = math.degrees(math.atan2(r.force[i, 1], r.force[i, 0]))
        nom_ang = math.degrees(math.atan2(t.direction[1], t.direction[0]))
        rows += [
            (f"{name}.force", _f(r.thrust[i]), _at(s["thrust"], i), t.force, "N"),
            (f"{name}.direction", ang, math.degrees(_at(s["direction_rad"], i)), nom_ang, "deg"),
            (f"{name}.torque", _f(r.torque[i]), _at(s["torque"], i), t.force * t.torque_arm, "N m"),
            (f"{name}.open_delay", _f(r.open_delay[i]) * 1e3, _at(s["open"], i) * 1e3, None, "ms"),
            (f"{name}.close_delay", _f(r.close_delay[i]) * 1e3, _at(s["close"], i) * 1e3, None, "ms"),
        ]
    for key, what in (("floor_gain_xy", "floor.map_gain_translation"), ("floor_gain_rot", "floor.map_gain_rotation")):
        if key in r.info:  # the map push's gain, where it was fitted
            rows.append((what, float(r.info[key]), _f(s[key]), 1.0, ""))
    if "pose_lag_s" in r.info:  # the motion capture's latency behind the encoder
        rows.append(("motion_capture.lag_vs_encoder", float(r.info["pose_lag_s"]) * 1e3, _f(s["pose_lag"]) * 1e3,
                     None, "ms"))
    if r.torque_gain is not None:
        rows += [
            ("wheel.torque_gain", r.torque_gain, _f(s["torque_gain"]), 1.0, ""),
            ("wheel.viscous_friction", _f(r.viscous_friction) * 1e3, _f(s["viscous_friction"]) * 1e3, None, "mN m s/rad"),
            ("wheel.coulomb_friction", _f(r.coulomb_friction) * 1e3, _f(s["coulomb_friction"]) * 1e3, None, "mN m"),
        ]
    return rows


def report_dict(r: Identification, nominal: Platform) -> dict:
    """The estimates, 1-sigma and nominal values by name, plus the fit's residuals (JSON-ready)."""
    return {
        "estimates": {name: {"value": v, "sigma": sd, "nominal": nom, "unit": unit}
                      for name, v, sd, nom, unit in report_rows(r, nominal)},
        "residual_rms": {k: float(v) for k, v in r.residual_rms.items()},
        "info": dict(r.info),
    }

"""The paper's published results (Table 2), for side-by-side comparisons.

Mean errors along the trajectory; the first two columns are the paper's simulation
(40-state circle, flat floor / with its DEM), the last two its hardware runs (straight
line, semicircle). Units: m and degrees. They hold for the ESA platform only: a run on
another platform file is not one of the paper's cases (:func:`paper_platform_mismatch`).
"""

from __future__ import annotations

from typing import Any

from flatfloor.core.errors import ConfigError
from flatfloor.model.platform import Platform

__all__ = ["PAPER_TABLE2", "PAPER_CASE_LABELS", "paper_platform_mismatch"]

PAPER_TABLE2: dict[str, dict[str, float]] = {
    "circle_flat": {"e_x": 0.0238, "e_y": 0.0224, "e_xy": 0.0327, "e_theta_deg": 4.52},
    "circle_map": {"e_x": 0.0566, "e_y": 0.0506, "e_xy": 0.0759, "e_theta_deg": 4.36},
    "line_map": {"e_x": 0.256, "e_y": 0.200, "e_xy": 0.325, "e_theta_deg": 23.8},
    "semicircle_map": {"e_x": 0.317, "e_y": 0.311, "e_xy": 0.444, "e_theta_deg": 51.2},
}

PAPER_CASE_LABELS: dict[str, str] = {
    "circle_flat": "simulated circle, flat floor",
    "circle_map": "simulated circle, with DEM",
    "line_map": "hardware straight line",
    "semicircle_map": "hardware semicircle",
}


def paper_platform_mismatch(config: dict[str, Any]) -> str | None:
    """Why a run config's platform is not the paper's ESA platform, or None when it is.

    ``config.platform`` may be absent or ``"default"`` (the ESA platform), a shipped
    name or path, or the parameters themselves (a run folder's config).
    """
    spec = config.get("platform")
    if spec is None or spec == "default":
        return None
    try:
        platform = Platform.from_dict(spec) if isinstance(spec, dict) else Platform.load(spec)
    except ConfigError as exc:
        return f"its platform cannot be loaded ({exc})"
    esa = Platform.default()
    if platform == esa:
        return None
    return (f"it ran on the platform '{platform.name}' ({platform.mass:g} kg, {platform.n_thrusters} thrusters"
            f"{'' if platform.has_wheel else ', no wheel'}), not the paper's ESA platform ({esa.mass:g} kg): "
            "Table 2 holds for that platform only")

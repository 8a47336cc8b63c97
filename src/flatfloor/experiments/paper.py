"""The paper's published results (Table 2), for side-by-side comparisons.

Mean errors along the trajectory; the first two columns are the paper's simulation
(40-state circle, flat floor / with its DEM), the last two its hardware runs (straight
line, semicircle). Units: m and degrees.
"""

from __future__ import annotations

__all__ = ["PAPER_TABLE2", "PAPER_CASE_LABELS"]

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

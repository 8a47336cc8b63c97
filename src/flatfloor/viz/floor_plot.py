"""Figure of a floor map: height in colour (blue low, red high, like the paper's
Fig. 3), the downhill slope as arrows, and the outline of the usable floor.

Built on :class:`matplotlib.figure.Figure` directly (no pyplot, no global state), so
it renders with the Agg canvas whatever backend the session uses.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle

from flatfloor.model.floor import GRAVITY, Floor

__all__ = ["plot_floor", "save_floor_figure"]

#: The paper's simulated test circle: centre (m) and radius (m).
PAPER_CIRCLE = ((0.5, 2.0), 0.5)


def plot_floor(
    floor: Floor,
    *,
    margin: float = 0.3,
    full_extent: bool = False,
    arrow_spacing: float = 0.2,
    circle: tuple[tuple[float, float], float] | None = None,
    mass: float | None = None,
    platform_name: str = "",
) -> Figure:
    """Draw a floor map.

    Parameters
    ----------
    floor : Floor
        A flat floor is drawn as a uniform zero map over its floor area.
    margin : float, m
        Shown around :attr:`Floor.floor_area` (clipped to the map), unless
        ``full_extent``.
    full_extent : bool
        Show the whole map instead of the floor area plus margin.
    arrow_spacing : float, m
        Distance between slope arrows.
    circle : ((x, y), r), m, optional
        A circle to draw, e.g. :data:`PAPER_CIRCLE`.
    mass : float, kg, optional
        When given, the title states the largest push ``m g |grad h|`` on the floor
        area (a single-point estimate, bearings not averaged) for a platform of that
        mass, named ``platform_name`` in the title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    xa, xb, ya, yb = floor.floor_area
    if floor.is_flat:
        view = (xa - margin, xb + margin, ya - margin, yb + margin)
    elif full_extent:
        view = floor.extent
    else:
        ex = floor.extent
        view = (max(ex[0], xa - margin), min(ex[1], xb + margin), max(ex[2], ya - margin), min(ex[3], yb + margin))

    if floor.is_flat:
        gx = np.linspace(view[0], view[1], 3)
        gy = np.linspace(view[2], view[3], 3)
        height = np.zeros((gy.size, gx.size))
    else:
        x, y = floor.node_coordinates()
        ix = (x >= view[0] - 1e-9) & (x <= view[1] + 1e-9)
        iy = (y >= view[2] - 1e-9) & (y <= view[3] + 1e-9)
        gx, gy = x[ix], y[iy]
        height = floor.heights[np.ix_(iy, ix)]

    fig = Figure(figsize=(5.5, 8.0) if (view[3] - view[2]) > 1.4 * (view[1] - view[0]) else (8.0, 6.5),
                 layout="constrained")
    ax = fig.add_subplot()
    image = ax.imshow(
        height * 1e3,
        origin="lower",
        extent=(gx[0], gx[-1], gy[0], gy[-1]),
        cmap="jet",
        interpolation="bilinear",
    )
    fig.colorbar(image, ax=ax, label="height (mm)", shrink=0.8)

    # downhill arrows: the direction the floor pushes the platform
    ax_x = np.arange(view[0] + arrow_spacing / 2, view[1], arrow_spacing)
    ax_y = np.arange(view[2] + arrow_spacing / 2, view[3], arrow_spacing)
    qx, qy = np.meshgrid(ax_x, ax_y)
    slope = floor.gradient(np.stack([qx, qy], axis=-1))
    if np.any(slope):  # matplotlib cannot scale an all-zero field
            ax.quiver(qx, qy, -slope[..., 0], -slope[..., 1], color="k", alpha=0.7, width=0.003, pivot="mid",
                  angles="xy")

    ax.add_patch(Rectangle((xa, ya), xb - xa, yb - ya, fill=False, edgecolor="w", linewidth=1.5,
                           linestyle="--", label="floor area"))
    if circle is not None:
        (cx, cy), r = circle
        ax.add_patch(Circle((cx, cy), r, fill=False, edgecolor="m", linewidth=1.5, label="test circle"))
    ax.set_xlim(view[0], view[1])
    ax.set_ylim(view[2], view[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    title = f"floor {Path(floor.name).name}: relief {floor.relief() * 1e3:.2f} mm"
    if mass is not None and not floor.is_flat:
        x, y = floor.node_coordinates()
        inside = np.ix_((y >= ya) & (y <= yb), (x >= xa) & (x <= xb))
        gy_, gx_ = np.gradient(floor.heights, floor.cell)
        peak = mass * GRAVITY * float(np.hypot(gx_, gy_)[inside].max())
        who = f" on {platform_name}" if platform_name else ""
        title += f", peak push {peak:.3g} N{who} ({mass:g} kg)"
    ax.set_title(title + "\narrows: downhill (direction of the floor's push)", fontsize=10)
    ax.legend(loc="upper right", fontsize=8, framealpha=0.6)
    return fig


def save_floor_figure(floor: Floor, path: str | Path, *, dpi: int = 120, **kwargs) -> Path:
    """Draw ``floor`` with :func:`plot_floor` (keyword arguments passed on) and write
    the figure to ``path`` (format from the suffix, e.g. ``.png``); returns the path."""
    path = Path(path)
    fig = plot_floor(floor, **kwargs)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    return path

"""The floor: a perfectly flat plane, or a digital elevation map (DEM) of the flat floor.

The platform floats on three air bearings about 15 micrometres above an epoxy floor
whose height varies by less than a millimetre (FACTS.md, paper section 3.2). The small
slopes are enough to push a 222 kg platform around: on a slope ``grad h`` gravity has a
component ``-m g grad h`` along the floor.

Map files (the Gazebo convention, paper section 3.2)
----------------------------------------------------
A grayscale PNG, square, side ``2^N + 1`` px (e.g. 513), 8- or 16-bit, and a YAML file
beside it with the same stem::

    image: default_floor.png             # optional; must name the PNG if given
    size: [10.24, 10.24]                 # m, extent of the image in x and y (equal)
    height_range: [0.0, 0.0008]          # m: height of black (0) and of white (max value)
    origin: [-5.12, -5.12]               # m, world position of the lower-left pixel
                                         #   (optional; default: image centred on 0, 0)
    floor_area: [-2.4, 2.4, -4.5, 4.5]   # m, usable floor x_min, x_max, y_min, y_max
                                         #   (optional; default: the whole extent)
    description: ...                     # optional, free text
    generator: {...}                     # optional, free-form (how the map was made)

Pixels are height samples at the nodes of a grid: pixel ``(row, col)`` of an
``n x n`` image sits at ``x = origin_x + col * cell``, ``y = origin_y + (n - 1 - row) *
cell`` with ``cell = size / (n - 1)`` (image row 0 is the top, i.e. the largest y).
Inside the library the grid is stored flipped, row 0 at ``y_min``.

Interpolation
-------------
Bicubic convolution (Keys 1981, ``a = -0.5``, i.e. Catmull-Rom in each axis) on the
grid nodes, with Keys' boundary condition ``f[-1] = 3 f[0] - 3 f[1] + f[2]`` for the
ghost nodes at the edges. The height is C1 (the gradient is continuous across cell
borders), it reproduces polynomials up to degree 2 exactly (a tilted plane gives its
exact slope) and the gradient is the exact derivative of the interpolated height.

Forces (small slopes)
---------------------
Each of the ``n_b`` air bearings carries ``m g / n_b``. At bearing ``i``, at world
position ``p_i = [x, y] + R(theta) b_i``,

    F_i = -(m g / n_b) grad h(p_i)                       (N, world frame)
    M_z = sum_i (R(theta) b_i) x F_i                     (N m, about the centre of mass)

and the even-spread wrench is ``[sum F_i, M_z]`` (:func:`floor_wrench_at`). On
frictionless pads the loads are not even when the centre of mass ``c`` is off the pads'
centroid ``b``: they balance the weight about ``c``, so on a plane the push acts through
``c``. :func:`floor_push_at` adds that moment, ``R (c - b) x F`` (exact on a plane, first
order in ``c - b`` on a curved floor): the push the platform feels, with ``M_z`` about the
marker. On a tilted plane the force is exactly ``-m g grad h`` and makes no torque about
the centre of mass.

One source of truth
-------------------
The maths lives in three numba functions, :func:`height_gradient_at`,
:func:`floor_wrench_at` and :func:`floor_push_at`. The dynamics (the plant's RK4, the
MuJoCo plant), the plants' logged floor wrench and :meth:`Floor.wrench` all call
``floor_push_at(*floor.kernel_data(), bearings, mass, com_x, com_y, x, y, theta)``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from flatfloor.core.errors import MapError, OutOfMapError
from flatfloor.core.jit import njit
from flatfloor.core.options import is_number
from flatfloor.core.yamlio import safe_load

if TYPE_CHECKING:
    from flatfloor.model.platform import Platform

__all__ = [
    "GRAVITY",
    "Floor",
    "height_gradient_at",
    "floor_wrench_at",
    "floor_push_at",
    "local_maximum",
    "local_minimum",
]

GRAVITY = 9.80665
"""Standard gravity, m/s^2."""

#: The usable area of the ESA ORGL floor in the default map's frame (m); also the
#: nominal area of the flat floor.
DEFAULT_FLOOR_AREA = (-2.4, 2.4, -4.5, 4.5)

_YAML_KEYS = ("image", "size", "height_range", "origin", "floor_area", "description", "generator")
_GRAYSCALE_MODES = {"L": 255, "I;16": 65535, "I;16B": 65535, "I;16L": 65535, "I": 65535, "1": 255}


# ---------------------------------------------------------------------- compiled core
@njit
def _grid_value(heights, j, i):
    """Height node ``heights[j, i]``, with Keys' linear-extrapolated ghost nodes for
    ``i`` or ``j`` equal to ``-1`` or to the size (a ghost corner extrapolates twice)."""
    ny, nx = heights.shape
    if i < 0:
        return 3.0 * _grid_column(heights, j, 0) - 3.0 * _grid_column(heights, j, 1) + _grid_column(heights, j, 2)
    if i >= nx:
        return (
            3.0 * _grid_column(heights, j, nx - 1)
            - 3.0 * _grid_column(heights, j, nx - 2)
            + _grid_column(heights, j, nx - 3)
        )
    return _grid_column(heights, j, i)


@njit
def _grid_column(heights, j, i):
    ny = heights.shape[0]
    if j < 0:
        return 3.0 * heights[0, i] - 3.0 * heights[1, i] + heights[2, i]
    if j >= ny:
        return 3.0 * heights[ny - 1, i] - 3.0 * heights[ny - 2, i] + heights[ny - 3, i]
    return heights[j, i]


@njit
def _catmull_rom_weights(t):
    """Keys (a = -0.5) weights of nodes -1, 0, 1, 2 at ``t`` in [0, 1], and their
    derivatives with respect to ``t``."""
    t2 = t * t
    t3 = t2 * t
    w0 = 0.5 * (-t3 + 2.0 * t2 - t)
    w1 = 0.5 * (3.0 * t3 - 5.0 * t2 + 2.0)
    w2 = 0.5 * (-3.0 * t3 + 4.0 * t2 + t)
    w3 = 0.5 * (t3 - t2)
    d0 = 0.5 * (-3.0 * t2 + 4.0 * t - 1.0)
    d1 = 0.5 * (9.0 * t2 - 10.0 * t)
    d2 = 0.5 * (-9.0 * t2 + 8.0 * t + 1.0)
    d3 = 0.5 * (3.0 * t2 - 2.0 * t)
    return w0, w1, w2, w3, d0, d1, d2, d3


@njit
def height_gradient_at(
    heights: np.ndarray, x0: float, y0: float, cell: float, px: float, py: float
) -> tuple[float, float, float]:
    """Interpolated height and its gradient at one world point.

    Parameters
    ----------
    heights : float64 array (ny, nx), m
        Height at the grid nodes, row 0 at ``y0`` (the smallest y); at least 3 x 3.
    x0, y0 : float, m
        World position of node ``[0, 0]``.
    cell : float, m
        Node spacing, the same in x and y.
    px, py : float, m
        World point.

    Returns
    -------
    (h, dh/dx, dh/dy) : tuple of float
        Height (m) and slope (m/m). All three are NaN outside the grid
        ``[x0, x0 + (nx - 1) cell] x [y0, y0 + (ny - 1) cell]`` (and for a NaN point).
    """
    ny, nx = heights.shape
    fx = (px - x0) / cell
    fy = (py - y0) / cell
    if not (fx >= 0.0 and fx <= nx - 1 and fy >= 0.0 and fy <= ny - 1):
        return math.nan, math.nan, math.nan
    i = min(int(math.floor(fx)), nx - 2)
    j = min(int(math.floor(fy)), ny - 2)
    wx0, wx1, wx2, wx3, dx0, dx1, dx2, dx3 = _catmull_rom_weights(fx - i)
    wy0, wy1, wy2, wy3, dy0, dy1, dy2, dy3 = _catmull_rom_weights(fy - j)
    interior = i >= 1 and j >= 1 and i + 2 <= nx - 1 and j + 2 <= ny - 1
    h = 0.0
    hx = 0.0
    hy = 0.0
    for b in range(4):
        if b == 0:
            wy, dy = wy0, dy0
        elif b == 1:
            wy, dy = wy1, dy1
        elif b == 2:
            wy, dy = wy2, dy2
        else:
            wy, dy = wy3, dy3
        jj = j - 1 + b
        if interior:  # fast path: all 16 nodes inside the grid
            v0 = heights[jj, i - 1]
            v1 = heights[jj, i]
            v2 = heights[jj, i + 1]
            v3 = heights[jj, i + 2]
        else:
            v0 = _grid_value(heights, jj, i - 1)
            v1 = _grid_value(heights, jj, i)
            v2 = _grid_value(heights, jj, i + 1)
            v3 = _grid_value(heights, jj, i + 2)
        row = wx0 * v0 + wx1 * v1 + wx2 * v2 + wx3 * v3
        drow = dx0 * v0 + dx1 * v1 + dx2 * v2 + dx3 * v3
        h += wy * row
        hx += wy * drow
        hy += dy * row
    return h, hx / cell, hy / cell


@njit
def floor_wrench_at(
    flat: bool,
    heights: np.ndarray,
    x0: float,
    y0: float,
    cell: float,
    bearings: np.ndarray,
    mass: float,
    x: float,
    y: float,
    theta: float,
) -> tuple[float, float, float]:
    """World wrench the floor exerts on a platform at pose ``(x, y, theta)``.

    Parameters
    ----------
    flat : bool
        True for a perfectly flat floor: the wrench is zero and the grid is ignored.
    heights, x0, y0, cell
        The grid, as :meth:`Floor.kernel_data` returns it after ``flat``
        (see :func:`height_gradient_at`).
    bearings : float64 array (n_b, 2), m
        Air-bearing positions in the body frame (``Platform.bearing_positions``).
    mass : float, kg
        Whole platform; each bearing carries ``mass * GRAVITY / n_b``.
    x, y : float, m
        Position of the centre of mass, world frame.
    theta : float, rad
        Heading.

    Returns
    -------
    (F_x, F_y, M_z) : tuple of float
        Force (N, world frame) and torque about the centre of mass (N m):
        ``F_i = -(m g / n_b) grad h(p_i)``, ``M_z = sum (R(theta) b_i) x F_i``.
        NaN when a bearing is outside the map.
    """
    if flat:
        return 0.0, 0.0, 0.0
    n_b = bearings.shape[0]
    load = mass * GRAVITY / n_b
    c = math.cos(theta)
    s = math.sin(theta)
    fx = 0.0
    fy = 0.0
    mz = 0.0
    for k in range(n_b):
        rx = c * bearings[k, 0] - s * bearings[k, 1]
        ry = s * bearings[k, 0] + c * bearings[k, 1]
        _, gx, gy = height_gradient_at(heights, x0, y0, cell, x + rx, y + ry)
        fxi = -load * gx
        fyi = -load * gy
        fx += fxi
        fy += fyi
        mz += rx * fyi - ry * fxi
    return fx, fy, mz


@njit
def floor_push_at(
    flat: bool,
    heights: np.ndarray,
    x0: float,
    y0: float,
    cell: float,
    bearings: np.ndarray,
    mass: float,
    com_x: float,
    com_y: float,
    x: float,
    y: float,
    theta: float,
) -> tuple[float, float, float]:
    """World wrench the floor exerts on a platform at marker pose ``(x, y, theta)`` whose
    centre of mass sits at body point ``(com_x, com_y)``: the push the platform feels.

    :func:`floor_wrench_at` spreads the weight evenly over the pads, so its push acts
    through the pads' centroid ``b``. On frictionless pads the loads balance the weight
    about the centre of mass ``c``, so on a plane the push acts through ``c`` (a
    centre-of-mass offset makes no floor torque about it): the moment about the marker
    gains ``R(theta) (c - b) x F`` (exact on a plane, first order in ``c - b`` otherwise).
    Equal to :func:`floor_wrench_at` when ``c = b``. NaN when a bearing is off the map.
    """
    fx, fy, mz = floor_wrench_at(flat, heights, x0, y0, cell, bearings, mass, x, y, theta)
    if flat:
        return fx, fy, mz
    n_b = bearings.shape[0]
    dx = com_x - np.sum(bearings[:, 0]) / n_b
    dy = com_y - np.sum(bearings[:, 1]) / n_b
    if dx != 0.0 or dy != 0.0:
        c, s = math.cos(theta), math.sin(theta)
        mz += (c * dx - s * dy) * fy - (s * dx + c * dy) * fx
    return fx, fy, mz


@njit
def _sample_many(flat, heights, x0, y0, cell, points):
    """Rows ``(h, dh/dx, dh/dy)`` at each row of ``points`` (n, 2); zeros if flat."""
    n = points.shape[0]
    out = np.zeros((n, 3))
    if flat:
        return out
    for k in range(n):
        h, gx, gy = height_gradient_at(heights, x0, y0, cell, points[k, 0], points[k, 1])
        out[k, 0] = h
        out[k, 1] = gx
        out[k, 2] = gy
    return out


@njit
def _wrench_many(flat, heights, x0, y0, cell, bearings, mass, com_x, com_y, poses):
    """Rows ``(F_x, F_y, M_z)`` of :func:`floor_push_at` for each row ``(x, y, theta, ...)`` of ``poses``."""
    n = poses.shape[0]
    out = np.zeros((n, 3))
    for k in range(n):
        fx, fy, mz = floor_push_at(flat, heights, x0, y0, cell, bearings, mass, com_x, com_y,
                                   poses[k, 0], poses[k, 1], poses[k, 2])
        out[k, 0] = fx
        out[k, 1] = fy
        out[k, 2] = mz
    return out


# ---------------------------------------------------------------------- the Floor
@dataclass(frozen=True, eq=False)
class Floor:
    """The floor under the platform: flat, or an elevation map. Immutable.

    Build one with :meth:`flat`, :meth:`default`, :meth:`from_file`, :meth:`load` or
    :meth:`from_array`; see the module docstring for the file format and the physics.

    Attributes
    ----------
    name : str
        ``"flat"``, ``"default"``, the PNG path, or a label given to :meth:`from_array`.
    heights : float64 array (ny, nx), m, read-only
        Height at the grid nodes, row 0 at ``y0`` (the smallest y). A flat floor holds a
        (4, 4) zero grid that is never read.
    x0, y0 : float, m
        World position of node ``[0, 0]``.
    cell : float, m
        Node spacing (map size / (pixels - 1)).
    floor_area : (x_min, x_max, y_min, y_max), m
        The usable floor, inside :attr:`extent`.
    is_flat : bool
        True for the ideal plane: height and wrench are zero everywhere.
    metadata : dict
        Free-form entries of the map's YAML (``description``, ``generator``).
    """

    name: str
    heights: np.ndarray = field(repr=False)
    x0: float
    y0: float
    cell: float
    floor_area: tuple[float, float, float, float]
    is_flat: bool = False
    metadata: dict = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        h = np.array(self.heights, dtype=np.float64, order="C", copy=True)
        if h.ndim != 2 or min(h.shape) < 3:
            raise MapError(f"floor {self.name}: heights must be a 2-D grid of at least 3 x 3 nodes, got shape {h.shape}")
        if not np.all(np.isfinite(h)):
            raise MapError(f"floor {self.name}: heights contain NaN or infinite values; fill them in")
        if not (math.isfinite(self.cell) and self.cell > 0):
            raise MapError(f"floor {self.name}: cell must be a positive number of metres, got {self.cell}")
        h.setflags(write=False)
        object.__setattr__(self, "heights", h)
        object.__setattr__(self, "x0", float(self.x0))
        object.__setattr__(self, "y0", float(self.y0))
        object.__setattr__(self, "cell", float(self.cell))
        object.__setattr__(self, "floor_area", tuple(float(v) for v in self.floor_area))

    # ------------------------------------------------------------------ constructors
    @classmethod
    def flat(cls) -> Floor:
        """The ideal, perfectly flat floor (no push anywhere, unbounded extent)."""
        return cls("flat", np.zeros((4, 4)), 0.0, 0.0, 1.0, DEFAULT_FLOOR_AREA, is_flat=True)

    @classmethod
    def default(cls) -> Floor:
        """The shipped synthetic map of the ESA ORGL floor (``data/floors/default_floor``,
        made by ``scripts/make_default_floor.py``)."""
        return _shipped_floor("default")

    @classmethod
    def shipped(cls, name: str) -> Floor:
        """A map shipped with flatfloor by name (:data:`SHIPPED_FLOORS`): ``default``
        (0.8 mm relief, 0.55 N rms push on the test circle) or ``paperlike`` (the same
        map at 0.29 mm relief, 0.20 N rms: the level the paper's simulated results fit)."""
        if name not in SHIPPED_FLOORS:
            raise MapError(f"floor {name!r}: not a shipped map {list(SHIPPED_FLOORS)}")
        return _shipped_floor(name)

    @classmethod
    def load(cls, spec: str) -> Floor:
        """A floor from a command-line style spec: ``"flat"``, a shipped map's name
        (``"default"``, ``"paperlike"``), or the path of a map PNG (its YAML beside it)
        or of a map YAML (its ``image`` beside it)."""
        spec = str(spec)
        if spec == "flat":
            return cls.flat()
        if spec in SHIPPED_FLOORS:
            return cls.shipped(spec)
        path = Path(spec)
        if path.suffix.lower() in (".yaml", ".yml"):
            return cls.from_yaml(path)
        if not path.exists():
            raise MapError(f"floor {spec!r}: not 'flat', a shipped map {list(SHIPPED_FLOORS)} or an existing map "
                           "file; pass one of those")
        return cls.from_file(path)

    @classmethod
    def from_yaml(cls, yaml_path: str | Path) -> Floor:
        """Load a map from its YAML; the PNG is its ``image`` entry (relative to the
        YAML's folder) or, without one, the PNG with the same stem."""
        yaml_path = Path(yaml_path)
        data = _read_yaml(yaml_path)
        image = data.get("image")
        if image is None:
            png = yaml_path.with_suffix(".png")
        elif isinstance(image, str) and image:
            png = yaml_path.parent / image
        else:
            raise MapError(f"map YAML {yaml_path}: 'image' must be the PNG's file name, got {image!r}")
        return cls._from_parts(png, yaml_path, data, name=str(png))

    @classmethod
    def from_file(cls, png_path: str | Path, yaml_path: str | Path | None = None) -> Floor:
        """Load a map from a grayscale PNG and its YAML.

        Parameters
        ----------
        png_path : path
            Square grayscale PNG, side ``2^N + 1`` px, 8- or 16-bit.
        yaml_path : path, optional
            Map description; default: beside the PNG with the same stem (``.yaml``,
            else ``.yml``).

        Raises
        ------
        MapError
            The PNG or YAML is missing, unreadable or does not follow the format.
        """
        png_path = Path(png_path)
        if yaml_path is None:
            candidates = [png_path.with_suffix(".yaml"), png_path.with_suffix(".yml")]
            yaml_path = next((c for c in candidates if c.is_file()), None)
            if yaml_path is None:
                raise MapError(
                    f"map {png_path}: no YAML beside it (looked for {candidates[0].name}); write one with "
                    "'size: [sx, sy]' (m) and 'height_range: [h_black, h_white]' (m), or pass yaml_path"
                )
        yaml_path = Path(yaml_path)
        data = _read_yaml(yaml_path)
        image = data.get("image")
        if image is not None and (not isinstance(image, str) or Path(image).name != png_path.name):
            raise MapError(
                f"map YAML {yaml_path}: 'image' is {image!r} but the map was loaded with {png_path.name}; "
                "fix 'image' or pass the matching PNG"
            )
        return cls._from_parts(png_path, yaml_path, data, name=str(png_path))

    @classmethod
    def _from_parts(cls, png_path: Path, yaml_path: Path, data: dict, *, name: str) -> Floor:
        where = f"map YAML {yaml_path}"
        size = _required_pair(data, "size", where)
        if size[0] <= 0 or size[1] <= 0:
            raise MapError(f"{where}: 'size' must be positive [sx, sy] in m, got {list(size)}")
        if not math.isclose(size[0], size[1], rel_tol=1e-9):
            raise MapError(
                f"{where}: 'size' must be equal in x and y (square pixels on a square image), got {list(size)}"
            )
        hr = _required_pair(data, "height_range", where)
        if not hr[1] > hr[0]:
            raise MapError(
                f"{where}: 'height_range' must be [h_black, h_white] with h_white > h_black (m), got {list(hr)}"
            )
        origin = _pair(data, "origin", where)
        if origin is None:
            origin = (-size[0] / 2.0, -size[1] / 2.0)
        levels, full_scale = _read_png(png_path)
        n = levels.shape[0]
        cell = size[0] / (n - 1)
        heights = hr[0] + (hr[1] - hr[0]) * levels[::-1, :] / full_scale
        extent = (origin[0], origin[0] + size[0], origin[1], origin[1] + size[1])
        area = _floor_area(data, extent, where)
        metadata = {k: data[k] for k in ("description", "generator") if k in data}
        return cls(name, heights, origin[0], origin[1], cell, area, metadata=metadata)

    @classmethod
    def from_array(
        cls,
        heights: np.ndarray,
        cell: float,
        origin: tuple[float, float] | None = None,
        floor_area: tuple[float, float, float, float] | None = None,
        name: str = "array",
    ) -> Floor:
        """A map from a grid of heights (for synthetic floors and tests).

        Parameters
        ----------
        heights : array (ny, nx), m
            Heights at the nodes, **row 0 at the smallest y** (not image order);
            at least 3 x 3; any size (the ``2^N + 1`` rule is for PNG files).
        cell : float, m
            Node spacing.
        origin : (x, y), m, optional
            World position of node ``[0, 0]``; default: the grid centred on (0, 0).
        floor_area : (x_min, x_max, y_min, y_max), m, optional
            Usable area; default: the whole grid.
        name : str
        """
        h = np.asarray(heights, dtype=float)
        if h.ndim != 2 or min(h.shape) < 3:
            raise MapError(f"floor {name}: heights must be a 2-D grid of at least 3 x 3 nodes, got shape {h.shape}")
        if origin is None:
            origin = (-(h.shape[1] - 1) * cell / 2.0, -(h.shape[0] - 1) * cell / 2.0)
        extent = (origin[0], origin[0] + (h.shape[1] - 1) * cell, origin[1], origin[1] + (h.shape[0] - 1) * cell)
        area = extent if floor_area is None else _floor_area({"floor_area": list(floor_area)}, extent, f"floor {name}")
        return cls(name, h, origin[0], origin[1], cell, area)

    # ------------------------------------------------------------------ geometry
    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` the map covers, m; infinite for a flat floor."""
        if self.is_flat:
            return (-math.inf, math.inf, -math.inf, math.inf)
        ny, nx = self.heights.shape
        return (self.x0, self.x0 + (nx - 1) * self.cell, self.y0, self.y0 + (ny - 1) * self.cell)

    @property
    def shape(self) -> tuple[int, int]:
        """Grid size ``(ny, nx)``."""
        return self.heights.shape

    def node_coordinates(self) -> tuple[np.ndarray, np.ndarray]:
        """World coordinates of the grid nodes: ``x`` (nx,) and ``y`` (ny,), m."""
        ny, nx = self.heights.shape
        return self.x0 + self.cell * np.arange(nx), self.y0 + self.cell * np.arange(ny)

    def relief(self) -> float:
        """Peak-to-peak height over the grid nodes inside :attr:`floor_area`, m."""
        if self.is_flat:
            return 0.0
        x, y = self.node_coordinates()
        xa, xb, ya, yb = self.floor_area
        sub = self.heights[np.ix_((y >= ya) & (y <= yb), (x >= xa) & (x <= xb))]
        return float(sub.max() - sub.min()) if sub.size else 0.0

    def kernel_data(self) -> tuple[bool, np.ndarray, float, float, float]:
        """``(flat, heights, x0, y0, cell)``: the leading arguments of
        :func:`floor_wrench_at` (and, without ``flat``, of :func:`height_gradient_at`)
        for compiled code. ``heights`` is float64, C-contiguous, read-only, row 0 at
        ``y0``."""
        return (self.is_flat, self.heights, self.x0, self.y0, self.cell)

    # ------------------------------------------------------------------ queries
    def height(self, points: np.ndarray) -> np.ndarray:
        """Floor height at world points.

        Parameters
        ----------
        points : array (..., 2), m

        Returns
        -------
        array (...), m

        Raises
        ------
        OutOfMapError
            A point lies outside :attr:`extent`.
        """
        return self._sample(points)[..., 0]

    def gradient(self, points: np.ndarray) -> np.ndarray:
        """Floor slope ``(dh/dx, dh/dy)`` (m/m) at world points (..., 2) -> (..., 2).

        Raises
        ------
        OutOfMapError
            A point lies outside :attr:`extent`.
        """
        return self._sample(points)[..., 1:]

    def wrench(self, state: np.ndarray, platform: Platform) -> np.ndarray:
        """World wrench ``[F_x, F_y, M_z]`` (N, N, N m) the floor exerts on the platform
        (:func:`floor_push_at`: through its centre of mass, ``M_z`` about the marker).

        Parameters
        ----------
        state : array (7,) or (K, 7)
            Platform state(s); only ``x, y, theta`` (the first three entries) are used.
        platform : Platform
            Supplies ``bearing_positions`` (n_b, 2), ``mass`` and ``center_of_mass``.

        Returns
        -------
        array (3,) or (K, 3)

        Raises
        ------
        OutOfMapError
            An air bearing lies outside :attr:`extent`.
        """
        s = np.asarray(state, dtype=float)
        if s.ndim not in (1, 2) or s.shape[-1] < 3:
            raise ValueError(f"state must have shape (7,) or (K, 7) (x, y, theta first), got {s.shape}")
        poses = np.array(s.reshape(-1, s.shape[-1])[:, :3], dtype=np.float64, order="C")
        bearings = np.array(platform.bearing_positions, dtype=np.float64, order="C")
        com_x, com_y = (float(v) for v in platform.center_of_mass)
        out = _wrench_many(self.is_flat, self.heights, self.x0, self.y0, self.cell, bearings, float(platform.mass),
                           com_x, com_y, poses)
        bad = np.flatnonzero(~np.isfinite(out).all(axis=1))
        if bad.size:
            x, y, th = poses[bad[0]]
            c, sn = math.cos(th), math.sin(th)
            world = np.array([[x + c * bx - sn * by, y + sn * bx + c * by] for bx, by in bearings])
            raise OutOfMapError(
                f"floor {self.name}: at pose (x={x:.4g} m, y={y:.4g} m, theta={th:.4g} rad) an air bearing is "
                f"outside the map (bearings at {np.round(world, 4).tolist()}); the map covers "
                f"{_fmt_extent(self.extent)}; keep the platform on the map or use a larger map"
            )
        return out.reshape(s.shape[:-1] + (3,))

    def _sample(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=float)
        if p.ndim == 0 or p.shape[-1] != 2:
            raise ValueError(f"points must have shape (..., 2) (world x, y in m), got {p.shape}")
        flat_pts = np.array(p.reshape(-1, 2), dtype=np.float64, order="C")
        if not np.all(np.isfinite(flat_pts)):
            raise ValueError(f"floor {self.name}: points must be finite, got {flat_pts[~np.isfinite(flat_pts).all(1)][0]}")
        out = _sample_many(self.is_flat, self.heights, self.x0, self.y0, self.cell, flat_pts)
        bad = np.flatnonzero(np.isnan(out[:, 0]))
        if bad.size:
            x, y = flat_pts[bad[0]]
            raise OutOfMapError(
                f"floor {self.name}: point ({x:.6g}, {y:.6g}) m is outside the map, which covers "
                f"{_fmt_extent(self.extent)}; query inside it or use a larger map"
            )
        return out.reshape(p.shape[:-1] + (3,))

    # ------------------------------------------------------------------ saving
    def save(
        self,
        png_path: str | Path,
        *,
        bits: int = 16,
        height_range: tuple[float, float] | None = None,
        metadata: dict | None = None,
        comment: str = "",
    ) -> tuple[Path, Path]:
        """Write the map as a grayscale PNG and a YAML beside it (same stem).

        Parameters
        ----------
        png_path : path
        bits : 8 or 16
            Gray levels ``2^bits``; 16 bits quantise 1 mm into 15 nm steps.
        height_range : (h_black, h_white), m, optional
            Must contain every height; default: the grid's min and max.
        metadata : dict, optional
            ``description`` and/or ``generator`` entries for the YAML; default: this
            floor's own metadata.
        comment : str
            Written at the top of the YAML, each line prefixed with ``#``.

        Returns
        -------
        (png_path, yaml_path)

        The grid must be square with side ``2^N + 1`` (the Gazebo convention).
        """
        from PIL import Image

        if self.is_flat:
            raise MapError("the flat floor has no map to save; build one with Floor.from_array")
        n = self.heights.shape[0]
        if self.heights.shape != (n, n) or not _is_pow2_plus_1(n):
            raise MapError(f"floor {self.name}: only square grids with side 2^N+1 can be saved, got {self.heights.shape}")
        if bits not in (8, 16):
            raise MapError(f"bits must be 8 or 16, got {bits}")
        lo, hi = (float(self.heights.min()), float(self.heights.max())) if height_range is None else height_range
        if not hi > lo:
            hi = lo + 1e-6
        if self.heights.min() < lo - 1e-12 or self.heights.max() > hi + 1e-12:
            raise MapError(
                f"height_range {[lo, hi]} does not contain the heights "
                f"[{self.heights.min():.6g}, {self.heights.max():.6g}] m; widen it"
            )
        full = (1 << bits) - 1
        levels = np.clip(np.rint((self.heights[::-1, :] - lo) / (hi - lo) * full), 0, full)
        png_path = Path(png_path)
        yaml_path = png_path.with_suffix(".yaml")
        Image.fromarray(levels.astype(np.uint16 if bits == 16 else np.uint8)).save(png_path)
        size = (n - 1) * self.cell
        data: dict[str, Any] = {
            "image": png_path.name,
            "size": [round(size, 12), round(size, 12)],
            "height_range": [lo, hi],
            "origin": [self.x0, self.y0],
            "floor_area": list(self.floor_area),
        }
        extra = self.metadata if metadata is None else metadata
        unknown = sorted(set(extra) - {"description", "generator"})
        if unknown:
            raise MapError(f"metadata: unknown key(s) {unknown}; allowed: ['description', 'generator']")
        data.update(extra)
        header = "".join(f"# {line}".rstrip() + "\n" for line in comment.splitlines())
        yaml_path.write_text(header + yaml.safe_dump(data, sort_keys=False, default_flow_style=None))
        return png_path, yaml_path


# ---------------------------------------------------------------------- analysis helpers
def local_maximum(floor: Floor, centre: tuple[float, float], radius: float) -> tuple[float, float, float] | None:
    """The highest grid node within ``radius`` (m) of ``centre``, as ``(x, y, h)``, if
    it is a true local maximum: higher than every node on the disc's rim (the outer
    two cells), so the floor rises to it from all sides. ``None`` otherwise."""
    return _extremum(floor, centre, radius, 1.0)


def local_minimum(floor: Floor, centre: tuple[float, float], radius: float) -> tuple[float, float, float] | None:
    """The lowest grid node within ``radius`` (m) of ``centre``, as ``(x, y, h)``, if it
    is lower than every node on the disc's rim; ``None`` otherwise."""
    return _extremum(floor, centre, radius, -1.0)


def _extremum(floor: Floor, centre: tuple[float, float], radius: float, sign: float):
    if floor.is_flat:
        return None
    x, y = floor.node_coordinates()
    xx, yy = np.meshgrid(x, y)
    r = np.hypot(xx - centre[0], yy - centre[1])
    inside = r <= radius
    rim = inside & (r > radius - 2.0 * floor.cell)
    if not inside.any() or not rim.any():
        return None
    v = sign * floor.heights
    k = np.argmax(np.where(inside, v, -np.inf))
    j, i = np.unravel_index(k, v.shape)
    if not v[j, i] > v[rim].max():
        return None
    return float(x[i]), float(y[j]), float(floor.heights[j, i])


# ---------------------------------------------------------------------- file helpers
SHIPPED_FLOORS = ("default", "paperlike")
"""Names of the maps in ``data/floors`` (made by ``scripts/make_default_floor.py``)."""


@functools.lru_cache(maxsize=len(SHIPPED_FLOORS))
def _shipped_floor(name: str) -> Floor:
    ref = resources.files("flatfloor") / "data" / "floors" / f"{name}_floor.png"
    with resources.as_file(ref) as png:
        loaded = Floor.from_file(png)
    return Floor(name, loaded.heights, loaded.x0, loaded.y0, loaded.cell, loaded.floor_area,
                 metadata=loaded.metadata)


def _read_yaml(yaml_path: Path) -> dict:
    try:
        text = yaml_path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise MapError(f"map YAML {yaml_path}: not a text (UTF-8) YAML file ({exc.reason}); give the map's YAML") from exc
    except OSError as exc:
        raise MapError(
            f"map YAML {yaml_path}: cannot be read ({exc.strerror}); write one with 'size' and 'height_range'"
        ) from exc
    try:
        data = safe_load(text)
    except yaml.YAMLError as exc:
        raise MapError(f"map YAML {yaml_path}: not valid YAML ({exc})") from exc
    if not isinstance(data, dict):
        raise MapError(f"map YAML {yaml_path}: expected a mapping with keys size, height_range, ...")
    unknown = sorted(set(data) - set(_YAML_KEYS))
    if unknown:
        raise MapError(f"map YAML {yaml_path}: unknown key(s) {unknown}; allowed: {list(_YAML_KEYS)}")
    return data


def _read_png(png_path: Path) -> tuple[np.ndarray, float]:
    """Gray levels (n, n) as float, image order, and the full-scale level (255 or 65535)."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(png_path) as img:
            img.load()
            fmt, mode, (w, h) = img.format, img.mode, img.size
            if fmt != "PNG":
                raise MapError(f"map {png_path}: is a {fmt} image, not a PNG; save it as a grayscale PNG")
            if h != w:
                raise MapError(f"map {png_path}: is {w} x {h} px; a map must be square (side 2^N+1, e.g. 513 x 513)")
            if not _is_pow2_plus_1(w):
                raise MapError(
                    f"map {png_path}: is {w} x {h} px; the side must be 2^N+1 px with N >= 1 "
                    "(e.g. 257, 513, 1025); resample it"
                )
            if mode in _GRAYSCALE_MODES:
                full = _GRAYSCALE_MODES[mode]
                levels = np.asarray(img.convert("L") if mode == "1" else img).astype(float)
            else:
                rgba = np.asarray(img.convert("RGBA"))
                gray = (rgba[..., 0] == rgba[..., 1]).all() and (rgba[..., 1] == rgba[..., 2]).all()
                if not gray or (rgba[..., 3] != 255).any():
                    raise MapError(
                        f"map {png_path}: is a colour image (mode {mode}); save it as an 8- or 16-bit grayscale PNG"
                    )
                full = 255
                levels = rgba[..., 0].astype(float)
    except MapError:
        raise
    except UnidentifiedImageError as exc:
        raise MapError(f"map {png_path}: not a PNG image (cannot be decoded); pass a grayscale PNG") from exc
    except OSError as exc:
        raise MapError(f"map {png_path}: cannot be read ({exc}); pass an existing grayscale PNG") from exc
    if levels.max(initial=0) > full:
        raise MapError(f"map {png_path}: gray levels exceed {full}; save it as an 8- or 16-bit grayscale PNG")
    return levels, float(full)


def _is_pow2_plus_1(n: int) -> bool:
    m = n - 1
    return m >= 2 and (m & (m - 1)) == 0


def _pair(data: dict, key: str, where: str) -> tuple[float, float] | None:
    """``data[key]`` as two finite numbers, or None when absent."""
    if key not in data or data[key] is None:
        return None
    value = data[key]
    if not isinstance(value, (list, tuple)) or len(value) != 2 or not all(is_number(v) for v in value):
        raise MapError(f"{where}: '{key}' must be a list of two finite numbers (m), got {value!r}")
    return float(value[0]), float(value[1])


def _required_pair(data: dict, key: str, where: str) -> tuple[float, float]:
    """``data[key]`` as two finite numbers; refuses a missing key."""
    pair = _pair(data, key, where)
    if pair is None:
        raise MapError(f"{where}: '{key}' is missing; add '{key}: [a, b]' (m)")
    return pair


def _floor_area(data: dict, extent: tuple, where: str) -> tuple[float, float, float, float]:
    value = data.get("floor_area")
    if value is None:
        return tuple(extent)
    if not isinstance(value, (list, tuple)) or len(value) != 4 or not all(is_number(v) for v in value):
        raise MapError(f"{where}: 'floor_area' must be [x_min, x_max, y_min, y_max] (m), got {value!r}")
    xa, xb, ya, yb = (float(v) for v in value)
    if not (xa < xb and ya < yb):
        raise MapError(f"{where}: 'floor_area' must have x_min < x_max and y_min < y_max, got {list(value)}")
    tol = 1e-9 * max(1.0, *(abs(e) for e in extent))
    if xa < extent[0] - tol or xb > extent[1] + tol or ya < extent[2] - tol or yb > extent[3] + tol:
        raise MapError(
            f"{where}: 'floor_area' {list(value)} is not inside the map extent {_fmt_extent(extent)}; "
            "shrink it or fix 'origin'/'size'"
        )
    return (xa, xb, ya, yb)


def _fmt_extent(extent: tuple) -> str:
    return f"x in [{extent[0]:.4g}, {extent[1]:.4g}] m, y in [{extent[2]:.4g}, {extent[3]:.4g}] m"

"""Videos of a run folder: the platform replayed in a MuJoCo scene, rendered offscreen.

No physics runs here: each frame sets the joints from the logged series and draws.

The scene (paper Figs. 1-3)
---------------------------
- the stack as in Fig. 1: one cylinder per ``platform.modules`` entry (ACROBAT blue,
  SATSIM green, RECAP red; sizes and colours from the platform file), a single grey
  cylinder if the platform lists none;
- one small box per thruster at its mount, at mid-height of the thruster module
  (SATSIM, the second module), with an orange plume along the exhaust (opposite to the
  force on the platform) shown while the valve is open. A frame stands for
  ``speedup / fps`` seconds of the run (1/3 s at 10x and 30 fps), longer than a
  0.1 s pulse, so a plume is drawn when the valve was open at any time since the
  previous frame;
- the reaction wheel as a dark disc with a white stripe on top of the stack, turned by
  the rotor angle ``integral of omega_rw`` (relative to the body; at high wheel speed
  the stripe aliases, as any film of a spinning wheel does);
- the floor coloured by height (blue low, red high, like Fig. 3) on a heightfield whose
  relief is exaggerated (default: to 4 cm peak-to-peak; the factor is written on every
  frame); the stack rides on the exaggerated surface. A flat floor is a grey grid;
- the reference path (``x_ref``, black) and the ground track so far (``x_true``, magenta).

Cameras: ``top`` (straight down on the whole path, x to the right, y up), ``follow``
(tracks the platform from behind and above), ``oblique`` (fixed, the whole path at
35 deg elevation).

OpenGL
------
Rendering needs an offscreen OpenGL context. Unless ``MUJOCO_GL`` is set, EGL is tried
first, then OSMesa (software), each in a short-lived subprocess so a failing backend
cannot break this process; :class:`RenderError` says what to install when none works.
"""

from __future__ import annotations

import functools
import io
import math
import os
import subprocess
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np

from flatfloor.core.errors import FlatfloorError
from flatfloor.io.runfolder import RunFolder, record_outputs
from flatfloor.io.runmodel import run_floor, run_platform
from flatfloor.model.floor import Floor
from flatfloor.model.platform import Platform, StackModule
from flatfloor.sim.mujoco_plant import platform_mjcf

if TYPE_CHECKING:
    from PIL.ImageFont import FreeTypeFont, ImageFont

__all__ = ["RenderError", "RenderOptions", "RunScene", "gl_backend", "render_run", "render_frames", "CAMERAS"]

CAMERAS = ("top", "follow", "oblique")
"""Camera names accepted by :class:`RenderOptions`."""

_BACKENDS = ("egl", "osmesa")
_INSTALL_HINT = {
    "egl": "apt-get install libegl1 libgl1 libgles2 (Mesa EGL; works without a display)",
    "osmesa": "apt-get install libosmesa6 (Mesa software rendering)",
}
_PLUME_RGBA = (1.0, 0.55, 0.1, 0.75)
_FLOOR_GAP = 0.002  # m: paths drawn this far above the (exaggerated) surface
_PATH_TOL = 0.003  # m: drawn paths stay this close to the logged ones
_HFIELD_NODES = 160  # nodes along the longer side of the drawn floor surface


class RenderError(FlatfloorError, RuntimeError):
    """A video cannot be rendered (no OpenGL backend, bad options, encoder failure)."""


# ---------------------------------------------------------------------- OpenGL backend
_PROBE = """
import mujoco
m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom type="sphere" size="0.1"/></worldbody></mujoco>')
r = mujoco.Renderer(m, 32, 32)
d = mujoco.MjData(m)
mujoco.mj_forward(m, d)
r.update_scene(d)
assert r.render().shape == (32, 32, 3)
r.close()
"""


def _probe(backend: str) -> str | None:
    """None if ``backend`` renders in a fresh interpreter, else the reason it fails."""
    env = {**os.environ, "MUJOCO_GL": backend}
    env.pop("PYOPENGL_PLATFORM", None)
    try:
        proc = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return str(exc)
    if proc.returncode == 0:
        return None
    lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
    return lines[-1] if lines else f"exit code {proc.returncode}"


@functools.lru_cache(maxsize=1)
def gl_backend() -> str:
    """Choose the OpenGL backend for offscreen rendering, once per process.

    ``MUJOCO_GL`` is used as set; otherwise EGL, then OSMesa, is probed and the first
    that works is put into ``MUJOCO_GL`` (before :mod:`mujoco` picks its backend).

    Returns
    -------
    str
        ``"egl"``, ``"osmesa"`` or the user's ``MUJOCO_GL``.

    Raises
    ------
    RenderError
        No backend works; the message names the packages to install.
    """
    import importlib
    import importlib.util

    for module, package in (("mujoco", "mujoco"), ("imageio_ffmpeg", "imageio-ffmpeg")):
        if importlib.util.find_spec(module) is None:
            raise RenderError(f"{package} is not installed; rendering needs the 'viz' extra: pip install -e '.[viz]'")
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    if not chosen:
        reasons = {}
        for backend in _BACKENDS:
            reason = _probe(backend)
            if reason is None:
                chosen = backend
                break
            reasons[backend] = reason
        else:
            detail = "; ".join(f"{b}: {r}" for b, r in reasons.items())
            hints = " or ".join(_INSTALL_HINT[b] for b in _BACKENDS)
            raise RenderError(
                f"no OpenGL backend for offscreen rendering works ({detail}); install one: {hints}, "
                f"or set MUJOCO_GL to a backend that works on this machine"
            )
        os.environ["MUJOCO_GL"] = chosen
    if "mujoco.rendering.classic.gl_context" in sys.modules:
        # mujoco was imported before the choice (e.g. by MujocoPlant): let it re-read MUJOCO_GL.
        importlib.reload(sys.modules["mujoco.rendering.classic.gl_context"])
    return chosen


def _mujoco():
    gl_backend()
    import mujoco

    return mujoco


# ---------------------------------------------------------------------- options
@dataclass(frozen=True)
class RenderOptions:
    """How to render a run.

    Attributes
    ----------
    camera : str
        One of :data:`CAMERAS`.
    speedup : float
        Run seconds per video second (10 = ten times faster than real time).
    width, height : int
        Frame size in pixels; even (H.264 with yuv420p needs even sizes).
    fps : float
        Video frames per second.
    relief_height : float
        Peak-to-peak height (m) the floor's relief is exaggerated to on screen.
    t_start, t_end : float or None
        Part of the run to show (s); default all of it.
    shadows : bool
        Cast shadows (about twice the time a frame with software OpenGL).
    """

    camera: str = "top"
    speedup: float = 10.0
    width: int = 640
    height: int = 480
    fps: float = 30.0
    relief_height: float = 0.04
    t_start: float | None = None
    t_end: float | None = None
    shadows: bool = False

    def __post_init__(self) -> None:
        if self.camera not in CAMERAS:
            raise RenderError(f"camera must be one of {list(CAMERAS)}, got {self.camera!r}")
        for name in ("width", "height"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 16 or v % 2:
                raise RenderError(f"{name} must be an even number of pixels >= 16 (H.264 needs even sizes), got {v!r}")
        if not (self.speedup > 0 and math.isfinite(self.speedup)):
            raise RenderError(f"speedup must be a positive factor (e.g. 10), got {self.speedup}")
        if not (self.fps > 0 and math.isfinite(self.fps)):
            raise RenderError(f"fps must be a positive frame rate (e.g. 30), got {self.fps}")
        if not self.relief_height > 0:
            raise RenderError(f"relief_height must be a positive height in m (e.g. 0.04), got {self.relief_height}")


# ---------------------------------------------------------------------- the scene
def _rotor_angle(t: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Trapezoidal integral of ``omega`` over ``t``, from 0."""
    if t.size < 2:
        return np.zeros_like(t)
    return np.concatenate([[0.0], np.cumsum(0.5 * (omega[1:] + omega[:-1]) * np.diff(t))])


def _downsample(n: int, limit: int) -> np.ndarray:
    """At most ``limit + 1`` sample indices from ``0 .. n-1``, first and last included."""
    if n <= limit + 1:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, limit + 1).round().astype(int))


def _simplify(points: np.ndarray, tol: float, limit: int = 400) -> np.ndarray:
    """Indices of a polyline's points that keep it within ``tol`` (m) of the original
    (Ramer-Douglas-Peucker), at most about ``limit``; first and last included.

    Every drawn segment is a geom, and with software OpenGL each costs ~0.05 ms a
    frame: a 0.5 m circle needs ~30 segments at 3 mm, not one per sample.
    """
    base = _downsample(len(points), 4000)
    p = points[base]
    keep = np.zeros(len(p), dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, len(p) - 1)]
    while stack:
        a, b = stack.pop()
        if b <= a + 1:
            continue
        seg = p[b] - p[a]
        rel = p[a + 1 : b] - p[a]
        length = math.hypot(*seg)
        if length < 1e-12:
            dist = np.hypot(rel[:, 0], rel[:, 1])
        else:
            dist = np.abs(seg[0] * rel[:, 1] - seg[1] * rel[:, 0]) / length
        k = int(np.argmax(dist))
        if dist[k] > tol:
            keep[a + 1 + k] = True
            stack += [(a, a + 1 + k), (a + 1 + k, b)]
    idx = base[keep]
    if len(idx) > limit + 1:
        idx = idx[_downsample(len(idx), limit)]
    return idx


def _floor_texture(heights: np.ndarray) -> bytes:
    """PNG of ``heights`` (row 0 at the smallest y) coloured with 'jet' (Fig. 3)."""
    from matplotlib import colormaps
    from PIL import Image

    lo, hi = float(heights.min()), float(heights.max())
    norm = (heights - lo) / (hi - lo) if hi > lo else np.zeros_like(heights)
    rgb = (colormaps["jet"](norm)[..., :3] * 255).astype(np.uint8)
    buf = io.BytesIO()
    Image.fromarray(rgb[::-1]).save(buf, format="PNG")  # PNG row 0 is the largest y
    return buf.getvalue()


class RunScene:
    """A MuJoCo scene of a run, drawn frame by frame at given run times.

    Parameters
    ----------
    series : mapping
        The run's series (see :mod:`flatfloor.io.runfolder`): ``t``, ``x_true``,
        ``valves`` and optionally ``x_ref``.
    platform : Platform
    floor : Floor
    options : RenderOptions

    Notes
    -----
    Call :meth:`frame` with increasing times; :meth:`close` frees the GL context.
    """

    def __init__(self, series: dict[str, np.ndarray], platform: Platform, floor: Floor,
                 options: RenderOptions | None = None) -> None:
        self.options = options or RenderOptions()
        mj = _mujoco()
        self._mj = mj
        self.platform = platform
        self.floor = floor
        self.t = np.asarray(series["t"], dtype=float)
        self.x = np.asarray(series["x_true"], dtype=float)
        self.valves = np.asarray(series["valves"], dtype=bool)
        self.x_ref = np.asarray(series["x_ref"], dtype=float) if "x_ref" in series else None
        if self.valves.ndim != 2 or self.valves.shape[1] != platform.n_thrusters:
            raise RenderError(
                f"the run's valves series has shape {self.valves.shape}, but its platform has "
                f"{platform.n_thrusters} thrusters; the config's platform does not match the series"
            )
        self.phi = _rotor_angle(self.t, self.x[:, 6])
        self._prev_t: float | None = None

        pts = self.x[:, :2] if self.x_ref is None else np.concatenate([self.x[:, :2], self.x_ref[:, :2]])
        self._bbox = (pts.min(axis=0), pts.max(axis=0))
        self._setup_floor()
        xml, assets = self._mjcf()
        try:
            self.model = mj.MjModel.from_xml_string(xml, assets=assets)
        except ValueError as exc:  # a bug here, not a user error; say where
            raise RenderError(f"the render scene does not compile: {exc}") from exc
        m = self.model
        if self._hfield is not None:
            m.hfield_data[:] = self._hfield.ravel()
        self.data = mj.MjData(m)
        name = lambda kind, n: mj.mj_name2id(m, kind, n)  # noqa: E731
        self._body = name(mj.mjtObj.mjOBJ_BODY, "platform")
        self._plumes = np.array([name(mj.mjtObj.mjOBJ_GEOM, f"plume{i}") for i in range(platform.n_thrusters)])
        self._trail = np.array([name(mj.mjtObj.mjOBJ_GEOM, f"trail{k}") for k in range(len(self._trail_t))], dtype=int)
        o = self.options
        try:
            self.renderer = mj.Renderer(m, o.height, o.width, max_geom=m.ngeom + 100)
        except Exception as exc:  # the GL stack fails in many ways; report what and why
            raise RenderError(
                f"cannot open an offscreen OpenGL context with MUJOCO_GL={os.environ.get('MUJOCO_GL')!r} "
                f"({type(exc).__name__}: {exc}); install EGL (apt-get install libegl1) or OSMesa "
                f"(apt-get install libosmesa6), or set MUJOCO_GL"
            ) from exc
        self._option = mj.MjvOption()
        self.renderer.scene.flags[mj.mjtRndFlag.mjRND_SHADOW] = bool(o.shadows)
        self.camera = self._make_camera()
        self._font: FreeTypeFont | ImageFont | None = None

    # ------------------------------------------------------------------ building
    def _setup_floor(self) -> None:
        """Crop the map to the floor area (plus margin) and choose the exaggeration."""
        fl = self.floor
        self._hfield = None
        self.relief_scale = 1.0
        if fl.is_flat:
            xa, xb, ya, yb = fl.floor_area
            lo, hi = self._bbox
            self._floor_box = (min(xa, lo[0] - 1), max(xb, hi[0] + 1), min(ya, lo[1] - 1), max(yb, hi[1] + 1))
            self._h0 = 0.0
            return
        x, y = fl.node_coordinates()
        xa, xb, ya, yb = fl.floor_area
        m = 0.5
        ix = np.flatnonzero((x >= xa - m) & (x <= xb + m))
        iy = np.flatnonzero((y >= ya - m) & (y <= yb + m))
        h = fl.heights[np.ix_(iy, ix)]
        self._floor_box = (x[ix[0]], x[ix[-1]], y[iy[0]], y[iy[-1]])
        self._h0 = float(h.min())
        relief = float(h.max() - h.min())
        self.relief_scale = self.options.relief_height / relief if relief > 0 else 1.0
        self._hfield_range = relief * self.relief_scale
        self._texture = _floor_texture(h)  # colour at full resolution
        # Geometry on a coarser grid (triangles cost time with software OpenGL); the
        # surface is drawn and queried from these same nodes.
        step = max(1, int(math.ceil(max(h.shape) / _HFIELD_NODES)))
        gy = np.unique(np.append(np.arange(0, h.shape[0], step), h.shape[0] - 1))
        gx = np.unique(np.append(np.arange(0, h.shape[1], step), h.shape[1] - 1))
        coarse = h[np.ix_(gy, gx)]
        self._grid_x, self._grid_y = x[ix][gx], y[iy][gy]
        self._grid_z = (coarse - self._h0) * self.relief_scale
        self._hfield = (coarse - self._h0) / relief if relief > 0 else np.zeros_like(coarse)

    def surface_z(self, points: np.ndarray, *, upper: bool = False) -> np.ndarray:
        """Height of the drawn (exaggerated) floor at world points (..., 2), m.

        Bilinear between the drawn grid's nodes; with ``upper`` the highest of the
        cell's four nodes, which no triangle of the drawn surface exceeds (for paths
        that must not sink into it).
        """
        p = np.asarray(points, dtype=float)
        if self.floor.is_flat:
            return np.zeros(p.shape[:-1])
        gx, gy, gz = self._grid_x, self._grid_y, self._grid_z
        px = np.clip(p[..., 0], gx[0], gx[-1])
        py = np.clip(p[..., 1], gy[0], gy[-1])
        i = np.clip(np.searchsorted(gx, px, side="right") - 1, 0, gx.size - 2)
        j = np.clip(np.searchsorted(gy, py, side="right") - 1, 0, gy.size - 2)
        z00, z01, z10, z11 = gz[j, i], gz[j, i + 1], gz[j + 1, i], gz[j + 1, i + 1]
        if upper:
            return np.maximum(np.maximum(z00, z01), np.maximum(z10, z11))
        u = (px - gx[i]) / (gx[i + 1] - gx[i])
        v = (py - gy[j]) / (gy[j + 1] - gy[j])
        return (1 - v) * ((1 - u) * z00 + u * z01) + v * ((1 - u) * z10 + u * z11)

    def _mjcf(self) -> tuple[str, dict[str, bytes]]:
        p, o = self.platform, self.options
        f = lambda v: repr(float(v))  # noqa: E731
        mods = list(p.modules)
        if not mods:
            radius = max(0.2, float(np.hypot(*p.bearing_positions.T).max()) + 0.1)
            mods = [StackModule("platform", p.mass, p.inertia, 0.5, radius, (0.6, 0.6, 0.6))]
        vis = []
        z = 0.0
        for k, mod in enumerate(mods):
            r, g, b = mod.color
            vis.append(f'<geom name="module{k}" type="cylinder" size="{f(mod.radius)} {f(mod.height / 2)}" '
                       f'pos="0 0 {f(z + mod.height / 2)}" rgba="{f(r)} {f(g)} {f(b)} 1" contype="0" conaffinity="0"/>')
            z += mod.height
        top = z
        # Thrusters live in the second module (SATSIM) when there is one.
        tm = 1 if len(mods) > 1 else 0
        z_thr = sum(m.height for m in mods[:tm]) + mods[tm].height / 2
        rim = max(m.radius for m in mods)
        for i, t in enumerate(p.thrusters):
            px, py = t.position
            dx, dy = t.direction
            rad = math.hypot(px, py)
            ox, oy = (px / rad, py / rad) if rad > 0 else (0.0, 0.0)
            out = max(rim - rad, 0.0) + 0.035  # push the box out to the rim
            bx, by = px + ox * out, py + oy * out
            yaw = math.atan2(dy, dx)
            vis.append(f'<geom name="thruster{i}" type="box" size="0.035 0.025 0.025" pos="{f(bx)} {f(by)} {f(z_thr)}" '
                       f'euler="0 0 {f(yaw)}" rgba="0.75 0.75 0.78 1" contype="0" conaffinity="0"/>')
            # The exhaust leaves against the force on the platform.
            ex0, ey0 = bx - dx * 0.035, by - dy * 0.035
            ex1, ey1 = bx - dx * 0.30, by - dy * 0.30
            vis.append(f'<geom name="plume{i}" type="capsule" size="0.022" fromto="{f(ex0)} {f(ey0)} {f(z_thr)} '
                       f'{f(ex1)} {f(ey1)} {f(z_thr)}" rgba="{" ".join(map(f, _PLUME_RGBA[:3]))} 0" '
                       f'contype="0" conaffinity="0"/>')
        rw = min(0.15, 0.45 * rim)
        rotor = (f'<geom name="wheel" type="cylinder" size="{f(rw)} 0.012" pos="0 0 {f(top + 0.014)}" '
                 f'rgba="0.12 0.12 0.14 1" contype="0" conaffinity="0"/>'
                 f'<geom name="wheel_mark" type="box" size="{f(rw * 0.95)} 0.018 0.004" pos="0 0 {f(top + 0.028)}" '
                 f'rgba="0.95 0.95 0.95 1" contype="0" conaffinity="0"/>')
        # A heading mark on top of the body: a short yellow bar along body +x.
        vis.append(f'<geom name="heading" type="box" size="{f(0.5 * rim)} 0.012 0.003" pos="{f(0.5 * rim)} 0 {f(top + 0.003)}" '
                   f'rgba="1 0.9 0.1 1" contype="0" conaffinity="0"/>')

        world = []
        assets_xml: list[str] = []  # no skybox: it costs ~8 ms a frame with software OpenGL
        assets: dict[str, bytes] = {}
        xa, xb, ya, yb = self._floor_box
        cx, cy, rx, ry = (xa + xb) / 2, (ya + yb) / 2, (xb - xa) / 2, (yb - ya) / 2
        if self._hfield is None:
            assets_xml.append('<texture name="grid" type="2d" builtin="checker" rgb1="0.55 0.55 0.58" '
                              'rgb2="0.45 0.45 0.48" width="512" height="512" mark="edge" markrgb="0.3 0.3 0.3"/>')
            assets_xml.append(f'<material name="floor" texture="grid" texrepeat="{f(2 * rx)} {f(2 * ry)}"/>')
            world.append(f'<geom name="floor" type="box" size="{f(rx)} {f(ry)} 0.01" pos="{f(cx)} {f(cy)} -0.01" '
                         'material="floor" contype="0" conaffinity="0"/>')
        else:
            ny, nx = self._hfield.shape
            assets["floor_height.png"] = self._texture
            assets_xml.append(f'<hfield name="floor" nrow="{ny}" ncol="{nx}" '
                              f'size="{f(rx)} {f(ry)} {f(max(self._hfield_range, 1e-6))} 0.05"/>')
            assets_xml.append('<texture name="floor_height" type="2d" file="floor_height.png"/>')
            assets_xml.append('<material name="floor" texture="floor_height" specular="0.1" shininess="0.1"/>')
            world.append(f'<geom name="floor" type="hfield" hfield="floor" pos="{f(cx)} {f(cy)} 0" material="floor" '
                         'contype="0" conaffinity="0"/>')
        # Reference path (black) and ground track (white, shown up to the current time).
        if self.x_ref is not None:
            idx = _simplify(self.x_ref[:, :2], _PATH_TOL)
            world += self._ribbon("ref", self.x_ref[idx, :2], "0.02 0.02 0.02 1", 0.012)
        idx = _simplify(self.x[:, :2], _PATH_TOL)
        trail = self._ribbon("trail", self.x[idx, :2], "1 0.1 0.9 0", 0.009, z_extra=0.004)
        keep = np.linalg.norm(np.diff(self.x[idx, :2], axis=0), axis=1) >= 1e-9
        self._trail_t = self.t[idx[1:]][keep]
        world += trail
        lo, hi = self._bbox
        light_at = f"{f((lo[0] + hi[0]) / 2)} {f((lo[1] + hi[1]) / 2)}"
        world.append(f'<light name="sun" pos="{light_at} 8" dir="0.15 0.25 -1" directional="true" '
                     'diffuse="0.45 0.45 0.45" castshadow="true"/>')
        xml = platform_mjcf(p, 0.01, visual="".join(vis), rotor_visual=rotor, worldbody_extra="".join(world),
                            assets="".join(assets_xml))
        size = max(o.width, o.height)
        xml = xml.replace(
            "<asset>",
            f'<visual><global offwidth="{size}" offheight="{size}"/><quality shadowsize="2048"/>'
            '<headlight ambient="0.3 0.3 0.3" diffuse="0.35 0.35 0.35" specular="0.1 0.1 0.1"/><map znear="0.01" zfar="200"/></visual><asset>',
            1,
        )
        return xml, assets

    def _ribbon(self, name: str, pts: np.ndarray, rgba: str, half_width: float, z_extra: float = 0.0) -> list[str]:
        """Flat strips (``2 half_width`` wide, 3 mm thick) joining consecutive points,
        just above the drawn floor."""
        z = self.surface_z(pts, upper=True) + _FLOOR_GAP + z_extra
        out: list[str] = []
        f = lambda v: f"{float(v):.6f}"  # noqa: E731
        for k in range(len(pts) - 1):
            a = np.array([pts[k, 0], pts[k, 1], z[k]])
            b = np.array([pts[k + 1, 0], pts[k + 1, 1], z[k + 1]])
            d = b - a
            length = float(np.linalg.norm(d))
            if length < 1e-9:
                continue
            ux = d / length
            side = np.array([-ux[1], ux[0], 0.0])
            side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-9 else np.array([0.0, 1.0, 0.0])
            c = (a + b) / 2
            out.append(f'<geom name="{name}{len(out)}" type="box" size="{f(length / 2 + half_width)} {f(half_width)} 0.0015" '
                       f'pos="{f(c[0])} {f(c[1])} {f(c[2])}" xyaxes="{" ".join(map(f, ux))} {" ".join(map(f, side))}" '
                       f'rgba="{rgba}" contype="0" conaffinity="0"/>')
        return out

    def _make_camera(self):
        mj, o = self._mj, self.options
        cam = mj.MjvCamera()
        lo, hi = self._bbox
        margin = 0.6
        half_w = (hi[0] - lo[0]) / 2 + margin
        half_h = (hi[1] - lo[1]) / 2 + margin
        centre = ((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2)
        fovy = math.radians(float(self.model.vis.global_.fovy))
        aspect = o.width / o.height
        fit = max(half_h, half_w / aspect) / math.tan(fovy / 2)
        if o.camera == "follow":
            cam.type = mj.mjtCamera.mjCAMERA_TRACKING
            cam.trackbodyid = self._body
            cam.distance = 4.0
            cam.elevation = -35.0
            cam.azimuth = 90.0
        elif o.camera == "top":
            # A map view: orthographic, so the stack's top does not loom over the path;
            # then the model's fovy is the view's height in metres.
            cam.type = mj.mjtCamera.mjCAMERA_FREE
            cam.orthographic = 1
            self.model.vis.global_.fovy = 2 * max(half_h, half_w / aspect)
            cam.lookat[:] = (centre[0], centre[1], 0.0)
            cam.distance = 10.0
            cam.elevation = -90.0
            cam.azimuth = 90.0
        else:
            cam.type = mj.mjtCamera.mjCAMERA_FREE
            cam.lookat[:] = (centre[0], centre[1], 0.4)
            cam.distance = 1.25 * fit + 1.5
            cam.elevation = -35.0
            cam.azimuth = 60.0
        return cam

    # ------------------------------------------------------------------ drawing
    def pose_at(self, t: float) -> np.ndarray:
        """``[x, y, theta, phi]`` at run time ``t``, interpolated from the series."""
        tt = self.t
        return np.array([np.interp(t, tt, self.x[:, 0]), np.interp(t, tt, self.x[:, 1]),
                         np.interp(t, tt, self.x[:, 2]), np.interp(t, tt, self.phi)])

    def valves_since(self, t: float, t_prev: float | None) -> np.ndarray:
        """Valves open at any sample in ``(t_prev, t]`` (or at ``t`` alone), n bools."""
        k1 = int(np.searchsorted(self.t, t, side="right")) - 1
        k1 = max(k1, 0)
        if t_prev is None or t_prev >= t:
            return self.valves[k1].copy()
        k0 = max(int(np.searchsorted(self.t, t_prev, side="right")), 0)
        k0 = min(k0, k1)
        return cast(np.ndarray, self.valves[k0 : k1 + 1].any(axis=0))  # 2-D in, so an array out

    def frame(self, t: float, t_prev: float | None = None, *, overlay: bool = True) -> np.ndarray:
        """Render the scene at run time ``t`` (s); returns (height, width, 3) uint8.

        ``t_prev`` is the time of the previous frame: a valve open at any time since
        then shows its plume.
        """
        mj, m, d = self._mj, self.model, self.data
        q = self.pose_at(t)
        d.qpos[:4] = q
        m.body_pos[self._body, 2] = float(self.surface_z(q[:2]))
        on = self.valves_since(t, t_prev)
        m.geom_rgba[self._plumes, 3] = np.where(on, _PLUME_RGBA[3], 0.0)
        if self._trail.size:
            m.geom_rgba[self._trail, 3] = (self._trail_t <= t + 1e-9).astype(float)
        mj.mj_forward(m, d)
        self.renderer.update_scene(d, camera=self.camera, scene_option=self._option)
        img = self.renderer.render()
        return self._overlay(img, t, q, on) if overlay else img

    def _overlay(self, img: np.ndarray, t: float, q: np.ndarray, on: np.ndarray) -> np.ndarray:
        from PIL import Image, ImageDraw, ImageFont

        if self._font is None:
            size = max(10, self.options.height // 34)
            try:
                self._font = ImageFont.load_default(size=size)
            except TypeError:  # an old Pillow without scalable default font
                self._font = ImageFont.load_default()
        im = Image.fromarray(img)
        dr = ImageDraw.Draw(im, "RGBA")
        w_rw = float(np.interp(t, self.t, self.x[:, 6]))
        lines = [
            f"t = {t:6.2f} s   ({self.options.speedup:g}x)",
            f"x = {q[0]:+.3f} m  y = {q[1]:+.3f} m  theta = {math.degrees(q[2]):+.1f} deg",
            f"wheel {w_rw:+.1f} rad/s",
        ]
        relief = ("floor: flat" if self.floor.is_flat else
                  f"floor height: blue low, red high; relief exaggerated x{self.relief_scale:.0f}")
        font = self._font
        pad = 4
        lh = font.getbbox("Ag")[3] + 3
        dr.rectangle([0, 0, im.width, pad * 2 + lh * len(lines)], fill=(0, 0, 0, 120))
        for k, text in enumerate(lines):
            dr.text((pad, pad + k * lh), text, fill=(255, 255, 255, 255), font=font)
        dr.rectangle([0, im.height - lh - 2 * pad, im.width, im.height], fill=(0, 0, 0, 120))
        dr.text((pad, im.height - lh - pad), relief + "   black: reference   magenta: track", fill=(255, 255, 255, 255),
                font=font)
        # Valve lamps, top right: lit while open.
        n = len(on)
        box = lh - 2
        x0 = im.width - pad - n * (box + 3)
        for i in range(n):
            xi = x0 + i * (box + 3)
            fill = (255, 140, 25, 255) if on[i] else (70, 70, 70, 255)
            dr.rectangle([xi, pad, xi + box, pad + box], fill=fill, outline=(200, 200, 200, 255))
        dr.text((x0, pad + box + 2), "valves", fill=(255, 255, 255, 255), font=font)
        return np.asarray(im)

    def frame_times(self) -> np.ndarray:
        """Run times of the video frames for the options' speed-up and frame rate."""
        o = self.options
        t0 = float(self.t[0]) if o.t_start is None else max(float(o.t_start), float(self.t[0]))
        t1 = float(self.t[-1]) if o.t_end is None else min(float(o.t_end), float(self.t[-1]))
        if t1 < t0:
            raise RenderError(f"t_start ({t0} s) is after t_end ({t1} s); the run spans {self.t[0]}..{self.t[-1]} s")
        step = o.speedup / o.fps
        return t0 + step * np.arange(int(math.floor((t1 - t0) / step + 1e-9)) + 1)

    def close(self) -> None:
        """Free the renderer's GL context."""
        if getattr(self, "renderer", None) is not None:
            self.renderer.close()
            self.renderer = None

    def __enter__(self) -> RunScene:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ---------------------------------------------------------------------- video files
def _ffmpeg() -> str:
    try:
        import imageio_ffmpeg
    except ImportError as exc:
        raise RenderError("imageio-ffmpeg is not installed; pip install -e '.[viz]'") from exc
    return imageio_ffmpeg.get_ffmpeg_exe()


def _mp4_to_gif(mp4: Path, gif: Path, fps: float, width: int) -> None:
    """Two-pass palette GIF from an MP4 with the bundled ffmpeg (memory stays small)."""
    exe = _ffmpeg()
    gif_fps = min(fps, 15.0)
    w = min(width, 480)
    filters = f"fps={gif_fps:g},scale={w}:-1:flags=lanczos"
    palette = gif.with_suffix(".palette.png")
    try:
        for cmd in (
            [exe, "-y", "-loglevel", "error", "-i", str(mp4), "-vf", f"{filters},palettegen", str(palette)],
            [exe, "-y", "-loglevel", "error", "-i", str(mp4), "-i", str(palette), "-lavfi",
             f"{filters}[x];[x][1:v]paletteuse", "-loop", "0", str(gif)],
        ):
            proc = subprocess.run(cmd, capture_output=True, text=True)
            if proc.returncode != 0:
                raise RenderError(f"ffmpeg could not write {gif}: {proc.stderr.strip()[-400:]}")
    finally:
        palette.unlink(missing_ok=True)


def render_run(
    run: RunFolder,
    out: str | Path | None = None,
    options: RenderOptions | None = None,
    *,
    gif: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> list[Path]:
    """Render a run folder to an H.264 MP4 (yuv420p), and optionally a GIF.

    Parameters
    ----------
    run : RunFolder
    out : path, optional
        Video file to write; default ``RUN_DIR/run.mp4``. With a ``.gif`` suffix only
        a GIF is kept.
    options : RenderOptions
    gif : bool
        Also write a GIF beside the MP4 (same stem; at most 15 fps and 480 px wide).
    progress : callable, optional
        Called as ``progress(frames_done, frames_total)`` after each frame.

    Returns
    -------
    list of Path
        The files written (MP4 first).

    Raises
    ------
    RenderError
        No OpenGL backend, bad options or an encoder failure.
    """
    options = options or RenderOptions()
    out = Path(out) if out is not None else run.path / "run.mp4"
    gif_only = out.suffix.lower() == ".gif"
    # A GIF alone is made from a temporary MP4 beside it (never a file of the user's).
    mp4 = out.with_name(f".{out.stem}.{os.getpid()}.tmp.mp4") if gif_only else out
    if mp4.suffix.lower() != ".mp4":
        raise RenderError(f"output {out}: use a .mp4 (or .gif) file name")
    if not mp4.absolute().parent.is_dir():
        raise RenderError(f"output {out}: the folder {mp4.absolute().parent} does not exist; create it first")
    gl_backend()  # checks the 'viz' extra is installed, before any work
    import imageio_ffmpeg

    platform, floor = run_platform(run), run_floor(run)
    with RunScene(run.series, platform, floor, options) as scene:
        times = scene.frame_times()
        writer = imageio_ffmpeg.write_frames(
            str(mp4), (options.width, options.height), fps=options.fps, codec="libx264", pix_fmt_in="rgb24",
            pix_fmt_out="yuv420p", quality=7, macro_block_size=2, ffmpeg_log_level="error",
            output_params=["-movflags", "+faststart"],
        )
        writer.send(None)
        if progress is not None:
            progress(0, len(times))
        try:
            prev = None
            for k, t in enumerate(times):
                writer.send(np.ascontiguousarray(scene.frame(float(t), prev)))
                prev = float(t)
                if progress is not None:
                    progress(k + 1, len(times))
        except (OSError, RuntimeError) as exc:
            raise RenderError(f"encoding {mp4} failed: {exc}") from exc
        finally:
            writer.close()
    if gif_only:
        try:
            _mp4_to_gif(mp4, out, options.fps, options.width)
        finally:
            mp4.unlink(missing_ok=True)
        record_outputs(run.path, [out])
        return [out]
    written = [mp4]
    if gif:
        gif_path = mp4.with_suffix(".gif")
        _mp4_to_gif(mp4, gif_path, options.fps, options.width)
        written.append(gif_path)
    record_outputs(run.path, written)
    return written


def render_frames(run: RunFolder, times: Sequence[float], options: RenderOptions | None = None) -> list[np.ndarray]:
    """Frames of a run at the given run times (s), without writing a video."""
    with RunScene(run.series, run_platform(run), run_floor(run), options) as scene:
        out, prev = [], None
        for t in times:
            out.append(scene.frame(float(t), prev))
            prev = float(t)
        return out

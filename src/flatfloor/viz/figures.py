"""Figures of a run folder, like the paper's Figs. 5-8, written as PNG to ``RUN_DIR/figures/``.

=================  ==========================================================  ==========
file               content                                                     paper
=================  ==========================================================  ==========
ground_track.png   true path vs reference (and estimate), start/end markers,   Figs. 6, 7
                   heading ticks, equal axes; the floor map behind it
coordinates.png    x, y, theta over time vs reference                          Figs. 6, 7
velocities.png     xdot, ydot, thetadot over time vs reference                 Fig. 6
actuation.png      wheel torque (applied, commanded), wheel speed with its     Fig. 8
                   limits, thruster valve states as an n-row raster
floor_push.png     the floor's force and torque over time (when nonzero)       -
plan.png           a planned trajectory: ground track with knots, positions,   Fig. 5
                   velocities, continuous actuation (:func:`plot_plan`)
=================  ==========================================================  ==========

Only series present in the run are drawn (``x_ref``, ``x_est``, ``u_cmd`` are
optional). The run figures and the plan figure are laid out by
:class:`flatfloor.viz.layout.MarginLayout` (fixed gaps, measured y-side margins and
legends beside the axes: 0.7-0.8x the CPU of constrained layout to make, lay out and
draw, docs/runs.md). Built on :class:`matplotlib.figure.Figure` directly (no pyplot,
no global state): the Agg canvas renders it whatever backend the session uses, and
nothing is left open.
"""

from __future__ import annotations

import json
import math
from collections.abc import Collection, Mapping
from io import BytesIO
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from flatfloor.core.errors import ConfigError, FlatfloorError
from flatfloor.io.runfolder import RunFolder, record_outputs
from flatfloor.io.runmodel import run_floor, run_platform
from flatfloor.model.floor import Floor
from flatfloor.model.platform import Platform
from flatfloor.viz.layout import MarginLayout

__all__ = [
    "envelope",
    "plot_run",
    "run_figure_names",
    "plot_plan",
    "ground_track_figure",
    "coordinates_figure",
    "velocities_figure",
    "actuation_figure",
    "floor_push_figure",
    "plan_figure",
    "plan_inputs",
    "plan_png",
    "same_plan_inputs",
    "valve_intervals",
    "warm_up",
]

_TRUE: dict[str, Any] = dict(color="C0", lw=1.4, label="true")
_REF: dict[str, Any] = dict(color="k", lw=1.0, ls="--", label="reference")
_EST: dict[str, Any] = dict(color="C1", lw=0.9, alpha=0.8, label="estimate")
_PUSH_EPS = 1e-9  # N: below this the floor push counts as zero (a flat floor)
_COLUMNS = 1200
"""Time bins a series line is drawn with: more than the pixel columns of any run
figure's axes (at most ~1000 at the default 110 dpi); each keeps its first, lowest and
highest sample, so peaks and noise bands look as with every sample (:func:`envelope`)."""
_TRACK_POINTS = 4000
"""Most points of a ground-track line (evenly spaced in time)."""
_PNG_COMPRESS_LEVEL = 3
"""zlib level of the PNG files: the same pixels as matplotlib's default 6 in ~0.6x its
encoding time; the six figures of the 200 s circle 11 % larger in all (0.78 -> 0.87 MB)."""


def envelope(y: np.ndarray, columns: int = _COLUMNS) -> np.ndarray:
    """Indices of the samples of ``y`` (N,) to draw at ``columns`` time bins: every
    sample when there are few, else each bin's first, lowest and highest (NaNs kept,
    so gaps stay gaps) and the last sample, in time order."""
    y = np.asarray(y, dtype=float)
    n = y.size
    if n <= 3 * columns:
        return np.arange(n)
    k = -(-n // columns)
    pad = columns * k - n
    nan = np.isnan(y)
    low = np.pad(np.where(nan, np.inf, y), (0, pad), constant_values=np.inf).reshape(columns, k)
    high = np.pad(np.where(nan, -np.inf, y), (0, pad), constant_values=-np.inf).reshape(columns, k)
    start = np.arange(columns) * k
    keep = [start[start < n], start + low.argmin(axis=1), start + high.argmax(axis=1), np.flatnonzero(nan), [n - 1]]
    idx = np.unique(np.concatenate(keep).astype(np.int64))
    return idx[idx < n]


def _line(ax: Any, t: np.ndarray, y: np.ndarray, *args: Any, **kwargs: Any) -> Any:
    """``ax.plot(t, y)`` drawn from the samples :func:`envelope` keeps."""
    idx = envelope(y)
    return ax.plot(t[idx], np.asarray(y)[idx], *args, **kwargs)


def _track(xy: np.ndarray) -> np.ndarray:
    """A ground-track line (N, 2) thinned to at most :data:`_TRACK_POINTS` points (the last kept)."""
    n = len(xy)
    if n <= _TRACK_POINTS:
        return xy
    idx = np.unique(np.append(np.arange(0, n, -(-n // _TRACK_POINTS)), n - 1))
    return xy[idx]


def valve_intervals(t: np.ndarray, on: np.ndarray) -> list[tuple[float, float]]:
    """Open intervals of one valve as ``(start, duration)`` pairs (s).

    A sample ``k`` that is open counts as open until sample ``k + 1`` (sample and hold);
    the last sample holds for the median sample period.
    """
    t = np.asarray(t, dtype=float)
    on = np.asarray(on, dtype=bool)
    if t.size == 0 or not on.any():
        return []
    step = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    t_end = np.append(t[1:], t[-1] + step)
    edges = np.diff(np.concatenate([[0], on.astype(np.int8), [0]]))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1) - 1
    return [(float(t[a]), float(t_end[b] - t[a])) for a, b in zip(starts, stops)]


# ---------------------------------------------------------------------- run figures
def ground_track_figure(series: Mapping[str, np.ndarray], floor: Floor | None = None) -> Figure:
    """Ground track: true ``(x, y)`` vs the reference (and the estimate), equal axes.

    Parameters
    ----------
    series : mapping
        Run series (``t``, ``x_true``; ``x_ref`` and ``x_est`` optional).
    floor : Floor, optional
        Drawn behind the track (height in colour, blue low, red high) unless flat.
    """
    xt = series["x_true"]
    pts = [xt[:, :2]]
    if "x_ref" in series:
        pts.append(series["x_ref"][:, :2])
    allp = np.concatenate(pts)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    span = max(float((hi - lo).max()), 0.2)
    # Pad the narrow side so a straight line does not become a sliver (at most 2:1).
    half = np.maximum((hi - lo) / 2, span / 4) + 0.15 * span
    mid = (lo + hi) / 2
    view = (mid[0] - half[0], mid[0] + half[0], mid[1] - half[1], mid[1] + half[1])
    fig = Figure(figsize=(6.4, float(np.clip(4.6 * half[1] / half[0] + 1.8, 3.6, 8.0))), layout=MarginLayout())
    ax = fig.add_subplot()
    if floor is not None and not floor.is_flat:
        _floor_background(fig, ax, floor, view)
    if "x_ref" in series:
        xr = series["x_ref"]
        ref = _track(xr[:, :2])
        ax.plot(ref[:, 0], ref[:, 1], **_REF)
        ax.plot(xr[0, 0], xr[0, 1], "k^", ms=7, mfc="none", label="reference start")
        ax.plot(xr[-1, 0], xr[-1, 1], "kv", ms=7, mfc="none", label="reference end")
    if "x_est" in series:
        est = _track(series["x_est"][:, :2])
        ax.plot(est[:, 0], est[:, 1], **_EST)
    true = _track(xt[:, :2])
    ax.plot(true[:, 0], true[:, 1], **_TRUE)
    # Heading ticks along the true track: body x axis, every ~1/16 of the run.
    idx = np.linspace(0, len(xt) - 1, 17).astype(int)
    ax.quiver(xt[idx, 0], xt[idx, 1], np.cos(xt[idx, 2]), np.sin(xt[idx, 2]), color="C0", alpha=0.7,
              angles="xy", scale_units="width", scale=25, width=0.004, label="heading")
    ax.plot(xt[0, 0], xt[0, 1], "o", color="C2", ms=8, label="start")
    ax.plot(xt[-1, 0], xt[-1, 1], "s", color="C3", ms=8, label="end")
    ax.set_xlim(view[0], view[1])
    ax.set_ylim(view[2], view[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("ground track")
    ax.grid(alpha=0.3)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=4, fontsize=7)
    return fig


def _floor_background(fig: Figure, ax: Any, floor: Floor, view: tuple[float, float, float, float]) -> None:
    x, y = floor.node_coordinates()
    ix = (x >= view[0] - floor.cell) & (x <= view[1] + floor.cell)
    iy = (y >= view[2] - floor.cell) & (y <= view[3] + floor.cell)
    if ix.sum() < 2 or iy.sum() < 2:
        return
    h = floor.heights[np.ix_(iy, ix)] * 1e3
    image = ax.imshow(h, origin="lower", extent=(x[ix][0], x[ix][-1], y[iy][0], y[iy][-1]), cmap="jet",
                      alpha=0.45, interpolation="bilinear")
    fig.colorbar(image, ax=ax, label="floor height (mm)", shrink=0.7, fraction=0.05, pad=0.03)


def _time_series_figure(series: Mapping[str, np.ndarray], cols: tuple[int, ...], labels: tuple[str, ...],
                        scales: tuple[float, ...], title: str) -> Figure:
    t = series["t"]
    fig = Figure(figsize=(8.0, 6.4), layout=MarginLayout())
    axes = fig.subplots(len(cols), 1, sharex=True)
    for ax, col, label, scale in zip(axes, cols, labels, scales):
        if "x_ref" in series:
            _line(ax, t, series["x_ref"][:, col] * scale, **_REF)
        if "x_est" in series:
            _line(ax, t, series["x_est"][:, col] * scale, **_EST)
        _line(ax, t, series["x_true"][:, col] * scale, **_TRUE)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="best")
    axes[0].set_title(title)
    axes[-1].set_xlabel("t (s)")
    return fig


def coordinates_figure(series: Mapping[str, np.ndarray]) -> Figure:
    """``x``, ``y`` (m) and ``theta`` (deg, unwrapped) over time vs the reference."""
    return _time_series_figure(series, (0, 1, 2), ("x (m)", "y (m)", "theta (deg)"), (1.0, 1.0, 180 / math.pi),
                               "coordinates")


def velocities_figure(series: Mapping[str, np.ndarray]) -> Figure:
    """``xdot``, ``ydot`` (m/s) and ``thetadot`` (deg/s) over time vs the reference."""
    return _time_series_figure(series, (3, 4, 5), ("xdot (m/s)", "ydot (m/s)", "thetadot (deg/s)"),
                               (1.0, 1.0, 180 / math.pi), "velocities")


def actuation_figure(series: Mapping[str, np.ndarray], platform: Platform) -> Figure:
    """Wheel torque, wheel speed with its limits, and the thruster valves (paper Fig. 8).

    Top left: torque applied by the plant (and the controller's command ``u_cmd[:, 0]``
    when logged), with the motor limit. Top right: wheel speed relative to the body
    (true, and measured), with the speed limit. Bottom: one row per thruster, a bar
    while its valve is open; the row label gives the valve's openings.
    """
    t = series["t"]
    valves = np.asarray(series["valves"], dtype=bool)
    n = valves.shape[1]
    fig = Figure(figsize=(10.0, 6.6), layout=MarginLayout(hgap=0.6))
    grid = fig.add_gridspec(2, 2, height_ratios=(1.0, 1.3))
    ax_tau = fig.add_subplot(grid[0, 0])
    ax_w = fig.add_subplot(grid[0, 1], sharex=ax_tau)
    ax_v = fig.add_subplot(grid[1, :], sharex=ax_tau)

    if "u_cmd" in series:
        _line(ax_tau, t, series["u_cmd"][:, 0], color="0.5", lw=0.8, label="commanded")
    _line(ax_tau, t, series["tau"], color="C0", lw=1.2, label="applied")
    for s in (-1, 1):
        ax_tau.axhline(s * platform.wheel.max_torque, color="C3", ls=":", lw=1.0,
                       label="motor limit" if s > 0 else None)
    ax_tau.set_ylabel("wheel torque (N m)")
    ax_tau.set_title("reaction wheel torque")
    ax_tau.legend(fontsize=7, loc="best")

    if "y_meas" in series:
        _line(ax_w, t, series["y_meas"][:, 6], color="0.6", lw=0.6, label="measured")
    _line(ax_w, t, series["x_true"][:, 6], color="C0", lw=1.2, label="true")
    if "x_est" in series:
        _line(ax_w, t, series["x_est"][:, 6], **{**_EST, "label": "observed"})
    for s in (-1, 1):
        ax_w.axhline(s * platform.wheel.max_speed, color="C3", ls=":", lw=1.0,
                     label="speed limit" if s > 0 else None)
    ax_w.set_ylabel("wheel speed (rad/s)")
    ax_w.set_title("reaction wheel speed (relative to the body)")
    ax_w.legend(fontsize=7, loc="best")

    duration = float(t[-1] - t[0]) if t.size > 1 else 0.0
    openings = np.count_nonzero(np.diff(valves.astype(np.int8), axis=0, prepend=0) == 1, axis=0)
    for i in range(n):
        bars = valve_intervals(t, valves[:, i])
        if bars:
            ax_v.broken_barh(bars, (i - 0.4, 0.8), facecolors=f"C{i % 10}")
    names = [(platform.thrusters[i].name if i < platform.n_thrusters else f"T{i}") or f"T{i}" for i in range(n)]
    ax_v.set_yticks(range(n), [f"{names[i]} ({openings[i]})" for i in range(n)], fontsize=8)
    ax_v.set_ylim(-0.6, n - 0.4)
    ax_v.invert_yaxis()
    rate = openings.sum() / duration if duration > 0 else 0.0
    ax_v.set_title(f"thruster valves (openings in brackets; {rate:.2f} openings/s in all)")
    ax_v.set_xlabel("t (s)")
    ax_v.grid(axis="x", alpha=0.3)
    for ax in (ax_tau, ax_w):
        ax.grid(alpha=0.3)
    return fig


def floor_push_figure(series: Mapping[str, np.ndarray]) -> Figure:
    """The floor's force (N, world frame) and torque (N m) on the platform over time."""
    t = series["t"]
    w = series["floor_wrench"]
    fig = Figure(figsize=(8.0, 4.8), layout=MarginLayout())
    ax_f, ax_m = fig.subplots(2, 1, sharex=True)
    _line(ax_f, t, w[:, 0], label="F_x")
    _line(ax_f, t, w[:, 1], label="F_y")
    _line(ax_f, t, np.hypot(w[:, 0], w[:, 1]), color="k", lw=0.8, alpha=0.6, label="|F|")
    rms = float(np.sqrt(np.mean(w[:, 0] ** 2 + w[:, 1] ** 2)))
    ax_f.set_ylabel("force (N)")
    ax_f.set_title(f"floor push (world frame), rms |F| = {rms:.3f} N")
    ax_f.legend(fontsize=8, loc="best")
    _line(ax_m, t, w[:, 2], color="C2")
    ax_m.set_ylabel("torque M_z (N m)")
    ax_m.set_xlabel("t (s)")
    for ax in (ax_f, ax_m):
        ax.grid(alpha=0.3)
    return fig


def run_figure_names(run: RunFolder) -> list[str]:
    """The files :func:`plot_run` draws for ``run``, in the order of the table in the
    module docstring (``floor_push.png`` only when the push is nonzero, ``plan.png``
    only when the run has a ``plan.json``)."""
    names = ["ground_track.png", "coordinates.png", "velocities.png", "actuation.png"]
    if np.abs(run.series["floor_wrench"]).max(initial=0.0) > _PUSH_EPS:
        names.append("floor_push.png")
    if run.plan_path.is_file():
        names.append("plan.png")
    return names


def plot_run(run: RunFolder, *, dpi: int = 110, floor: Floor | None = None,
             only: Collection[str] | None = None) -> list[Path]:
    """Draw the figures of a run and write them as PNG to ``run.figures_dir``.

    Parameters
    ----------
    run : RunFolder
        From :func:`flatfloor.io.runfolder.read_run`.
    dpi : int
        Resolution of the PNG files.
    floor : Floor, optional
        The floor to draw behind the ground track; by default the run's own
        (``config.floor``), or none if it cannot be loaded.
    only : collection of str, optional
        Draw only these of :func:`run_figure_names` (e.g. to share the figures out
        among processes).

    Returns
    -------
    list of Path
        The files written, in the order of :func:`run_figure_names`.
    """
    if isinstance(dpi, bool) or not isinstance(dpi, int) or dpi < 1:
        raise ConfigError(f"dpi must be a positive whole number (dots per inch, e.g. 110), got {dpi!r}")
    names = [name for name in run_figure_names(run) if only is None or name in only]
    out = run.figures_dir
    out.mkdir(parents=True, exist_ok=True)
    series = run.series
    paths = []
    for name in names:
        if name == "plan.png":
            paths.append(plot_plan(run.plan_path, out / name, dpi=dpi, waypoints=run.config.get("waypoints")))
            continue
        if name == "ground_track.png":
            if floor is None:
                try:
                    floor = run_floor(run)
                except (FlatfloorError, OSError):
                    pass  # the background is a nicety; the figure does not need it
            fig = ground_track_figure(series, floor)
        elif name == "actuation.png":
            fig = actuation_figure(series, run_platform(run))
        else:
            fig = {"coordinates.png": coordinates_figure, "velocities.png": velocities_figure,
                   "floor_push.png": floor_push_figure}[name](series)
        paths.append(_save(fig, out / name, dpi))
    record_outputs(run.path, paths)
    return paths


def warm_up(dpi: int = 110) -> None:
    """Draw a small throwaway figure with the kinds of artist the run figures use
    (lines, bars, an image with a colorbar, arrows, legends, titles, fonts at every
    size used), writing nothing: fonts, glyph caches and the parts of matplotlib
    imported on first use are then loaded before any run data exist (for a process
    that waits for a run, :mod:`flatfloor.experiments.outputs`)."""
    fig = Figure(figsize=(3.0, 3.0), layout=MarginLayout())
    ax = fig.add_subplot()
    image = ax.imshow(np.zeros((2, 2)), cmap="jet", alpha=0.45, interpolation="bilinear", extent=(0, 1, 0, 1))
    fig.colorbar(image, ax=ax, label="c", shrink=0.7, fraction=0.05, pad=0.03)
    ax.plot([0.0, 1.0], [0.0, 1.0], "o-", label="a")
    ax.quiver([0.5], [0.5], [1.0], [0.0], angles="xy", scale_units="width", scale=25, width=0.004, label="q")
    ax.broken_barh([(0.1, 0.2)], (0.4, 0.2), facecolors="C1")
    ax.axhline(0.5, ls=":")
    ax.set_yticks([0.25, 0.75], ["T0 (1)", "T1 (2)"], fontsize=8)
    ax.set_title("t")
    ax.set_xlabel("x (m)")
    ax.legend(fontsize=7, loc="best")
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=4, fontsize=8)
    _save(fig, BytesIO(), dpi)


def _save(fig: Figure, path: Any, dpi: int) -> Any:
    """Write ``fig`` as PNG at ``dpi`` on the Agg canvas, drawn once: its layout
    engine is run first, at that resolution, and then frozen (``savefig`` draws a
    figure with a layout engine twice, once without rendering to solve it), zlib level
    :data:`_PNG_COMPRESS_LEVEL`. ``path``: a Path, or a binary file object."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    fig.set_dpi(dpi)
    engine = fig.get_layout_engine()
    if engine is not None:
        engine.execute(fig)
        fig.set_layout_engine("none")
    canvas.print_png(path, pil_kwargs={"compress_level": _PNG_COMPRESS_LEVEL})
    return path


# ---------------------------------------------------------------------- plans
def _plan_arrays(plan: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, Mapping]:
    """``(t, x, u, data)`` from a plan file path, a mapping or an object with t, x, u
    (``data``: the mapping read, for its other keys)."""
    if isinstance(plan, (str, Path)):
        path = Path(plan)
        try:
            data = json.loads(path.read_text())
        except OSError as exc:
            raise ConfigError(f"plan file {path}: cannot be read ({exc.strerror}); pass an existing plan.json") from exc
        except json.JSONDecodeError as exc:
            raise ConfigError(f"plan file {path}: not valid JSON ({exc})") from exc
        source = str(path)
    elif isinstance(plan, Mapping):
        data, source = plan, "plan"
    else:
        data, source = {k: getattr(plan, k, None) for k in ("t", "x", "u")}, type(plan).__name__
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: expected a mapping with keys t, x, u")
    missing = [k for k in ("t", "x", "u") if data.get(k) is None]
    if missing:
        raise ConfigError(f"{source}: missing key(s) {missing}; a plan holds t (K), x (K, 7), u (K, nu)")
    t = np.asarray(data["t"], dtype=float)
    x = np.asarray(data["x"], dtype=float)
    u = np.asarray(data["u"], dtype=float)
    if t.ndim != 1 or x.shape != (t.size, 7) or u.ndim != 2 or u.shape[0] != t.size:
        raise ConfigError(
            f"{source}: shapes t {t.shape}, x {x.shape}, u {u.shape} do not fit; expected (K,), (K, 7), (K, nu)"
        )
    return t, x, u, data


PlanInputs = tuple[np.ndarray, np.ndarray, np.ndarray, "np.ndarray | None"]
"""What the plan figure is drawn from: ``(t, x, u, waypoint positions or None)``."""


def plan_inputs(plan: Any, waypoints: Any = None) -> PlanInputs:
    """The arrays :func:`plot_plan` draws ``plan`` from (same arguments): ``t``, ``x``,
    ``u`` and the waypoint positions (``waypoints``, default the plan's own entry)."""
    t, x, u, data = _plan_arrays(plan)
    if waypoints is None:
        waypoints = data.get("waypoints")
    return t, x, u, _waypoints_xy(waypoints)


def same_plan_inputs(a: PlanInputs, b: PlanInputs) -> bool:
    """Whether two :func:`plan_inputs` draw the same figure (equal arrays, bit for bit)."""
    return all((p is None and q is None) or (p is not None and q is not None and np.array_equal(p, q))
               for p, q in zip(a, b))


def plan_png(inputs: PlanInputs, *, dpi: int = 110) -> bytes:
    """The plan figure of :func:`plan_inputs` as PNG bytes (what :func:`plot_plan` writes)."""
    t, x, u, wp = inputs
    buffer = BytesIO()
    _save(plan_figure(t, x, u, waypoints=wp), buffer, dpi)
    return buffer.getvalue()


def plan_figure(t: np.ndarray, x: np.ndarray, u: np.ndarray, *, waypoints: np.ndarray | None = None) -> Figure:
    """A planned trajectory like the paper's Fig. 5.

    Parameters
    ----------
    t : (K,) s;  x : (K, 7) knot states;  u : (K, nu) continuous controls
        ``u = [tau, f_0, ..., f_{n-1}]`` (N m, N).
    waypoints : (W, >=2) array, optional
        Positions the planner was asked to pass (dots on the ground track).
    """
    fig = Figure(figsize=(11.0, 7.5), layout=MarginLayout(hgap=0.55))
    grid = fig.add_gridspec(3, 2, width_ratios=(1.0, 1.3))
    ax_g = fig.add_subplot(grid[:, 0])
    ax_p = fig.add_subplot(grid[0, 1])
    ax_v = fig.add_subplot(grid[1, 1], sharex=ax_p)
    ax_u = fig.add_subplot(grid[2, 1], sharex=ax_p)

    ax_g.plot(x[:, 0], x[:, 1], color="C0", lw=1.2, label="plan")
    ax_g.plot(x[:, 0], x[:, 1], ".", color="C0", ms=2.5, alpha=0.6, label="knots")
    if waypoints is not None and len(waypoints):
        wp = np.asarray(waypoints, dtype=float)
        ax_g.plot(wp[:, 0], wp[:, 1], "o", color="C3", ms=4, label="waypoint states")
    ax_g.plot(x[0, 0], x[0, 1], "o", color="C2", ms=8, label="start")
    ax_g.plot(x[-1, 0], x[-1, 1], "s", color="C3", ms=8, mfc="none", label="end")
    ax_g.set_aspect("equal", adjustable="datalim")
    ax_g.set_xlabel("x (m)")
    ax_g.set_ylabel("y (m)")
    ax_g.set_title("planned ground track")
    ax_g.grid(alpha=0.3)
    ax_g.legend(fontsize=8, loc="best")

    ax_p.plot(t, x[:, 0], label="x (m)")
    ax_p.plot(t, x[:, 1], label="y (m)")
    ax_p.plot(t, x[:, 2], label="theta (rad)")
    ax_p.set_title("position")
    ax_v.plot(t, x[:, 3], label="xdot (m/s)")
    ax_v.plot(t, x[:, 4], label="ydot (m/s)")
    ax_v.plot(t, x[:, 5], label="thetadot (rad/s)")
    ax_v.set_title("velocity")
    for i in range(1, u.shape[1]):
        ax_u.plot(t, u[:, i], lw=0.9, label=f"f_{i - 1} (N)")
    ax_u.plot(t, u[:, 0], color="k", lw=1.2, label="tau (N m)")
    ax_u.set_title("continuous actuation")
    ax_u.set_xlabel("t (s)")
    for ax in (ax_p, ax_v, ax_u):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5))
    return fig


def _waypoints_xy(waypoints: Any) -> np.ndarray | None:
    """``(W, 2)`` positions from a list of ``{t, x, y, ...}`` rows or an array (W, >=2)."""
    if waypoints is None:
        return None
    if isinstance(waypoints, Mapping):
        waypoints = waypoints.get("waypoints")
    try:
        if isinstance(waypoints, (list, tuple)) and waypoints and isinstance(waypoints[0], Mapping):
            return np.array([[float(w["x"]), float(w["y"])] for w in waypoints])
        wp = np.asarray(waypoints, dtype=float)
    except (KeyError, TypeError, ValueError):
        return None  # an unexpected layout: leave the dots out rather than fail
    return wp[:, :2] if wp.ndim == 2 and wp.shape[1] >= 2 else None


def plot_plan(plan: Any, out: str | Path | None = None, *, dpi: int = 110, waypoints: Any = None) -> Path:
    """Draw a planned trajectory (paper Fig. 5) and write it as PNG.

    Parameters
    ----------
    plan : path, mapping or object
        A ``plan.json`` path (keys ``t``, ``x`` (K, 7), ``u`` (K, nu), optionally
        ``waypoints``), such a mapping, or an object with ``t``, ``x``, ``u``
        attributes (a :class:`flatfloor.core.trajectory.Trajectory`).
    out : path, optional
        PNG to write; default ``plan.png`` beside a plan file (required otherwise).
    dpi : int
    waypoints : optional
        The states the planner was asked to pass: rows ``{t, x, y, ...}`` (a run
        config's ``waypoints``) or an array (W, >=2); default: the plan's own
        ``waypoints`` entry, if any.

    Returns
    -------
    Path
        The file written.
    """
    t, x, u, wp = plan_inputs(plan, waypoints)
    if out is None:
        if not isinstance(plan, (str, Path)):
            raise ConfigError("plot_plan: pass out= (a PNG path) when the plan is not a file")
        out = Path(plan).with_name("plan.png")
    return _save(plan_figure(t, x, u, waypoints=wp), Path(out), dpi)

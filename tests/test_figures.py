"""Figures of a run folder (paper Figs. 5-8) drawn from what the folder holds."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from flatfloor.core.errors import ConfigError
from flatfloor.io.runfolder import read_run, write_run
from flatfloor.model.platform import Platform
from flatfloor.viz.demo import synthetic_circle_run
from flatfloor.viz.figures import plot_plan, plot_run, valve_intervals


def _png_ok(path):
    img = np.asarray(Image.open(path).convert("RGB"))
    assert img.shape[0] > 200 and img.shape[1] > 200 and img.std() > 10, path
    return img


def test_valve_intervals_sample_and_hold():
    t = np.arange(6) * 0.1
    on = np.array([0, 1, 1, 0, 0, 1], bool)
    got = valve_intervals(t, on)
    assert [(a, round(w, 12)) for a, w in got] == [(0.1, 0.2), (0.5, 0.1)]
    assert valve_intervals(t, np.zeros(6, bool)) == []


def test_plot_run_draws_every_figure_of_a_full_run(tmp_path):
    run = read_run(synthetic_circle_run(tmp_path / "run", duration=5.0))
    (run.path / "plan.json").write_text(json.dumps({
        "t": run.series["t"][::25].tolist(), "x": run.series["x_ref"][::25].tolist(),
        "u": run.series["u_cmd"][::25].tolist(), "waypoints": run.series["x_ref"][::50].tolist()}))
    paths = plot_run(run)
    assert [p.name for p in paths] == ["ground_track.png", "coordinates.png", "velocities.png", "actuation.png",
                                       "floor_push.png", "plan.png"]
    for p in paths:
        assert p.parent == run.figures_dir
        _png_ok(p)


def test_plot_run_with_only_the_required_series_on_a_flat_floor(tmp_path):
    t = np.linspace(0, 3, 31)
    x = np.zeros((31, 7))
    x[:, 0] = 0.1 * t
    series = {"t": t, "x_true": x, "y_meas": x, "valves": np.zeros((31, 8), bool), "tau": np.zeros(31),
              "floor_wrench": np.zeros((31, 3))}
    run = read_run(write_run(tmp_path / "bare", {"platform": Platform.default().to_dict(), "floor": "flat"}, series))
    names = [p.name for p in plot_run(run)]
    assert names == ["ground_track.png", "coordinates.png", "velocities.png", "actuation.png"]  # no push, no plan


def test_plot_plan_from_arrays_and_bad_plans(tmp_path):
    k = 11
    t = np.linspace(0, 5, k)
    x = np.zeros((k, 7))
    x[:, 0] = np.cos(t)
    x[:, 1] = np.sin(t)
    u = np.zeros((k, 9))
    u[:, 1] = 2.0
    out = plot_plan({"t": t, "x": x, "u": u}, tmp_path / "p.png")
    _png_ok(out)
    with pytest.raises(ConfigError, match=r"missing key\(s\) \['u'\]"):
        plot_plan({"t": t, "x": x}, tmp_path / "q.png")
    with pytest.raises(ConfigError, match="do not fit"):
        plot_plan({"t": t, "x": x[:, :3], "u": u}, tmp_path / "q.png")
    with pytest.raises(ConfigError, match="cannot be read"):
        plot_plan(tmp_path / "none.json")


def test_envelope_keeps_every_peak_and_gap_of_a_long_series():
    from flatfloor.viz.figures import envelope

    rng = np.random.default_rng(5)
    y = rng.normal(size=60_000)
    y[12_345], y[40_001] = 50.0, -50.0  # one-sample spikes
    y[30_000:30_010] = np.nan  # a gap
    idx = envelope(y, columns=1000)
    assert len(idx) <= 3 * 1000 + 12 and np.all(np.diff(idx) > 0)
    assert {12_345, 40_001, 0, len(y) - 1} <= set(idx.tolist())
    assert np.isnan(y[idx]).sum() == 10
    # each column's lowest and highest sample is drawn: the drawn band equals the full one per bin
    k = -(-len(y) // 1000)
    for b in (0, 17, 999):
        cols = idx[(idx >= b * k) & (idx < (b + 1) * k)]
        seg = y[b * k:(b + 1) * k]
        assert np.nanmax(y[cols]) == np.nanmax(seg) and np.nanmin(y[cols]) == np.nanmin(seg)
    assert np.array_equal(envelope(y[:100]), np.arange(100))  # short series: every sample


def test_each_figure_is_drawn_once(tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    draws = []
    draw = Figure.draw
    monkeypatch.setattr(Figure, "draw", lambda self, renderer: (draws.append(self), draw(self, renderer))[1])
    run = read_run(synthetic_circle_run(tmp_path / "run", duration=3.0))
    paths = plot_run(run)
    assert len(draws) == len(paths) == len(set(map(id, draws)))  # the layout is solved without a second draw
    for p in paths:
        _png_ok(p)


@pytest.mark.parametrize("scale", [1.0, 1e4])
def test_the_run_figures_layout_keeps_every_label_inside_the_figure_and_off_the_other_axes(tmp_path, scale):
    """MarginLayout measures the y-side margins: wide tick labels (values x 1e4) get the
    room they need, and nothing of one axes (tick labels, titles, labels, a legend beside
    it) reaches into another's box or outside the figure (the run figures and the plan's)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from flatfloor.io.runmodel import run_floor, run_platform
    from flatfloor.viz.figures import (
        actuation_figure,
        coordinates_figure,
        floor_push_figure,
        ground_track_figure,
        plan_figure,
        velocities_figure,
    )

    run = read_run(synthetic_circle_run(tmp_path / "run", duration=5.0))
    s = {k: (v * scale if k in ("x_true", "x_est", "x_ref", "tau", "floor_wrench") else v) for k, v in run.series.items()}
    u = np.column_stack([s["tau"], np.abs(s["floor_wrench"][:, :2]).repeat(4, axis=1)])
    figures = [ground_track_figure(s, run_floor(run)), coordinates_figure(s), velocities_figure(s),
               actuation_figure(s, run_platform(run)), floor_push_figure(s),
               plan_figure(s["t"], s["x_ref"], u, waypoints=s["x_ref"][::50, :2])]
    for fig in figures:
        FigureCanvasAgg(fig)
        fig.set_dpi(110)
        fig.get_layout_engine().execute(fig)
        renderer = fig.canvas.get_renderer()
        page = fig.bbox
        boxes = [(ax, ax.get_tightbbox(renderer), ax.get_window_extent(renderer)) for ax in fig.axes]
        for _ax, tight, _ in boxes:
            assert tight.x0 >= page.x0 - 1 and tight.x1 <= page.x1 + 1, (fig.axes[0].get_title(), tight, page)
            assert tight.y0 >= page.y0 - 1 and tight.y1 <= page.y1 + 1, (fig.axes[0].get_title(), tight, page)
        for ax, tight, _ in boxes:
            for other, _, box in boxes:
                if other is not ax and ax.get_label() != "<colorbar>" and other.get_label() != "<colorbar>":
                    overlap = min(tight.x1, box.x1) - max(tight.x0, box.x0), min(tight.y1, box.y1) - max(tight.y0, box.y0)
                    assert min(overlap) <= 1, (ax.get_title(), other.get_title(), tight, box)
        for legend in fig.legends:
            extent = legend.get_window_extent(renderer)
            assert all(extent.y1 <= box.y0 for _, _, box in boxes), "the figure legend covers an axes"

"""A figure layout that costs one measurement instead of constrained layout's solve.

Constrained layout places the axes from the extents of every artist, in two passes,
each updating every axis's ticks: about 40 % of the CPU of drawing the run figures
(:mod:`flatfloor.viz.figures`; 2.03 s with it, 1.23 s with no layout at all, 200 s
circle). :class:`MarginLayout` fixes the gaps that do not depend on the data (in
inches: the title above, the x tick labels and x label below, the gaps between rows)
and measures only those that do, once: the width of each grid column's y tick labels
and y label, what a colorbar's labels or a legend placed beside an axes need on its
right, and the height of a figure legend below the axes (coordinates figure: 0.04 s
of its 0.19 s).
"""

from __future__ import annotations

from typing import Any

from matplotlib.figure import Figure
from matplotlib.layout_engine import LayoutEngine

__all__ = ["MarginLayout"]


class MarginLayout(LayoutEngine):
    """Subplots of one grid placed with fixed gaps and fitted y-side margins.

    Parameters (inches)
    -------------------
    top, bottom : float
        Above the top row (its title) and below the bottom row (x tick labels and label),
        plus the height of any figure legend below.
    hgap : float
        Between rows (their titles and x tick labels, when shown).
    right : float
        Right of the last column, unless a colorbar's labels or a legend beside an
        axes need more.
    pad : float
        Added to each measured width.
    """

    _adjust_compatible = True
    _colorbar_gridspec = True

    def __init__(self, *, top: float = 0.3, bottom: float = 0.5, hgap: float = 0.15, right: float = 0.1,
                 pad: float = 0.08, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._gaps = {"top": top, "bottom": bottom, "hgap": hgap, "right": right, "pad": pad}

    def execute(self, fig: Any) -> None:
        """Place ``fig``'s subplots (called by :meth:`Figure.draw`, or once before saving)."""
        if not isinstance(fig, Figure):  # pragma: no cover - subfigures are not laid out here
            return
        g = self._gaps
        renderer = fig._get_renderer()  # type: ignore[attr-defined]  # as matplotlib's own engines do
        dpi = fig.dpi
        width, height = fig.get_size_inches()
        cells = [(ax, spec) for ax in fig.axes if (spec := ax.get_subplotspec()) is not None]
        tops = [spec.get_topmost_subplotspec() for _, spec in cells]
        if not tops:
            return
        nrows, ncols = tops[0].get_gridspec().get_geometry()
        bottom = g["bottom"] + sum(leg.get_window_extent(renderer).height / dpi + g["pad"] for leg in fig.legends)
        available = height - bottom - g["top"]
        hspace = g["hgap"] * nrows / max(available - g["hgap"] * (nrows - 1), 1e-3)
        fig.subplots_adjust(left=0.1, right=1.0 - g["right"] / width, bottom=bottom / height,
                            top=1.0 - g["top"] / height, hspace=hspace, wspace=0.0)
        left_of = [0.0] * ncols
        right_of = [0.0] * ncols  # legends placed beside an axes, to its right
        right = g["right"]
        for (ax, _), top in zip(cells, tops):
            box = ax.get_window_extent(renderer)
            legend = ax.get_legend()
            if legend is not None:
                beyond = (legend.get_window_extent(renderer).x1 - box.x1) / dpi
                if beyond > 0:
                    column = top.colspan.stop - 1
                    right_of[column] = max(right_of[column], beyond + g["pad"])
            deco = ax.yaxis.get_tightbbox(renderer)
            if deco is None:
                continue
            if ax.get_label() == "<colorbar>":
                right = max(right, (deco.x1 - box.x1) / dpi + g["pad"])
            else:
                column = top.colspan.start
                left_of[column] = max(left_of[column], (box.x0 - deco.x0) / dpi + g["pad"])
        left = left_of[0]
        right = max(right, right_of[-1])
        gap = max((left_of[c + 1] + right_of[c] for c in range(ncols - 1)), default=0.0)
        cell = (width - left - right - gap * (ncols - 1)) / ncols
        fig.subplots_adjust(left=left / width, right=1.0 - right / width, wspace=gap / max(cell, 1e-3))

"""A campaign's figures and report page, drawn from its result folder.

Figures (``DIR/figures/``): the CDF of ``e_xy`` per group, the ``e_xy(t)`` series of
the worst runs, and ``e_xy`` against each gridded parameter. The page
(``DIR/report.html``) is self-contained like a run's report
(:mod:`flatfloor.viz.report`): the verdict, the criteria per group, the group
statistics, the worst runs and the figures inlined.
"""

from __future__ import annotations

import html
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from flatfloor import __version__
from flatfloor.core.errors import ConfigError
from flatfloor.experiments.campaign_store import CampaignStore
from flatfloor.viz.report import _CSS, _SELFCHECK_JS, _data_uri, _fmt

__all__ = ["WORST_RUNS", "plot_campaign", "write_campaign_report"]

WORST_RUNS = 5
_STATS_SHOWN = (("e_xy", "e_xy [mm]", 1000.0), ("e_xy_max", "largest e_xy [mm]", 1000.0),
                ("e_theta_deg", "e_theta [deg]", 1.0), ("firings_per_s", "firings [1/s]", 1.0))


def _load(path: Path) -> tuple[dict, list[dict], dict]:
    summary_path = path / "summary.json"
    if not summary_path.is_file():
        raise ConfigError(f"{path}: no summary.json; is it a campaign's result folder (flatfloor campaign ... "
                          f"--out {path})?")
    summary = json.loads(summary_path.read_text())
    stored, series = CampaignStore(path).finished()
    return summary, [stored[rid] for rid in summary["run_ids"] if rid in stored], series


def _short(group: str, width: int = 60) -> str:
    return group if len(group) <= width else group[: width - 3] + "..."


def _label(value: Any) -> str:
    """A parameter value as a plot label: strings as they are, anything else as JSON."""
    return value if isinstance(value, str) else json.dumps(value)


def _group_names(summary: dict) -> dict[str, str]:
    """Short legend names: only the parameters that differ between groups."""
    groups = summary["groups"]
    keys = [k for k in summary.get("param_keys", [])
            if len({json.dumps(g.get(k), sort_keys=True) for g in groups}) > 1]
    return {g["group"]: _short(", ".join(f"{k}={g.get(k)}" for k in keys) or g["group"]) for g in groups}


def _values(rows: list[dict], key: str) -> np.ndarray:
    out = []
    for row in rows:
        try:
            out.append(float(row.get(key, math.nan)))
        except (TypeError, ValueError):
            out.append(math.nan)
    return np.asarray(out, dtype=float)


def plot_campaign(path: str | Path) -> list[Path]:
    """Draw the campaign figures into ``DIR/figures``; returns the PNGs written."""
    path = Path(path)
    summary, rows, series = _load(path)
    fig_dir = path / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    written = []
    groups = [g["group"] for g in summary["groups"]]
    by_group = {g: [r for r in rows if r["group"] == g] for g in groups}
    name = _group_names(summary)

    fig, ax = _figure()
    for group in groups:
        v = np.sort(_values(by_group[group], "e_xy"))
        v = v[np.isfinite(v)]
        if v.size:
            ax.step(v * 1000.0, np.arange(1, v.size + 1) / v.size, where="post", label=name[group])
    ax.set_xlabel("mean position error e_xy [mm]")
    ax.set_ylabel("fraction of runs")
    ax.set_title("CDF of e_xy per group")
    ax.grid(True, alpha=0.3)
    if groups:
        ax.legend(fontsize=7, loc="lower right")
    written.append(_save(fig, fig_dir / "cdf_e_xy.png"))

    fig, ax = _figure()
    ranked = sorted((r for r in rows if r["run_id"] in series),
                    key=lambda r: -np.nan_to_num(_values([r], "e_xy")[0], nan=np.inf))
    for row in ranked[:WORST_RUNS]:
        s = series[row["run_id"]]
        ax.plot(s["t"], np.asarray(s["e_xy"]) * 1000.0,
                label=f"{name[row['group']]}, seed {row.get('seed')} (e_xy {float(row['e_xy']) * 1000:.2f} mm)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("position error [mm]")
    ax.set_title(f"The {min(WORST_RUNS, len(ranked))} worst runs by e_xy")
    ax.grid(True, alpha=0.3)
    if ranked:
        ax.legend(fontsize=7)
    written.append(_save(fig, fig_dir / "worst_runs.png"))

    grid_keys = [k for k in summary.get("param_keys", []) if k not in ("scenario", "preset", "floor", "reality")]
    for key in grid_keys + ["floor"]:
        labels = list(dict.fromkeys(_label(r.get(key)) for r in rows))
        if len(labels) < 2:
            continue
        fig, ax = _figure()
        for i, label in enumerate(labels):
            members = [r for r in rows if _label(r.get(key)) == label]
            v = _values(members, "e_xy") * 1000.0
            jitter = np.linspace(-0.15, 0.15, v.size) if v.size > 1 else np.zeros(v.size)
            ax.plot(i + jitter, v, "o", alpha=0.5, ms=4, color="C0")
            finite = v[np.isfinite(v)]
            if finite.size:
                ax.plot([i - 0.25, i + 0.25], [np.median(finite)] * 2, "-", color="C3", lw=2)
                ax.plot([i - 0.25, i + 0.25], [np.percentile(finite, 95)] * 2, "--", color="C1", lw=1.5)
        ax.set_xticks(range(len(labels)), [_short(lb, 24) for lb in labels], fontsize=8)
        ax.set_xlabel(key)
        ax.set_ylabel("e_xy [mm]")
        ax.set_title(f"e_xy against {key} (red: median, orange dashed: p95; all groups)")
        ax.grid(True, alpha=0.3)
        written.append(_save(fig, fig_dir / f"e_xy_vs_{key.replace('.', '_')}.png"))
    return written


def _figure() -> tuple[Figure, Any]:
    fig = Figure(figsize=(8, 4.5))
    return fig, fig.subplots()


def _save(fig: Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return path


def _verdict_table(summary: dict) -> str:
    crits = summary.get("criteria", [])
    head = "".join(f"<th>{html.escape(c)}</th>" for c in crits)
    body = []
    for g in summary["groups"]:
        cells = "".join(f'<td class="{"pass" if v["passed"] else "fail"}">{_fmt(v["value"])} '
                        f'{"ok" if v["passed"] else "FAIL"}</td>' for v in g["criteria"])
        body.append(f'<tr><td class="name">{html.escape(g["group"])}</td><td>{g["n"]}</td><td>{g["failures"]}</td>'
                    f'<td>{g["diverged"]}</td><td>{g["errors"]}</td>{cells}</tr>')
    return ('<table id="criteria"><thead><tr><th class="name">group</th><th>runs</th><th>failures</th>'
            f'<th>diverged</th><th>errors</th>{head}</tr></thead><tbody>{"".join(body)}</tbody></table>')


def _stats_table(summary: dict) -> str:
    head = "".join(f'<th colspan="4">{html.escape(title)}</th>' for _, title, _ in _STATS_SHOWN)
    sub = "".join("<th>mean</th><th>median</th><th>p95</th><th>worst</th>" for _ in _STATS_SHOWN)
    body = []
    for g in summary["groups"]:
        cells = []
        for name, _, scale in _STATS_SHOWN:
            stats = g["metrics"].get(name, {})
            for stat in ("mean", "median", "p95", "max"):
                value = stats.get(stat)
                cells.append(f"<td>{value * scale:.3f}</td>" if isinstance(value, (int, float)) else "<td>-</td>")
        body.append(f'<tr><td class="name">{html.escape(g["group"])}</td>{"".join(cells)}</tr>')
    return (f'<table id="stats"><thead><tr><th class="name" rowspan="2">group</th>{head}</tr><tr>{sub}</tr>'
            f'</thead><tbody>{"".join(body)}</tbody></table>')


def _worst_table(rows: list[dict], n: int = 10) -> str:
    ranked = sorted(rows, key=lambda r: -np.nan_to_num(_values([r], "e_xy")[0], nan=np.inf))
    body = "".join(
        f'<tr><td class="name"><code>{html.escape(r["run_id"])}</code></td><td class="name">{html.escape(r["group"])}'
        f'</td><td>{r.get("seed")}</td><td class="name">{html.escape(str(r.get("status")))}</td>'
        f'<td>{_fmt(float(r["e_xy"]) * 1000) if isinstance(r.get("e_xy"), (int, float)) else "-"}</td>'
        f'<td class="name">{html.escape(str(r.get("broken") or r.get("error") or ""))}</td></tr>'
        for r in ranked[:n])
    return ('<table id="worst"><thead><tr><th class="name">run</th><th class="name">group</th><th>seed</th>'
            '<th class="name">status</th><th>e_xy [mm]</th><th class="name">broke</th></tr></thead>'
            f"<tbody>{body}</tbody></table>")


def write_campaign_report(path: str | Path, out: str | Path | None = None) -> Path:
    """Draw the figures and write ``DIR/report.html`` (or ``out``); returns the page."""
    path = Path(path)
    figures = plot_campaign(path)
    summary, rows, _series = _load(path)
    out = Path(out) if out is not None else path / "report.html"
    verdict = "PASSED" if summary["passed"] else "FAILED"
    stored = f"{summary['stored']} of {summary['runs']} runs stored"
    if not summary["complete"]:
        stored += " (incomplete: run the campaign again into this folder to finish it)"
    parts = [f"<h1>flatfloor campaign {html.escape(summary['name'])}: {verdict}</h1>",
             f'<p class="meta">{html.escape(stored)} &middot; divergence: largest e_xy over '
             f'{summary["diverged_e_xy"]} m &middot; folder <code>{html.escape(str(path))}</code></p>',
             "<h2>Criteria per group</h2>", _verdict_table(summary),
             "<h2>Statistics per group</h2>", _stats_table(summary),
             "<h2>Worst runs</h2>", _worst_table(rows), "<h2>Figures</h2>"]
    for fig in figures:
        parts.append(f'<figure><img alt="{html.escape(fig.stem)}" src="{_data_uri(fig, "image/png")}">'
                     f"<figcaption>{html.escape(fig.stem.replace('_', ' '))}</figcaption></figure>")
    parts.append(f'<p class="note">Report written by flatfloor {html.escape(__version__)}.</p>')
    parts.append('<pre id="selfcheck" data-status="pending" hidden></pre>')
    css = _CSS + "td.pass { background: #e6f4e6; } td.fail { background: #f9dcdc; font-weight: bold; }"
    title = f"flatfloor campaign {summary['name']}"
    page = ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\"><title>{html.escape(title)}"
            f"</title><style>{css}</style><script>{_SELFCHECK_JS}</script></head><body>"
            + "\n".join(parts) + "</body></html>\n")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(page, encoding="utf-8")
    return out

"""A run's report: one self-contained HTML page (``RUN_DIR/report.html``).

Everything is inlined, so the file can be mailed or archived alone: the figures as
base64 PNG data URIs, the video (``RUN_DIR/run.mp4``, else any ``*.mp4`` in the folder)
as a base64 MP4, the metrics as a table and the resolved config as text. When the run
is one of the paper's cases (``config.paper_case``, ``config.case`` or
``config.scenario`` naming one of :data:`flatfloor.experiments.paper.PAPER_TABLE2`, or a
built-in scenario ``circle`` / ``line`` / ``semicircle`` whose floor makes it one) and ran
on the paper's ESA platform, its errors are shown beside the paper's Table 2; otherwise
the report says why there is no comparison.

The page carries a small script that, once loaded, checks that every image decoded
and writes the result into ``<pre id="selfcheck">`` (``data-status="ok"`` or
``"fail"``); the headless-browser test reads it back.
"""

from __future__ import annotations

import base64
import html
import json
import math
from pathlib import Path
from typing import Any

import yaml

from flatfloor import __version__
from flatfloor.core.errors import ConfigError
from flatfloor.experiments.paper import PAPER_CASE_LABELS, PAPER_TABLE2, paper_platform_mismatch
from flatfloor.io.runfolder import RunFolder, record_outputs

__all__ = ["write_report", "paper_case", "no_paper_case_reason", "METRIC_ROWS"]

METRIC_ROWS: tuple[tuple[str, str, str], ...] = (
    ("e_x", "mean |x error|", "m"),
    ("e_y", "mean |y error|", "m"),
    ("e_xy", "mean euclidean error", "m"),
    ("e_theta_deg", "mean |heading error|", "deg"),
    ("firings_per_s", "valve openings per second", "1/s"),
    ("impulse_Ns", "thruster impulse", "N s"),
    ("wheel_saturated_s", "wheel torque cut at its speed limit", "s"),
    ("wheel_momentum_peak_Nms", "largest wheel momentum |I_w omega|", "N m s"),
    ("wheel_speed_peak_frac", "largest wheel speed / its limit", ""),
    ("wheel_torque_at_limit_s", "wheel torque at the motor limit", "s"),
    ("plan_s", "planning time", "s"),
    ("wall_s", "simulation wall time", "s"),
    ("seed", "random seed", ""),
    ("e_xy_max", "largest euclidean error", "m"),
    ("e_theta_max_deg", "largest |heading error|", "deg"),
    ("e_xy_final", "euclidean error at the end", "m"),
    ("loops", "loops of the ground track (slid ahead and looped back)", ""),
    ("backtracks", "times the platform drove back along its path (> 2 cm)", ""),
    ("backtrack_m", "distance driven back along the path, summed", "m"),
    ("openings", "valve openings in all", ""),
    ("valve_violations", "commands held back by valve dwell times", ""),
    ("wheel_momentum_rms_Nms", "rms wheel momentum", "N m s"),
    ("wheel_saturated_high_s", "wheel saturated at +max_speed", "s"),
    ("wheel_saturated_low_s", "wheel saturated at -max_speed", "s"),
    ("wheel_torque_reversals_per_s", "wheel torque reversals beyond 10 % of its limit", "1/s"),
    ("wheel_torque_clipped_s", "wheel torque commands above the motor limit (clipped)", "s"),
    ("duration_s", "simulated time", "s"),
    ("controller_setup_s", "controller set-up (TVLQR gains)", "s"),
    ("real_time_factor", "simulated s per wall s", ""),
    ("plan_cost", "plan cost, sum of u'Ru", ""),
    ("preset", "preset", ""),
    ("scenario", "scenario", ""),
    ("floor", "floor", ""),
)
"""Metrics shown first, in this order: key, description, unit. Other keys follow."""

_FIGURE_ORDER = ("ground_track", "coordinates", "velocities", "actuation", "floor_push", "plan")
_CAPTIONS = {
    "ground_track": "Ground track: true path against the reference (cf. the paper's Figs. 6 and 7).",
    "coordinates": "Coordinates over time against the reference (cf. Figs. 6 and 7).",
    "velocities": "Velocities over time against the reference (cf. Fig. 6).",
    "actuation": "Actuation: wheel torque, wheel speed with its limits, thruster valve states (cf. Fig. 8).",
    "floor_push": "The floor's push on the platform (from the elevation map's slope at the air bearings).",
    "plan": "The planned trajectory: positions, velocities and continuous actuation (cf. Fig. 5).",
}
_TABLE2_ROWS = (("e_x", "e_x", "m", 100.0, "cm"), ("e_y", "e_y", "m", 100.0, "cm"),
                ("e_xy", "e_xy (euclidean)", "m", 100.0, "cm"), ("e_theta_deg", "e_theta", "deg", 1.0, "deg"))

_SELFCHECK_JS = """
(function () {
  var errors = [];
  window.addEventListener('error', function (e) {
    errors.push(String(e.message || (e.target && (e.target.src || e.target.tagName)) || 'error'));
  }, true);
  function report(video) {
    var imgs = Array.prototype.slice.call(document.images);
    var broken = imgs.filter(function (im) { return !(im.complete && im.naturalWidth > 0); })
                     .map(function (im) { return im.alt; });
    var tables = document.querySelectorAll('table').length;
    var out = {images: imgs.length, broken: broken, tables: tables, errors: errors,
               metrics_rows: document.querySelectorAll('#metrics tbody tr').length,
               paper_table: document.getElementById('paper-table2') !== null,
               video: video ? {error: video.error ? video.error.code : null, width: video.videoWidth,
                               height: video.videoHeight, duration: video.duration} : null};
    var ok = broken.length === 0 && errors.length === 0 && tables > 0 &&
             (!video || (video.error === null && video.videoWidth > 0));
    var el = document.getElementById('selfcheck');
    el.setAttribute('data-status', ok ? 'ok' : 'fail');
    el.textContent = JSON.stringify(out);
  }
  window.addEventListener('load', function () {
    var video = document.querySelector('video');
    if (!video || video.readyState >= 1) { report(video); return; }
    var done = false;
    function once() { if (!done) { done = true; report(video); } }
    video.addEventListener('loadedmetadata', once);
    video.addEventListener('error', once);
    setTimeout(once, 5000);
  });
})();
"""

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 2rem auto; max-width: 1100px;
       color: #222; line-height: 1.4; padding: 0 1rem; }
h1 { font-size: 1.6rem; margin-bottom: 0.2rem; } h2 { font-size: 1.2rem; margin-top: 2rem; }
.meta { color: #555; }
table { border-collapse: collapse; margin: 0.5rem 0; }
th, td { border: 1px solid #ccc; padding: 0.25rem 0.6rem; text-align: right; }
th { background: #f2f2f2; } td.name, th.name { text-align: left; }
figure { margin: 1rem 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { color: #444; font-size: 0.9rem; }
video { max-width: 100%; border: 1px solid #ddd; }
pre { background: #f7f7f7; padding: 0.6rem; overflow-x: auto; font-size: 0.8rem; }
.note { color: #555; font-size: 0.9rem; }
"""


def paper_case(config: dict) -> tuple[str, str] | None:
    """The paper's Table 2 case a run config corresponds to, as ``(case, how)``.

    ``how`` says which key decided it. None when the run is none of the cases, or ran
    on another platform than the paper's (see :func:`no_paper_case_reason`).
    """
    if paper_platform_mismatch(config) is not None:
        return None
    for key in ("paper_case", "case", "scenario"):
        value = config.get(key)
        if isinstance(value, str) and value in PAPER_TABLE2:
            return value, f"config.{key}"
    scenario = config.get("scenario")
    if isinstance(scenario, str) and scenario in ("circle", "line", "semicircle"):
        floor = config.get("floor", "default")
        name = f"{scenario}_{'flat' if floor == 'flat' else 'map'}"
        if name in PAPER_TABLE2:
            return name, f"config.scenario = {scenario!r} on floor {floor!r}"
    return None


def no_paper_case_reason(config: dict) -> str:
    """Why a run is not compared with the paper's Table 2 (when :func:`paper_case` is None)."""
    mismatch = paper_platform_mismatch(config)
    if mismatch is not None:
        return f"This run is not compared with the paper's Table 2: {mismatch}."
    return (f"This run is not compared with the paper's Table 2: its scenario {config.get('scenario')!r} on floor "
            f"{config.get('floor', 'default')!r} is none of the paper's cases "
            f"({', '.join(PAPER_CASE_LABELS.values())}).")


def _fmt(value: Any) -> str:
    if isinstance(value, bool) or value is None:
        return html.escape(str(value))
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        return f"{value:.4g}"
    if isinstance(value, (list, dict)):
        return html.escape(json.dumps(value))
    return html.escape(str(value))


def _unit_from_key(key: str) -> str:
    """A unit guessed from a metric's name (``*_deg``, ``*_s``, ``*_Ns``, ``e_x*``...)."""
    for suffix, unit in (("_deg", "deg"), ("_Ns", "N s"), ("_per_s", "1/s"), ("_s", "s")):
        if key.endswith(suffix):
            return unit
    if key.startswith(("e_x", "e_y")):
        return "m"
    return ""


def _metrics_table(metrics: dict) -> str:
    rows = []
    known = {k for k, _, _ in METRIC_ROWS}
    for key, text, unit in METRIC_ROWS:
        if key in metrics:
            rows.append((key, text, unit, metrics[key]))
    for key in sorted(set(metrics) - known):
        rows.append((key, "", _unit_from_key(key), metrics[key]))
    if not rows:
        return '<p class="note">metrics.json is empty: the run recorded no metrics.</p>' \
               '<table id="metrics"><thead><tr><th>metric</th></tr></thead><tbody></tbody></table>'
    body = "".join(
        f'<tr><td class="name"><code>{html.escape(k)}</code></td><td class="name">{html.escape(t)}</td>'
        f"<td>{_fmt(v)}</td><td class=\"name\">{html.escape(u)}</td></tr>"
        for k, t, u, v in rows
    )
    return ('<table id="metrics"><thead><tr><th class="name">key</th><th class="name">metric</th>'
            f'<th>value</th><th class="name">unit</th></tr></thead><tbody>{body}</tbody></table>')


def _paper_table(case: str, how: str, metrics: dict) -> str:
    paper = PAPER_TABLE2[case]
    label = PAPER_CASE_LABELS.get(case, case)
    body = []
    for key, name, _unit, scale, shown in _TABLE2_ROWS:
        ours = metrics.get(key)
        ref = paper.get(key)
        ours_s = f"{ours * scale:.2f}" if isinstance(ours, (int, float)) else "-"
        ref_s = f"{ref * scale:.2f}" if ref is not None else "-"
        ratio = f"{ours / ref:.3g}" if isinstance(ours, (int, float)) and ref else "-"
        body.append(f'<tr><td class="name">{html.escape(name)}</td><td class="name">{shown}</td>'
                    f"<td>{ours_s}</td><td>{ref_s}</td><td>{ratio}</td></tr>")
    return (f'<p>This run is the paper\'s case <b>{html.escape(case)}</b> ({html.escape(label)}; '
            f'from {html.escape(how)}). The paper\'s columns are its Table 2: mean errors along the trajectory.'
            + (" Its two last columns were flown on hardware; here they are simulated."
               if case in ("line_map", "semicircle_map") else "")
            + '</p><table id="paper-table2"><thead><tr><th class="name">error</th><th class="name">unit</th>'
            f'<th>this run</th><th>paper</th><th>ratio</th></tr></thead><tbody>{"".join(body)}</tbody></table>')


def _figure_paths(run: RunFolder) -> list[Path]:
    if not run.figures_dir.is_dir():
        return []
    pngs = sorted(run.figures_dir.glob("*.png"))
    rank = {name: i for i, name in enumerate(_FIGURE_ORDER)}
    return sorted(pngs, key=lambda p: (rank.get(p.stem, len(rank)), p.name))


def _find_video(run: RunFolder) -> Path | None:
    preferred = run.path / "run.mp4"
    if preferred.is_file():
        return preferred
    others = sorted(run.path.glob("*.mp4"))
    return others[0] if others else None


def _data_uri(path: Path, mime: str) -> str:
    return f"data:{mime};base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def write_report(
    run: RunFolder,
    out: str | Path | None = None,
    *,
    make_figures: bool = True,
    video: str | Path | None = None,
    max_video_mb: float = 200.0,
) -> Path:
    """Write the run's report page.

    Parameters
    ----------
    run : RunFolder
        From :func:`flatfloor.io.runfolder.read_run`.
    out : path, optional
        HTML file; default ``RUN_DIR/report.html``.
    make_figures : bool
        Draw the figures (:func:`flatfloor.viz.figures.plot_run`) when the run has
        none yet.
    video : path, optional
        MP4 to inline; default ``RUN_DIR/run.mp4`` or the first ``*.mp4`` in the folder.
    max_video_mb : float
        A larger video is linked (relative path) instead of inlined.

    Returns
    -------
    Path
        The page written.
    """
    out = Path(out) if out is not None else run.path / "report.html"
    if not out.absolute().parent.is_dir():
        raise ConfigError(f"report {out}: the folder {out.absolute().parent} does not exist; create it first")
    figures = _figure_paths(run)
    if not figures and make_figures:
        from flatfloor.viz.figures import plot_run

        plot_run(run)
        figures = _figure_paths(run)
    if video is not None:
        video = Path(video)
        if not video.is_file():
            raise ConfigError(f"video {video}: no such file; render one with 'flatfloor render {run.path}'")
    else:
        video = _find_video(run)

    cfg = run.config
    title = f"flatfloor run {run.path.resolve().name}"
    facts = [("scenario", cfg.get("scenario")), ("case", cfg.get("case") or cfg.get("paper_case")),
             ("floor", cfg.get("floor")), ("preset", cfg.get("preset")), ("seed", cfg.get("seed")),
             ("run made by flatfloor", cfg.get("flatfloor_version"))]
    meta = " &middot; ".join(f"{k}: <b>{_fmt(v)}</b>" for k, v in facts if v is not None)
    if cfg.get("synthetic"):
        meta += ' &middot; <b>synthetic series (made up for testing, not simulated)</b>'
    parts = [f"<h1>{html.escape(title)}</h1>", f'<p class="meta">{meta}</p>',
             f'<p class="meta">folder: <code>{html.escape(str(run.path))}</code></p>',
             "<h2>Metrics</h2>", _metrics_table(run.metrics)]
    case = paper_case(cfg)
    if case is not None:
        parts += ["<h2>Compared with the paper (Table 2)</h2>", _paper_table(*case, run.metrics)]
    else:
        parts += ["<h2>Compared with the paper</h2>",
                  f'<p id="no-paper-table2">{html.escape(no_paper_case_reason(cfg))}</p>']
    if video is not None:
        parts.append("<h2>Video</h2>")
        size_mb = video.stat().st_size / 1e6
        if size_mb <= max_video_mb:
            src = _data_uri(video, "video/mp4")
            note = f"{html.escape(video.name)}, {size_mb:.1f} MB, inlined"
        else:
            src = html.escape(video.name)
            note = f"{html.escape(video.name)} is {size_mb:.0f} MB, over {max_video_mb:g} MB: linked, not inlined"
        parts.append(f'<video controls muted loop preload="metadata" src="{src}"></video>'
                     f'<p class="note">{note}. Floor relief is exaggerated in the video (factor on each frame).</p>')
    if figures:
        parts.append("<h2>Figures</h2>")
        for path in figures:
            cap = _CAPTIONS.get(path.stem, path.name)
            parts.append(f'<figure><img alt="{html.escape(path.stem)}" src="{_data_uri(path, "image/png")}">'
                         f"<figcaption>{html.escape(cap)}</figcaption></figure>")
    else:
        parts.append('<p class="note">No figures in this run folder.</p>')
    config_text = yaml.safe_dump(cfg, sort_keys=False, default_flow_style=None, width=110)
    parts.append(f"<h2>Config</h2><details><summary>config.yaml (fully resolved)</summary>"
                 f"<pre>{html.escape(config_text)}</pre></details>")
    parts.append(f'<p class="note">Report written by flatfloor {html.escape(__version__)}.</p>')
    parts.append('<pre id="selfcheck" data-status="pending" hidden></pre>')
    page = ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\"><title>{html.escape(title)}</title>"
            f"<style>{_CSS}</style><script>{_SELFCHECK_JS}</script></head><body>"
            + "\n".join(parts) + "</body></html>\n")
    out.write_text(page, encoding="utf-8")
    record_outputs(run.path, [out])
    return out

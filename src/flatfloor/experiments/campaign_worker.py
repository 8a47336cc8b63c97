"""What a campaign task does on a worker: run a batch of runs that share one plan.

The plan arrives once per worker (scattered by the client); the controller's set-up
for it is made once per worker process (:func:`flatfloor.experiments.sweep.shared_controller`)
and numba kernels load from their on-disk cache once per process. A batch returns
small data only: each run's metrics, a status, a decimated error series, and a zipped
run folder for the runs that broke a criterion (or for all with ``keep_runs``).
"""

from __future__ import annotations

import io
import math
import tempfile
import time
import traceback
import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from flatfloor.experiments.campaign_criteria import Criterion, run_failures
from flatfloor.experiments.run import run_experiment
from flatfloor.experiments.sweep import TIMING_KEYS, shared_controller
from flatfloor.planning.protocol import Plan

__all__ = ["SERIES_POINTS", "run_batch", "run_status"]

SERIES_POINTS = 200
"""Samples of the small e_xy(t) series kept per run."""


def run_status(metrics: Mapping[str, Any], diverged_e_xy: float) -> str:
    """``ok``, or ``diverged`` when a metric is not finite or the largest position
    error exceeds ``diverged_e_xy`` (m); a run that reports how it ended
    (``metrics["status"]``, e.g. ``failsafe``) keeps its own word unless it is ``ok``."""
    own = metrics.get("status")
    if isinstance(own, str) and own != "ok":
        return own
    values = [v for v in metrics.values() if isinstance(v, float)]
    if any(not math.isfinite(v) for v in values) or not metrics.get("e_xy_max", 0.0) <= diverged_e_xy:
        return "diverged"
    return "ok"


def _small_series(series: Mapping[str, np.ndarray]) -> dict[str, list[float]]:
    t = np.asarray(series["t"])
    exy = np.hypot(*(np.asarray(series["x_true"])[:, :2] - np.asarray(series["x_ref"])[:, :2]).T)
    idx = np.unique(np.linspace(0, len(t) - 1, min(SERIES_POINTS, len(t))).round().astype(int))
    return {"t": [round(float(v), 4) for v in t[idx]], "e_xy": [float(v) for v in exy[idx]]}


def _zip_folder(path: Path) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for file in sorted(path.rglob("*")):
            if file.is_file():
                zf.write(file, file.relative_to(path).as_posix())
    return buf.getvalue()


def run_batch(runs: Sequence[tuple[str, dict]], plan: Plan, criteria: Sequence[Criterion],
              diverged_e_xy: float, keep_runs: bool = False) -> dict:
    """Run ``(run_id, config)`` pairs on one plan.

    Returns
    -------
    dict
        ``rows`` (``{run_id, status, error, broken, <metrics less wall times>}`` per
        run), ``series`` (``{run_id: {t, e_xy}}``, at most :data:`SERIES_POINTS`
        samples), ``folders`` (``{run_id: zip bytes}``) and ``compute_s``, the wall
        time of the runs themselves (s).
    """
    rows, series, folders = [], {}, {}
    start = time.perf_counter()
    for run_id, config in runs:
        row: dict[str, Any] = {"run_id": run_id, "status": "ok", "error": "", "broken": ""}
        with tempfile.TemporaryDirectory(prefix="flatfloor-campaign-") as tmp:
            folder = Path(tmp) / run_id
            try:
                result = _run(config, plan, folder if keep_runs else None)
            except Exception as exc:  # noqa: BLE001 - a run that raises is a failed run, recorded with its error
                row.update(status="error", error=f"{type(exc).__name__}: {exc}",
                           traceback=traceback.format_exc(limit=6))
                rows.append(row)
                continue
            metrics = {k: v for k, v in result.metrics.items() if k not in TIMING_KEYS}
            row.update(metrics)
            row["status"] = run_status(metrics, diverged_e_xy)
            broken = run_failures(criteria, metrics)
            row["broken"] = "; ".join(broken)
            series[run_id] = _small_series(result.loop.series)
            if not keep_runs and (broken or row["status"] != "ok"):
                _run(config, plan, folder)  # the same run again (bit for bit), written out
            if folder.is_dir():
                folders[run_id] = _zip_folder(folder)
        rows.append(row)
    return {"rows": rows, "series": series, "folders": folders, "compute_s": time.perf_counter() - start}


def _run(config: dict, plan: Plan, out: Path | None):
    return run_experiment(config, out, plan=plan, controller=shared_controller(config, plan), figures=False)

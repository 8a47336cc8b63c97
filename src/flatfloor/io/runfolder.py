"""Run folders: a run is data on disk, and everything after it (figures, reports,
videos, bags) is made from the folder.

Layout (``RUN_FORMAT = 1``)::

    RUN_DIR/
      config.yaml      the fully resolved config, with flatfloor_version and run_format
      timeseries.npz   sampled series, one row per sample (see SERIES)
      metrics.json     figures of merit (Table 2 errors, firings, impulse, ...)
      plan.json        the planned trajectory, when there is one
      figures/         PNG figures
      bag/             ROS 2 bag (MCAP) of the run, when recorded

The series in ``timeseries.npz`` (N samples; n thrusters; nu = 1 + n):

=============  ==========  ===================================================
key            shape       content
=============  ==========  ===================================================
t              (N,)        time, s
x_true         (N, 7)      true state (theta unwrapped)
y_meas         (N, 7)      latest measurement (theta wrapped)
x_est          (N, 7)      observer estimate (optional)
x_ref          (N, 7)      reference from the plan (optional)
u_cmd          (N, nu)     continuous command of the controller (optional)
valves         (N, n)      valve states applied by the plant (bool)
tau            (N,)        wheel torque applied, N m
floor_wrench   (N, 3)      floor force x, y (N) and torque (N m), world frame
=============  ==========  ===================================================
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from flatfloor import __version__
from flatfloor.core.errors import ConfigError
from flatfloor.core.yamlio import safe_load

__all__ = ["RUN_FORMAT", "REQUIRED_SERIES", "RunFolder", "write_run", "read_run"]

RUN_FORMAT = 1
REQUIRED_SERIES = ("t", "x_true", "y_meas", "valves", "tau", "floor_wrench")


class RunFolderError(ConfigError):
    """A run folder is incomplete, damaged or from another format version."""


@dataclass
class RunFolder:
    """A run loaded from disk: its path, config, series and metrics."""

    path: Path
    config: dict
    series: dict[str, np.ndarray]
    metrics: dict

    @property
    def figures_dir(self) -> Path:
        return self.path / "figures"

    @property
    def plan_path(self) -> Path:
        return self.path / "plan.json"


def _to_builtin(value: Any) -> Any:
    """Make numpy scalars and arrays YAML/JSON-safe."""
    if isinstance(value, dict):
        return {str(k): _to_builtin(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_to_builtin(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def write_run(path: str | Path, config: dict, series: dict[str, np.ndarray], metrics: dict | None = None) -> Path:
    """Write a run folder (creating it); returns its path. ``config`` gets the version keys."""
    path = Path(path)
    missing = [k for k in REQUIRED_SERIES if k not in series]
    if missing:
        raise ValueError(f"series lacks {missing}; a run folder needs {list(REQUIRED_SERIES)}")
    n = len(series["t"])
    for key, value in series.items():
        if len(value) != n:
            raise ValueError(f"series '{key}' has {len(value)} rows, 't' has {n}")
    path.mkdir(parents=True, exist_ok=True)
    (path / "figures").mkdir(exist_ok=True)
    full = {"flatfloor_version": __version__, "run_format": RUN_FORMAT, **_to_builtin(config)}
    (path / "config.yaml").write_text(yaml.safe_dump(full, sort_keys=False))
    np.savez_compressed(path / "timeseries.npz", **{k: np.asarray(v) for k, v in series.items()})
    write_metrics(path, metrics or {})
    return path


def write_metrics(path: str | Path, metrics: dict) -> None:
    """(Re)write ``metrics.json`` of a run folder."""
    Path(path, "metrics.json").write_text(json.dumps(_to_builtin(metrics), indent=2) + "\n")


def read_run(path: str | Path) -> RunFolder:
    """Load a run folder; a clear error if it is incomplete or from another format."""
    path = Path(path)
    if not path.is_dir():
        raise RunFolderError(f"run folder {path}: not a directory; pass the --out folder of 'flatfloor run' or 'simulate'")
    for name in ("config.yaml", "timeseries.npz", "metrics.json"):
        if not (path / name).is_file():
            raise RunFolderError(f"run folder {path}: {name} is missing; the run is incomplete, run it again")
    try:
        config = safe_load((path / "config.yaml").read_text(encoding="utf-8")) or {}
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise RunFolderError(f"run folder {path}: config.yaml is not valid YAML ({exc})") from exc
    fmt = config.get("run_format")
    if fmt != RUN_FORMAT:
        raise RunFolderError(
            f"run folder {path}: run_format is {fmt!r} (flatfloor {config.get('flatfloor_version', '?')}), "
            f"this flatfloor {__version__} reads format {RUN_FORMAT}; re-run it with this version"
        )
    try:
        with np.load(path / "timeseries.npz") as data:
            series = {k: data[k] for k in data.files}
    except (OSError, ValueError) as exc:
        raise RunFolderError(f"run folder {path}: timeseries.npz cannot be read ({exc}); re-run it") from exc
    missing = [k for k in REQUIRED_SERIES if k not in series]
    if missing:
        raise RunFolderError(f"run folder {path}: timeseries.npz lacks {missing}; re-run it with this version")
    try:
        metrics = json.loads((path / "metrics.json").read_text())
    except json.JSONDecodeError as exc:
        raise RunFolderError(f"run folder {path}: metrics.json is not valid JSON ({exc})") from exc
    return RunFolder(path, config, series, metrics)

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
      events.jsonl     the run's events, one JSON object a line (t, level, node, message, ...):
                       a run over nodes' simulator events, thruster faults and their detection
      manifest.json    written last: every file of the run with its size (see below)

Writing is atomic: :func:`staged_run` writes the folder under a hidden temporary
sibling (``.NAME.partial-*``) and renames it into place only when everything is
written, with ``manifest.json`` last; an existing non-empty folder is refused unless
``overwrite`` (then it is replaced whole: nothing of the old run survives).
:func:`read_run` refuses a folder without a manifest, or whose files are missing or
differ in size from it (a truncated or interrupted write, a file of another run), so
``plot``, ``report`` and ``render`` never read half a run. Outputs made later from the
folder (figures, report, video) are added to the manifest by :func:`record_outputs`.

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
imu_gyro       (N,)        IMU z-gyro, rad/s; NaN where it did not sample (only
                           with ``sensors.imu.enabled``)
imu_accel      (N, 2)      IMU accelerometer, body frame, m/s^2; NaN likewise
=============  ==========  ===================================================

Other sensor channels outside ``y_meas`` (a plug-in sensor's) are kept likewise as
``<sensor>_<channel>`` (:mod:`flatfloor.system.log`); :func:`read_run` reads every
series the file has.
"""

from __future__ import annotations

import json
import math
import os
import secrets
import shutil
import tempfile
import zipfile
import zlib
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from flatfloor import __version__
from flatfloor.core.errors import ConfigError
from flatfloor.core.yamlio import safe_load

__all__ = [
    "RUN_FORMAT", "REQUIRED_SERIES", "MANIFEST", "RunFolder", "RunFolderError", "check_out_path", "staged_run", "completing",
    "staged_elsewhere", "scratch_folder", "remove_scratch", "staging_folders", "sibling_folder",
    "write_run", "write_run_files", "write_metrics", "write_events", "read_run", "record_outputs", "dumps_json",
]

RUN_FORMAT = 1
REQUIRED_SERIES = ("t", "x_true", "y_meas", "valves", "tau", "floor_wrench")
MANIFEST = "manifest.json"
_CORE_FILES = ("config.yaml", "timeseries.npz", "metrics.json")
_STAGING: set[Path] = set()
"""Staging folders this process is writing (read_run accepts them before the manifest)."""


class RunFolderError(ConfigError):
    """A run folder is incomplete, damaged, mixed or from another format version."""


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


def _finite_or_null(value: Any, key: str, bad: list[str]) -> Any:
    """``value`` with non-finite floats replaced by None; their keys appended to ``bad``."""
    if isinstance(value, dict):
        return {k: _finite_or_null(v, f"{key}.{k}" if key else k, bad) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite_or_null(v, f"{key}[{i}]", bad) for i, v in enumerate(value)]
    if isinstance(value, float) and not math.isfinite(value):
        bad.append(key)
        return None
    return value


def dumps_json(data: Any) -> str:
    """Strict JSON (no NaN or Infinity tokens) of ``data``, numpy values included; a
    non-finite float is refused with its key (use :func:`write_metrics` for metrics,
    which records such values as null)."""
    bad: list[str] = []
    clean = _finite_or_null(_to_builtin(data), "", bad)
    if bad:
        raise ValueError(f"not finite, cannot be written as JSON: {bad}")
    return json.dumps(clean, indent=2, allow_nan=False) + "\n"


def check_out_path(path: str | Path, *, overwrite: bool = False, what: str = "--out") -> Path:
    """Check that a run folder can be written at ``path`` before any work is done:
    not a file, its parent an existing writable directory, and not an existing
    non-empty folder unless ``overwrite``. Returns the path."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise RunFolderError(f"{what} {path}: is a file, not a folder; choose a folder path")
    parent = path.absolute().parent
    if not parent.is_dir():
        raise RunFolderError(f"{what} {path}: the parent folder {parent} does not exist; create it first")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise RunFolderError(f"{what} {path}: the parent folder {parent} is not writable; choose another place")
    if path.is_dir() and any(path.iterdir()) and not overwrite:
        raise RunFolderError(
            f"{what} {path}: exists and is not empty; choose a new folder, or pass --overwrite to replace it whole"
        )
    return path


def _file_sizes(root: Path) -> dict[str, int]:
    return {p.relative_to(root).as_posix(): p.stat().st_size for p in sorted(root.rglob("*")) if p.is_file()}


def _write_manifest(root: Path, files: dict[str, int]) -> None:
    files = {k: v for k, v in files.items() if k != MANIFEST}
    data = {"run_format": RUN_FORMAT, "flatfloor_version": __version__, "state": "complete", "files": files}
    tmp = root / f".{MANIFEST}.tmp"
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    os.replace(tmp, root / MANIFEST)


@contextmanager
def staged_run(path: str | Path, *, overwrite: bool = False, keep_failed: bool = False) -> Iterator[Path]:
    """Write a run folder atomically: yields a temporary sibling folder to write into;
    on a clean exit the manifest is written and the folder renamed to ``path``
    (replacing an old one whole if ``overwrite``). On an exception (Ctrl-C included)
    the temporary folder is removed and ``path`` is left as it was; with
    ``keep_failed`` it is moved to ``path`` without a manifest instead (its logs can be
    read; :func:`read_run` refuses it)."""
    path = check_out_path(path, overwrite=overwrite)
    parent = path.absolute().parent
    tmp = sibling_folder(parent, f".{path.name}.partial-")
    _STAGING.add(tmp.resolve())
    try:
        yield tmp
        _write_manifest(tmp, _file_sizes(tmp))
        _move_into_place(tmp, path)
    except BaseException:
        if keep_failed:
            _move_into_place(tmp, path)
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        _STAGING.discard(tmp.resolve())


def sibling_folder(parent: str | Path, prefix: str) -> Path:
    """A new empty folder ``parent/PREFIXxxxxxxxx`` (a random suffix), made with the
    permissions of any folder the user makes (``0o777`` less the umask): unlike
    :func:`tempfile.mkdtemp`'s private ``0o700``, a run folder renamed from it can be
    read by the lab's other users as the user's other folders can."""
    parent = Path(parent)
    for _ in range(100):
        candidate = parent / f"{prefix}{secrets.token_hex(4)}"
        try:
            candidate.mkdir(mode=0o777)
        except FileExistsError:
            continue
        return candidate
    raise FileExistsError(f"{parent}: no free name for a new folder {prefix}*")  # pragma: no cover


def _move_into_place(tmp: Path, path: Path) -> None:
    """Rename ``tmp`` to ``path``, replacing (whole) what was there."""
    old = None
    if path.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{path.name}.old-", dir=path.absolute().parent))
        os.replace(path, old / "run")
    os.replace(tmp, path)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def scratch_folder(path: str | Path) -> Path:
    """A new empty folder beside the run folder ``path`` (``.NAME.scratch-XXXX``: the
    same file system, so what is made in it can be renamed into the staged folder),
    for files made ahead of the folder; remove it with :func:`remove_scratch`. Listed
    by :func:`staging_folders` meanwhile, for a last-resort clean-up."""
    path = Path(path)
    scratch = sibling_folder(path.absolute().parent, f".{path.name}.scratch-")
    _STAGING.add(scratch.resolve())
    return scratch


def remove_scratch(scratch: str | Path) -> None:
    """Remove a :func:`scratch_folder` and what is left in it."""
    scratch = Path(scratch)
    shutil.rmtree(scratch, ignore_errors=True)
    _STAGING.discard(scratch.resolve())


def staging_folders() -> list[Path]:
    """The temporary folders :func:`staged_run` is writing into now (for a last-resort
    clean-up when the process must end at once)."""
    return sorted(_STAGING)


def _is_staging(path: Path) -> bool:
    return path.resolve() in _STAGING


@contextmanager
def staged_elsewhere(path: str | Path) -> Iterator[Path]:
    """Inside, treat ``path`` as a folder being staged, as :func:`staged_run` does in
    the process that stages it: for a process that adds files to a folder another
    process is staging (:mod:`flatfloor.experiments.outputs`), so that :func:`read_run`
    reads it before its manifest exists. Writes nothing itself."""
    path = Path(path)
    key = path.resolve()
    added = key not in _STAGING
    _STAGING.add(key)
    try:
        yield path
    finally:
        if added:
            _STAGING.discard(key)


@contextmanager
def completing(path: str | Path) -> Iterator[Path]:
    """Finish a run folder that other processes wrote in place (``flatfloor launch``'s
    nodes): inside, :func:`read_run` accepts it; on a clean exit its manifest is
    written. A no-op around a folder :func:`staged_run` is writing."""
    path = Path(path)
    if _is_staging(path):
        yield path
        return
    _STAGING.add(path.resolve())
    try:
        yield path
        _write_manifest(path, _file_sizes(path))
    finally:
        _STAGING.discard(path.resolve())


def write_run_files(path: str | Path, config: dict, series: dict[str, np.ndarray], metrics: dict | None = None) -> Path:
    """Write a run's config, series and metrics into the folder ``path`` as it is (no
    manifest, no rename): for a folder being staged by :func:`staged_run` (possibly by
    another process, e.g. the simulator node)."""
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
    write_npz(path / "timeseries.npz", series)
    write_metrics(path, metrics or {})
    return path


_SAMPLE_BYTES = 1 << 16
"""Bytes of an array deflated to judge whether deflating it all pays (:func:`write_npz`)."""
_DEFLATE_BELOW = 0.8
"""Deflate an array whose sample shrinks below this fraction of its size; store it else."""


def write_npz(path: str | Path, arrays: dict[str, Any]) -> Path:
    """Write ``arrays`` as an ``.npz`` (what :func:`numpy.load` reads, as from
    :func:`numpy.savez_compressed`), each array deflated only when a sample of it
    (:data:`_SAMPLE_BYTES` from its middle) shrinks below :data:`_DEFLATE_BELOW` of its
    size: valve states, commands and smooth references shrink several-fold, noisy
    float64 states by ~6 %, so these are stored as they are (the 200 s circle's series:
    5.98 MB instead of 5.65 MB, written in 0.06 s CPU instead of 0.24 s)."""
    path = Path(path)
    with zipfile.ZipFile(path, "w", allowZip64=True) as archive:
        for key, value in arrays.items():
            array = np.asanyarray(value)
            raw: np.ndarray | None
            try:
                raw = np.ascontiguousarray(array).reshape(-1).view(np.uint8)
            except (TypeError, ValueError):  # no plain bytes (an object array): deflated unjudged
                raw = None
            deflate = raw is None
            if raw is not None and raw.size:
                mid = max(0, (raw.size - _SAMPLE_BYTES) // 2)
                sample = raw[mid:mid + _SAMPLE_BYTES].tobytes()
                deflate = len(zlib.compress(sample, 1)) < _DEFLATE_BELOW * len(sample)
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED if deflate else zipfile.ZIP_STORED
            with archive.open(info, "w", force_zip64=True) as member:
                np.lib.format.write_array(member, array)
    return path


def write_events(path: str | Path, events: Iterable[dict]) -> Path:
    """``RUN_DIR/events.jsonl``: one JSON object per event (``t``, ``level``, ``node``,
    ``message``, and what the event adds)."""
    out = Path(path) / "events.jsonl"
    with open(out, "w") as fh:
        for event in events:
            fh.write(json.dumps(_to_builtin(event)) + "\n")
    return out


def write_run(
    path: str | Path, config: dict, series: dict[str, np.ndarray], metrics: dict | None = None, *,
    overwrite: bool = False,
) -> Path:
    """Write a complete run folder (atomically, see :func:`staged_run`; into the folder
    itself when it is being staged); returns its path. ``config`` gets the version keys."""
    path = Path(path)
    if _is_staging(path):
        return write_run_files(path, config, series, metrics)
    with staged_run(path, overwrite=overwrite) as tmp:
        write_run_files(tmp, config, series, metrics)
    return path


def write_metrics(path: str | Path, metrics: dict) -> None:
    """(Re)write ``metrics.json`` of a run folder as strict JSON: a non-finite value is
    written as null and its key listed under ``non_finite`` (with ``status_reason``
    saying so). In a complete folder the manifest is updated."""
    bad: list[str] = []
    clean = _finite_or_null(_to_builtin(metrics), "", bad)
    if bad:
        clean["non_finite"] = bad
        note = f"metrics {bad} were not finite (written as null)"
        clean["status_reason"] = f"{clean['status_reason']}; {note}" if clean.get("status_reason") else note
    target = Path(path, "metrics.json")
    tmp = target.with_name(".metrics.json.tmp")
    tmp.write_text(json.dumps(clean, indent=2, allow_nan=False) + "\n")
    os.replace(tmp, target)
    record_outputs(path, [target])


def record_outputs(run_dir: str | Path, paths: Iterable[str | Path]) -> None:
    """Add (or update) files written into a complete run folder after it was made
    (figures, report, video) to its manifest; a no-op for a folder being staged or
    for files outside the folder."""
    root = Path(run_dir)
    manifest = root / MANIFEST
    if not manifest.is_file():
        return
    data = json.loads(manifest.read_text())
    files = data.get("files", {})
    for p in paths:
        p = Path(p)
        try:
            rel = p.resolve().relative_to(root.resolve()).as_posix()
        except ValueError:
            continue
        if p.is_file():
            files[rel] = p.stat().st_size
    _write_manifest(root, files)


def _check_manifest(path: Path) -> None:
    """Refuse a folder whose manifest is missing or whose files do not match it."""
    manifest = path / MANIFEST
    if not manifest.is_file():
        raise RunFolderError(
            f"run folder {path}: {MANIFEST} is missing, so the run was not written to the end (interrupted, or by "
            "an older flatfloor); run it again"
        )
    try:
        files = json.loads(manifest.read_text())["files"]
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise RunFolderError(f"run folder {path}: {MANIFEST} is damaged ({exc}); run it again") from exc
    for rel, size in files.items():
        p = path / rel
        if not p.is_file():
            raise RunFolderError(f"run folder {path}: {rel} is listed in {MANIFEST} but missing; run it again")
        if p.stat().st_size != size:
            raise RunFolderError(
                f"run folder {path}: {rel} is {p.stat().st_size} bytes, {MANIFEST} says {size} (truncated, or a "
                "file of another run); run it again with --overwrite"
            )
    bag = path / "bag"
    if bag.is_dir():
        extra = sorted(p.relative_to(path).as_posix() for p in bag.rglob("*")
                       if p.is_file() and p.relative_to(path).as_posix() not in files)
        if extra:
            raise RunFolderError(
                f"run folder {path}: {extra} are not part of this run ({MANIFEST}); a mixed folder: remove them, "
                "or run it again with --overwrite"
            )


def read_run(path: str | Path) -> RunFolder:
    """Load a complete run folder; a clear error if it is incomplete, damaged, mixed or
    from another format."""
    path = Path(path)
    if not path.is_dir():
        raise RunFolderError(f"run folder {path}: not a directory; pass the --out folder of 'flatfloor run' or 'simulate'")
    for name in _CORE_FILES:
        if not (path / name).is_file():
            raise RunFolderError(f"run folder {path}: {name} is missing; the run is incomplete, run it again")
    if not _is_staging(path):
        _check_manifest(path)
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
    except (OSError, ValueError, EOFError, zlib.error, zipfile.BadZipFile) as exc:
        raise RunFolderError(f"run folder {path}: timeseries.npz cannot be read ({type(exc).__name__}: {exc}); "
                             "re-run it") from exc
    missing = [k for k in REQUIRED_SERIES if k not in series]
    if missing:
        raise RunFolderError(f"run folder {path}: timeseries.npz lacks {missing}; re-run it with this version")
    try:
        metrics = json.loads((path / "metrics.json").read_text())
    except json.JSONDecodeError as exc:
        raise RunFolderError(f"run folder {path}: metrics.json is not valid JSON ({exc})") from exc
    return RunFolder(path, config, series, metrics)

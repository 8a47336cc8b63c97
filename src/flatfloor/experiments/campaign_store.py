"""A campaign's result folder: finished batches as they arrive, the table, the summary.

Layout of ``DIR``::

    campaign.yaml          the campaign file as run
    batches/<id>.json      one file per finished batch: its rows and small series
    runs/<run_id>/         full run folders (runs that failed a criterion, or all with keep_runs)
    results.parquet        one row per run (results.csv when pyarrow is missing)
    summary.json           statistics per group and the criteria's verdicts

Every file is written to a temporary name and renamed into place, so an interrupted
campaign leaves only whole files; a batch file holds only finished runs, so re-running
the campaign into ``DIR`` skips exactly the runs that are on disk.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import zipfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from flatfloor.core.errors import ConfigError
from flatfloor.io.atomic import atomic_write as write_file_atomically
from flatfloor.io.runfolder import sibling_folder

__all__ = ["CampaignStore", "atomic_write", "table_format"]

BATCH_FORMAT = "flatfloor.campaign.batch/1"


def atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically and durably (:func:`flatfloor.io.atomic.atomic_write`),
    making its folder first."""
    path.parent.mkdir(parents=True, exist_ok=True)
    write_file_atomically(path, data, durable=True)


def table_format() -> str:
    """``parquet`` when pyarrow is importable (the 'campaign' extra), else ``csv``."""
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return "csv"
    return "parquet"


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return "bool"
    return "number" if isinstance(value, (int, float)) else "text"


def _cell(value: Any) -> Any:
    """A table cell: numbers, strings and booleans as they are, the rest as JSON."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return json.dumps(value, separators=(",", ":"), sort_keys=True)


class CampaignStore:
    """The result folder ``DIR`` of a campaign (see the module docstring)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if self.path.exists() and not self.path.is_dir():
            raise ConfigError(f"--out {self.path}: exists and is not a folder; give a folder for the results")
        self.batches_dir = self.path / "batches"
        self.runs_dir = self.path / "runs"

    # ---------------------------------------------------------------- batches

    def write_campaign(self, raw: Mapping[str, Any]) -> None:
        atomic_write(self.path / "campaign.yaml", yaml.safe_dump(dict(raw), sort_keys=False).encode())

    def write_batch(self, batch_id: str, result: Mapping[str, Any]) -> None:
        """Store one finished batch (``rows``, ``series``; ``folders`` are unpacked
        into ``runs/``)."""
        for run_id, blob in result.get("folders", {}).items():
            self._unpack(run_id, blob)
        record = {"format": BATCH_FORMAT, "batch": batch_id, "rows": result["rows"],
                  "series": result.get("series", {})}
        text = json.dumps(record, separators=(",", ":"), allow_nan=True)
        atomic_write(self.batches_dir / f"{batch_id}.json", text.encode())

    def _unpack(self, run_id: str, blob: bytes) -> None:
        target = self.runs_dir / run_id
        tmp = sibling_folder(self._mkdir(self.runs_dir), f".{run_id}.")
        with zipfile.ZipFile(io.BytesIO(blob)) as zf:
            zf.extractall(tmp)
        if target.exists():
            import shutil

            shutil.rmtree(target)
        os.replace(tmp, target)

    @staticmethod
    def _mkdir(path: Path) -> Path:
        path.mkdir(parents=True, exist_ok=True)
        return path

    def read_batches(self) -> Iterable[dict]:
        """Every stored batch; unreadable files (not written by a campaign) are skipped."""
        if not self.batches_dir.is_dir():
            return
        for path in sorted(self.batches_dir.glob("*.json")):
            try:
                record = json.loads(path.read_text())
            except (OSError, ValueError):
                continue
            if isinstance(record, dict) and record.get("format") == BATCH_FORMAT:
                yield record

    def finished(self) -> tuple[dict[str, dict], dict[str, dict]]:
        """Rows and small series of the stored runs, by run id."""
        rows: dict[str, dict] = {}
        series: dict[str, dict] = {}
        for record in self.read_batches():
            for row in record["rows"]:
                rows[row["run_id"]] = row
            series.update(record.get("series", {}))
        return rows, series

    # ---------------------------------------------------------------- table

    def table_path(self) -> Path:
        return self.path / f"results.{table_format()}"

    def write_table(self, rows: Sequence[Mapping[str, Any]]) -> Path:
        """The one-row-per-run table (Parquet, else CSV), columns in first-seen order."""
        columns: dict[str, None] = {}
        for row in rows:
            columns.update(dict.fromkeys(row))
        records = [{c: _cell(row.get(c)) for c in columns} for row in rows]
        for c in columns:  # one type per column: a column of mixed kinds is written as JSON text
            kinds = {_kind(r[c]) for r in records if r[c] is not None}
            if len(kinds) > 1:
                for r in records:
                    if r[c] is not None and not isinstance(r[c], str):
                        r[c] = json.dumps(r[c])
        path = self.table_path()
        if path.suffix == ".parquet":
            import pyarrow as pa
            import pyarrow.parquet as pq

            buf = io.BytesIO()
            pq.write_table(pa.Table.from_pylist(records), buf, compression="zstd")
            atomic_write(path, buf.getvalue())
        else:
            text = io.StringIO()
            writer = csv.DictWriter(text, fieldnames=list(columns))
            writer.writeheader()
            writer.writerows(records)
            atomic_write(path, text.getvalue().encode())
        return path

    def write_summary(self, summary: Mapping[str, Any]) -> Path:
        path = self.path / "summary.json"
        atomic_write(path, (json.dumps(_json_safe(summary), indent=2) + "\n").encode())
        return path


def read_table(path: str | Path) -> list[dict]:
    """A campaign table (Parquet or CSV) as rows; CSV cells stay strings."""
    path = Path(path)
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        return pq.read_table(path).to_pylist()
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, Mapping):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value

"""A run's bag written by the output worker from the loop's rows while the loop runs
(:meth:`flatfloor.experiments.outputs.OutputWorker.stream_bag`), so that only its last
chunk, the events and ``metadata.yaml`` are left when the run folder is written.

The bag is made in a scratch folder beside the run folder
(:func:`flatfloor.io.runfolder.scratch_folder`) and renamed into the staged folder
only if it is that folder's bag: the same plan, the same bag settings
(:meth:`flatfloor.ros.bag.RunBag.key`) and the same rows, compared value for value
with the folder's series. Otherwise (or when streaming failed) it is dropped and the
bag made from the folder's files (:func:`flatfloor.ros.bag.write_run_bag`), as
without a stream: the bag is the one of the folder either way, byte for byte
(:meth:`flatfloor.ros.bag.BagWriter.write_batches` cuts its chunks the same however
the rows came).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from flatfloor.io.runfolder import RunFolder, read_run, record_outputs

__all__ = ["StreamedBag"]


class StreamedBag:
    """The bag of a run being logged, from its rows as they come.

    Parameters
    ----------
    scratch : path
        An empty folder on the run folder's file system; the bag is made in
        ``scratch/bag``.
    config : dict
        The config the run folder will record (:func:`flatfloor.experiments.run.run_folder_config`).
    trajectory : Trajectory
        The plan tracked.
    started_unix_ns : int
        The run's ``started_unix_ns``.
    """

    def __init__(self, scratch: str | Path, config: dict, trajectory: Any, started_unix_ns: int) -> None:
        from flatfloor.ros.bag import BAG_DIR, RunBag

        self.trajectory = trajectory
        self.bag = RunBag(Path(scratch) / BAG_DIR, config, trajectory, started_unix_ns=started_unix_ns)
        self._blocks: list[dict[str, np.ndarray]] = []

    def add(self, block: dict[str, np.ndarray]) -> None:
        """Write the next rows (:meth:`flatfloor.system.log.SeriesLog.rows`)."""
        self.bag.add_rows(block)
        self._blocks.append(block)

    def matches(self, run: RunFolder) -> bool:
        """Whether this is the bag of the staged folder ``run``: same plan, settings and
        rows (every series but ``x_ref``, value for value)."""
        from flatfloor.planning.protocol import Plan
        from flatfloor.ros.bag import RunBag

        if not run.plan_path.is_file():
            return False
        trajectory = Plan.load(run.plan_path).trajectory
        if not all(np.array_equal(getattr(trajectory, k), getattr(self.trajectory, k)) for k in ("t", "x", "u", "xdot")):
            return False
        if RunBag.key_of(run.config, trajectory, started_unix_ns=run.metrics.get("started_unix_ns")) != self.bag.key():
            return False
        series = run.series
        keys = set(self._blocks[0]) if self._blocks else set()
        if not self._blocks or keys != set(series) - {"x_ref"}:
            return False
        for key in keys:
            streamed = np.concatenate([block[key] for block in self._blocks])
            if streamed.shape != np.shape(series[key]) or not np.array_equal(
                    streamed, series[key], equal_nan=streamed.dtype.kind == "f"):
                return False
        return True

    def finish_into(self, folder: str | Path) -> bool:
        """Finish the bag and rename it to ``folder/bag`` if it is the staged folder's
        bag (:meth:`matches`) and return True; else drop it and return False."""
        from flatfloor.ros.bag import BAG_DIR, read_events

        folder = Path(folder)
        if not self.matches(read_run(folder)):
            self.abort()
            return False
        path = self.bag.finish(read_events(folder))
        os.replace(path, folder / BAG_DIR)
        record_outputs(folder, sorted((folder / BAG_DIR).iterdir()))
        return True

    def abort(self) -> None:
        """Drop the unfinished bag."""
        self.bag.abort()

"""Monte Carlo campaigns on Dask: many runs, stored as they finish, judged by statistics.

::

    campaign = load_campaign("examples/verify_default.yaml")
    result = run_campaign(campaign, "out/verify", workers=2)          # loopback LocalCluster
    result = run_campaign(campaign, "out/verify", scheduler="tcp://10.0.0.5:8786")  # a lab's cluster
    result.passed, result.summary, result.table_path

Runs that share a plan (same waypoints, planner settings, platform and floor area) are
planned once in the client (:func:`flatfloor.experiments.sweep.plan_groups`), the plan
is scattered to every worker, and the runs go out in batches (one Dask task each) that
reuse, per worker process, the controller's set-up for that plan. Each finished batch
is written to ``DIR/batches/`` at once (atomically); a campaign run again into ``DIR``
skips the runs stored there. A worker lost mid-campaign loses only its unfinished
batches, which the scheduler gives to another worker. On any exit, Ctrl-C included,
the table and the summary are rewritten from what is stored.
"""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from flatfloor.core.errors import ConfigError
from flatfloor.experiments.campaign_spec import Campaign, RunSpec, load_campaign, parse_campaign
from flatfloor.experiments.campaign_stats import summarize_groups, verdict
from flatfloor.experiments.campaign_store import CampaignStore
from flatfloor.experiments.campaign_worker import run_batch
from flatfloor.experiments.sweep import local_client, plan_groups

__all__ = ["CampaignProgress", "CampaignResult", "load_campaign", "parse_campaign", "run_campaign"]

MAX_AUTO_BATCH = 8
TASKS_PER_WORKER = 4


@dataclass
class CampaignProgress:
    """What a progress callback gets after each stored batch."""

    done: int
    """Runs finished, the skipped ones included."""
    total: int
    skipped: int
    """Runs found already stored in ``DIR`` when the campaign started."""
    failures: int
    """Finished runs that diverged, raised or broke a criterion."""
    rows: list[dict]
    """The rows of the batch just stored; empty in the first call, made before any
    run starts."""


@dataclass
class CampaignResult:
    """A finished (or interrupted) campaign, as stored in ``path``."""

    path: Path
    rows: list[dict]
    summary: list[dict]
    passed: bool
    table_path: Path
    ran: int
    skipped: int
    wall_s: float
    batch_compute_s: list[float] = field(default_factory=list)
    """Per batch run here, the time its runs took on the worker (s): the rest of the
    wall time is scheduling, transfer and storage."""
    complete: bool = True
    plan_s: float = 0.0
    """Time spent planning in the client (s), part of ``wall_s``."""


def _batch_size(campaign: Campaign, group_runs: int, workers: int) -> int:
    if campaign.batch_size is not None:
        return campaign.batch_size
    return max(1, min(MAX_AUTO_BATCH, math.ceil(group_runs / (TASKS_PER_WORKER * max(workers, 1)))))


def _batches(campaign: Campaign, todo: Sequence[RunSpec], keys: Sequence[str], workers: int
             ) -> list[tuple[str, str, list[RunSpec]]]:
    """``(batch_id, plan_key, runs)``: runs of one plan, in campaign order, in chunks."""
    by_key: dict[str, list[RunSpec]] = {}
    for run, key in zip(todo, keys):
        by_key.setdefault(key, []).append(run)
    out = []
    for key, runs in by_key.items():
        size = _batch_size(campaign, len(runs), workers)
        for i in range(0, len(runs), size):
            chunk = runs[i:i + size]
            batch_id = hashlib.sha256("".join(r.run_id for r in chunk).encode()).hexdigest()[:16]
            out.append((batch_id, key, chunk))
    return out


def _row(run: RunSpec, worker_row: dict) -> dict:
    row = {"run_id": run.run_id, "group": run.group, **run.params}
    row.update((k, v) for k, v in worker_row.items() if k not in row)
    return row


@contextmanager
def _cluster(workers: int, scheduler: str | None, client: Any) -> Iterator[Any]:
    if client is not None:
        yield client
        return
    if scheduler is not None:
        from distributed import Client

        try:
            own = Client(scheduler, timeout="20s")
        except OSError as exc:
            raise ConfigError(f"--scheduler {scheduler}: no Dask scheduler answers there ({exc}); start one with "
                              "'dask scheduler' and check the address and port") from exc
        try:
            yield own
        finally:
            own.close()
        return
    with local_client(workers) as own:
        yield own


def _worker_version() -> str:
    import flatfloor

    return flatfloor.__version__


def _check_workers(client: Any) -> int:
    """Wait for a worker, check every worker runs this flatfloor; the number of worker threads."""
    import flatfloor

    try:
        client.wait_for_workers(1, timeout=60)
    except TimeoutError as exc:
        raise ConfigError("the Dask cluster has no workers after 60 s; start some with "
                          "'dask worker tcp://SCHEDULER:8786' on the lab's machines") from exc
    versions = client.run(_worker_version)
    wrong = {addr: v for addr, v in versions.items() if v != flatfloor.__version__}
    if wrong:
        raise ConfigError(f"Dask workers {sorted(wrong)} run flatfloor {sorted(set(wrong.values()))}, this client "
                          f"{flatfloor.__version__}; pip install the same flatfloor on every worker machine")
    return max(1, sum(client.nthreads().values()))


def run_campaign(
    campaign: Campaign,
    out: str | Path,
    *,
    workers: int = 2,
    scheduler: str | None = None,
    client: Any = None,
    keep_runs: bool = False,
    progress: Callable[[CampaignProgress], None] | None = None,
) -> CampaignResult:
    """Run every run of ``campaign`` not yet stored in ``out``; store, summarise, judge.

    Parameters
    ----------
    campaign : Campaign
        From :func:`load_campaign` (checked up front).
    out : path
        Result folder (``flatfloor.experiments.campaign_store``); runs stored there are
        skipped.
    workers : int
        Processes of a new loopback ``LocalCluster``; 0 runs in this process. Ignored
        with ``scheduler`` or ``client``.
    scheduler : str, optional
        Address of an existing Dask scheduler, e.g. ``tcp://10.0.0.5:8786``.
    client : distributed.Client, optional
        An existing client (left open).
    keep_runs : bool
        Write a full run folder (``out/runs/<run_id>``) for every run, not only those
        that diverged, raised or broke a criterion.
    progress : callable, optional
        Called with a :class:`CampaignProgress` after each stored batch.

    Returns
    -------
    CampaignResult
        Rows in campaign order, the group summary and the verdict.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise ConfigError(f"workers must be a non-negative integer (0: in this process), got {workers!r}")
    if scheduler is not None and (not isinstance(scheduler, str) or "://" not in scheduler):
        raise ConfigError(f"--scheduler {scheduler!r}: expected a Dask scheduler address such as "
                          "tcp://10.0.0.5:8786 (printed by 'dask scheduler')")
    store = CampaignStore(out)
    store.write_campaign(campaign.raw)
    stored, _series = store.finished()
    wanted = {r.run_id for r in campaign.runs}
    skipped = sum(1 for rid in stored if rid in wanted)
    todo = [r for r in campaign.runs if r.run_id not in stored]
    failures = sum(1 for rid, row in stored.items() if rid in wanted and _failed(row))
    state = {"done": skipped, "failures": failures}
    computes: list[float] = []

    def on_batch(chunk: list[RunSpec], batch_id: str, result: dict) -> None:
        by_id = {r["run_id"]: r for r in result["rows"]}
        rows = [_row(run, by_id[run.run_id]) for run in chunk]
        store.write_batch(batch_id, {**result, "rows": rows})
        computes.append(result["compute_s"])
        state["done"] += len(rows)
        state["failures"] += sum(_failed(r) for r in rows)
        if progress is not None:
            progress(CampaignProgress(state["done"], len(campaign.runs), skipped, state["failures"], rows))

    if progress is not None:
        progress(CampaignProgress(skipped, len(campaign.runs), skipped, failures, []))
    start = time.perf_counter()
    complete = False
    plan_s = 0.0
    try:
        if todo:
            plan_start = time.perf_counter()
            plans, keys = plan_groups([r.config for r in todo], [f"{r.group}, seed {r.params['seed']}" for r in todo])
            plan_s = time.perf_counter() - plan_start
            args = (campaign.criteria, campaign.diverged_e_xy, keep_runs)
            if client is None and scheduler is None and workers == 0:
                for batch_id, key, chunk in _batches(campaign, todo, keys, 1):
                    on_batch(chunk, batch_id, run_batch([(r.run_id, r.config) for r in chunk], plans[key], *args))
            else:
                with _cluster(workers, scheduler, client) as cl:
                    _run_on(cl, campaign, todo, keys, plans, args, on_batch)
        complete = True
    finally:
        result = _finish(campaign, store, time.perf_counter() - start, state["done"] - skipped, skipped, computes,
                         complete)
        result.plan_s = plan_s
    return result


def _run_on(client: Any, campaign: Campaign, todo: list[RunSpec], keys: list[str], plans: dict, args: tuple,
            on_batch: Callable[[list[RunSpec], str, dict], None]) -> None:
    from distributed import as_completed

    n_threads = _check_workers(client)
    batches = _batches(campaign, todo, keys, n_threads)
    scattered = {key: client.scatter(plan, broadcast=True, hash=False) for key, plan in plans.items()}
    futures = {}
    for batch_id, key, chunk in batches:
        future = client.submit(run_batch, [(r.run_id, r.config) for r in chunk], scattered[key], *args,
                               key=f"flatfloor-campaign-{batch_id}", pure=False, retries=1)
        futures[future.key] = (batch_id, chunk, future)
    try:
        for future in as_completed([f for _, _, f in futures.values()]):
            batch_id, chunk, _ = futures[future.key]
            on_batch(chunk, batch_id, future.result())
    finally:
        client.cancel([f for _, _, f in futures.values() if not f.done()])
        client.cancel(list(scattered.values()))


def _failed(row: dict) -> bool:
    return row.get("status") != "ok" or bool(row.get("broken"))


def _finish(campaign: Campaign, store: CampaignStore, wall_s: float, ran: int, skipped: int,
            computes: list[float], complete: bool) -> CampaignResult:
    """Table and summary from every stored run of the campaign (also after an interrupt)."""
    stored, _series = store.finished()
    rows = [stored[r.run_id] for r in campaign.runs if r.run_id in stored]
    param_keys = ["scenario", "preset", "floor", *campaign.grid_keys, "reality", "faults"]
    summary = summarize_groups(rows, campaign.criteria, param_keys)
    passed = verdict(summary) and len(rows) == len(campaign.runs)
    table = store.write_table(rows)
    store.write_summary({"format": "flatfloor.campaign.summary/1", "name": campaign.name,
                         "runs": len(campaign.runs), "stored": len(rows), "complete": len(rows) == len(campaign.runs),
                         "criteria": [c.text for c in campaign.criteria], "passed": passed,
                         "diverged_e_xy": campaign.diverged_e_xy, "param_keys": param_keys, "groups": summary,
                         "run_ids": [r["run_id"] for r in rows]})
    return CampaignResult(store.path, rows, summary, passed, table, ran, skipped, wall_s, computes,
                          complete and len(rows) == len(campaign.runs))

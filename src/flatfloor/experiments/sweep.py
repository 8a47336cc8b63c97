"""Parameter and seed sweeps: many closed-loop runs of one scenario, in parallel on a
Dask ``LocalCluster`` bound to the loopback interface, or in-process.

A sweep is the cartesian product of a *grid* (dotted config paths, each with a list of
values) times a list of seeds (and optionally floors)::

    base = resolve_config("circle", preset="paper")
    rows = sweep(base, {"controller.Q": [[10, 10, 0.3, 1, 1, 0.3, 0.001],
                                         [30, 30, 0.3, 1, 1, 0.3, 0.001]]},
                 seeds=[0, 1, 2], floors=["flat", "default"], workers=2)
    table = summarize(rows, by=["controller.Q", "floor"])

Each waypoint set is planned once in the client (one plan per distinct waypoints,
planner section, platform and floor area) and sent to the workers; each run then has
its own seeded generator, so a sweep gives the same rows whatever the number of
workers. Rows hold only deterministic fields: the run's metrics less its wall times.

The workers are spawned processes that import the caller's main module: a script
that sweeps with ``workers >= 2`` calls :func:`sweep` under
``if __name__ == "__main__":``.
"""

from __future__ import annotations

import copy
import json
import logging
import math
import statistics
from collections import OrderedDict
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from itertools import product
from typing import Any

from flatfloor.core.errors import ConfigError
from flatfloor.experiments.run import build_setup, make_plant, plan_waypoints, run_experiment
from flatfloor.planning.protocol import Plan
from flatfloor.system.config import SECTIONS, TOP_LEVEL_KEYS, deep_merge, validate_config
from flatfloor.system.registry import TRACKER_KINDS

__all__ = [
    "SUMMARY_METRICS",
    "TIMING_KEYS",
    "SweepProgress",
    "expand_grid",
    "format_value",
    "local_client",
    "plan_groups",
    "run_configs",
    "shared_controller",
    "summarize",
    "sweep",
]

SweepProgress = Callable[[int, int, dict], None]
"""``progress(done, total, row)``: called in the caller's process after each run."""

TIMING_KEYS = ("plan_s", "controller_setup_s", "wall_s", "real_time_factor", "started_unix_ns")
"""Run metrics left out of sweep rows: wall times differ from run to run."""

SUMMARY_METRICS = ("e_xy", "e_theta_deg", "firings_per_s")
"""Metrics :func:`summarize` reports by default."""

# Top-level config keys a grid may not vary, with the fix.
_NOT_SWEEPABLE = {
    "seed": "sweep seeds with seeds=[...] (flatfloor sweep --seeds 0,1,2), not with the grid",
    "preset": "a preset is resolved before the sweep: run one sweep per preset "
    "(resolve_config(..., preset=P); flatfloor sweep --preset P)",
    "description": "it is a label, not a parameter",
    "case": "it is a label, not a parameter",
    "platform_source": "it is written by run folders; sweep 'platform' instead",
    "flatfloor_version": "it is written by run folders, not a parameter",
    "run_format": "it is written by run folders, not a parameter",
    "schedule": "it is written by run folders from the block rates; sweep e.g. 'controller.rate_hz' instead",
}


# --------------------------------------------------------------------------- grid


def format_value(value: Any) -> str:
    """``value`` as compact JSON, e.g. ``[30,30,0.3]`` (for messages and tables)."""
    try:
        return json.dumps(value, separators=(",", ":"))
    except (TypeError, ValueError):
        return repr(value)


def _check_key(key: Any, base: Mapping[str, Any] | None) -> list[str]:
    if not isinstance(key, str) or not key or any(not part for part in key.split(".")):
        raise ConfigError(f"grid key {key!r}: expected a dotted config path such as 'controller.Q', "
                          "'modulator.threshold' or 'floor'")
    parts = key.split(".")
    top = parts[0]
    if top in _NOT_SWEEPABLE:
        raise ConfigError(f"grid key {key!r}: '{top}' cannot be swept; {_NOT_SWEEPABLE[top]}")
    if top not in TOP_LEVEL_KEYS:
        allowed = sorted(TOP_LEVEL_KEYS - set(_NOT_SWEEPABLE))
        raise ConfigError(f"grid key {key!r}: unknown config key '{top}'; sweepable keys start with one of {allowed}")
    if len(parts) > 1 and top not in SECTIONS:
        raise ConfigError(f"grid key {key!r}: '{top}' is a single value, not a section of options; use the key '{top}'")
    if base is not None:
        node: Any = base
        for depth, part in enumerate(parts[:-1]):
            node = node.get(part) if isinstance(node, Mapping) else None
            if node is not None and not isinstance(node, Mapping):
                where = ".".join(parts[: depth + 1])
                raise ConfigError(f"grid key {key!r}: '{where}' is {format_value(node)} in the config, not a mapping "
                                  f"of options; sweep '{where}' itself with whole values")
    return parts


def _check_plain(key: str, value: Any) -> None:
    if key == "floor" and not isinstance(value, str):
        raise ConfigError(f"grid 'floor': floors are named by strings ('flat', 'default' or a map PNG), "
                          f"got {format_value(value)}")
    if key in SECTIONS and not isinstance(value, Mapping):
        raise ConfigError(f"grid {key!r}: a whole section is swept with mappings of options, got "
                          f"{format_value(value)}; or sweep one option, e.g. '{key}.rate_hz'")


def _check_values(key: str, values: Any, subkeys: list[str]) -> list[dict[str, Any]]:
    """The values of one grid entry as point fragments ``{subkey: value}``."""
    linked = len(subkeys) > 1
    example = (f"{{{key!r}: [[a1, b1], [a2, b2]]}} (--grid '{key}=[[a1,b1],[a2,b2]]')" if linked
               else f"{{{key!r}: [a, b]}} (--grid {key}=[a,b])")
    if isinstance(values, (str, bytes, Mapping)) or not isinstance(values, Sequence):
        raise ConfigError(f"grid {key!r}: expected a list of values, got {format_value(values)}; e.g. {example}")
    values = list(values)
    if not values:
        raise ConfigError(f"grid {key!r}: no values; give at least one, e.g. {example}")
    seen: set[str] = set()
    fragments = []
    for value in values:
        try:
            text = json.dumps(value, sort_keys=True, allow_nan=False)
        except (TypeError, ValueError):
            raise ConfigError(f"grid {key!r}: value {value!r} is not a plain config value (a number, string, "
                              "boolean, list or mapping of those)") from None
        if text in seen:
            raise ConfigError(f"grid {key!r}: value {format_value(value)} is listed twice; list each value once")
        seen.add(text)
        if linked:
            if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence) \
                    or len(value) != len(subkeys):
                raise ConfigError(f"grid {key!r}: linked keys take one value per key ({len(subkeys)} in a list), "
                                  f"got {format_value(value)}; e.g. {example}")
            fragment = dict(zip(subkeys, value))
        else:
            fragment = {key: value}
        for sub, v in fragment.items():
            _check_plain(sub, v)
        fragments.append(fragment)
    return fragments


def _check_grid(grid: Mapping[str, Any], floors: Sequence[str] | None,
                base: Mapping[str, Any] | None = None) -> dict[str, list[dict[str, Any]]]:
    """Each grid entry's values as point fragments; keys and values checked."""
    if not isinstance(grid, Mapping):
        raise ConfigError(f"grid: expected a mapping of dotted config paths to lists of values, got "
                          f"{format_value(grid)}")
    checked: dict[str, list[dict[str, Any]]] = {}
    paths: list[str] = []
    for key, values in grid.items():
        subkeys = [k.strip() for k in key.split(",")] if isinstance(key, str) else [key]
        for sub in subkeys:
            _check_key(sub, base)
            if sub in paths:
                raise ConfigError(f"grid key {sub!r} is given twice; give each config path once")
            paths.append(sub)
        checked[key] = _check_values(key, values, subkeys)
    for a in paths:
        for b in paths:
            if a != b and b.startswith(a + "."):
                raise ConfigError(f"grid keys {a!r} and {b!r} overlap (one sets the other); keep one of them")
    if floors is not None:
        if "floor" in paths:
            raise ConfigError("floors: give the floors either as floors=[...] (--floors) or as the grid key "
                              "'floor', not both")
        if isinstance(floors, str):
            raise ConfigError(f"floors: expected a list of floor names, got {floors!r}; e.g. ['flat', 'default']")
        checked["floor"] = _check_values("floor", floors, ["floor"])
    return checked


def _points(checked: Mapping[str, list[dict[str, Any]]]) -> list[dict[str, Any]]:
    points = []
    for combo in product(*checked.values()):
        point: dict[str, Any] = {}
        for fragment in combo:
            point.update(fragment)
        points.append(point)
    return points


def expand_grid(grid: Mapping[str, Sequence], floors: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """The points of a grid: its cartesian product, first key outermost.

    Parameters
    ----------
    grid : mapping of str to list
        Dotted config paths (``controller.Q``, ``modulator.threshold``, ``floor``) to
        the values each takes. Linked keys, ``"a,b": [[a1, b1], [a2, b2]]``, vary
        together (one axis).
    floors : list of str, optional
        Floors as a last axis (same as a grid key ``floor``).

    Returns
    -------
    list of dict
        One ``{path: value}`` per point (linked keys apart); ``[{}]`` for an empty
        grid.

    Raises
    ------
    ConfigError
        A key that is not a sweepable config path, or values that are not a
        non-empty list of distinct plain values.
    """
    return _points(_check_grid(grid, floors))


def _overrides(point: Mapping[str, Any]) -> dict:
    out: dict = {}
    for key, value in point.items():
        node = out
        parts = key.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = copy.deepcopy(value)
    return out


def _apply(base: Mapping[str, Any], point: Mapping[str, Any], seed: int | None = None) -> dict:
    config = deep_merge(dict(base), _overrides(point))
    if seed is not None:
        config["seed"] = seed
    return config


def _check_seeds(seeds: Any) -> list[int]:
    if isinstance(seeds, (str, bytes)) or not isinstance(seeds, Sequence) or not seeds:
        raise ConfigError(f"seeds: expected a non-empty list of non-negative integers, got {seeds!r}; "
                          "e.g. [0, 1, 2] (--seeds 0,1,2)")
    for seed in seeds:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ConfigError(f"seeds: {seed!r} is not a non-negative integer; e.g. [0, 1, 2] (--seeds 0,1,2)")
    if len(set(seeds)) != len(seeds):
        raise ConfigError(f"seeds: {list(seeds)} lists a seed twice; list each seed once")
    return list(seeds)


def _check_buildable(config: dict, planner: bool = False) -> None:
    """Build what a run builds (setup, plant, components; the planner too if asked)
    without planning or running: the checks components make only in their
    constructors (e.g. a modulator's threshold range). Types, unknown keys and rates
    are found earlier, without building, by :func:`validate_config`."""
    from flatfloor.system.registry import build_component

    setup = build_setup(config)
    make_plant(setup)
    if planner:
        build_component("planner", setup.config.get("planner"), setup.context)
    for kind in TRACKER_KINDS:
        section = setup.config.get(kind)
        if kind == "allocator" and not section:
            continue
        build_component(kind, section, setup.context)


def _where(point: Mapping[str, Any]) -> str:
    return "sweep point " + (", ".join(f"{k}={format_value(v)}" for k, v in point.items()) or "(base config)")


def _refuse(where: str, exc: Exception) -> ConfigError:
    if isinstance(exc, ConfigError):
        return ConfigError(f"{where}: {exc}")
    return ConfigError(f"{where}: the config does not build ({type(exc).__name__}: {exc}); give values of the "
                       "type the option takes")


# --------------------------------------------------------------------------- running


def _deterministic(metrics: Mapping[str, Any]) -> dict:
    return {k: v for k, v in metrics.items() if k not in TIMING_KEYS}


def _run_one(config: dict, plan: Plan, label: str) -> dict:
    """One run on a worker (or in-process): its deterministic metrics."""
    try:
        result = run_experiment(config, None, plan=plan, controller=shared_controller(config, plan), figures=False)
    except ConfigError as exc:
        raise ConfigError(f"{label}: {exc}") from exc
    return _deterministic(result.metrics)


def _plan_key(setup: Any) -> str:
    """What a plan depends on: waypoints, planner section, platform, floor area."""
    return json.dumps({
        "waypoints": setup.waypoints.to_dict()["waypoints"],
        "planner": setup.config.get("planner"),
        "platform": setup.platform.to_dict(),
        "floor_area": list(setup.floor.floor_area),
    }, sort_keys=True, default=str)


_CONTROLLERS: OrderedDict[str, Any] = OrderedDict()
_CONTROLLERS_KEPT = 4


def shared_controller(config: dict, plan: Plan) -> Any:
    """A copy of the config's controller reset on ``plan.trajectory``, built once per
    process for each plan and controller set-up (TVLQR's linearisation and Riccati
    sweep take seconds on the 200 s circle) and reused by every run that shares them.

    The copy is fresh (:func:`copy.deepcopy` of the reset controller), so a controller
    that keeps state between commands starts every run as ``reset`` left it. The last
    few set-ups are kept per process.
    """
    from flatfloor.system.registry import build_component

    setup = build_setup(config)
    key = json.dumps({"plan": _plan_key(setup), "trajectory": id(plan.trajectory),
                      "controller": config.get("controller"), "sensors": config.get("sensors"),
                      "floor": config.get("floor"),
                      "plant_dt": setup.context.plant_dt}, sort_keys=True, default=str)
    controller = _CONTROLLERS.get(key)
    if controller is None:
        controller = build_component("controller", config.get("controller"), setup.context)
        controller.reset(plan.trajectory)
        _CONTROLLERS[key] = controller
        while len(_CONTROLLERS) > _CONTROLLERS_KEPT:
            _CONTROLLERS.popitem(last=False)
    else:
        _CONTROLLERS.move_to_end(key)
    return copy.deepcopy(controller)


def plan_groups(configs: Sequence[dict], labels: Sequence[str]) -> tuple[dict[str, Plan], list[str]]:
    """One plan per distinct plan key of ``configs`` (planned here), and each config's key."""
    plans: dict[str, Plan] = {}
    keys = []
    for config, label in zip(configs, labels):
        try:
            setup = build_setup(config)
            key = _plan_key(setup)
            if key not in plans:
                plans[key] = plan_waypoints(setup)[0]
        except ConfigError as exc:
            raise ConfigError(f"{label}: {exc}") from exc
        keys.append(key)
    return plans, keys


@contextmanager
def local_client(workers: int) -> Iterator[Any]:
    """A Dask client on a new ``LocalCluster`` of ``workers`` single-threaded worker
    processes, bound to 127.0.0.1, no dashboard; closed on exit."""
    from distributed import Client, LocalCluster

    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"workers must be a positive integer for a cluster, got {workers!r}")
    # No dashboard; the scheduler's small HTTP server (health routes) would otherwise
    # take the fixed port 8787, so it gets a free loopback port too.
    with LocalCluster(host="127.0.0.1", dashboard_address=None, n_workers=workers, threads_per_worker=1,
                      processes=True, silence_logs=logging.ERROR,
                      scheduler_kwargs={"dashboard_address": "127.0.0.1:0"}) as cluster, Client(cluster) as client:
        yield client


def run_configs(
    configs: Sequence[dict],
    *,
    workers: int = 2,
    progress: SweepProgress | None = None,
    client: Any = None,
    labels: Sequence[str] | None = None,
) -> list[dict]:
    """Run resolved configs (no run folders), sharing one plan per waypoint set.

    Parameters
    ----------
    configs : list of dict
        Resolved configs (:func:`~flatfloor.experiments.resolve_config`), each with its
        own ``seed``.
    workers : int
        Worker processes of a new loopback ``LocalCluster``; 0 or 1 runs in this
        process. Ignored when ``client`` is given.
    progress : callable, optional
        ``progress(done, total, metrics)`` after each run, in this process.
    client : distributed.Client, optional
        An existing Dask client to run on (left open).
    labels : list of str, optional
        One per config, prefixed to errors raised by its run.

    Returns
    -------
    list of dict
        Each run's metrics less :data:`TIMING_KEYS`, in the order of ``configs``.
    """
    on_result = None
    if progress is not None:
        total = len(configs)
        count = [0]

        def on_result(_i: int, metrics: dict) -> None:
            count[0] += 1
            progress(count[0], total, metrics)

    return _run_all(list(configs), labels, workers, client, on_result)


def _run_all(configs: list[dict], labels: Sequence[str] | None, workers: int, client: Any,
             on_result: Callable[[int, dict], None] | None) -> list[dict]:
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise ConfigError(f"workers must be a non-negative integer (0 or 1: in this process), got {workers!r}")
    if labels is None:
        labels = [f"run {i} (seed {c.get('seed', 0)})" for i, c in enumerate(configs)]
    labels = list(labels)
    if len(labels) != len(configs):
        raise ConfigError(f"labels: {len(labels)} labels for {len(configs)} configs; give one per config")
    plans, keys = plan_groups(configs, labels)
    rows: list[dict] = [{} for _ in configs]
    if client is None and workers <= 1:
        for i, (config, key, label) in enumerate(zip(configs, keys, labels)):
            rows[i] = _run_one(config, plans[key], label)
            if on_result is not None:
                on_result(i, rows[i])
        return rows
    if client is None:
        with local_client(workers) as own:
            return _run_on(own, configs, keys, labels, plans, on_result)
    return _run_on(client, configs, keys, labels, plans, on_result)


def _run_on(client: Any, configs: list[dict], keys: list[str], labels: list[str], plans: dict[str, Plan],
            on_result: Callable[[int, dict], None] | None) -> list[dict]:
    from distributed import as_completed

    scattered = {key: client.scatter(plan, broadcast=True, hash=False) for key, plan in plans.items()}
    futures = [client.submit(_run_one, config, scattered[key], label, pure=False)
               for config, key, label in zip(configs, keys, labels)]
    index = {future.key: i for i, future in enumerate(futures)}
    rows: list[dict] = [{} for _ in futures]
    try:
        for future in as_completed(futures):
            i = index[future.key]
            rows[i] = future.result()
            if on_result is not None:
                on_result(i, rows[i])
    finally:
        client.cancel([f for f in futures if not f.done()])
        client.cancel(list(scattered.values()))
    return rows


def sweep(
    base_config: dict,
    grid: Mapping[str, Sequence],
    seeds: Sequence[int],
    floors: Sequence[str] | None = None,
    workers: int = 2,
    progress: SweepProgress | None = None,
    *,
    client: Any = None,
) -> list[dict]:
    """Run every point of ``grid`` (times ``floors``) for every seed.

    Parameters
    ----------
    base_config : dict
        A resolved config (:func:`~flatfloor.experiments.resolve_config`) the points
        override.
    grid : mapping of str to list
        Dotted config paths to their values, e.g. ``{"controller.Q": [...],
        "modulator.threshold": [0.7, 0.8]}``; linked keys ``"a,b": [[a1, b1], ...]``
        vary together; ``{}`` sweeps seeds (and floors) only.
    seeds : list of int
        Seeds of every point.
    floors : list of str, optional
        Floors as a last grid axis (``"flat"``, ``"default"``, a map PNG).
    workers : int
        Worker processes of a loopback ``LocalCluster``; 0 or 1 runs in this process
        (same rows).
    progress : callable, optional
        ``progress(done, total, row)`` after each run, in this process.
    client : distributed.Client, optional
        Run on this existing client instead of a new cluster.

    Returns
    -------
    list of dict
        One row per point and seed, seed innermost: ``{path: value, ..., "seed": s,
        <metrics less wall times>}`` (linked keys give one entry per path).

    Raises
    ------
    ConfigError
        A bad grid key or value, seed list or worker count (named, with the fix),
        before anything runs.
    """
    if not isinstance(base_config, Mapping):
        raise ConfigError(f"base_config: expected a resolved config mapping (resolve_config(...)), got "
                          f"{type(base_config).__name__}")
    checked = _check_grid(grid, floors, base_config)
    seeds = _check_seeds(seeds)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise ConfigError(f"workers must be a non-negative integer (0 or 1: in this process), got {workers!r}")
    # Every value, then every point, validated (keys, types, rates) before anything is built.
    for key, fragments in checked.items():
        for fragment in fragments:
            value = next(iter(fragment.values())) if len(fragment) == 1 else list(fragment.values())
            try:
                validate_config(_apply(base_config, fragment))
            except ConfigError as exc:
                raise _refuse(f"grid {key!r} = {format_value(value)}", exc) from exc
    points = _points(checked)
    for point in points:
        try:
            validate_config(_apply(base_config, point))
        except ConfigError as exc:
            raise _refuse(_where(point), exc) from exc
    for key, fragments in checked.items():
        for fragment in fragments:
            value = next(iter(fragment.values())) if len(fragment) == 1 else list(fragment.values())
            try:
                _check_buildable(_apply(base_config, fragment), planner=any(k.startswith("planner") for k in fragment))
            except Exception as exc:  # noqa: BLE001 - any failure to build is the value's fault
                raise _refuse(f"grid {key!r} = {format_value(value)}", exc) from exc
    configs, labels, params = [], [], []
    for point in points:
        where = _where(point)
        try:
            _check_buildable(_apply(base_config, point))
        except Exception as exc:  # noqa: BLE001
            raise _refuse(where, exc) from exc
        for seed in seeds:
            configs.append(_apply(base_config, point, seed))
            labels.append(f"{where}, seed {seed}")
            params.append(point)

    def row_of(i: int, metrics: dict) -> dict:
        row = {k: copy.deepcopy(v) for k, v in params[i].items()}
        row["seed"] = configs[i]["seed"]
        row.update((k, v) for k, v in metrics.items() if k not in row)
        return row

    on_result = None
    if progress is not None:
        count = [0]

        def on_result(i: int, metrics: dict) -> None:
            count[0] += 1
            progress(count[0], len(configs), row_of(i, metrics))

    results = _run_all(configs, labels, workers, client, on_result)
    return [row_of(i, metrics) for i, metrics in enumerate(results)]


# --------------------------------------------------------------------------- summary


def _group_key(value: Any) -> str:
    return json.dumps(value, sort_keys=True, default=str)


def summarize(rows: Sequence[Mapping[str, Any]], by: Sequence[str],
              metrics: Sequence[str] = SUMMARY_METRICS) -> list[dict]:
    """Statistics over seeds of each group of rows.

    Parameters
    ----------
    rows : list of dict
        Sweep rows (:func:`sweep`).
    by : list of str
        Keys whose values define a group (usually the grid keys and ``floor``); ``[]``
        makes one group of all rows.
    metrics : list of str
        Metrics to summarise (default ``e_xy``, ``e_theta_deg``, ``firings_per_s``).

    Returns
    -------
    list of dict
        One per group, in order of first appearance: ``{key: value, ..., "n": runs,
        "seeds": [...], metric: {"median", "mean", "min", "max"}, ...}``.
    """
    if isinstance(by, str):
        raise ConfigError(f"by: expected a list of keys, got {by!r}; e.g. by=[{by!r}]")
    groups: dict[str, list[Mapping[str, Any]]] = {}
    for i, row in enumerate(rows):
        missing = [k for k in list(by) + list(metrics) if k not in row]
        if missing:
            raise ConfigError(f"summarize: row {i} has no key(s) {missing}; by and metrics must be keys of "
                              f"every row, e.g. {sorted(row)[:12]}")
        groups.setdefault(_group_key([row[k] for k in by]), []).append(row)
    out = []
    for members in groups.values():
        entry: dict[str, Any] = {k: copy.deepcopy(members[0][k]) for k in by}
        entry["n"] = len(members)
        entry["seeds"] = [m.get("seed") for m in members]
        for name in metrics:
            values = [float(m[name]) for m in members]
            if any(math.isnan(v) for v in values):
                entry[name] = {"median": math.nan, "mean": math.nan, "min": math.nan, "max": math.nan}
                continue
            entry[name] = {"median": statistics.median(values), "mean": statistics.fmean(values),
                           "min": min(values), "max": max(values)}
        out.append(entry)
    return out

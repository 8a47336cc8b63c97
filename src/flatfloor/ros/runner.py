"""``flatfloor run --nodes``: the experiment of :func:`flatfloor.experiments.run_experiment`
with every component in its own process, writing the same run folder.

The run folder gets, besides the in-process layout (``config.yaml``,
``timeseries.npz``, ``metrics.json``, ``plan.json``, ``figures/``, ``bag/``; the bag
recorded off the wire by the recorder node, as ``ros2 bag record`` would, in both
modes):
``events.jsonl`` (the simulator's events: start, fail-safe tripped or cleared, end)
and ``nodes/`` (the config every node read, the Cyclone DDS XML, one log per node,
and the figures each node contributed to the metrics).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

from flatfloor.io.bagoptions import BagOptions
from flatfloor.io.runfolder import completing, read_run, staged_run, write_events, write_metrics
from flatfloor.ros.bag import BAG_DIR, write_run_bag
from flatfloor.ros.dds import RosSettings
from flatfloor.ros.launch import DEFAULT_NODES, EventCallback, Launcher, LaunchError, LaunchSpec, NodeSpec

__all__ = ["NodesRunResult", "run_nodes", "finalize_run", "default_nodes"]

DETERMINISTIC_METRICS = (
    "e_x", "e_y", "e_xy", "e_theta_deg", "e_xy_max", "e_theta_max_deg", "e_xy_final", "firings_per_s", "openings",
    "impulse_Ns", "wheel_saturated_s", "wheel_torque_clipped_s", "valve_violations", "duration_s", "plan_cost",
)
"""Metrics a lockstep run over nodes shares with the in-process run of the same config
(the others are wall times)."""


class NodesRunError(LaunchError):
    """A run over nodes did not complete."""


@dataclass
class NodesRunResult:
    """A finished run over nodes: its folder, metrics, the launcher's last states and
    the DDS domain it ran on."""

    path: Path
    metrics: dict
    exit_code: int
    states: list
    domain_id: int


def default_nodes(mode: str = "lockstep", respawn: tuple[str, ...] = ()) -> list[NodeSpec]:
    """The nodes of a run in start order (the same in both modes; ``mode`` is kept for
    callers); the simulator is required, the recorder records the wire."""
    return [NodeSpec(role, role, required=role == "sim", respawn=role in respawn) for role in DEFAULT_NODES]


def finalize_run(out: str | Path, *, figures: bool = True) -> dict:
    """Complete a run folder the nodes wrote: merge their figures (plan and controller
    set-up times, plan cost, the controller's statistics) into ``metrics.json``, make ``bag/`` from the run folder
    unless a recorder node wrote one, draw the figures; returns the metrics."""
    out = Path(out)
    if not (out / "metrics.json").is_file():
        raise NodesRunError(f"{out}: the simulator wrote no metrics.json; see {out / 'nodes' / 'sim.log'}")
    with completing(out):
        metrics = json.loads((out / "metrics.json").read_text())
        sidecars = (("planner", ("plan_s", "plan_cost")), ("controller", ("controller_setup_s", "controller_stats")))
        for name, keys in sidecars:
            sidecar = out / "nodes" / f"{name}.json"
            if sidecar.is_file():
                data = json.loads(sidecar.read_text())
                metrics.update({k: data[k] for k in keys if k in data})
        run = read_run(out)
        _merge_faults(out, run, metrics)
        write_metrics(out, metrics)
        if BagOptions.from_config(run.config).enabled and not (out / BAG_DIR / "metadata.yaml").is_file():
            write_run_bag(out)
        if figures:
            from flatfloor.viz.figures import plot_run

            plot_run(run)
    return metrics


def _merge_faults(out: Path, run, metrics: dict) -> None:
    """The run's fault metrics and events (as the in-process run's) from the faults
    configured and the observer node's detections and safe stop (its sidecar), when the
    run has a detector or faults."""
    config = run.config
    if not (config.get("detector") or config.get("faults")):
        return
    from flatfloor.core.messages import FaultDetection
    from flatfloor.experiments.run import fault_events, fault_metrics
    from flatfloor.model.platform import Platform
    from flatfloor.sim.faults import parse_faults

    platform = Platform.from_dict(config["platform"])
    sidecar = out / "nodes" / "observer.json"
    names = [t.name for t in platform.thrusters]
    found = []
    stop = None
    if sidecar.is_file():
        data = json.loads(sidecar.read_text())
        for d in data.get("detections", []):
            found.append(FaultDetection(names.index(d["thruster"]), d["thruster"], d["mode"], d["t_detected"],
                                        d["t_onset"], d["scale"]))
        stop = data.get("safe_stop")
    metrics.update(fault_metrics(parse_faults(config.get("faults"), platform), found, stop, run.series, names))
    if stop is not None and metrics.get("status") == "safe_stop":  # the observer's reason, as the in-process run's
        metrics["status_reason"] = stop["reason"]
    events_path = out / "events.jsonl"
    events = [json.loads(line) for line in events_path.read_text().splitlines()] if events_path.is_file() else []
    write_events(out, sorted(events + fault_events(metrics), key=lambda e: e["t"]))


def run_nodes(
    config: dict,
    out: str | Path,
    *,
    settings: RosSettings | None = None,
    nodes: list[NodeSpec] | None = None,
    on_event: EventCallback | None = None,
    figures: bool = True,
    launcher_hook=None,
    overwrite: bool = False,
    on_launcher=None,
) -> NodesRunResult:
    """Run ``config`` (resolved) over ROS 2 nodes into run folder ``out``, written
    atomically (:func:`flatfloor.io.runfolder.staged_run`; a failed run leaves ``out``
    without a manifest, with the nodes' logs). ``overwrite`` replaces an existing
    non-empty ``out`` whole.

    Parameters
    ----------
    settings : RosSettings, optional
        Domain, interface, mode, timeouts (default: lockstep on loopback, on a private
        domain).
    nodes : list of NodeSpec, optional
        Default: :func:`default_nodes`.
    on_event : callable, optional
        The launcher's events (see :data:`flatfloor.ros.launch.EventCallback`).
    launcher_hook : callable, optional
        ``hook(launcher)`` called after every node started (tests kill nodes there).
    on_launcher : callable, optional
        ``on_launcher(launcher)`` called before any node starts (the CLI routes SIGTERM
        to :meth:`~flatfloor.ros.launch.Launcher.terminate` there).
    """
    settings = settings or RosSettings()
    bag = BagOptions.from_config(config)
    # One bag epoch for every node: the run's wall-clock start, fixed before they start.
    config = {**config, "bag": {**(config.get("bag") or {}), "epoch": bag.epoch_ns(time.time_ns())}}
    if nodes is None:
        nodes = [n for n in default_nodes(settings.mode) if bag.enabled or n.role != "recorder"]
    with staged_run(out, overwrite=overwrite, keep_failed=True) as tmp:
        spec = LaunchSpec(config, nodes, settings, tmp)
        launcher = Launcher(spec, on_event=on_event)
        try:
            if on_launcher is not None:
                on_launcher(launcher)
            launcher.start()
            if launcher_hook is not None:
                launcher_hook(launcher)
            code = launcher.wait()
        finally:
            launcher.stop()
            launcher.close()
        if launcher.terminated:
            raise NodesRunError(f"terminated (SIGTERM); every node was stopped; logs in {Path(out) / 'nodes'}")
        if code != 0:
            raise NodesRunError(f"the simulator exited with code {code}; see {Path(out) / 'nodes' / 'sim.log'}")
        metrics = finalize_run(tmp, figures=figures)
    return NodesRunResult(Path(out), metrics, code, launcher.states(), launcher.reservation.domain_id)

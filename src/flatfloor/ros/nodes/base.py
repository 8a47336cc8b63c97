"""What every flatfloor node has: a participant, /rosout, the plan, a stop flag, and a
way to tell its supervisor that it is ready and how far it got.

A node never prints: it reports through ``report(kind, text)`` (kinds ``log``,
``ready``, ``progress``), which the ``flatfloor node`` command turns into lines that
``flatfloor launch`` reads.
"""

from __future__ import annotations

import gc
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import ClassVar

from flatfloor.core.errors import FlatfloorError
from flatfloor.core.trajectory import Trajectory
from flatfloor.experiments.run import build_setup
from flatfloor.ros import codec
from flatfloor.ros.dds import Participant, RosSettings
from flatfloor.ros.interfaces import topic
from flatfloor.system.schedule import Schedule

__all__ = ["RosNode", "Reporter", "NodeError", "StampedInbox"]

Reporter = Callable[[str, str], None]
"""``report(kind, text)``: ``kind`` is ``log`` (text: ``LEVEL: message``), ``ready``
or ``progress`` (text: ``sim_s total_s``)."""


class NodeError(FlatfloorError, RuntimeError):
    """A node cannot go on (no plan, no first command, a peer that never came)."""


def _silent(kind: str, text: str) -> None:
    return None


class StampedInbox:
    """Messages of one topic by stamp (ns); the first sample of a stamp wins, later
    duplicates (a repeated announcement) are dropped."""

    def __init__(self) -> None:
        self._items: dict[int, object] = {}

    def put(self, ns: int, msg) -> bool:
        """Store ``msg`` under ``ns``; False if that stamp was already there."""
        if ns in self._items:
            return False
        self._items[ns] = msg
        return True

    def get(self, ns: int):
        return self._items.get(ns)

    def __contains__(self, ns: int) -> bool:
        return ns in self._items

    def latest(self, at_or_before: int | None = None):
        """The message with the largest stamp (not after ``at_or_before``), or None."""
        keys = [k for k in self._items if at_or_before is None or k <= at_or_before]
        return self._items[max(keys)] if keys else None

    def prune(self, below: int) -> None:
        """Forget stamps before ``below`` (keeps the newest of them, for fallbacks)."""
        old = [k for k in self._items if k < below]
        if len(old) > 1:
            keep = max(old)
            for k in old:
                if k != keep:
                    del self._items[k]


class RosNode:
    """Base of the nodes: build with the run config and the ROS settings, call :meth:`run`.

    Parameters
    ----------
    config : dict
        The resolved run config (:func:`flatfloor.experiments.resolve_config`).
    settings : RosSettings
    out : path, optional
        Run folder; nodes that have something for it write there.
    name : str, optional
        Node name (default: the role).
    report : callable, optional
        See :data:`Reporter`.
    """

    role: ClassVar[str] = "node"

    def __init__(self, config: dict, settings: RosSettings, *, out: str | Path | None = None,
                 name: str | None = None, report: Reporter | None = None) -> None:
        self.config = config
        self.settings = settings
        self.out = Path(out) if out is not None else None
        self.name = name or self.role
        self.report = report or _silent
        self.setup = build_setup(config)
        Schedule.from_config(config, 0.0)  # refuse bad rates at start, not at the plan
        self.participant = Participant(self.name, settings)
        self._rosout = self.participant.publisher(topic("rosout"))
        self._stopping = False
        self.sim_ns = 0
        self._trajectory: Trajectory | None = None
        self._clock: codec.SimClock | None = None
        self._schedule: Schedule | None = None

    # ------------------------------------------------------------------ the plan's parts
    def _unplanned(self, what: str) -> NodeError:
        return NodeError(f"{self.name}: {what} is used before the plan arrived")

    @property
    def trajectory(self) -> Trajectory:
        """The adopted plan's trajectory (:class:`NodeError` before the plan)."""
        if self._trajectory is None:
            raise self._unplanned("the trajectory")
        return self._trajectory

    @property
    def clock(self) -> codec.SimClock:
        """The sim clock of the plan (:class:`NodeError` before the plan)."""
        if self._clock is None:
            raise self._unplanned("the clock")
        return self._clock

    @property
    def schedule(self) -> Schedule:
        """The block schedule of the plan (:class:`NodeError` before the plan)."""
        if self._schedule is None:
            raise self._unplanned("the schedule")
        return self._schedule

    # ------------------------------------------------------------------ lifecycle
    def run(self) -> int:  # pragma: no cover - overridden
        raise NotImplementedError

    def stop(self) -> None:
        """Ask :meth:`run` to finish (safe from a signal handler)."""
        self._stopping = True
        self.participant.wake()

    @property
    def stopping(self) -> bool:
        return self._stopping

    def log(self, level: str, text: str) -> None:
        """A log line on ``/rosout`` (stamped with sim time) and to the supervisor."""
        self._rosout.publish(codec.log_message(self.sim_ns, level, self.name, text))
        self.report("log", f"{level.upper()}: {text}")

    def ready(self) -> None:
        """Tell the supervisor this node is up (its readers and writers exist).

        Objects made so far (modules, the plan, the components) are frozen out of the
        garbage collector's reach (:func:`gc.freeze`): a full collection in the loop
        would otherwise walk them all and stall a tick by tens of milliseconds. With a
        fault detector, what a fault's reconfiguration imports is loaded first, so that
        a detection does not wait for it (:func:`flatfloor.control.allocation.prepare_reconfiguration`)."""
        if self.config.get("detector"):
            from flatfloor.control.allocation import prepare_reconfiguration

            prepare_reconfiguration()
        gc.collect()
        gc.freeze()
        self.log("info", f"{self.role} ready on domain {self.settings.domain_id}")
        self.report("ready", self.name)

    def spin(self, timeout_s: float, everything: bool = False) -> bool:
        """Wait up to ``timeout_s`` for data on a waking subscription (any, with
        ``everything``) or :meth:`stop`; True if woken early."""
        woke = self.participant.wait(timeout_s, everything=everything)
        if woke and self._stopping:
            self.participant.clear_wake()
        return woke

    # ------------------------------------------------------------------ the plan
    def plan_subscription(self):
        return self.participant.subscription(topic("planned_trajectory"))

    def wait_for_plan(self, sub, timeout_s: float | None = None) -> Trajectory | None:
        """Wait for the planner's trajectory; sets :attr:`trajectory`, :attr:`clock`
        and :attr:`schedule`.
        None if stopped first; :class:`NodeError` after ``timeout_s`` (default: the
        startup timeout)."""
        timeout_s = self.settings.startup_timeout_s if timeout_s is None else timeout_s
        deadline = time.monotonic() + timeout_s
        while not self._stopping:
            msgs = sub.take()
            if msgs:
                self.take_plan(msgs[-1])
                return self.trajectory
            left = deadline - time.monotonic()
            if left <= 0:
                raise NodeError(
                    f"{self.name}: no plan on {topic('planned_trajectory').name} after {timeout_s:g} s; is the "
                    f"planner running on domain {self.settings.domain_id} (flatfloor node planner)?"
                )
            self.spin(min(left, 0.1))
        return None

    def take_plan(self, msg) -> None:
        """Adopt a plan message (the first one; later plans are ignored by a running node)."""
        if self._trajectory is not None:
            return
        try:
            trajectory = codec.trajectory_from(msg)
        except ValueError as exc:
            raise NodeError(f"{self.name}: the plan on planned_trajectory is malformed ({exc})") from exc
        self._trajectory = trajectory
        self._clock = codec.SimClock(trajectory.t0, self.setup.context.plant_dt)
        self._schedule = Schedule.from_config(self.config, trajectory.duration)

    # ------------------------------------------------------------------ run folder
    def write_sidecar(self, data: dict) -> None:
        """Write ``RUN_DIR/nodes/<name>.json`` (figures the run folder's metrics take)."""
        if self.out is None:
            return
        folder = self.out / "nodes"
        folder.mkdir(parents=True, exist_ok=True)
        (folder / f"{self.name}.json").write_text(json.dumps(data, indent=2) + "\n")



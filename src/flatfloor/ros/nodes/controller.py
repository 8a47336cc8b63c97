"""The controller node: estimates in, the continuous input out.

Subscribes ``estimate`` and the plan; publishes ``control`` at every controller tick.
The configured controller (``controller:`` section) is reset on the plan once, at
start (its offline work, timed into ``controller_setup_s``); at a controller tick it
runs :func:`flatfloor.system.ticks.control` (the controller, then the allocator if the
config names one), as the in-process loop does. A controller with ``stats`` (MPC) has
them written to the run's ``controller_stats`` when the node stops.
An estimate stamped with a controller tick is answered with that tick's input; an
estimate repeated for the last tick is answered again with the same input. The thruster
health an estimate carries (the observer node's fault detector) is handed to the
allocator (:func:`flatfloor.system.ticks.reconfigure`) before the input is made, and
goes on with the input to the modulator node. The first estimate that carries a safe stop
resets the controller onto holding its pose (:func:`flatfloor.system.fault_response.hold_of`),
as the in-process loop's hold controller does, for the rest of the run.
"""

from __future__ import annotations

import time

import numpy as np

from flatfloor.core.messages import ThrusterHealth
from flatfloor.ros import codec
from flatfloor.ros.interfaces import topic
from flatfloor.ros.nodes.base import RosNode
from flatfloor.system import ticks
from flatfloor.system.fault_response import hold_of
from flatfloor.system.registry import build_component
from flatfloor.system.schedule import check_block_rate

__all__ = ["ControllerNode"]


class ControllerNode(RosNode):
    """Runs the configured controller and allocator as a node."""

    role = "controller"

    def __init__(self, config, settings, **kwargs) -> None:
        super().__init__(config, settings, **kwargs)
        ctx = self.setup.context
        self.controller = build_component("controller", config.get("controller"), ctx)
        allocator = config.get("allocator")
        self.allocator = build_component("allocator", allocator, ctx) if allocator else None
        self._plan = self.plan_subscription()
        self.setup_s = 0.0
        self._last: int | None = None
        self._u: np.ndarray | None = None  # control of the last tick
        self._health: ThrusterHealth | None = None  # the health the allocator was given (None: all healthy)
        self._holding = False  # a safe stop's hold has taken over

    def run(self) -> int:
        if self.wait_for_plan(self._plan) is None:
            return 0
        check_block_rate(self.schedule, "controller", self.controller)
        start = time.perf_counter()
        self.controller.reset(self.trajectory)
        self.setup_s = time.perf_counter() - start
        if self.allocator is not None:
            self.allocator.reset()
        self.write_sidecar({"controller_setup_s": self.setup_s})
        self._estimates = self.participant.subscription(topic("estimate"))
        self._control_pub = self.participant.publisher(topic("control"))
        self.ready()
        realtime = self.settings.mode == "realtime"
        while not self.stopping:
            msgs = self._estimates.take()
            if realtime and len(msgs) > 1:
                msgs = self._newest_control_tick(msgs)
            for msg in msgs:
                self._handle(msg)
            self.spin(0.1)
        stats = getattr(self.controller, "stats", None)
        if isinstance(stats, dict):  # e.g. MPC: solves, fallbacks, solve times (as the in-process run reports)
            self.write_sidecar({"controller_setup_s": self.setup_s, "controller_stats": stats})
        return 0

    def _newest_control_tick(self, msgs: list) -> list:
        stamped = [(self.clock.tick(codec.stamp_ns(m.header.stamp)), m) for m in msgs]
        wanted = [m for k, m in stamped if k is not None and self.schedule.controls(k)]
        return wanted[-1:]

    def _handle(self, msg) -> None:
        ns = codec.stamp_ns(msg.header.stamp)
        tick = self.clock.tick(ns)
        if tick is None or not self.schedule.controls(tick):
            return
        if self._last is not None and tick <= self._last:
            if tick == self._last and self._u is not None:
                self._control_pub.publish(codec.control_message(self._u, ns, self._health))
            return
        t = self.clock.time(tick)
        estimate = codec.estimate_from(msg, t)
        health = codec.health_from(msg)
        if not codec.same_health(health, self._health):
            self._health = health
            ticks.reconfigure(health or ThrusterHealth.nominal(self.setup.platform.n_thrusters), self.allocator)
        if not self._holding and (stop := codec.safe_stop_from(msg)) is not None:
            self.controller.reset(hold_of(stop, self.setup.platform.nu))
            self._holding = True
            self.log("warn", f"safe stop: holding the pose from t = {stop['t_start']:.3f} s")
        u = ticks.control(self.controller, self.allocator, t, estimate)
        self._u, self._last, self.sim_ns = u, tick, ns
        self._control_pub.publish(codec.control_message(u, ns, self._health))


"""The modulator node: the continuous input in, valve states and wheel torque out.

Subscribes ``control``, the plan and, when some modulator ticks are not controller
ticks, ``/clock`` (otherwise the input of a tick announces it); at every modulator tick
it modulates (:func:`flatfloor.system.ticks.modulate`) the input of the latest
controller tick at or before it and publishes
``thrusters_command`` then ``wrench/reaction_wheel``, stamped with the tick.
In lockstep it waits for that input. A tick whose input never came is given up once
a later tick is announced (the simulator has moved on: it tripped its fail-safe), and
in real-time mode it then uses the newest input it has (zeros before the first).
The thruster health an input carries (a fault detection, see the observer node) is
handed to the modulator (:func:`flatfloor.system.ticks.reconfigure`) before it
modulates that input.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from flatfloor.core.messages import ThrusterHealth
from flatfloor.ros import codec
from flatfloor.ros.interfaces import topic
from flatfloor.ros.nodes.base import RosNode, StampedInbox
from flatfloor.system import ticks
from flatfloor.system.registry import build_component
from flatfloor.system.schedule import check_block_rate

__all__ = ["ModulatorNode"]


class ModulatorNode(RosNode):
    """Runs the configured modulator (``modulator:`` section) as a node."""

    role = "modulator"

    def __init__(self, config, settings, **kwargs) -> None:
        super().__init__(config, settings, **kwargs)
        ctx = self.setup.context
        self.modulator = build_component("modulator", config.get("modulator"), ctx)
        self._plan = self.plan_subscription()
        self._controls = StampedInbox()
        self._pending: deque[int] = deque()
        self._last: int | None = None
        self._sent: tuple | None = None  # (valves, wheel) messages of the last tick
        self._zero = np.zeros(self.setup.platform.nu)
        self._health: ThrusterHealth | None = None  # the health the modulator was given (None: all healthy)

    def run(self) -> int:
        self.modulator.reset()
        if self.wait_for_plan(self._plan) is None:
            return 0
        sched = self.schedule
        check_block_rate(sched, "modulator", self.modulator)
        # Step a spare modulator once: compiled kernels load now, not at the first tick.
        spare = build_component("modulator", self.config.get("modulator"), self.setup.context)
        spare.reset()
        spare.modulate(self.clock.t0, self._zero)
        # When every modulator tick is a controller tick, the input of the tick announces
        # it and the clock is not needed.
        self._use_clock = sched.modulate % sched.control != 0
        p = self.participant
        self._clock_sub = p.subscription(topic("clock")) if self._use_clock else None
        self._control_sub = p.subscription(topic("control"), wake=not self._use_clock)
        self._valves_pub = p.publisher(topic("thrusters_command"))
        self._wheel_pub = p.publisher(topic("wheel_command"))
        self.ready()
        while not self.stopping:
            self._drain()
            self._handle_pending()
            self.spin(0.1, everything=bool(self._pending))
        return 0

    def _announce(self, ns: int) -> None:
        tick = self.clock.tick(ns)
        if tick is None or not self.schedule.modulates(tick):
            return
        if self._last is not None and tick <= self._last:
            if tick == self._last and self._sent is not None:
                self._valves_pub.publish(self._sent[0])  # a repeated announcement: answer again
                self._wheel_pub.publish(self._sent[1])
            return
        if not self._pending or tick > self._pending[-1]:
            self._pending.append(tick)

    def _drain(self) -> None:
        for msg in self._control_sub.take():
            ns = codec.stamp_ns(msg.header.stamp)
            fresh = self._controls.put(ns, msg)
            if not self._use_clock and (fresh or ns == self._last_ns):
                self._announce(ns)
        if self._clock_sub is not None:
            for msg in self._clock_sub.take():
                self._announce(codec.stamp_ns(msg.clock))

    @property
    def _last_ns(self) -> int | None:
        return self.clock.ns(self._last) if self._last is not None else None

    def _handle_pending(self) -> None:
        realtime = self.settings.mode == "realtime"
        while self._pending:
            tick = self._pending[0]
            newer = len(self._pending) > 1
            ns_u = self.clock.ns(self.schedule.last_control(tick))
            msg = self._controls.get(ns_u)
            if msg is None:
                if not newer:
                    return
                if not realtime:
                    self._pending.popleft()  # the simulator went on without this tick
                    continue
                msg = self._controls.latest(ns_u)
            u = codec.control_from(msg) if msg is not None else self._zero
            health = codec.health_from(msg) if msg is not None else self._health
            if not codec.same_health(health, self._health):
                self._health = health
                ticks.reconfigure(health or ThrusterHealth.nominal(self.setup.platform.n_thrusters), self.modulator)
            self._modulate(tick, u)
            self._pending.popleft()

    def _modulate(self, tick: int, u) -> None:
        ns = self.clock.ns(tick)
        command = ticks.modulate(self.modulator, self.clock.time(tick), u)
        valves, wheel = self._sent = codec.command_messages(command, ns)
        self._valves_pub.publish(valves)
        self._wheel_pub.publish(wheel)
        self._last, self.sim_ns = tick, ns
        self._controls.prune(ns)

"""The observer node: measurements and the commands applied in, estimates out.

Subscribes ``pose``, ``twist``, ``joint_states``, ``thrusters_command``,
``wrench/reaction_wheel``, the plan, ``imu`` when the config enables the IMU
(``sensors.imu.enabled``) and, when some event ticks of the schedule are not
measurement ticks, ``/clock`` (otherwise the samples announce every tick); publishes
``estimate`` at every event tick and ``odom`` at every measurement tick (when someone
listens).

With the IMU the node builds the measurement the in-process suite gives, channels
included (:func:`flatfloor.ros.codec.measurement_from` with the IMU sample): at the
measurement ticks where the IMU samples (:meth:`ObserverNode.imu_due`: every
``sensors.imu.rate_hz`` decimation-th row, not the first) it waits for the ``imu``
sample too; at the others the measurement has no IMU channels. Whether the filter fuses
them is ``observer.use_imu`` (which refuses a config without the IMU, as in-process).

Each announced tick ``k`` is handled by the tick function the in-process loop calls,
:func:`flatfloor.system.ticks.estimate`: predict over every interval since the last
handled tick (:func:`flatfloor.system.ticks.predict_intervals`: split at the
schedule's event ticks, each with the command of the latest modulator tick at its
start), then fuse the measurement of tick ``k`` if it is a measurement tick. In
lockstep the node waits until those inputs have arrived, so its estimates are the
in-process loop's, bit for bit. In real-time mode it waits only while tick ``k`` is
the newest announced; after that it goes on with what it has (the newest command, no
update). A command from before the node (re)started is taken as all valves closed.

With a fault detector (``detector:`` section) the node hosts it, as the in-process
loop runs it: :func:`flatfloor.system.ticks.detect` after the estimate, fed the same
intervals and updated at the detector's ticks; on a detection (or a health the detector
hands on without one: ``detector.online_efficiency``) the observer takes the new health
(:func:`flatfloor.system.ticks.reconfigure`), and every estimate from then on carries it (``thruster_efficiency``, ``thruster_stuck_open``) to the controller node,
which hands it on with its input to the modulator node. The detections go to /rosout
and to the node's sidecar (``nodes/observer.json``), from which the run's
``faults_detected`` are made. A detection that calls for a safe stop
(:func:`flatfloor.system.fault_response.safe_stop_for`, as in-process) starts one: every
estimate from then on carries it (``safe_stop``), so the controller node holds the pose
(:func:`~flatfloor.system.fault_response.hold_of`) and the simulator node ends the run
with status ``safe_stop`` at its end; the sidecar keeps it for the run's metrics.
"""

from __future__ import annotations

import bisect

import numpy as np

from flatfloor.core.messages import Estimate, FaultDetection, Measurement, ThrusterHealth, ValveCommand
from flatfloor.ros import codec
from flatfloor.ros.interfaces import topic
from flatfloor.ros.nodes.base import NodeError, RosNode, StampedInbox
from flatfloor.system import ticks
from flatfloor.system.fault_response import safe_stop_for
from flatfloor.system.registry import build_component

__all__ = ["ObserverNode"]


class ObserverNode(RosNode):
    """Runs the configured observer (``observer:`` section) as a node."""

    role = "observer"

    def __init__(self, config, settings, **kwargs) -> None:
        super().__init__(config, settings, **kwargs)
        ctx = self.setup.context
        self.observer = build_component("observer", config.get("observer"), ctx)
        section = config.get("detector")
        self.detector = build_component("detector", section, ctx) if section else None
        self._detections: list[FaultDetection] = []
        self._health: ThrusterHealth | None = None  # what the estimates carry (None: all healthy)
        self._revision = 0  # the detector's health_revision the estimates carry
        self._safe_stop: dict | None = None  # the safe stop under way, which the estimates carry
        self._detect_every = 1
        self._plan = self.plan_subscription()
        self._pending: list[int] = []
        self._last: int | None = None      # last tick handled
        self._start: int | None = None     # tick of the reset
        self._estimate: Estimate | None = None
        n = self.setup.platform.n_thrusters
        self._closed = ValveCommand(np.zeros(n, dtype=bool), 0.0)
        sensors = self.setup.sensor_config
        self._sensors = sensors
        self._imu_every: int | None = sensors.imu_decimation if sensors.imu.enabled else None

    def run(self) -> int:
        if self.wait_for_plan(self._plan) is None:
            return 0
        sched = self.schedule
        self._warm_up()
        # When every event tick is a measurement tick, the samples announce the ticks and
        # the clock is not needed; the node wakes on the last sample of a tick.
        self._use_clock = sched.control % sched.measure != 0 or sched.modulate % sched.measure != 0
        p = self.participant
        self._clock_sub = p.subscription(topic("clock")) if self._use_clock else None
        keys: tuple[str, ...] = ("pose", "twist", "joint_states", "thrusters_command", "wheel_command")
        if self._imu_every is not None:
            keys += ("imu",)  # published before the mocap's samples: joint_states still completes a tick
        self._subs = {key: p.subscription(topic(key), wake=key == "joint_states" and not self._use_clock)
                      for key in keys}
        self._inbox = {key: StampedInbox() for key in self._subs}
        self._estimate_pub = p.publisher(topic("estimate"))
        self._odom_pub = p.publisher(topic("odom"))
        self.ready()
        while not self.stopping:
            self._drain()
            self._handle_pending()
            self.spin(0.1, everything=bool(self._pending))
        return 0

    def _warm_up(self) -> None:
        """Step a spare observer once, so that compiled kernels are loaded before the
        first tick rather than during it (the first call of a cached numba kernel
        takes ~0.1 s)."""
        spare = build_component("observer", self.config.get("observer"), self.setup.context)
        t0, dt = self.clock.t0, self.clock.dt
        x0 = self.trajectory.state_at(t0)
        spare.reset(Measurement(t0, x0))
        spare.predict(dt, self._closed)
        spare.update(Measurement(t0 + dt, x0))

    # ------------------------------------------------------------------ inputs
    def _announce(self, ns: int) -> None:
        """Tick of stamp ``ns`` announced (by the clock or by a sample)."""
        tick = self.clock.tick(ns)
        if tick is None:
            return
        if self._last is not None and tick <= self._last:
            if tick == self._last and self._estimate is not None:
                self._publish(tick)  # a repeated announcement: answer again
            return
        i = bisect.bisect_left(self._pending, tick)
        if i == len(self._pending) or self._pending[i] != tick:
            self._pending.insert(i, tick)

    def _drain(self) -> None:
        if self._clock_sub is not None:
            for msg in self._clock_sub.take():
                self._announce(codec.stamp_ns(msg.clock))
        for key, sub in self._subs.items():
            announces = key in ("pose", "twist", "joint_states") and not self._use_clock
            for msg in sub.take():
                ns = codec.stamp_ns(msg.header.stamp)
                fresh = self._inbox[key].put(ns, msg)
                if announces and (fresh or key == "joint_states"):
                    self._announce(ns)

    def imu_due(self, tick: int) -> bool:
        """True when the IMU sampled at measurement tick ``tick``: the suite's rule
        (:meth:`flatfloor.sim.sensors.config.SensorConfig.imu_reports_at`) at its row."""
        row = self.schedule.row(tick)
        return row is not None and self._sensors.imu_reports_at(row)

    def _measurement(self, tick: int, may_skip: bool = False):
        """The measurement of tick ``tick`` (with the IMU's sample when it is due); None
        while a sample is missing (in real time, when it may skip, a missing IMU sample
        only leaves its channels out)."""
        ns = self.clock.ns(tick)
        pose, twist, joint = (self._inbox[key].get(ns) for key in ("pose", "twist", "joint_states"))
        if pose is None or twist is None or joint is None:
            return None
        imu = None
        if self.imu_due(tick):
            imu = self._inbox["imu"].get(ns)
            if imu is None and not may_skip:
                return None
        return codec.measurement_from(pose, twist, joint, self.clock.time(tick), imu)

    def _command(self, m: int, may_skip: bool):
        """Command of modulator tick ``m`` (applied until the next); None to wait."""
        ns = self.clock.ns(m)
        valves, wheel = self._inbox["thrusters_command"].get(ns), self._inbox["wheel_command"].get(ns)
        if valves is not None and wheel is not None:
            return codec.command_from(valves, wheel)
        if self._start is not None and m < self._start:
            return self._closed
        if may_skip:
            valves = self._inbox["thrusters_command"].latest(ns)
            wheel = self._inbox["wheel_command"].latest(ns)
            return codec.command_from(valves, wheel) if valves is not None and wheel is not None else self._closed
        return None

    # ------------------------------------------------------------------ ticks
    def _handle_pending(self) -> None:
        realtime = self.settings.mode == "realtime"
        while self._pending:
            tick = self._pending[0]
            may_skip = realtime and len(self._pending) > 1
            if not self._handle(tick, may_skip):
                return
            self._pending.pop(0)

    def _handle(self, tick: int, may_skip: bool) -> bool:
        """Handle tick ``tick``; False to wait for inputs."""
        sched, dt = self.schedule, self.clock.dt
        if self._last is None:  # start on the first measurement
            if not sched.measures(tick):
                return True
            meas = self._measurement(tick, may_skip)
            if meas is None:
                return may_skip
            self._estimate = self.observer.reset(meas)
            if self.detector is not None:
                self.detector.reset(meas)
                self._detect_every = max(1, int(round(1.0 / (self.detector.rate_hz * dt))))
            self._start = self._last = tick
            self._publish(tick)
            return True
        meas = None
        if sched.measures(tick):
            meas = self._measurement(tick, may_skip)
            if meas is None and not may_skip:
                return False
        intervals = []
        for steps, modulation in ticks.predict_intervals(sched, self._last, tick):
            command = self._command(modulation, may_skip)
            if command is None:
                return False
            intervals.append((steps, command))
        self._estimate = ticks.estimate(self.observer, dt, intervals, meas, self._current_estimate())
        if self.detector is not None:
            self._detect(tick, intervals, meas)
        self._last = tick
        self.sim_ns = self.clock.ns(tick)
        self._publish(tick)
        self._prune(tick)
        return True

    def _detect(self, tick: int, intervals: list, meas: Measurement | None) -> None:
        """The detector's step at ``tick`` (as the in-process loop's); on a detection the
        observer reconfigures and the estimates carry the new health."""
        assert self.detector is not None
        due = meas if meas is not None and tick % self._detect_every == 0 else None
        t = self.clock.time(tick)
        found = ticks.detect(self.detector, self.clock.dt, intervals, t, due, self._estimate)
        # A detection, or a health the detector hands on without one at its update, as
        # FaultResponse.handle in-process.
        revision = None if due is None and not found else ticks.health_revision(self.detector, found, self._revision)
        if revision is None:
            return
        self._revision = revision
        self._detections.extend(found)
        self._health = health = self.detector.health
        ticks.reconfigure(health, self.observer)
        for d in found:
            self.log("warn", f"fault detected at t = {t:.3f} s: thruster {d.name} {d.mode}")
        cfg = getattr(self.detector, "config", None)
        if self._safe_stop is None:
            self._safe_stop = safe_stop_for(self.setup.platform, health, t, self._current_estimate().x,
                                            max_counter_duty=getattr(cfg, "max_counter_duty", 0.7),
                                            hold_s=getattr(cfg, "safe_stop_hold_s", 10.0))
            if self._safe_stop is not None:
                self.log("error", self._safe_stop["reason"])
        self.write_sidecar({"detections": [
            {"thruster": d.name, "mode": d.mode, "t_detected": d.t_detected, "t_onset": d.t_onset, "scale": d.scale}
            for d in self._detections], "safe_stop": self._safe_stop})

    def _current_estimate(self) -> Estimate:
        """The estimate so far (set by the reset on the first measurement)."""
        if self._estimate is None:
            raise NodeError(f"{self.name}: no estimate before the first measurement")
        return self._estimate

    def _publish(self, tick: int) -> None:
        ns = self.clock.ns(tick)
        est = self._current_estimate()
        self._estimate_pub.publish(codec.estimate_message(est, ns, self._health, self._safe_stop))
        if self.schedule.measures(tick) and self._odom_pub.has_readers:
            self._odom_pub.publish(codec.odometry(est.x, ns, est.covariance))

    def _prune(self, tick: int) -> None:
        below = self.clock.ns(self.schedule.last_modulation(tick))
        for inbox in self._inbox.values():
            inbox.prune(below)

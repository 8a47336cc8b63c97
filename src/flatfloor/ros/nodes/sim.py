"""The simulator node: the plant and the sensors, the clock, the fail-safe, the series.

Publishes ``/clock`` at every event tick of the loop's schedule, the mocap and encoder
samples (``pose``, ``twist``, ``joint_states``) and ``ground_truth/odom`` and
``wrench/floor`` at every measurement tick, and with the IMU enabled its sample
(``imu``) at the measurement ticks where it sampled (before the mocap's); takes ``thrusters_command`` and
``wrench/reaction_wheel`` and applies them to the plant.

Lockstep (the default): at a modulator tick the simulator waits for the command
stamped with that tick, then integrates to the next event tick; nothing else paces
it, so a run is deterministic and equals the in-process run with the same seed. At
the first tick it re-announces the tick every :data:`REPEAT_S` until the first
command comes (nodes answer a repeated tick with the same answer), so a node whose
discovery was slow cannot stall the start.

Real-time mode: ticks are paced by the wall clock (``realtime_factor``); each
interval is integrated with the newest command that arrived by its end.

Fail-safe: if no command arrives for ``command_timeout_s`` of wall time, the
simulator closes every valve and zeroes the wheel torque, publishes that command on
the command topics (so observers and recorders see what is applied), logs a warning
on ``/rosout`` and in ``RUN_DIR/events.jsonl``, and keeps running at real-time pace
(``realtime_factor``), recording. When commands come again (a restarted node), it
logs that and goes on.

Safe stop: when the estimates carry a safe stop (the observer node's fault detector, see
:mod:`flatfloor.ros.nodes.observer`), the simulator ends the run at its end, as the
in-process loop does (the tick of ``t_end`` is neither sensed nor logged), with status
``safe_stop``.

With a run folder it writes ``config.yaml``, ``timeseries.npz``, ``metrics.json`` and
``events.jsonl`` at the end (or when stopped): the same series as the in-process loop,
with the estimate and the controller's input taken from ``estimate`` and ``control``
(NaN where none arrived, e.g. while the controller was down).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from flatfloor.core.messages import ValveCommand
from flatfloor.experiments.run import make_plant, make_sensors, run_folder_config, run_metrics
from flatfloor.io.runfolder import record_outputs, write_events, write_run_files
from flatfloor.ros import codec
from flatfloor.ros.interfaces import topic
from flatfloor.ros.nodes.base import NodeError, RosNode, StampedInbox
from flatfloor.ros.tf import TfBroadcaster
from flatfloor.sim.streams import RandomStreams
from flatfloor.system import ticks
from flatfloor.system.log import SeriesLog

__all__ = ["SimNode", "REPEAT_S"]

REPEAT_S = 0.25
"""Wall seconds between re-announcements of a tick whose command is awaited at start."""
SETTLE_S = 0.3
"""Wall seconds the matched-reader counts must stay unchanged before the first tick."""


class SimNode(RosNode):
    """The simulated platform as a node (plant backend, sensors and seed from the config)."""

    role = "sim"

    def __init__(self, config, settings, **kwargs) -> None:
        super().__init__(config, settings, **kwargs)
        streams = RandomStreams(int(config.get("seed", 0)))  # one stream per component, as in run_experiment
        self.sensors = make_sensors(self.setup, streams)
        self.plant = make_plant(self.setup, streams.generator("plant"))
        p = self.participant
        self._plan = self.plan_subscription()
        self._pubs = {key: p.publisher(topic(key)) for key in
                      ("clock", "pose", "twist", "joint_states", "ground_truth", "floor_wrench",
                       "thrusters_command", "wheel_command")}
        # The sim's own fail-safe commands must not count as commands received.
        # The modulator sends the valves, then the wheel torque: the latter completes a
        # command and wakes the simulator.
        self._cmd_subs = {key: p.subscription(topic(key), ignore_local=True, wake=key == "wheel_command")
                          for key in ("thrusters_command", "wheel_command")}
        self._log_subs = {key: p.subscription(topic(key), wake=False) for key in ("estimate", "control")}
        self._inbox = {key: StampedInbox() for key in ("thrusters_command", "wheel_command")}
        self.series_log: SeriesLog | None = None
        # The IMU's samples (sensors.imu.enabled), with the covariances its config gives.
        self._imu_var = codec.imu_variances(self.setup.sensor_config) if self.setup.sensor_config.imu.enabled else None
        if self._imu_var is not None:
            self._pubs["imu"] = p.publisher(topic("imu"))
        self._tf = TfBroadcaster(p, self.setup.platform)  # /tf from the ground truth, /tf_static (flatfloor.ros.tf)
        self.events: list[dict] = []
        self.latencies: list[float] = []
        self.failsafe = False
        self.failsafe_trips = 0
        self.failsafe_ticks = 0
        self.started_unix_ns = time.time_ns()  # the bag's epoch (flatfloor.io.bagoptions)
        self._newest_command_ns: int | None = None
        self._last_command_wall = 0.0
        self._announced: dict[int, float] = {}
        self._wall0: float | None = None
        self._safe_stop: dict | None = None  # the safe stop the estimates announced

    # ------------------------------------------------------------------ run
    def run(self) -> int:
        if self.wait_for_plan(self._plan) is None:
            return 0
        self.ready()
        traj, clock = self.trajectory, self.clock
        sched = self.schedule
        n = self.setup.platform.n_thrusters
        self._closed = ValveCommand(np.zeros(n, dtype=bool), 0.0)
        self._settle()
        spare = make_plant(self.setup, np.random.default_rng(0))  # compiled kernels load now, not at the first tick
        spare.reset(traj.state_at(clock.t0))
        spare.advance(self._closed.valves, 0.0, 1)
        x = self.plant.reset(traj.state_at(clock.t0))
        meas = ticks.sense(self.sensors, clock.t0, x)
        self.series_log = rows = SeriesLog(sched, n, self.setup.platform.nu, channels=self.sensors.channels)
        command = self._closed
        self.event("info", "run started", tick=0)
        wall0 = time.perf_counter()
        report_every = max(1, sched.n_total // 100)
        next_report = 0
        tick = 0
        finished = True
        while True:
            t, ns = clock.time(tick), clock.ns(tick)
            self.sim_ns = ns
            if tick > 0 and self._safe_stop is not None and t >= self._safe_stop["t_end"] - 1e-9:
                break  # the hold is over (as FaultResponse.ends in-process)
            if tick > 0 and sched.measures(tick):
                meas = ticks.sense(self.sensors, t, x)
            self._announce(tick, x, meas)
            if sched.modulates(tick):
                got = self._await_command(tick, x, meas)
                if got is None:  # stopped
                    finished = False
                    break
                command = got
                for inbox in self._inbox.values():
                    inbox.prune(ns)
            if sched.measures(tick):
                ticks.log(rows, self.plant, tick, t, x, meas, command)
            if tick == sched.n_total or self.stopping:
                finished = tick == sched.n_total
                break
            nxt = sched.next_tick(tick)
            if self.settings.mode == "realtime":
                command = self._pace(nxt, command)
            x = ticks.actuate(self.plant, command, nxt - tick)
            if self.failsafe:
                self.failsafe_ticks += nxt - tick
            tick = nxt
            if tick >= next_report:
                self.report("progress", f"{tick * clock.dt:.3f} {sched.n_total * clock.dt:.3f}")
                next_report = tick + report_every
        wall = time.perf_counter() - (self._wall0 if self._wall0 is not None else wall0)
        ended = ("run finished" if self._safe_stop is None else
                 f"run ended by the safe stop at t = {clock.time(tick):.3f} s")
        self.event("info", ended if finished else f"run stopped at t = {clock.time(tick):.3f} s", tick=tick)
        self._collect(rows, finish_wait_s=1.0 if finished else 0.2)
        if self.out is not None and rows.n > 0:
            self._write(self.out, rows, wall, tick)
        for pub in self._pubs.values():
            pub.wait_for_acks(1.0)
        self._rosout.wait_for_acks(1.0)
        return 0

    # ------------------------------------------------------------------ start
    def _settle(self) -> None:
        """Wait (briefly) until discovery of the other nodes' readers has settled."""
        deadline = time.monotonic() + 5.0
        last, since = None, time.monotonic()
        while time.monotonic() < deadline and not self.stopping:
            counts = tuple(pub.matched for pub in self._pubs.values())
            if counts != last:
                last, since = counts, time.monotonic()
            elif sum(counts) > 0 and time.monotonic() - since >= SETTLE_S:
                return
            self.spin(0.05)

    # ------------------------------------------------------------------ ticks
    def _announce(self, tick: int, x: np.ndarray, meas, repeat: bool = False) -> None:
        """Publish tick ``tick``: the samples, then the clock (which completes the tick
        for the nodes that follow it), then the simulation-only topics."""
        ns = self.clock.ns(tick)
        measures = self.schedule.measures(tick)
        if measures:
            if self._imu_var is not None and meas.fresh("gyro"):
                channels = meas.channels or {}
                self._pubs["imu"].publish(codec.imu_message(channels["gyro"][0], channels["accel"], ns, self._imu_var))
            pose, twist, joint = codec.measurement_messages(meas, ns)
            self._pubs["pose"].publish(pose)
            self._pubs["twist"].publish(twist)
            self._pubs["joint_states"].publish(joint)
        if self._pubs["clock"].has_readers:
            self._pubs["clock"].publish(codec.clock(ns))
        if not repeat and tick > 0 and self.schedule.modulates(tick):
            self._announced[ns] = time.perf_counter()
        if measures:
            if self._pubs["ground_truth"].has_readers:
                self._pubs["ground_truth"].publish(codec.ground_truth(x, ns))
            self._tf.publish(x, ns)
            if self._pubs["floor_wrench"].has_readers:
                self._pubs["floor_wrench"].publish(codec.floor_wrench(self.plant.floor_wrench, ns))

    def _drain(self) -> None:
        for key, sub in self._cmd_subs.items():
            for msg in sub.take():
                ns = codec.stamp_ns(msg.header.stamp)
                if self._inbox[key].put(ns, msg) and ns in self._inbox["thrusters_command"] \
                        and ns in self._inbox["wheel_command"]:
                    self._on_command(ns)
        if self.series_log is not None:
            for msg in self._log_subs["estimate"].take():
                tick = self.clock.tick(codec.stamp_ns(msg.header.stamp))
                if tick is not None:
                    self.series_log.put_estimate(tick, msg.state, msg.disturbance)
                if self._safe_stop is None:
                    self._safe_stop = codec.safe_stop_from(msg)
            for msg in self._log_subs["control"].take():
                tick = self.clock.tick(codec.stamp_ns(msg.header.stamp))
                if tick is not None:
                    self.series_log.put_control(tick, codec.control_from(msg))

    def _on_command(self, ns: int) -> None:
        """A complete command (valves and wheel) for stamp ``ns`` arrived."""
        now = time.perf_counter()
        announced = self._announced.pop(ns, None)
        if announced is not None:
            self.latencies.append(now - announced)
        if self._newest_command_ns is None or ns > self._newest_command_ns:
            self._newest_command_ns = ns
            self._last_command_wall = now

    def _command_at(self, ns: int) -> ValveCommand | None:
        valves, wheel = self._inbox["thrusters_command"].get(ns), self._inbox["wheel_command"].get(ns)
        if valves is None or wheel is None:
            return None
        return codec.command_from(valves, wheel)

    def _newest_command(self) -> ValveCommand:
        """The newest complete command (its halves stay in the inboxes:
        :meth:`StampedInbox.prune` keeps the newest stamp)."""
        ns = self._newest_command_ns
        command = None if ns is None else self._command_at(ns)
        if command is None:
            raise NodeError(f"{self.name}: no complete command received yet")
        return command

    def _started_wall(self) -> float:
        """Wall time of the first command (set by :meth:`_await_command`)."""
        if self._wall0 is None:
            raise NodeError(f"{self.name}: paced before the first command")
        return self._wall0

    def _await_command(self, tick: int, x, meas) -> ValveCommand | None:
        """The command for modulator tick ``tick`` (lockstep: wait for it; real-time:
        the newest so far), or the fail-safe's; None if stopped. The first tick waits
        for its command in both modes (with re-announcements)."""
        ns = self.clock.ns(tick)
        first = self._wall0 is None
        if self.settings.mode == "realtime" and not first:
            return self._realtime_command(tick)
        now = time.perf_counter()
        if first:
            deadline = now + self.settings.startup_timeout_s
        elif self.failsafe:
            paced = (tick - self._failsafe_tick) * self.clock.dt / self.settings.realtime_factor
            deadline = self._failsafe_wall + paced
        else:
            deadline = now + self.settings.command_timeout_s
        repeat_at = now + REPEAT_S
        while not self.stopping:
            self._drain()
            command = self._command_at(ns)
            if command is not None:
                if first:
                    self._wall0 = time.perf_counter()
                if self.failsafe:
                    self._clear_failsafe(tick)
                return command
            now = time.perf_counter()
            if now >= deadline:
                if first:
                    raise NodeError(
                        f"sim: no command for the first tick within ros.startup_timeout_s = "
                        f"{self.settings.startup_timeout_s:g} s; are the observer, controller and modulator "
                        f"running on domain {self.settings.domain_id}?"
                    )
                return self._trip(tick)
            if first and now >= repeat_at:
                self._announce(tick, x, meas, repeat=True)
                repeat_at = now + REPEAT_S
            partial = ns in self._inbox["thrusters_command"] or ns in self._inbox["wheel_command"]
            self.spin(min(deadline, repeat_at) - now if first else deadline - now, everything=partial)
        return None

    def _realtime_command(self, tick: int) -> ValveCommand:
        """Real time, at a modulator tick: the newest command, or the fail-safe's if
        none came for ``command_timeout_s``."""
        self._drain()
        now = time.perf_counter()
        if self.failsafe and self._newest_command_ns is not None and self._last_command_wall > self._failsafe_wall:
            self._clear_failsafe(tick)
        if self.failsafe or now - self._last_command_wall > self.settings.command_timeout_s:
            return self._trip(tick)
        return self._newest_command()

    def _pace(self, nxt: int, command: ValveCommand) -> ValveCommand:
        """Real time: wait for the wall time of tick ``nxt``, taking commands as they
        come; the newest one integrates the interval up to ``nxt``."""
        target = self._started_wall() + (nxt * self.clock.dt) / self.settings.realtime_factor
        while not self.stopping:
            self._drain()
            now = time.perf_counter()
            if now >= target:
                break
            self.spin(target - now)
        if self.failsafe or self._newest_command_ns is None:
            return command
        return self._newest_command()

    # ------------------------------------------------------------------ fail-safe
    def _trip(self, tick: int) -> ValveCommand:
        ns = self.clock.ns(tick)
        self._announced.pop(ns, None)
        valves, wheel = codec.command_messages(self._closed, ns)
        self._pubs["thrusters_command"].publish(valves)
        self._pubs["wheel_command"].publish(wheel)
        if not self.failsafe:
            self.failsafe = True
            self.failsafe_trips += 1
            self._failsafe_wall = time.perf_counter()
            self._failsafe_tick = tick
            self.event("warn", f"fail-safe: no command for {self.settings.command_timeout_s:g} s at t = "
                               f"{self.clock.time(tick):.3f} s; all valves closed, wheel torque zero", tick=tick)
        return self._closed

    def _clear_failsafe(self, tick: int) -> None:
        self.failsafe = False
        self.event("info", f"commands resumed at t = {self.clock.time(tick):.3f} s; fail-safe cleared", tick=tick)

    def event(self, level: str, text: str, tick: int) -> None:
        """Log ``text`` on /rosout and keep it for ``events.jsonl``."""
        self.sim_ns = self.clock.ns(tick)
        self.log(level, text)
        self.events.append({"t": self.clock.time(tick), "level": level, "node": self.name, "message": text,
                            "wall": time.time()})

    # ------------------------------------------------------------------ series
    def _collect(self, rows: SeriesLog, finish_wait_s: float) -> None:
        """Wait briefly for the estimates and controller inputs of the last rows: they
        come on their own topics, in no set order with the command that ended the run."""
        deadline = time.monotonic() + finish_wait_s
        while True:
            self._drain()
            if not rows.incomplete_rows() or time.monotonic() >= deadline:
                return
            self.spin(0.02, everything=True)

    def _write(self, out: Path, rows: SeriesLog, wall: float, tick: int) -> None:
        series = rows.series(self.trajectory)
        traj = self.trajectory
        # as the in-process loop: the whole run, or up to the last row when a safe stop ended it early
        duration = tick * self.clock.dt if tick == self.schedule.n_total else float(series["t"][-1]) - traj.t0
        # plan_s, controller_setup_s and plan_cost are merged in by finalize_run.
        metrics = {
            **run_metrics(self.config, series, self.plant.stats, traj, wall, duration, self.plant.platform.wheel),
            "nodes": True,
            "ros_mode": self.settings.mode,
            "failsafe_trips": self.failsafe_trips,
            "failsafe_s": self.failsafe_ticks * self.clock.dt,
            **latency_figures(self.latencies),
            "started_unix_ns": self.started_unix_ns,
            **self._status(),
        }
        write_run_files(out, run_folder_config(self.setup, self.schedule), series, metrics)
        if not self.setup.reality.ideal:  # the drawn platform, for the record (as run_experiment writes it)
            truth = self.setup.reality.write_truth(out, self.setup.platform)
            record_outputs(out, sorted(truth.iterdir()))  # listed in the manifest if it is written already
        write_events(out, self.events)


    def _status(self) -> dict:
        """``status`` and ``status_reason`` of the run (the safe stop's reason is the observer's,
        merged in by :func:`flatfloor.ros.runner.finalize_run`)."""
        if self.failsafe_trips:
            return {"status": "failsafe", "status_reason": f"the simulator's fail-safe closed the valves "
                    f"{self.failsafe_trips} time(s) for lack of commands (see events.jsonl)"}
        if self._safe_stop is not None:
            return {"status": "safe_stop", "status_reason": f"safe stop from t = {self._safe_stop['t_start']:.3f} s "
                    "(the observer node's fault detector; see nodes/observer.json)"}
        return {"status": "ok", "status_reason": None}


def latency_figures(latencies: list[float]) -> dict:
    """Median and 99th percentile (ms) of measurement-to-command latencies (s)."""
    if not latencies:
        return {"command_latency_median_ms": None, "command_latency_p99_ms": None}
    lat = np.asarray(latencies) * 1e3
    return {"command_latency_median_ms": float(np.median(lat)), "command_latency_p99_ms": float(np.percentile(lat, 99))}



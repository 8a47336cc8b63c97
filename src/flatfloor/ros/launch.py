"""Start a set of nodes, each its own process; watch them; stop them all.

A launch file (YAML)::

    config: circle              # scenario: a built-in name, a YAML file (relative to
                                # the launch file) or a mapping of config sections
    preset: default             # optional
    set: {seed: 3}              # optional overrides (as --set)
    out: runs/circle-nodes      # optional run folder (relative to the launch file)
    ros:                        # optional, see flatfloor.ros.dds.RosSettings
      domain_id: 7
      mode: lockstep            # or realtime
      command_timeout_s: 0.5
    nodes:                      # optional; default: all six
      - planner
      - recorder
      - observer
      - {role: controller, respawn: true}
      - modulator
      - sim

All nodes but the simulator start at once; the simulator starts when they are all
ready, so its first tick finds everyone. A node is ready when it has the plan and its
readers and writers exist (the planner once it has published the plan; the recorder
at once). A node is ``required`` (default: the simulator): when it exits, the scenario
is over and the others are stopped. ``respawn: true`` restarts a node that dies.
Stopping sends SIGINT to every node, the recorder last (once the others have exited,
so the bag gets everything), then SIGKILL to any that has not exited after a grace
period.

Each launch is a private graph: without ``ros.domain_id`` it reserves a free DDS
domain of its own (:class:`~flatfloor.ros.dds.DomainReservation`), and it watches the
domain for publishers on its topics from participants that are not its nodes
(:class:`~flatfloor.ros.graph.ForeignPublisherWatch`: the nodes carry the launch's
token in their USER_DATA); one found fails the launch, naming the participant and
the topic. An explicit domain id is the user's choice and gets the same watch.

The nodes die with the launcher: they run in one process group of their own (killed
as a whole when the launch ends), and each asks the kernel for SIGTERM when the
launcher's process dies (``prctl(PR_SET_PDEATHSIG)``, :func:`die_with_launcher`), so
not even a SIGKILL to the launcher leaves a node behind. A node that exits while
the launch is starting (before the simulator's first progress) fails the launch at
once, naming the node and its exit code.

The launcher writes ``nodes/config.yaml`` (the resolved config every node reads),
``nodes/cyclonedds.xml`` (for a ROS 2 process to join: ``CYCLONEDDS_URI``) and
``nodes/<name>.log`` into the run folder (or a temporary folder).
"""

from __future__ import annotations

import ctypes
import os
import queue
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import yaml

from flatfloor.core.errors import ConfigError, FlatfloorError
from flatfloor.core.yamlio import read_yaml
from flatfloor.io.runfolder import _to_builtin
from flatfloor.ros import graph
from flatfloor.ros.dds import DomainReservation, Participant, RosSettings, check_interface, cyclonedds_xml
from flatfloor.ros.roles import ROLES, STOP_ORDER

__all__ = ["PROTOCOL_PREFIX", "DEFAULT_NODES", "NodeSpec", "LaunchSpec", "Launcher", "LaunchError",
           "ForeignPublisherError", "node_command", "die_with_launcher"]

PROTOCOL_PREFIX = "@flatfloor-node "
"""Lines a node prints for its supervisor: ``@flatfloor-node ready NAME`` and
``@flatfloor-node progress SIM_S TOTAL_S``."""

DEFAULT_NODES = ROLES
"""The nodes a launch file without ``nodes:`` starts: every role, in start order."""

LAUNCHER_PID_ENV = "FLATFLOOR_LAUNCHER_PID"
"""Environment variable with the launcher's pid, for :func:`die_with_launcher`."""
TERMINATE_GRACE_S = 0.5
"""Seconds the nodes have after a SIGTERM to the launcher before they are killed."""
FAILED_GRACE_S = 2.0
"""Seconds a node has to stop after the launch failed (a peer died while starting, a
foreign publisher): enough for the recorder to close the bag, without waiting out
the nodes' acknowledgement timeouts towards a dead peer."""
_PR_SET_PDEATHSIG = 1


class LaunchError(FlatfloorError, RuntimeError):
    """A launch cannot go on: a node died while starting, a foreign publisher, a stop request."""


class ForeignPublisherError(LaunchError):
    """A participant outside the launch publishes on one of its topics."""


def die_with_launcher() -> None:
    """In a node started by a :class:`Launcher`: ask the kernel for SIGTERM when the
    launcher's process dies (Linux ``prctl(PR_SET_PDEATHSIG)``), and exit at once if it
    is already gone. Does nothing outside a launch or off Linux."""
    parent = os.environ.get(LAUNCHER_PID_ENV)
    if not parent or not sys.platform.startswith("linux"):
        return
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) != 0:
        return
    if os.getppid() != int(parent):  # the launcher died before prctl: nobody would signal us
        os._exit(1)


EventCallback = Callable[[str, str, str], None]
"""``on_event(kind, node, text)``: kind ``state`` (text: the new state), ``log`` (a
line the node printed) or ``progress`` (text: ``sim_s total_s``)."""


@dataclass(frozen=True)
class NodeSpec:
    """One node of a launch.

    Attributes
    ----------
    role : str
        One of :data:`DEFAULT_NODES`.
    name : str
        Unique name (default: the role).
    required : bool
        The launch ends when this node exits (default: True for ``sim``).
    respawn : bool
        Restart the node if it dies during the launch.
    """

    role: str
    name: str
    required: bool = False
    respawn: bool = False

    @classmethod
    def from_entry(cls, entry, index: int) -> NodeSpec:
        where = f"launch file: nodes[{index}]"
        if isinstance(entry, str):
            entry = {"role": entry}
        if not isinstance(entry, dict):
            raise ConfigError(f"{where}: expected a role name or a mapping {{role: ..., respawn: ...}}, got {entry!r}")
        unknown = sorted(set(entry) - {"role", "name", "required", "respawn"})
        if unknown:
            raise ConfigError(f"{where}: unknown key(s) {unknown}; allowed: ['name', 'required', 'respawn', 'role']")
        role = entry.get("role")
        if role not in ROLES:
            raise ConfigError(f"{where}: role must be one of {list(ROLES)}, got {role!r}")
        for key in ("required", "respawn"):
            if key in entry and not isinstance(entry[key], bool):
                raise ConfigError(f"{where}: '{key}' must be true or false, got {entry[key]!r}")
        name = str(entry.get("name", role))
        if not name.replace("_", "").isalnum():
            raise ConfigError(f"{where}: name must be letters, digits and '_', got {name!r}")
        return cls(role, name, bool(entry.get("required", role == "sim")), bool(entry.get("respawn", False)))


@dataclass
class LaunchSpec:
    """What to launch: the resolved run config, the nodes, the ROS settings, the run folder."""

    config: dict
    nodes: list[NodeSpec]
    settings: RosSettings = field(default_factory=RosSettings)
    out: Path | None = None

    def __post_init__(self) -> None:
        names = [n.name for n in self.nodes]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ConfigError(f"launch file: node names must be unique; repeated: {dupes} (give them a 'name')")
        if not self.nodes:
            raise ConfigError("launch file: 'nodes' is empty; list at least one role")

    @classmethod
    def from_file(cls, path: str | Path) -> LaunchSpec:
        """Read a launch file (see the module docstring)."""
        path = Path(path)
        data = read_yaml(path, "launch")
        return cls.from_dict(data, base_dir=path.parent, where=f"launch file {path}")

    @classmethod
    def from_dict(cls, data, *, base_dir: str | Path = ".", where: str = "launch file") -> LaunchSpec:
        from flatfloor.experiments import resolve_config

        if not isinstance(data, dict):
            raise ConfigError(f"{where}: expected a mapping with 'config', 'nodes', 'ros', 'out'")
        unknown = sorted(set(data) - {"config", "preset", "set", "out", "ros", "nodes"})
        if unknown:
            raise ConfigError(f"{where}: unknown key(s) {unknown}; allowed: config, nodes, out, preset, ros, set")
        if "config" not in data:
            raise ConfigError(f"{where}: 'config' is missing: a scenario name (circle), a scenario YAML or a mapping")
        base = Path(base_dir)
        scenario = data["config"]
        if isinstance(scenario, str) and scenario.endswith((".yaml", ".yml")) and not Path(scenario).is_absolute():
            scenario = str(base / scenario)
        overrides = data.get("set") or {}
        if not isinstance(overrides, dict):
            raise ConfigError(f"{where}: 'set' must be a mapping of overrides, e.g. {{seed: 3}}")
        config = resolve_config(scenario, preset=data.get("preset"), overrides=overrides)
        entries = data.get("nodes") or list(DEFAULT_NODES)
        if not isinstance(entries, list):
            raise ConfigError(f"{where}: 'nodes' must be a list of roles or {{role: ...}} mappings")
        nodes = [NodeSpec.from_entry(e, i) for i, e in enumerate(entries)]
        out = data.get("out")
        out_path = None if out is None else (Path(out) if Path(out).is_absolute() else base / out)
        return cls(config, nodes, RosSettings.from_dict(data.get("ros")), out_path)


def node_command(spec: NodeSpec, config_path: Path, settings: RosSettings, out: Path | None) -> list[str]:
    """The command line that starts ``spec``'s process."""
    cmd = [sys.executable, "-m", "flatfloor", "node", spec.role, "--config", str(config_path), "--name", spec.name,
           "--domain-id", str(settings.domain_id), "--mode", settings.mode,
           "--command-timeout", repr(settings.command_timeout_s), "--startup-timeout", repr(settings.startup_timeout_s),
           "--realtime-factor", repr(settings.realtime_factor)]
    if settings.interface:
        cmd += ["--interface", settings.interface]
    if settings.namespace:
        cmd += ["--namespace", settings.namespace]
    if settings.cpus:
        cmd += ["--cpus", ",".join(str(c) for c in settings.cpus)]
    if out is not None:
        cmd += ["--out", str(out)]
    return cmd


def _piped_stdout(popen: subprocess.Popen) -> IO[str]:
    """The stdout pipe of a node process (started with ``stdout=PIPE``)."""
    if popen.stdout is None:
        raise LaunchError(f"process {popen.pid} has no stdout pipe")
    return popen.stdout


class NodeProcess:
    """A running (or finished) node process and what the launcher knows of it."""

    def __init__(self, spec: NodeSpec) -> None:
        self.spec = spec
        self.popen: subprocess.Popen | None = None
        self.state = "new"
        self.returncode: int | None = None
        self.starts = 0

    @property
    def pid(self) -> int | None:
        return self.popen.pid if self.popen is not None else None

    @property
    def process(self) -> subprocess.Popen:
        """The process (:class:`LaunchError` if the node was never started)."""
        if self.popen is None:
            raise LaunchError(f"node {self.spec.name} has not been started")
        return self.popen

    @property
    def alive(self) -> bool:
        return self.popen is not None and self.popen.poll() is None


class Launcher:
    """Runs a :class:`LaunchSpec`; use :meth:`run`, or :meth:`start`, :meth:`wait`,
    :meth:`stop` for finer control (tests kill and restart nodes in between).

    Parameters
    ----------
    spec : LaunchSpec
    on_event : callable, optional
        See :data:`EventCallback`.
    grace_s : float
        Seconds a node has to exit after SIGINT before it is killed.
    """

    def __init__(self, spec: LaunchSpec, on_event: EventCallback | None = None, grace_s: float = 10.0) -> None:
        check_interface(spec.settings)
        self.spec = spec
        self.on_event = on_event or (lambda kind, node, text: None)
        self.grace_s = grace_s
        self.procs = {n.name: NodeProcess(n) for n in spec.nodes}
        self._lines: queue.Queue = queue.Queue()
        self._stopping = False
        self.terminated = False
        self._started = False  # the simulator has reported progress
        self._pgid: int | None = None
        self._groups: set[int] = set()
        self._watch: graph.ForeignPublisherWatch | None = None
        self._watch_participant: Participant | None = None
        self.reservation = DomainReservation(spec.settings)
        self.settings = spec.settings.with_(domain_id=self.reservation.domain_id)
        self.run_token = graph.new_run_token()
        self._tmp: tempfile.TemporaryDirectory | None = None
        if spec.out is not None:
            self.workdir = Path(spec.out) / "nodes"
        else:
            self._tmp = tempfile.TemporaryDirectory(prefix="flatfloor-launch-")
            self.workdir = Path(self._tmp.name)
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.config_path = self.workdir / "config.yaml"
        self.config_path.write_text(yaml.safe_dump(_to_builtin(spec.config), sort_keys=False))
        (self.workdir / "cyclonedds.xml").write_text(cyclonedds_xml(self.settings))
        self._logs: dict[str, IO[str]] = {}

    # ------------------------------------------------------------------ processes
    def _set_state(self, proc: NodeProcess, state: str) -> None:
        if proc.state != state:
            proc.state = state
            detail = f"{state} (pid {proc.pid})" if proc.pid else state
            if state == "exited":
                detail = f"exited with code {proc.returncode}"
            self.on_event("state", proc.spec.name, detail)

    def _spawn(self, proc: NodeProcess) -> None:
        cmd = node_command(proc.spec, self.config_path, self.settings, self.spec.out)
        env = dict(os.environ, PYTHONUNBUFFERED="1", **{graph.RUN_TOKEN_ENV: self.run_token,
                                                         LAUNCHER_PID_ENV: str(os.getpid())})
        log = self._logs.get(proc.spec.name)
        if log is None:
            log = self._logs[proc.spec.name] = open(self.workdir / f"{proc.spec.name}.log", "a")
        def popen(group: int) -> subprocess.Popen:
            return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                    text=True, bufsize=1, env=env, process_group=group)

        try:  # the launch's process group (a new one for the first node, or once all of it has gone)
            proc.popen = popen(self._pgid or 0)
        except (OSError, subprocess.SubprocessError):
            if self._pgid is None:
                raise
            proc.popen = popen(0)
            self._pgid = None
        if self._pgid is None:
            self._pgid = proc.process.pid
            self._groups.add(self._pgid)
        proc.starts += 1
        proc.returncode = None
        self._set_state(proc, "starting")
        threading.Thread(target=self._pump, args=(proc.spec.name, proc.popen), daemon=True).start()

    def _pump(self, name: str, popen: subprocess.Popen) -> None:
        stdout = _piped_stdout(popen)
        for line in stdout:
            self._lines.put((name, popen.pid, line.rstrip("\n")))
        stdout.close()

    def _handle_line(self, name: str, pid: int, line: str) -> None:
        proc = self.procs[name]
        if line.startswith(PROTOCOL_PREFIX):
            kind, _, text = line[len(PROTOCOL_PREFIX):].partition(" ")
            if kind == "ready" and proc.pid == pid:
                self._set_state(proc, "ready")
            elif kind == "progress":
                self._started = True
                self.on_event("progress", name, text)
            return
        log = self._logs.get(name)
        if log is not None:
            log.write(line + "\n")
            log.flush()
        self.on_event("log", name, line)

    def _pump_lines(self, timeout: float) -> None:
        try:
            item = self._lines.get(timeout=timeout)
        except queue.Empty:
            return
        self._handle_line(*item)
        while True:
            try:
                self._handle_line(*self._lines.get_nowait())
            except queue.Empty:
                return

    def _reap(self) -> NodeProcess | None:
        """Mark exited processes; respawn those that should; returns a required node that exited."""
        ended = None
        for proc in self.procs.values():
            if proc.popen is None or proc.state == "exited":
                continue
            code = proc.popen.poll()
            if code is None:
                continue
            self._drain_output(proc)
            proc.returncode = code
            self._set_state(proc, "exited")
            if self._stopping:
                continue
            if proc.spec.respawn:
                self.on_event("log", proc.spec.name, "respawning")
                self._spawn(proc)
            elif proc.spec.required:
                ended = proc
            elif not self._started:
                self._fail()
                raise LaunchError(f"node {proc.spec.name} exited with code {code} while the launch was starting; "
                                  f"see {self.workdir / (proc.spec.name + '.log')}")
        return ended

    def _drain_output(self, proc: NodeProcess) -> None:
        deadline = time.monotonic() + 1.0
        stdout = proc.process.stdout
        while stdout is not None and not stdout.closed and time.monotonic() < deadline:
            self._pump_lines(0.02)
        self._pump_lines(0.0)

    # ------------------------------------------------------------------ control
    def start(self) -> None:
        """Start the nodes: every node but the simulator at once, then, once they are
        all ready, the simulator (so that its first tick finds everyone). The watch for
        foreign publishers starts first."""
        self._start_watch()
        first = [p for p in self.procs.values() if p.spec.role != "sim"]
        last = [p for p in self.procs.values() if p.spec.role == "sim"]
        for group in (first, last):
            for proc in group:
                self._spawn(proc)
            self._wait_ready(group)
            self._check_foreign()
            if self._stopping:
                return

    def _wait_ready(self, group: list[NodeProcess]) -> None:
        timeout = self.spec.settings.startup_timeout_s
        deadline = time.monotonic() + timeout
        while not self._stopping and any(p.state != "ready" for p in group):
            self._pump_lines(0.05)
            self._check_foreign()
            self._reap()
            for proc in group:
                log = self.workdir / f"{proc.spec.name}.log"
                if proc.state == "exited":
                    self._fail()
                    raise LaunchError(f"node {proc.spec.name} exited with code {proc.returncode} while starting; "
                                      f"see {log}")
                if proc.state != "ready" and time.monotonic() > deadline:
                    self._fail()
                    raise LaunchError(f"node {proc.spec.name} did not become ready within "
                                      f"ros.startup_timeout_s = {timeout:g} s (is a planner running?); see {log}")

    def poll(self, timeout: float = 0.1) -> NodeProcess | None:
        """Handle output and exits for up to ``timeout`` s; returns a required node
        that has exited (the scenario is over), else None."""
        self._pump_lines(timeout)
        self._check_foreign()
        return self._reap()

    # ------------------------------------------------------------------ the guard
    def _start_watch(self) -> None:
        if self._watch is not None:
            return
        self._watch_participant = Participant("flatfloor_launch", self.settings, node=False, run_token=self.run_token)
        self._watch = graph.ForeignPublisherWatch(self._watch_participant.dp, self.run_token,
                                                  graph.guarded_topics(self.settings.namespace))

    def _check_foreign(self) -> None:
        if self._watch is None or self._stopping:
            return
        found = self._watch.poll()
        if found:
            self._fail()
            where = f"DDS domain {self.settings.domain_id}"
            raise ForeignPublisherError(
                f"a participant outside this launch publishes on its topics ({where}): "
                + "; ".join(f.describe() for f in found)
                + ". Stop that process, or give this launch a domain of its own (leave out ros.domain_id / "
                  "--domain-id for a private one)")

    def wait(self) -> int:
        """Until a required node exits (or :meth:`request_stop`); returns its exit code."""
        if not any(p.spec.required for p in self.procs.values()):
            while not self._stopping and any(p.alive for p in self.procs.values()):
                self.poll()
            return 0
        while not self._stopping:
            ended = self.poll()
            if ended is not None:
                return int(ended.returncode or 0)
        return 0

    def request_stop(self) -> None:
        """Make :meth:`wait` return (e.g. from a signal handler)."""
        self._stopping = True

    def _fail(self) -> None:
        """The launch failed: the stop that follows is short (:data:`FAILED_GRACE_S`)."""
        self.grace_s = min(self.grace_s, FAILED_GRACE_S)

    def terminate(self) -> None:
        """:meth:`request_stop` for a SIGTERM: the stop that follows sends SIGTERM to
        every node and SIGKILL to the process group after :data:`TERMINATE_GRACE_S`, so
        every node is gone within 2 s."""
        self.terminated = True
        self.grace_s = min(self.grace_s, TERMINATE_GRACE_S)
        self._stopping = True

    def stop(self) -> None:
        """Stop every node: SIGINT to all, the simulator first and the recorder last
        (once the others have exited, so that the bag gets everything), then SIGKILL to
        any node still there after the grace period. After :meth:`terminate`: SIGTERM
        to all at once, SIGKILL to the launch's process groups after
        :data:`TERMINATE_GRACE_S`."""
        self._stopping = True
        if self.terminated:
            self._stop_now()
            return
        order = sorted(self.procs.values(), key=lambda p: STOP_ORDER.index(p.spec.role))
        groups = [[p for p in order if p.spec.role != "recorder"], [p for p in order if p.spec.role == "recorder"]]
        for group in groups:
            live = [p for p in group if p.alive]
            for proc in live:
                self._set_state(proc, "stopping")
                try:
                    proc.process.send_signal(signal.SIGINT)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + self.grace_s
            while any(p.alive for p in live) and time.monotonic() < deadline:
                self._pump_lines(0.05)
                self._reap()
            for proc in live:
                if proc.alive:
                    proc.process.kill()
                    self.on_event("log", proc.spec.name, f"did not stop within {self.grace_s:g} s; killed")
                proc.process.wait()
            self._reap()
        self._kill_groups()
        self._pump_lines(0.0)
        for log in self._logs.values():
            log.close()
        self._logs.clear()

    def _stop_now(self) -> None:
        live = [p for p in self.procs.values() if p.alive]
        for proc in live:
            self._set_state(proc, "stopping")
            try:
                proc.process.send_signal(signal.SIGTERM)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + self.grace_s
        while any(p.alive for p in live) and time.monotonic() < deadline:
            time.sleep(0.02)
        self._kill_groups()
        for proc in live:
            proc.process.wait()
            proc.returncode = proc.process.returncode
            self._set_state(proc, "exited")
        for log in self._logs.values():
            log.close()
        self._logs.clear()

    def _kill_groups(self) -> None:
        """SIGKILL whatever is left in the launch's process groups (a node's children)."""
        for pgid in self._groups:
            try:
                os.killpg(pgid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass

    def kill(self, name: str, sig: int = signal.SIGKILL) -> None:
        """Send ``sig`` to node ``name`` (to test the fail-safe)."""
        proc = self.procs[name]
        if proc.alive:
            proc.process.send_signal(sig)

    def run(self) -> int:
        """Start, wait for the scenario to end (or Ctrl-C), stop; returns the exit code
        of the required node (130 if interrupted, 143 after :meth:`terminate`)."""
        code = 0
        try:
            self.start()
            code = self.wait()
        except KeyboardInterrupt:
            code = 130
        finally:
            self.stop()
        return 143 if self.terminated else code

    def close(self) -> None:
        """Release the domain and the watch (after :meth:`stop`)."""
        self._watch = None
        self._watch_participant = None
        self.reservation.release()
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def states(self) -> list[tuple[str, str, int | None, int | None]]:
        """``(name, state, pid, returncode)`` of every node."""
        return [(p.spec.name, p.state, p.pid, p.returncode) for p in self.procs.values()]

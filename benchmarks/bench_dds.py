"""ROS 2 nodes over DDS (loopback): latency and lockstep throughput.

    python -m benchmarks dds [--quick] [--seconds S] [--cpus none|0|0,1|both] [--domain N]

Measures, for the default preset's tracker with each component in its own process:

- measurement-to-valve-command latency at a 100 Hz mocap rate, in real-time mode with
  the controller and the modulator at 100 Hz too (a command answers every sample):
  the simulator's wall time from publishing a sample to receiving the command stamped
  with it (observer -> controller -> modulator, four DDS hops);
- lockstep throughput: simulated seconds per wall second of the paper's circle (200 s;
  ``--quick``: its first 20 s), and that the run equals the in-process one.

For context it also measures the floor under those figures on this machine: the
round trip of one sample between two processes over the same DDS transport, and how
late the OS wakes a process from a 10 ms sleep. Each run is done without CPU pinning
and with the nodes pinned to CPU 0 (``--cpus``). Targets (issue 5): latency median
under 1 ms and p99 under 5 ms; lockstep at least 20x real time.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

TARGET_MEDIAN_MS, TARGET_P99_MS, TARGET_LOCKSTEP = 1.0, 5.0, 20.0


def _parse(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m benchmarks dds")
    p.add_argument("--quick", action="store_true", help="20 s of the circle for throughput, 10 s for latency")
    p.add_argument("--seconds", type=float, help="sim seconds of the real-time latency run (default 20)")
    p.add_argument("--cpus", default="both", help="none, a CPU list like 0, or both (none and 0; default)")
    p.add_argument("--domain", type=int, default=60 + os.getpid() % 30, help="DDS domain to use (0..101)")
    p.add_argument("--echo", type=int, help=argparse.SUPPRESS)  # internal: the ping-pong partner
    return p.parse_args(argv)


def _echo(domain: int) -> int:
    """Answer every sample on rt/bench_ping with one on rt/bench_pong (for 60 s at most)."""
    from flatfloor.ros.dds import Participant, Publisher, RosSettings, Subscription

    p = Participant("bench-echo", RosSettings(domain_id=domain))
    ping = Subscription(p, "rt/bench_ping", "rosgraph_msgs/msg/Clock", "default")
    p.attach(ping)
    pong = Publisher(p, "rt/bench_pong", "rosgraph_msgs/msg/Clock", "default")
    end = time.monotonic() + 60
    while time.monotonic() < end:
        p.wait(0.1)
        for data in ping.take_raw():
            if data[4:8] == b"\xff\xff\xff\xff":
                return 0
            pong.publish_raw(data)
    return 0


def _round_trip(domain: int, n: int = 2000) -> np.ndarray:
    """Round-trip times (s) of one sample between two processes."""
    from flatfloor.ros import codec
    from flatfloor.ros.dds import Participant, Publisher, RosSettings, Subscription

    child = subprocess.Popen([sys.executable, "-m", "benchmarks.bench_dds", "--echo", str(domain)],
                             cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    try:
        p = Participant("bench-ping", RosSettings(domain_id=domain))
        ping = Publisher(p, "rt/bench_ping", "rosgraph_msgs/msg/Clock", "default")
        pong = Subscription(p, "rt/bench_pong", "rosgraph_msgs/msg/Clock", "default")
        p.attach(pong)
        deadline = time.monotonic() + 30
        while (ping.matched == 0 or pong.matched == 0) and time.monotonic() < deadline:
            time.sleep(0.02)
        time.sleep(0.2)
        rtt = []
        for i in range(n):
            data = bytes(codec.typestore().serialize_cdr(codec.clock(i), "rosgraph_msgs/msg/Clock"))
            start = time.perf_counter()
            ping.publish_raw(data)
            while not pong.take_raw():
                p.wait(1.0)
            rtt.append(time.perf_counter() - start)
        ping.publish_raw(bytes(codec.typestore().serialize_cdr(codec.clock(-1), "rosgraph_msgs/msg/Clock")))
    finally:
        try:
            child.wait(timeout=5)
        except subprocess.TimeoutExpired:
            child.kill()
    return np.array(rtt)


def _sleep_lateness(n: int = 300) -> np.ndarray:
    late = []
    for _ in range(n):
        start = time.perf_counter()
        time.sleep(0.01)
        late.append(time.perf_counter() - start - 0.01)
    return np.array(late)


def _run(config: dict, settings, out: str) -> dict:
    from flatfloor.ros.runner import run_nodes

    shutil.rmtree(out, ignore_errors=True)
    return run_nodes(config, out, settings=settings, figures=False).metrics


def _pinnings(spec: str) -> list:
    if spec == "none":
        return [None]
    if spec == "both":
        return [None, (0,)] if len(os.sched_getaffinity(0)) > 1 else [None]
    return [tuple(int(c) for c in spec.split(","))]


def main(argv: list[str]) -> int:
    args = _parse(argv)
    if args.echo is not None:
        return _echo(args.echo)
    try:
        from flatfloor.ros.dds import RosSettings
    except ImportError as exc:
        print(f"the 'ros' extra is not installed ({exc}): pip install 'flatfloor[ros]'")
        return 0
    from flatfloor.experiments import resolve_config, run_experiment
    from flatfloor.planning.waypoints import circle
    from flatfloor.ros.runner import DETERMINISTIC_METRICS

    rows = circle().to_dict()["waypoints"]
    seconds = args.seconds or (10.0 if args.quick else 20.0)
    n_rt = int(np.ceil(seconds / 5.0)) + 1
    print(f"machine: {os.cpu_count()} CPUs, loopback only, DDS domain {args.domain}")
    rtt = _round_trip(args.domain) * 1e3
    late = _sleep_lateness() * 1e3
    print(f"floor: DDS round trip between two processes median {np.median(rtt):.3f} ms (p99 "
          f"{np.percentile(rtt, 99):.3f} ms); a 10 ms sleep wakes late by median {np.median(late):.2f} ms, "
          f"p99 {np.percentile(late, 99):.2f} ms")
    work = tempfile.mkdtemp(prefix="flatfloor-bench-dds-")
    status_latency, status_lockstep = [], []
    try:
        rt_config = resolve_config({"waypoints": rows[:n_rt], "scenario": "circle-part", "seed": 0},
                                   overrides={"controller": {"rate_hz": 100}, "modulator": {"rate_hz": 100}})
        lock_config = resolve_config("circle") if not args.quick else \
            resolve_config({"waypoints": rows[:5], "scenario": "circle-20s", "seed": 0})
        reference = run_experiment(lock_config, None)
        for cpus in _pinnings(args.cpus):
            label = "unpinned      " if cpus is None else f"CPUs {','.join(map(str, cpus)):<9}"
            m = _run(rt_config, RosSettings(domain_id=args.domain, mode="realtime", cpus=cpus), f"{work}/rt")
            med, p99 = m["command_latency_median_ms"], m["command_latency_p99_ms"]
            status_latency.append(med < TARGET_MEDIAN_MS and p99 < TARGET_P99_MS)
            print(f"{label} real time, 100 Hz, {m['duration_s']:.0f} s: measurement-to-command latency median "
                  f"{med:.3f} ms, p99 {p99:.3f} ms; fail-safe trips {m['failsafe_trips']}")
            m = _run(lock_config, RosSettings(domain_id=args.domain, cpus=cpus), f"{work}/lock")
            same = all(m[k] == reference.metrics[k] for k in DETERMINISTIC_METRICS)
            status_lockstep.append(m["real_time_factor"] >= TARGET_LOCKSTEP)
            print(f"{label} lockstep, {m['duration_s']:.0f} s at 100/50/50 Hz: {m['real_time_factor']:.1f}x real time "
                  f"({m['wall_s']:.2f} s wall; in-process {reference.metrics['real_time_factor']:.0f}x), chain latency "
                  f"median {m['command_latency_median_ms']:.3f} ms, p99 {m['command_latency_p99_ms']:.3f} ms; "
                  f"metrics {'identical to' if same else 'DIFFER from'} the in-process run")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(f"target latency median < {TARGET_MEDIAN_MS:g} ms and p99 < {TARGET_P99_MS:g} ms: "
          f"{'met' if any(status_latency) else 'NOT met'}; target lockstep >= {TARGET_LOCKSTEP:g}x real time: "
          f"{'met' if any(status_lockstep) else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

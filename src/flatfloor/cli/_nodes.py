"""What ``flatfloor launch`` and ``flatfloor run --nodes`` share: reporting the nodes'
states, logs and progress on the terminal."""

from __future__ import annotations

import argparse
import os
import signal
import sys
from contextlib import contextmanager

from tqdm import tqdm

from flatfloor.core.errors import ConfigError


class NodeReporter:
    """Prints node state changes and log lines (stderr) and a progress bar over sim
    seconds; ``quiet`` keeps only warnings, errors and state changes."""

    def __init__(self, quiet: bool = False) -> None:
        self.quiet = quiet
        self.bar: tqdm | None = None

    def __call__(self, kind: str, node: str, text: str) -> None:
        if kind == "progress":
            done, total = (float(v) for v in text.split())
            if self.bar is None:
                self.bar = tqdm(total=round(total, 3), desc="tracking (nodes)", unit="sim s", file=sys.stderr,
                                leave=False, bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total:.0f} sim s "
                                                        "[{elapsed}<{remaining}]")
            self.bar.update(round(done, 3) - self.bar.n)
            return
        if kind == "state":
            line = f"[launch] {node}: {text}"
        else:
            if self.quiet and not any(w in text for w in ("WARN", "ERROR", "FATAL", "Traceback", "error")):
                return
            line = text if text.startswith("[") else f"[{node}] {text}"
        if self.bar is not None:
            tqdm.write(line, file=sys.stderr)
        else:
            print(line, file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def print_states(states) -> None:
    """A table of the nodes' final states."""
    print(f"{'node':<12}{'state':<10}{'pid':>8}  exit")
    for name, state, pid, code in states:
        print(f"{name:<12}{state:<10}{pid if pid else '-':>8}  {'' if code is None else code}")


@contextmanager
def sigterm_terminates():
    """While inside: SIGTERM calls the registered launcher's ``terminate`` (every node
    gone within 2 s), or exits at once if none is registered yet; the previous handler
    is restored on leaving. Yields ``register(launcher)``."""
    holder: dict = {}

    def on_sigterm(signum, frame) -> None:
        launcher = holder.get("launcher")
        if launcher is None:
            raise SystemExit(143)
        launcher.terminate()

    previous = signal.signal(signal.SIGTERM, on_sigterm)
    try:
        yield lambda launcher: holder.__setitem__("launcher", launcher)
    finally:
        signal.signal(signal.SIGTERM, previous)


def exit_terminated(message: str) -> None:
    """End the process after a SIGTERM once the nodes are gone: report, flush, and exit
    with 143 at once (the interpreter's teardown of numba, CasADi and DDS would take
    about a second more)."""
    print(message, file=sys.stderr)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(143)


def run_over_nodes(args: argparse.Namespace) -> int:
    """``flatfloor run SCENARIO --nodes --out DIR``."""
    try:
        from flatfloor.ros.runner import NodesRunError, run_nodes
    except ImportError as exc:
        raise ConfigError(f"--nodes needs the 'ros' extra (pip install flatfloor[ros]): {exc}") from exc
    from flatfloor.cli._config import config_from_args
    from flatfloor.cli._ros import ros_settings

    config = config_from_args(args)
    settings = ros_settings(args)
    reporter = NodeReporter(quiet=True)

    def announce(launcher) -> None:
        register(launcher)
        where = "private" if settings.private else "given"
        reporter("state", "launch", f"DDS domain {launcher.settings.domain_id} ({where}); nodes' DDS config: "
                                    f"{launcher.workdir / 'cyclonedds.xml'}")

    launchers: list = []
    try:
        if args.no_bag:
            config["bag"] = {**(config.get("bag") or {}), "enabled": False}
        with sigterm_terminates() as register:

            def on_launcher(launcher) -> None:
                launchers.append(launcher)
                announce(launcher)

            result = run_nodes(config, args.out, settings=settings, on_event=reporter, figures=not args.no_figures,
                               overwrite=args.overwrite, on_launcher=on_launcher)
    except NodesRunError as exc:
        if launchers and launchers[0].terminated:
            exit_terminated(f"flatfloor run: {exc}")
        raise
    finally:
        reporter.close()
    m = result.metrics
    latency = ""
    if m.get("command_latency_median_ms") is not None:
        latency = (f"; measurement-to-command latency median {m['command_latency_median_ms']:.2f} ms, "
                   f"p99 {m['command_latency_p99_ms']:.2f} ms")
    print(f"tracked {m['duration_s']:.0f} s over ROS 2 nodes ({settings.mode}, domain {result.domain_id}) in "
          f"{m['wall_s']:.2f} s wall ({m['real_time_factor']:.0f}x real time){latency}")
    print(f"e_x {m['e_x'] * 100:.2f} cm  e_y {m['e_y'] * 100:.2f} cm  e_xy {m['e_xy'] * 100:.2f} cm  "
          f"e_theta {m['e_theta_deg']:.2f} deg")
    print(f"firings {m['firings_per_s']:.2f}/s  impulse {m['impulse_Ns']:.1f} N s  "
          f"wheel saturated {m['wheel_saturated_s']:.1f} s  valve violations {m['valve_violations']}")
    if m.get("failsafe_trips"):
        print(f"fail-safe tripped {m['failsafe_trips']} time(s), {m['failsafe_s']:.1f} s in total (see events.jsonl)")
    print(f"run folder: {args.out} (status {m.get('status', 'ok')})")
    from flatfloor.cli import exit_for_status

    return exit_for_status("run", m, args.out)

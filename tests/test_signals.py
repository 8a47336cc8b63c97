"""Ctrl-C and SIGTERM: CasADi does not hold them back or swallow them, and SIGTERM ends
any command within 2 s with exit code 143, no process left and no half-written folder."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from flatfloor.planning.interrupt import call_interruptibly, reraise_signals

psutil = pytest.importorskip("psutil")


def _signal_soon(sig: int, after: float) -> threading.Timer:
    timer = threading.Timer(after, os.kill, args=(os.getpid(), sig))
    timer.start()
    return timer


def test_a_handler_exception_swallowed_inside_is_raised_on_leaving():
    # CasADi runs pending handlers during a solve and swallows what they raise
    with pytest.raises(KeyboardInterrupt):
        with reraise_signals():
            _signal_soon(signal.SIGINT, 0.05)
            try:
                time.sleep(2.0)
            except KeyboardInterrupt:
                pass  # as CasADi does
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
    with reraise_signals():
        pass  # nothing raised when nothing happened


def test_a_long_call_in_c_is_interrupted_at_once():
    start = time.perf_counter()
    timer = _signal_soon(signal.SIGINT, 0.2)
    with pytest.raises(KeyboardInterrupt):
        call_interruptibly(time.sleep, 5.0)  # time.sleep stands for nlpsol: C, GIL released
    timer.join()
    assert time.perf_counter() - start < 1.5
    assert call_interruptibly(sum, [1, 2, 3]) == 6
    with pytest.raises(ZeroDivisionError):
        call_interruptibly(divmod, 1, 0)


CAMPAIGN = """\
name: tiny
scenarios: [line]
floors: [flat]
presets: [default]
seeds: 0..3
criteria:
  - "diverged == 0"
"""

COMMANDS = {
    # command line, the output that says it is at work
    "plan": (["plan", "circle", "-o", "{out}.json", "--knots", "201"], "READY"),  # SIGTERM while IPOPT works
    "run": (["run", "line", "--out", "{out}"], "tracking"),
    "reproduce": (["reproduce", "--out", "{out}", "--presets", "default", "--cases", "line_map", "--workers", "0"],
                  "runs"),
    "sweep": (["sweep", "line", "--seeds", "0-3", "--workers", "2", "--out", "{out}"], "sweep"),
    "campaign": (["campaign", "{campaign}", "--out", "{out}", "--workers", "2"], "runs"),
}


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_sigterm_ends_any_command_within_2_s_leaving_nothing_behind(name, tmp_path):
    args, marker = COMMANDS[name]
    out = tmp_path / "out"
    (tmp_path / "campaign.yaml").write_text(CAMPAIGN)
    cmd = [a.format(out=out, campaign=tmp_path / "campaign.yaml") for a in args]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1] / "src")}
    # the command line as the program runs it; READY once its modules are imported
    # (plan prints no progress to a pipe); a SIGTERM before main() kills it outright
    program = ("import sys; from flatfloor.cli import build_parser, main; build_parser(); print('READY', flush=True); "
               f"sys.argv = ['flatfloor', *{cmd!r}]; sys.exit(main())")
    proc = subprocess.Popen([sys.executable, "-c", program], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env,
                            cwd=tmp_path)
    assert proc.stdout is not None
    os.set_blocking(proc.stdout.fileno(), False)
    seen, deadline = b"", time.monotonic() + 240
    while marker.encode() not in seen:
        assert proc.poll() is None, f"{name} ended before it was signalled: {seen.decode(errors='replace')}"
        assert time.monotonic() < deadline, f"{name} never printed {marker!r}"
        if select.select([proc.stdout], [], [], 0.1)[0]:
            seen += proc.stdout.read() or b""
    time.sleep(1.0)  # well inside the work
    family = [proc.pid] + [p.pid for p in psutil.Process(proc.pid).children(recursive=True)]
    sent = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    code = proc.wait(timeout=10)
    took = time.monotonic() - sent
    seen += proc.stdout.read() or b""
    text = seen.decode(errors="replace")
    assert code == 143, text
    assert took < 2.0, f"{name} took {took:.2f} s after SIGTERM"
    assert "terminated (SIGTERM)" in text
    time.sleep(0.3)
    alive = [pid for pid in family[1:] if psutil.pid_exists(pid)
             and psutil.Process(pid).status() != psutil.STATUS_ZOMBIE]
    assert not alive, f"{name} left processes {alive}"
    leftovers = [p.name for p in tmp_path.rglob("*") if ".partial-" in p.name or p.name == "manifest.json"]
    assert not leftovers, f"{name} left {leftovers}"
    if name in ("plan", "run"):
        assert not out.exists() and not Path(f"{out}.json").exists()


def test_sigterm_in_process_raises_terminated_and_leaves_the_caller_alive():
    # main() called in-process (a script, a test): SIGTERM unwinds it with exit code 143;
    # the hard-exit timer is cancelled once it has unwound, so the caller lives on
    from flatfloor.cli._signals import DEADLINE_S, Terminated, terminate_on_sigterm

    with pytest.raises(Terminated, match="terminated"):
        with terminate_on_sigterm("test"):
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5.0)
    time.sleep(DEADLINE_S + 0.5)  # still here
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL

"""SIGTERM to any flatfloor command: out within 2 s, exit code 143, no half-written folder.

Without a handler SIGTERM kills the interpreter where it stands: a staged run folder
(``.NAME.partial-*``) stays behind and worker processes (the bag writer, a sweep's or
a campaign's Dask workers) may outlive it. :func:`terminate_on_sigterm` makes SIGTERM
raise :class:`Terminated` in the main thread instead, so every ``with`` unwinds: staged
folders are removed (:func:`flatfloor.io.runfolder.staged_run`), clusters and pools
close, and the command line exits with 143. A CasADi solve or solver build in progress
ends within a second (:mod:`flatfloor.planning.interrupt`). Should the unwinding take
longer than :data:`DEADLINE_S`, a timer finishes the job: it kills the command's
descendant processes, removes the staged folders and exits with 143 at once (the
timer is cancelled when the unwinding leaves the context in time).
"""

from __future__ import annotations

import os
import shutil
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["Terminated", "terminate_on_sigterm", "EXIT_TERMINATED", "DEADLINE_S"]

EXIT_TERMINATED = 143
"""Exit code after SIGTERM (128 + 15, the shell's convention)."""

DEADLINE_S = 1.0
"""Seconds the unwinding after SIGTERM may take before the process is ended hard."""


class Terminated(BaseException):
    """Raised in the main thread by SIGTERM (a BaseException, like KeyboardInterrupt, so
    that ``except Exception`` does not swallow it; not a KeyboardInterrupt, so a run
    loop does not save a partial run for it as it does for Ctrl-C)."""


def _descendants() -> list[Any]:
    try:
        import psutil
    except ImportError:  # pragma: no cover - psutil comes with distributed
        import multiprocessing

        return list(multiprocessing.active_children())
    try:
        return psutil.Process().children(recursive=True)
    except psutil.Error:  # pragma: no cover - racing an exiting process
        return []


def kill_descendants() -> None:
    """SIGKILL every process this one started, at any depth (workers, their children)."""
    for child in _descendants():
        try:
            child.kill()
        except Exception:  # already gone  # noqa: BLE001
            pass


def _hard_exit(message: str) -> None:
    """The deadline passed: kill the descendants, drop staged folders, exit 143 now."""
    kill_descendants()
    from flatfloor.io.runfolder import staging_folders

    for folder in staging_folders():
        shutil.rmtree(folder, ignore_errors=True)
    try:
        print(message, file=sys.stderr, flush=True)
    finally:
        os._exit(EXIT_TERMINATED)


@contextmanager
def terminate_on_sigterm(command: str) -> Iterator[None]:
    """While inside (in the main thread), SIGTERM raises :class:`Terminated` and arms
    the :data:`DEADLINE_S` timer; the previous handler is restored on leaving."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    message = f"flatfloor {command}: terminated (SIGTERM)"
    timers: list[threading.Timer] = []

    def on_sigterm(signum: int, frame: Any) -> None:
        timer = threading.Timer(DEADLINE_S, _hard_exit, args=(message + "; ended hard after the grace period",))
        timer.daemon = True
        timer.start()
        timers.append(timer)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # one is enough; the timer guards the rest
        raise Terminated(message)

    previous = signal.signal(signal.SIGTERM, on_sigterm)
    try:
        yield
    finally:
        for timer in timers:  # unwound in time: no hard exit (the caller may live on)
            timer.cancel()
        if signal.getsignal(signal.SIGTERM) in (on_sigterm, signal.SIG_IGN):
            signal.signal(signal.SIGTERM, previous)

"""Ctrl-C and SIGTERM while CasADi works in C (building an NLP solver, an IPOPT solve).

Python runs a signal's handler (the KeyboardInterrupt of Ctrl-C, the command line's
SIGTERM handler) only between bytecodes of the main thread. Two CasADi calls get in
the way:

- building a solver (``nlpsol``) runs in C for seconds (~8 s for a 400-knot segment)
  with no Python in between: :func:`call_interruptibly` runs it in a worker thread
  (CasADi releases the GIL) while the main thread waits in Python, so the handler runs
  within 0.1 s and its exception propagates; the abandoned build ends on its own in
  the background (a daemon thread; its result is dropped);
- during a solve CasADi does run pending handlers (between function evaluations), but
  it *swallows* what they raise: IPOPT stops with ``NonIpopt_Exception_Thrown``, and
  the planner would retry cold, as for any failed solve. :func:`reraise_signals` wraps
  the handlers around a solve, keeps what they raise, and raises it again when the
  solve returns: the solve ends within one evaluation and the interrupt is not lost.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

__all__ = ["call_interruptibly", "reraise_signals"]

T = TypeVar("T")

SIGNALS: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM)
"""The signals whose Python handlers :func:`reraise_signals` watches."""


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def call_interruptibly(fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
    """``fn(*args, **kwargs)``, run in a worker thread while this one waits, so that
    Ctrl-C or a SIGTERM handler takes effect within 0.1 s (see the module docstring).
    Called from another thread than the main one, it just calls ``fn``."""
    if not _main_thread():
        return fn(*args, **kwargs)
    box: dict[str, Any] = {}

    def work() -> None:
        try:
            box["result"] = fn(*args, **kwargs)
        except BaseException as exc:  # re-raised in the caller's thread
            box["error"] = exc

    worker = threading.Thread(target=work, name=f"flatfloor-{getattr(fn, '__name__', 'call')}", daemon=True)
    worker.start()
    while worker.is_alive():
        worker.join(0.1)
    if "error" in box:
        raise box["error"]
    return box["result"]


@contextmanager
def reraise_signals() -> Iterator[None]:
    """While inside, what a Python handler of SIGINT or SIGTERM raises is also kept,
    and raised on leaving if the body swallowed it (CasADi does). Only in the main
    thread (elsewhere it does nothing); signals without a Python handler are left alone."""
    if not _main_thread():
        yield
        return
    caught: list[BaseException] = []
    previous: dict[int, Any] = {}

    def wrap(handler: Callable) -> Callable:
        def recording(signum: int, frame: Any) -> None:
            try:
                handler(signum, frame)
            except BaseException as exc:
                caught.append(exc)
                raise
        return recording

    for sig in SIGNALS:
        handler = signal.getsignal(sig)
        if callable(handler):
            previous[sig] = handler
            signal.signal(sig, wrap(handler))
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if caught:
        raise caught[0]

"""A run folder's bag and figures, made from the folder's files by two processes, and
(for a command) by a worker process forked before the run, which also plans the run,
so that its work overlaps the command's imports and loop on another core.

:func:`write_outputs` writes the bag and draws the figures of a folder being staged
(:func:`flatfloor.io.runfolder.staged_run`): the calling process starts with the bag,
a forked one with the figures, and each then draws the next figure neither has
taken (a shared counter, dearest figures first), so both end about together whatever
each piece costs.

:class:`OutputWorker` (from :func:`output_worker`) is a process forked at a command's
start, once its config is resolved and before the tracker is imported: it plans the
waypoints first when asked to (:meth:`OutputWorker.take_plan`; the command imports
the tracker meanwhile, and plans itself if the worker could not), then imports the
figure and bag code, draws a throwaway figure, warms rosbags' type store and draws the
plan figure; while the loop runs it writes the run's bag from the loop's rows as they
come (:meth:`OutputWorker.stream_bag`, :mod:`flatfloor.experiments.streamed_bag`);
then it waits for the one folder it is to finish, on which it runs
:func:`write_outputs` (the streamed bag's last chunk and ``metadata.yaml``, or the
whole bag from the folder if the stream is not that folder's); the command's own
process never imports matplotlib or rosbags.
A failure in the worker (or in the process it forks) is raised in the command as a
:class:`RuntimeError` with the worker's traceback, inside the staged folder's
``with``, so no half-written folder is left. The worker is its own process group (the
command's Ctrl-C does not reach it; the command ends the group on any exception) and
leaves when the command does (the end of its pipe).
"""

from __future__ import annotations

import multiprocessing
import os
import queue
import signal
import threading
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from multiprocessing.connection import Connection
from pathlib import Path
from typing import TYPE_CHECKING, Any

from flatfloor.io.runfolder import read_run, remove_scratch, scratch_folder, staged_elsewhere

if TYPE_CHECKING:
    from flatfloor.system.executor import RowsCallback

__all__ = ["OutputWorker", "bag_function", "output_worker", "write_outputs"]

BagFunction = Callable[[Path], Any]

_BLOCK_ROWS = 1000
"""Rows of the loop sent to the worker at a time for its bag (:meth:`OutputWorker.stream_bag`):
about 20 messages of ~0.4 MB for the 200 s circle."""
_END = object()
"""Tells :meth:`OutputWorker`'s sending thread to stop."""

_DEAREST_FIRST = ("plan.png", "actuation.png", "ground_track.png", "velocities.png", "coordinates.png",
                  "floor_push.png")
"""The run figures by their drawing cost, dearest first (200 s circle, s CPU: plan 0.5,
actuation 0.33, ground track 0.2, velocities and coordinates 0.19, floor push 0.13):
the order the two processes take them in, so that the last one taken is a cheap one
and both end about together."""


def bag_function() -> tuple[BagFunction | None, str | None]:
    """``(write_run_bag, None)``, or ``(None, why)`` when the 'ros' extra is missing."""
    try:
        from flatfloor.ros.bag import write_run_bag
    except ImportError as exc:
        return None, (f"no ROS 2 bag written, the 'ros' extra is missing ({exc}); pip install flatfloor[ros]")
    return write_run_bag, None


def write_outputs(folder: Path, write_bag: BagFunction | None, figures: bool,
                  early_plan: tuple[Any, bytes] | None = None) -> None:
    """Write the bag of the staged run ``folder`` (unless ``write_bag`` is None) and,
    with ``figures``, draw its figures, in two processes as the module docstring says
    (the bag in this one: it may be a stream this process has open).
    ``early_plan``: ``(plan inputs, PNG bytes)`` of a plan figure drawn before the
    folder existed (:func:`flatfloor.viz.figures.plan_inputs`), written as
    ``plan.png`` when the folder's plan and waypoints are those it was drawn from (else
    it is drawn again). A failure in either process is raised here, after the other is
    stopped (POSIX; elsewhere one after the other)."""
    if not figures:
        if write_bag is not None:
            write_bag(folder)
        return
    from flatfloor.viz.figures import plan_inputs, plot_run, run_figure_names, same_plan_inputs

    run = read_run(folder)
    names = run_figure_names(run)
    if early_plan is not None and "plan.png" in names and same_plan_inputs(
            early_plan[0], plan_inputs(run.plan_path, run.config.get("waypoints"))):
        run.figures_dir.mkdir(parents=True, exist_ok=True)
        (run.figures_dir / "plan.png").write_bytes(early_plan[1])
        names.remove("plan.png")
    if "fork" not in multiprocessing.get_all_start_methods():
        if write_bag is not None:
            write_bag(folder)
        plot_run(run, only=names)
        return
    names.sort(key=lambda name: _DEAREST_FIRST.index(name) if name in _DEAREST_FIRST else len(_DEAREST_FIRST))
    context = multiprocessing.get_context("fork")
    taken = context.Value("i", 0)
    errors = context.SimpleQueue()

    def draw_figures() -> None:
        while True:
            with taken.get_lock():
                k = taken.value
                taken.value = k + 1
            if k >= len(names):
                return
            plot_run(run, only=(names[k],))

    def figures_only() -> None:
        try:
            draw_figures()
        except BaseException as exc:  # reported to the parent, which raises it
            errors.put(f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}")
            raise SystemExit(1) from None

    child = context.Process(target=figures_only, name="flatfloor-figures", daemon=True)
    child.start()
    try:
        if write_bag is not None:
            write_bag(folder)
        draw_figures()
        child.join()
    except BaseException:  # Ctrl-C, SIGTERM, the bag's or a figure's error: do not wait for the child
        child.kill()
        child.join()
        raise
    if child.exitcode != 0:
        reason = errors.get() if not errors.empty() else f"exit code {child.exitcode}"
        raise RuntimeError(f"{folder}: the figure process failed: {reason}")


def _prepare(bag: bool, figures: bool) -> tuple[BagFunction | None, str | None]:
    """The worker's set-up before any run data exists: import what it will draw and
    write with, draw a throwaway figure (:func:`flatfloor.viz.figures.warm_up`), build
    rosbags' type store and the serializers of the bag's message types (cached for the
    process, and for the one it forks to draw beside the bag)."""
    if figures:
        from flatfloor.viz.figures import warm_up

        warm_up()
    if not bag:
        return None, None
    write_bag, missing = bag_function()
    if write_bag is not None:
        import ruamel.yaml  # noqa: F401  (rosbags writes metadata.yaml with it)

        from flatfloor.ros.interfaces import TOPICS
        from flatfloor.ros.typestore import typestore

        store = typestore()
        for spec in TOPICS:
            store.get_msgdef(spec.msgtype)
    return write_bag, missing


def _draw_plan(plan: dict, waypoints: Any) -> tuple[Any, bytes] | None:
    """The plan figure drawn ahead (see :func:`write_outputs`); None if it cannot be
    (the figure is then drawn from the folder, where any error shows)."""
    from flatfloor.viz.figures import plan_inputs, plan_png

    try:
        inputs = plan_inputs(plan, waypoints)
        return inputs, plan_png(inputs)
    except Exception:  # noqa: BLE001
        return None


def _plan(conn: Connection, config: dict) -> tuple[Any, Any, threading.Thread] | None:
    """Plan ``config``'s waypoints here, sending ``("progress", i, n)`` as segments are
    done, then ``("planned", plan, plan_s)`` (by a thread: the command reads it when it
    is ready, and this process goes on meanwhile), or ``("plan-failed", why)``: the
    command then plans itself, and so raises the error as it always does. Returns the
    setup, the plan and the sending thread, or None."""
    from flatfloor.experiments.setup import build_setup, plan_waypoints

    try:
        setup = build_setup(config)
        plan, plan_s = plan_waypoints(setup, lambda i, n, _result: conn.send(("progress", i, n)))
    except Exception as exc:  # noqa: BLE001
        conn.send(("plan-failed", f"{type(exc).__name__}: {exc}"))
        return None
    sending = threading.Thread(target=conn.send, args=(("planned", plan, plan_s),), daemon=True)
    sending.start()
    return setup, plan, sending


def _open_stream(write_bag: BagFunction | None, scratch: str, config: dict, trajectory: Any,
                 started_unix_ns: int) -> Any:
    """The run's bag started in ``scratch`` (:class:`flatfloor.experiments.streamed_bag.StreamedBag`),
    or None when there is no bag writer or it cannot be started (the bag is then made
    from the folder, where any error shows)."""
    if write_bag is None:
        return None
    from flatfloor.experiments.streamed_bag import StreamedBag

    try:
        return StreamedBag(scratch, config, trajectory, started_unix_ns)
    except Exception:  # noqa: BLE001
        return None


def _add_rows(stream: Any, block: dict) -> Any:
    """``stream`` with the rows ``block`` written, or None (dropped) if they could not be."""
    if stream is None:
        return None
    try:
        stream.add(block)
        return stream
    except Exception:  # noqa: BLE001  (the bag is then made from the folder, where any error shows)
        try:
            stream.abort()
        except Exception:  # noqa: BLE001
            pass
        return None


def _streamed_or(stream: Any, write_bag: BagFunction) -> BagFunction:
    """A bag function that finishes ``stream`` into the folder if it is the folder's
    bag, else makes the bag with ``write_bag``."""
    def finish(folder: Path) -> Any:
        return None if stream.finish_into(folder) else write_bag(folder)

    return finish


def _serve(conn: Connection, parent_end: Connection, bag: bool, figures: bool, plan_for: dict | None) -> None:
    """The worker's body: plan ``plan_for`` (a resolved config) first, if given
    (:func:`_plan`), then set up, draw that plan's figure, and take messages until a
    job: ``("plan", plan, waypoints)`` draws the plan figure ahead; ``("write", folder,
    bag, figures)`` is run and answered ``("ok", warning or None)`` or ``("error",
    text)``; None means nothing to do. Always ends with :func:`os._exit` (no exit
    handlers of the forked command run)."""
    parent_end.close()  # so that the command's exit shows here as the pipe's end
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the command's to handle
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    code = 0
    try:
        os.setpgid(0, 0)
        planned = _plan(conn, plan_for) if plan_for is not None else None
        write_bag, missing = _prepare(bag, figures)
        early_plan = None
        if planned is not None:
            from flatfloor.experiments.setup import plan_figure_data, recorded_waypoints

            setup, plan, sending = planned
            if figures:
                early_plan = _draw_plan(plan_figure_data(plan), recorded_waypoints(setup))
            sending.join()  # the plan is read before anything else is sent
        stream = None
        while (message := conn.recv()) is not None:
            kind = message[0]
            if kind == "plan":
                early_plan = _draw_plan(*message[1:]) if figures else None
                continue
            if kind == "bag":
                stream = _open_stream(write_bag, *message[1:])
                continue
            if kind == "rows":
                stream = _add_rows(stream, message[1])
                continue
            _, folder, want_bag, want_figures = message
            bag_function_ = write_bag if want_bag else None
            if stream is not None:
                if bag_function_ is not None:
                    bag_function_ = _streamed_or(stream, bag_function_)
                else:
                    stream.abort()
            with staged_elsewhere(folder):
                write_outputs(Path(folder), bag_function_, want_figures, early_plan)
            conn.send(("ok", missing if want_bag else None))
            break
    except EOFError:  # the command ended without a job
        pass
    except BaseException as exc:  # noqa: BLE001  (reported to the command, which raises it)
        code = 1
        try:
            conn.send(("error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"))
        except OSError:
            pass
    finally:
        os._exit(code)


class OutputWorker:
    """A forked process that will write one staged run folder's bag and figures
    (module docstring). Prefer :func:`output_worker`, which ends it on leaving.

    Parameters
    ----------
    bag, figures : bool
        What it prepares for (imports, type store); a job may ask for less.
    plan : dict, optional
        A resolved config whose waypoints it plans first (:meth:`take_plan`), while
        the command imports the tracker and sets numba up.
    """

    def __init__(self, *, bag: bool = True, figures: bool = True, plan: dict | None = None) -> None:
        context = multiprocessing.get_context("fork")
        self._conn, child_end = context.Pipe()
        self._process = context.Process(target=_serve, args=(child_end, self._conn, bag, figures, plan),
                                        name="flatfloor-outputs")
        self._process.start()
        child_end.close()
        pid = self._process.pid
        assert pid is not None  # started
        try:  # also here, so that the group exists before either side goes on
            os.setpgid(pid, pid)
        except OSError:  # it did so already, or has ended
            pass
        self._used = False
        self._bag = bag
        self._outbox: queue.SimpleQueue = queue.SimpleQueue()
        self._sender: threading.Thread | None = None
        self._plan_sent = False
        self._scratch: Path | None = None
        self._planning = plan is not None
        self._planned = False
        self._early_reply: tuple | None = None

    @property
    def pid(self) -> int | None:
        return self._process.pid

    def take_plan(self, progress: Callable | None = None) -> tuple[Any, float] | None:
        """The worker's plan and its wall time ``(plan, plan_s)``, waiting for it (and
        calling ``progress(i, n, None)`` as its segments are reported); None if it was
        not asked to plan or could not (the caller then plans itself)."""
        if not self._planning:
            return None
        self._planning = False
        try:
            while True:
                message = self._conn.recv()
                if message[0] == "progress":
                    if progress is not None:
                        progress(message[1], message[2], None)
                    continue
                if message[0] == "planned":
                    self._planned = True
                    return message[1], message[2]
                if message[0] != "plan-failed":  # the worker failed otherwise: write() says so
                    self._early_reply = message
                return None
        except (EOFError, OSError):
            return None
        except BaseException:  # Ctrl-C, SIGTERM
            self.kill()
            raise

    def draw_plan(self, plan: dict, waypoints: Any) -> None:
        """Have the worker draw the plan figure now, while the run goes on (``plan``: a
        mapping with ``t``, ``x``, ``u`` and optionally ``waypoints``; ``waypoints``: the
        rows the run folder's config will record). Returns at once: the message is
        sent by a thread, as the worker may still be importing. Nothing to do when the
        worker made the plan (it has drawn it already)."""
        if self._used or self._plan_sent or self._planned:
            return
        self._plan_sent = True
        self._post(("plan", plan, waypoints))

    def stream_bag(self, out: str | Path, config: dict, trajectory: Any, started_unix_ns: int) -> RowsCallback | None:
        """Have the worker write the bag of the run about to be logged (to be written
        to ``out``, with ``config`` the config its folder will record, ``trajectory``
        the plan tracked and ``started_unix_ns`` its start) from the loop's rows while
        the loop runs; returns the ``on_rows`` callback to give the loop
        (:func:`flatfloor.system.executor.run_closed_loop`), or None when it prepared no
        bag. The bag is made in a scratch folder beside ``out``, moved into the run
        folder by :meth:`write` if it is that folder's bag (else the bag is made from
        the folder), and the scratch folder removed when the worker ends."""
        if self._used or self._scratch is not None or not self._bag:
            return None
        self._scratch = scratch_folder(out)
        self._post(("bag", str(self._scratch), config, trajectory, int(started_unix_ns)))
        sent = 0

        def on_rows(log, n: int, done: bool) -> None:
            nonlocal sent
            if n - sent >= _BLOCK_ROWS or (done and n > sent):
                self._post(("rows", log.rows(sent, n)))
                sent = n

        return on_rows

    def _post(self, message: Any) -> None:
        """Send ``message`` to the worker in order, by a thread (the worker may still be
        importing or busy: the caller, e.g. the loop, never waits for it)."""
        self._outbox.put(message)
        if self._sender is None:
            self._sender = threading.Thread(target=self._send_all, name="flatfloor-outputs-send", daemon=True)
            self._sender.start()

    def _send_all(self) -> None:
        gone = False
        while (message := self._outbox.get()) is not _END:
            if gone:
                continue
            try:
                self._conn.send(message)
            except OSError:  # the worker is gone: write() reports it
                gone = True

    def _flush(self, timeout: float | None = None) -> None:
        """Wait until everything posted is sent (or the worker is gone)."""
        if self._sender is not None:
            self._outbox.put(_END)
            self._sender.join(timeout)
            self._sender = None

    def write(self, folder: str | Path, *, bag: bool, figures: bool) -> str | None:
        """Have the worker write ``folder``'s bag (``bag``) and figures (``figures``)
        and wait until it has; returns a warning to give (the 'ros' extra missing) or
        None. Raises :class:`RuntimeError` if the worker fails (it is then ended)."""
        if self._used:
            raise RuntimeError("OutputWorker.write: this worker has written its folder already; start another")
        if self._planning:  # its plan was not taken: read it off the pipe first
            self.take_plan()
        self._used = True
        try:
            self._flush()
            if self._early_reply is not None:
                status, detail = self._early_reply
            else:
                if not self._conn.poll():  # else it has failed already (its set-up): read why
                    self._conn.send(("write", str(folder), bool(bag), bool(figures)))
                status, detail = self._conn.recv()
        except (EOFError, OSError) as exc:
            self.kill()
            raise RuntimeError(f"{folder}: the bag and figure process ended without a reply "
                               f"(exit code {self._process.exitcode}): {exc}") from None
        except BaseException:  # Ctrl-C, SIGTERM: do not wait for the figures
            self.kill()
            raise
        self._process.join()
        self._remove_scratch()
        if status != "ok":
            raise RuntimeError(f"{folder}: the bag and figure process failed: {detail}")
        return detail

    def kill(self) -> None:
        """End the worker and the process it forked, at once."""
        pid = self._process.pid
        if pid is not None and self._process.exitcode is None:
            try:
                os.killpg(pid, signal.SIGKILL)
            except OSError:  # pragma: no cover - the group is gone already
                self._process.kill()
        self._process.join()
        self._remove_scratch()

    def _remove_scratch(self) -> None:
        if self._scratch is not None:
            remove_scratch(self._scratch)
            self._scratch = None

    def close(self) -> None:
        """Tell an idle worker there is no job and let it go; end a busy one."""
        if self._process.exitcode is None and not self._used:
            try:
                self._flush(timeout=5.0)
                self._conn.send(None)
            except OSError:
                pass
            self._process.join(timeout=5.0)
        self._conn.close()
        if self._process.exitcode is None:
            self.kill()
        self._remove_scratch()


@contextmanager
def output_worker(*, bag: bool = True, figures: bool = True, plan: dict | None = None) -> Iterator[OutputWorker | None]:
    """An :class:`OutputWorker` for the ``with`` block (ended on leaving), or None
    where processes cannot be forked or there is nothing to prepare for (the caller
    then plans and writes in its own process). ``plan``: see :class:`OutputWorker`."""
    if not (bag or figures) or "fork" not in multiprocessing.get_all_start_methods():
        yield None
        return
    worker = OutputWorker(bag=bag, figures=figures, plan=plan)
    try:
        yield worker
    except BaseException:
        worker.kill()
        raise
    finally:
        worker.close()

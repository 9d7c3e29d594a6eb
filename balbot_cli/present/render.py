"""Figures to bytes: one layout pass per figure, and worker processes that draw in parallel.

:func:`savefig_bytes` is ``Figure.savefig`` into memory, with the same bytes but about a
quarter less work: for a figure with a layout engine, matplotlib's ``print_figure`` first
draws the whole figure with the output switched off, only so that the constrained
layout runs, then draws it again for real. Here that first pass runs only what changes
the figure (``apply_aspect`` of the axes and the layout itself); the tests compare the
bytes with plain ``savefig``.

:class:`FigureWorkers` are worker processes that run drawing jobs (module-level
functions returning bytes) for ``balbot report``. They are started before the pipeline,
so that their imports (matplotlib, python-control) overlap with it; jobs handed over
early with :meth:`FigureWorkers.submit` (the analysis figures, as soon as the analysis
is done) are drawn while this process goes on computing (the scenarios). They are
always ended on leaving the ``with`` block (also on an error or SIGTERM). A job that
fails, or a worker that dies, raises :class:`FigureError` with one line; so does a job
that cannot cross to its worker or back (its arguments or its result cannot be pickled):
every message is pickled before it is sent, by the side that sends it, and a failure is
a reply or an error, never a dead writer thread the other side waits for. Which worker
draws which figure does not change a byte of it.
"""

from __future__ import annotations

import gc
import io
import multiprocessing
import sys
import threading
import traceback
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from multiprocessing.reduction import ForkingPickler
from types import TracebackType
from typing import Any

from ..errors import BalbotError

__all__ = ["FigureError", "FigureWorkers", "Job", "drawing_gc", "run_jobs", "savefig_bytes"]


class FigureError(BalbotError):
    """A figure could not be drawn (exit 2, one line)."""


def savefig_bytes(fig: Any, fmt: str, **kwargs: Any) -> bytes:
    """``fig.savefig`` into bytes, with one layout pass instead of a full extra draw.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    fmt : str
        ``"svg"``, ``"png"``, ...
    **kwargs
        Passed to ``savefig`` (``dpi``, ``metadata``, ...).
    """
    buf = io.BytesIO()
    cls_draw = type(fig).draw
    if fig.get_layout_engine() is None or not hasattr(fig, "_get_draw_artists"):
        fig.savefig(buf, format=fmt, **kwargs)
        return buf.getvalue()
    calls = 0

    def draw(renderer: Any) -> None:
        # print_figure calls draw twice: first with drawing disabled, only for the
        # layout; then for real (with the layout engine switched off)
        nonlocal calls
        calls += 1
        if calls == 1:
            fig._get_draw_artists(renderer)  # apply_aspect of every axes, as Figure.draw does
            fig.get_layout_engine().execute(fig)
            return
        cls_draw(fig, renderer)

    fig.draw = draw
    try:
        fig.savefig(buf, format=fmt, **kwargs)
    finally:
        del fig.draw
    return buf.getvalue()


DRAWING_GC_THRESHOLD = (10_000, 20, 1000)
"""``gc.set_threshold`` while figures are drawn (Python's default: 700, 10, 10)."""


@contextmanager
def drawing_gc() -> Iterator[None]:
    """Fewer garbage collections while figures are drawn (the same figures, less CPU).

    Drawing a figure allocates and drops tens of thousands of matplotlib objects, many
    in reference cycles; with Python's default thresholds the collector ran ~150 times
    over the report's figures (a full collection among them), ~13 % of their CPU
    time. Here everything alive already (the imported modules) is frozen out of the
    collections and the young generation collected every 10,000 allocations: ~3 % .
    The thresholds are restored and the objects unfrozen on leaving.
    """
    old = gc.get_threshold()
    gc.freeze()
    gc.set_threshold(*DRAWING_GC_THRESHOLD)
    try:
        yield
    finally:
        gc.set_threshold(*old)
        gc.unfreeze()


@dataclass(frozen=True)
class Job:
    """One drawing job: ``fn(*args) -> bytes``, its result stored under ``key``.

    ``fn`` must be a module-level function (it is sent to a worker by reference);
    ``pin`` names the worker that must run it (e.g. the one that imported python-control),
    ``None`` for any.
    """

    key: str
    fn: Callable[..., bytes]
    args: tuple[Any, ...]
    pin: int | None = None


def _one_line(key: str, exc: BaseException) -> str:
    text = str(exc).replace("\n", " ").strip()
    return f"cannot draw the figure {key}: {type(exc).__name__}" + (f": {text}" if text else "")


def _pickled(msg: Any, keys: Sequence[str]) -> bytes:
    """``msg`` as the bytes ``Connection.send`` would write; :class:`FigureError` naming the job
    (of ``keys``, the jobs in ``msg`` in order) whose part cannot be pickled."""
    try:
        return bytes(ForkingPickler.dumps(msg))
    except Exception as exc:  # PicklingError, TypeError, AttributeError: whatever pickle raises
        parts = msg[1] if msg and msg[0] == "batch" else [msg]
        for key, part in zip(keys, parts, strict=False):
            try:
                ForkingPickler.dumps(part)
            except Exception as one:
                raise FigureError(_one_line(key, one) + " (it cannot be sent to a worker process)") from None
        raise FigureError(_one_line(", ".join(keys) or "?", exc)) from None


def _reply_bytes(reply: tuple[Any, ...]) -> bytes:
    """A worker's reply, pickled; a result that cannot be pickled becomes the error of its job."""
    try:
        return bytes(ForkingPickler.dumps(reply))
    except Exception:
        pass
    ones = list(reply[1]) if reply[0] == "batch" else [reply]
    for i, one in enumerate(ones):
        try:
            ForkingPickler.dumps(one)
        except Exception as exc:
            line = _one_line(one[1], exc) + " (its result cannot be sent back from the worker process)"
            ones = [*ones[:i], ("error", one[1], line, "")]
            break
    return bytes(ForkingPickler.dumps(("batch", ones) if reply[0] == "batch" else ones[0]))


def run_jobs(jobs: Sequence[Job], workers: FigureWorkers | None = None) -> dict[str, bytes]:
    """Run drawing jobs, in this process or on ``workers``; results keyed by :attr:`Job.key`.

    Raises
    ------
    FigureError
        When a job fails (one line: the figure and the exception).
    """
    if workers is not None:
        return workers.run(jobs)
    out: dict[str, bytes] = {}
    for job in jobs:
        try:
            out[job.key] = job.fn(*job.args)
        except Exception as exc:  # any failure while drawing: one line, exit 2
            raise FigureError(_one_line(job.key, exc)) from None
    return out


def _end_with_parent() -> None:
    """Linux: have the kernel send SIGTERM to this process when its parent dies (even by SIGKILL)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGTERM), 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass  # then the closed pipe ends the worker once it is idle


def _serve(conn: Connection, preload: Sequence[str], inherited: Sequence[Connection] = ()) -> None:
    """A worker's loop: import ``preload``, then run jobs until ``None`` or the parent goes.

    ``inherited`` are the parent's ends of the pipes (a forked worker holds copies): they
    are closed here, so that the parent's death closes this worker's pipe.
    """
    import importlib
    import os
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _end_with_parent()
    for other in inherited:
        other.close()
    if os.getppid() == 1:  # the parent died before the line above took effect
        return
    for name in preload:
        try:
            importlib.import_module(name)
        except ImportError:
            pass  # the job that needs it reports the failure
    with drawing_gc():  # this process only draws from here on
        _serve_jobs(conn)


def _serve_jobs(conn: Connection) -> None:
    """A worker's jobs, one message at a time, until ``None`` or the parent goes."""
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return  # the parent is gone
        except Exception as exc:  # a job this process cannot unpickle: the parent fails with one line
            text = str(exc).replace("\n", " ").strip()
            line = f"cannot draw a figure: its job cannot be read by the worker process: {type(exc).__name__}: {text}"
            try:
                conn.send_bytes(_reply_bytes(("error", "", line, "")))
            except (OSError, ValueError):
                return
            continue
        if msg is None:
            return
        if msg == "trim":
            continue  # the batch it was meant for is done already
        reply: Any
        if msg[0] == "batch":  # the jobs in turn, then one reply (the parent may be busy meanwhile)
            reply = ("batch", [])
            for job in msg[1]:
                try:
                    if conn.poll():  # the parent wants the rest back ("trim") or the worker gone (None)
                        if conn.recv() is None:
                            return
                        break
                except (EOFError, OSError):
                    return
                reply[1].append(_run_one(*job))
                if reply[1][-1][0] != "ok":
                    break
        else:
            reply = _run_one(*msg)
        try:
            conn.send_bytes(_reply_bytes(reply))
        except (OSError, ValueError):
            return


def _run_one(key: str, fn: Callable[..., bytes], args: tuple[Any, ...]) -> tuple[Any, ...]:
    """A worker's reply to one job: ``("ok", key, bytes)`` or ``("error", key, line, traceback)``."""
    try:
        return ("ok", key, fn(*args))
    except Exception as exc:  # reported to the parent, which fails with one line
        return ("error", key, _one_line(key, exc), traceback.format_exc())


class FigureWorkers:
    """Worker processes that draw figures; use as a context manager.

    Parameters
    ----------
    preload : sequence of sequence of str
        One entry per worker: the modules it imports right away (while the parent
        computes the pipeline).
    """

    def __init__(self, preload: Sequence[Sequence[str]]) -> None:
        method = "fork" if sys.platform.startswith("linux") else "spawn"
        ctx: Any = multiprocessing.get_context(method)
        self._procs: list[Any] = []
        self._conns: list[Connection] = []
        self._batches: dict[int, list[Job]] = {}  # worker -> the batch it draws
        self._done: dict[str, bytes] = {}  # results of batches already collected
        self._senders: dict[int, threading.Thread] = {}  # worker -> the thread writing its batch
        self._send_failed: set[int] = set()
        try:
            for mods in preload:
                here, there = ctx.Pipe(duplex=True)
                inherited = [*self._conns, here] if method == "fork" else []
                proc = ctx.Process(
                    target=_serve, args=(there, tuple(mods), inherited), name="balbot-figures", daemon=True
                )
                proc.start()
                there.close()
                self._procs.append(proc)
                self._conns.append(here)
        except BaseException:
            self.close()
            raise

    @property
    def size(self) -> int:
        """Number of workers."""
        return len(self._procs)

    def __enter__(self) -> FigureWorkers:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def submit(self, jobs: Sequence[Job]) -> None:
        """Hand jobs over now, to be drawn while this process goes on; :meth:`run` collects them.

        Pinned jobs go to their worker, the others to the last worker, each worker's
        share as one batch, drawn in order: the worker replies once, with every result,
        so that it never waits for this process. A thread writes the batch (its pickle is
        larger than the pipe's buffer, and the worker reads it only once its imports are
        done), so that this call returns at once. A later :meth:`run` collects them
        (and takes back the jobs a worker has not begun once it has nothing else to
        do) and skips jobs with the same keys: give it the same jobs. Without workers
        this does nothing (:meth:`run` then draws everything here).

        Raises
        ------
        FigureError
            When a worker already has a batch.
        """
        if not self._procs:
            return
        shares: dict[int, list[Job]] = {}
        for job in jobs:
            i = job.pin % self.size if job.pin is not None else self.size - 1
            shares.setdefault(i, []).append(job)
        for i, share in shares.items():
            if i in self._batches:
                raise FigureError(f"cannot draw the figure {share[0].key}: its worker has a batch already")
            data = _pickled(("batch", [(job.key, job.fn, job.args) for job in share]), [job.key for job in share])
            sender = threading.Thread(target=self._send, args=(i, data), name="balbot-figures-send", daemon=True)
            sender.start()
            self._senders[i] = sender
            self._batches[i] = share

    def _send(self, i: int, data: bytes) -> None:
        """A sender thread: write the pickled ``data`` to worker ``i`` (a failure shows when it is awaited)."""
        try:
            self._conns[i].send_bytes(data)
        except (OSError, ValueError):
            self._send_failed.add(i)

    def _sent(self, i: int, timeout: float | None = None) -> bool:
        """Wait until the batch for worker ``i`` is written; False if that failed or timed out."""
        sender = self._senders.get(i)
        if sender is not None:
            sender.join(timeout)
            if sender.is_alive():
                return False
            del self._senders[i]
        return i not in self._send_failed

    def run(self, jobs: Sequence[Job], *, local: bool = True) -> dict[str, bytes]:
        """Run jobs on the workers and, with ``local``, in this process too.

        Pinned jobs go to their worker; the others, in order, to whichever is free
        first (this process takes the next one whenever every worker is busy). Jobs
        handed over by :meth:`submit` are not run again: their results are collected;
        once this process has nothing left to draw, the workers give back the jobs of
        their batches they have not begun, which then go round like the others.

        Raises
        ------
        FigureError
            When a job fails or a worker dies; the workers are ended then.
        """
        if not self._procs:
            return run_jobs(jobs)
        submitted = {job.key for batch in self._batches.values() for job in batch} | set(self._done)
        pinned: list[deque[Job]] = [deque() for _ in self._procs]
        shared: deque[Job] = deque()
        for job in jobs:
            if job.key in submitted:
                continue
            (pinned[job.pin % self.size] if job.pin is not None else shared).append(job)
        out: dict[str, bytes] = dict(self._done)
        busy: dict[int, str] = {i: ", ".join(job.key for job in batch) for i, batch in self._batches.items()}
        trimmed = False

        def feed() -> None:
            for i in range(self.size):
                queue = pinned[i] if pinned[i] else shared
                if i not in busy and queue:
                    job = queue.popleft()
                    self._conns[i].send_bytes(_pickled((job.key, job.fn, job.args), [job.key]))
                    busy[i] = job.key

        def collect(timeout: float | None) -> None:
            ready: list[Any] = wait([self._conns[i] for i in busy], timeout)
            for conn in ready:
                i = self._conns.index(conn)
                try:
                    reply: tuple[Any, ...] = conn.recv()
                except (EOFError, OSError):
                    raise FigureError(f"cannot draw the figure {busy[i]}: its worker process died") from None
                del busy[i]
                for one in reply[1] if reply[0] == "batch" else [reply]:
                    if one[0] != "ok":
                        raise FigureError(one[2])
                    out[one[1]] = one[2]
                if reply[0] == "batch":
                    self._sent(i)  # written long ago: the worker has replied
                    self._done.update((one[1], one[2]) for one in reply[1])
                    for job in self._batches.pop(i):
                        if job.key not in out:  # given back: it goes round like the others
                            (pinned[job.pin % self.size] if job.pin is not None else shared).append(job)

        try:
            while busy or shared or any(pinned):
                feed()
                if local and shared:
                    out.update(run_jobs([shared.popleft()]))
                    collect(0.0)
                elif busy:
                    if local and not trimmed:  # nothing left here: take back what the batches have not begun
                        trimmed = True
                        for i in self._batches:
                            if self._sent(i):  # the batch first (one stream per worker)
                                self._conns[i].send("trim")
                    collect(None)
        except BaseException:
            self.close()  # a worker may still be drawing: end it now
            raise
        return out

    def close(self) -> None:
        """End every worker (asked to stop, then terminated, then killed) and wait for it."""
        for i, conn in enumerate(self._conns):
            if not self._sent(i, timeout=0.5):
                continue  # a batch still being written (or not): terminated below
            try:
                conn.send(None)
            except (OSError, ValueError):
                pass
        for proc in self._procs:
            proc.join(timeout=0.5)
            if proc.is_alive():
                proc.terminate()
                proc.join(timeout=2.0)
            if proc.is_alive():
                proc.kill()
                proc.join()
        for sender in self._senders.values():
            sender.join(timeout=2.0)  # its worker is gone: the write fails and the thread ends
        for conn in self._conns:
            conn.close()
        self._procs, self._conns = [], []
        self._senders.clear()

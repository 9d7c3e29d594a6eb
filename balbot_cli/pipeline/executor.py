"""Where independent units of work run: in this process, or on a Dask cluster.

One abstraction serves the robust sweep (its chunks of samples,
:func:`~balbot_cli.pipeline.robust.run_robust`) and the gain search (the parts of each
generation, :func:`~balbot_cli.tune.search.tune`): :meth:`Executor.map` runs
``fn(shared, item)`` for every item and returns the results in the items' order. A unit's
result depends only on its inputs (every sample draws from its own seeded stream, the
engines are deterministic, a memo only saves work), so the results are the same, bit for
bit, whichever executor runs them and however the work is cut.

The Dask executor (``pip install "balbot[distributed]"``) sends ``shared`` once to every
worker (scattered, kept for the next call with the same object) and each item as a task.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any, Protocol, TypeVar

from ..errors import ConfigError

__all__ = ["DaskExecutor", "Executor", "InProcess", "dask_executor"]

S = TypeVar("S")
T = TypeVar("T")
R = TypeVar("R")


class Executor(Protocol):
    """Runs independent units of work (see the module notes)."""

    @property
    def workers(self) -> int:
        """How many units run at once (1 in this process)."""
        ...

    def map(
        self, fn: Callable[[S, T], R], shared: S, items: Sequence[T], done: Callable[[R], None] | None = None
    ) -> list[R]:
        """``[fn(shared, item) for item in items]``, ``done`` called with each result as it comes."""
        ...


class InProcess:
    """The units one after the other in this process (the default)."""

    @property
    def workers(self) -> int:
        """One unit at a time."""
        return 1

    def map(
        self, fn: Callable[[S, T], R], shared: S, items: Sequence[T], done: Callable[[R], None] | None = None
    ) -> list[R]:
        """``[fn(shared, item) for item in items]``, ``done`` after each."""
        out = []
        for item in items:
            result = fn(shared, item)
            out.append(result)
            if done is not None:
                done(result)
        return out


def _distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise ConfigError('the Dask executor needs the optional extra: pip install "balbot[distributed]"') from None
    return distributed


class DaskExecutor:
    """The units as tasks on the Dask cluster of ``client``.

    Parameters
    ----------
    client : distributed.Client
        A connected client (:func:`dask_executor` makes one).
    """

    def __init__(self, client: Any) -> None:
        self.client = client
        self._scattered: dict[int, tuple[object, Any]] = {}

    @property
    def workers(self) -> int:
        """The worker threads of the cluster."""
        return max(1, sum(int(n) for n in self.client.nthreads().values()))

    def _shared(self, shared: object) -> Any:
        """``shared`` on every worker: scattered once, kept for later calls with the same object."""
        got = self._scattered.get(id(shared))
        if got is None or got[0] is not shared:
            got = (shared, self.client.scatter(shared, broadcast=True))
            self._scattered[id(shared)] = got
        return got[1]

    def map(
        self, fn: Callable[[S, T], R], shared: S, items: Sequence[T], done: Callable[[R], None] | None = None
    ) -> list[R]:
        """Every ``fn(shared, item)`` as a task; the results in the items' order, ``done`` as each finishes."""
        distributed = _distributed()
        remote = self._shared(shared)
        futures = [self.client.submit(fn, remote, item, pure=False) for item in items]
        index = {f.key: i for i, f in enumerate(futures)}
        out: list[Any] = [None] * len(futures)
        for fut in distributed.as_completed(futures):
            result = fut.result()
            out[index[fut.key]] = result
            if done is not None:
                done(result)
        return out


@contextmanager
def dask_executor(*, workers: int | None = None, scheduler: str | None = None) -> Iterator[DaskExecutor]:
    """A Dask executor: a new local cluster of ``workers`` processes on 127.0.0.1, or ``scheduler``'s.

    The local cluster listens on the loopback interface only, one thread per worker
    (the engines are single-threaded), no dashboard; it is closed on exit.

    Raises
    ------
    ConfigError
        Without the ``distributed`` extra, or when ``scheduler`` cannot be reached.
    """
    distributed = _distributed()
    if (workers is None) == (scheduler is None):
        raise ValueError("give workers or scheduler")
    if scheduler is not None:
        try:
            client = distributed.Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConfigError(f"--scheduler {scheduler}: cannot connect: {exc}") from None
        try:
            yield DaskExecutor(client)
        finally:
            client.close()
        return
    cluster = distributed.LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        host="127.0.0.1",
        # no dashboard, and the scheduler's HTTP routes on a free loopback port (the
        # default 8787 may be taken, e.g. by another cluster on the machine)
        dashboard_address="127.0.0.1:0",
        processes=True,
        silence_logs=40,
    )
    try:
        client = distributed.Client(cluster)
        try:
            yield DaskExecutor(client)
        finally:
            client.close()
    finally:
        cluster.close()

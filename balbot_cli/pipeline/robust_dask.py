"""Run the chunks of a robust sweep on a Dask distributed cluster (the optional extra ``distributed``).

``pip install "balbot[distributed]"``. Each chunk is one task, :func:`run_chunk` with
the config and the chunk's sample indices; the config is sent once (scattered). Every
sample draws from its own seeded stream and the batch engine is deterministic, so the
result is the same, bit for bit, as in one process, whatever the number of workers or
the chunk size.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from ..config import Config
from ..errors import ConfigError
from .robust import Chunk, Executor, run_chunk

__all__ = ["dask_client", "dask_executor"]


def _distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise ConfigError('the Dask executor needs the optional extra: pip install "balbot[distributed]"') from None
    return distributed


@contextmanager
def dask_client(*, workers: int | None = None, scheduler: str | None = None) -> Iterator[Any]:
    """A Dask client: a new local cluster of ``workers`` processes on 127.0.0.1, or ``scheduler``'s.

    The local cluster listens on the loopback interface only, one thread per worker
    (the batch engine is single-threaded), no dashboard; it is closed on exit.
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
            yield client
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
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


def dask_executor(client: Any) -> Executor:
    """An executor for :func:`~balbot_cli.pipeline.robust.run_robust` that maps chunks over ``client``."""

    def run(
        config: Config, bounds: Sequence[tuple[int, int]], margins: bool, progress: Callable[[int], None] | None
    ) -> list[Chunk]:
        distributed = _distributed()
        cfg = client.scatter(config, broadcast=True)
        futures = [client.submit(run_chunk, cfg, a, b, margins, pure=False) for a, b in bounds]
        index = {f.key: i for i, f in enumerate(futures)}
        out: list[Chunk | None] = [None] * len(futures)
        for fut in distributed.as_completed(futures):
            chunk = fut.result()
            out[index[fut.key]] = chunk
            if progress is not None:
                progress(chunk.stop - chunk.start)
        assert all(c is not None for c in out)
        return [c for c in out if c is not None]

    return run

"""Evaluate the generations of ``balbot tune`` on a Dask distributed cluster (extra ``distributed``).

``pip install "balbot[distributed]"``. Each part of a generation
(:func:`~balbot_cli.tune.search.split_parts`) is one task,
:func:`~balbot_cli.tune.search.evaluate_part` with the config (sent once, scattered),
the part's candidates, the judge, the engine, the ``--robust`` judge and the judge of
the robust requirements. A candidate's
evaluation depends only on the candidate, so the search is the same, bit for bit, as in
one process, whatever the number of workers or parts; only the memo of loop analyses
is not shared between the workers (they may analyse the same loops again).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from ..config import Config
from ..pipeline.robust_dask import _distributed, dask_client
from .evaluate import Executor, Judge, RobustGate, RobustJudge, evaluate_part
from .rank import Evaluation
from .space import Candidate

__all__ = ["dask_client", "dask_parts", "dask_tune_executor"]


def dask_parts(client: Any, per_thread: int = 2) -> int:
    """Parts per generation for ``client``: ``per_thread`` per worker thread (at least 1)."""
    threads = sum(int(n) for n in client.nthreads().values())
    return max(1, per_thread * threads)


def dask_tune_executor(client: Any) -> Executor:
    """An :data:`~balbot_cli.tune.search.Executor` that runs the parts of a generation over ``client``."""
    scattered: dict[int, tuple[Config, Any]] = {}

    def run(
        config: Config,
        parts: Sequence[Sequence[Candidate]],
        judge: Judge,
        engine: str,
        robust: RobustJudge | None,
        gate: RobustGate | None,
    ) -> list[list[Evaluation]]:
        _distributed()
        got = scattered.get(id(config))
        if got is None or got[0] is not config:
            got = (config, client.scatter(config, broadcast=True))
            scattered[id(config)] = got
        cfg = got[1]
        futures = [
            client.submit(evaluate_part, cfg, list(p), judge, engine, robust, None, gate, pure=False) for p in parts
        ]
        out: list[list[Evaluation]] = client.gather(futures)
        return out

    return run

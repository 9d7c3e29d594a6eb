"""Shared test set-up: make the test-only helpers importable, pin the plot backend, and
the fixtures more than one test module uses.

Markers (registered in pyproject.toml, ``--strict-markers``): ``slow`` for the tests that
take seconds (they still run by default; ``-m "not slow"`` leaves them out while you
work), ``browser`` for the test that drives a real Chromium.
"""

import math
import os
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from balbot_cli.model import RobotParams

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the CLI: tiny matrices, threads only cost
sys.path.insert(0, str(Path(__file__).parent))


@pytest.hookimpl(tryfirst=True)
def pytest_xdist_auto_num_workers(config: pytest.Config) -> int | None:
    """How many workers ``-n auto`` (pyproject's addopts) starts: none for the quick loop.

    A run whose ``-m`` leaves out the slow tests (``-m "not slow"``) runs in this process:
    there each worker's start-up (numpy, scipy, matplotlib, the kernels from numba's cache)
    costs more than the second core saves (measured: README). Everything else, the whole
    suite first, gets xdist's count (one worker per core). ``PYTEST_XDIST_AUTO_NUM_WORKERS``
    or an explicit ``-n N`` still decide.
    """
    if os.environ.get("PYTEST_XDIST_AUTO_NUM_WORKERS") is None and "not slow" in (config.option.markexpr or ""):
        return 0
    return None


def _random_robot(rng: np.random.Generator) -> RobotParams:
    """One physically plausible robot, toy to heavy, drawn from ``rng``.

    The distribution (SI units):

    * body mass ``m0`` log-uniform in [0.5, 80] kg; one wheel ``mw = m0 * U(0.02, 0.3)``;
    * CG height above the axle ``l`` in [0.03, 1.2] m;
    * the body's inertias about its CG are those of a box of height ``h = 2 l U(0.2, 1)``
      (from a compact mass on a stick to a body filling axle to top), width
      ``w = b U(0.3, 1)`` between the wheels and a depth (front to back) scaled on
      the smaller of the two, ``d = min(h, w) U(0.1, 1.5)``:
      ``Jx = m0/12 (w^2 + h^2)``, ``Jy = m0/12 (d^2 + h^2)``, ``Jz = m0/12 (d^2 + w^2)``,
      so the triangle inequality of principal inertias holds with margin, and
      ``Jy / (m0 l^2)`` spans about 0.013 to 1.1 and ``Jx / Jy`` about 0.5 to 10^3;
    * wheel radius ``r`` in [0.02, 0.4] m, axle length ``b`` in [0.1, 1] m;
    * gravity ``g`` in [1.6, 24.8] m/s^2 (Moon to Jupiter).
    """
    m0 = math.exp(rng.uniform(math.log(0.5), math.log(80.0)))
    l = rng.uniform(0.03, 1.2)
    b = rng.uniform(0.1, 1.0)
    h = 2.0 * l * rng.uniform(0.2, 1.0)
    w = b * rng.uniform(0.3, 1.0)
    d = min(h, w) * rng.uniform(0.1, 1.5)
    return RobotParams(
        m0=m0,
        mw=m0 * rng.uniform(0.02, 0.3),
        Jx=m0 / 12.0 * (w**2 + h**2),
        Jy=m0 / 12.0 * (d**2 + h**2),
        Jz=m0 / 12.0 * (d**2 + w**2),
        l=l,
        r=rng.uniform(0.02, 0.4),
        b=b,
        g=rng.uniform(1.6, 24.8),
    )


@pytest.fixture(scope="session")
def random_robot() -> Callable[[np.random.Generator], RobotParams]:
    """``random_robot(rng) -> RobotParams``: the one distribution of random robots of the
    suite (see :func:`_random_robot`); seed ``rng`` in the test for reproducible cases."""
    return _random_robot


@pytest.fixture(scope="session")
def _pipeline_results() -> dict:
    """Results of :func:`~balbot_cli.pipeline.run_pipeline` by (config, its options but progress and tick)."""
    return {}


@pytest.fixture(scope="module")
def memo_pipeline(_pipeline_results):
    """Run the pipeline once per config for the whole session (``usefixtures``).

    For tests of the layers above the pipeline (the gate, the CLI, the report), which run
    ``balbot check``/``report`` on the same configs again and again. The pipeline is
    deterministic and tested on its own; a memoised result is the same object the first
    run returned. Progress callbacks are not replayed for a memoised run.
    """
    from balbot_cli import pipeline
    from balbot_cli.gate import baseline, verdict

    real = pipeline.run_pipeline

    def run_pipeline(config, **options):
        key = (config, tuple(sorted((k, v) for k, v in options.items() if k not in ("progress", "tick"))))
        if key not in _pipeline_results:
            _pipeline_results[key] = real(config, **options)
        return _pipeline_results[key]

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(pipeline, "run_pipeline", run_pipeline)
        mp.setattr(baseline, "run_pipeline", run_pipeline)
        mp.setattr(verdict, "run_pipeline", run_pipeline)
        yield

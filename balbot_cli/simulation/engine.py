"""Which engine integrates a continuous-loop run: scipy's ``solve_ivp`` or the compiled kernel.

``engine = "auto"`` takes the compiled kernel only where it is faster *including its
start-up*, and never when it would have to compile (~20 s the first time):

* the kernel is already loaded in this process (``balbot robust``, ``balbot tune``, a
  batch run, a notebook, the benchmarks): every further run costs milliseconds instead
  of ~0.15 s;
* or numba's disk cache holds it (:func:`~.batch.kernel_cached`: read from numba's index
  files, nothing compiled) and the runs ahead simulate at least :data:`AUTO_MIN_SECONDS`
  seconds: loading it into a fresh process (importing numba, which imports
  ``scipy.linalg`` for its BLAS check, and the cached machine code) costs about what
  scipy needs for that much simulated time, so below it the scipy path finishes first
  (a single 20 s ``balbot simulate`` is ~0.3 s slower compiled, start-up included).

Otherwise scipy. A stiff ``method`` (Radau, LSODA) always stays on scipy: the kernel
is explicit Runge-Kutta.
"""

from __future__ import annotations

from .settings import COMPILED_METHODS, ENGINES

__all__ = ["AUTO_MIN_SECONDS", "choose_engine"]

AUTO_MIN_SECONDS = 120.0
"""Simulated time, s, from which ``auto`` loads a cached kernel into a fresh process.

Measured by ``benchmarks/bench_robust.py`` (item 5) on the 2-core machine: a fresh
``balbot simulate circle`` (20 s) takes ~0.3 s longer on the compiled engine than on
scipy (importing numba and loading the cached kernel, ~0.5 s, against scipy's import
of ``scipy.integrate`` and its 0.08 s run); scipy then costs ~2-4 ms per simulated
second of the default robot at the default tolerances, the kernel ~0.1-0.3 ms, so the
load pays for itself after ~100-160 simulated seconds. Stiffer robots or tighter
tolerances make scipy slower per second and the kernel pay off sooner.
"""


def choose_engine(choice: str, *, method: str, seconds: float) -> str:
    """The engine of a continuous-loop run: ``"scipy"`` or ``"compiled"``.

    Parameters
    ----------
    choice : {"auto", "scipy", "compiled"}
        What was asked for (``[simulation] engine`` or ``--engine``).
    method : str
        ``simulation.method``; the compiled engine stands in for :data:`COMPILED_METHODS` only.
    seconds : float
        Simulated time of the runs ahead on this engine, s (for ``auto``).
    """
    if choice not in ENGINES:
        raise ValueError(f"engine {choice!r}: expected one of {', '.join(ENGINES)}")
    if choice != "auto":
        return choice
    if method not in COMPILED_METHODS:
        return "scipy"
    from .batch import kernel_cached, kernel_loaded

    if kernel_loaded():
        return "compiled"
    if seconds >= AUTO_MIN_SECONDS and kernel_cached():
        return "compiled"
    return "scipy"

"""Which engine integrates a continuous-loop run: scipy's ``solve_ivp`` or the compiled kernel.

``engine = "auto"`` takes the compiled kernel only where it is faster *including its
start-up*, and never when it would have to compile (a first compilation takes far longer
than any single run):

* the kernel is already loaded in this process (``balbot robust``, ``balbot tune``, a
  batch run, a notebook, the benchmarks): every further run costs a fraction of what
  scipy's does;
* or numba's disk cache holds it (:func:`~.batch.kernel_cached`: read from numba's index
  files, nothing compiled) and the runs ahead simulate at least :data:`AUTO_MIN_SECONDS`
  seconds: loading it into a fresh process (importing numba, which imports
  ``scipy.linalg`` for its BLAS check, and the cached machine code) costs about what
  scipy needs for that much simulated time, so below it the scipy path finishes first
  (a single ``balbot simulate`` of the example's scenarios is slower compiled, start-up
  included).

Otherwise scipy. A stiff ``method`` (Radau, LSODA) always stays on scipy: the kernel
is explicit Runge-Kutta.
"""

from __future__ import annotations

from .settings import COMPILED_METHODS, ENGINES

__all__ = ["AUTO_MIN_SECONDS", "choose_engine"]

AUTO_MIN_SECONDS = 120.0
"""Simulated time, s, from which ``auto`` loads a cached kernel into a fresh process.

The break-even of a fresh process: loading the cached kernel (importing numba, the
machine code) costs a fixed time more than scipy's import of ``scipy.integrate``, and
per simulated second of the default robot at the default tolerances the kernel costs an
order of magnitude less than scipy, so the load pays for itself after the simulated time
where the two meet. Both costs, and the break-even this constant rounds, are measured by
part 5 of ``benchmarks/bench_robust.py`` (the figures are in its module docstring).
Stiffer robots or tighter tolerances make scipy slower per second and the kernel pay off
sooner.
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

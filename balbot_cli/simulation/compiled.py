"""One closed-loop run on the compiled kernel: the single run of :mod:`.continuous`, at batch speed.

The kernel of :mod:`balbot_cli.simulation.batch` (the same ``outer_core``,
``inner_core`` and ``dynamics_core`` compiled by numba, adaptive Dormand-Prince 5(4)
with scipy's ``RK45`` step control, the sgn(d_v) switch and the fall as located events)
run for one robot with its log switched on: the state at every sample of the output
grid (from the stepper's 4th-order dense output, as scipy's ``t_eval``), the controller
signals there (computed in the kernel by the functions :func:`~.continuous.log_signals`
calls) and the switch times. The result is a :class:`~balbot_cli.simulation.SimResult`
like :func:`~balbot_cli.simulation.simulate` gives, its metrics computed from the log by
the same :func:`~balbot_cli.simulation.compute_metrics`.

It differs from the scipy path in the integrator only: Dormand-Prince 5(4) at the
configured ``rtol``/``atol`` whatever ``method`` says (both are accurate to those
tolerances; tests hold the two engines to 1e-6 in every metric). Whether to use it is
the caller's choice (:func:`~balbot_cli.simulation.batch.kernel_cached` tells whether it
would compile first: once, then cached on disk).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..controller import ControlLaw
from ..errors import SimulationError
from ..model import heading
from .batch import ReferenceSpec, _kernel, batch_constants, kernel_args, outer_table
from .continuous import MAX_SWITCHES, unwrap_theta_ref
from .metrics import compute_metrics
from .plan import chatter_message, run_plan, stalled_message, step_message
from .result import SimResult
from .settings import SimulationSettings
from .tables import (
    I_SAMPLES,
    I_T_END,
    LOG_SIGNALS,
    LOG_STATE,
    LOG_T,
    M_FELL_AT,
    M_NFEV,
    M_STATUS,
    M_SWITCHES,
    STATUS_CHATTER,
    STATUS_STALLED,
    STATUS_STEP,
)

__all__ = ["simulate_compiled"]


def simulate_compiled(
    *,
    law: ControlLaw,
    reference: ReferenceSpec,
    x0: np.ndarray,
    duration: float,
    settings: SimulationSettings,
    name: str = "",
    progress: Callable[[float], None] | None = None,
) -> SimResult:
    """Simulate the closed loop from ``x0`` for ``duration`` seconds on the compiled kernel.

    Parameters
    ----------
    law : ControlLaw
        Controller and robot.
    reference : ReferenceSpec
        The reference trajectory by kind and numbers (the kernel evaluates it itself).
    x0 : numpy.ndarray, shape (8,)
        Initial state.
    duration : float
        End time, s.
    settings : SimulationSettings
        Tolerances, fall limit, output spacing (``method`` is not used).
    name : str
        Scenario name for the result.
    progress : callable or None
        Called with 1.0 when the run is done (it takes milliseconds).

    Raises
    ------
    SimulationError
        When sgn(d_v) chatters (:data:`~.continuous.MAX_SWITCHES` switches), the step
        size falls below round-off or the run uses up its budget of evaluations, as the
        scipy path raises them.
    """
    mc, ic = batch_constants([law])
    plan = run_plan(settings, duration)
    args = kernel_args(
        mc=mc,
        ic=ic,
        outer=outer_table(law.outer),
        reference=reference,
        x0=np.asarray(x0, dtype=float)[None, :],
        duration=duration,
        settings=settings,
        log=True,
    )
    table, _final, info, rows, sw_t = _kernel()(*args)
    ((row,), (got,), (log,), (sw,)) = table, info, rows, sw_t  # the one robot's rows
    status = int(row[M_STATUS])
    n_log, t_end = int(got[I_SAMPLES]), float(got[I_T_END])
    switches = int(row[M_SWITCHES])
    if status == STATUS_CHATTER:
        raise SimulationError(chatter_message(name, t_end, MAX_SWITCHES))
    if status == STATUS_STALLED:
        raise SimulationError(stalled_message(name, t_end, plan.budget))
    if status == STATUS_STEP:
        raise SimulationError(step_message(name, t_end, "the step size fell below round-off"))
    log = log[:n_log]
    t = log[:, LOG_T].copy()
    states = log[:, LOG_STATE:LOG_SIGNALS].copy()
    signals = log[:, LOG_SIGNALS:].copy()
    unwrap_theta_ref(signals, states, law.robot)
    theta = np.asarray(heading(states, law.robot), dtype=float)
    fell_at = None if np.isnan(row[M_FELL_AT]) else float(row[M_FELL_AT])
    metrics = compute_metrics(t, states, signals, fell_at=fell_at, switches=switches, dt=settings.output_dt)
    for arr in (t, states, signals, theta):
        arr.setflags(write=False)
    if progress is not None:
        progress(1.0)
    return SimResult(
        scenario=name,
        t=t,
        states=states,
        theta=theta,
        signals=signals,
        switch_times=tuple(float(v) for v in sw[:switches]),
        metrics=metrics,
        nfev=int(row[M_NFEV]),
        engine="compiled",
    )

"""Closed-loop simulation of the cascade controller on the nonlinear model (section 4).

The law is discontinuous where sgn(d_v) switches (eq. 23): each switch is located by a
``solve_ivp`` event and the integration restarts there with the new sign, so the
step-size control never has to cross the jump. A second, terminal event stops the run
when |alpha| reaches the fall limit.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Literal, cast

import numpy as np

from ..controller import SWITCH_HYSTERESIS, ControlLaw, initial_sign, inner_constants, inner_core, outer_core
from ..errors import SimulationError
from ..model import ALPHA, PHI1, PHI2, RobotParams, X, Y, dynamics_core, heading, model_constants
from ..reference import Reference
from .metrics import compute_metrics
from .plan import chatter_message, output_grid, run_plan, stalled_message, step_message
from .result import SimResult
from .settings import SimulationSettings
from .signals import SIGNAL_NAMES

__all__ = [
    "MAX_SWITCHES",
    "SWITCH_HYSTERESIS",
    "closed_loop_rhs",
    "log_signals",
    "output_grid",
    "simulate",
    "stalled_message",
    "unwrap_theta_ref",
]

_IvpMethod = Literal["RK23", "RK45", "DOP853", "Radau", "BDF", "LSODA"]  # what SimulationSettings.method names

MAX_SWITCHES = 10_000
"""Guard against a chattering sgn(d_v) (sliding along d_v = 0)."""

# SWITCH_HYSTERESIS (balbot_cli.controller.switching) is the one definition of the
# hysteresis of the sgn(d_v) rule, shared with the sampled controller and its C export.


def closed_loop_rhs(
    law: ControlLaw, reference: Reference, sgn_dv: float | None = None, seg: int = -1
) -> Callable[[float, np.ndarray], np.ndarray]:
    """Right-hand side ``f(t, state)`` of the closed loop (for solvers and linearisation).

    ``sgn_dv`` fixes sgn(d_v) of eq. (23) (``None``: evaluated, sgn(0) = +1); ``seg``
    the reference's piece to evaluate (:meth:`~balbot_cli.reference.Reference.spans`;
    -1: the piece containing t). This is the fast path: the same law as
    :func:`balbot_cli.controller.control_torques` on plain floats (a test checks that the
    two agree).
    """
    robot = law.robot
    o = law.outer
    a1, a2, a3, d0, a0 = o.a1, o.a2, o.a3, o.d0, o.a0
    rb = robot.r / robot.b
    raw = reference.raw
    ci = inner_constants(law)
    cm = model_constants(robot)

    def rhs(t: float, state: np.ndarray) -> np.ndarray:
        s = state.tolist()  # plain floats: math on them is several times faster
        x, y, phi1, phi2, alpha, w3, v, w5 = s
        r = raw(t, seg)
        out = outer_core(x, y, rb * (phi1 - phi2), v, w5, r, a1, a2, a3, d0, a0, sgn_dv)
        tau = inner_core(alpha, w3, v, w5, out[6], out[7], out[8], ci, r)
        return dynamics_core(s, tau[0], tau[1], cm)

    return rhs


class _Stalled(Exception):
    """The run used up its budget of right-hand-side evaluations (raised inside the solver)."""

    def __init__(self, t: float) -> None:
        self.t = t


class _Counted:
    """``rhs`` counting its evaluations against a budget shared by the run's spans, and
    reporting ``t / duration`` to ``progress`` whenever it grew by 1 %."""

    def __init__(self, budget: int, duration: float, progress: Callable[[float], None] | None) -> None:
        self.left = budget
        self.t = 0.0
        self.duration = duration
        self.progress = progress
        self.last = -1.0

    def wrap(self, rhs: Callable[[float, np.ndarray], np.ndarray]) -> Callable[[float, np.ndarray], np.ndarray]:
        def wrapped(t: float, state: np.ndarray) -> np.ndarray:
            self.left -= 1
            self.t = max(self.t, t)
            if self.left < 0:
                raise _Stalled(self.t)
            if self.progress is not None:
                fraction = min(t / self.duration, 1.0)
                if fraction - self.last >= 0.01:
                    self.last = fraction
                    self.progress(fraction)
            return rhs(t, state)

        return wrapped


def _dv(state: np.ndarray, ref_raw: tuple[float, ...], law: ControlLaw) -> float:
    p = law.robot
    th = p.r / p.b * (state[PHI1] - state[PHI2])
    dv: float = (ref_raw[0] - state[X]) * math.cos(th) + (ref_raw[1] - state[Y]) * math.sin(th)
    return dv


def simulate(
    *,
    law: ControlLaw,
    reference: Reference,
    x0: np.ndarray,
    duration: float,
    settings: SimulationSettings,
    name: str = "",
    progress: Callable[[float], None] | None = None,
) -> SimResult:
    """Simulate the closed loop from ``x0`` for ``duration`` seconds.

    Parameters
    ----------
    law : ControlLaw
        Controller and robot.
    reference : callable
        ``t -> RefSample``.
    x0 : numpy.ndarray, shape (8,)
        Initial state.
    duration : float
        End time, s.
    settings : SimulationSettings
        Tolerances, method, fall limit, output spacing.
    name : str
        Scenario name for the result.
    progress : callable or None
        Called with the fraction of ``duration`` simulated (0..1), at most every 1 %.

    Raises
    ------
    SimulationError
        When the solver fails (not when the robot falls: that is a result).
    """
    from scipy.integrate import solve_ivp

    plan = run_plan(settings, duration)
    fall, t_grid = plan.fall, plan.grid

    def fell_event(t: float, s: np.ndarray) -> float:
        margin: float = fall - abs(s[ALPHA])
        return margin

    fell_event.terminal = True  # type: ignore[attr-defined]  # solve_ivp reads event attributes
    fell_event.direction = -1.0  # type: ignore[attr-defined]  # only on the way out of the upright band

    x = np.asarray(x0, dtype=float).copy()
    sgn = initial_sign(_dv(x, reference.raw(0.0), law))
    ts: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    sgns: list[np.ndarray] = []
    switch_times: list[float] = []
    fell_at = None
    budget = plan.budget
    counter = _Counted(budget, duration, progress)
    logged = -math.inf  # the last logged time
    if abs(x[ALPHA]) >= fall:  # starts beyond the fall limit: fallen at t = 0
        ts, ys, sgns, fell_at = [np.array([0.0])], [x[None, :]], [np.array([sgn])], 0.0
    # the reference's pieces (waypoint knots, where its jerk steps): the integration
    # restarts at each, evaluating the piece it integrates, so no step straddles a step
    spans = reference.spans(0.0, duration)
    span = 0
    t0 = 0.0
    while fell_at is None:
        if len(switch_times) >= MAX_SWITCHES:
            raise SimulationError(chatter_message(name, t0, MAX_SWITCHES))
        while span < len(spans) - 1 and spans[span][1] <= t0:
            span += 1
        t_end, seg = spans[span][1], spans[span][2]
        rhs = counter.wrap(closed_loop_rhs(law, reference, sgn, seg))
        # leave the +1 side (d_v >= 0) downwards, the -1 side upwards; the hysteresis of
        # SWITCH_HYSTERESIS keeps a robot that sits exactly on d_v = 0 (a reference at
        # rest) from re-triggering at every step
        offset = SWITCH_HYSTERESIS if sgn > 0 else -SWITCH_HYSTERESIS

        def switch_event(t: float, s: np.ndarray, _offset: float = offset, _seg: int = seg) -> float:
            return _dv(s, reference.raw(t, _seg), law) + _offset

        switch_event.terminal = True  # type: ignore[attr-defined]
        switch_event.direction = -1.0 if sgn > 0 else 1.0  # type: ignore[attr-defined]
        t_eval = t_grid[(t_grid >= t0) & (t_grid <= t_end) & (t_grid > logged)]
        end_logged = bool(len(t_eval)) and t_eval[-1] == t_end
        if not end_logged:  # the state at the span's end starts the next span
            t_eval = np.append(t_eval, t_end)
        try:
            sol = solve_ivp(
                rhs,
                (t0, t_end),
                x,
                method=cast(_IvpMethod, settings.method),
                rtol=plan.rtol,
                atol=plan.atol,
                t_eval=t_eval,
                events=[fell_event, switch_event],
            )
        except _Stalled as exc:
            raise SimulationError(stalled_message(name, exc.t, budget)) from None
        assert sol.t_events is not None and sol.y_events is not None  # events were given
        if sol.status == -1:
            raise SimulationError(step_message(name, float(sol.t[-1]), sol.message))
        t_sol = np.asarray(sol.t, dtype=float)
        y_sol = sol.y.T if len(t_sol) else np.empty((0, 8))
        if sol.status == 0:
            x = y_sol[-1].copy()
            if not end_logged:
                t_sol, y_sol = t_sol[:-1], y_sol[:-1]
        ts.append(t_sol)
        ys.append(y_sol)
        sgns.append(np.full(len(t_sol), sgn))
        if len(t_sol):
            logged = float(t_sol[-1])
        if sol.status == 0:
            t0 = t_end
            if t_end >= duration:
                break
            continue
        if len(sol.t_events[0]):  # fell
            fell_at = float(sol.t_events[0][0])
            if fell_at > logged:
                ts.append(np.array([fell_at]))
                ys.append(sol.y_events[0][:1])
                sgns.append(np.array([sgn]))
            break
        t0 = float(sol.t_events[1][0])
        x = sol.y_events[1][0].copy()
        switch_times.append(t0)
        sgn = -sgn
        if t0 >= duration:
            break
    nfev = budget - counter.left
    t = np.concatenate(ts)
    states = np.concatenate(ys)
    sg = np.concatenate(sgns)
    signals = log_signals(t, states, sg, law, reference)
    theta = np.asarray(heading(states, law.robot), dtype=float)
    metrics = compute_metrics(t, states, signals, fell_at=fell_at, switches=len(switch_times), dt=settings.output_dt)
    for arr in (t, states, signals, theta):
        arr.setflags(write=False)
    return SimResult(
        scenario=name,
        t=t,
        states=states,
        theta=theta,
        signals=signals,
        switch_times=tuple(switch_times),
        metrics=metrics,
        nfev=nfev,
    )


def log_signals(
    t: np.ndarray, states: np.ndarray, sgn: np.ndarray, law: ControlLaw, reference: Reference
) -> np.ndarray:
    """The controller signals of :data:`SIGNAL_NAMES` at each logged sample.

    ``sgn`` is the sgn(d_v) in force at each sample (the segment's sign); the
    reference heading is unwrapped onto the robot's branch at t = 0.
    """
    out = np.empty((len(t), len(SIGNAL_NAMES)))
    o = law.outer
    rb = law.robot.r / law.robot.b
    ci = inner_constants(law)
    for i, (ti, si) in enumerate(zip(t.tolist(), states.tolist(), strict=True)):
        r = reference.raw(ti)
        x, y, phi1, phi2, alpha, w3, v, w5 = si
        d, d_v, d_n, e1, e2, e3, v_d, thd_d, thdd_d = outer_core(
            x, y, rb * (phi1 - phi2), v, w5, r, o.a1, o.a2, o.a3, o.d0, o.a0, float(sgn[i])
        )
        tau1, tau2, raw1, raw2, *_, sat = inner_core(alpha, w3, v, w5, v_d, thd_d, thdd_d, ci, r)
        out[i] = (r[0], r[1], r[5], r[4], r[6], v_d, thd_d, tau1, tau2, d, d_v, d_n, e1, e2, e3, float(sat), raw1, raw2)
    unwrap_theta_ref(out, states, law.robot)
    return out


def unwrap_theta_ref(signals: np.ndarray, states: np.ndarray, robot: RobotParams) -> None:
    """Unwrap the ``theta_ref`` column of ``signals`` in place, onto the robot's branch at t = 0."""
    col = SIGNAL_NAMES.index("theta_ref")
    if len(signals):
        unwrapped = np.unwrap(signals[:, col])
        theta0 = float(heading(states[0], robot))
        unwrapped += 2 * math.pi * round((theta0 - unwrapped[0]) / (2 * math.pi))
        signals[:, col] = unwrapped

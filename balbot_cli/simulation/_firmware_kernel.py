"""The compiled kernel of :mod:`balbot_cli.simulation.firmware_batch` (imports numba; loaded lazily).

The firmware-faithful loop of :func:`~balbot_cli.simulation.simulate_firmware` for many
robots, with the functions that loop calls compiled as they are: the sampled controller
(``sampled_core``: its fault policy, then ``sampled_law``, with the identification
excitation of ``[firmware.excitation]``; its state the flat tuple of
``sampled.STATE_FIELDS``), the sensors (``measure_core`` and ``drop_core``, with the
generators' draws passed in), the motor limit (``motor_torque``), the plant
(``dynamics_core``) and the outer law for the logged tracking error. Between two instants
(a controller sample, a command reaching the motors, the end) the command is constant and
the plant is integrated by the stepper of :mod:`._stepper` (Dormand-Prince 5(4) at the
simulation tolerances, its first trial step the whole interval, as the single run's
DOP853), the fall located by bisection on its dense output
(:func:`._batch_kernel.locate_fall`). The metrics are those of ``compute_metrics`` on the
single run's logged signals: the true tracking error d, the torque applied (the command
in force through the motor limit), the one requested, and whether they differ. Every
table is sized and indexed by the names of :mod:`.tables`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from ..controller.sampled import _hold, initial_state, lfsr_shift, sampled_core, sampled_law
from ..controller.switching import initial_sign, switch_sign
from ..model import ALPHA, OMEGA3, OMEGA4, OMEGA5, PHI1, PHI2, X, Y
from ._batch_kernel import (
    NSIG,
    S_D,
    S_SATURATED,
    S_TAU1,
    S_TAU1_REQ,
    S_TAU2,
    S_TAU2_REQ,
    add_sample,
    compiled,
    dyn_nb,
    finish,
    inner_nb,
    locate_fall,
    new_acc,
    outer_nb,
    ref_raw,
    to_fixed_tuple,
)
from ._stepper import N_STAGES, advance, borrowed, dense, integrator, jit, kernel_jit
from .motor import motor_torque
from .sensors import _angle, drop_core, measure_core
from .tables import (
    C_TAU1,
    C_TAU1_REQ,
    C_TAU2,
    C_TAU2_REQ,
    CS_SGN,
    EX_LFSR0,
    MC_B2R,
    MC_INV_R,
    MC_RB,
    MO_KT,
    MO_PRESENT,
    MO_RESISTANCE,
    MO_VOLTAGE,
    N_COMMAND,
    N_EXCITATION,
    N_INNER,
    N_METRICS,
    N_MODEL,
    N_OUTER,
    N_SENSOR,
    N_STATES,
    STATUS_OK,
)

Arr = npt.NDArray[np.float64]
Consts = Any


law_nb = compiled(
    sampled_law,
    outer_core=outer_nb,
    inner_core=inner_nb,
    initial_sign=jit(initial_sign),
    switch_sign=jit(switch_sign),
)
sampled_nb = compiled(sampled_core, sampled_law=law_nb, _hold=jit(_hold), lfsr_shift=jit(lfsr_shift))
initial_nb = jit(initial_state)
measure_nb = compiled(measure_core, _angle=jit(_angle))
drop_nb = jit(drop_core)
motor_nb = jit(motor_torque)

INSTANT = 1e-9
"""Instants closer than this fraction of Ts are the same instant (firmware._EPS)."""


@jit
def applied(s: Arr, tau1: float, tau2: float, mct: Consts, motor: Arr) -> tuple[float, float]:
    """The torques the motors deliver for the command at state ``s`` (``motor[0] == 0``: no motor)."""
    if motor[MO_PRESENT] == 0.0:
        return tau1, tau2
    fwd = s[OMEGA4] * mct[MC_INV_R] - s[OMEGA3]
    half = mct[MC_B2R] * s[OMEGA5]
    kt, resistance, volts = motor[MO_KT], motor[MO_RESISTANCE], motor[MO_VOLTAGE]
    return motor_nb(tau1, fwd + half, kt, resistance, volts), motor_nb(tau2, fwd - half, kt, resistance, volts)


@jit
def keep(s: Arr, final: Arr) -> None:
    """``final[:] = s`` element by element (a slice assignment compiles numba's shape-mismatch
    error message, its string formatting included)."""
    for j in range(N_STATES):
        final[j] = s[j]


@jit
def plant(t: float, s: Arr, args: Any) -> Arr:
    """The plant's dy/dt under a held command, ``args = (tau1, tau2, mct, motor)``."""
    tau1, tau2, mct, motor = args
    t1, t2 = applied(s, tau1, tau2, mct, motor)
    return dyn_nb(to_fixed_tuple(s, N_STATES), t1, t2, mct)


first_stage, _initial_step, step = integrator(plant)


@jit
def logged(
    tk: float,
    ys: Arr,
    sgn: float,
    cmd: Arr,
    mct: Consts,
    motor: Arr,
    outer: Consts,
    kind: int,
    p: Arr,
    wx: Arr,
    wc: Arr,
    hg: Arr,
    hv: Arr,
    sig: Arr,
) -> None:
    """The signals the metrics read, at a logged sample (firmware._log): the true d (the
    outer law on the true state with the controller's sgn(d_v)), the torques applied and
    requested, and whether they differ."""
    r = ref_raw(kind, p, wx, wc, hg, hv, tk)
    a1, a2, a3, d0, a0 = outer
    d, _, _, _, _, _, _, _, _ = outer_nb(ys[X], ys[Y], mct[MC_RB] * (ys[PHI1] - ys[PHI2]), ys[OMEGA4], ys[OMEGA5], r,
                                         a1, a2, a3, d0, a0, sgn)  # fmt: skip
    t1, t2 = applied(ys, cmd[C_TAU1], cmd[C_TAU2], mct, motor)
    req1, req2 = cmd[C_TAU1_REQ], cmd[C_TAU2_REQ]
    sig[S_D] = d
    sig[S_TAU1] = t1
    sig[S_TAU2] = t2
    sig[S_TAU1_REQ] = req1
    sig[S_TAU2_REQ] = req2
    sig[S_SATURATED] = 1.0 if (t1 != req1 or t2 != req2) else 0.0


@jit
def run_firmware_one(
    mct: Consts,
    ict: Consts,
    outer: Consts,
    beta: float,
    kind: int,
    p: Arr,
    wx: Arr,
    wc: Arr,
    hg: Arr,
    hv: Arr,
    x0: Arr,
    tg: Arr,
    duration: float,
    ts: float,
    delay: float,
    sensing: int,
    sc: Consts,
    noise: Arr,
    drop: Arr,
    max_hold: float,
    exc: Consts,
    motor: Arr,
    rtol: float,
    atol: float,
    fall: float,
    max_nfev: int,
    settle_r: float,
    row: Arr,
    final: Arr,
) -> None:
    """One firmware-faithful run: its metric row (METRIC_COLUMNS) and last logged state.

    ``drop`` is the dropout table (DROP_COLUMNS, one row of zeros: none), ``max_hold`` the
    fault policy's bridge (samples), ``exc`` the excitation row (EXCITATION_FIELDS).

    Between two instants the plant is integrated by the stepper of :mod:`._stepper` (its
    first trial step the whole interval); after ``max_nfev`` evaluations the run stops
    with STATUS_STALLED (the budget the Python loop has, :func:`~.settings.evaluation_budget`
    with a restart per sample and per command)."""
    acc = new_acc()
    sig = np.zeros(NSIG)
    n_samples = math.floor(duration / ts + 1e-9) + 1
    eps = INSTANT * ts
    cmd = np.zeros((n_samples + 1, N_COMMAND))  # row 0: before the first command (zero); row k + 1: sample k's
    a1, a2, a3, d0, a0 = outer
    x = x0.copy()
    t = 0.0
    cs = initial_nb(max_hold, exc[EX_LFSR0])  # the controller's state (CONTROLLER_STATE_FIELDS)
    log_sgn = 1.0  # sgn(d_v) of the last sample (1 before any, or at a restart)
    odo = (x0[X], x0[Y], 0.0, 0.0, 0.0, np.bool_(False))  # a bool, not the literal False (one compile of measure)
    k = 0  # samples taken
    n_applied = 0  # commands in force so far
    gi = 0
    switches = 0
    nfev = 0
    status = STATUS_OK
    fell_at = np.nan
    K = np.empty((N_STAGES, N_STATES))
    y_new = np.empty(N_STATES)
    tmp = np.empty(N_STATES)
    ys = np.empty(N_STATES)
    if abs(x[ALPHA]) >= fall:  # fallen at t = 0: the one sample, no command yet
        logged(0.0, x, 1.0, cmd[k], mct, motor, outer, kind, p, wx, wc, hg, hv, sig)
        add_sample(acc, 0.0, x, sig, settle_r)
        keep(x, final)
        # the counters as int, not the literals they still are here (a literal argument
        # would compile finish once more)
        finish(acc, 0.0, int(switches), int(status), int(nfev), row)
        return
    while True:
        # -- the instant t: a sample, then every command due, then the grid samples at t
        if k < n_samples and k * ts <= t + eps:
            if sensing == 0:  # IdealSensors
                meas = (x[X], x[Y], mct[MC_RB] * (x[PHI1] - x[PHI2]), x[ALPHA], x[OMEGA3], x[OMEGA4], x[OMEGA5])
            else:
                meas, odo = measure_nb(x, noise[k], odo, sc)
                if drop.shape[0] > 1:
                    meas = drop_nb(meas, drop[k])
            ns, tau1, tau2, req1, req2, _, _ = sampled_nb(
                cs, meas, ref_raw(kind, p, wx, wc, hg, hv, k * ts), a1, a2, a3, d0, a0, ict, beta, max_hold, exc
            )  # fmt: skip
            if ns[CS_SGN] != cs[CS_SGN] and ns[CS_SGN] != 0.0 and cs[CS_SGN] != 0.0:  # a switch, not a (re)start
                switches += 1
            cs = ns
            log_sgn = cs[CS_SGN] if cs[CS_SGN] != 0.0 else 1.0
            c = cmd[k + 1]
            c[C_TAU1], c[C_TAU2], c[C_TAU1_REQ], c[C_TAU2_REQ] = tau1, tau2, req1, req2
            k += 1
        while n_applied < k and n_applied * ts + delay <= t + eps:
            n_applied += 1
        held = cmd[n_applied]
        while gi < tg.shape[0] and tg[gi] <= t + eps:
            logged(tg[gi], x, log_sgn, held, mct, motor, outer, kind, p, wx, wc, hg, hv, sig)
            add_sample(acc, tg[gi], x, sig, settle_r)
            keep(x, final)
            gi += 1
        if t >= duration - eps:
            break
        t_next = duration
        if k < n_samples:
            t_next = min(t_next, k * ts)
        if n_applied < k:
            t_next = min(t_next, n_applied * ts + delay)
        # -- the plant under the held command over (t, t_next]: grid samples before t_next - eps
        # by the dense output (the others at the next instant, with its sample and command)
        args = (held[C_TAU1], held[C_TAU2], mct, motor)
        first_stage(args, t, x, K)
        nfev += 1
        h = t_next - t
        while t < t_next:
            status, t_new, h, h_next, nfev = step(args, t, x, h, t_next, K, y_new, tmp, rtol, atol, nfev, max_nfev)
            if status != STATUS_OK:
                break
            te = t_new
            fell_now = abs(y_new[ALPHA]) >= fall
            hi = 1.0
            if fell_now:  # the crossing, by bisection on the dense output (it starts below)
                hi = locate_fall(fall, t, x, K, h, fall - abs(x[ALPHA]), ys)
                te = t + hi * h
            while gi < tg.shape[0] and tg[gi] <= te and (fell_now or tg[gi] < t_next - eps):
                if fell_now and tg[gi] >= te:
                    break
                if tg[gi] == t_new:
                    for j in range(N_STATES):
                        ys[j] = y_new[j]
                else:
                    dense(x, K, h, (tg[gi] - t) / h, ys)
                logged(tg[gi], ys, log_sgn, held, mct, motor, outer, kind, p, wx, wc, hg, hv, sig)
                add_sample(acc, tg[gi], ys, sig, settle_r)
                keep(ys, final)
                gi += 1
            if fell_now:
                dense(x, K, h, hi, ys)
                fell_at = te
                logged(te, ys, log_sgn, held, mct, motor, outer, kind, p, wx, wc, hg, hv, sig)
                add_sample(acc, te, ys, sig, settle_r)
                keep(ys, final)
                break
            advance(x, y_new, K)
            t = t_new
            h = h_next
        if status != STATUS_OK or not math.isnan(fell_at):
            break
        t = t_next
    finish(acc, fell_at, switches, status, nfev, row)


def make_firmware_kernel(digest: str) -> Any:
    """The firmware batch kernel, a closure over ``digest`` (see :func:`._batch_kernel.make_kernel`).

    Its tables are those of :mod:`.tables`: ``mc`` (N_MODEL columns), ``ic`` (N_INNER),
    ``outer`` (N_OUTER), ``sens`` (N_SENSOR), ``noise`` (N_NOISE), ``drop`` (N_DROP),
    ``excitation`` (N_EXCITATION), ``motor`` (N_MOTOR).
    One robot after the other, as the batch kernel (:func:`~.batch.run_rows` spreads them over threads).
    """

    @kernel_jit
    def firmware_kernel(
        mc: Arr,
        ic: Arr,
        outer: Arr,
        beta: float,
        kind: int,
        p: Arr,
        wx: Arr,
        wc: Arr,
        hg: Arr,
        hv: Arr,
        x0: Arr,
        tg: Arr,
        duration: float,
        ts: float,
        delay: float,
        sensing: int,
        sens: Arr,
        noise: Arr,
        drop: Arr,
        max_hold: float,
        excitation: Arr,
        motor: Arr,
        rtol: float,
        atol: float,
        fall: float,
        max_nfev: int,
        settle_r: float,
    ) -> tuple[Arr, Arr]:
        _ = len(digest)  # the sources' digest is part of the cache key
        n = mc.shape[0]
        table = np.empty((n, N_METRICS))
        final = np.empty((n, N_STATES))
        og = to_fixed_tuple(outer, N_OUTER)
        exc = to_fixed_tuple(excitation, N_EXCITATION)
        # the arrays passed on as views not reference-counted (see the batch kernel)
        bp, bwx, bwc, bhg, bhv, btg = borrowed(p), borrowed(wx), borrowed(wc), borrowed(hg), borrowed(hv), borrowed(tg)
        bnoise, bdrop, bmotor = borrowed(noise), borrowed(drop), borrowed(motor)
        for i in range(n):
            mct = to_fixed_tuple(mc[i], N_MODEL)
            ict = to_fixed_tuple(ic[i], N_INNER)
            sc = to_fixed_tuple(sens[i], N_SENSOR)  # SensorConstants of robot i (yaw_gyro as 0/1)
            run_firmware_one(mct, ict, og, beta, kind, bp, bwx, bwc, bhg, bhv, borrowed(x0[i]), btg, duration, ts,
                             delay, sensing, sc, bnoise, bdrop, max_hold, exc, bmotor, rtol, atol, fall, max_nfev,
                             settle_r, borrowed(table[i]), borrowed(final[i]))  # fmt: skip
        return table, final

    return firmware_kernel

"""The compiled kernel of :mod:`balbot_cli.simulation.firmware_batch` (imports numba; loaded lazily).

The firmware-faithful loop of :func:`~balbot_cli.simulation.simulate_firmware` for many
robots, with the functions that loop calls compiled as they are: the sampled controller
(``sampled_core``: its fault policy, then ``sampled_law``), the sensors (``measure_core``
and ``drop_core``, with the generators' draws passed in),
the motor limit (``motor_torque``), the plant (``dynamics_core``) and the outer law for
the logged tracking error. Between two instants (a controller sample, a command
reaching the motors, the end) the command is constant and the plant is integrated by
the stepper of :mod:`._batch_kernel` (Dormand-Prince 5(4) at the simulation tolerances,
its first trial step the whole interval, as the single run's DOP853), the fall located
by bisection on its dense output. The metrics are those of ``compute_metrics`` on the
single run's logged signals: the true tracking error d, the torque applied (the command
in force through the motor limit), the one requested, and whether they differ.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
import numpy.typing as npt

from ..controller.sampled import _hold, initial_state, lfsr_shift, sampled_core, sampled_law
from ..controller.switching import initial_sign, switch_sign
from ..model import ALPHA, OMEGA3, OMEGA4, OMEGA5
from ._batch_kernel import (
    MAX_FACTOR,
    MIN_FACTOR,
    NSIG,
    S_D,
    S_SATURATED,
    S_TAU1,
    S_TAU1_REQ,
    S_TAU2,
    S_TAU2_REQ,
    SAFETY,
    a21,
    a31,
    a32,
    a41,
    a42,
    a43,
    a51,
    a52,
    a53,
    a54,
    a61,
    a62,
    a63,
    a64,
    a65,
    add_sample,
    b1,
    b3,
    b4,
    b5,
    b6,
    compiled,
    dense,
    dyn_nb,
    err_norm,
    finish,
    inner_nb,
    jit,
    new_acc,
    outer_nb,
    ref_raw,
)
from .motor import motor_torque
from .sensors import _angle, drop_core, measure_core

Arr = npt.NDArray[np.float64]
Consts = Any


law_nb = compiled(
    sampled_law,
    outer_core=outer_nb,
    inner_core=inner_nb,
    initial_sign=numba.njit(initial_sign, nogil=True),
    switch_sign=numba.njit(switch_sign, nogil=True),
)
sampled_nb = compiled(
    sampled_core, sampled_law=law_nb, _hold=numba.njit(_hold, nogil=True), lfsr_shift=numba.njit(lfsr_shift, nogil=True)
)
initial_nb = numba.njit(initial_state, nogil=True)
measure_nb = compiled(measure_core, _angle=numba.njit(_angle, nogil=True))
drop_nb = numba.njit(drop_core, nogil=True)
motor_nb = numba.njit(motor_torque, nogil=True)

INSTANT = 1e-9
"""Instants closer than this fraction of Ts are the same instant (firmware._EPS)."""


@jit
def applied(s: Arr, tau1: float, tau2: float, mct: Consts, motor: Arr) -> tuple[float, float]:
    """The torques the motors deliver for the command at state ``s`` (``motor[0] == 0``: no motor)."""
    if motor[0] == 0.0:
        return tau1, tau2
    fwd = s[OMEGA4] * mct[1] - s[OMEGA3]  # ModelConstants.inv_r
    half = mct[2] * s[OMEGA5]  # ModelConstants.b2r
    return (
        motor_nb(tau1, fwd + half, motor[1], motor[2], motor[3]),
        motor_nb(tau2, fwd - half, motor[1], motor[2], motor[3]),
    )


@jit
def plant(s: Arr, tau1: float, tau2: float, mct: Consts, motor: Arr) -> Arr:
    t1, t2 = applied(s, tau1, tau2, mct, motor)
    return dyn_nb((s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7]), t1, t2, mct)


@jit
def logged(
    tk: float,
    ys: Arr,
    sgn: float,
    cmd: Arr,
    mct: Consts,
    motor: Arr,
    outer: Arr,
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
    o = outer_nb(ys[0], ys[1], mct[0] * (ys[2] - ys[3]), ys[6], ys[7], r, outer[0], outer[1], outer[2], outer[3],
                 outer[4], sgn)  # fmt: skip
    t1, t2 = applied(ys, cmd[0], cmd[1], mct, motor)
    sig[S_D] = o[0]
    sig[S_TAU1] = t1
    sig[S_TAU2] = t2
    sig[S_TAU1_REQ] = cmd[2]
    sig[S_TAU2_REQ] = cmd[3]
    sig[S_SATURATED] = 1.0 if (t1 != cmd[2] or t2 != cmd[3]) else 0.0


@jit
def run_firmware_one(
    mct: Consts,
    ict: Consts,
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
    sc: Consts,
    noise: Arr,
    drop: Arr,
    max_hold: float,
    exc: Consts,
    motor: Arr,
    rtol: float,
    atol: float,
    fall: float,
    settle_r: float,
    row: Arr,
    final: Arr,
) -> None:
    """One firmware-faithful run: its metric row (METRIC_COLUMNS) and last logged state."""
    acc = new_acc()
    sig = np.zeros(NSIG)
    n_samples = math.floor(duration / ts + 1e-9) + 1
    eps = INSTANT * ts
    cmd = np.zeros((n_samples + 1, 4))  # row 0: before the first command (zero); row k + 1: sample k's
    a1, a2, a3, d0, a0 = outer[0], outer[1], outer[2], outer[3], outer[4]
    x = x0.copy()
    t = 0.0
    cs = initial_nb(max_hold, exc[4])  # the controller's state (sampled.STATE_FIELDS)
    log_sgn = 1.0  # sgn(d_v) of the last sample (1 before any, or at a restart)
    odo = (x0[0], x0[1], 0.0, 0.0, 0.0, False)
    k = 0  # samples taken
    n_applied = 0  # commands in force so far
    gi = 0
    switches = 0
    nfev = 0
    status = 0
    fell_at = np.nan
    K = np.empty((7, 8))
    y_new = np.empty(8)
    tmp = np.empty(8)
    ys = np.empty(8)
    if abs(x[ALPHA]) >= fall:  # fallen at t = 0: the one sample, no command yet
        logged(0.0, x, 1.0, cmd[0], mct, motor, outer, kind, p, wx, wc, hg, hv, sig)
        add_sample(acc, 0.0, x, sig, settle_r)
        final[:] = x
        finish(acc, 0.0, 0, 0, 0, row)
        return
    while True:
        # -- the instant t: a sample, then every command due, then the grid samples at t
        if k < n_samples and k * ts <= t + eps:
            if sensing == 0:  # IdealSensors
                meas = (x[0], x[1], mct[0] * (x[2] - x[3]), x[4], x[5], x[6], x[7])
            else:
                meas, odo = measure_nb(x, noise[k], odo, sc)
                if drop.shape[0] > 1:
                    meas = drop_nb(meas, drop[k])
            new = sampled_nb(cs, meas, ref_raw(kind, p, wx, wc, hg, hv, k * ts), a1, a2, a3, d0, a0, ict, beta,
                             max_hold, exc)  # fmt: skip
            ns = new[0]
            if ns[0] != cs[0] and ns[0] != 0.0 and cs[0] != 0.0:  # a switch, not a (re)start
                switches += 1
            cs = ns
            log_sgn = cs[0] if cs[0] != 0.0 else 1.0
            cmd[k + 1, 0], cmd[k + 1, 1], cmd[k + 1, 2], cmd[k + 1, 3] = new[1], new[2], new[3], new[4]
            k += 1
        while n_applied < k and n_applied * ts + delay <= t + eps:
            n_applied += 1
        held = cmd[n_applied]
        while gi < tg.shape[0] and tg[gi] <= t + eps:
            logged(tg[gi], x, log_sgn, held, mct, motor, outer, kind, p, wx, wc, hg, hv, sig)
            add_sample(acc, tg[gi], x, sig, settle_r)
            final[:] = x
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
        tau1, tau2 = held[0], held[1]
        K[0] = plant(x, tau1, tau2, mct, motor)
        nfev += 1
        h = t_next - t
        while t < t_next:
            while True:
                min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
                if h < min_step:
                    status = 2
                    break
                t_new = t + h
                if t_new > t_next:
                    t_new = t_next
                h = t_new - t
                for j in range(8):
                    tmp[j] = x[j] + h * a21 * K[0, j]
                K[1] = plant(tmp, tau1, tau2, mct, motor)
                for j in range(8):
                    tmp[j] = x[j] + h * (a31 * K[0, j] + a32 * K[1, j])
                K[2] = plant(tmp, tau1, tau2, mct, motor)
                for j in range(8):
                    tmp[j] = x[j] + h * (a41 * K[0, j] + a42 * K[1, j] + a43 * K[2, j])
                K[3] = plant(tmp, tau1, tau2, mct, motor)
                for j in range(8):
                    tmp[j] = x[j] + h * (a51 * K[0, j] + a52 * K[1, j] + a53 * K[2, j] + a54 * K[3, j])
                K[4] = plant(tmp, tau1, tau2, mct, motor)
                for j in range(8):
                    tmp[j] = x[j] + h * (a61 * K[0, j] + a62 * K[1, j] + a63 * K[2, j] + a64 * K[3, j] + a65 * K[4, j])
                K[5] = plant(tmp, tau1, tau2, mct, motor)
                for j in range(8):
                    y_new[j] = x[j] + h * (b1 * K[0, j] + b3 * K[2, j] + b4 * K[3, j] + b5 * K[4, j] + b6 * K[5, j])
                K[6] = plant(y_new, tau1, tau2, mct, motor)
                nfev += 6
                en = err_norm(x, y_new, K, h, rtol, atol)
                if en < 1.0:
                    factor = MAX_FACTOR if en == 0.0 else min(MAX_FACTOR, SAFETY * en ** (-0.2))
                    h_next = h * factor
                    break
                h = h * max(MIN_FACTOR, SAFETY * en ** (-0.2))
            if status != 0:
                break
            te = t_new
            fell_now = abs(y_new[ALPHA]) >= fall
            if fell_now:  # the crossing, by bisection on the dense output (it starts below)
                lo, hi = 0.0, 1.0
                for _ in range(200):
                    mid = 0.5 * (lo + hi)
                    if mid <= lo or mid >= hi:
                        break
                    dense(x, K, h, mid, ys)
                    if abs(ys[ALPHA]) < fall:
                        lo = mid
                    else:
                        hi = mid
                    if (hi - lo) * h <= 4.0 * 2.220446049250313e-16 * max(1.0, abs(t)):
                        break
                te = t + hi * h
            while gi < tg.shape[0] and tg[gi] <= te and (fell_now or tg[gi] < t_next - eps):
                if fell_now and tg[gi] >= te:
                    break
                if tg[gi] == t_new:
                    for j in range(8):
                        ys[j] = y_new[j]
                else:
                    dense(x, K, h, (tg[gi] - t) / h, ys)
                logged(tg[gi], ys, log_sgn, held, mct, motor, outer, kind, p, wx, wc, hg, hv, sig)
                add_sample(acc, tg[gi], ys, sig, settle_r)
                final[:] = ys
                gi += 1
            if fell_now:
                dense(x, K, h, hi, ys)
                fell_at = te
                logged(te, ys, log_sgn, held, mct, motor, outer, kind, p, wx, wc, hg, hv, sig)
                add_sample(acc, te, ys, sig, settle_r)
                final[:] = ys
                break
            for j in range(8):
                x[j] = y_new[j]
                K[0, j] = K[6, j]
            t = t_new
            h = h_next
        if status != 0 or not math.isnan(fell_at):
            break
        t = t_next
    finish(acc, fell_at, switches, status, nfev, row)


def make_firmware_kernel(digest: str) -> Any:
    """The firmware batch kernel, a closure over ``digest`` (see :func:`._batch_kernel.make_kernel`)."""

    @numba.njit(cache=True, nogil=True, parallel=True)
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
        settle_r: float,
    ) -> tuple[Arr, Arr]:
        _ = len(digest)  # the sources' digest is part of the cache key
        n = mc.shape[0]
        table = np.empty((n, 13))
        final = np.empty((n, 8))
        exc = (excitation[0], excitation[1], excitation[2], excitation[3], excitation[4])
        for i in numba.prange(n):
            m_ = mc[i]
            mct = (m_[0], m_[1], m_[2], m_[3], m_[4], m_[5], m_[6], m_[7], m_[8], m_[9], m_[10])
            c = ic[i]
            ict = (c[0], c[1] != 0.0, c[2], c[3], c[4], c[5], c[6], c[7], c[8], c[9], c[10], c[11],
                   c[12], c[13], c[14], c[15], c[16])  # fmt: skip
            s = sens[i]  # SensorConstants of robot i (yaw_gyro as 0/1)
            sc = (s[0], s[1], s[2], s[3], s[4] != 0.0, s[5], s[6], s[7], s[8], s[9], s[10], s[11], s[12], s[13])
            run_firmware_one(mct, ict, outer, beta, kind, p, wx, wc, hg, hv, x0[i], tg, duration, ts, delay,
                             sensing, sc, noise, drop, max_hold, exc, motor, rtol, atol, fall, settle_r,
                             table[i], final[i])  # fmt: skip
        return table, final

    return firmware_kernel

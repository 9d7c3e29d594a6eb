"""The compiled kernel of :mod:`balbot_cli.simulation.batch` (imports numba; loaded lazily).

Everything here is compiled by numba in nopython mode and cached on disk. The closed
loop is the single run's: ``outer_core``, ``inner_core``, ``dynamics_core`` and the
reference's ``_heading_terms`` are compiled as they are. The stepper is Dormand-Prince
5(4) with the tableau, error norm (RMS over the 8 states of ``err / (atol + rtol
max(|y|, |y_new|))``), step-size rule (safety 0.9, factors in [0.2, 10]) and initial
step of scipy's ``RK45``; events are located by bisection on its 4th-order dense output,
which also gives the state at the logged samples (the output grid).
"""

from __future__ import annotations

import math
import types
from typing import Any

import numpy as np
import numpy.typing as npt
from numba.np.unsafe.ndarray import to_fixed_tuple as _to_fixed_tuple

from ..controller.inner import inner_core
from ..controller.outer import outer_core
from ..model import ALPHA, OMEGA4, PHI1, PHI2, X, Y
from ..model.dynamics import dynamics_core
from ..reference.base import _heading_terms, _speed_rates
from ..reference.shapes import circle_kin, figure8_kin, line_kin
from ..reference.specs import CircleSpec, Figure8Spec, LineSpec, WaypointsSpec
from ..reference.waypoints import (
    _horner,
    _zero_factor,
    stop_heading,
    waypoint_interval,
    waypoint_packed_raw,
    waypoint_raw,
)
from ._stepper import N_STAGES, advance, borrowed, integrator, kernel_jit, locator
from ._stepper import dense as dense
from ._stepper import inline as inline
from ._stepper import jit as jit
from .tables import (
    I_SAMPLES,
    I_T_END,
    LOG_COLUMNS,
    LOG_SIGNALS,
    LOG_STATE,
    LOG_T,
    M_FELL_AT,
    M_NFEV,
    M_STATUS,
    M_SWITCHES,
    MC_RB,
    N_INFO,
    N_INNER,
    N_METRICS,
    N_MODEL,
    N_OUTER,
    N_SIGNALS,
    N_STATES,
    R_THETA,
    R_THETA_DOT,
    R_V,
    R_X,
    R_Y,
    STATUS_CHATTER,
    STATUS_OK,
    metric,
    signal,
)

Arr = npt.NDArray[np.float64]
Consts = Any  # ModelConstants / InnerConstants as plain tuples
Ref8 = tuple[float, float, float, float, float, float, float, float]
Ref10 = tuple[float, float, float, float, float, float, float, float, float, float]

to_fixed_tuple: Any = _to_fixed_tuple
"""``to_fixed_tuple(row, n)``: a table's row as the tuple of its n fields (n a compile-time constant)."""
ANY_PIECE: Any = np.int64(-1)
"""``seg`` of the reference's piece containing t (a numpy integer, not the literal -1: numba
compiles a function called with a literal argument once more for that literal)."""


def compiled(func: Any, **callees: Any) -> Any:
    """``func`` compiled by numba as it is (its own code object), the plain-Python functions it
    calls by global name replaced by their compiled versions."""
    scope = {**func.__globals__, **callees}
    return jit(types.FunctionType(func.__code__, scope, func.__name__, func.__defaults__, func.__closure__))


outer_nb = jit(outer_core)
inner_nb = jit(inner_core)
dyn_nb = jit(dynamics_core)
heading_nb = jit(_heading_terms)
rates_nb = jit(_speed_rates)
# the closed forms of reference.shapes and the waypoint reference's one formula
# (reference.waypoints), compiled as they are; their helpers are plain Python functions
# numba compiles where they are called
circle_nb = jit(circle_kin)
line_nb = jit(line_kin)
figure8_nb = jit(figure8_kin)
CIRCLE, LINE, FIGURE8, WAYPOINTS = (spec.code for spec in (CircleSpec, LineSpec, Figure8Spec, WaypointsSpec))
interval_nb = jit(waypoint_interval)
wp_raw_nb = compiled(
    waypoint_packed_raw,
    waypoint_raw=compiled(
        waypoint_raw,
        _horner=jit(_horner),
        _zero_factor=jit(_zero_factor),
        stop_heading=jit(stop_heading),
        waypoint_interval=interval_nb,
    ),
)

# the columns of SIGNAL_NAMES the kernel writes (module globals: numba freezes them into the compiled code)
S_X_REF = signal("x_ref")
S_Y_REF = signal("y_ref")
S_THETA_REF = signal("theta_ref")
S_V_REF = signal("v_ref")
S_THETA_DOT_REF = signal("theta_dot_ref")
S_V_D = signal("v_d")
S_THETA_DOT_D = signal("theta_dot_d")
S_TAU1 = signal("tau1")
S_TAU2 = signal("tau2")
S_D = signal("d")
S_D_V = signal("d_v")
S_D_N = signal("d_n")
S_E1 = signal("e1")
S_E2 = signal("e2")
S_E3 = signal("e3")
S_SATURATED = signal("saturated")
S_TAU1_REQ = signal("tau1_requested")
S_TAU2_REQ = signal("tau2_requested")
NSIG = N_SIGNALS


@inline
def kin(kind: int, p: Arr, t: float) -> Ref8:
    """Position and its first three derivatives of a closed-form reference (reference.shapes)."""
    if kind == CIRCLE:
        return circle_nb(t, p)
    if kind == LINE:
        return line_nb(t, p)
    return figure8_nb(t, p)


@jit
def ref_seg(kind: int, p: Arr, wx: Arr, wc: Arr, hg: Arr, hv: Arr, t: float, seg: int) -> Ref10:
    """The reference's fields (REF_FIELDS) at t, of the piece ``seg`` (-1: the piece containing t)."""
    if kind == WAYPOINTS:  # waypoint_raw on the packed tables (WaypointPath.packed)
        w: Ref10 = wp_raw_nb(t, seg, p, wx, wc, hg, hv)
        return w
    px, py, vx, vy, ax, ay, jx, jy = kin(kind, p, t)
    speed, th, thd, thdd = heading_nb(vx, vy, ax, ay, jx, jy, 0.0)
    v_dot, v_ddot = rates_nb(vx, vy, ax, ay, jx, jy)
    return (px, py, vx, vy, speed, th, thd, thdd, v_dot, v_ddot)


@inline
def ref_raw(kind: int, p: Arr, wx: Arr, wc: Arr, hg: Arr, hv: Arr, t: float) -> Ref10:
    """The reference's fields (REF_FIELDS) at t (``Reference.raw(t)``)."""
    return ref_seg(kind, p, wx, wc, hg, hv, t, ANY_PIECE)


@inline
def next_knot(kind: int, wx: Arr, t: float) -> tuple[int, float]:
    """``(seg, t_knot)``: the reference's piece from t on and the time it ends (inf: never);
    the waypoint reference's pieces are its intervals, the other kinds are one piece."""
    if kind != WAYPOINTS:
        return ANY_PIECE, math.inf
    seg = interval_nb(t, wx)
    if seg + 1 >= wx.shape[0] - 1:
        return seg, math.inf
    return seg, wx[seg + 1]


@jit
def rhs(t: float, s: Arr, args: Any) -> Arr:
    """The closed loop's dy/dt (``closed_loop_rhs``), ``args = (loop, sgn, seg)`` with
    ``loop`` the run's constants (:func:`run_one`), sgn(d_v) and the reference's piece."""
    loop, sgn, seg = args
    mct, ict, og, kind, p, wx, wc, hg, hv = loop
    x, y, phi1, phi2, alpha, w3, v, w5 = s
    a1, a2, a3, d0, a0 = og
    r = ref_seg(kind, p, wx, wc, hg, hv, t, seg)
    _, _, _, _, _, _, v_d, thd_d, thdd_d = outer_nb(x, y, mct[MC_RB] * (phi1 - phi2), v, w5, r, a1, a2, a3, d0, a0,
                                                    sgn)  # fmt: skip
    tau1, tau2, _, _, _, _, _, _ = inner_nb(alpha, w3, v, w5, v_d, thd_d, thdd_d, ict, r)
    return dyn_nb((x, y, phi1, phi2, alpha, w3, v, w5), tau1, tau2, mct)


first_stage, initial_step, step = integrator(rhs)


@inline
def d_v(t: float, s: Arr, rb: float, kind: int, p: Arr, wx: Arr, wc: Arr, hg: Arr, hv: Arr, seg: int) -> float:
    r = ref_seg(kind, p, wx, wc, hg, hv, t, seg)
    th = rb * (s[PHI1] - s[PHI2])
    dv: float = (r[R_X] - s[X]) * math.cos(th) + (r[R_Y] - s[Y]) * math.sin(th)
    return dv


@inline
def switch_g(t: float, s: Arr, eargs: Any) -> float:
    """The sgn(d_v) switch event, ``d_v + offset`` (``eargs = (rb, kind, p, wx, wc, hg, hv, seg, offset)``)."""
    rb, kind, p, wx, wc, hg, hv, seg, offset = eargs
    g: float = d_v(t, s, rb, kind, p, wx, wc, hg, hv, seg) + offset
    return g


@inline
def fall_g(t: float, s: Arr, fall: float) -> float:
    """The fall event, ``fall - |alpha|``."""
    g: float = fall - abs(s[ALPHA])
    return g


locate_fall = locator(fall_g)
locate_switch = locator(switch_g)


@jit
def signal_row(t: float, s: Arr, loop: Any, sgn: float, out: Arr) -> None:
    """The controller signals of SIGNAL_NAMES at a logged sample, into ``out`` (as log_signals
    computes them; theta_ref is unwrapped afterwards, outside the kernel)."""
    mct, ict, og, kind, p, wx, wc, hg, hv = loop
    x, y, phi1, phi2, alpha, w3, v, w5 = s
    a1, a2, a3, d0, a0 = og
    r = ref_raw(kind, p, wx, wc, hg, hv, t)
    d, dv, dn, e1, e2, e3, v_d, thd_d, thdd_d = outer_nb(x, y, mct[MC_RB] * (phi1 - phi2), v, w5, r, a1, a2, a3, d0,
                                                         a0, sgn)  # fmt: skip
    tau1, tau2, raw1, raw2, _, _, _, sat = inner_nb(alpha, w3, v, w5, v_d, thd_d, thdd_d, ict, r)
    out[S_X_REF] = r[R_X]
    out[S_Y_REF] = r[R_Y]
    out[S_THETA_REF] = r[R_THETA]
    out[S_V_REF] = r[R_V]
    out[S_THETA_DOT_REF] = r[R_THETA_DOT]
    out[S_V_D] = v_d
    out[S_THETA_DOT_D] = thd_d
    out[S_TAU1] = tau1
    out[S_TAU2] = tau2
    out[S_D] = d
    out[S_D_V] = dv
    out[S_D_N] = dn
    out[S_E1] = e1
    out[S_E2] = e2
    out[S_E3] = e3
    out[S_SATURATED] = 1.0 if sat else 0.0
    out[S_TAU1_REQ] = raw1
    out[S_TAU2_REQ] = raw2


# the running metrics of one run (compute_metrics, accumulated sample by sample)
ACC_FIELDS = ("max_tilt", "trap", "peak", "peak_req", "min_v", "sat_time", "settle", "pending", "n", "t_first",
              "d_first", "t_prev", "d_prev", "sat_prev")  # fmt: skip
A_MAX_TILT, A_TRAP, A_PEAK, A_PEAK_REQ, A_MIN_V, A_SAT_TIME, A_SETTLE, A_PENDING = (
    ACC_FIELDS.index(f) for f in ("max_tilt", "trap", "peak", "peak_req", "min_v", "sat_time", "settle", "pending")
)
A_N, A_T_FIRST, A_D_FIRST, A_T_PREV, A_D_PREV, A_SAT_PREV = (
    ACC_FIELDS.index(f) for f in ("n", "t_first", "d_first", "t_prev", "d_prev", "sat_prev")
)
N_ACC = len(ACC_FIELDS)

# the metric table's columns (METRIC_COLUMNS)
M_MAX_TILT, M_RMS, M_FINAL, M_SETTLE, M_PEAK, M_MIN_V, M_SAT_TIME, M_FELL, M_PEAK_REQ = (
    metric(c) for c in ("max_tilt_deg", "rms_error", "final_error", "settling_time", "peak_torque", "min_v",
                        "saturated_time", "fell", "peak_torque_requested")
)  # fmt: skip


@jit
def new_acc() -> Arr:
    acc = np.zeros(N_ACC)
    acc[A_MIN_V] = np.inf
    return acc


@jit
def add_sample(acc: Arr, tk: float, ys: Arr, sig: Arr, settle_r: float) -> None:
    """One logged sample into the running metrics (the definitions of compute_metrics)."""
    d = sig[S_D]
    acc[A_MAX_TILT] = max(acc[A_MAX_TILT], abs(ys[ALPHA]))
    acc[A_PEAK] = max(acc[A_PEAK], abs(sig[S_TAU1]), abs(sig[S_TAU2]))
    acc[A_PEAK_REQ] = max(acc[A_PEAK_REQ], abs(sig[S_TAU1_REQ]), abs(sig[S_TAU2_REQ]))
    acc[A_MIN_V] = min(acc[A_MIN_V], ys[OMEGA4])
    if acc[A_N] == 0.0:
        acc[A_T_FIRST] = tk
        acc[A_D_FIRST] = d
    else:
        t_prev, d_prev = acc[A_T_PREV], acc[A_D_PREV]
        acc[A_TRAP] += (tk - t_prev) * (d * d + d_prev * d_prev) / 2.0
        if acc[A_SAT_PREV] != 0.0:
            acc[A_SAT_TIME] += tk - t_prev
    # settling: the sample after the last one outside SETTLE_RADIUS (0 if none is)
    if d >= settle_r:
        acc[A_PENDING] = 1.0
    elif acc[A_PENDING] != 0.0:
        acc[A_PENDING] = 0.0
        acc[A_SETTLE] = tk
    acc[A_T_PREV] = tk
    acc[A_D_PREV] = d
    acc[A_SAT_PREV] = sig[S_SATURATED]
    acc[A_N] += 1.0


@jit
def log_sample(acc: Arr, tk: float, ys: Arr, sig: Arr, log: Arr, final: Arr) -> None:
    """Keep the sample as the run's last state and, when the run is logged, in the log
    (a row ``t, state, signals`` of LOG_COLUMNS: one array, not three; three arrays live in
    the stepping loop cost it a quarter of its speed, though their writes never run there)."""
    k = int(acc[A_N]) - 1  # add_sample has counted it
    for j in range(N_STATES):
        final[j] = ys[j]
    if k < log.shape[0]:
        log[k, LOG_T] = tk
        for j in range(N_STATES):
            log[k, LOG_STATE + j] = ys[j]
        for j in range(NSIG):
            log[k, LOG_SIGNALS + j] = sig[j]


@jit
def finish(acc: Arr, fell_at: float, switches: int, status: int, nfev: int, row: Arr) -> None:
    """The metric row (METRIC_COLUMNS) from the running metrics."""
    fell = not math.isnan(fell_at)
    row[M_MAX_TILT] = math.degrees(acc[A_MAX_TILT])
    if acc[A_N] > 1 and acc[A_T_PREV] > acc[A_T_FIRST]:
        row[M_RMS] = math.sqrt(acc[A_TRAP] / (acc[A_T_PREV] - acc[A_T_FIRST]))
    else:
        row[M_RMS] = acc[A_D_FIRST]
    row[M_FINAL] = acc[A_D_PREV]
    row[M_SETTLE] = np.nan if (fell or acc[A_PENDING] != 0.0) else acc[A_SETTLE]
    row[M_PEAK] = acc[A_PEAK]
    row[M_MIN_V] = acc[A_MIN_V]
    row[M_SAT_TIME] = acc[A_SAT_TIME]
    row[M_FELL] = 1.0 if fell else 0.0
    row[M_FELL_AT] = fell_at
    row[M_SWITCHES] = switches
    row[M_STATUS] = status
    row[M_NFEV] = nfev
    row[M_PEAK_REQ] = acc[A_PEAK_REQ]


@jit
def run_one(
    mct: Consts,
    ict: Consts,
    og: Consts,
    kind: int,
    p: Arr,
    wx: Arr,
    wc: Arr,
    hg: Arr,
    hv: Arr,
    x0: Arr,
    tg: Arr,
    duration: float,
    rtol: float,
    atol: float,
    fall: float,
    hyst: float,
    max_sw: int,
    max_nfev: int,
    settle_r: float,
    row: Arr,
    final: Arr,
    info: Arr,
    log: Arr,
    sw_t: Arr,
) -> None:
    """One run: its metric row, last state and ``info`` (INFO_COLUMNS: samples logged, time
    reached); with a log of room for them (shape (m, LOG_COLUMNS)), the logged samples, and
    with ``sw_t`` of room, the switch times.

    The integration (the stepper of :mod:`._stepper`) restarts at every switch of sgn(d_v)
    and at every knot of the reference (``next_knot``), evaluating within a segment the
    reference's piece it integrates; after ``max_nfev`` right-hand-side evaluations it
    stops with STATUS_STALLED."""
    nfev = 0
    acc = new_acc()
    sig = np.empty(NSIG)
    fell_at = np.nan
    status = STATUS_OK
    switches = 0
    rb = mct[MC_RB]
    loop = (mct, ict, og, kind, p, wx, wc, hg, hv)

    y = x0.copy()
    t = 0.0
    sgn = 1.0 if d_v(0.0, y, rb, kind, p, wx, wc, hg, hv, ANY_PIECE) >= 0.0 else -1.0
    ig = 0  # next grid sample to log
    ys = np.empty(N_STATES)

    K = np.empty((N_STAGES, N_STATES))
    y_new = np.empty(N_STATES)
    tmp = np.empty(N_STATES)
    done = False
    if abs(y[ALPHA]) >= fall:  # beyond the fall limit at t = 0: the one sample, fallen
        signal_row(0.0, y, loop, sgn, sig)
        add_sample(acc, 0.0, y, sig, settle_r)
        log_sample(acc, 0.0, y, sig, log, final)
        # the counters as int, not the literals they still are here (a literal argument
        # would compile finish once more)
        finish(acc, 0.0, int(switches), int(status), int(nfev), row)
        info[I_SAMPLES] = acc[A_N]
        info[I_T_END] = 0.0
        return
    while not done:
        # -- a new segment at (t, y) with sign sgn, up to the reference's next knot: scipy's initial step
        seg, t_knot = next_knot(kind, wx, t)
        t_stop = min(duration, t_knot)
        args = (loop, sgn, seg)
        first_stage(args, t, y, K)
        h = initial_step(args, t, y, K, t_stop, rtol, atol, tmp)
        nfev += 2
        offset = hyst if sgn > 0 else -hyst
        eargs = (rb, kind, p, wx, wc, hg, hv, seg, offset)
        g_sw = switch_g(t, y, eargs)
        g_fall = fall_g(t, y, fall)
        seg_end = False
        while not seg_end:
            # -- one accepted step of size h from (t, y)
            status, t_new, h, h_next, nfev = step(args, t, y, h, t_stop, K, y_new, tmp, rtol, atol, nfev,
                                                  max_nfev)  # fmt: skip
            if status != STATUS_OK:
                break
            # -- events in (t, t_new]: the earliest of fall and switch (a fall first on a tie)
            g_sw_new = switch_g(t_new, y_new, eargs)
            g_fall_new = fall_g(t_new, y_new, fall)
            ev = 0  # 0 none, 1 fall, 2 switch
            te = t_new
            best = 1.0
            fell_now = g_fall >= 0.0 and g_fall_new <= 0.0
            sw = (g_sw >= 0.0 and g_sw_new <= 0.0) if sgn > 0 else (g_sw <= 0.0 and g_sw_new >= 0.0)
            if fell_now or sw:
                best = 2.0
                if fell_now:
                    best = locate_fall(fall, t, y, K, h, g_fall, ys)
                    ev = 1
                if sw:
                    at = locate_switch(eargs, t, y, K, h, g_sw, ys)
                    if at < best:
                        best = at
                        ev = 2
                te = t + best * h
            # -- log the grid samples in (t, te] (all of them on the first step from 0)
            while ig < tg.shape[0] and tg[ig] <= te:
                tk = tg[ig]
                if tk == t_new:
                    for j in range(N_STATES):
                        ys[j] = y_new[j]
                elif tk == t:
                    for j in range(N_STATES):
                        ys[j] = y[j]
                else:
                    dense(y, K, h, (tk - t) / h, ys)
                signal_row(tk, ys, loop, sgn, sig)
                add_sample(acc, tk, ys, sig, settle_r)
                log_sample(acc, tk, ys, sig, log, final)
                ig += 1
            if ev == 1:  # fell: the fall point is the last sample
                dense(y, K, h, best, ys)
                fell_at = te
                if acc[A_N] == 0.0 or te > acc[A_T_PREV]:
                    signal_row(te, ys, loop, sgn, sig)
                    add_sample(acc, te, ys, sig, settle_r)
                    log_sample(acc, te, ys, sig, log, final)
                t = te
                done = True
                seg_end = True
            elif ev == 2:  # sgn(d_v) switches: restart at te with the other sign
                dense(y, K, h, best, ys)
                for j in range(N_STATES):
                    y[j] = ys[j]
                t = te
                if switches < sw_t.shape[0]:
                    sw_t[switches] = te
                switches += 1
                sgn = -sgn
                seg_end = True
                if t >= duration:
                    done = True
                elif switches >= max_sw:
                    status = STATUS_CHATTER
                    done = True
            else:
                advance(y, y_new, K)
                t = t_new
                g_sw, g_fall = g_sw_new, g_fall_new
                h = h_next
                if t >= duration:
                    done = True
                    seg_end = True
                elif t >= t_knot:  # the reference's next piece: restart there
                    seg_end = True
        if status != STATUS_OK:
            done = True
    finish(acc, fell_at, switches, status, nfev, row)
    info[I_SAMPLES] = acc[A_N]
    info[I_T_END] = t


def make_kernel(digest: str) -> Any:
    """The kernel, a closure over ``digest`` (numba hashes closure variables into the cache
    key, so a change in any compiled source gives a new cache entry).

    One kernel serves the batch (``log`` false: metrics and last states only) and the single
    run of :func:`~balbot_cli.simulation.compiled.simulate_compiled` (``log`` true: every
    logged sample and switch time as well), so that warming its cache once (``balbot
    robust``, or ``balbot simulate --engine compiled``) serves both. Its tables are those of
    :mod:`.tables`: ``mc`` of N_MODEL columns, ``ic`` of N_INNER, ``outer`` of N_OUTER.
    """

    # not parallel: the samples are independent (each writes its own rows) and
    # batch.run_rows spreads chunks of them over threads (the kernel releases the GIL), so
    # the result does not depend on the number of threads. A prange loop would compile the
    # whole kernel four times more (its loop body, two wrappers around it and the kernel
    # each link, optimise and emit everything below). The arrays go to run_one as views
    # that are not reference-counted, as a prange loop would hand them: every call passing
    # them on would otherwise count references atomically (benchmarks/bench_kernels.py).
    @kernel_jit
    def kernel(
        mc: Arr,
        ic: Arr,
        outer: Arr,
        kind: int,
        p: Arr,
        wx: Arr,
        wc: Arr,
        hg: Arr,
        hv: Arr,
        x0: Arr,
        tg: Arr,
        duration: float,
        rtol: float,
        atol: float,
        fall: float,
        hyst: float,
        max_sw: int,
        max_nfev: int,
        settle_r: float,
        log: bool,
    ) -> tuple[Arr, Arr, Arr, Arr, Arr]:
        _ = len(digest)  # the sources' digest is part of the cache key (see the module notes)
        n = mc.shape[0]
        m = tg.shape[0] + 1 if log else 0  # the grid and a fall point between two samples
        n_sw = max_sw if log else 0
        table = np.empty((n, N_METRICS))
        final = np.empty((n, N_STATES))
        info = np.empty((n, N_INFO))
        rows = np.empty((n, m, LOG_COLUMNS))
        sw_t = np.empty((n, n_sw))
        og = to_fixed_tuple(outer, N_OUTER)
        bp, bwx, bwc, bhg, bhv, btg = borrowed(p), borrowed(wx), borrowed(wc), borrowed(hg), borrowed(hv), borrowed(tg)
        for i in range(n):
            mct = to_fixed_tuple(mc[i], N_MODEL)
            ict = to_fixed_tuple(ic[i], N_INNER)
            run_one(mct, ict, og, kind, bp, bwx, bwc, bhg, bhv, borrowed(x0[i]), btg, duration, rtol, atol, fall, hyst,
                    max_sw, max_nfev, settle_r, borrowed(table[i]), borrowed(final[i]), borrowed(info[i]),
                    borrowed(rows[i]), borrowed(sw_t[i]))  # fmt: skip
        return table, final, info, rows, sw_t

    return kernel

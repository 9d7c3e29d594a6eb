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

import numba
import numpy as np
import numpy.typing as npt

from ..controller.inner import inner_core
from ..controller.outer import outer_core
from ..model import ALPHA, OMEGA4, PHI1, PHI2, X, Y
from ..model.dynamics import dynamics_core
from ..reference.base import _heading_terms, _speed_rates
from ..reference.waypoints import (
    _horner,
    _zero_factor,
    stop_heading,
    waypoint_interval,
    waypoint_packed_raw,
    waypoint_raw,
)
from .signals import SIGNAL_NAMES

Arr = npt.NDArray[np.float64]
Consts = Any  # ModelConstants / InnerConstants as plain tuples
Ref8 = tuple[float, float, float, float, float, float, float, float]
Ref10 = tuple[float, float, float, float, float, float, float, float, float, float]


def compiled(func: Any, **callees: Any) -> Any:
    """``func`` compiled by numba as it is (its own code object), the plain-Python functions it
    calls by global name replaced by their compiled versions."""
    scope = {**func.__globals__, **callees}
    return numba.njit(
        types.FunctionType(func.__code__, scope, func.__name__, func.__defaults__, func.__closure__), nogil=True
    )


jit = numba.njit(nogil=True)
"""The kernel's helpers: compiled into the kernel, not cached on their own (a cached helper
would not see a change in the core functions it calls)."""
outer_nb = numba.njit(outer_core, nogil=True)
inner_nb = numba.njit(inner_core, nogil=True)
dyn_nb = numba.njit(dynamics_core, nogil=True)
heading_nb = numba.njit(_heading_terms, nogil=True)
rates_nb = numba.njit(_speed_rates, nogil=True)
# the waypoint reference's one formula (reference.waypoints), compiled as it is; its
# helpers are plain Python functions numba compiles where they are called
interval_nb = numba.njit(waypoint_interval, nogil=True)
wp_raw_nb = compiled(
    waypoint_packed_raw,
    waypoint_raw=compiled(
        waypoint_raw,
        _horner=numba.njit(_horner, nogil=True),
        _zero_factor=numba.njit(_zero_factor, nogil=True),
        stop_heading=numba.njit(stop_heading, nogil=True),
        waypoint_interval=interval_nb,
    ),
)

# Dormand-Prince 5(4) (the tableau of scipy's RK45), with its 4th-order dense output
c2, c3, c4, c5 = 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0
a21 = 1.0 / 5.0
a31, a32 = 3.0 / 40.0, 9.0 / 40.0
a41, a42, a43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
a51, a52, a53, a54 = 19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0
a61, a62, a63, a64, a65 = 9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0
b1, b3, b4, b5, b6 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0
e1, e3, e4, e5, e6, e7 = (
    -71.0 / 57600.0,
    71.0 / 16695.0,
    -71.0 / 1920.0,
    17253.0 / 339200.0,
    -22.0 / 525.0,
    1.0 / 40.0,
)
P = np.array(
    [
        [1.0, -8048581381.0 / 2820520608.0, 8663915743.0 / 2820520608.0, -12715105075.0 / 11282082432.0],
        [0.0, 0.0, 0.0, 0.0],
        [0.0, 131558114200.0 / 32700410799.0, -68118460800.0 / 10900136933.0, 87487479700.0 / 32700410799.0],
        [0.0, -1754552775.0 / 470086768.0, 14199869525.0 / 1410260304.0, -10690763975.0 / 1880347072.0],
        [0.0, 127303824393.0 / 49829197408.0, -318862633887.0 / 49829197408.0, 701980252875.0 / 199316789632.0],
        [0.0, -282668133.0 / 205662961.0, 2019193451.0 / 616988883.0, -1453857185.0 / 822651844.0],
        [0.0, 40617522.0 / 29380423.0, -110615467.0 / 29380423.0, 69997945.0 / 29380423.0],
    ]
)
SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0
EPS = float(np.finfo(float).eps)

# the columns of SIGNAL_NAMES (module globals: numba freezes them into the compiled code)
NSIG = len(SIGNAL_NAMES)
S_X_REF = SIGNAL_NAMES.index("x_ref")
S_Y_REF = SIGNAL_NAMES.index("y_ref")
S_THETA_REF = SIGNAL_NAMES.index("theta_ref")
S_V_REF = SIGNAL_NAMES.index("v_ref")
S_THETA_DOT_REF = SIGNAL_NAMES.index("theta_dot_ref")
S_V_D = SIGNAL_NAMES.index("v_d")
S_THETA_DOT_D = SIGNAL_NAMES.index("theta_dot_d")
S_TAU1 = SIGNAL_NAMES.index("tau1")
S_TAU2 = SIGNAL_NAMES.index("tau2")
S_D = SIGNAL_NAMES.index("d")
S_D_V = SIGNAL_NAMES.index("d_v")
S_D_N = SIGNAL_NAMES.index("d_n")
S_E1 = SIGNAL_NAMES.index("e1")
S_E2 = SIGNAL_NAMES.index("e2")
S_E3 = SIGNAL_NAMES.index("e3")
S_SATURATED = SIGNAL_NAMES.index("saturated")
S_TAU1_REQ = SIGNAL_NAMES.index("tau1_requested")
S_TAU2_REQ = SIGNAL_NAMES.index("tau2_requested")
LOG_COLUMNS = 1 + 8 + NSIG
"""A logged row: t, the state, the signals."""


@jit
def kin(kind: int, p: Arr, wx: Arr, wc: Arr, t: float) -> Ref8:
    if kind == 0:  # circle_reference
        cx, cy, radius, speed = p[0], p[1], p[2], p[3]
        om = speed / radius
        s, c = math.sin(om * t), math.cos(om * t)
        return (
            cx + radius * s,
            cy - radius * c,
            radius * om * c,
            radius * om * s,
            -radius * om**2 * s,
            radius * om**2 * c,
            -radius * om**3 * c,
            -radius * om**3 * s,
        )
    if kind == 1:  # line_reference
        ux, uy = math.cos(p[2]), math.sin(p[2])
        vx, vy = p[3] * ux, p[3] * uy
        return p[0] + vx * t, p[1] + vy * t, vx, vy, 0.0, 0.0, 0.0, 0.0
    if kind == 2:  # figure8_reference
        cx, cy, a = p[0], p[1], p[2]
        w = 2.0 * math.pi / p[3]
        s1, c1 = math.sin(w * t), math.cos(w * t)
        s2, c2_ = math.sin(2 * w * t), math.cos(2 * w * t)
        return (
            cx + a * s1,
            cy + 0.5 * a * s2,
            a * w * c1,
            a * w * c2_,
            -a * w * w * s1,
            -2.0 * a * w * w * s2,
            -a * w**3 * c1,
            -4.0 * a * w**3 * c2_,
        )
    return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0  # waypoints: ref_raw evaluates them itself


@jit
def ref_seg(kind: int, p: Arr, wx: Arr, wc: Arr, hg: Arr, hv: Arr, t: float, seg: int) -> Ref10:
    """The reference's fields (REF_FIELDS) at t, of the piece ``seg`` (-1: the piece containing t)."""
    if kind == 3:  # waypoints: waypoint_raw on the packed tables (WaypointPath.packed)
        w: Ref10 = wp_raw_nb(t, seg, p, wx, wc, hg, hv)
        return w
    px, py, vx, vy, ax, ay, jx, jy = kin(kind, p, wx, wc, t)
    speed, th, thd, thdd = heading_nb(vx, vy, ax, ay, jx, jy, 0.0)
    v_dot, v_ddot = rates_nb(vx, vy, ax, ay, jx, jy)
    return (px, py, vx, vy, speed, th, thd, thdd, v_dot, v_ddot)


@jit
def ref_raw(kind: int, p: Arr, wx: Arr, wc: Arr, hg: Arr, hv: Arr, t: float) -> Ref10:
    """The reference's fields (REF_FIELDS) at t (``Reference.raw(t)``)."""
    return ref_seg(kind, p, wx, wc, hg, hv, t, -1)


@jit
def next_knot(kind: int, wx: Arr, t: float) -> tuple[int, float]:
    """``(seg, t_knot)``: the reference's piece from t on and the time it ends (inf: never);
    the waypoint reference's pieces are its intervals, the other kinds are one piece."""
    if kind != 3:
        return -1, math.inf
    seg = interval_nb(t, wx)
    if seg + 1 >= wx.shape[0] - 1:
        return seg, math.inf
    return seg, wx[seg + 1]


@jit
def rhs(
    t: float,
    s: Arr,
    mct: Consts,
    ict: Consts,
    a1: float,
    a2: float,
    a3: float,
    d0: float,
    a0: float,
    sgn: float,
    kind: int,
    p: Arr,
    wx: Arr,
    wc: Arr,
    hg: Arr,
    hv: Arr,
    seg: int,
) -> Arr:
    x, y, phi1, phi2, alpha, w3, v, w5 = s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7]
    r = ref_seg(kind, p, wx, wc, hg, hv, t, seg)
    out = outer_nb(x, y, mct[0] * (phi1 - phi2), v, w5, r, a1, a2, a3, d0, a0, sgn)
    tau = inner_nb(alpha, w3, v, w5, out[6], out[7], out[8], ict, r)
    return dyn_nb((x, y, phi1, phi2, alpha, w3, v, w5), tau[0], tau[1], mct)


@jit
def d_v(t: float, s: Arr, rb: float, kind: int, p: Arr, wx: Arr, wc: Arr, hg: Arr, hv: Arr, seg: int) -> float:
    r = ref_seg(kind, p, wx, wc, hg, hv, t, seg)
    th = rb * (s[PHI1] - s[PHI2])
    dv: float = (r[0] - s[X]) * math.cos(th) + (r[1] - s[Y]) * math.sin(th)
    return dv


@jit
def dense(y0: Arr, K: Arr, h: float, theta: float, out: Arr) -> None:
    # y(t0 + theta h) = y0 + h K^T P [theta, theta^2, theta^3, theta^4]
    t1 = theta
    t2 = t1 * theta
    t3 = t2 * theta
    t4 = t3 * theta
    for j in range(8):
        acc = 0.0
        for i in range(7):
            acc += K[i, j] * (P[i, 0] * t1 + P[i, 1] * t2 + P[i, 2] * t3 + P[i, 3] * t4)
        out[j] = y0[j] + h * acc


@jit
def err_norm(y: Arr, y_new: Arr, K: Arr, h: float, rtol: float, atol: float) -> float:
    acc = 0.0
    for j in range(8):
        e = h * (e1 * K[0, j] + e3 * K[2, j] + e4 * K[3, j] + e5 * K[4, j] + e6 * K[5, j] + e7 * K[6, j])
        sc = atol + max(abs(y[j]), abs(y_new[j])) * rtol
        acc += (e / sc) ** 2
    return math.sqrt(acc / 8.0)


@jit
def signal_row(
    t: float,
    s: Arr,
    mct: Consts,
    ict: Consts,
    a1: float,
    a2: float,
    a3: float,
    d0: float,
    a0: float,
    sgn: float,
    kind: int,
    p: Arr,
    wx: Arr,
    wc: Arr,
    hg: Arr,
    hv: Arr,
    out: Arr,
) -> None:
    """The controller signals of SIGNAL_NAMES at a logged sample, into ``out`` (as log_signals
    computes them; theta_ref is unwrapped afterwards, outside the kernel)."""
    x, y, phi1, phi2, alpha, w3, v, w5 = s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7]
    r = ref_raw(kind, p, wx, wc, hg, hv, t)
    o = outer_nb(x, y, mct[0] * (phi1 - phi2), v, w5, r, a1, a2, a3, d0, a0, sgn)
    tau = inner_nb(alpha, w3, v, w5, o[6], o[7], o[8], ict, r)
    out[S_X_REF] = r[0]
    out[S_Y_REF] = r[1]
    out[S_THETA_REF] = r[5]
    out[S_V_REF] = r[4]
    out[S_THETA_DOT_REF] = r[6]
    out[S_V_D] = o[6]
    out[S_THETA_DOT_D] = o[7]
    out[S_TAU1] = tau[0]
    out[S_TAU2] = tau[1]
    out[S_D] = o[0]
    out[S_D_V] = o[1]
    out[S_D_N] = o[2]
    out[S_E1] = o[3]
    out[S_E2] = o[4]
    out[S_E3] = o[5]
    out[S_SATURATED] = 1.0 if tau[7] else 0.0
    out[S_TAU1_REQ] = tau[2]
    out[S_TAU2_REQ] = tau[3]


# the running metrics of one run (compute_metrics, accumulated sample by sample)
A_MAX_TILT, A_TRAP, A_PEAK, A_PEAK_REQ, A_MIN_V, A_SAT_TIME, A_SETTLE, A_PENDING = 0, 1, 2, 3, 4, 5, 6, 7
A_N, A_T_FIRST, A_D_FIRST, A_T_PREV, A_D_PREV, A_SAT_PREV = 8, 9, 10, 11, 12, 13
N_ACC = 14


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
    (a row ``t, state (8), signals (NSIG)``: one array, not three; three arrays live in
    the stepping loop cost it a quarter of its speed, though their writes never run there)."""
    k = int(acc[A_N]) - 1  # add_sample has counted it
    for j in range(8):
        final[j] = ys[j]
    if k < log.shape[0]:
        log[k, 0] = tk
        for j in range(8):
            log[k, 1 + j] = ys[j]
        for j in range(NSIG):
            log[k, 9 + j] = sig[j]


@jit
def finish(acc: Arr, fell_at: float, switches: int, status: int, nfev: int, row: Arr) -> None:
    """The metric row (METRIC_COLUMNS) from the running metrics."""
    fell = not math.isnan(fell_at)
    row[0] = math.degrees(acc[A_MAX_TILT])
    if acc[A_N] > 1 and acc[A_T_PREV] > acc[A_T_FIRST]:
        row[1] = math.sqrt(acc[A_TRAP] / (acc[A_T_PREV] - acc[A_T_FIRST]))
    else:
        row[1] = acc[A_D_FIRST]
    row[2] = acc[A_D_PREV]
    row[3] = np.nan if (fell or acc[A_PENDING] != 0.0) else acc[A_SETTLE]
    row[4] = acc[A_PEAK]
    row[5] = acc[A_MIN_V]
    row[6] = acc[A_SAT_TIME]
    row[7] = 1.0 if fell else 0.0
    row[8] = fell_at
    row[9] = switches
    row[10] = status
    row[11] = nfev
    row[12] = acc[A_PEAK_REQ]


@jit
def run_one(
    mct: Consts,
    ict: Consts,
    a1: float,
    a2: float,
    a3: float,
    d0: float,
    a0: float,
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
    """One run: its metric row, last state and ``info = (samples logged, time reached)``; with
    a log of room for them (shape (m, LOG_COLUMNS)), the logged samples, and with ``sw_t`` of
    room, the switch times.

    The integration restarts at every switch of sgn(d_v) and at every knot of the
    reference (``next_knot``), evaluating within a segment the reference's piece it
    integrates; after ``max_nfev`` right-hand-side evaluations it stops with status 3."""
    nfev = 0
    acc = new_acc()
    sig = np.empty(NSIG)
    fell_at = np.nan
    status = 0
    switches = 0
    rb = mct[0]  # ModelConstants.rb, r/b

    y = x0.copy()
    t = 0.0
    sgn = 1.0 if d_v(0.0, y, rb, kind, p, wx, wc, hg, hv, -1) >= 0.0 else -1.0
    ig = 0  # next grid sample to log
    ys = np.empty(8)

    K = np.empty((7, 8))
    y_new = np.empty(8)
    tmp = np.empty(8)
    done = False
    if abs(y[ALPHA]) >= fall:  # beyond the fall limit at t = 0: the one sample, fallen
        signal_row(0.0, y, mct, ict, a1, a2, a3, d0, a0, sgn, kind, p, wx, wc, hg, hv, sig)
        add_sample(acc, 0.0, y, sig, settle_r)
        log_sample(acc, 0.0, y, sig, log, final)
        finish(acc, 0.0, 0, 0, 0, row)
        info[0] = acc[A_N]
        info[1] = 0.0
        return
    while not done:
        # -- a new segment at (t, y) with sign sgn, up to the reference's next knot: scipy's initial step
        seg, t_knot = next_knot(kind, wx, t)
        f0 = rhs(t, y, mct, ict, a1, a2, a3, d0, a0, sgn, kind, p, wx, wc, hg, hv, seg)
        nfev += 1
        d0n = 0.0
        d1n = 0.0
        for j in range(8):
            sc = atol + abs(y[j]) * rtol
            d0n += (y[j] / sc) ** 2
            d1n += (f0[j] / sc) ** 2
        d0n = math.sqrt(d0n / 8.0)
        d1n = math.sqrt(d1n / 8.0)
        h0 = 1e-6 if (d0n < 1e-5 or d1n < 1e-5) else 0.01 * d0n / d1n
        h0 = min(h0, duration - t, t_knot - t)
        for j in range(8):
            tmp[j] = y[j] + h0 * f0[j]
        f1 = rhs(t + h0, tmp, mct, ict, a1, a2, a3, d0, a0, sgn, kind, p, wx, wc, hg, hv, seg)
        nfev += 1
        d2n = 0.0
        for j in range(8):
            sc = atol + abs(y[j]) * rtol
            d2n += ((f1[j] - f0[j]) / sc) ** 2
        d2n = math.sqrt(d2n / 8.0) / h0
        if d1n <= 1e-15 and d2n <= 1e-15:
            h1 = max(1e-6, h0 * 1e-3)
        else:
            h1 = (0.01 / max(d1n, d2n)) ** (1.0 / 5.0)
        h = min(100.0 * h0, h1, duration - t, t_knot - t)
        for j in range(8):
            K[0, j] = f0[j]
        offset = hyst if sgn > 0 else -hyst
        g_sw = d_v(t, y, rb, kind, p, wx, wc, hg, hv, seg) + offset
        g_fall = fall - abs(y[ALPHA])
        seg_end = False
        while not seg_end:
            # -- one accepted step of size h from (t, y)
            while True:
                min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
                if h < min_step:
                    status = 2
                    break
                t_new = t + h
                if t_new > duration:
                    t_new = duration
                if t_new > t_knot:
                    t_new = t_knot
                h = t_new - t
                for j in range(8):
                    tmp[j] = y[j] + h * a21 * K[0, j]
                K[1] = rhs(t + c2 * h, tmp, mct, ict, a1, a2, a3, d0, a0, sgn, kind, p, wx, wc, hg, hv, seg)
                for j in range(8):
                    tmp[j] = y[j] + h * (a31 * K[0, j] + a32 * K[1, j])
                K[2] = rhs(t + c3 * h, tmp, mct, ict, a1, a2, a3, d0, a0, sgn, kind, p, wx, wc, hg, hv, seg)
                for j in range(8):
                    tmp[j] = y[j] + h * (a41 * K[0, j] + a42 * K[1, j] + a43 * K[2, j])
                K[3] = rhs(t + c4 * h, tmp, mct, ict, a1, a2, a3, d0, a0, sgn, kind, p, wx, wc, hg, hv, seg)
                for j in range(8):
                    tmp[j] = y[j] + h * (a51 * K[0, j] + a52 * K[1, j] + a53 * K[2, j] + a54 * K[3, j])
                K[4] = rhs(t + c5 * h, tmp, mct, ict, a1, a2, a3, d0, a0, sgn, kind, p, wx, wc, hg, hv, seg)
                for j in range(8):
                    tmp[j] = y[j] + h * (a61 * K[0, j] + a62 * K[1, j] + a63 * K[2, j] + a64 * K[3, j] + a65 * K[4, j])
                K[5] = rhs(t + h, tmp, mct, ict, a1, a2, a3, d0, a0, sgn, kind, p, wx, wc, hg, hv, seg)
                for j in range(8):
                    y_new[j] = y[j] + h * (b1 * K[0, j] + b3 * K[2, j] + b4 * K[3, j] + b5 * K[4, j] + b6 * K[5, j])
                K[6] = rhs(t_new, y_new, mct, ict, a1, a2, a3, d0, a0, sgn, kind, p, wx, wc, hg, hv, seg)
                nfev += 6
                if nfev > max_nfev:
                    status = 3
                    break
                en = err_norm(y, y_new, K, h, rtol, atol)
                if en < 1.0:
                    factor = MAX_FACTOR if en == 0.0 else min(MAX_FACTOR, SAFETY * en ** (-0.2))
                    h_next = h * factor
                    break
                h = h * max(MIN_FACTOR, SAFETY * en ** (-0.2))
            if status != 0:
                break
            # -- events in (t, t_new]: the earliest of fall and switch
            g_sw_new = d_v(t_new, y_new, rb, kind, p, wx, wc, hg, hv, seg) + offset
            g_fall_new = fall - abs(y_new[ALPHA])
            ev = 0  # 0 none, 1 fall, 2 switch
            te = t_new
            best = 1.0
            if g_fall >= 0.0 and g_fall_new <= 0.0:
                ev = 1
            sw = (g_sw >= 0.0 and g_sw_new <= 0.0) if sgn > 0 else (g_sw <= 0.0 and g_sw_new >= 0.0)
            if ev == 1 or sw:
                # bisection on the dense output for each event, keep the earliest
                best = 2.0
                for which in range(2):
                    if which == 0 and ev != 1:
                        continue
                    if which == 1 and not sw:
                        continue
                    lo, hi = 0.0, 1.0
                    glo = g_fall if which == 0 else g_sw
                    for _ in range(200):
                        mid = 0.5 * (lo + hi)
                        if mid <= lo or mid >= hi:
                            break
                        dense(y, K, h, mid, ys)
                        if which == 0:
                            gm = fall - abs(ys[ALPHA])
                        else:
                            gm = d_v(t + mid * h, ys, rb, kind, p, wx, wc, hg, hv, seg) + offset
                        if (gm >= 0.0) == (glo >= 0.0) and gm != 0.0:
                            lo = mid
                            glo = gm
                        else:
                            hi = mid
                        if (hi - lo) * h <= 4.0 * EPS * max(1.0, abs(t)):
                            break
                    if hi < best or (hi == best and which == 0):
                        best = hi
                        ev = 1 if which == 0 else 2
                te = t + best * h
            # -- log the grid samples in (t, te] (all of them on the first step from 0)
            while ig < tg.shape[0] and tg[ig] <= te:
                tk = tg[ig]
                if tk == t_new:
                    for j in range(8):
                        ys[j] = y_new[j]
                elif tk == t:
                    for j in range(8):
                        ys[j] = y[j]
                else:
                    dense(y, K, h, (tk - t) / h, ys)
                signal_row(tk, ys, mct, ict, a1, a2, a3, d0, a0, sgn, kind, p, wx, wc, hg, hv, sig)
                add_sample(acc, tk, ys, sig, settle_r)
                log_sample(acc, tk, ys, sig, log, final)
                ig += 1
            if ev == 1:  # fell: the fall point is the last sample
                dense(y, K, h, best, ys)
                fell_at = te
                if acc[A_N] == 0.0 or te > acc[A_T_PREV]:
                    signal_row(te, ys, mct, ict, a1, a2, a3, d0, a0, sgn, kind, p, wx, wc, hg, hv, sig)
                    add_sample(acc, te, ys, sig, settle_r)
                    log_sample(acc, te, ys, sig, log, final)
                t = te
                done = True
                seg_end = True
            elif ev == 2:  # sgn(d_v) switches: restart at te with the other sign
                dense(y, K, h, best, ys)
                for j in range(8):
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
                    status = 1
                    done = True
            else:
                for j in range(8):
                    y[j] = y_new[j]
                    K[0, j] = K[6, j]
                t = t_new
                g_sw, g_fall = g_sw_new, g_fall_new
                h = h_next
                if t >= duration:
                    done = True
                    seg_end = True
                elif t >= t_knot:  # the reference's next piece: restart there
                    seg_end = True
        if status != 0:
            done = True
    finish(acc, fell_at, switches, status, nfev, row)
    info[0] = acc[A_N]
    info[1] = t


def make_kernel(digest: str) -> Any:
    """The kernel, a closure over ``digest`` (numba hashes closure variables into the cache
    key, so a change in any compiled source gives a new cache entry).

    One kernel serves the batch (``log`` false: metrics and last states only) and the single
    run of :func:`~balbot_cli.simulation.compiled.simulate_compiled` (``log`` true: every
    logged sample and switch time as well), so that warming its cache once (``balbot
    robust``, or ``balbot simulate --engine compiled``) serves both.
    """

    # parallel: the samples are independent (each writes its own rows), so the result
    # does not depend on the number of threads; prange spreads them over the cores.
    @numba.njit(cache=True, nogil=True, parallel=True)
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
        table = np.empty((n, 13))
        final = np.empty((n, 8))
        info = np.empty((n, 2))
        rows = np.empty((n, m, LOG_COLUMNS))
        sw_t = np.empty((n, n_sw))
        a1, a2, a3, d0, a0 = outer[0], outer[1], outer[2], outer[3], outer[4]
        for i in numba.prange(n):
            m_ = mc[i]
            mct = (m_[0], m_[1], m_[2], m_[3], m_[4], m_[5], m_[6], m_[7], m_[8], m_[9], m_[10])
            c = ic[i]
            ict = (c[0], c[1] != 0.0, c[2], c[3], c[4], c[5], c[6], c[7], c[8], c[9], c[10], c[11],
                   c[12], c[13], c[14], c[15], c[16])  # fmt: skip
            run_one(mct, ict, a1, a2, a3, d0, a0, kind, p, wx, wc, hg, hv, x0[i], tg, duration, rtol, atol, fall,
                    hyst, max_sw, max_nfev, settle_r, table[i], final[i], info[i], rows[i], sw_t[i])  # fmt: skip
        return table, final, info, rows, sw_t

    return kernel

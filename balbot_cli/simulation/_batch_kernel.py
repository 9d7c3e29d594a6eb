"""The compiled kernel of :mod:`balbot_cli.simulation.batch` (imports numba; loaded lazily).

Everything here is compiled by numba in nopython mode and cached on disk. The closed
loop is the single run's: ``outer_core``, ``inner_core``, ``dynamics_core`` and the
reference's ``_heading_terms`` are compiled as they are. The stepper is Dormand-Prince
5(4) with the tableau, error norm (RMS over the 8 states of ``err / (atol + rtol
max(|y|, |y_new|))``), step-size rule (safety 0.9, factors in [0.2, 10]) and initial
step of scipy's ``RK45``; events are located by bisection on its 4th-order dense output.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
import numpy.typing as npt

from ..controller.inner import inner_core
from ..controller.outer import outer_core
from ..model import ALPHA, OMEGA4, PHI1, PHI2, X, Y
from ..model.dynamics import dynamics_core
from ..reference.base import REST_SPEED, _heading_terms, _speed_rates
from ..reference.waypoints import stop_heading

Arr = npt.NDArray[np.float64]
Consts = Any  # ModelConstants / InnerConstants as plain tuples
Ref8 = tuple[float, float, float, float, float, float, float, float]
Ref10 = tuple[float, float, float, float, float, float, float, float, float, float]

jit = numba.njit(nogil=True)
"""The kernel's helpers: compiled into the kernel, not cached on their own (a cached helper
would not see a change in the core functions it calls)."""
outer_nb = numba.njit(outer_core, nogil=True)
inner_nb = numba.njit(inner_core, nogil=True)
dyn_nb = numba.njit(dynamics_core, nogil=True)
heading_nb = numba.njit(_heading_terms, nogil=True)
rates_nb = numba.njit(_speed_rates, nogil=True)
stop_nb = numba.njit(stop_heading, nogil=True)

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
    # waypoints: piecewise cubic, interval x[i] <= t < x[i+1] (last one closed)
    n = wx.shape[0] - 1
    i = int(np.searchsorted(wx, t, side="right")) - 1
    if i < 0:
        i = 0
    if i > n - 1:
        i = n - 1
    dt = t - wx[i]
    q0, q1, q2, q3 = wc[0, i, 0], wc[1, i, 0], wc[2, i, 0], wc[3, i, 0]
    r0, r1, r2, r3 = wc[0, i, 1], wc[1, i, 1], wc[2, i, 1], wc[3, i, 1]
    return (
        ((q0 * dt + q1) * dt + q2) * dt + q3,
        ((r0 * dt + r1) * dt + r2) * dt + r3,
        (3.0 * q0 * dt + 2.0 * q1) * dt + q2,
        (3.0 * r0 * dt + 2.0 * r1) * dt + r2,
        6.0 * q0 * dt + 2.0 * q1,
        6.0 * r0 * dt + 2.0 * r1,
        6.0 * q0,
        6.0 * r0,
    )


@jit
def ref_raw(kind: int, p: Arr, wx: Arr, wc: Arr, hg: Arr, hv: Arr, t: float) -> Ref10:
    px, py, vx, vy, ax, ay, jx, jy = kin(kind, p, wx, wc, t)
    rest = 0.0
    if kind == 3:
        i = int(np.searchsorted(hg, t, side="right")) - 1
        if i < 0:
            i = 0
        if i > hg.shape[0] - 1:
            i = hg.shape[0] - 1
        rest = hv[i]
    speed, th, thd, thdd = heading_nb(vx, vy, ax, ay, jx, jy, rest)
    if kind == 3 and speed < REST_SPEED:  # waiting at a stop: the turn in place (stop_heading)
        for k in range(int(p[0])):
            t0, t1, theta_in, turn = p[1 + 4 * k], p[2 + 4 * k], p[3 + 4 * k], p[4 + 4 * k]
            if t0 <= t <= t1:
                th, thd, thdd = stop_nb(t, t0, t1, theta_in, turn)
                break
    v_dot, v_ddot = rates_nb(vx, vy, ax, ay, jx, jy)
    return (px, py, vx, vy, speed, th, thd, thdd, v_dot, v_ddot)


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
) -> Arr:
    x, y, phi1, phi2, alpha, w3, v, w5 = s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7]
    r = ref_raw(kind, p, wx, wc, hg, hv, t)
    out = outer_nb(x, y, mct[0] * (phi1 - phi2), v, w5, r, a1, a2, a3, d0, a0, sgn)
    tau = inner_nb(alpha, w3, v, w5, out[6], out[7], out[8], ict, r)
    return dyn_nb((x, y, phi1, phi2, alpha, w3, v, w5), tau[0], tau[1], mct)


@jit
def d_v(t: float, s: Arr, rb: float, kind: int, p: Arr, wx: Arr, wc: Arr, hg: Arr, hv: Arr) -> float:
    r = ref_raw(kind, p, wx, wc, hg, hv, t)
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
def signals(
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
) -> tuple[float, float, float, bool, float]:
    """(d, tau1, tau2, saturated, peak requested |tau|) at a logged sample, as log_signals computes them."""
    x, y, phi1, phi2, alpha, w3, v, w5 = s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7]
    r = ref_raw(kind, p, wx, wc, hg, hv, t)
    out = outer_nb(x, y, mct[0] * (phi1 - phi2), v, w5, r, a1, a2, a3, d0, a0, sgn)
    tau = inner_nb(alpha, w3, v, w5, out[6], out[7], out[8], ict, r)
    return out[0], tau[0], tau[1], tau[7], max(abs(tau[2]), abs(tau[3]))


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
    settle_r: float,
    row: Arr,
    final: Arr,
) -> None:
    nfev = 0
    # metric accumulators
    max_tilt = 0.0
    trap = 0.0
    peak = 0.0
    peak_req = 0.0
    min_v = np.inf
    sat_time = 0.0
    settle = 0.0
    pending = False
    n_log = 0
    t_first = 0.0
    t_prev = 0.0
    d_first = 0.0
    d_prev = 0.0
    sat_prev = False
    fell_at = np.nan
    status = 0
    switches = 0
    rb = mct[0]  # ModelConstants.rb, r/b

    y = x0.copy()
    t = 0.0
    sgn = 1.0 if d_v(0.0, y, rb, kind, p, wx, wc, hg, hv) >= 0.0 else -1.0
    ig = 0  # next grid sample to log
    ys = np.empty(8)

    K = np.empty((7, 8))
    y_new = np.empty(8)
    tmp = np.empty(8)
    done = False
    if abs(y[ALPHA]) >= fall:  # beyond the fall limit at t = 0
        d, tau1, tau2, sat, req = signals(0.0, y, mct, ict, a1, a2, a3, d0, a0, sgn, kind, p, wx, wc, hg, hv)
        row[0] = math.degrees(abs(y[ALPHA]))
        row[1] = d
        row[2] = d
        row[3] = np.nan
        row[4] = max(abs(tau1), abs(tau2))
        row[5] = y[OMEGA4]
        row[6] = 0.0
        row[7] = 1.0
        row[8] = 0.0
        row[9] = 0.0
        row[10] = 0.0
        row[11] = 0.0
        row[12] = req
        final[:] = y
        return
    while not done:
        # -- a new segment at (t, y) with sign sgn: scipy's initial step
        f0 = rhs(t, y, mct, ict, a1, a2, a3, d0, a0, sgn, kind, p, wx, wc, hg, hv)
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
        h0 = min(h0, duration - t)
        for j in range(8):
            tmp[j] = y[j] + h0 * f0[j]
        f1 = rhs(t + h0, tmp, mct, ict, a1, a2, a3, d0, a0, sgn, kind, p, wx, wc, hg, hv)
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
        h = min(100.0 * h0, h1, duration - t)
        for j in range(8):
            K[0, j] = f0[j]
        offset = hyst if sgn > 0 else -hyst
        g_sw = d_v(t, y, rb, kind, p, wx, wc, hg, hv) + offset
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
                h = t_new - t
                for j in range(8):
                    tmp[j] = y[j] + h * a21 * K[0, j]
                K[1] = rhs(t + c2 * h, tmp, mct, ict, a1, a2, a3, d0, a0, sgn, kind, p, wx, wc, hg, hv)
                for j in range(8):
                    tmp[j] = y[j] + h * (a31 * K[0, j] + a32 * K[1, j])
                K[2] = rhs(t + c3 * h, tmp, mct, ict, a1, a2, a3, d0, a0, sgn, kind, p, wx, wc, hg, hv)
                for j in range(8):
                    tmp[j] = y[j] + h * (a41 * K[0, j] + a42 * K[1, j] + a43 * K[2, j])
                K[3] = rhs(t + c4 * h, tmp, mct, ict, a1, a2, a3, d0, a0, sgn, kind, p, wx, wc, hg, hv)
                for j in range(8):
                    tmp[j] = y[j] + h * (a51 * K[0, j] + a52 * K[1, j] + a53 * K[2, j] + a54 * K[3, j])
                K[4] = rhs(t + c5 * h, tmp, mct, ict, a1, a2, a3, d0, a0, sgn, kind, p, wx, wc, hg, hv)
                for j in range(8):
                    tmp[j] = y[j] + h * (a61 * K[0, j] + a62 * K[1, j] + a63 * K[2, j] + a64 * K[3, j] + a65 * K[4, j])
                K[5] = rhs(t + h, tmp, mct, ict, a1, a2, a3, d0, a0, sgn, kind, p, wx, wc, hg, hv)
                for j in range(8):
                    y_new[j] = y[j] + h * (b1 * K[0, j] + b3 * K[2, j] + b4 * K[3, j] + b5 * K[4, j] + b6 * K[5, j])
                K[6] = rhs(t_new, y_new, mct, ict, a1, a2, a3, d0, a0, sgn, kind, p, wx, wc, hg, hv)
                nfev += 6
                en = err_norm(y, y_new, K, h, rtol, atol)
                if en < 1.0:
                    factor = MAX_FACTOR if en == 0.0 else min(MAX_FACTOR, SAFETY * en ** (-0.2))
                    h_next = h * factor
                    break
                h = h * max(MIN_FACTOR, SAFETY * en ** (-0.2))
            if status != 0:
                break
            # -- events in (t, t_new]: the earliest of fall and switch
            g_sw_new = d_v(t_new, y_new, rb, kind, p, wx, wc, hg, hv) + offset
            g_fall_new = fall - abs(y_new[ALPHA])
            ev = 0  # 0 none, 1 fall, 2 switch
            te = t_new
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
                            gm = d_v(t + mid * h, ys, rb, kind, p, wx, wc, hg, hv) + offset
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
                d, tau1, tau2, sat, req = signals(tk, ys, mct, ict, a1, a2, a3, d0, a0, sgn, kind, p, wx, wc, hg, hv)
                # --- the metrics of compute_metrics, accumulated sample by sample
                max_tilt = max(max_tilt, abs(ys[ALPHA]))
                peak = max(peak, abs(tau1), abs(tau2))
                peak_req = max(peak_req, req)
                min_v = min(min_v, ys[OMEGA4])
                if n_log == 0:
                    t_first = tk
                    d_first = d
                else:
                    trap += (tk - t_prev) * (d * d + d_prev * d_prev) / 2.0
                    if sat_prev:
                        sat_time += tk - t_prev
                if d >= settle_r:
                    pending = True
                elif pending:
                    pending = False
                    settle = tk
                t_prev, d_prev, sat_prev = tk, d, sat
                for j in range(8):
                    final[j] = ys[j]
                n_log += 1
                ig += 1
            if ev == 1:  # fell: the fall point is the last sample
                dense(y, K, h, best, ys)
                fell_at = te
                if n_log == 0 or te > t_prev:
                    d, tau1, tau2, sat, req = signals(
                        te, ys, mct, ict, a1, a2, a3, d0, a0, sgn, kind, p, wx, wc, hg, hv
                    )
                    max_tilt = max(max_tilt, abs(ys[ALPHA]))
                    peak = max(peak, abs(tau1), abs(tau2))
                    peak_req = max(peak_req, req)
                    min_v = min(min_v, ys[OMEGA4])
                    if n_log > 0:
                        trap += (te - t_prev) * (d * d + d_prev * d_prev) / 2.0
                        if sat_prev:
                            sat_time += te - t_prev
                    else:
                        t_first, d_first = te, d
                    t_prev, d_prev = te, d
                    for j in range(8):
                        final[j] = ys[j]
                    n_log += 1
                done = True
                seg_end = True
            elif ev == 2:  # sgn(d_v) switches: restart at te with the other sign
                dense(y, K, h, best, ys)
                for j in range(8):
                    y[j] = ys[j]
                t = te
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
        if status != 0:
            done = True
    fell = not math.isnan(fell_at)
    row[0] = math.degrees(max_tilt)
    if n_log > 1 and t_prev > t_first:
        row[1] = math.sqrt(trap / (t_prev - t_first))
    else:
        row[1] = d_first
    row[2] = d_prev
    row[3] = np.nan if (fell or pending) else settle
    row[4] = peak
    row[5] = min_v
    row[6] = sat_time
    row[7] = 1.0 if fell else 0.0
    row[8] = fell_at
    row[9] = switches
    row[10] = status
    row[11] = nfev
    row[12] = peak_req


def make_kernel(digest: str) -> Any:
    """The batch kernel, a closure over ``digest`` (numba hashes closure variables into
    the cache key, so a change in any compiled source gives a new cache entry)."""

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
        settle_r: float,
    ) -> tuple[Arr, Arr]:
        _ = len(digest)  # the sources' digest is part of the cache key (see the module notes)
        n = mc.shape[0]
        table = np.empty((n, 13))
        final = np.empty((n, 8))
        a1, a2, a3, d0, a0 = outer[0], outer[1], outer[2], outer[3], outer[4]
        for i in numba.prange(n):
            m = mc[i]
            mct = (m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8], m[9], m[10])
            c = ic[i]
            ict = (c[0], c[1] != 0.0, c[2], c[3], c[4], c[5], c[6], c[7], c[8], c[9], c[10], c[11],
                   c[12], c[13], c[14], c[15], c[16])  # fmt: skip
            run_one(mct, ict, a1, a2, a3, d0, a0, kind, p, wx, wc, hg, hv, x0[i], tg, duration, rtol, atol, fall,
                    hyst, max_sw, settle_r, table[i], final[i])  # fmt: skip
        return table, final

    return kernel

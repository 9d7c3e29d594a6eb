"""The compiled integrator both kernels call (imports numba; loaded lazily).

Dormand-Prince 5(4) with the tableau, error norm (RMS over the states of ``err / (atol
+ rtol max(|y|, |y_new|))``), step-size rule (safety 0.9, factors in [0.2, 10]) and
initial step of scipy's ``RK45``; its free 4th-order dense output; events located by
bisection on that dense output; and the budget of right-hand-side evaluations
(:func:`~.settings.evaluation_budget`): a run past it stops with ``STATUS_STALLED``.

The right-hand side is a compiled function ``fun(t, y, args) -> dy/dt`` passed in
with its extra arguments ``args`` (a tuple), an event ``event(t, y, eargs) -> float``
likewise: the batch kernel passes the closed loop and the sgn(d_v) switch, the firmware
kernel the plant under a held command; each kernel compiles this module once for its
own functions.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba
import numpy as np
import numpy.typing as npt
from numba.core import cgutils
from numba.extending import intrinsic

from .tables import STATUS_OK, STATUS_STALLED, STATUS_STEP

Arr = npt.NDArray[np.float64]
F = TypeVar("F", bound=Callable[..., Any])
_njit: Any = numba.njit  # with numba's options its stubs do not list
_copy_struct: Any = cgutils.copy_struct
_null: Any = cgutils.get_null_value


def jit(func: F) -> F:
    """``func`` as a kernel's helper: compiled into the kernel that calls it, not cached on
    its own (a cached helper would not see a change in the core functions it calls), and
    callable from compiled code only (numba compiles no wrapper to call it from Python)."""
    return cast(F, _njit(func, nogil=True, no_cpython_wrapper=True, no_cfunc_wrapper=True))


def kernel_jit(func: F) -> F:
    """``func`` as a kernel: compiled once, cached on disk, called from Python only (no cfunc
    wrapper), releasing the GIL (:func:`~.batch.run_rows` runs it on threads)."""
    return cast(F, _njit(func, cache=True, nogil=True, no_cfunc_wrapper=True))


inline = numba.njit(nogil=True, inline="always")
"""The kernels' thin layers (a wrapper, a function with one call site): their code is
inlined where they are called, before typing, so that they are not compiled on their own.

numba compiles every compiled function it calls into a library of its own, links into it
the libraries of the functions it calls, optimises the whole and emits its machine code;
a layer that is a function of its own thus costs the compilation of everything below it
once more. Functions called from several places (the right-hand side, the dense output,
the reference) stay functions, compiled once each."""


@intrinsic
def _borrowed(typingctx: Any, arr: Any) -> Any:
    """``arr`` as a view that is not reference-counted (no meminfo, as the arrays numba's
    parallel loops hand their bodies): passing it on costs no atomic reference counting.
    Only for a view that does not outlive ``arr`` (the kernels' per-run arguments)."""

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        ary = context.make_array(arr)(context, builder, value=args[0])
        out = context.make_array(arr)(context, builder)
        _copy_struct(out, ary)
        out.meminfo = _null(out.meminfo.type)
        return out._getvalue()

    return arr(arr), codegen


borrowed = cast("Callable[[Any], Any]", _borrowed)
"""``borrowed(a)``: ``a`` as a view that is not reference-counted (see ``_borrowed``)."""


# Dormand-Prince 5(4), the tableau of scipy's RK45: stage s at t + C[s] h from
# y + h sum_q A[s, q] K[q]; the last stage is at the new point (its row of A is B, FSAL)
C = np.array([0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0])
A = np.array(
    [
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
        [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
        [19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0, 0.0, 0.0],
        [9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0, 0.0],
        [35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0],
    ]
)
E = np.array([-71.0 / 57600.0, 0.0, 71.0 / 16695.0, -71.0 / 1920.0, 17253.0 / 339200.0, -22.0 / 525.0, 1.0 / 40.0])
"""Error estimate: ``err = h sum_s E[s] K[s]`` (5th- minus 4th-order solution)."""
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
"""Dense output: ``y(t + theta h) = y + h K^T P [theta, theta^2, theta^3, theta^4]``."""
N_STAGES = C.shape[0]
LAST = N_STAGES - 1
"""The stage at the new point: ``K[LAST]`` is f(t_new, y_new), the next step's first stage."""
N_DENSE = P.shape[1]
SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0
ERROR_EXPONENT = -1.0 / 5.0
"""-1 / (error estimator order + 1), as scipy's RK45."""
EPS = float(np.finfo(float).eps)
MAX_BISECTIONS = 200


@jit
def error_norm(y: Arr, y_new: Arr, K: Arr, h: float, rtol: float, atol: float) -> float:
    """The step's error estimate, RMS-scaled by ``atol + rtol max(|y|, |y_new|)``."""
    n = y.shape[0]
    acc = 0.0
    for j in range(n):
        e = 0.0
        for s in range(N_STAGES):
            e += E[s] * K[s, j]
        e *= h
        sc = atol + max(abs(y[j]), abs(y_new[j])) * rtol
        acc += (e / sc) ** 2
    return math.sqrt(acc / n)


@jit
def advance(y: Arr, y_new: Arr, K: Arr) -> None:
    """Accept the step: ``y = y_new`` and the last stage becomes the next step's first."""
    for j in range(y.shape[0]):
        y[j] = y_new[j]
        K[0, j] = K[LAST, j]


@jit
def dense(y0: Arr, K: Arr, h: float, theta: float, out: Arr) -> None:
    """The 4th-order dense output at ``t + theta h`` of the step from (t, y0) into ``out``."""
    for j in range(y0.shape[0]):
        acc = 0.0
        for i in range(N_STAGES):
            b = 0.0
            power = theta
            for k in range(N_DENSE):
                b += P[i, k] * power
                power *= theta
            acc += K[i, j] * b
        out[j] = y0[j] + h * acc


def integrator(fun: Any) -> tuple[Any, Any, Any]:
    """``(first_stage, initial_step, step)`` for the right-hand side ``fun(t, y, args)``
    (compiled functions calling ``fun`` directly: numba cannot cache a kernel that passes a
    function as a value)."""

    @inline
    def initial_step(args: Any, t: float, y: Arr, K: Arr, t_stop: float, rtol: float, atol: float,
                     tmp: Arr) -> float:  # fmt: skip
        """scipy's ``select_initial_step`` (one extra evaluation of ``fun``) from (t, y) with
        the first stage ``K[0] = fun(t, y)`` (:func:`first_stage`), at most up to ``t_stop``."""
        n = y.shape[0]
        f0 = K[0]
        d0n = 0.0
        d1n = 0.0
        for j in range(n):
            sc = atol + abs(y[j]) * rtol
            d0n += (y[j] / sc) ** 2
            d1n += (f0[j] / sc) ** 2
        d0n = math.sqrt(d0n / n)
        d1n = math.sqrt(d1n / n)
        h0 = 1e-6 if (d0n < 1e-5 or d1n < 1e-5) else 0.01 * d0n / d1n
        h0 = min(h0, t_stop - t)
        for j in range(n):
            tmp[j] = y[j] + h0 * f0[j]
        f1 = fun(t + h0, tmp, args)
        d2n = 0.0
        for j in range(n):
            sc = atol + abs(y[j]) * rtol
            d2n += ((f1[j] - f0[j]) / sc) ** 2
        d2n = math.sqrt(d2n / n) / h0
        if d1n <= 1e-15 and d2n <= 1e-15:
            h1 = max(1e-6, h0 * 1e-3)
        else:
            h1 = (0.01 / max(d1n, d2n)) ** (1.0 / 5.0)
        return min(100.0 * h0, h1, t_stop - t)

    @inline
    def first_stage(args: Any, t: float, y: Arr, K: Arr) -> None:
        """``K[0] = fun(t, y)``: the first stage at the start of a segment (one evaluation)."""
        f = fun(t, y, args)
        for j in range(y.shape[0]):
            K[0, j] = f[j]

    @inline
    def attempt(args: Any, t: float, t_new: float, y: Arr, K: Arr, y_new: Arr, tmp: Arr) -> None:
        """One trial step from (t, y) to ``t_new`` with ``K[0] = fun(t, y)``: the other stages
        into K (N_STAGES - 1 evaluations) and the 5th-order solution into ``y_new`` (the
        last stage is evaluated there, at ``t_new`` itself)."""
        h = t_new - t
        n = y.shape[0]
        for s in range(1, N_STAGES):
            out = y_new if s == LAST else tmp
            for j in range(n):
                acc = 0.0
                for q in range(s):
                    acc += A[s, q] * K[q, j]
                out[j] = y[j] + h * acc
            f = fun(t_new if s == LAST else t + C[s] * h, out, args)
            for j in range(n):
                K[s, j] = f[j]

    @inline
    def step(args: Any, t: float, y: Arr, h: float, t_stop: float, K: Arr, y_new: Arr, tmp: Arr,
             rtol: float, atol: float, nfev: int, max_nfev: int) -> tuple[int, float, float, float, int]:  # fmt: skip
        """One accepted step from (t, y), trying ``h`` first, never past ``t_stop``.

        Returns ``(status, t_new, h, h_next, nfev)``: the step taken is (t, t_new] of size h
        (``y_new`` and the stages K filled), ``h_next`` the next step's trial size, ``nfev``
        the evaluations counted so far; ``status`` is STATUS_STEP when the step size falls
        below round-off and STATUS_STALLED when ``nfev`` passes ``max_nfev``.
        """
        while True:
            min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
            if h < min_step:
                return STATUS_STEP, t, h, h, nfev
            t_new = min(t + h, t_stop)
            h = t_new - t
            attempt(args, t, t_new, y, K, y_new, tmp)
            nfev += N_STAGES - 1
            if nfev > max_nfev:
                return STATUS_STALLED, t, h, h, nfev
            en = error_norm(y, y_new, K, h, rtol, atol)
            if en < 1.0:
                factor = MAX_FACTOR if en == 0.0 else min(MAX_FACTOR, SAFETY * en**ERROR_EXPONENT)
                return STATUS_OK, t_new, h, h * factor, nfev
            h = h * max(MIN_FACTOR, SAFETY * en**ERROR_EXPONENT)

    return first_stage, initial_step, step


def locator(event: Any) -> Any:
    """``locate(eargs, t, y, K, h, g0, ys) -> theta`` for the event ``event(t, y, eargs)``."""

    @inline
    def locate(eargs: Any, t: float, y: Arr, K: Arr, h: float, g0: float, ys: Arr) -> float:
        """theta in (0, 1]: where ``event`` on the step's dense output first leaves the side of
        ``g0`` (its value at t; a zero counts as left), by bisection down to round-off."""
        lo, hi = 0.0, 1.0
        glo = g0
        for _ in range(MAX_BISECTIONS):
            mid = 0.5 * (lo + hi)
            if mid <= lo or mid >= hi:
                break
            dense(y, K, h, mid, ys)
            gm = event(t + mid * h, ys, eargs)
            if (gm >= 0.0) == (glo >= 0.0) and gm != 0.0:
                lo = mid
                glo = gm
            else:
                hi = mid
            if (hi - lo) * h <= 4.0 * EPS * max(1.0, abs(t)):
                break
        return hi

    return locate

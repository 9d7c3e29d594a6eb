"""Expected values for the tests, computed without balbot's own analysis.

Used where a test checks a number that balbot prints (a margin of the example robot, a
time-scale separation): the number comes from here, never copied from balbot's output.

* the example robot and its settings are read from ``examples/robot.toml`` with tomllib
  (not balbot's config reader);
* the tilt plant is eq. (31) built from the printed equation (not ``linearize``), the
  gains come from python-control's ``place`` (not eq. 39);
* margins come from python-control (``stability_margins``, ``c2d``, ``evalfr``) and
  from eigenvalues of the closed loop, closed forms where there are some.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import control
import numpy as np
from scipy.linalg import expm
from scipy.optimize import brentq

from balbot_cli.model import RobotParams

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "robot.toml"


@cache
def example_toml() -> dict[str, Any]:
    """``examples/robot.toml`` as plain TOML data (the built-in default config)."""
    with open(EXAMPLE, "rb") as fh:
        return tomllib.load(fh)


def example_robot() -> RobotParams:
    """The ``[robot]`` table of the example."""
    return RobotParams(**example_toml()["robot"])


def eq31_state_space(p: RobotParams) -> tuple[np.ndarray, np.ndarray]:
    """A, B of eq. (31), states [alpha, alpha', v], input u2, from the printed equation:
    ``M0 [alpha'', v']^T = [m0 l g alpha, 0]^T + [-1, 1/r]^T u2``."""
    M0 = np.array([[p.Jy + p.m0 * p.l**2, p.m0 * p.l], [p.m0 * p.l, p.m0 + 3 * p.mw]])
    grav = np.linalg.solve(M0, [p.m0 * p.l * p.g, 0.0])
    inp = np.linalg.solve(M0, [-1.0, 1.0 / p.r])
    A = np.array([[0.0, 1.0, 0.0], [grav[0], 0.0, 0.0], [grav[1], 0.0, 0.0]])
    return A, np.array([[0.0], [inp[0]], [inp[1]]])


@dataclass(frozen=True)
class TiltMargins:
    """Margins of the example's tilt loop broken at u2 (dB, degrees, s)."""

    gain_margin_db: float | None  # upper; None: no upper limit
    gain_margin_lower_db: float | None  # lower; None: no lower limit
    phase_margin_deg: float


@cache
def example_tilt_margins(sample_time: float | None = None) -> TiltMargins:
    """Margins of ``L = K (sI - A)^-1 B`` for the example robot and poles, K from
    ``control.place``; with ``sample_time`` the ZOH loop ``control.c2d(L, Ts)`` (no delay).

    Gain margins are the gains ``kappa`` at which the closed loop ``A - kappa B K`` reaches
    the stability boundary (eigenvalues; the sampled upper one is also ``-1 / L(-1)``
    from ``control.evalfr``: the phase crossover at the Nyquist frequency); the phase
    margin is python-control's ``stability_margins``.
    """
    A, B = eq31_state_space(example_robot())
    K = control.place(A, B, example_toml()["controller"]["inner"]["poles"])
    L = control.ss(A, B, K, 0.0)
    if sample_time is not None:
        L = control.c2d(L, sample_time, "zoh")

    def distance(kappa: float) -> float:  # > 0: unstable
        ev = np.linalg.eigvals(L.A - kappa * (L.B @ L.C))
        return float(np.max(np.abs(ev)) - 1.0) if L.isdtime() else float(np.max(ev.real))

    assert distance(1.0) < 0, "the example's closed loop is stable"
    lower = brentq(distance, 1e-3, 1.0, xtol=1e-14) if distance(1e-3) > 0 else None
    upper = brentq(distance, 1.0, 1e3, xtol=1e-14) if distance(1e3) > 0 else None
    if upper is not None and L.isdtime():
        L_nyquist = complex(control.evalfr(L, -1.0))  # z = -1: w = pi / Ts
        assert abs(L_nyquist.imag) < 1e-12 and math.isclose(-1.0 / L_nyquist.real, upper, rel_tol=1e-9)
    _, pm, *_ = control.stability_margins(L)
    db = lambda k: None if k is None else 20.0 * math.log10(k)  # noqa: E731
    return TiltMargins(gain_margin_db=db(upper), gain_margin_lower_db=db(lower), phase_margin_deg=float(pm))


def yaw_margins(k: float) -> tuple[float, float]:
    """``(phase margin deg, delay margin s)`` of the yaw loop ``L = k / s`` in closed form:
    ``|L(j w)| = 1`` at ``w = k`` with phase -90 deg, so 90 deg and ``(pi / 2) / k``."""
    return 90.0, math.pi / 2 / k


def outer_rate_closed_form(a1: float, a2: float, a3: float, d0: float, v_r: float, a0: float = 0.0) -> float:
    """Fastest decay rate of the outer loop, 1/s: ``max(a1 + a0, a2, -Re s)`` over the roots of
    ``s^2 + a3 s + (2/pi) a2 |v_r| / d0`` by the quadratic formula (``-a3/2`` for a complex pair);
    the definition is derived numerically from the outer law in ``tests/test_separation.py``."""
    q = 2.0 / math.pi * a2 * abs(v_r) / d0
    disc = a3 * a3 / 4.0 - q
    fast = a3 / 2.0 + math.sqrt(disc) if disc >= 0 else a3 / 2.0
    return max(a1 + a0, a2, fast)


def example_outer_rate() -> float:
    """:func:`outer_rate_closed_form` for the example's outer gains at its ``line`` speed."""
    d = example_toml()
    o = d["controller"]["outer"]
    speed = d["scenarios"]["line"]["speed"]
    return outer_rate_closed_form(o["a1"], o["a2"], o["a3"], o["d0"], speed)


def _hold(A: np.ndarray, B: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """``(e^{A t}, int_0^t e^{A s} ds B)`` from one matrix exponential (Van Loan)."""
    n, m = A.shape[0], np.atleast_2d(B.T).shape[0]
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A * t, np.reshape(B, (n, m)) * t
    E = expm(M)
    return E[:n, :n], E[:n, n:]


def zoh_delay_loop(A: np.ndarray, B: np.ndarray, K: np.ndarray, Ts: float, delay: float) -> control.StateSpace:
    """The loop ``u -> K x`` of the plant (A, B) behind a ZOH of period ``Ts`` and an input
    delay ``delay = m Ts + f`` (0 <= f < Ts), as a discrete python-control system.

    Over one period the plant sees ``u[k-m-1]`` for the first ``f`` seconds and ``u[k-m]``
    for the remaining ``Ts - f``: ``x[k+1] = Phi x[k] + Gb u[k-m] + Ga u[k-m-1]`` with
    ``Gb = Gamma(Ts - f)`` and ``Ga = Phi(Ts - f) Gamma(f)``; the past inputs are a shift
    register in the state. Built here from the definition, not from balbot's ``sampled_loop``.
    """
    n = A.shape[0]
    m = math.floor(delay / Ts + 1e-9)
    f = delay - m * Ts
    Phi, _ = _hold(A, B, Ts)
    late, Gb = _hold(A, B, Ts - f)
    Ga = late @ _hold(A, B, f)[1]
    taps = [(m, Gb)] + ([(m + 1, Ga)] if f > 1e-12 * Ts else [])
    d = max(j for j, _ in taps)  # delay-register length: state n + j - 1 holds u[k - j]
    Ad, Bd, Cd = np.zeros((n + d, n + d)), np.zeros((n + d, 1)), np.zeros((1, n + d))
    Ad[:n, :n] = Phi
    for j, G in taps:
        if j == 0:
            Bd[:n] += G
        else:
            Ad[:n, n + j - 1 : n + j] += G
    if d:
        Bd[n, 0] = 1.0
        for j in range(1, d):
            Ad[n + j, n + j - 1] = 1.0
    Cd[0, :n] = np.ravel(K)
    return control.ss(Ad, Bd, Cd, 0.0, Ts)


def gain_crossovers_and_phase_margin(L: control.StateSpace, w_lo: float = 1e-4, n: int = 20_001):
    """``(crossovers rad/s, phase margin deg)`` of a discrete loop by brute force: |L| from
    ``control.evalfr`` on a log grid up to the Nyquist frequency, sign changes of ln|L|
    refined by brentq (to 1e-14 relative), PM the smallest ``|arg(-L)|`` there.

    (python-control's ``stability_margins`` misses crossovers of some sampled loops with
    slow poles, hence the brute force.)
    """
    Ts = float(L.dt)

    def ln_mag(w: float) -> float:
        return math.log(abs(complex(control.evalfr(L, np.exp(1j * w * Ts)))))

    w = np.geomspace(w_lo, math.pi / Ts * (1 - 1e-9), n)
    g = np.log(np.abs(control.frequency_response(L, w).frdata.ravel()))
    wc = [brentq(ln_mag, w[i], w[i + 1], xtol=1e-300, rtol=1e-14) for i in np.nonzero(g[:-1] * g[1:] < 0)[0]]
    pm = [abs(math.degrees(np.angle(-complex(control.evalfr(L, np.exp(1j * x * Ts)))))) for x in wc]
    return np.array(wc), min(pm)


def critical_delay_by_eigenvalues(
    A: np.ndarray, B: np.ndarray, K: np.ndarray, Ts: float, delay: float, guess: float
) -> float:
    """The smallest extra input delay (s) that destabilises the ZOH loop of :func:`zoh_delay_loop`,
    by the eigenvalues of the rebuilt loop: a scan in steps of Ts/16 from 0 to two samples beyond
    ``guess``, then bisection to 1e-13 s. One state per sample of delay: for short margins only."""

    def unstable(tau: float) -> bool:
        L = zoh_delay_loop(A, B, K, Ts, delay + tau)
        return bool(np.max(np.abs(np.linalg.eigvals(L.A - L.B @ L.C))) >= 1.0)

    assert not unstable(0.0), "stable without extra delay"
    step = Ts / 16
    lo, hi = 0.0, None
    for k in range(1, math.ceil((guess + 2 * Ts) / step) + 1):
        if unstable(k * step):
            hi = k * step
            break
        lo = k * step
    assert hi is not None, "no destabilising delay up to two samples beyond the guess"
    while hi - lo > 1e-13:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
    return hi


def on_the_boundary(A: np.ndarray, B: np.ndarray, K: np.ndarray, Ts: float, delay: float, w: float) -> complex:
    """``1 + L(e^{j w Ts})`` of the ZOH loop with ``delay`` (python-control's ``evalfr``): zero when a
    closed-loop pole sits on the unit circle at w. Whole samples of the delay as ``z^-m``."""
    m = math.floor(delay / Ts + 1e-9)
    L = zoh_delay_loop(A, B, K, Ts, delay - m * Ts)
    z = np.exp(1j * w * Ts)
    return complex(1.0 + complex(control.evalfr(L, z)) * z ** (-m))

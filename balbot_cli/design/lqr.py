"""Linear-quadratic design of the tilt/velocity law (eq. 32) on the model of eq. (31).

Notes
-----
Eq. (31) is ``x' = A x + B u2`` for ``x = [alpha, alpha', v]`` (rad, rad/s, m/s). The law
of eq. (32) in its expanded form (``docs/errata.md``, item 6),
``u2 = -k11 alpha' - k10 alpha + k20 (v_d - v)``, is the state feedback
``u2 = -K (x - [0, 0, v_d])`` with ``K = [k10, k11, k20]`` (A's v column is zero, so the
regulation problem about any constant v_d is the one about v = 0). LQR minimises::

    J = integral of  q_alpha alpha^2 + q_alpha_dot alpha'^2 + q_v (v - v_d)^2 + r u2^2  dt

and gives ``K = B^T P / r`` with P the stabilising solution of the continuous algebraic
Riccati equation ``A^T P + P A - P B B^T P / r + Q = 0``, ``Q = diag(q)``
(:func:`scipy.linalg.solve_continuous_are`). ``q_v > 0`` is needed: v is a pure
integrator of eq. (31) that is unobservable from alpha and alpha' alone (the Riccati
equation then has no stabilising solution).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..controller import InnerGains
from ..errors import DesignError
from ..model import RobotParams, linearize

__all__ = ["LqrDesign", "LqrWeights", "check_lqr_weights", "lqr_design"]


@dataclass(frozen=True, kw_only=True)
class LqrWeights:
    """Weights of the LQR cost on eq. (31)'s states and on u2.

    Attributes
    ----------
    q : tuple of float
        ``(q_alpha, q_alpha_dot, q_v)``: weights on alpha^2 (1/rad^2), alpha'^2
        (s^2/rad^2) and (v - v_d)^2 (s^2/m^2), in cost units per second; ``q_alpha,
        q_alpha_dot >= 0``, ``q_v > 0``.
    r : float
        Weight on u2^2 (1/(N m)^2), > 0.
    """

    q: tuple[float, float, float]
    r: float

    def text(self) -> str:
        """``q = [..], r = ..`` as a reader writes it."""
        return "q = [" + ", ".join(f"{v:g}" for v in self.q) + f"], r = {self.r:g}"


def check_lqr_weights(q: tuple[float, ...], r: float) -> LqrWeights:
    """Validate LQR weights; ``ValueError`` saying what is expected otherwise."""
    q = tuple(float(v) for v in q)
    r = float(r)
    if len(q) != 3:
        raise ValueError(f"expected three state weights [q_alpha, q_alpha_dot, q_v], got {len(q)}")
    if not all(math.isfinite(v) for v in (*q, r)):
        raise ValueError("weights must be finite")
    if q[0] < 0 or q[1] < 0:
        raise ValueError("q_alpha and q_alpha_dot must be >= 0")
    if q[2] <= 0:
        raise ValueError("q_v must be > 0 (v is unobservable from alpha and alpha': no stabilising solution)")
    if r <= 0:
        raise ValueError("r (the weight on u2) must be > 0")
    return LqrWeights(q=(q[0], q[1], q[2]), r=r)


@dataclass(frozen=True, kw_only=True)
class LqrDesign:
    """An LQR design of the tilt/velocity law.

    Attributes
    ----------
    weights : LqrWeights
        The weights used.
    gains : InnerGains
        k10, k11, k20 of eq. (32).
    riccati : numpy.ndarray, shape (3, 3)
        P, the stabilising solution of the Riccati equation.
    residual : float
        ``max |A^T P + P A - P B B^T P / r + Q|`` over ``max(1, max |Q|, max |A^T P|)``.
    poles : numpy.ndarray of complex
        Eigenvalues of ``A - B K``, 1/s.
    """

    weights: LqrWeights
    gains: InnerGains
    riccati: np.ndarray
    residual: float
    poles: np.ndarray


def lqr_design(robot: RobotParams, weights: LqrWeights) -> LqrDesign:
    """LQR gains of eq. (32) for the tilt/velocity model of eq. (31).

    Parameters
    ----------
    robot : RobotParams
        Robot.
    weights : LqrWeights
        State and input weights (see :func:`check_lqr_weights`).

    Returns
    -------
    LqrDesign
        Gains ``K = B^T P / r = [k10, k11, k20]``, P, the Riccati residual and the poles.

    Raises
    ------
    DesignError
        When the Riccati equation has no stabilising solution for these weights.
    """
    from scipy.linalg import solve_continuous_are

    A, B = linearize(robot)
    Q = np.diag(np.asarray(weights.q, dtype=float))
    R = np.array([[float(weights.r)]])
    try:
        P = solve_continuous_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(f"LQR {weights.text()}: the Riccati equation has no stabilising solution ({exc})") from None
    K = (B.T @ P / weights.r)[0]
    if not np.all(np.isfinite(K)):
        raise DesignError(f"LQR {weights.text()}: the Riccati solution is not finite")
    Acl = A - B @ K[None, :]
    poles = np.linalg.eigvals(Acl)
    # a pole at round-off distance from the axis is the undetectable mode, not a stable one
    marginal = poles.real >= -1e-9 * max(1.0, float(np.max(np.abs(poles))))
    if np.any(marginal):
        worst = complex(poles[np.argmax(poles.real)])
        raise DesignError(
            f"LQR {weights.text()}: the Riccati solution does not stabilise the loop "
            f"(pole {worst.real:.3g}{worst.imag:+.3g}j 1/s)"
        )
    res = A.T @ P + P @ A - P @ B @ B.T @ P / weights.r + Q
    scale = max(1.0, float(np.max(np.abs(Q))), float(np.max(np.abs(A.T @ P))))
    P = P.copy()
    P.setflags(write=False)
    poles = poles[np.argsort(-poles.real, kind="stable")]
    poles.setflags(write=False)
    return LqrDesign(
        weights=weights,
        gains=InnerGains(k10=float(K[0]), k11=float(K[1]), k20=float(K[2])),
        riccati=P,
        residual=float(np.max(np.abs(res))) / scale,
        poles=poles,
    )

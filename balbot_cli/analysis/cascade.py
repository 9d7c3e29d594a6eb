"""The whole cascade linearised about steady tracking of a straight line.

Cascade (:func:`cascade_analysis`): the whole nonlinear closed loop (outer law of eqs.
23-25, inner laws 27-29 and 32, model of eq. 12) linearised exactly about steady
tracking of a straight line at the reference speed (:mod:`.cascade_jacobian`, derived
term by term and checked against central differences of the nonlinear code), in error
coordinates ``(along-track error, cross-track error, heading error, alpha, alpha',
v - v_r, theta')``. Under the paper's outer law the along-track error gets no linear
feedback (``e1 = w1(d) sgn(d_v) d`` is quadratic in d near d = 0), so its column of the
Jacobian is exactly zero and one eigenvalue is exactly zero: that mode is marginal in
the linearisation and is reported as such.

Along-track term (:func:`along_track_eigenvalues`): with ``v_d = v_r + a1 e1 + a0 d_v``
the along-track error e_a (= -d_v to first order) and the tilt/velocity states of eq.
(31) form a closed subsystem of the linearisation (the yaw and cross-track states do not
enter it to first order)::

    e_a' = v - v_r,   [alpha, alpha', v]' = A x + B u2,
    u2 = -k10 alpha - k11 alpha' + k20 (v_r - a0 e_a - v)              (32)

whose characteristic polynomial is ``s p(s) + a0 q(s)`` with ``p`` the inner loop's, eq.
(33), and ``q(s)/p(s) = T(s)`` the closed inner loop from v_d to v. ``T(0) = 1`` (at rest
in steady state u2 = 0, so v = v_d), so the zero eigenvalue of the paper's law moves to
``-a0 + O(a0^2)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..controller import ControlLaw, InnerGains, control_torques
from ..design import Separation, time_scale_separation
from ..model import RobotParams, dynamics, linearize
from ..reference import line_reference
from .cascade_jacobian import CASCADE_STATES, cascade_matrices
from .kernel import STAB_TOL, Loop, _ro
from .margins import LoopAnalysis, analyze_loop

__all__ = [
    "ALONG_TRACK_STATES",
    "CASCADE_STATES",
    "CascadeAnalysis",
    "along_track_eigenvalues",
    "along_track_matrix",
    "cascade_analysis",
]


@dataclass(frozen=True, kw_only=True)
class CascadeAnalysis:
    """Linearisation of the whole cascade about steady tracking of a straight line.

    Attributes
    ----------
    available : bool
        False for a line at rest (no heading to track).
    reason : str
        Why it is not available, or a one-line summary.
    speed : float
        Reference speed of the line, m/s.
    states : tuple of str
        Names of the error coordinates.
    jacobian : numpy.ndarray, shape (7, 7)
        d(error rate)/d(error), exact (:func:`~.cascade_jacobian.cascade_matrices`).
    eigenvalues : numpy.ndarray of complex
        Its eigenvalues, 1/s, sorted by real part (descending).
    marginal : numpy.ndarray of complex
        The marginal modes: eigenvalues with ``|Re| <= 1e-9`` x the cascade's frequency
        scale (the geometric mean of its nonzero eigenvalue magnitudes). Under the
        paper's law the along-track mode, exactly zero.
    inner_poles, outer_poles : numpy.ndarray of complex
        Eigenvalues dominated by the inner-loop states (alpha, alpha', v - v_r, theta')
        and by the outer-loop states (the three tracking errors): the two time scales
        coupled.
    separation : float or None
        The time-scale separation of the design, ``time_scale.ratio`` (the one
        definition, :func:`~balbot_cli.design.time_scale_separation`: the slowest inner
        pole of eqs. 30 and 33 over the fastest rate of the outer loop with an ideal
        inner loop, at this speed); not a ratio of the coupled eigenvalues, which are
        :attr:`inner_poles` and :attr:`outer_poles`. ``None`` when it is infinite
        (an outer rate of zero).
    time_scale : Separation or None
        That separation with its inner and outer rates.
    broken_loops : tuple of Loop
        The cascade broken at u1 and at u2 (every other loop, the outer one included,
        closed), on the six states other than the along-track error, which feeds nothing
        back to first order (all seven with ``a0 > 0``).
    loops : tuple of LoopAnalysis
        Loop-at-a-time analysis (margins, poles) of :attr:`broken_loops`; computed on
        first read, then kept (``balbot check`` never reads it).
    along_track_coupling : float or None
        Largest entry of the along-track column of the Jacobian below its first row
        (exactly zero under the paper's law; ``a0 k20`` times the tilt plant's input
        column with the along-track term), 1/s and similar units.
    along_track_gain : float
        The outer law's along-track gain a0, 1/s (0: the paper's law).
    along_track_mode : complex or None
        The eigenvalue of the along-track mode (the one the along-track error participates
        in most), 1/s.
    along_track_predicted : complex or None
        That mode as predicted by :func:`along_track_eigenvalues` from eq. (31), 1/s.
    input_matrix : numpy.ndarray, shape (7, 2)
        d(error rate)/d(u1, u2) for torques added at the plant inputs, so that the
        cascade with both inputs broken is ``J + B K``.
    feedback : numpy.ndarray, shape (2, 7)
        K with ``(u1, u2) = -K e`` of the controller, linearised.
    """

    available: bool
    reason: str
    speed: float = 0.0
    states: tuple[str, ...] = ()
    jacobian: np.ndarray = field(default_factory=lambda: _ro(np.zeros((0, 0))))
    eigenvalues: np.ndarray = field(default_factory=lambda: _ro(np.zeros(0, complex)))
    marginal: np.ndarray = field(default_factory=lambda: _ro(np.zeros(0, complex)))
    inner_poles: np.ndarray = field(default_factory=lambda: _ro(np.zeros(0, complex)))
    outer_poles: np.ndarray = field(default_factory=lambda: _ro(np.zeros(0, complex)))
    separation: float | None = None
    time_scale: Separation | None = None
    broken_loops: tuple[Loop, ...] = ()
    along_track_coupling: float | None = None
    along_track_gain: float = 0.0
    along_track_mode: complex | None = None
    along_track_predicted: complex | None = None
    input_matrix: np.ndarray = field(default_factory=lambda: _ro(np.zeros((0, 2))))
    feedback: np.ndarray = field(default_factory=lambda: _ro(np.zeros((2, 0))))

    @cached_property
    def loops(self) -> tuple[LoopAnalysis, ...]:
        """Margins and poles of :attr:`broken_loops` (:func:`~.margins.analyze_loop`), on first read."""
        return tuple(analyze_loop(lp) for lp in self.broken_loops)


ALONG_TRACK_STATES: tuple[str, ...] = ("along-track error, m", "alpha, rad", "alpha', rad/s", "v - v_r, m/s")


def along_track_matrix(robot: RobotParams, gains: InnerGains, a0: float) -> np.ndarray:
    """System matrix of the along-track subsystem of the linearised cascade.

    Parameters
    ----------
    robot : RobotParams
        Robot (eq. 31).
    gains : InnerGains
        k10, k11, k20 of eq. (32).
    a0 : float
        Along-track gain, 1/s.

    Returns
    -------
    numpy.ndarray, shape (4, 4)
        ``M`` with ``z' = M z`` for ``z`` = :data:`ALONG_TRACK_STATES` (m, rad, rad/s,
        m/s): ``e_a' = v - v_r`` and eq. (31) closed by eq. (32) with
        ``v_d = v_r - a0 e_a``.
    """
    A, B = linearize(robot)
    K = gains.as_array()[None, :]
    M = np.zeros((4, 4))
    M[0, 3] = 1.0
    M[1:, 1:] = A - B @ K
    M[1:, 0] = -float(a0) * gains.k20 * B[:, 0]
    return M


def along_track_eigenvalues(robot: RobotParams, gains: InnerGains, a0: float) -> tuple[complex, np.ndarray]:
    """Where the along-track term puts the cascade's zero eigenvalue (and the inner poles).

    Parameters
    ----------
    robot : RobotParams
        Robot (eq. 31).
    gains : InnerGains
        k10, k11, k20 of eq. (32).
    a0 : float
        Along-track gain, 1/s.

    Returns
    -------
    along : complex
        The along-track mode, 1/s: the eigenvalue of :func:`along_track_matrix` in which
        the along-track error participates most; 0 for ``a0 = 0`` and ``-a0 + O(a0^2)``
        for small ``a0``.
    eigenvalues : numpy.ndarray of complex, shape (4,)
        All four eigenvalues (the other three are the inner poles of eq. 33, moved by a0),
        sorted by real part (descending).
    """
    M = along_track_matrix(robot, gains, a0)
    ev, vec = np.linalg.eig(M)
    order = np.argsort(-ev.real, kind="stable")
    ev, vec = ev[order], vec[:, order]
    part = np.abs(vec * np.linalg.pinv(vec).T)
    return _upper(complex(ev[int(np.argmax(part[0]))])), _ro(ev, complex)


def _upper(z: complex) -> complex:
    """The member with Im >= 0 of a conjugate pair (a pair's participation is shared)."""
    return z.conjugate() if z.imag < 0 else z


def cascade_analysis(
    law: ControlLaw,
    speed: float,
    heading: float = 0.0,
    *,
    source: str = "given",
) -> CascadeAnalysis:
    """Linearise the whole closed loop about steady tracking of a straight line.

    The nonlinear closed loop (:func:`~balbot_cli.controller.control_torques` driving
    :func:`~balbot_cli.model.dynamics`) is written in error coordinates relative to the
    reference point of :func:`~balbot_cli.reference.line_reference`: along-track error
    ``(p - p_r) . t_r``, cross-track error ``(p - p_r) . n_r`` (m; t_r the line
    direction, n_r its left normal), heading error ``theta - theta_r`` (rad), alpha
    (rad), alpha' (rad/s), ``v - v_r`` (m/s) and theta' (rad/s). These error dynamics
    do not depend on time for a line, so their Jacobian at zero error (exact:
    :func:`~.cascade_jacobian.cascade_matrices`) has constant eigenvalues. The
    nonlinear code is evaluated once, at zero error, for the equilibrium residual.

    Parameters
    ----------
    law : ControlLaw
        Robot and controller.
    speed : float
        Reference speed of the line, m/s.
    heading : float, default 0
        Direction of the line, rad (the result does not depend on it).
    source : str
        Where the speed comes from, for the summary line.

    Returns
    -------
    CascadeAnalysis
        ``available=False`` with the reason for a line at rest. Under the paper's law
        (``a0 = 0``) the along-track error has no linear feedback (``e1 = w1(d) sgn(d_v)
        d`` is quadratic in d), so one eigenvalue is exactly zero: it is listed in
        ``marginal``, not hidden, and the along-track error is left out of the broken
        loops (it feeds nothing back). With an along-track gain ``a0 > 0`` that mode is
        an ordinary one (near ``-a0``) and the along-track error is kept in them.
    """
    v_r, th_r = float(speed), float(heading)
    if v_r == 0.0:
        return CascadeAnalysis(available=False, reason="a line at rest has no heading: choose a non-zero speed")
    p = law.robot
    n = len(CASCADE_STATES)
    J, Bu, K = cascade_matrices(law, v_r)
    residual = _equilibrium_residual(law, v_r, th_r)
    ev, vec = np.linalg.eig(J)
    order = np.argsort(-ev.real, kind="stable")
    ev, vec = ev[order], vec[:, order]
    left = np.linalg.pinv(vec)
    part = np.abs(vec * left.T)  # participation factors: part[k, i] of state k in mode i
    outer_share = part[:3].sum(axis=0) / part.sum(axis=0)
    marginal = _marginal(ev)
    i_along = int(np.argmax(part[0]))
    a0 = float(law.outer.a0)
    outer_mask = outer_share > 0.5
    inner = ev[~outer_mask]
    outer = ev[outer_mask]
    sep = time_scale_separation(p, law.gains, law.yaw.k, law.outer, v_r)
    # loop-at-a-time margins of the cascade; under the paper's law the along-track error
    # feeds nothing back (its Jacobian column is zero), so it is dropped from these loops;
    # with a0 > 0 it is a state of the loop like the others
    keep = np.arange(1, n) if a0 == 0.0 else np.arange(n)
    loops = []
    for j, (name, what) in enumerate((("u1", "yaw input u1"), ("u2", "tilt/velocity input u2"))):
        A_open = J + np.outer(Bu[:, j], K[j])
        loops.append(
            Loop(
                name=f"cascade-{name}",
                description=f"whole cascade (outer + inner loops, model) broken at the {what}, others closed",
                A=A_open[np.ix_(keep, keep)],
                B=Bu[keep, j],
                C=K[j, keep],
            )
        )
    reason = (
        f"straight line at v_r = {v_r:g} m/s ({source}), heading {math.degrees(th_r):g} deg; "
        f"{int(np.sum(marginal))} marginal (zero to first order) mode(s); "
        f"equilibrium residual {residual:.1e}"
    )
    return CascadeAnalysis(
        available=True,
        reason=reason,
        speed=v_r,
        states=CASCADE_STATES,
        jacobian=_ro(J),
        eigenvalues=_ro(ev, complex),
        marginal=_ro(ev[marginal], complex),
        inner_poles=_ro(inner, complex),
        outer_poles=_ro(outer, complex),
        separation=sep.ratio if math.isfinite(sep.ratio) else None,
        time_scale=sep,
        broken_loops=tuple(loops),
        along_track_coupling=float(np.max(np.abs(J[1:, 0]))),
        along_track_gain=a0,
        along_track_mode=_upper(complex(ev[i_along])),
        along_track_predicted=along_track_eigenvalues(p, law.gains, a0)[0],
        input_matrix=_ro(Bu),
        feedback=_ro(K),
    )


def _marginal(ev: np.ndarray) -> np.ndarray:
    """Which eigenvalues (1/s) are marginal: ``|Re| <= 1e-9`` x the frequency scale (x |ev| if faster).

    The scale is the geometric mean of the nonzero eigenvalue magnitudes, as for a loop
    (:func:`~.kernel.stability_tolerance`).
    """
    mags = np.abs(ev)
    mags = mags[mags > 1e-12 * max(float(mags.max(initial=0.0)), 1e-300)]
    scale = float(np.exp(np.mean(np.log(mags)))) if mags.size else 1.0
    out: np.ndarray = np.abs(ev.real) <= STAB_TOL * scale * np.maximum(1.0, np.abs(ev) / scale)
    return out


def _equilibrium_residual(law: ControlLaw, speed: float, heading: float) -> float:
    """Largest error rate of the nonlinear closed loop at zero error on the line (0: an equilibrium)."""
    p = law.robot
    r0 = line_reference((0.0, 0.0), heading, speed)(0.0)
    th_ref = float(r0.theta)  # atan2 of the velocity: heading, or heading + pi for speed < 0
    tr = np.array([math.cos(th_ref), math.sin(th_ref)])
    nr = np.array([-tr[1], tr[0]])
    half = p.b * th_ref / (2.0 * p.r)
    state = np.array([r0.pos[0], r0.pos[1], half, -half, 0.0, 0.0, float(np.dot(r0.vel, tr)), 0.0])
    ds = dynamics(state, control_torques(state, r0, law).tau, p)
    dp = ds[:2] - r0.vel
    rate = np.array([dp @ tr, dp @ nr, ds[7] - r0.theta_dot, ds[4], ds[5], ds[6] - float(r0.acc @ tr), ds[7]])
    return float(np.max(np.abs(rate)))

"""Independent derivation of the robot's equations of motion from 3-D geometry.

Used by the tests only. Nothing here is taken from the paper's eqs. (6)-(12): the
kinetic energy is built from rotation matrices and body/wheel inertia tensors, the
no-slip constraints from the velocity of each wheel's contact point, and the equations
of motion by Lagrange's equations with multipliers, projected onto the null space of
the constraints (Maggi's form), which eliminates the multipliers.

Generalised coordinates ``q = (x, y, theta, alpha, phi1, phi2)`` keep the heading as a
coordinate of its own, so even the holonomic constraint of eq. (4) is re-derived.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import sympy as sp


def _rz(a: sp.Expr) -> sp.Matrix:
    return sp.Matrix([[sp.cos(a), -sp.sin(a), 0], [sp.sin(a), sp.cos(a), 0], [0, 0, 1]])


def _ry(a: sp.Expr) -> sp.Matrix:
    return sp.Matrix([[sp.cos(a), 0, sp.sin(a)], [0, 1, 0], [-sp.sin(a), 0, sp.cos(a)]])


def _omega_body(R: sp.Matrix, t: sp.Symbol) -> sp.Matrix:
    """Angular velocity in body coordinates, from the skew matrix R^T R'."""
    W = (R.T * R.diff(t)).applyfunc(sp.simplify)
    return sp.Matrix([W[2, 1], W[0, 2], W[1, 0]])


@lru_cache(maxsize=1)
def derive():
    """Return lambdified functions for the constrained equations of motion.

    Returns
    -------
    dict
        ``accel(q, nu, tau, p) -> nu'`` with ``nu = (alpha', v, theta')``, and
        ``constraint(q) -> A`` (contact-point velocity rows), ``energy(q, qd, p)``.
    """
    t = sp.Symbol("t")
    m0, mw, Jx, Jy, Jz, l, r, b, g = sp.symbols("m0 mw Jx Jy Jz l r b g", positive=True)
    names = ["x", "y", "theta", "alpha", "phi1", "phi2"]
    qf = [sp.Function(n)(t) for n in names]
    x, y, th, al, p1, p2 = qf

    axle = sp.Matrix([x, y, r])
    # body: yaw theta about world z, then tilt alpha about the body axle (y)
    Rb = _rz(th) * _ry(al)
    cg = axle + Rb * sp.Matrix([0, 0, l])
    vcg = cg.diff(t)
    wb = _omega_body(Rb, t)
    Ib = sp.diag(Jx, Jy, Jz)
    T = sp.Rational(1, 2) * m0 * (vcg.T * vcg)[0] + sp.Rational(1, 2) * (wb.T * Ib * wb)[0]

    Iw = sp.diag(mw * r**2 / 4, mw * r**2 / 2, mw * r**2 / 4)
    constraint_rows = []
    for phi, side in ((p1, -1), (p2, +1)):
        # wheel 1 (right) at -b/2 along the body y axis; wheel angle relative to body
        centre = axle + _rz(th) * sp.Matrix([0, side * b / 2, 0])
        Rw = _rz(th) * _ry(al + phi)
        vc = centre.diff(t)
        ww = _omega_body(Rw, t)
        T += sp.Rational(1, 2) * mw * (vc.T * vc)[0] + sp.Rational(1, 2) * (ww.T * Iw * ww)[0]
        # velocity of the material contact point: v_centre + omega x (-r e_z)
        w_world = Rw * ww
        vcontact = vc + w_world.cross(sp.Matrix([0, 0, -r]))
        constraint_rows += [vcontact[0], vcontact[1]]
    U = m0 * g * cg[2] + 2 * mw * g * r

    qs = sp.symbols("x y theta alpha phi1 phi2")
    qds = sp.symbols("xd yd thetad alphad phi1d phi2d")
    qdds = sp.symbols("xdd ydd thetadd alphadd phi1dd phi2dd")
    subs = {}
    for f, sd, sdd in zip(qf, qds, qdds, strict=True):
        subs[f.diff(t, 2)] = sdd
        subs[f.diff(t)] = sd
    subs2 = dict(zip(qf, qs, strict=True))

    def plain(e):
        return e.subs(subs).subs(subs2)

    Tp = sp.expand(sp.simplify(plain(T)))
    Up = plain(U)
    L = Tp - Up
    qv, qdv = sp.Matrix(qs), sp.Matrix(qds)
    dLdqd = sp.Matrix([sp.diff(L, v) for v in qds])
    M = dLdqd.jacobian(qdv)
    # d/dt dL/dqd = M qdd + (d dLdqd / dq) qd
    rest = dLdqd.jacobian(qv) * qdv - sp.Matrix([sp.diff(L, v) for v in qs])
    A = sp.Matrix([plain(c) for c in constraint_rows]).jacobian(qdv)
    params = (m0, mw, Jx, Jy, Jz, l, r, b, g)
    tau1, tau2 = sp.symbols("tau1 tau2")
    # generalised forces of the wheel torques (virtual work tau_i delta phi_i)
    Q = sp.Matrix([0, 0, 0, 0, tau1, tau2])
    f_M = sp.lambdify((qs, params), M, "numpy")
    f_rest = sp.lambdify((qs, qds, params), rest, "numpy")
    f_A = sp.lambdify((qs, params), A, "numpy")
    f_Q = sp.lambdify(((tau1, tau2),), Q, "numpy")
    f_E = sp.lambdify((qs, qds, params), Tp + Up - (m0 + 2 * mw) * g * r, "numpy")
    # d/dt (A qd) = A qdd + J qd with J the Jacobian of A qd with respect to q
    f_Jqd = sp.lambdify((qs, qds, params), (A * qdv).jacobian(qv) * qdv, "numpy")
    return {"M": f_M, "rest": f_rest, "A": f_A, "Q": f_Q, "E": f_E, "Jqd": f_Jqd}


def null_space(A: np.ndarray) -> np.ndarray:
    """Orthonormal basis of the null space of A (SVD)."""
    _, s, vt = np.linalg.svd(A)
    rank = int(np.sum(s > 1e-12 * max(1.0, s[0])))
    return vt[rank:].T


def constrained_acceleration(q, qd, tau, p) -> np.ndarray:
    """Generalised accelerations qdd of the constrained system at (q, qd).

    Solves ``M qdd + rest = Q + A^T lambda`` together with ``A qdd + J qd = 0``, the
    time derivative of the constraint ``A(q) qd = 0``. The two lateral rows coincide
    (rank 3 of 4), so the KKT system is solved in the least-squares sense; its qdd part
    is unique.
    """
    f = derive()
    M = np.array(f["M"](q, p), dtype=float)
    rest = np.array(f["rest"](q, qd, p), dtype=float).ravel()
    A = np.array(f["A"](q, p), dtype=float)
    Q = np.array(f["Q"](tau), dtype=float).ravel()
    Jqd = np.array(f["Jqd"](q, qd, p), dtype=float).ravel()
    n, m = M.shape[0], A.shape[0]
    K = np.zeros((n + m, n + m))
    K[:n, :n] = M
    K[:n, n:] = -A.T
    K[n:, :n] = A
    rhs = np.concatenate([Q - rest, -Jqd])
    sol = np.linalg.lstsq(K, rhs, rcond=None)[0]
    return sol[:n]

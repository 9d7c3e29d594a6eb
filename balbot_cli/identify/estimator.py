"""Levenberg-Marquardt over shooting segments, with the segments' initial states eliminated.

The unknowns are the coordinates ``g`` shared by every segment (the fitted keys of
:mod:`.keys`, then each log's own sensor nuisances) and one initial state ``z_s`` per
segment (:data:`.segments.N_Z`). The residual of a sample is (predicted - measured) / sd
of its channel. With ``A_s = d r_s / d z_s`` and ``B_s = d r_s / d g``, the normal
equations are block-arrow shaped; the step eliminates every ``z_s`` (the Schur
complement)::

    S = sum_s (B_s' B_s - B_s' A_s (A_s' A_s)^-1 A_s' B_s)

which, undamped, is also the Fisher information of ``g`` with the initial states profiled
out. Derivatives: finite differences (central) of the compiled predictor for the robot
keys and the dynamic initial states, exact for the additive ones (the wheel angles'
starts, offsets, biases).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import NumericalError
from ..model import RobotParams, model_constants
from .keys import SENSOR_KEYS, SENSOR_SCALE, SensorNuisances, apply_keys
from .segments import N_Z, Segments, initial_guess, predict_states

__all__ = ["Fit", "LogProblem", "Problem", "fisher", "fit_problem"]

FD_STEP = 1e-4
"""Central-difference step: a robot key's log (1e-4 relative) and the initial states (rad, rad/s, m/s)."""
MAX_KEY_STEP = 0.5
"""Largest change of a key's coordinate in one step (a factor e^0.5 for a robot key)."""

# channel positions (Telemetry.channels), the same as the kernel's outputs they come from
# (alpha, omega3, phi1, phi2, omega5: segments.predict_states)
CH_TILT, CH_RATE, CH_PHI1, CH_PHI2, CH_YAW = range(5)


class Divergence(NumericalError):
    """The prediction from the start diverges (overflows) over a segment."""


@dataclass(kw_only=True)
class LogProblem:
    """One log in the problem.

    Attributes
    ----------
    seg : Segments
    nu : dict of str to int
        Positions in ``g`` of this log's own nuisances: ``tilt_offset``, ``gyro_bias`` (when
        they are free per log) and ``yaw_bias`` (with a yaw-rate channel), each in units
        of :data:`~.keys.SENSOR_SCALE`.
    sigma : numpy.ndarray, shape (C,)
        The sd of each channel's noise (updated from the residuals).
    """

    seg: Segments
    nu: dict[str, int]
    sigma: np.ndarray

    @property
    def channels(self) -> int:
        return int(self.seg.measured.shape[2])


@dataclass(kw_only=True)
class Problem:
    """Everything the estimator varies and holds.

    ``keys`` are the fitted keys (coordinates ``g[:len(keys)]``), ``robot`` and
    ``nuisances`` the point ``g = 0``.
    """

    keys: tuple[str, ...]
    robot: RobotParams
    nuisances: SensorNuisances
    logs: list[LogProblem]
    n_g: int

    @property
    def robot_keys(self) -> tuple[str, ...]:
        return tuple(k for k in self.keys if k not in SENSOR_KEYS)

    def at(self, g: np.ndarray) -> tuple[RobotParams, SensorNuisances]:
        """The robot and global nuisances at ``g``."""
        return apply_keys(self.keys, tuple(float(v) for v in g[: len(self.keys)]), self.robot, self.nuisances)


def make_problem(
    segments: list[Segments], *, keys: tuple[str, ...], robot: RobotParams, nuisances: SensorNuisances,
    per_log_sensors: bool,
) -> Problem:  # fmt: skip
    """The problem of ``segments`` (one per log) fitting ``keys``; with ``per_log_sensors``
    each log gets its own tilt offset and gyro bias (the replay of :func:`.identify.model_fit`)."""
    n = len(keys)
    logs = []
    for seg in segments:
        nu: dict[str, int] = {}
        if per_log_sensors:
            nu["tilt_offset"], nu["gyro_bias"] = n, n + 1
            n += 2
        if seg.measured.shape[2] > CH_YAW:
            nu["yaw_bias"] = n
            n += 1
        logs.append(LogProblem(seg=seg, nu=nu, sigma=_initial_sigma(seg)))
    return Problem(keys=keys, robot=robot, nuisances=nuisances, logs=logs, n_g=n)


def _initial_sigma(seg: Segments) -> np.ndarray:
    """A first sd per channel from second differences (noise dominates them at a fast rate)."""
    y = seg.measured
    d2 = y[:, 2:, :] - 2.0 * y[:, 1:-1, :] + y[:, :-2, :]
    rms = np.sqrt(np.mean(d2 * d2, axis=(0, 1)) / 6.0)
    scale = np.sqrt(np.mean((y - y.mean(axis=(0, 1))) ** 2, axis=(0, 1)))
    return np.asarray(np.maximum(rms, 1e-6 * scale + 1e-12), dtype=float)


def _offsets(problem: Problem, lp: LogProblem, g: np.ndarray, nuis: SensorNuisances) -> tuple[float, float, float]:
    """The tilt offset, gyro bias and yaw-rate bias of one log at ``g``, SI."""
    off, bias, yaw = nuis.tilt_offset, nuis.gyro_bias, problem.nuisances.gyro_bias
    if "tilt_offset" in lp.nu:
        off += g[lp.nu["tilt_offset"]] * SENSOR_SCALE
        bias += g[lp.nu["gyro_bias"]] * SENSOR_SCALE
    if "yaw_bias" in lp.nu:
        yaw += g[lp.nu["yaw_bias"]] * SENSOR_SCALE
    return off, bias, yaw


def _channels(states: np.ndarray, c: int, off: float, bias: float, yaw: float) -> np.ndarray:
    """Predicted channels from the kernel's states (..., 5): offsets and biases added."""
    y = states[..., :c].copy()
    y[..., CH_TILT] += off
    y[..., CH_RATE] += bias
    if c > CH_YAW:
        y[..., CH_YAW] += yaw
    return y


def predictions(problem: Problem, g: np.ndarray, zs: list[np.ndarray]) -> list[np.ndarray]:
    """Predicted channels of each log, shape (S, length, C) each."""
    robot, nuis = problem.at(g)
    mc = np.asarray(model_constants(robot), dtype=float)[None, :]
    out = []
    for lp, z in zip(problem.logs, zs, strict=True):
        states = predict_states(lp.seg, mc, z[None])[0]
        out.append(_channels(states, lp.channels, *_offsets(problem, lp, g, nuis)))
    return out


def cost(problem: Problem, g: np.ndarray, zs: list[np.ndarray]) -> float:
    """Half the sum of squared weighted residuals (``inf`` when a prediction diverged)."""
    total = 0.0
    with np.errstate(over="ignore", invalid="ignore"):  # a diverging trial: inf, rejected
        for lp, y in zip(problem.logs, predictions(problem, g, zs), strict=True):
            r = (y - lp.seg.measured) / lp.sigma
            total += 0.5 * float(np.sum(r * r))
    return total if math.isfinite(total) else math.inf


@dataclass
class Parts:
    """One log's weighted residuals and Jacobian blocks, rows flattened per segment."""

    r: np.ndarray  # (S, m)
    A: np.ndarray  # (S, m, N_Z)
    B: np.ndarray  # (S, m, n_g)


def jacobian(problem: Problem, g: np.ndarray, zs: list[np.ndarray], free: np.ndarray, *, central: bool) -> list[Parts]:
    """Residuals and their derivatives at ``(g, zs)`` (see the module notes).

    Only the columns of ``free`` in ``B`` are filled (the rest are 0). ``central``: central
    differences (for the covariance), else forward ones (for the steps: half the runs).
    """
    robot, nuis = problem.at(g)
    nk = len(problem.keys)
    signs = (1.0, -1.0) if central else (1.0,)
    ns = len(signs)
    fd_keys = [i for i in free.tolist() if i < nk and problem.keys[i] not in SENSOR_KEYS]
    nominal = np.asarray(model_constants(robot), dtype=float)
    mcs = [nominal] * (1 + 4 * ns)
    for i in fd_keys:
        for sign in signs:
            gp = g.copy()
            gp[i] += sign * FD_STEP
            mcs.append(np.asarray(model_constants(problem.at(gp)[0]), dtype=float))
    mc = np.vstack(mcs)
    parts = []
    for lp, z in zip(problem.logs, zs, strict=True):
        zv = np.repeat(z[None], mc.shape[0], axis=0)
        for j in range(4):
            for q, sign in enumerate(signs):
                zv[1 + ns * j + q, :, 2 + j] += sign * FD_STEP
        states = predict_states(lp.seg, mc, zv)
        c = lp.channels
        off, bias, yaw = _offsets(problem, lp, g, nuis)
        y0 = states[0, ..., :c]
        y = _channels(states[0], c, off, bias, yaw)
        s_n, length = z.shape[0], lp.seg.length
        w = 1.0 / lp.sigma

        def diff(first: int, y0: np.ndarray = y0, states: np.ndarray = states, c: int = c) -> np.ndarray:
            if central:
                return np.asarray((states[first, ..., :c] - states[first + 1, ..., :c]) / (2.0 * FD_STEP))
            return np.asarray((states[first, ..., :c] - y0) / FD_STEP)

        r = ((y - lp.seg.measured) * w).reshape(s_n, length * c)
        A = np.zeros((s_n, length, c, N_Z))
        for j in range(4):
            A[:, :, :, 2 + j] = diff(1 + ns * j)
        A[:, :, CH_PHI1, 0] = 1.0
        A[:, :, CH_PHI2, 1] = 1.0
        B = np.zeros((s_n, length, c, problem.n_g))
        for q, i in enumerate(fd_keys):
            B[..., i] = diff(1 + 4 * ns + ns * q)
        for i in free.tolist():
            if i < nk and problem.keys[i] == "tilt_offset_deg":
                B[:, :, CH_TILT, i] = SENSOR_SCALE
            elif i < nk and problem.keys[i] == "gyro_bias_dps":
                B[:, :, CH_RATE, i] = SENSOR_SCALE
        for name, ch in (("tilt_offset", CH_TILT), ("gyro_bias", CH_RATE), ("yaw_bias", CH_YAW)):
            if name in lp.nu:
                B[:, :, ch, lp.nu[name]] = SENSOR_SCALE
        A *= w[None, None, :, None]
        B *= w[None, None, :, None]
        parts.append(Parts(r=r, A=A.reshape(s_n, length * c, N_Z), B=B.reshape(s_n, length * c, problem.n_g)))
    return parts


def schur(
    parts: list[Parts], free: np.ndarray, mu: float
) -> tuple[np.ndarray, np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
    """The reduced system ``(S, rhs)`` over the ``free`` coordinates of ``g`` with damping ``mu``,
    and per log ``(U^-1 W, U^-1 A'r)`` to recover the initial states' steps."""
    n = int(free.size)
    s_mat = np.zeros((n, n))
    rhs = np.zeros(n)
    back = []
    for p in parts:
        B = p.B[:, :, free]
        U = np.einsum("smi,smj->sij", p.A, p.A)
        W = np.einsum("smi,smj->sij", p.A, B)
        ga = np.einsum("smi,sm->si", p.A, p.r)
        flat = B.reshape(B.shape[0] * B.shape[1], n)
        V = flat.T @ flat
        gb = flat.T @ p.r.reshape(-1)
        d = np.einsum("sii->si", U)
        Ud = U + np.einsum("si,ij->sij", mu * d + 1e-12 * (d.max(axis=1, keepdims=True) + 1e-300), np.eye(N_Z))
        ui_w = np.linalg.solve(Ud, W)
        ui_ga = np.linalg.solve(Ud, ga[:, :, None])[:, :, 0]
        s_mat += V - np.einsum("sij,sik->jk", W, ui_w)
        rhs += gb - np.einsum("sij,si->j", W, ui_ga)
        back.append((ui_w, ui_ga))
    if n:
        dv = np.diag(s_mat).copy()
        s_mat = s_mat + np.diag(mu * dv + 1e-12 * max(float(dv.max()), 1e-300))
    return s_mat, rhs, back


def fisher(parts: list[Parts], free: np.ndarray) -> np.ndarray:
    """The Fisher information of ``g[free]`` with every initial state profiled out (no damping):
    the Schur complement of the weighted Jacobian's normal matrix."""
    n = int(free.size)
    info = np.zeros((n, n))
    for p in parts:
        B = p.B[:, :, free]
        U = np.einsum("smi,smj->sij", p.A, p.A)
        W = np.einsum("smi,smj->sij", p.A, B)
        flat = B.reshape(B.shape[0] * B.shape[1], n)
        info += flat.T @ flat - np.einsum("sij,sik->jk", W, np.linalg.solve(U, W))
    return 0.5 * (info + info.T)


def segment_scores(parts: list[Parts], free: np.ndarray) -> np.ndarray:
    """Each segment's score (gradient of its half squared residual) in ``g[free]`` with its
    initial state profiled out, shape (total segments, len(free)): for the cluster-robust
    covariance (the segments are the clusters)."""
    rows = []
    for p in parts:
        B = p.B[:, :, free]
        U = np.einsum("smi,smj->sij", p.A, p.A)
        W = np.einsum("smi,smj->sij", p.A, B)
        ga = np.einsum("smi,sm->si", p.A, p.r)
        gb = np.einsum("smi,sm->si", B, p.r)
        rows.append(gb - np.einsum("sij,si->sj", W, np.linalg.solve(U, ga[:, :, None])[:, :, 0]))
    return np.concatenate(rows, axis=0)


@dataclass(kw_only=True)
class Fit:
    """Where the estimator ended."""

    g: np.ndarray
    zs: list[np.ndarray]
    cost: float
    iterations: int
    converged: bool = True


def fit_problem(
    problem: Problem,
    g: np.ndarray,
    zs: list[np.ndarray],
    free: np.ndarray,
    *,
    mu: float = 1e-8,
    max_iter: int = 60,
    tol: float = 1e-10,
) -> Fit:
    """Levenberg-Marquardt on ``g[free]`` and every initial state from ``(g, zs)``.

    ``mu`` is the first damping (relative to the diagonal): near Gauss-Newton by default,
    larger from a start the linear model may not reach.

    Raises :class:`~balbot_cli.errors.NumericalError` when the start's prediction diverges;
    ``converged`` is false after ``max_iter`` steps. The Jacobian of the steps is by forward
    differences; :func:`jacobian` with ``central``
    gives the one of the covariance at the result.
    """
    g = g.copy()
    zs = [z.copy() for z in zs]
    c0 = cost(problem, g, zs)
    if not math.isfinite(c0):
        raise Divergence(
            "the prediction diverges over a segment from the start values: start closer to the robot "
            "or shorten the horizon"
        )
    nk = len(problem.keys)
    key_free = free < nk
    it = 0
    converged = False
    parts = jacobian(problem, g, zs, free, central=False)
    while it < max_iter:
        it += 1
        accepted = False
        for _ in range(12):
            s_mat, rhs, back = schur(parts, free, mu)
            dg = -np.linalg.solve(s_mat, rhs) if free.size else np.zeros(0)
            big = float(np.max(np.abs(dg[key_free]))) if np.any(key_free) else 0.0
            if big > MAX_KEY_STEP:
                dg *= MAX_KEY_STEP / big
            g_new = g.copy()
            g_new[free] += dg
            zs_new = [z - (ga + uw @ dg) for z, (uw, ga) in zip(zs, back, strict=True)]
            c_new = cost(problem, g_new, zs_new)
            if c_new <= c0:  # (a diverging trial costs inf: rejected)
                accepted = True
                break
            mu *= 10.0
        if not accepted:  # no step lowers the cost: a minimum to the accuracy of the steps
            converged = True
            break
        gain = c0 - c_new
        g, zs, c0 = g_new, zs_new, c_new
        mu = max(mu / 10.0, 1e-12)
        if gain <= tol * max(c0, 1e-300):
            converged = True
            break
        parts = jacobian(problem, g, zs, free, central=False)
    return Fit(g=g, zs=zs, cost=c0, iterations=it, converged=converged)


def start_states(problem: Problem, g: np.ndarray) -> list[np.ndarray]:
    """Each log's initial-state guesses at ``g`` (:func:`.segments.initial_guess`)."""
    robot, nuis = problem.at(g)
    out = []
    for lp in problem.logs:
        off, bias, _ = _offsets(problem, lp, g, nuis)
        out.append(initial_guess(lp.seg, robot, off, bias))
    return out


def update_sigma(problem: Problem, fit: Fit, n_free: int) -> None:
    """Each log's channel sds from its residuals at ``fit`` (degrees of freedom shared out)."""
    preds = predictions(problem, fit.g, fit.zs)
    total = sum(int(lp.seg.measured.size) for lp in problem.logs)
    n_par = n_free + sum(int(z.size) for z in fit.zs)
    dof = max(1.0 - n_par / total, 1e-3)
    for lp, y in zip(problem.logs, preds, strict=True):
        e = y - lp.seg.measured
        ms = np.mean(e * e, axis=(0, 1)) / dof
        scale = np.sqrt(np.mean((lp.seg.measured - lp.seg.measured.mean(axis=(0, 1))) ** 2, axis=(0, 1)))
        lp.sigma = np.maximum(np.sqrt(ms), 1e-9 * scale + 1e-15)


def residual_scale(problem: Problem, fit: Fit, n_free: int) -> float:
    """``s^2`` = sum of squared weighted residuals over the degrees of freedom."""
    total = sum(int(lp.seg.measured.size) for lp in problem.logs)
    n_par = n_free + sum(int(z.size) for z in fit.zs)
    return 2.0 * fit.cost / max(total - n_par, 1)

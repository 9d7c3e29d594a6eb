"""Grey-box identification of the robot from its telemetry, and the replay the gate uses.

:func:`identify` fits chosen keys of eq. (12) (any ``[robot]`` key, the gyro bias, the
IMU's mounting offset) to logs of ``balbot-telemetry/1``; :func:`model_fit` replays one
log on a given robot with only the initial states and the sensor nuisances free and
says how well it explains it (the ``min_model_fit`` of ``balbot check``).

Steps of :func:`identify` (see :mod:`.estimator` for the solver):

1. each log is cut into shooting segments of the horizon (shorter when the robot's
   open-loop divergence rate would make a segment ill-conditioned: at most
   :data:`MAX_GROWTH` e-foldings), each with its own initial state, and into segments
   :data:`SHORT_PARTS` times shorter for the first fits;
2. on the short segments, the initial states (and a yaw-rate gyro's own bias per log)
   are fitted with the keys at their start, the channel noise sds estimated from the
   residuals; a key whose direction of the Fisher information is singular there is set
   aside (not determined); then the keys are fitted with them (over a short segment the
   prediction is nearly linear in the keys: a start tens of percent off converges);
3. on the horizon's segments (started from the short fit) the keys and the initial
   states are fitted again (Levenberg-Marquardt), the sds re-estimated, fitted again;
4. the covariance ``s^2 S^-1`` (``S`` the Fisher information of the keys with the
   initial states and per-log nuisances profiled out, ``s^2`` the residual variance
   factor), each variance raised to the segment-clustered sandwich's where that is
   larger, gives each key's sd; a key whose sd exceeds ``max_relative_sd`` (of its
   value; a sensor key: in degrees, or degrees per second) is not determined by the
   logs: it is set back to its start, reported ``identifiable: false`` with the weak
   direction, and the rest are fitted again without it;
5. every log (estimation and validation) is replayed on the identified robot as
   :func:`model_fit` does: the fits and the whiteness of the residuals.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..errors import NumericalError
from ..model import RobotParams, linearize
from .estimator import (
    Divergence,
    Fit,
    Problem,
    fisher,
    fit_problem,
    jacobian,
    make_problem,
    predictions,
    residual_scale,
    segment_scores,
    start_states,
    update_sigma,
)
from .keys import (
    KEY_UNITS,
    NON_DYNAMIC_KEYS,
    SENSOR_KEYS,
    SENSOR_SCALE,
    SensorNuisances,
    apply_keys,
    check_fit_keys,
    key_value,
    to_config_units,
)
from .quality import MAX_LAGS, channel_fits, whiteness
from .result import IdentifyResult, KeyEstimate, LogFit, Whiteness
from .segments import Segments, first_sample, make_segments, rk4_substeps
from .telemetry import Telemetry, TelemetryError

__all__ = ["DEFAULT_HORIZON", "MAX_GROWTH", "check_log", "horizon_samples", "identify", "model_fit"]

DEFAULT_HORIZON = 0.5
"""The prediction horizon of the fits, s."""
MAX_GROWTH = 6.0
"""The most e-foldings of the open-loop divergence an estimation segment spans."""
SHORT_PARTS = 5
"""The first fit of the keys runs on segments this many times shorter than the horizon's:
over a short segment the prediction is nearly linear in the keys, so a start tens of
percent off converges; the long segments then refine it."""
MAX_RELATIVE_SD = 0.5
"""A key with a larger sd (relative to its value; sensor keys: in deg or deg/s) is not
determined by the logs."""
SINGULAR = 1e-10
"""An eigenvalue of the Fisher information below this fraction of the largest is zero."""


def horizon_samples(horizon: float, sample_time: float) -> int:
    """Samples of one horizon-long segment (at least 2)."""
    if not horizon > 0.0 or not math.isfinite(horizon):
        raise ValueError(f"horizon = {horizon!r} s: expected a positive number of seconds")
    return max(2, round(horizon / sample_time))


def check_log(log: Telemetry, *, horizon: float, delay: float, fall_deg: float) -> int:
    """Check that ``log`` can be used; returns the samples of one horizon.

    Raises
    ------
    TelemetryError
        When the log is shorter than one horizon (after the delay's first samples), or the
        robot fell in it (``|tilt|`` reaching ``fall_deg``): naming file, line and column.
    """
    length = horizon_samples(horizon, log.sample_time)
    need = first_sample(log.sample_time, delay) + length
    if len(log) < need:
        raise TelemetryError(
            log.source,
            int(log.lines[-1]),
            log.column("t"),
            f"{len(log)} samples ({len(log) * log.sample_time:.4g} s) are too short for the horizon of "
            f"{horizon:g} s (expected at least {need} samples)",
        )
    fell = np.flatnonzero(np.abs(log.tilt) >= math.radians(fall_deg))
    if fell.size:
        k = int(fell[0])
        raise TelemetryError(
            log.source,
            int(log.lines[k]),
            log.column("tilt"),
            f"|tilt| = {math.degrees(abs(log.tilt[k])):.4g} deg reaches fall_deg = {fall_deg:g} deg: "
            "the robot fell (cut the log before the fall)",
        )
    return length


def _divergence_rate(robot: RobotParams) -> float:
    """The open-loop unstable pole of eq. (31), 1/s."""
    a, _ = linearize(robot)
    return float(max(np.max(np.linalg.eigvals(a).real), 1e-9))


def _segment_length(robot: RobotParams, log: Telemetry, horizon: float) -> int:
    cap = max(10, math.floor(MAX_GROWTH / (_divergence_rate(robot) * log.sample_time)))
    return min(horizon_samples(horizon, log.sample_time), cap)


def model_fit(
    log: Telemetry,
    *,
    robot: RobotParams,
    nuisances: SensorNuisances | None = None,
    horizon: float = DEFAULT_HORIZON,
    delay: float = 0.0,
    fall_deg: float = 60.0,
    role: str = "replay",
) -> LogFit:
    """Replay ``log`` on ``robot``: only the initial states and the sensor nuisances free.

    The log is cut into segments of ``horizon``; each segment's initial state, the log's
    tilt offset and gyro bias (from ``nuisances``) and a yaw-rate gyro's bias are fitted,
    the robot is held; the fit of each channel is that of the prediction over each
    segment (:mod:`.quality`).

    Parameters
    ----------
    log : Telemetry
    robot : RobotParams
    nuisances : SensorNuisances or None
        Where the tilt offset and gyro bias start (``None``: 0).
    horizon : float
        Prediction horizon, s.
    delay : float
        From a row's sample to its torque acting, s (``[firmware] delay``).
    fall_deg : float
        The fall limit, degrees (a log that reaches it is refused).
    role : str
        The :attr:`LogFit.role` to report.

    Returns
    -------
    LogFit
        ``overall`` is the figure ``min_model_fit`` compares; ``-inf`` on every channel when
        the robot's prediction diverges over a segment (it explains nothing of the log).

    Raises
    ------
    TelemetryError
        See :func:`check_log`.
    NumericalError
        When the estimator does not converge.
    """
    length = check_log(log, horizon=horizon, delay=delay, fall_deg=fall_deg)
    return _replay(log, robot, nuisances, length, horizon, delay, role, None)


def _replay(
    log: Telemetry,
    robot: RobotParams,
    nuisances: SensorNuisances | None,
    length: int,
    horizon: float,
    delay: float,
    role: str,
    warm: tuple[np.ndarray, np.ndarray] | None,
) -> LogFit:
    """:func:`model_fit` on a checked log; ``warm``: the initial states and channel sds of the
    same segments from a fit already done (one pass of the estimator then suffices)."""
    start = nuisances if nuisances is not None else SensorNuisances()
    seg = make_segments(log, length=length, delay=delay, nsub=rk4_substeps(robot, log.sample_time))
    problem = make_problem([seg], keys=(), robot=robot, nuisances=start, per_log_sensors=True)
    free = np.arange(problem.n_g)
    g = np.zeros(problem.n_g)
    try:
        if warm is None:
            fit = _fit_weighted(problem, g, start_states(problem, g), free)
        else:
            problem.logs[0].sigma = warm[1].copy()
            fit = _converged(fit_problem(problem, g, [warm[0]], free))
    except Divergence:
        return _diverged(log, seg, start, horizon, role)
    pred = predictions(problem, fit.g, fit.zs)[0]
    lp = problem.logs[0]
    fits = channel_fits(seg.measured, pred)
    finite = [f for f in fits if math.isfinite(f)]
    found = SensorNuisances(
        tilt_offset=start.tilt_offset + float(fit.g[lp.nu["tilt_offset"]]) * SENSOR_SCALE,
        gyro_bias=start.gyro_bias + float(fit.g[lp.nu["gyro_bias"]]) * SENSOR_SCALE,
    )
    return LogFit(
        file=log.source,
        role=role,
        samples=len(log),
        sample_time=log.sample_time,
        horizon=horizon,
        channels=log.channels,
        fit=fits,
        overall=float(np.mean(finite)) if finite else math.nan,
        whiteness=whiteness(pred - seg.measured),
        t=np.asarray(log.t[seg.samples]),
        measured=np.array(seg.measured),
        predicted=pred,
        nuisances=found,
    )


def _diverged(log: Telemetry, seg: Segments, start: SensorNuisances, horizon: float, role: str) -> LogFit:
    """The fit of a robot whose prediction of the log diverges: -inf on every channel."""
    c = len(log.channels)
    lags = max(0, min(MAX_LAGS, seg.length - 1))
    nowhere = Whiteness(autocorrelation=np.full(lags, np.nan), band=math.nan, outside=lags, allowed=-1)
    return LogFit(
        file=log.source, role=role, samples=len(log), sample_time=log.sample_time, horizon=horizon,
        channels=log.channels, fit=(-math.inf,) * c, overall=-math.inf, whiteness=(nowhere,) * c,
        t=np.asarray(log.t[seg.samples]), measured=np.array(seg.measured),
        predicted=np.full(seg.measured.shape, np.nan), nuisances=start,
    )  # fmt: skip


def _fit_weighted(problem: Problem, g: np.ndarray, zs: list[np.ndarray], free: np.ndarray, mu: float = 1e-8) -> Fit:
    """Fit, re-estimate the channel sds from the residuals, fit again (that one must converge)."""
    fit = fit_problem(problem, g, zs, free, mu=mu)
    update_sigma(problem, fit, int(free.size))
    return _converged(fit_problem(problem, fit.g, fit.zs, free))


def _converged(fit: Fit) -> Fit:
    if not fit.converged:
        raise NumericalError(
            f"the estimator did not converge in {fit.iterations} iterations: the model may not fit the log "
            "(check the torque units and the delay), or shorten the horizon (--horizon: the open-loop "
            "tilt mode grows over each segment, fastest on a short robot), or start closer"
        )
    return fit


def _profiled(info: np.ndarray, nk: int) -> np.ndarray:
    """The information of the first ``nk`` coordinates with the rest profiled out."""
    if info.shape[0] == nk:
        return info
    a, b, d = info[:nk, :nk], info[:nk, nk:], info[nk:, nk:]
    return np.asarray(a - b @ np.linalg.solve(d, b.T))


def _covariance(info: np.ndarray, scores: np.ndarray, s2: float, nk: int) -> np.ndarray:
    """The keys' covariance: ``s^2 F^-1`` (Gauss-Newton, the initial states profiled out),
    each variance raised to the cluster-robust (sandwich) one where that is larger.

    The sandwich ``F^-1 (sum_s g_s g_s') F^-1 S / (S - 1)`` over the segments' scores
    ``g_s`` holds whatever the noise's correlation within a segment (quantised encoders on
    a slowly turning wheel are a staircase, not white noise); the Gauss-Newton one is
    exact for white noise. The correlations are the Gauss-Newton ones.
    """
    inv = np.linalg.inv(info)
    model = s2 * inv
    n = scores.shape[0]
    meat = scores.T @ scores * (n / max(n - 1, 1))
    robust = inv @ meat @ inv
    v_model, v_robust = np.diag(model)[:nk], np.diag(robust)[:nk]
    scale = np.sqrt(np.maximum(1.0, v_robust / np.maximum(v_model, 1e-300)))
    return np.asarray(model[:nk, :nk] * np.outer(scale, scale))


def _weak(info: np.ndarray, names: list[str], s2: float, limit: float | None) -> dict[str, str]:
    """Keys the information leaves undetermined, with the reason.

    ``limit`` None: only structurally (a singular direction); else also statistically (sd
    above ``limit`` in the key's coordinate).
    """
    lam, vec = np.linalg.eigh(info)
    lam_max = max(float(lam.max()) if lam.size else 0.0, 1e-300)
    lam_c = np.maximum(lam, lam_max * 1e-12)
    sd = np.sqrt(s2 * np.sum(vec * vec / lam_c[None, :], axis=1))
    out: dict[str, str] = {}
    for i, name in enumerate(names):
        singular = [j for j in range(lam.size) if lam[j] < SINGULAR * lam_max and abs(vec[i, j]) > 0.1]
        if not singular and (limit is None or sd[i] <= limit):
            continue
        j = singular[0] if singular else int(np.argmax(vec[i] ** 2 / lam_c))
        out[name] = _reason(name, names, vec[:, j], float(lam[j]), lam_max, float(sd[i]), bool(singular), limit)
    return out


def _reason(
    key: str, names: list[str], v: np.ndarray, lam: float, lam_max: float, sd: float, singular: bool,
    limit: float | None,
) -> str:  # fmt: skip
    members = [n for n, c in zip(names, v, strict=True) if abs(c) >= 0.1]
    combo = " ".join(f"{c:+.2f} {n}" for n, c in zip(names, v, strict=True) if abs(c) >= 0.1)
    alone = members == [key]
    if singular:
        what = "the logs do not determine it: the Fisher information is singular "
        what += f"in the direction of {key}" if alone else f"along {combo}"
        what += f" (eigenvalue {lam / lam_max:.2g} of the largest)"
    else:
        size = f"{100 * sd:.3g} % of its value" if key not in SENSOR_KEYS else f"{sd:.3g} {KEY_UNITS[key]}"
        lim = f"{100 * (limit or 0):.3g} %" if key not in SENSOR_KEYS else f"{limit:g} {KEY_UNITS[key]}"
        what = f"the logs hardly determine it: its sd would be {size} (limit {lim}), the Fisher information is weak "
        what += f"in the direction of {key}" if alone else f"along {combo}"
        what += f" (condition number {lam_max / max(lam, 1e-300):.2g})"
    hints = []
    if key in ("Jz", "Jx"):
        hints.append("yaw inertia shows only when the robot turns: log a run with yaw motion")
    planar = {"m0", "mw", "l", "Jy"}
    if not alone and set(members) >= {"m0"} and len(planar & set(members)) >= 2:
        hints.append("planar motion fixes only Jy + m0 l^2, m0 l and m0 + 3 mw: weigh m0 and mw, fit l and Jy")
    return what + ("; " + "; ".join(hints) if hints else "")


def identify(
    logs: Sequence[Telemetry],
    *,
    robot: RobotParams,
    fit: Sequence[str],
    nuisances: SensorNuisances | None = None,
    horizon: float = DEFAULT_HORIZON,
    validate: Sequence[Telemetry] = (),
    delay: float = 0.0,
    fall_deg: float = 60.0,
    max_relative_sd: float = MAX_RELATIVE_SD,
) -> IdentifyResult:
    """Fit ``fit`` keys of ``robot`` (and the sensor nuisances) to ``logs`` (see the module notes).

    Parameters
    ----------
    logs : sequence of Telemetry
        The estimation logs (at least one).
    robot : RobotParams
        The config's robot: the start, and the value of every key not fitted.
    fit : sequence of str
        Keys to fit (:data:`~.keys.FIT_KEYS`).
    nuisances : SensorNuisances or None
        The config's gyro bias and tilt offset (``None``: 0).
    horizon : float
        Prediction horizon of the segments and the fits, s.
    validate : sequence of Telemetry
        Logs only replayed (fits on data the estimate has not seen).
    delay : float
        From a row's sample to its torque acting, s (``[firmware] delay``).
    fall_deg : float
        The fall limit, degrees.
    max_relative_sd : float
        The identifiability limit (see the module notes).

    Returns
    -------
    IdentifyResult

    Raises
    ------
    TelemetryError
        For a log that is too short or in which the robot fell.
    NumericalError
        When a prediction diverges from the start or the estimator does not converge.
    ValueError
        For no logs, an unknown key or a bad horizon.
    """
    keys = check_fit_keys(tuple(fit))
    if not logs:
        raise ValueError("identify needs at least one log")
    start = nuisances if nuisances is not None else SensorNuisances()
    for log in (*logs, *validate):
        check_log(log, horizon=horizon, delay=delay, fall_deg=fall_deg)
    reasons: dict[str, str] = {
        k: "not in the equations of motion: the logs hold the torques applied, after any limit"
        for k in keys
        if k in NON_DYNAMIC_KEYS
    }
    dyn = tuple(k for k in keys if k not in reasons)
    nsub = [rk4_substeps(robot, log.sample_time) for log in logs]
    short_len = [max(4, _segment_length(robot, log, horizon) // SHORT_PARTS) for log in logs]
    long_len = [(_segment_length(robot, log, horizon) // n) * n for log, n in zip(logs, short_len, strict=True)]

    def problem_of(lengths: list[int]) -> Problem:
        segs = [
            make_segments(log, length=n, delay=delay, nsub=m) for log, n, m in zip(logs, lengths, nsub, strict=True)
        ]
        return make_problem(segs, keys=dyn, robot=robot, nuisances=start, per_log_sensors=False)

    short = problem_of(short_len)
    nk = len(dyn)
    nu = np.arange(nk, short.n_g)
    g = np.zeros(short.n_g)
    first = fit_problem(short, g, start_states(short, g), nu)
    update_sigma(short, first, int(nu.size))
    active = list(range(nk))
    if nk:
        every = np.arange(short.n_g)
        info = _profiled(fisher(jacobian(short, first.g, first.zs, every, central=True), every), nk)
        weak = _weak(info, list(dyn), 1.0, None)
        reasons.update(weak)
        active = [i for i in active if dyn[i] not in weak]
    free = np.concatenate([np.asarray(active, dtype=int), nu])
    approach = fit_problem(short, first.g, first.zs, free, mu=1e-3) if active else first
    update_sigma(short, approach, int(free.size))
    problem = problem_of(long_len)
    for lp, sp in zip(problem.logs, short.logs, strict=True):
        lp.sigma = sp.sigma.copy()
    ratio = [n // m for n, m in zip(long_len, short_len, strict=True)]
    zs = [z[::k][: lp.seg.n_segments] for z, k, lp in zip(approach.zs, ratio, problem.logs, strict=True)]
    g = approach.g.copy()
    fit_now, active, cov = _fit_keys(problem, g, zs, active, nu, max_relative_sd, reasons)
    g_final = fit_now.g.copy()
    g_final[[i for i in range(nk) if i not in active]] = 0.0
    theta = tuple(float(v) for v in g_final[:nk])
    robot_id, nuis_id = apply_keys(dyn, theta, robot, start)
    estimates = []
    for key in keys:
        st = key_value(key, robot, start)
        if key in dyn and dyn.index(key) in active:
            a = active.index(dyn.index(key))
            value, sdv = to_config_units(key, theta[dyn.index(key)], math.sqrt(cov[a, a]), float(st or 0.0))
            estimates.append(
                KeyEstimate(key=key, unit=KEY_UNITS[key], start=st, value=value, sd=sdv,
                            ci95=(value - 1.96 * sdv, value + 1.96 * sdv), identifiable=True)
            )  # fmt: skip
        else:
            estimates.append(
                KeyEstimate(key=key, unit=KEY_UNITS[key], start=st, value=st, sd=None, ci95=None,
                            identifiable=False, reason=reasons.get(key))
            )  # fmt: skip
    d = np.sqrt(np.diag(cov)) if cov.size else np.zeros(0)
    corr = cov / np.outer(d, d) if cov.size else np.zeros((0, 0))
    fits = []
    for i, log in enumerate(logs):
        length = horizon_samples(horizon, log.sample_time)
        same = long_len[i] == length
        warm = (fit_now.zs[i], problem.logs[i].sigma) if same else None
        fits.append(_replay(log, robot_id, nuis_id, length, horizon, delay, "estimation", warm))
    for log in validate:
        fits.append(_replay(log, robot_id, nuis_id, horizon_samples(horizon, log.sample_time), horizon, delay,
                            "validation", None))  # fmt: skip
    return IdentifyResult(
        estimates=tuple(estimates),
        correlation=np.array(corr),
        correlated=tuple(dyn[i] for i in active),
        robot=robot_id,
        nuisances=nuis_id,
        logs=tuple(fits),
        horizon=horizon,
        iterations=fit_now.iterations,
        residual_sd=_residual_sd(problem, fit_now),
    )


def _fit_keys(
    problem: Problem,
    g: np.ndarray,
    zs: list[np.ndarray],
    active: list[int],
    nu: np.ndarray,
    max_relative_sd: float,
    reasons: dict[str, str],
) -> tuple[Fit, list[int], np.ndarray]:
    """Steps 3 and 4 of the module notes: fit the ``active`` keys (with ``nu``), set aside
    those the information leaves undetermined (their reasons into ``reasons``, their
    coordinates back to the start) and fit again without them, until none is.

    Returns the fit, the keys still active and their covariance (in coordinates).
    """
    keys = problem.keys
    while True:
        free = np.concatenate([np.asarray(active, dtype=int), nu])
        fit = _fit_weighted(problem, g, zs, free)
        if not active:
            return fit, active, np.zeros((0, 0))
        s2 = residual_scale(problem, fit, int(free.size))
        parts = jacobian(problem, fit.g, fit.zs, free, central=True)
        full = fisher(parts, free)
        weak = _weak(_profiled(full, len(active)), [keys[i] for i in active], s2, max_relative_sd)
        if not weak:
            return fit, active, _covariance(full, segment_scores(parts, free), s2, len(active))
        reasons.update(weak)
        g, zs = fit.g.copy(), fit.zs
        g[[i for i in active if keys[i] in weak]] = 0.0
        active = [i for i in active if keys[i] not in weak]


def _residual_sd(problem: Problem, fit: Fit) -> tuple[tuple[str, float], ...]:
    """The sd of each channel's residual over the estimation logs, SI."""
    names = ("tilt", "tilt_rate", "phi_right", "phi_left", "yaw_rate")
    sums: dict[str, list[float]] = {}
    for lp, y in zip(problem.logs, predictions(problem, fit.g, fit.zs), strict=True):
        e = y - lp.seg.measured
        for c in range(lp.channels):
            acc = sums.setdefault(names[c], [0.0, 0.0])
            acc[0] += float(np.sum(e[..., c] ** 2))
            acc[1] += float(e[..., c].size)
    return tuple((n, math.sqrt(s / max(c, 1.0))) for n, (s, c) in sums.items())

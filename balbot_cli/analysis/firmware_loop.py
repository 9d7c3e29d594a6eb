"""The loops as the firmware runs them: every state of the sampled controller, linearised.

The firmware (:mod:`balbot_cli.controller.sampled`, which the C export equals) reads its
sensors at ``t_k = k Ts``, filters v and theta' (``v_f <- v_f + beta (v - v_f)``), runs
the outer and inner laws on what it measured and applies the torque from ``t_k + delay``
until the next command arrives (zero-order hold). Linearised about its nominal,
fault-free path, that loop is a discrete linear system whose state is

* the plant at ``t_k``, held by a ZOH over a sample with the delay split exactly (the
  modified z-transform of :mod:`.sampled`; no Pade);
* the measurement path (:class:`FirmwareModel`): with encoders, v is the path travelled
  over the last sample over Ts (``ds / Ts``, ``ds = r (d phi_avg + d alpha)``), one
  state ``sigma = int v dt`` over the sample, and theta' likewise from the heading
  (``yaw_rate = "encoders"``); with odometry the cross-track position is the firmware's
  midpoint-rule estimate ``y_k = y_k-1 + ds sin((theta_k + theta_k-1) / 2)``, two
  states (the estimate and the previous heading); the along-track estimate equals the
  true along-track error to first order (``ds`` is the path increment) and the tilt,
  tilt rate and heading are measured directly (noise, bias and quantisation are not
  linear effects);
* the velocity filter, one state per filtered signal (v and theta');
* the delay: one state per whole sample of delay of each closed input, and of the
  broken one (as in :func:`.sampled.sampled_loop`).

Every matrix is built in the delta form ``A - I`` exactly (the filter's ``-beta``, the
ZOH's ``Phi - I = A Ts phi1(A Ts)``), so that a short sample time loses no digits, and a
loop keeps the plant-tap form of :func:`.sampled.sampled_loop` (its frequency response is
solved on the core states, whatever the delay). With ideal sensors (no ``[sensors]``)
and no filter the tilt and yaw loops are exactly those of :func:`.sampled.sampled_loop`.

The loops (each a :class:`~.kernel.Loop` broken at one plant input, closed ``u = -y``):

``tilt``     plant eq. (31) (alpha, alpha', v), input u2, measured alpha, alpha', v
             (filtered), law eq. (32) with the outer loop open (v_d constant);
``yaw``      ``theta'' = w``, input w (rad/s^2), measured theta' (filtered), law
             ``w = -k theta'_f`` (eq. 29, the inner yaw loop alone);
``cascade``  the whole cascade of :mod:`.cascade_jacobian` as the firmware runs it,
             broken at u1 or u2 with everything else closed (its outer law on the
             measured pose and the filtered velocities).

A test (``tests/test_firmware_loop.py``) linearises the actual Python sampled controller
and the sensors' measurement numerically, closes them around the ZOH plant with the
delay and compares the frequency responses with these loops.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np

from ..controller import ControlLaw, InnerGains, filter_coefficient
from ..errors import ConfigError
from ..model import RobotParams, linearize
from .cascade_jacobian import cascade_matrices
from .kernel import Loop, _ro
from .sampled import MAX_DELAY_STATES, _check_growth, _check_sample_time, _zoh_delta

__all__ = [
    "CASCADE_SIGNALS",
    "FirmwareModel",
    "firmware_cascade_loops",
    "firmware_cascade_matrices",
    "firmware_model",
    "firmware_tilt_loop",
    "firmware_yaw_loop",
]

_SOURCES = ("sampled", "encoders")


@dataclass(frozen=True, kw_only=True)
class FirmwareModel:
    """The sampled controller and its measurement path, as far as they are linear.

    Attributes
    ----------
    sample_time : float
        Ts, s.
    delay : float
        From reading the sensors to the torque reaching the plant, s.
    beta : float or None
        Velocity-filter coefficient ``1 - exp(-2 pi f_c Ts)`` on v and theta'
        (:func:`~balbot_cli.controller.filter_coefficient`); ``None``: no filter.
    velocity : str
        ``"sampled"`` (the true v at the sample: ideal sensors) or ``"encoders"`` (the
        path travelled over the last sample / Ts).
    yaw_rate : str
        ``"sampled"`` (ideal sensors, or a gyro) or ``"encoders"`` (the heading change
        over the last sample / Ts).
    odometry : bool
        The pose from the firmware's midpoint-rule odometry (``[sensors]``) rather than
        the true pose at the sample.
    """

    sample_time: float
    delay: float = 0.0
    beta: float | None = None
    velocity: str = "sampled"
    yaw_rate: str = "sampled"
    odometry: bool = False

    def __post_init__(self) -> None:
        if self.velocity not in _SOURCES or self.yaw_rate not in _SOURCES:
            raise ValueError(f"velocity and yaw_rate must be one of {_SOURCES}")
        if self.beta is not None and not 0.0 < self.beta <= 1.0:
            raise ValueError(f"beta must be in (0, 1], got {self.beta}")

    def with_delay(self, delay: float) -> FirmwareModel:
        """The same firmware with another delay, s."""
        return FirmwareModel(
            sample_time=self.sample_time,
            delay=delay,
            beta=self.beta,
            velocity=self.velocity,
            yaw_rate=self.yaw_rate,
            odometry=self.odometry,
        )

    @property
    def text(self) -> str:
        """One line for descriptions."""
        parts = [f"sampled at Ts = {self.sample_time:g} s (ZOH)"]
        if self.delay:
            parts.append(f"plant-input delay {self.delay:g} s")
        return ", ".join([*parts, *self.extras])

    @property
    def extras(self) -> tuple[str, ...]:
        """What the firmware adds to a ZOH controller on ideal sensors, in words (may be empty)."""
        parts = []
        if self.beta is not None:
            parts.append(f"velocity filter beta = {self.beta:.6g}")
        if self.velocity == "encoders":
            parts.append("v from encoder differences")
        if self.yaw_rate == "encoders":
            parts.append("theta' from encoder differences")
        if self.odometry:
            parts.append("pose from odometry")
        return tuple(parts)


def firmware_model(
    sample_time: float,
    delay: float = 0.0,
    *,
    cutoff_hz: float | None = None,
    sensors: bool = False,
    yaw_rate: str = "encoders",
) -> FirmwareModel:
    """The :class:`FirmwareModel` of a ``[firmware]`` (and ``[sensors]``) table.

    Parameters
    ----------
    sample_time, delay : float
        Ts and the delay, s.
    cutoff_hz : float or None
        ``[firmware] velocity_cutoff_hz`` (``None``: no filter).
    sensors : bool
        Whether the firmware has ``[sensors]`` (encoders and odometry; otherwise it sees
        the true state at each sample).
    yaw_rate : str
        ``[sensors] yaw_rate``: ``"encoders"`` or ``"gyro"``.
    """
    beta = filter_coefficient(sample_time, cutoff_hz)  # the controller's own
    return FirmwareModel(
        sample_time=float(sample_time),
        delay=float(delay),
        beta=beta,
        velocity="encoders" if sensors else "sampled",
        yaw_rate="encoders" if sensors and yaw_rate == "encoders" else "sampled",
        odometry=bool(sensors),
    )


@dataclass(frozen=True)
class _Signal:
    """One measured signal: ``sample`` (row x at t_k), ``increment`` (int row x dt over the
    last sample / Ts) or ``odometry`` (running sum of ``gain (row x_k + row x_k-1)``).
    ``name`` (and unit) names the signal, ``memory`` the odometry's previous ``row x``."""

    kind: str
    row: np.ndarray
    filtered: bool = False
    gain: float = 0.0
    name: tuple[str, str] = ("y", "")
    memory: tuple[str, str] = ("", "")


def _integral_unit(unit: str) -> str:
    return unit[:-2] if unit.endswith("/s") else f"{unit} s"


def _taps(A: np.ndarray, B: np.ndarray, Ts: float, delay: float) -> tuple[np.ndarray, dict[int, np.ndarray]]:
    """``(Phi - I, {lag: Gamma_lag})`` over one sample with the input delay split exactly."""
    whole = math.floor(delay / Ts + 1e-9)
    frac = delay - whole * Ts
    if frac < 1e-9 * Ts:
        frac = 0.0
    if whole + (1 if frac > 0.0 else 0) > MAX_DELAY_STATES:
        raise ConfigError(
            f"delay {delay:g} s at sample time {Ts:g} s is more than {MAX_DELAY_STATES} samples: the exact "
            "sampled model needs one state per sample; use a longer sample time"
        )
    Dx, Gam = _zoh_delta(A, B, Ts)
    if frac == 0.0:
        return Dx, {whole: Gam}
    Da, Gam_a = _zoh_delta(A, B, Ts - frac)
    _, Gam_f = _zoh_delta(A, B, frac)
    return Dx, {whole: Gam_a, whole + 1: Gam_f + Da @ Gam_f}


Taps = dict[int, np.ndarray]
"""``{lag: vector}``: how one input ``u[k - lag]`` enters the core states."""


def _build(
    A: np.ndarray,
    B: np.ndarray,
    signals: Sequence[_Signal],
    G: np.ndarray,
    fw: FirmwareModel,
    closed: Sequence[int],
    delays: Sequence[float] | None = None,
    names: Sequence[tuple[str, str]] = (),
    inputs: Sequence[tuple[str, str]] = (),
) -> tuple[np.ndarray, np.ndarray, list[Taps], list[tuple[str, str]]]:
    """The firmware's core in delta form (see the module notes).

    ``A`` (n, n), ``B`` (n, m): the continuous plant; ``signals``: what the firmware
    measures; ``G`` (m, len(signals)): the linearised law, ``u = -G y_f``; ``closed``:
    the inputs closed inside the core (with their delay states); ``delays``: each
    input's delay, s (default: the firmware's for all).

    Returns ``(D, C, taps, states)``: ``D = A_core - I`` of the core states (plant,
    increments, odometry, filters, the closed inputs' delays), ``C`` (m, n_core) the law's
    rows ``u = -C x_core`` of every input, one :data:`Taps` per input, and the core states'
    ``(name, unit)`` from the plant's ``names`` and the ``inputs``' names.
    """
    n, m = B.shape
    Ts, beta = fw.sample_time, fw.beta
    delays = [fw.delay] * m if delays is None else list(delays)
    inc = [s for s in signals if s.kind == "increment"]
    odo = [s for s in signals if s.kind == "odometry"]
    filt = [k for k, s in enumerate(signals) if s.filtered]
    nr, no = len(inc), len(odo)
    A_aug = np.zeros((n + nr, n + nr))
    A_aug[:n, :n] = A
    for i, sg in enumerate(inc):
        A_aug[n + i, :n] = sg.row
    B_aug = np.vstack([B, np.zeros((nr, m))])
    zoh = []
    for c in range(m):
        Dx, z = _taps(A_aug, B_aug[:, c : c + 1], Ts, delays[c])
        zoh.append({lag: g[:, 0] for lag, g in z.items()})
    i_sig = n  # increments sigma
    i_z2 = i_sig + nr  # odometry: previous row x
    i_z1 = i_z2 + no  # odometry: the estimate
    i_q = i_z1 + no  # filter states
    N = i_q + len(filt)
    i_d = {}
    for c in closed:  # delay states of the closed inputs: u[k-1] .. u[k-max lag]
        i_d[c] = N
        N += max(zoh[c])
    Y = np.zeros((len(signals), N))  # the measured signals as rows over the core
    io = isg = 0
    for k, sg in enumerate(signals):
        if sg.kind == "sample":
            Y[k, :n] = sg.row
        elif sg.kind == "increment":
            Y[k, i_sig + isg] = 1.0 / Ts
            isg += 1
        else:
            Y[k, :n] = sg.gain * sg.row
            Y[k, i_z2 + io] = sg.gain
            Y[k, i_z1 + io] = 1.0
            io += 1
    Yf = Y.copy()
    for iq, k in enumerate(filt):
        assert beta is not None
        Yf[k] = beta * Y[k]
        Yf[k, i_q + iq] += 1.0 - beta
    C = np.asarray(G, dtype=float) @ Yf  # u = -C x_core
    D = np.zeros((N, N))
    D[:n, :n] = Dx[:n, :n]
    D[i_sig : i_sig + nr, :n] = Dx[n:, :n]  # sigma[k+1] = int over the sample: restarts each sample
    D[i_sig : i_sig + nr, i_sig : i_sig + nr] = -np.eye(nr)
    for io, sg in enumerate(odo):
        D[i_z2 + io, :n] = sg.row
        D[i_z2 + io, i_z2 + io] = -1.0
        D[i_z1 + io, :n] = sg.gain * sg.row
        D[i_z1 + io, i_z2 + io] = sg.gain
    for iq, k in enumerate(filt):
        assert beta is not None
        D[i_q + iq] += beta * Y[k]
        D[i_q + iq, i_q + iq] -= beta
    for c in closed:
        n_del = max(zoh[c])
        for lag, g in zoh[c].items():
            if lag == 0:
                D[: n + nr] -= np.outer(g, C[c])
            else:
                D[: n + nr, i_d[c] + lag - 1] += g
        if n_del:
            D[i_d[c]] -= C[c]
            D[i_d[c], i_d[c]] -= 1.0
            for ll in range(1, n_del):
                D[i_d[c] + ll, i_d[c] + ll - 1] = 1.0
                D[i_d[c] + ll, i_d[c] + ll] = -1.0
    taps = []
    for z in zoh:
        t = {}
        for lag, g in z.items():
            v = np.zeros(N)
            v[: n + nr] = g
            t[lag] = v
        taps.append(t)
    plant = list(names) if names else [(f"x{i + 1}", "") for i in range(n)]
    states = plant + [(f"int_{sg.name[0]}", _integral_unit(sg.name[1])) for sg in inc]
    states += [sg.memory for sg in odo] + [sg.name for sg in odo]
    states += [(f"{signals[k].name[0]}_f[k-1]", signals[k].name[1]) for k in filt]
    ins = list(inputs) if inputs else [(f"u{c + 1}", "") for c in range(m)]
    for c in closed:
        states += [(f"{ins[c][0]}[k-{ll}]", ins[c][1]) for ll in range(1, max(zoh[c]) + 1)]
    return D, C, taps, states


def _delay_lines(D: np.ndarray, taps: Sequence[Taps]) -> tuple[np.ndarray, np.ndarray]:
    """``(Dm, Bd)``: the core with one delay line per input of ``taps`` appended (delta form)."""
    n, m = D.shape[0], len(taps)
    N = n + sum(max(t) for t in taps)
    Dm = np.zeros((N, N))
    Bd = np.zeros((N, m))
    Dm[:n, :n] = D
    base = n
    for c, t in enumerate(taps):
        n_del = max(t)
        for lag, g in t.items():
            if lag == 0:
                Bd[:n, c] += g
            else:
                Dm[:n, base + lag - 1] += g
        if n_del:
            Bd[base, c] = 1.0
            for i in range(n_del):
                Dm[base + i, base + i] = -1.0
                if i:
                    Dm[base + i, base + i - 1] = 1.0
        base += n_del
    return Dm, Bd


def _loop(
    name: str,
    description: str,
    D: np.ndarray,
    C: np.ndarray,
    taps: Taps,
    fw: FirmwareModel,
    delay: float,
    states: Sequence[tuple[str, str]],
    u: tuple[str, str],
) -> Loop:
    """A :class:`Loop` broken at the one input ``u`` of ``taps`` (plant-tap form kept, see
    :mod:`.sampled`); ``states``: the core's names and units."""
    Ts = fw.sample_time
    Dm, Bd = _delay_lines(D, [taps])
    states = [*states, *((f"{u[0]}[k-{ll}]", u[1]) for ll in range(1, max(taps) + 1))]
    Cd = np.concatenate([C, np.zeros(Dm.shape[0] - D.shape[0])])[None, :]
    out = Loop(
        name=name,
        description=f"{description}, {fw.text}",
        A=np.eye(Dm.shape[0]) + Dm,
        B=Bd,
        C=Cd,
        dt=Ts,
        delay=delay,
        state_names=tuple(states),
    )
    plant = (_ro(D / Ts), _ro(C[None, :]), tuple((lag, _ro(g / Ts)) for lag, g in sorted(taps.items())))
    out._cache["pform"] = (_ro(Dm / Ts), _ro(Bd / Ts), out.C, plant)
    return out


def _checked(loop: Loop, fw: FirmwareModel) -> None:
    """The sample-time checks of :func:`.sampled.sampled_loop`, on the continuous loop."""
    Ts = fw.sample_time
    if not (Ts > 0 and math.isfinite(Ts)):
        raise ConfigError(f"sample time must be positive, got {Ts}")
    if not (fw.delay >= 0 and math.isfinite(fw.delay)):
        raise ConfigError(f"delay must be >= 0, got {fw.delay}")
    _check_sample_time(loop, Ts)
    Dx, _ = _zoh_delta(np.asarray(loop.A), np.asarray(loop.B), Ts)
    _check_growth(loop, Ts, Dx, [])


def _velocity(fw: FirmwareModel, row: np.ndarray, name: tuple[str, str] = ("v", "m/s")) -> _Signal:
    kind = "increment" if fw.velocity == "encoders" else "sample"
    return _Signal(kind, row, filtered=fw.beta is not None, name=name)


def _yaw_rate(fw: FirmwareModel, row: np.ndarray) -> _Signal:
    kind = "increment" if fw.yaw_rate == "encoders" else "sample"
    return _Signal(kind, row, filtered=fw.beta is not None, name=("theta_dot", "rad/s"))


_TILT_STATES = (("alpha", "rad"), ("alpha_dot", "rad/s"), ("v", "m/s"))
CASCADE_SIGNALS: tuple[tuple[str, str], ...] = (
    ("e_along", "m"),
    ("e_cross", "m"),
    ("e_theta", "rad"),
    ("alpha", "rad"),
    ("alpha_dot", "rad/s"),
    ("e_v", "m/s"),
    ("theta_dot", "rad/s"),
)
"""Short names and units of the error coordinates of :data:`~.cascade_jacobian.CASCADE_STATES`."""
_U = (("u1", "N m"), ("u2", "N m"))


def _with_rebuild(loop: Loop, build: Callable[[float], Loop]) -> Loop:
    """``loop`` with its :attr:`~.kernel.Loop.rebuild` (a partial of a module function: picklable)."""
    object.__setattr__(loop, "rebuild", build)
    return loop


def _tilt_with_delay(robot: RobotParams, gains: InnerGains, fw: FirmwareModel, delay: float) -> Loop:
    return firmware_tilt_loop(robot, gains, fw.with_delay(delay))


def _yaw_with_delay(k: float, fw: FirmwareModel, delay: float) -> Loop:
    return firmware_yaw_loop(k, fw.with_delay(delay))


def firmware_tilt_loop(robot: RobotParams, gains: InnerGains, fw: FirmwareModel) -> Loop:
    """The tilt/velocity loop of eqs. (31)-(32) as the firmware runs it, broken at u2 (N m).

    Measured alpha, alpha' and v (:class:`FirmwareModel`), v filtered; the outer loop
    open (v_d constant). See the module notes.
    """
    A, B = linearize(robot)
    eye = np.eye(3)
    signals = [_Signal("sample", eye[0], name=_TILT_STATES[0]), _Signal("sample", eye[1], name=_TILT_STATES[1])]
    signals.append(_velocity(fw, eye[2]))
    G = gains.as_array()[None, :]
    _checked(Loop(name="tilt", description="", A=A, B=B, C=G), fw)
    D, C, taps, names = _build(A, B, signals, G, fw, closed=(), names=_TILT_STATES, inputs=_U[1:])
    loop = _loop(
        "tilt",
        "tilt/velocity loop, eqs. (31)-(32), broken at the plant input u2 = tau1 + tau2",
        D,
        C[0],
        taps[0],
        fw,
        fw.delay,
        names,
        _U[1],
    )
    return _with_rebuild(loop, partial(_tilt_with_delay, robot, gains, fw))


def firmware_yaw_loop(k: float, fw: FirmwareModel) -> Loop:
    """The inner yaw loop ``theta'' = w`` as the firmware runs it, broken at w (rad/s^2).

    Measured theta' (:class:`FirmwareModel`), filtered; ``w = -k theta'_f`` (eq. 29 without
    its reference terms). See the module notes.
    """
    A, B = np.zeros((1, 1)), np.ones((1, 1))
    G = np.array([[float(k)]])
    _checked(Loop(name="yaw", description="", A=A, B=B, C=G), fw)
    w = ("w", "rad/s^2")
    D, C, taps, names = _build(A, B, [_yaw_rate(fw, np.ones(1))], G, fw, (), names=(("theta_dot", "rad/s"),))
    what = "inner yaw loop theta'' = w, eq. (29), broken at w"
    loop = _loop("yaw", what, D, C[0], taps[0], fw, fw.delay, names, w)
    return _with_rebuild(loop, partial(_yaw_with_delay, k, fw))


def _cascade_plant(
    law: ControlLaw, speed: float, fw: FirmwareModel, full: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple[_Signal, ...], list[tuple[str, str]]]:
    """``(A, B, G, keep, signals, names)`` of the cascade as the firmware sees it (see the module notes).

    The plant states the law never sees (the along-track error under the paper's law, the
    true cross-track error beside the odometry's) are left out, unless ``full``.
    """
    J, Bu, K = cascade_matrices(law, speed)
    F = J + Bu @ K  # the plant alone
    a0 = float(law.outer.a0)
    keep = list(range(7))
    if a0 == 0.0 and not full:
        keep.remove(0)  # the along-track error feeds nothing back (exactly)
    if fw.odometry and not full:
        keep.remove(1)  # the firmware sees its own cross-track estimate, never the true one
    A = F[np.ix_(keep, keep)]
    B = Bu[keep]
    idx = {s: i for i, s in enumerate(keep)}
    eye = np.eye(len(keep))
    signals: list[_Signal] = []
    cols: list[int] = []
    V = abs(float(speed))
    for s in range(7):
        if s == 0 and a0 == 0.0:
            continue
        if s == 1 and fw.odometry:  # y_k = y_k-1 + V Ts (e_th,k + e_th,k-1) / 2 to first order
            odo = _Signal(
                "odometry",
                eye[idx[2]],
                gain=0.5 * V * fw.sample_time,
                name=("e_cross_odometry", "m"),
                memory=("e_theta[k-1]", "rad"),
            )
            signals.append(odo)
        elif s == 5:
            signals.append(_velocity(fw, eye[idx[5]], CASCADE_SIGNALS[5]))
        elif s == 6:
            signals.append(_yaw_rate(fw, eye[idx[6]]))
        else:
            signals.append(_Signal("sample", eye[idx[s]], name=CASCADE_SIGNALS[s]))
        cols.append(s)
    G = K[:, cols]
    return A, B, G, np.array(keep), tuple(signals), [CASCADE_SIGNALS[s] for s in keep]


def firmware_cascade_loops(law: ControlLaw, speed: float, fw: FirmwareModel) -> tuple[Loop, Loop]:
    """The whole cascade as the firmware runs it, broken at u1 and at u2 (N m), all else closed."""
    return _cascade_loop(law, speed, fw, 0), _cascade_loop(law, speed, fw, 1)


def _cascade_loop(law: ControlLaw, speed: float, fw: FirmwareModel, j: int, delay: float | None = None) -> Loop:
    """The cascade broken at input j; ``delay``: that input's delay (default the firmware's)."""
    A, B, G, _, signals, plant = _cascade_plant(law, speed, fw)
    _checked(Loop(name="cascade", description="", A=A, B=B[:, j], C=np.zeros(A.shape[0])), fw)
    name, what = (("u1", "yaw input u1"), ("u2", "tilt/velocity input u2"))[j]
    dj = fw.delay if delay is None else float(delay)
    delays = [fw.delay, fw.delay]
    delays[j] = dj
    D, C, taps, names = _build(A, B, signals, G, fw, closed=(1 - j,), delays=delays, names=plant, inputs=_U)
    loop = _loop(
        f"cascade-{name}",
        f"whole cascade as the firmware runs it (outer + inner loops, model) broken at the {what}, others closed",
        D,
        C[j],
        taps[j],
        fw,
        dj,
        names,
        _U[j],
    )
    return _with_rebuild(loop, partial(_cascade_loop, law, speed, fw, j))


def firmware_cascade_matrices(law: ControlLaw, speed: float, fw: FirmwareModel) -> dict[str, Any]:
    """The sampled cascade with both plant inputs broken, as one discrete system.

    Returns ``Ad`` (the core plus one delay line per input): ``x[k+1] = Ad x[k] + Bd u[k]``,
    ``Dd = Ad - I`` (exact), ``Bd`` (N, 2), ``Cd`` (2, N) with the law ``u = -Cd x``
    (closing ``u = -y`` gives the firmware's closed loop ``Ad - Bd Cd``), ``states``: the
    ``(name, unit)`` of each state (all seven error coordinates, then the increments,
    odometry, filters, delays), and ``keep``: the error coordinates among them (all).
    The true along-track error of the paper's law and the true cross-track error beside
    the odometry's estimate are states the law never sees: marginal modes (z = 1) of the
    closed loop, as on the robot (the odometry drifts).
    """
    A, B, G, keep, signals, plant = _cascade_plant(law, speed, fw, full=True)
    D, C, taps, names = _build(A, B, signals, G, fw, closed=(), names=plant, inputs=_U)
    Dm, Bd = _delay_lines(D, taps)
    Cd = np.zeros((2, Dm.shape[0]))
    Cd[:, : D.shape[0]] = C
    for c, t in enumerate(taps):
        names += [(f"{_U[c][0]}[k-{ll}]", _U[c][1]) for ll in range(1, max(t) + 1)]
    return {"Ad": np.eye(Dm.shape[0]) + Dm, "Dd": Dm, "Bd": Bd, "Cd": Cd, "keep": keep, "states": tuple(names)}

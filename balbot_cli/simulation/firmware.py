"""The closed loop as the firmware runs it: sampled controller, ZOH, delay, sensors, motors.

Time line of one sample k (``t_k = k Ts``):

* at ``t_k`` the sensors are read (:mod:`.sensors`) and the controller steps
  (:class:`~balbot_cli.controller.SampledController`, or any object with the same
  ``initial()``/``step()``, e.g. the compiled C export);
* its torque command reaches the motors at ``t_k + delay`` and is held there (zero-order
  hold) until the next command arrives; before the first command the motors get 0;
* the motors deliver the command clipped to their torque-speed line (:mod:`.motor`),
  when a motor is given.

Between two of these instants the command is constant, so the plant (eqs. 12-13) is
integrated with DOP853 at the simulation tolerances from one instant to the next, with
no event: sgn(d_v) switches only inside the controller, at samples. The fall limit is
located within a step from the dense output.

The logged signals (:data:`~balbot_cli.simulation.signals.FIRMWARE_SIGNAL_NAMES`) at each
output time: the true tracking geometry (d, d_v, d_n) from the true state; the reference;
the controller's own outer-law signals (e1, e2, e3, v_d, theta'_d) as it computed them at
its last sample; the torques applied to the wheels at that instant and the torques the
law asked for; and the measurement the controller saw (after its fault policy: a
non-finite field as the last finite value it used).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from ..controller import ControlLaw, SampledController, outer_core
from ..controller.sampled import DEFAULT_MAX_HOLD, Excitation
from ..errors import SimulationError
from ..model import ALPHA, OMEGA3, OMEGA4, OMEGA5, dynamics_core, heading, model_constants
from ..reference import Reference
from .continuous import log_signals, stalled_message
from .metrics import compute_metrics
from .motor import MotorModel
from .result import SimResult
from .sensors import SensorModel, make_sensors
from .settings import SimulationSettings, evaluation_budget
from .signals import FIRMWARE_SIGNAL_NAMES, SIGNAL_NAMES

__all__ = ["FirmwareSettings", "SampledControllerLike", "firmware_grid", "simulate_firmware", "wheel_speeds"]

_EPS = 1e-9
"""Instants closer than this fraction of Ts are the same instant."""


@dataclass(frozen=True, kw_only=True)
class FirmwareSettings:
    """How the firmware runs the controller.

    Attributes
    ----------
    sample_time : float
        Controller period Ts, s.
    delay : float
        From reading the sensors to the torque reaching the motors, s (>= 0).
    velocity_cutoff_hz : float or None
        Cut-off of the controller's first-order filter on v and theta', Hz (``None``: none).
    max_hold : int
        Samples the controller bridges a non-finite measurement field with its last finite
        value before it commands zero torque (the fault policy of
        :mod:`balbot_cli.controller.sampled`).
    target : str or None
        The microcontroller the firmware runs on (``[firmware] target``, a name of
        :data:`balbot_cli.config.targets.MCU_TARGETS`); the simulation does not read it.
    excitation : Excitation or None
        The identification PRBS the controller adds (``[firmware.excitation]``).
    """

    sample_time: float
    delay: float = 0.0
    velocity_cutoff_hz: float | None = None
    max_hold: int = DEFAULT_MAX_HOLD
    target: str | None = None
    excitation: Excitation | None = None


class SampledControllerLike(Protocol):
    """A sampled controller: ``initial()`` state, ``step(state, meas, ref) -> (state, output)``.

    The output is ``(tau1, tau2, tau1_requested, tau2_requested, saturated)``; the state's
    first element is sgn(d_v) (0 before the first step), then the filtered v and theta'.
    """

    name: str

    def initial(self) -> Any: ...

    def step(self, state: Any, meas: Any, ref_raw: Any) -> tuple[Any, Any]: ...


Rhs = Callable[[float, np.ndarray], np.ndarray]


def _plant(law: ControlLaw, motor: MotorModel | None) -> Callable[[float, float], Rhs]:
    """``rhs(tau1, tau2) -> f(t, s)`` with the motors' torque-speed limit applied continuously."""
    cm = model_constants(law.robot)
    inv_r, b2r = cm.inv_r, cm.b2r

    def make(tau1: float, tau2: float) -> Rhs:
        if motor is None:

            def rhs(t: float, s: np.ndarray) -> np.ndarray:
                return dynamics_core(s.tolist(), tau1, tau2, cm)

        else:
            k, volts, kt = motor.kt / motor.resistance, motor.supply_voltage, motor.kt  # MotorModel.limits inlined

            def rhs(t: float, s: np.ndarray) -> np.ndarray:
                ls = s.tolist()
                fwd = ls[OMEGA4] * inv_r - ls[OMEGA3]
                half = b2r * ls[OMEGA5]
                b1, b2 = kt * (fwd + half), kt * (fwd - half)  # back-EMF of each motor, V
                t1 = min(max(tau1, k * (-volts - b1)), k * (volts - b1))
                t2 = min(max(tau2, k * (-volts - b2)), k * (volts - b2))
                return dynamics_core(ls, t1, t2, cm)

        return rhs

    return make


def wheel_speeds(states: np.ndarray, law: ControlLaw) -> tuple[np.ndarray, np.ndarray]:
    """phi1', phi2' (rad/s, relative to the body) of each state (eq. 13)."""
    cm = model_constants(law.robot)
    fwd = states[:, OMEGA4] * cm.inv_r - states[:, OMEGA3]
    half = cm.b2r * states[:, OMEGA5]
    return fwd + half, fwd - half


class _Stalled(Exception):
    """The run used up its budget of evaluations (``t``: the time reached)."""

    def __init__(self, t: float) -> None:
        self.t = t


def _integrate(
    rhs: Rhs,
    t0: float,
    t1: float,
    x: np.ndarray,
    grid: np.ndarray,
    fall: float,
    settings: SimulationSettings,
    max_nfev: int,
) -> tuple[np.ndarray, list[float], list[np.ndarray], float | None, int]:
    """Integrate ``rhs`` over [t0, t1]; returns (x(t1), logged times, logged states, fall time, nfev).

    ``grid`` holds the output times in (t0, t1]; a fall (|alpha| reaching ``fall``) ends
    the integration at the crossing. More than ``max_nfev`` evaluations raise
    :class:`_Stalled` with the time reached.
    """
    from scipy.integrate import DOP853
    from scipy.optimize import brentq

    solver = DOP853(rhs, t0, x, t1, rtol=settings.rtol, atol=settings.atol, first_step=t1 - t0)
    lt: list[float] = []
    lx: list[np.ndarray] = []
    gi = 0
    while solver.status == "running":
        # a trial step that overflows (a whole sample period on a stiff loop) gives a
        # non-finite error estimate, which the step-size control rejects: not a warning
        with np.errstate(over="ignore", invalid="ignore"):
            message = solver.step()
        if message is not None:
            raise SimulationError(f"solver failed at t = {solver.t:.4g} s: {message}")  # the caller names the run
        if solver.nfev > max_nfev:
            raise _Stalled(solver.t)
        ta, tb = solver.t_old, solver.t
        end = tb >= t1
        dense = None
        if abs(solver.y[ALPHA]) >= fall:
            sol = solver.dense_output()
            tf = brentq(lambda tt, sol=sol: abs(sol(tt)[ALPHA]) - fall, ta, tb, xtol=1e-12)
            while gi < len(grid) and grid[gi] < tf:
                lt.append(float(grid[gi]))
                lx.append(sol(grid[gi]))
                gi += 1
            xf = sol(tf)
            return xf, [*lt, tf], [*lx, xf], tf, solver.nfev
        while gi < len(grid) and (grid[gi] <= tb or end):
            if end and grid[gi] >= tb - _EPS * (t1 - t0 + 1e-300):
                lt.append(float(grid[gi]))
                lx.append(solver.y.copy())
            else:
                if dense is None:
                    dense = solver.dense_output()
                lt.append(float(grid[gi]))
                lx.append(dense(grid[gi]))
            gi += 1
    return solver.y.copy(), lt, lx, None, solver.nfev


def firmware_grid(duration: float, output_dt: float) -> np.ndarray:
    """The logged times of a firmware run, s: ``output_dt`` apart from 0, then ``duration``."""
    n_out = math.floor(duration / output_dt + 1e-9) + 1
    t_grid = np.linspace(0.0, (n_out - 1) * output_dt, n_out)
    t_grid[-1] = min(t_grid[-1], duration)
    if t_grid[-1] < duration - 1e-12:
        t_grid = np.append(t_grid, duration)
    return t_grid


def simulate_firmware(
    *,
    law: ControlLaw,
    reference: Reference,
    x0: np.ndarray,
    duration: float,
    settings: SimulationSettings,
    firmware: FirmwareSettings,
    sensors: SensorModel | None = None,
    motor: MotorModel | None = None,
    controller: SampledControllerLike | None = None,
    name: str = "",
    progress: Callable[[float], None] | None = None,
) -> SimResult:
    """Simulate the closed loop as the firmware runs it (see the module notes).

    Parameters
    ----------
    law : ControlLaw
        Controller gains and robot (``tau_max`` saturates in the controller).
    reference : Reference
        The reference trajectory (the firmware evaluates it at each sample).
    x0 : numpy.ndarray, shape (8,)
        Initial state (its pose is the odometry's starting point).
    duration : float
        End time, s.
    settings : SimulationSettings
        Tolerances of the integration between instants, fall limit, output spacing.
    firmware : FirmwareSettings
        Sample time, delay, velocity filter.
    sensors : SensorModel or None
        The firmware's sensors; ``None``: the true state at each sample.
    motor : MotorModel or None
        Torque-speed limit of the motors; ``None``: the command is applied as it is.
    controller : SampledControllerLike or None
        The controller to run; default the Python :class:`~balbot_cli.controller.SampledController`.
    name : str
        Scenario name.
    progress : callable or None
        Called with the fraction of the controller samples done (0..1), about every 1 %.

    Raises
    ------
    SimulationError
        When the integration fails.
    """
    ts, delay = float(firmware.sample_time), float(firmware.delay)
    if controller is None:
        controller = SampledController(law, ts, firmware.velocity_cutoff_hz, firmware.max_hold, firmware.excitation)
    p = law.robot
    fall = math.radians(settings.fall_deg)
    t_grid = firmware_grid(duration, settings.output_dt)
    n_samples = math.floor(duration / ts + 1e-9) + 1
    budget = evaluation_budget(settings, duration, restarts=2 * n_samples)
    eps = _EPS * ts
    make_rhs = _plant(law, motor)
    sens = make_sensors(sensors, p.r, p.b, ts, x0)

    x = np.asarray(x0, dtype=float).copy()
    t = 0.0
    cstate = controller.initial()
    zero = (0.0, 0.0, 0.0, 0.0, False, 0)
    held = zero
    pending: deque[tuple[float, tuple[Any, ...]]] = deque()
    # histories: samples (time, measurement, controller state after the step) and commands (apply time, output)
    samples: list[tuple[float, tuple[float, ...], Any]] = []
    commands: list[tuple[float, Any]] = [(-math.inf, zero)]
    switch_times: list[float] = []
    lt: list[float] = [0.0]
    lx: list[np.ndarray] = [x.copy()]
    gi = 1
    fell_at = 0.0 if abs(x[ALPHA]) >= fall else None
    nfev = 0
    k = 0
    while fell_at is None:
        # what happens at t: a sample, then every command due
        if k < n_samples and k * ts <= t + eps:
            meas = sens.measure(x)
            new_state, out = controller.step(cstate, meas, reference.raw(k * ts))
            out = tuple(out)
            if new_state[0] != cstate[0] and new_state[0] != 0.0 and cstate[0] != 0.0:  # not a (re)start
                switch_times.append(k * ts)
            cstate = new_state
            samples.append((k * ts, tuple(meas), tuple(new_state)))
            pending.append((k * ts + delay, out))
            k += 1
            if progress is not None and (k % max(1, n_samples // 100) == 0 or k == n_samples):
                progress(min(k / n_samples, 1.0))
        while pending and pending[0][0] <= t + eps:
            at, held = pending.popleft()
            commands.append((at, held))
        if t >= duration - eps:
            break
        t_next = min(k * ts if k < n_samples else math.inf, pending[0][0] if pending else math.inf, duration)
        j = gi
        while j < len(t_grid) and t_grid[j] <= t_next + eps:
            j += 1
        try:
            x, seg_t, seg_x, fell_at, nf = _integrate(
                make_rhs(held[0], held[1]), t, t_next, x, t_grid[gi:j], fall, settings, budget - nfev
            )
        except _Stalled as exc:
            raise SimulationError(stalled_message(name, exc.t, budget)) from None
        except SimulationError as exc:
            raise SimulationError(f"{name or 'simulation'}: {exc}") from None
        nfev += nf
        gi = j
        lt += seg_t
        lx += seg_x
        t = t_next
    tt = np.asarray(lt)
    states = np.asarray(lx)
    signals = _log(tt, states, samples, commands, law, reference, motor, eps=eps)
    theta = np.asarray(heading(states, p), dtype=float)
    metrics = compute_metrics(tt, states, signals, fell_at=fell_at, switches=len(switch_times), dt=settings.output_dt)
    for arr in (tt, states, signals, theta):
        arr.setflags(write=False)
    return SimResult(
        scenario=name,
        t=tt,
        states=states,
        theta=theta,
        signals=signals,
        switch_times=tuple(switch_times),
        metrics=metrics,
        nfev=nfev,
        signal_names=FIRMWARE_SIGNAL_NAMES,
    )


def _log(
    t: np.ndarray,
    states: np.ndarray,
    samples: list[tuple[float, tuple[float, ...], Any]],
    commands: list[tuple[float, Any]],
    law: ControlLaw,
    reference: Reference,
    motor: MotorModel | None,
    eps: float,
) -> np.ndarray:
    """The signals of :data:`FIRMWARE_SIGNAL_NAMES` at the logged times (see the module notes)."""
    n = len(t)
    s_times = np.array([s[0] for s in samples]) if samples else np.zeros(0)
    c_times = np.array([c[0] for c in commands])
    si = np.searchsorted(s_times, t + eps, side="right") - 1  # last sample at or before t
    ci = np.searchsorted(c_times, t + eps, side="right") - 1  # command in force at t
    sgn = np.array([samples[i][2][0] if i >= 0 else 1.0 for i in si.tolist()], dtype=float)
    sgn[sgn == 0.0] = 1.0
    base = log_signals(t, states, sgn, law, reference)  # true geometry, reference
    out = np.zeros((n, len(FIRMWARE_SIGNAL_NAMES)))
    out[:, : len(SIGNAL_NAMES)] = base
    col = {name: i for i, name in enumerate(FIRMWARE_SIGNAL_NAMES)}
    o = law.outer
    w1, w2 = wheel_speeds(states, law)
    for i in range(n):
        cmd = commands[int(ci[i])][1]
        tau1, tau2, req1, req2 = cmd[0], cmd[1], cmd[2], cmd[3]
        if motor is not None:
            tau1, tau2 = motor.apply(tau1, float(w1[i])), motor.apply(tau2, float(w2[i]))
        out[i, col["tau1"]], out[i, col["tau2"]] = tau1, tau2
        out[i, col["tau1_requested"]], out[i, col["tau2_requested"]] = req1, req2
        out[i, col["saturated"]] = float(tau1 != req1 or tau2 != req2)
        j = int(si[i])
        if j < 0:
            continue
        ts_k, _, cstate = samples[j]
        mx, my, mth, malpha, malpha_dot = cstate[4:9]  # the measurement as the controller used it
        c_sgn, v_f, thd_f = cstate[0] if cstate[0] != 0.0 else 1.0, cstate[1], cstate[2]
        _, _, _, e1, e2, e3, v_d, thd_d, _ = outer_core(
            mx, my, mth, v_f, thd_f, reference.raw(ts_k), o.a1, o.a2, o.a3, o.d0, o.a0, c_sgn
        )
        out[i, col["e1"]], out[i, col["e2"]], out[i, col["e3"]] = e1, e2, e3
        out[i, col["v_d"]], out[i, col["theta_dot_d"]] = v_d, thd_d
        out[i, col["x_measured"]], out[i, col["y_measured"]], out[i, col["theta_measured"]] = mx, my, mth
        out[i, col["alpha_measured"]], out[i, col["alpha_dot_measured"]] = malpha, malpha_dot
        out[i, col["v_measured"]], out[i, col["theta_dot_measured"]] = v_f, thd_f
    return out

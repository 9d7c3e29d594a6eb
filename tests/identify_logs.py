"""Telemetry logs for the tests of ``balbot_cli.identify``: two independent generators.

* :func:`firmware_log`: balbot's own firmware-faithful loop (``simulate_firmware``: the
  sampled controller, ZOH, delay, encoders, IMU noise and bias), its controller wrapped so
  that a PRBS torque excites the robot (and, optionally, the measured tilt carries a
  mounting offset), written by ``telemetry_from_firmware``;
* :func:`derivation_log`: the equations of motion derived from 3-D geometry in sympy
  (``tests/derivation.py``: Lagrange with multipliers, nothing of eq. 12), integrated by
  scipy's ``solve_ivp`` sample by sample with the torque held, under a sampled state
  feedback written here (not balbot's controller), sensors modelled here.

Neither is tuned to the estimator: the PRBS levels come from the test's own seed.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from scipy.integrate import solve_ivp

from balbot_cli.controller import ControlLaw, OuterLoop, SampledController, YawLoop
from balbot_cli.design import inner_loop_gains
from balbot_cli.identify import Telemetry, telemetry_from_firmware
from balbot_cli.model import RobotParams, initial_state, linearize
from balbot_cli.reference import circle_reference, line_reference
from balbot_cli.simulation import FirmwareSettings, SensorModel, SimulationSettings, simulate_firmware


def divergence_rate(robot: RobotParams) -> float:
    """The open-loop unstable pole of eq. (31), 1/s (from python's own eigenvalues)."""
    a, _ = linearize(robot)
    return float(np.max(np.linalg.eigvals(a).real))


def law_for(robot: RobotParams) -> ControlLaw:
    """A stabilising cascade for ``robot``: tilt poles scaled to its divergence rate."""
    lam = divergence_rate(robot)
    poles = (-1.2 * lam, -1.6 * lam, -2.0 * lam)
    return ControlLaw(
        robot=robot,
        gains=inner_loop_gains(robot, poles),
        yaw=YawLoop(k=8.0, feedforward=True),
        outer=OuterLoop(a1=0.5, a2=1.0, a3=2.0, d0=1.0),
    )


class Excited:
    """A sampled controller with a PRBS torque added to its output (and a tilt offset seen).

    ``amp`` (N m) moves both wheels the same way (tilt and drive), ``yaw_amp`` (N m) them
    opposite (turns); each level is held ``hold`` s. ``tilt_offset`` (rad) is added to the
    measured tilt before the inner controller sees it (the IMU mounted askew).
    """

    name = "excited"

    def __init__(
        self, inner: SampledController, *, sample_time: float, amp: float, yaw_amp: float, hold: float, seed: int,
        tilt_offset: float = 0.0,
    ) -> None:  # fmt: skip
        rng = np.random.default_rng(seed)
        self.inner = inner
        self.levels = rng.choice([-1.0, 1.0], size=(200000, 2))
        self.per = max(1, round(hold / sample_time))
        self.amp, self.yaw_amp, self.tilt_offset = amp, yaw_amp, tilt_offset

    def initial(self) -> tuple[float, ...]:
        return (*self.inner.initial(), 0.0)

    def step(self, state, meas, ref_raw):
        k = int(state[-1])
        m = list(meas)
        m[3] += self.tilt_offset
        new, out = self.inner.step(tuple(state[:-1]), m, ref_raw)
        lv = self.levels[k // self.per]
        e, y = self.amp * lv[0], self.yaw_amp * lv[1]
        t1, t2 = out[0] + e + y, out[1] + e - y
        return (*new, float(k + 1)), (t1, t2, t1, t2, False)


def firmware_log(
    robot: RobotParams,
    *,
    duration: float = 10.0,
    sample_time: float = 0.005,
    delay: float = 0.0,
    sensors: SensorModel | None = None,
    amp: float | None = None,
    yaw_amp: float = 0.0,
    hold: float = 0.05,
    seed: int = 1,
    tilt_offset: float = 0.0,
    turning: bool = False,
) -> Telemetry:
    """A log of ``robot`` balancing (or driving a circle, ``turning``) under PRBS excitation.

    ``amp`` defaults to a torque that tilts the robot by about a degree per hold.
    """
    law = law_for(robot)
    if amp is None:
        amp = 0.02 * robot.m0 * robot.l * robot.g
    ctl = Excited(
        SampledController(law, sample_time), sample_time=sample_time, amp=amp, yaw_amp=yaw_amp, hold=hold,
        seed=seed + 1000, tilt_offset=tilt_offset,
    )  # fmt: skip
    fw = FirmwareSettings(sample_time=sample_time, delay=delay)
    reference = circle_reference((0.0, 1.0), 1.0, 0.5) if turning else line_reference((0.0, 0.0), 0.0, 0.0)
    res = simulate_firmware(
        law=law,
        reference=reference,
        x0=initial_state(robot),
        duration=duration,
        settings=SimulationSettings(output_dt=sample_time, fall_deg=60.0),
        firmware=fw,
        sensors=sensors,
        controller=ctl,
    )
    if res.metrics.fell:
        raise RuntimeError(f"the test robot fell at {res.metrics.fell_at} s")
    # the log's tilt is what the controller used (alpha_measured): the offset the wrapper added is in it
    return telemetry_from_firmware(res, firmware=fw, sensors=sensors, source=f"seed{seed}.csv")


def redraw_sensors(
    truth: Telemetry, *, tilt_noise: float, gyro_noise: float, gyro_bias: float, quantum: float, seed: int
) -> Telemetry:
    """The motion of ``truth`` (a run logged with exact sensors: its tilt, rate and encoder
    angles are the true ones) seen by fresh sensors: white noise, a bias, quantised encoders
    whose count boundaries sit at a random place (where a wheel starts between two counts)."""
    rng = np.random.default_rng(seed)
    n = len(truth)

    def enc(phi: np.ndarray) -> np.ndarray:
        u = rng.uniform(0.0, quantum)
        return np.floor((phi + u) / quantum) * quantum if quantum else phi

    return replace(
        truth,
        tilt=np.asarray(truth.tilt + tilt_noise * rng.standard_normal(n)),
        tilt_rate=np.asarray(truth.tilt_rate + gyro_bias + gyro_noise * rng.standard_normal(n)),
        phi1=enc(np.asarray(truth.phi1)),
        phi2=enc(np.asarray(truth.phi2)),
    )


def derivation_log(
    robot: RobotParams,
    *,
    duration: float = 6.0,
    sample_time: float = 0.01,
    tilt_noise: float = 0.0,
    gyro_noise: float = 0.0,
    gyro_bias: float = 0.0,
    quantum: float = 0.0,
    seed: int = 0,
    amp: float = 0.3,
    yaw_amp: float = 0.1,
) -> Telemetry:
    """A log from the sympy-derived model (see the module notes).

    The controller is a sampled state feedback on (alpha, alpha', v, theta') from the
    true state, gains by a pole placement of the test's own (an LQR-free Ackermann on the
    linearisation taken numerically from the derived model), plus a PRBS torque.
    """
    from derivation import constrained_acceleration

    p = (robot.m0, robot.mw, robot.Jx, robot.Jy, robot.Jz, robot.l, robot.r, robot.b, robot.g)

    def rhs(_t: float, s: np.ndarray, tau: tuple[float, float]) -> np.ndarray:
        q, qd = s[:6], s[6:]
        return np.concatenate([qd, constrained_acceleration(q, qd, tau, p)])

    # q = (x, y, theta, alpha, phi1, phi2); the linear tilt/drive model from finite differences
    def accel(alpha: float, alpha_dot: float, v: float, u2: float) -> np.ndarray:
        # rolling: x' = v, phi' = v/r - alpha' (straight line, theta = 0)
        qd = np.array([v, 0.0, 0.0, alpha_dot, v / robot.r - alpha_dot, v / robot.r - alpha_dot])
        q = np.array([0.0, 0.0, 0.0, alpha, 0.0, 0.0])
        a = constrained_acceleration(q, qd, (0.5 * u2, 0.5 * u2), p)
        return np.array([a[3], a[0]])  # alpha'', v'

    h = 1e-6
    base = accel(0.0, 0.0, 0.0, 0.0)
    cols = [(accel(h, 0, 0, 0) - base) / h, (accel(0, h, 0, 0) - base) / h, (accel(0, 0, h, 0) - base) / h]
    a_mat = np.array([[0.0, 1.0, 0.0], [cols[0][0], cols[1][0], cols[2][0]], [cols[0][1], cols[1][1], cols[2][1]]])
    b_vec = np.array([0.0, *((accel(0, 0, 0, h) - base) / h)])
    lam = float(np.max(np.linalg.eigvals(a_mat).real))
    want = np.poly([-1.2 * lam, -1.6 * lam, -2.0 * lam])
    ctrb = np.column_stack([b_vec, a_mat @ b_vec, a_mat @ a_mat @ b_vec])
    phi = want[0] * np.linalg.matrix_power(a_mat, 3) + want[1] * a_mat @ a_mat + want[2] * a_mat + want[3] * np.eye(3)
    k_gain = np.array([0.0, 0.0, 1.0]) @ np.linalg.solve(ctrb, phi)  # Ackermann: u2 = -k x
    j_yaw = robot.Jz + 0.75 * robot.mw * robot.b**2 + 0.5 * robot.mw * robot.r**2  # about z, upright
    k_yaw = 5.0 * j_yaw * 2.0 * robot.r / robot.b
    rng = np.random.default_rng(seed)
    n = round(duration / sample_time) + 1
    levels = rng.choice([-1.0, 1.0], size=(n, 2))
    per = max(1, round(0.05 / sample_time))
    s = np.zeros(12)
    rows = []
    for k in range(n):
        q, qd = s[:6], s[6:]
        alpha, alpha_dot = q[3], qd[3]
        v = qd[0] * math.cos(q[2]) + qd[1] * math.sin(q[2])
        u2 = -float(k_gain @ np.array([alpha, alpha_dot, v]))
        lv = levels[k // per]
        u1 = -k_yaw * qd[2] + yaw_amp * lv[1]  # damp the yaw rate (pole -5 1/s), excite turns
        u2 += amp * lv[0]
        tau = (0.5 * (u2 + u1), 0.5 * (u2 - u1))
        rows.append((k * sample_time, alpha, alpha_dot, q[4], q[5], tau[0], tau[1]))
        if k == n - 1:
            break
        sol = solve_ivp(rhs, (0.0, sample_time), s, args=(tau,), method="DOP853", rtol=1e-10, atol=1e-12)
        s = sol.y[:, -1]
    arr = np.array(rows)
    noise = rng.standard_normal((n, 2))

    def enc(phi: np.ndarray) -> np.ndarray:
        rel = phi - phi[0]
        return np.floor(rel / quantum) * quantum if quantum else rel

    return Telemetry(
        source="derivation.csv",
        t=arr[:, 0],
        tilt=arr[:, 1] + tilt_noise * noise[:, 0],
        tilt_rate=arr[:, 2] + gyro_bias + gyro_noise * noise[:, 1],
        phi1=enc(arr[:, 3]),
        phi2=enc(arr[:, 4]),
        tau1=arr[:, 5],
        tau2=arr[:, 6],
        yaw_rate=None,
        lines=np.arange(n) + 1,
        sample_time=sample_time,
    )

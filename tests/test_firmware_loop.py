"""The sampled-loop analysis is of the loop that ships.

The firmware's loop is built here from the code that runs: the sensors' measurement
(``simulation.sensors.measure_core``, with its odometry state) and the Python sampled
controller (``controller.sampled.SampledController``, which the exported C equals, with its
velocity filter), each linearised numerically (fourth-order central differences) about
the nominal, fault-free path of a straight line; the plant is the model of eq. (12)
(``model.dynamics``) linearised numerically the same way, held by a ZOH over each sample
with the input delay split by the definition (matrix exponentials of Van Loan). Closed
around each other in one discrete system, broken at u1 or u2, their frequency response
must equal ``balbot analyze``'s at 50 frequencies to 1e-8. sgn(d_v) is held at its
nominal +1 (on the nominal path it does not switch; the along-track term ``e1 = w1 sgn d``
is quadratic either way).

Also: the sampled delay margin is the exact critical delay (checked by eigenvalues of
this independent loop just below and above it), and with ``[firmware]`` the region of
attraction runs the firmware loop.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from independent import _hold

import balbot_cli.controller.sampled as sampled_mod
from balbot_cli import analysis as an
from balbot_cli.config import load_config
from balbot_cli.controller import ControlLaw, OuterLoop, SampledController
from balbot_cli.model import dynamics
from balbot_cli.pipeline import analyze_config, law_from_config
from balbot_cli.reference import line_reference
from balbot_cli.simulation.sensors import SensorModel, measure_core, sensor_constants

FIRMWARE = load_config(Path(__file__).resolve().parents[1] / "examples" / "firmware.toml")


def jacobian(f, x0: np.ndarray, h: np.ndarray) -> np.ndarray:
    """d f / d x at x0 by fourth-order central differences (step h[i] in coordinate i)."""
    x0 = np.asarray(x0, dtype=float)
    cols = []
    for i in range(x0.size):
        e = np.zeros(x0.size)
        e[i] = h[i]
        d = (-f(x0 + 2 * e) + 8 * f(x0 + e) - 8 * f(x0 - e) + f(x0 - 2 * e)) / (12 * h[i])
        cols.append(d)
    return np.array(cols).T


class FirmwareLinear:
    """The firmware's loop, linearised from the running code (see the module notes).

    State ``[s (8), odometry (5), filter (2), delay line of u1, of u2]`` at sample k; the
    plant input is ``(u1, u2)``, ``tau1 = (u2 + u1) / 2``, ``tau2 = (u2 - u1) / 2``.
    """

    def __init__(self, law: ControlLaw, V: float, Ts: float, delay: float, cutoff, sensors: SensorModel | None):
        p = law.robot
        self.Ts = Ts
        s0 = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, V, 0.0])
        T = np.array([[0.5, 0.5], [-0.5, 0.5]])  # (tau1, tau2) from (u1, u2)
        A = jacobian(lambda s: dynamics(s, np.zeros(2), p), s0, np.full(8, 1e-4))
        Bt = jacobian(lambda t: dynamics(s0, t, p), np.zeros(2), np.full(2, 1e-2))
        B = Bt @ T
        # the sample at t_1 = Ts on the line along +x (the differences do not depend on k)
        s1 = s0.copy()
        s1[0] = V * Ts
        s1[2] = s1[3] = V * Ts / p.r  # wheels roll at v / r relative to an upright body
        ref = line_reference((0.0, 0.0), 0.0, V).raw(Ts)
        o0 = np.array([0.0, 0.0, 0.0, 0.0, 0.0])  # odometry after the sample at t_0 = 0
        if sensors is None:  # the true state: x, y, theta, alpha, alpha', v, theta'
            Ms = np.zeros((7, 8))
            for i, j in enumerate((0, 1, None, 4, 5, 6, 7)):
                if j is not None:
                    Ms[i, j] = 1.0
            Ms[2, 2], Ms[2, 3] = p.r / p.b, -p.r / p.b
            Mo, Fs, Fo = np.zeros((7, 5)), np.zeros((5, 8)), np.zeros((5, 5))  # no odometry
        else:
            c = sensor_constants(sensors, p.r, p.b, Ts, s0)

            def sense(z):
                meas, odo = measure_core(list(z[:8]), [0.0, 0.0, 0.0], (*z[8:], True), c)
                return np.array([*meas, *odo[:5]])

            Jm = jacobian(sense, np.concatenate([s1, o0]), np.full(13, 1e-4))
            Ms, Mo, Fs, Fo = Jm[:7, :8], Jm[:7, 8:], Jm[7:, :8], Jm[7:, 8:]
        meas0 = np.array([V * Ts, 0.0, 0.0, 0.0, 0.0, V, 0.0])
        # the Python sampled controller (the one the C export equals), through its public step:
        # one step at t_0 from balbot_init starts it (sgn +1, the filter at the measurement)
        ctrl = SampledController(law, Ts, cutoff)
        state0 = ctrl.initial()
        state1, _ = ctrl.step(state0, (0.0, 0.0, 0.0, 0.0, 0.0, V, 0.0), line_reference((0.0, 0.0), 0.0, V).raw(0.0))

        def control(z):
            st = list(state1)
            st[1], st[2] = z[7], z[8]  # the filtered v and theta' (the state's second and third entries)
            new, out = ctrl.step(tuple(st), tuple(z[:7]), ref)
            return np.array([out.tau1 - out.tau2, out.tau1 + out.tau2, new[1], new[2]])

        Jc = jacobian(control, np.concatenate([meas0, [V, 0.0]]), np.full(9, 1e-4))
        Cm, Cf = Jc[:, :7], Jc[:, 7:]  # rows u1, u2, v_f', thd_f'
        # ZOH with the delay w Ts + f, from the definition
        w = math.floor(delay / Ts + 1e-9)
        f = delay - w * Ts
        Phi, _ = _hold(A, B, Ts)
        late, Gb = _hold(A, B, Ts - f)
        taps = [(w, Gb)] + ([(w + 1, late @ _hold(A, B, f)[1])] if f > 1e-12 * Ts else [])
        self.nd = max(j for j, _ in taps)
        n = 15 + 2 * self.nd
        self.A = np.zeros((n, n))
        self.Bu = np.zeros((n, 2))  # where u[k] enters (lag 0, or the head of each delay line)
        self.Cu = np.zeros((2, n))  # u[k] from the state
        K = Cm @ np.hstack([Ms, Mo, np.zeros((7, 2))]) + np.hstack([np.zeros((4, 13)), Cf])
        self.Cu[:, :15] = K[:2]
        self.A[:8, :8] = Phi
        self.A[8:13, :8], self.A[8:13, 8:13] = Fs, Fo
        self.A[13:15, :15] = K[2:]
        for c in range(2):
            base = 15 + c * self.nd
            for j, G in taps:
                if j == 0:
                    self.Bu[:8, c] += G[:, c]
                else:
                    self.A[:8, base + j - 1] += G[:, c]
            if self.nd:
                self.Bu[base, c] = 1.0
                for i in range(1, self.nd):
                    self.A[base + i, base + i - 1] = 1.0

    def closed(self) -> np.ndarray:
        """The closed firmware loop."""
        return self.A + self.Bu @ self.Cu

    def loop(self, j: int, w: np.ndarray) -> np.ndarray:
        """balbot's L(e^{j w Ts}) broken at input j (u = -L u): minus the map from the injected u_j to the law's u_j."""
        other = 1 - j
        A = self.A + np.outer(self.Bu[:, other], self.Cu[other])
        out = []
        for z in np.exp(1j * w * self.Ts):
            x = np.linalg.solve(z * np.eye(A.shape[0]) - A, self.Bu[:, j])
            out.append(-(self.Cu[j] @ x))
        return np.array(out)


@pytest.fixture
def _hold_sign(monkeypatch):
    """sgn(d_v) stays at its nominal +1 (see the module notes)."""
    monkeypatch.setattr(sampled_mod, "switch_sign", lambda sgn, d_v: sgn)


def _cases():
    """(name, config): the example firmware; ideal sensors; a gyro, a0 > 0 and a delay of 1.3 samples."""
    sens = FIRMWARE.sensors
    assert sens is not None and sens.yaw_rate == "encoders"
    ideal = dataclasses.replace(FIRMWARE, sensors=None)
    outer = dataclasses.replace(FIRMWARE.controller.outer, a0=0.4)
    other = dataclasses.replace(
        FIRMWARE,
        sensors=dataclasses.replace(sens, yaw_rate="gyro", encoder_cpr=None),
        firmware=dataclasses.replace(FIRMWARE.firmware, delay=0.013, velocity_cutoff_hz=7.0),
        analysis=dataclasses.replace(FIRMWARE.analysis, delay=0.013),  # as the loader copies [firmware]
        controller=dataclasses.replace(FIRMWARE.controller, outer=outer),
    )
    return [("example", FIRMWARE), ("ideal sensors", ideal), ("gyro, a0, 1.3 samples", other)]


def _linear(cfg, law, V):
    fw = cfg.firmware
    sens = None if cfg.sensors is None else dataclasses.replace(cfg.sensors, encoder_cpr=None)
    return FirmwareLinear(law, V, fw.sample_time, fw.delay, fw.velocity_cutoff_hz, sens)


W = np.geomspace(0.05, 0.98 * math.pi / 0.01, 50)


@pytest.mark.slow
@pytest.mark.usefixtures("_hold_sign")
@pytest.mark.parametrize("case", [0, 1, 2])
def test_sampled_cascade_is_the_linearised_firmware(case):
    name, cfg = _cases()[case]
    a = analyze_config(cfg, loci=False)
    law = law_from_config(cfg)
    lin = _linear(cfg, law, a.cascade.speed)
    for j, la in enumerate(a.cascade_sampled):
        L = an.frequency_response(la.loop, W)
        ref = lin.loop(j, W)
        np.testing.assert_allclose(L, ref, rtol=1e-8, atol=1e-8, err_msg=f"{name}: {la.loop.name}")
    # the same closed loop: balbot's poles are the firmware's, but for the modes the law never
    # sees (the true positions beside their estimates, the wheel angles: z = 1) and delay/memory (z = 0)
    ev = np.linalg.eigvals(lin.closed())
    for la in a.cascade_sampled:
        poles = np.asarray(la.poles)
        for z in poles[np.abs(poles) > 1e-9]:
            assert np.min(np.abs(ev - z)) < 1e-6, (name, z)
    rest = [z for z in ev if np.min(np.abs(np.asarray(a.cascade_sampled[0].poles) - z)) > 1e-6]
    assert all(abs(z - 1.0) < 1e-6 or abs(z) < 1e-6 for z in rest), (name, rest)


@pytest.mark.slow
@pytest.mark.usefixtures("_hold_sign")
@pytest.mark.parametrize("case", range(3))
def test_sampled_inner_loops_are_the_linearised_firmware(case):
    """The tilt and yaw loops alone: the firmware with the outer gains at zero (v_d = v_r, theta'_d = 0)."""
    name, cfg = _cases()[case]
    a = analyze_config(cfg, loci=False, cascade=False)
    law = law_from_config(cfg)
    inner = dataclasses.replace(law, outer=OuterLoop(a1=0.0, a2=0.0, a3=0.0, d0=1.0, a0=0.0))
    lin = _linear(cfg, inner, 1.0)
    for j, la in ((0, a.yaw_sampled), (1, a.tilt_sampled)):
        np.testing.assert_allclose(
            an.frequency_response(la.loop, W), lin.loop(j, W), rtol=1e-8, atol=1e-8, err_msg=f"{name}: {la.loop.name}"
        )


@pytest.mark.slow
@pytest.mark.usefixtures("_hold_sign")
def test_sampled_delay_margin_is_the_firmwares_critical_delay():
    """The firmware's tilt loop loses stability at exactly delay + its delay margin (the loop
    linearised above, every state, eigenvalues): not at PM / w_c, nor at the phase estimate."""
    cfg = FIRMWARE
    a = analyze_config(cfg, loci=False, cascade=False)
    m = a.tilt_sampled.margins
    law = dataclasses.replace(law_from_config(cfg), outer=OuterLoop(a1=0.0, a2=0.0, a3=0.0, d0=1.0, a0=0.0))
    fw = cfg.firmware
    sens = dataclasses.replace(cfg.sensors, encoder_cpr=None)
    cutoff = fw.velocity_cutoff_hz

    def unstable(extra: float) -> bool:  # the yaw loop (its margin 181 ms) stays stable meanwhile
        ev = np.linalg.eigvals(FirmwareLinear(law, 1.0, fw.sample_time, fw.delay + extra, cutoff, sens).closed())
        return bool(np.any((np.abs(ev) > 1.0 + 1e-12) & (np.abs(ev - 1.0) > 1e-4)))

    tau = m.delay_margin_s
    assert not unstable(tau * (1 - 1e-7)) and unstable(tau * (1 + 1e-7))
    assert not any(unstable(t) for t in np.linspace(0.0, tau * 0.999, 12))
    est = math.radians(m.phase_margin_deg) / m.gain_crossover_rad_s  # PM / w_c: 4 us short of it here
    assert abs(est - tau) > 1e-6 and not unstable(est * (1 + 1e-6))


@pytest.mark.slow
def test_region_of_attraction_runs_the_firmware_loop():
    """With [firmware] the map is the firmware loop's: every cell as single firmware runs
    (scipy's DOP853, not the compiled batch) find it, and it differs from the control law's."""
    from balbot_cli.model import ALPHA, initial_state
    from balbot_cli.pipeline.robust import firmware_plant
    from balbot_cli.robust import RegionSettings, max_recoverable_tilt, region_of_attraction
    from balbot_cli.robust.region import UPRIGHT_DEG
    from balbot_cli.simulation import simulate_firmware

    cfg = FIRMWARE
    law = law_from_config(cfg)
    plant = firmware_plant(cfg)
    assert plant is not None and plant.sensors is not None and plant.motor is not None
    region = RegionSettings(tilt_deg=(-40.0, 40.0), tilt_rate_deg_s=(-200.0, 200.0), points=(5, 3), duration=3.0)
    rmap = region_of_attraction(law, region, cfg.simulation, firmware=plant)
    ideal = region_of_attraction(law, region, cfg.simulation)
    assert rmap.model == "firmware" and ideal.model == "continuous"
    assert not np.array_equal(rmap.recovered, ideal.recovered)  # the firmware loop recovers less here
    assert rmap.max_tilt_at_rest_deg == max_recoverable_tilt(law, cfg.simulation, 3.0, firmware=plant)
    assert rmap.max_tilt_at_rest_deg < ideal.max_tilt_at_rest_deg - 1.0
    for j, rate in enumerate(rmap.tilt_rate_deg_s):
        for i, tilt in enumerate(rmap.tilt_deg):
            res = simulate_firmware(
                law=law,
                reference=line_reference((0.0, 0.0), 0.0, 0.0),
                x0=initial_state(law.robot, alpha=math.radians(tilt), alpha_dot=math.radians(rate)),
                duration=region.duration,
                settings=cfg.simulation,
                firmware=plant.firmware,
                sensors=plant.sensors,
                motor=plant.motor,
            )
            ok = not res.metrics.fell and abs(res.states[-1, ALPHA]) < math.radians(UPRIGHT_DEG)
            assert ok == bool(rmap.recovered[j, i]), (tilt, rate)


@pytest.mark.slow
def test_analysis_pickles_for_the_report_workers():
    """The report draws in worker processes: an analysis (its loops' rebuild included) pickles."""
    import pickle

    a = analyze_config(FIRMWARE, loci=False)
    b = pickle.loads(pickle.dumps(a))
    for la in (b.tilt_sampled, b.yaw_sampled, *(x for x in b.cascade_sampled_loops)):
        lp = la.loop if hasattr(la, "loop") else la
        assert lp.rebuild is not None and lp.rebuild(0.004).delay == 0.004

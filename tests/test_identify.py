"""Grey-box identification: the predictor, the round trip, identifiability, fits, calibration.

Checked against things the estimator does not contain: scipy's DOP853 on ``dynamics``
(the compiled fixed-step predictor), balbot's firmware-faithful loop with noise,
quantised encoders and a delay (the round trip; the truth is the simulated robot), the
equations of motion derived from 3-D geometry in sympy and integrated by scipy under a
controller written in the test (``tests/identify_logs.py``), and the spread of the
estimates over noise seeds (the 95 % intervals' coverage).
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import replace

import numpy as np
import pytest
from identify_logs import derivation_log, firmware_log, redraw_sensors
from scipy.integrate import solve_ivp

from balbot_cli.errors import NumericalError
from balbot_cli.identify import (
    IDENTIFY_FORMAT,
    SensorNuisances,
    Telemetry,
    identify,
    model_fit,
    nuisances_from,
)
from balbot_cli.identify.segments import make_segments, predict_states, rk4_substeps
from balbot_cli.model import RobotParams, dynamics, model_constants
from balbot_cli.simulation import SensorModel

EXAMPLE = RobotParams(m0=8.0, mw=0.5, Jx=0.3, Jy=0.255, Jz=0.075, l=0.3, r=0.1, b=0.4)
"""The example robot of examples/robot.toml."""
NOISY = dict(tilt_noise=math.radians(0.1), gyro_noise=math.radians(0.2), encoder_cpr=2048)
"""The IMU and encoders of examples/firmware.toml."""


def _amp(robot: RobotParams) -> float:
    return 0.05 * robot.m0 * robot.l * robot.g


@pytest.fixture(scope="module")
def planar_log() -> Telemetry:
    """The example robot balancing under a tilt PRBS, example sensors, 2 ms delay, no turns."""
    sensors = SensorModel(**NOISY, gyro_bias=math.radians(0.4), seed=5)
    return firmware_log(EXAMPLE, duration=8.0, delay=0.002, sensors=sensors, seed=5, amp=_amp(EXAMPLE))


@pytest.fixture(scope="module")
def turning_log() -> Telemetry:
    """The same with a yaw PRBS as well, and the IMU mounted 0.8 deg askew."""
    sensors = SensorModel(**NOISY, gyro_bias=math.radians(0.4), seed=6)
    return firmware_log(
        EXAMPLE, duration=8.0, delay=0.002, sensors=sensors, seed=6, amp=_amp(EXAMPLE), yaw_amp=0.3,
        tilt_offset=math.radians(0.8),
    )  # fmt: skip


@pytest.mark.slow
def test_the_compiled_predictor_is_scipys_integration_of_the_model(random_robot):
    """Random robots, states and held torques, delay pieces: RK4 (h lambda <= 0.1, ~1e-6) vs
    DOP853 at 1e-12; a torque one row off would be ~1e-2 away."""
    rng = np.random.default_rng(11)
    for _ in range(3):
        robot = random_robot(rng)
        ts, delay = 0.005, 0.0013
        n = 41
        tau = rng.normal(scale=0.05 * robot.m0 * robot.l * robot.g, size=(n, 2))
        log = Telemetry(
            source="r.csv", t=np.arange(n) * ts, tilt=np.zeros(n), tilt_rate=np.zeros(n), phi1=np.zeros(n),
            phi2=np.zeros(n), tau1=tau[:, 0], tau2=tau[:, 1], yaw_rate=np.zeros(n), lines=np.arange(n) + 1,
            sample_time=ts,
        )  # fmt: skip
        seg = make_segments(log, length=20, delay=delay, nsub=rk4_substeps(robot, ts))
        z = np.column_stack([rng.normal(size=(seg.n_segments, 2)), 0.05 * rng.normal(size=(seg.n_segments, 4))])
        got = predict_states(seg, np.asarray(model_constants(robot))[None], z[None])[0]
        for s in range(seg.n_segments):
            k0 = int(seg.starts[s])
            x = np.array([0.0, 0.0, z[s, 0], z[s, 1], *z[s, 2:]])
            want = [x[[4, 5, 2, 3, 7]]]
            for k in range(k0, k0 + seg.length - 1):
                for lo, hi, row in ((0.0, delay, k - 1), (delay, ts, k)):
                    torque = tau[row]
                    sol = solve_ivp(lambda _t, y, u=torque, p=robot: dynamics(y, u, p), (lo, hi), x,
                                    method="DOP853", rtol=1e-12, atol=1e-14)  # fmt: skip
                    x = sol.y[:, -1]
                want.append(x[[4, 5, 2, 3, 7]])
            scale = np.maximum(np.abs(np.array(want)).max(axis=0), 1e-3)
            assert np.all(np.abs(got[s] - np.array(want)) <= 1e-5 * scale)


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.002, 0.013])
def test_a_noise_free_log_gives_the_robot_exactly(delay):
    """Exact sensors: the estimate is the simulated robot to the integration's accuracy,
    with a delay below one sample or over two (2.6 Ts)."""
    log = firmware_log(EXAMPLE, duration=3.0, delay=delay, sensors=SensorModel(), seed=2, amp=_amp(EXAMPLE))
    start = replace(EXAMPLE, l=0.36, Jy=0.2)
    res = identify([log], robot=start, fit=["l", "Jy"], delay=delay)
    assert res.estimate("l").value == pytest.approx(EXAMPLE.l, rel=1e-6)
    assert res.estimate("Jy").value == pytest.approx(EXAMPLE.Jy, rel=1e-6)
    assert res.robot.l == pytest.approx(EXAMPLE.l, rel=1e-6) and res.robot.m0 == EXAMPLE.m0


@pytest.mark.slow
def test_round_trip_of_the_example_robot_with_its_sensor_nuisances(turning_log):
    """Noise, 2048-count encoders, 2 ms delay, gyro bias and IMU offset; a start 20-30 % off."""
    start = replace(EXAMPLE, l=0.36, Jy=0.2, Jz=0.1)
    res = identify([turning_log], robot=start, fit=["l", "Jy", "Jz", "gyro_bias_dps", "tilt_offset_deg"], delay=0.002)
    truth = {"l": EXAMPLE.l, "Jy": EXAMPLE.Jy, "Jz": EXAMPLE.Jz, "gyro_bias_dps": 0.4, "tilt_offset_deg": 0.8}
    for key, value in truth.items():
        e = res.estimate(key)
        assert e.identifiable and e.sd is not None and e.sd > 0
        assert abs(e.value - value) <= 4.0 * e.sd, key
        assert e.ci95 == pytest.approx((e.value - 1.96 * e.sd, e.value + 1.96 * e.sd))
    assert abs(res.estimate("l").value / EXAMPLE.l - 1) < 0.01
    assert abs(res.estimate("Jy").value / EXAMPLE.Jy - 1) < 0.02
    assert res.nuisances.tilt_offset == pytest.approx(math.radians(res.estimate("tilt_offset_deg").value))
    fit = res.logs[0]
    assert fit.role == "estimation" and fit.overall > 90.0 and all(f > 80.0 for f in fit.fit)
    assert fit.channels == ("tilt", "tilt_rate", "phi_right", "phi_left")
    assert all(w.white for w in fit.whiteness)


@pytest.mark.slow
def test_round_trip_on_random_robots(random_robot):
    """Random robots (balbot's own distribution, Earth's gravity) through the firmware loop."""
    rng = np.random.default_rng(2024)
    done = 0
    while done < 4:
        robot = replace(random_robot(rng), g=9.81)
        if robot.Jy < 0.05 * robot.m0 * robot.l**2:
            continue  # Jy a few % of Jy + m0 l^2: only the sum is measurable to 2 %
        sensors = SensorModel(**NOISY, gyro_bias=math.radians(0.3), seed=done)
        log = firmware_log(robot, duration=10.0, delay=0.002, sensors=sensors, seed=done, amp=_amp(robot))
        start = replace(robot, l=robot.l * 1.25, Jy=robot.Jy * 0.75)
        res = identify([log], robot=start, fit=["l", "Jy", "gyro_bias_dps"], delay=0.002)
        for key, tol in (("l", 0.01), ("Jy", 0.02)):
            e, true = res.estimate(key), getattr(robot, key)
            assert abs(e.value / true - 1) < tol, (key, robot)
            assert abs(e.value - true) < 4.5 * e.sd, (key, robot)
        done += 1


@pytest.mark.slow
def test_the_sympy_derived_model_gives_the_same_robot():
    """A generator independent of balbot's simulator: Lagrange from 3-D geometry, scipy, a
    state feedback of the test's own; exact without noise, consistent with its sd with."""
    start = replace(EXAMPLE, l=0.36, Jy=0.2, Jz=0.1)
    exact = derivation_log(EXAMPLE, duration=3.0, sample_time=0.01, seed=1)
    res = identify([exact], robot=start, fit=["l", "Jy", "Jz"])
    for key in ("l", "Jy", "Jz"):
        assert res.estimate(key).value == pytest.approx(getattr(EXAMPLE, key), rel=1e-5)
    noisy = derivation_log(
        EXAMPLE, duration=6.0, sample_time=0.01, tilt_noise=NOISY["tilt_noise"], gyro_noise=NOISY["gyro_noise"],
        gyro_bias=math.radians(0.3), quantum=2 * math.pi / 2048, seed=2, amp=1.0, yaw_amp=0.3,
    )  # fmt: skip
    res = identify([noisy], robot=start, fit=["l", "Jy", "Jz", "gyro_bias_dps"])
    truth = {"l": EXAMPLE.l, "Jy": EXAMPLE.Jy, "Jz": EXAMPLE.Jz, "gyro_bias_dps": 0.3}
    for key, value in truth.items():
        e = res.estimate(key)
        assert abs(e.value - value) <= 4.0 * e.sd, key
    assert abs(res.estimate("l").value / EXAMPLE.l - 1) < 0.01
    assert abs(res.estimate("Jy").value / EXAMPLE.Jy - 1) < 0.02


@pytest.mark.slow
def test_the_95_percent_intervals_hold_over_noise_seeds():
    """One motion, 40 sensor draws (white IMU noise, a bias, quantised encoders): the truth
    lies in the 95 % interval of l, Jy and the gyro bias about 95 % of the time, and the
    standardised errors have unit spread."""
    truth_log = firmware_log(EXAMPLE, duration=6.0, delay=0.002, sensors=SensorModel(), seed=9, amp=_amp(EXAMPLE))
    start = replace(EXAMPLE, l=0.33, Jy=0.23)
    keys = ("l", "Jy", "gyro_bias_dps")
    truth = {"l": EXAMPLE.l, "Jy": EXAMPLE.Jy, "gyro_bias_dps": 0.3}
    z = {k: [] for k in keys}
    for seed in range(40):
        log = redraw_sensors(
            truth_log, tilt_noise=NOISY["tilt_noise"], gyro_noise=NOISY["gyro_noise"], gyro_bias=math.radians(0.3),
            quantum=2 * math.pi / 2048, seed=seed,
        )  # fmt: skip
        res = identify([log], robot=start, fit=keys, delay=0.002)
        for k in keys:
            e = res.estimate(k)
            z[k].append((e.value - truth[k]) / e.sd)
    for k in keys:
        zk = np.array(z[k])
        inside = float(np.mean(np.abs(zk) < 1.96))
        # 40 draws: the coverage's sd is 3.4 points; the rms of z has sd ~0.11
        assert 0.85 <= inside <= 1.0, (k, inside)
        assert 0.7 <= float(np.sqrt(np.mean(zk**2))) <= 1.35, (k, zk)


@pytest.mark.slow
def test_jz_without_yaw_motion_is_not_identifiable(planar_log):
    start = replace(EXAMPLE, l=0.33, Jz=0.1)
    res = identify([planar_log], robot=start, fit=["l", "Jz", "tau_max"], delay=0.002)
    jz = res.estimate("Jz")
    assert not jz.identifiable and jz.sd is None and jz.ci95 is None and jz.value == 0.1
    assert "singular in the direction of Jz" in jz.reason and "turns" in jz.reason
    assert res.robot.Jz == 0.1  # not written: the config's value stays
    assert res.estimate("l").identifiable and abs(res.estimate("l").value / EXAMPLE.l - 1) < 0.01
    tau = res.estimate("tau_max")
    assert not tau.identifiable and "not in the equations of motion" in tau.reason
    assert res.correlated == ("l",)


@pytest.mark.slow
def test_jz_with_yaw_motion_is(turning_log):
    res = identify([turning_log], robot=replace(EXAMPLE, Jz=0.1), fit=["Jz", "tilt_offset_deg"], delay=0.002)
    e = res.estimate("Jz")
    assert e.identifiable and abs(e.value - EXAMPLE.Jz) < 4 * e.sd and e.sd < 0.01 * EXAMPLE.Jz


@pytest.mark.slow
def test_masses_with_l_and_jy_from_planar_motion_are_not_identifiable(planar_log):
    """Planar motion fixes Jy + m0 l^2, m0 l and m0 + 3 mw: four keys, three numbers."""
    res = identify([planar_log], robot=EXAMPLE, fit=["m0", "mw", "l", "Jy"], delay=0.002)
    for key in ("m0", "mw", "l", "Jy"):
        e = res.estimate(key)
        assert not e.identifiable and e.sd is None and e.value == getattr(EXAMPLE, key)
        assert "along" in e.reason and "weigh m0 and mw" in e.reason
    # the null direction is the one of the three combinations: d(m0 l) = d(m0 + 3 mw) = d(Jy + m0 l^2) = 0
    reason = res.estimate("m0").reason
    coef = {k: float(re.search(rf"([+-]\d\.\d+) {k}\b", reason).group(1)) for k in ("m0", "mw", "l", "Jy")}
    d = {k: coef[k] * getattr(EXAMPLE, k) for k in coef}  # relative coordinates -> absolute changes
    m0, l = EXAMPLE.m0, EXAMPLE.l
    # (the reason prints two decimals: the combinations vanish to that precision)
    assert abs(d["m0"] * l + m0 * d["l"]) < 0.08 * abs(d["m0"] * l)
    assert abs(d["m0"] + 3 * d["mw"]) < 0.08 * abs(d["m0"])
    assert abs(d["Jy"] + d["m0"] * l**2 + 2 * m0 * l * d["l"]) < 0.08 * abs(d["Jy"])
    # weighed masses: l and Jy follow
    res = identify([planar_log], robot=replace(EXAMPLE, l=0.33, Jy=0.23), fit=["l", "Jy"], delay=0.002)
    assert all(e.identifiable for e in res.estimates)


@pytest.mark.slow
def test_a_weak_key_gets_no_made_up_sd(turning_log):
    """Jx enters only through sin^2(alpha): from a few degrees of tilt its sd is large; with
    a tight limit it is reported not identifiable, with a loose one it gets its honest sd."""
    keys = ["Jx", "l", "tilt_offset_deg"]
    tight = identify([turning_log], robot=EXAMPLE, fit=keys, delay=0.002, max_relative_sd=0.01)
    jx = tight.estimate("Jx")
    assert not jx.identifiable and jx.sd is None and "sd would be" in jx.reason and "limit 1 %" in jx.reason
    loose = identify([turning_log], robot=EXAMPLE, fit=keys, delay=0.002, max_relative_sd=10.0)
    jx = loose.estimate("Jx")
    assert jx.identifiable and jx.sd > 0.01 * jx.value and abs(jx.value - EXAMPLE.Jx) < 4.0 * jx.sd


@pytest.mark.slow
def test_the_fit_tells_the_true_robot_from_an_edited_one(turning_log):
    """What min_model_fit compares: the true robot explains its log, Jy halved does not."""
    true = model_fit(turning_log, robot=EXAMPLE, delay=0.002)
    edited = model_fit(turning_log, robot=replace(EXAMPLE, Jy=EXAMPLE.Jy / 2), delay=0.002)
    assert true.overall > 95.0 and edited.overall < true.overall - 10.0
    assert true.whiteness[0].white and not edited.whiteness[0].white
    assert true.nuisances.tilt_offset == pytest.approx(math.radians(0.8), abs=math.radians(0.05))
    assert true.nuisances.gyro_bias == pytest.approx(math.radians(0.4), abs=math.radians(0.05))
    assert true.role == "replay" and true.horizon == 0.5 and true.samples == len(turning_log)
    assert true.measured.shape == true.predicted.shape == (*true.t.shape, 4)
    # the fit's definition: 100 (1 - |y - y_hat| / |y - mean y|) per channel, the mean over them
    y, yh = true.measured.reshape(-1, 4), true.predicted.reshape(-1, 4)
    want = 100 * (1 - np.linalg.norm(y - yh, axis=0) / np.linalg.norm(y - y.mean(axis=0), axis=0))
    assert np.allclose(true.fit, want) and true.overall == pytest.approx(float(np.mean(want)))


@pytest.mark.slow
def test_validation_logs_and_the_json_document(planar_log, turning_log):
    start = replace(EXAMPLE, l=0.33, Jy=0.23)
    res = identify([planar_log], robot=start, fit=["l", "Jy", "Jz"], validate=[turning_log], delay=0.002)
    assert [f.role for f in res.logs] == ["estimation", "validation"]
    doc = json.loads(res.to_json())
    assert doc["format"] == IDENTIFY_FORMAT
    assert set(doc["estimates"]) == {"l", "Jy", "Jz"}
    l_est = doc["estimates"]["l"]
    assert set(l_est) >= {"value", "sd", "ci95", "start", "identifiable", "unit"}
    assert l_est["unit"] == "m" and l_est["start"] == 0.33 and l_est["identifiable"] is True
    assert doc["estimates"]["Jz"]["sd"] is None and doc["estimates"]["Jz"]["ci95"] is None
    assert doc["estimates"]["Jz"]["identifiable"] is False and doc["estimates"]["Jz"]["reason"]
    assert set(doc["correlation"]) == {"l", "Jy"} and doc["correlation"]["l"]["l"] == pytest.approx(1.0)
    assert -1 < doc["correlation"]["l"]["Jy"] < 1
    for entry, log in zip(doc["logs"], [planar_log, turning_log], strict=True):
        assert entry["samples"] == len(log) and entry["sample_time"] == pytest.approx(0.005)
        assert set(entry["fit"]) == {"tilt", "tilt_rate", "phi_right", "phi_left", "overall"}
    assert doc["fit"]["estimation"] == pytest.approx(res.logs[0].overall)
    assert doc["fit"]["validation"] == pytest.approx(res.logs[1].overall) and doc["fit"]["validation"] > 90
    # the identified robot explains the other log as well as the true one does
    assert res.fit_validation == pytest.approx(model_fit(turning_log, robot=EXAMPLE, delay=0.002).overall, abs=0.5)


@pytest.mark.slow
def test_two_logs_together(planar_log, turning_log):
    start = replace(EXAMPLE, l=0.36, Jy=0.2, Jz=0.1)
    one = identify([turning_log], robot=start, fit=["l", "Jy", "Jz"], delay=0.002)
    both = identify([planar_log, turning_log], robot=start, fit=["l", "Jy", "Jz"], delay=0.002)
    for key in ("l", "Jy"):
        assert both.estimate(key).sd < one.estimate(key).sd  # more data, tighter
        assert abs(both.estimate(key).value - getattr(EXAMPLE, key)) < 4 * both.estimate(key).sd
    assert both.estimate("Jz").identifiable  # from the turning log
    assert len(both.logs) == 2


def test_bad_requests():
    with pytest.raises(ValueError, match="cannot fit 'mass'"):
        identify([], robot=EXAMPLE, fit=["mass"])
    with pytest.raises(ValueError, match="at least one log"):
        identify([], robot=EXAMPLE, fit=["l"])


def test_the_nuisances_of_a_sensor_model():
    assert nuisances_from(None) == SensorNuisances()
    s = SensorModel(gyro_bias=0.01)
    assert nuisances_from(s) == SensorNuisances(gyro_bias=0.01, tilt_offset=float(getattr(s, "tilt_offset", 0.0)))


@pytest.mark.slow
def test_a_robot_whose_prediction_diverges(planar_log):
    """A start absurdly far off: identify stops with a numerical error (exit 3); the replay
    says the robot explains nothing of the log (-inf: the gate fails it), JSON-safe."""
    absurd = replace(EXAMPLE, l=1e-3, Jy=1e-8)
    with pytest.raises(NumericalError, match="diverges") as info:
        identify([planar_log], robot=absurd, fit=["Jy"], delay=0.002)
    assert info.value.exit_code == 3
    fit = model_fit(planar_log, robot=absurd, delay=0.002)
    assert fit.overall == -math.inf and all(f == -math.inf for f in fit.fit)
    assert not any(w.white for w in fit.whiteness)
    doc = json.loads(json.dumps(fit.to_dict(), allow_nan=False))
    assert doc["fit"]["overall"] is None and doc["whiteness"]["tilt"]["white"] is False

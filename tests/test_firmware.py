"""The firmware-faithful loop: sampled controller, ZOH, delay, sensors, motor limit.

Verified against independent things: the continuous simulator (convergence with order 1
as Ts and the delay go to 0), the sampled-loop delay margin of the linear analysis (where
the nonlinear sampled loop loses stability), the torque-speed line of a DC motor written
out here, a hand integration of one held-torque interval, and the noise statistics.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from typer.testing import CliRunner

from balbot_cli import controller as ctl
from balbot_cli import simulation as sim
from balbot_cli.cli import app
from balbot_cli.config import load_config, loads_config
from balbot_cli.controller import SampledController, control_torques
from balbot_cli.errors import ConfigError
from balbot_cli.model import ALPHA, OMEGA3, OMEGA4, OMEGA5, dynamics, initial_state
from balbot_cli.pipeline import analyze_config, law_from_config, make_reference, scenario_initial_state
from balbot_cli.reference import Reference
from balbot_cli.simulation import FirmwareSettings, MotorModel, SensorModel, SimulationSettings, simulate_firmware

ROOT = Path(__file__).resolve().parents[1]
FIRMWARE_TOML = ROOT / "examples" / "firmware.toml"
CFG = load_config(None)
LAW = law_from_config(CFG)
REST = Reference(lambda t: (0.0,) * 8)
runner = CliRunner()


def _circle_kw(duration: float, settings: SimulationSettings | None = None) -> dict:
    sc = CFG.scenario("circle")
    return dict(
        law=LAW,
        reference=make_reference(sc),
        x0=scenario_initial_state(CFG, sc),
        duration=duration,
        settings=settings or CFG.simulation,
    )


def test_the_switching_rule_is_one_definition():
    assert sim.SWITCH_HYSTERESIS is ctl.SWITCH_HYSTERESIS
    h = ctl.SWITCH_HYSTERESIS
    assert ctl.initial_sign(0.0) == 1.0 and ctl.initial_sign(-1e-15) == -1.0
    assert ctl.switch_sign(1.0, -0.5 * h) == 1.0 and ctl.switch_sign(1.0, -2 * h) == -1.0
    assert ctl.switch_sign(-1.0, 0.5 * h) == -1.0 and ctl.switch_sign(-1.0, 2 * h) == 1.0


def test_sampled_step_with_exact_measurements_is_the_continuous_law():
    rng = np.random.default_rng(3)
    c = SampledController(replace(LAW, robot=replace(LAW.robot, tau_max=2.0)), 0.01)
    ref = make_reference(CFG.scenario("circle"))
    for _ in range(200):
        s = initial_state(
            LAW.robot,
            x=rng.normal(),
            y=rng.normal(),
            theta=rng.normal(),
            alpha=0.3 * rng.normal(),
            v=rng.normal(),
            theta_dot=rng.normal(),
            alpha_dot=rng.normal(),
        )
        t = float(rng.uniform(0, 10))
        meas = (s[0], s[1], LAW.robot.r / LAW.robot.b * (s[2] - s[3]), s[4], s[5], s[6], s[7])
        sgn = float(rng.choice([-1.0, 1.0]))
        state, out = c.step((sgn, *c.initial()[1:]), meas, ref.raw(t))
        want = control_torques(s, ref(t), replace(LAW, robot=replace(LAW.robot, tau_max=2.0)), state[0])
        assert np.allclose([out.tau1, out.tau2], want.tau, rtol=1e-13, atol=1e-13)
        assert np.allclose([out.tau1_requested, out.tau2_requested], want.tau_raw, rtol=1e-13, atol=1e-13)
        assert out.saturated == want.saturated


def test_velocity_filter_is_the_exact_first_order_step():
    c = SampledController(LAW, 0.01, velocity_cutoff_hz=5.0)
    beta = 1 - math.exp(-2 * math.pi * 5.0 * 0.01)
    meas = (0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.5)
    state, _ = c.step(c.initial(), meas, REST.raw(0.0))
    assert state[1:3] == (1.0, 0.5)  # the first step starts the filter at the measurement
    state, _ = c.step(state, (*meas[:5], 2.0, 0.0), REST.raw(0.0))
    assert state[1] == pytest.approx(1.0 + beta * 1.0, rel=1e-15)
    assert state[2] == pytest.approx(0.5 * (1 - beta), rel=1e-15)


@pytest.mark.slow
def test_converges_to_the_continuous_run_with_order_one():
    """Noise off, encoders unquantised, Ts and delay = Ts/4 -> 0: the error halves with Ts."""
    st = SimulationSettings(rtol=1e-11, atol=1e-13, output_dt=0.01)
    kw = _circle_kw(2.0, st)
    ref = sim.simulate(**kw)
    errs = []
    for h in (0.008, 0.004, 0.002):
        r = simulate_firmware(firmware=FirmwareSettings(sample_time=h, delay=h / 4), sensors=SensorModel(), **kw)
        assert np.allclose(r.t, ref.t, rtol=0, atol=1e-12)
        errs.append(float(np.max(np.abs(r.states - ref.states))))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert errs[-1] < 0.03
    assert np.all(np.abs(orders - 1.0) < 0.05), (errs, orders)


def _growth(delay: float, duration: float = 14.0) -> float:
    r = simulate_firmware(
        law=LAW,
        reference=REST,
        x0=initial_state(LAW.robot, alpha=0.01),
        duration=duration,
        settings=SimulationSettings(),
        firmware=FirmwareSettings(sample_time=0.01, delay=delay),
    )
    if r.metrics.fell:
        return math.inf
    a = np.abs(r.states[:, ALPHA])
    return float(a[r.t > duration - 4].max() / a[(r.t > 2) & (r.t < 6)].max())


@pytest.mark.slow
def test_sampled_nonlinear_loop_loses_stability_at_the_analysed_delay_margin():
    """At small amplitude, balancing in place at Ts = 10 ms: stable at 0.96 x the sampled delay
    margin of the linear analysis, unstable at 1.04 x (the measured crossover is within 1 %)."""
    a = analyze_config(CFG, sample_time=0.01, delay=0.0, cascade=False, loci=False)
    tau = a.tilt_sampled.margins.delay_margin_s
    assert tau < a.yaw_sampled.margins.delay_margin_s  # the tilt loop is the one that goes
    assert _growth(0.96 * tau) < 0.2
    assert _growth(1.04 * tau) > 1.5


def test_motor_delivers_the_torque_speed_line():
    m = MotorModel(kt=0.2, resistance=1.0, supply_voltage=5.0)  # stall 1.0 N m < the circle's 1.5 N m
    lo, hi = m.limits(10.0)
    assert (lo, hi) == pytest.approx((0.2 * (-5 - 2.0) / 1.0, 0.2 * (5 - 2.0) / 1.0), rel=1e-15)
    r = simulate_firmware(firmware=FirmwareSettings(sample_time=0.01), motor=m, **_circle_kw(6.0))
    tau = np.column_stack([r.signal("tau1"), r.signal("tau2")])
    req = np.column_stack([r.signal("tau1_requested"), r.signal("tau2_requested")])
    s = r.states
    omega = np.column_stack(
        [
            s[:, OMEGA4] / 0.1 - s[:, OMEGA3] + 0.4 / 0.2 * s[:, OMEGA5],
            s[:, OMEGA4] / 0.1 - s[:, OMEGA3] - 0.4 / 0.2 * s[:, OMEGA5],
        ]
    )
    upper, lower = 0.2 * (5.0 - 0.2 * omega), 0.2 * (-5.0 - 0.2 * omega)
    limited = np.abs(tau - req) > 1e-12
    assert limited.sum() > 20 and r.metrics.saturated_time > 0.2
    assert np.all(tau <= upper + 1e-12) and np.all(tau >= lower - 1e-12)
    on_line = np.where(req > upper, upper, lower)
    assert np.allclose(tau[limited], on_line[limited], rtol=1e-12, atol=1e-12)
    assert r.metrics.peak_torque_requested > r.metrics.peak_torque
    # the plant got exactly that: one logged interval integrated by hand with the clipped command
    i = int(np.nonzero(limited.any(axis=1))[0][5])
    cmd = req[i]  # the controller's command held over [t_i, t_i+1) (no delay: output_dt = Ts)

    def rhs(t, x):
        w = (x[OMEGA4] / 0.1 - x[OMEGA3] + 2.0 * x[OMEGA5], x[OMEGA4] / 0.1 - x[OMEGA3] - 2.0 * x[OMEGA5])
        applied = [min(max(c, 0.2 * (-5 - 0.2 * wi)), 0.2 * (5 - 0.2 * wi)) for c, wi in zip(cmd, w, strict=True)]
        return dynamics(x, np.array(applied), LAW.robot)

    sol = solve_ivp(rhs, (r.t[i], r.t[i + 1]), s[i], method="Radau", rtol=1e-11, atol=1e-13)
    assert np.allclose(sol.y[:, -1], s[i + 1], rtol=1e-7, atol=1e-9)


@pytest.mark.slow
def test_sensor_noise_quantisation_and_seed():
    model = SensorModel(
        tilt_noise=math.radians(0.5), gyro_noise=math.radians(1.0), gyro_bias=0.01, encoder_cpr=512, seed=7
    )
    kw = _circle_kw(8.0)
    fw = FirmwareSettings(sample_time=0.01)
    r = simulate_firmware(firmware=fw, sensors=model, **kw)
    n_tilt = r.signal("alpha_measured") - r.states[:, ALPHA]
    n_rate = r.signal("alpha_dot_measured") - r.states[:, OMEGA3]
    assert np.std(n_tilt[1:]) == pytest.approx(math.radians(0.5), rel=0.1)
    assert np.std(n_rate[1:]) == pytest.approx(math.radians(1.0), rel=0.1)
    assert np.mean(n_rate[1:]) == pytest.approx(0.01, abs=4 * math.radians(1.0) / math.sqrt(len(n_rate)))
    # heading from quantised encoders: theta0 + r/b (n1 - n2) 2 pi / cpr, whole counts
    counts = (r.signal("theta_measured") - 0.0) / (0.1 / 0.4) / (2 * math.pi / 512)
    assert np.allclose(counts, np.round(counts), atol=1e-6)
    assert np.max(np.abs(r.signal("theta_measured") - r.theta)) < 2 * (0.1 / 0.4) * 2 * math.pi / 512
    again = simulate_firmware(firmware=fw, sensors=model, **kw)
    assert np.array_equal(again.states, r.states)
    other = simulate_firmware(firmware=fw, sensors=replace(model, seed=8), **kw)
    assert not np.array_equal(other.states, r.states)


@pytest.mark.slow
def test_odometry_without_noise_follows_the_true_pose():
    r = simulate_firmware(firmware=FirmwareSettings(sample_time=0.002), sensors=SensorModel(), **_circle_kw(4.0))
    assert np.max(np.abs(r.signal("x_measured") - r.states[:, 0])) < 2e-3
    assert np.max(np.abs(r.signal("y_measured") - r.states[:, 1])) < 2e-3
    assert np.max(np.abs(r.signal("theta_measured") - r.theta)) < 1e-12


def test_delay_holds_zero_then_the_first_command():
    r = simulate_firmware(
        firmware=FirmwareSettings(sample_time=0.01, delay=0.025),
        settings=replace(CFG.simulation, output_dt=0.005),
        **{k: v for k, v in _circle_kw(0.1).items() if k != "settings"},
    )
    t, tau = r.t, r.signal("tau1")
    assert np.all(tau[t < 0.025 - 1e-12] == 0.0) and np.all(tau[t >= 0.025] != 0.0)
    # each command is held for one sample: constant on [0.025, 0.035), the next from 0.035
    req = r.signal("tau1_requested")
    assert req[np.isclose(t, 0.025)][0] == req[np.isclose(t, 0.03)][0] != req[np.isclose(t, 0.035)][0]


def test_fall_is_located_in_the_firmware_loop():
    r = simulate_firmware(
        law=LAW,
        reference=REST,
        x0=initial_state(LAW.robot, alpha=0.01),
        duration=10.0,
        settings=SimulationSettings(),
        firmware=FirmwareSettings(sample_time=0.01, delay=0.09),
    )
    assert r.metrics.fell and abs(abs(r.states[-1, ALPHA]) - math.radians(60.0)) < 1e-9
    assert r.t[-1] == r.metrics.fell_at


def test_firmware_config_tables():
    cfg = load_config(FIRMWARE_TOML)
    assert cfg.firmware == FirmwareSettings(sample_time=0.01, delay=0.002, velocity_cutoff_hz=20.0)
    assert cfg.sensors.encoder_cpr == 2048 and cfg.sensors.tilt_noise == pytest.approx(math.radians(0.1))
    assert cfg.motor == MotorModel(kt=0.5, resistance=1.2, supply_voltage=24.0)
    # the sampled analysis checks the firmware's loop
    assert (cfg.analysis.sample_time, cfg.analysis.delay) == (0.01, 0.002)
    assert CFG.firmware is None and CFG.analysis.sample_time is None
    # the rest of the file is the default robot's
    assert (cfg.robot, cfg.controller, cfg.scenarios) == (
        CFG.robot,
        CFG.controller,
        CFG.scenarios,
    )


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        ("[analysis]\nsample_time = 0.005", "analysis.sample_time = 0.005 conflicts with firmware.sample_time = 0.01"),
        ("[analysis]\ndelay = 0.001", "analysis.delay = 0.001 conflicts with firmware.delay = 0.002"),
        ("[firmware]\nsample_time = 0", "firmware.sample_time = 0.0: must be in (0, 1]"),
        ("[firmware]\ndelay = 3.0", "firmware.delay = 3.0: must be in [0, 200 x sample_time"),
        ("[firmware]\nvelocity_cutoff_hz = 60.0", "firmware.velocity_cutoff_hz = 60.0: must be below the Nyquist"),
        ("[sensors]\nencoder_cpr = 20.5", "sensors.encoder_cpr = 20.5: expected a whole number >= 1"),
        ("[sensors]\nyaw_rate = 'compass'", "sensors.yaw_rate = 'compass': expected one of encoders, gyro"),
        ("[motor]\nkt = -1", "motor.kt = -1.0: must be in [0.0001, 1000] N m/A"),
        ("[firmware]\nsampletime = 0.01", "firmware.sampletime: unknown key; did you mean 'sample_time'"),
    ],
)
def test_firmware_config_errors(edit, message):
    header, line = edit.split("\n")
    table = header.strip("[]")
    key = line.split("=")[0].strip()
    lines = FIRMWARE_TOML.read_text().split("\n")
    start = next(i for i, s in enumerate(lines) if s.split("#")[0].strip() == f"[{table}]")
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("[")), len(lines))
    lines = [s for i, s in enumerate(lines) if not (start < i < end and s.split("=")[0].strip() == key)]
    lines.insert(start + 1, line)
    with pytest.raises(ConfigError) as exc:
        loads_config("\n".join(lines), "fw.toml")
    assert str(exc.value).startswith("fw.toml: ") and message in str(exc.value), str(exc.value)


def test_sensors_need_a_firmware_table():
    text = (ROOT / "examples" / "robot.toml").read_text() + "\n[sensors]\ntilt_noise_deg = 0.1\n"
    with pytest.raises(ConfigError, match=r"^x.toml: sensors: needs a \[firmware\] table"):
        loads_config(text, "x.toml")


@pytest.mark.slow
def test_simulate_cli_runs_the_firmware_loop_and_the_ideal_one(tmp_path):
    r = runner.invoke(app, ["simulate", "line", "--config", str(FIRMWARE_TOML)])
    assert r.exit_code == 0, r.output
    assert "firmware loop, Ts = 0.01 s, delay 0.002 s, sensors modelled, motor limit" in r.output
    r = runner.invoke(app, ["simulate", "line", "--config", str(FIRMWARE_TOML), "--ideal"])
    assert r.exit_code == 0 and "ideal continuous loop" in r.output
    out = tmp_path / "run"
    r = runner.invoke(app, ["simulate", "circle", "--config", str(FIRMWARE_TOML), "--out", str(out)])
    assert r.exit_code == 0, r.output
    header = (out / "trajectory.csv").read_text().split("\n")[0].split(",")
    assert {"tau1_requested", "alpha_measured", "v_measured"} <= set(header)


@pytest.mark.slow
def test_check_gates_the_firmware_runs_and_its_sampled_loops():
    import json

    from balbot_cli.pipeline import simulate_scenario

    r = runner.invoke(app, ["check", "--config", str(FIRMWARE_TOML), "--json"])
    assert r.exit_code == 0, r.output
    names = {(c["scope"], c["name"]) for c in json.loads(r.stdout)["checks"]}
    assert ("tilt_loop_sampled", "min_delay_margin_s") in names  # the firmware's Ts and delay are analysed
    from balbot_cli.pipeline import run_pipeline, summarize

    cfg = load_config(FIRMWARE_TOML)
    summary = summarize(run_pipeline(cfg, cascade=False, loci=False)).to_json()
    assert summary["firmware"]["sample_time"] == 0.01 and summary["firmware"]["motor"]["kt"] == 0.5
    assert (summary["sample_time"], summary["delay"]) == (0.01, 0.002)
    fw = simulate_scenario(cfg, "line")
    assert summary["scenarios"]["line"]["max_tilt_deg"] == fw.metrics.max_tilt_deg
    assert fw.signal_names[-1] == "theta_dot_measured"  # it is the firmware run
    assert (
        summary["scenarios"]["line"]["max_tilt_deg"] != simulate_scenario(cfg, "line", ideal=True).metrics.max_tilt_deg
    )
    assert "firmware" not in summarize(run_pipeline(CFG, cascade=False, loci=False)).to_json()


@pytest.mark.slow
def test_report_shows_the_firmware_runs_beside_the_ideal_ones(tmp_path, monkeypatch):
    import re

    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    out = tmp_path / "r.html"
    r = runner.invoke(app, ["report", "--config", str(FIRMWARE_TOML), "--out", str(out)])
    assert r.exit_code == 0, r.output
    html = out.read_text()
    section = html[html.index('<section id="firmware"') :]
    section = section[: section.index("</section>")]
    assert '<a href="#firmware">6. Firmware</a>' in html
    assert "2048 counts/rev" in section and "cut-off 20 Hz" in section
    assert section.count("<svg") == 2 and section.count('<th scope="col" class="num">ideal</th>') == 2
    rows = re.findall(
        r'<th scope="row">max \|α\|</th><td class="num">([^<]+)</td><td class="num">([^<]+)</td>', section
    )
    assert len(rows) == 2 and all(a != b for a, b in rows)

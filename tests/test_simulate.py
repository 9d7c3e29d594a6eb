"""Closed-loop simulation: the paper's section 4, falls, constraints, events, outputs."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest
from typer.testing import CliRunner

from balbot_cli.cli import app
from balbot_cli.config import load_config, loads_config
from balbot_cli.model import dynamics, slip_velocities
from balbot_cli.pipeline import law_from_config, simulate_scenario
from balbot_cli.reference import line_reference
from balbot_cli.simulation import simulate

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = (ROOT / "examples" / "robot.toml").read_text()
CFG = load_config(None)
runner = CliRunner()


@pytest.fixture(scope="module")
def circle():
    return simulate_scenario(CFG, "circle")


@pytest.fixture(scope="module")
def line():
    return simulate_scenario(CFG, "line")


def test_circle_converges_with_the_papers_tilt(circle):
    m = circle.metrics
    assert not m.fell
    assert m.final_error < 0.05  # follows the circle "sufficiently well"
    assert m.settling_time is not None and m.settling_time < 15.0
    assert 8.0 < m.max_tilt_deg < 14.0  # paper: maximum decline 11 deg
    d = circle.signal("d")
    assert d[0] == pytest.approx(math.hypot(0.5, 0.5))
    # tilt settles back to upright after the correction
    assert np.max(np.abs(np.degrees(circle.states[circle.t > 10, 4]))) < 1.0


def test_line_backs_up_then_reverses_and_converges(line):
    m = line.metrics
    assert not m.fell
    v = line.states[:, 6]
    t = line.t
    first_neg = np.argmax(v < -0.05)
    assert v[first_neg] < 0 and t[first_neg] < 1.0  # the robot first moves backwards
    assert m.min_v < -0.1
    # ... stops, reverses and converges to the reference speed
    assert np.any(v[first_neg:] > 0.5)
    assert abs(v[-1] - 1.0) < 1e-3
    assert m.max_tilt_deg < 10.0  # paper: below 10 deg
    assert m.final_error < 0.05
    assert abs(math.degrees(line.theta[-1]) - 90.0) < 0.5


def test_switch_events_are_located_on_d_v_zero(circle, line):
    for res in (circle, line):
        assert res.metrics.switches == len(res.switch_times) >= 1
    # re-evaluate d_v at the located switch times from an independent dense run
    law = law_from_config(CFG)
    ref = line_reference((0.0, 0.0), math.pi / 2, 1.0)
    from scipy.integrate import solve_ivp

    from balbot_cli.controller import control_torques

    x0 = line.states[0]
    sol = solve_ivp(
        lambda t, s: dynamics(s, control_torques(s, ref(t), law).tau, law.robot),
        (0, 3.0),
        x0,
        method="DOP853",
        rtol=1e-11,
        atol=1e-12,
        dense_output=True,
    )
    for ts in line.switch_times:
        if ts < 3.0:
            s = sol.sol(ts)
            th = law.robot.r / law.robot.b * (s[2] - s[3])
            r = ref(ts)
            dv = (r.pos[0] - s[0]) * math.cos(th) + (r.pos[1] - s[1]) * math.sin(th)
            assert abs(dv) < 1e-5


def test_event_restart_matches_a_very_tight_run(line):
    tight = replace(CFG.simulation, rtol=1e-12, atol=1e-13)
    cfg = replace(CFG, simulation=tight)
    ref_run = simulate_scenario(cfg, "line")
    np.testing.assert_allclose(line.states, ref_run.states, atol=2e-5)


def test_no_slip_along_closed_loop(circle):
    p = CFG.robot
    dt = circle.t[1] - circle.t[0]
    s = circle.states
    # positions differentiated numerically vs the constraint velocities
    for k in range(5, len(s) - 5, 97):
        if any(abs(circle.t[k] - ts) < 3 * dt for ts in circle.switch_times):
            continue
        ds = (s[k + 1] - s[k - 1]) / (2 * dt)
        res = slip_velocities(s[k], ds, p)
        assert np.abs(res).max() < 2e-3  # central-difference error at dt = 10 ms
    # and exactly, with the model's own derivative
    for k in range(0, len(s), 101):
        tau = circle.signals[k, [7, 8]]
        assert np.abs(slip_velocities(s[k], dynamics(s[k], tau, p), p)).max() < 1e-12


def test_absurd_gains_fall_and_are_reported():
    text = EXAMPLE.replace("poles = [-4.0, -6.0, -8.0]", "k10 = 5.0\nk11 = 1.0\nk20 = 1.0")
    cfg = loads_config(text, "absurd.toml")
    res = simulate_scenario(cfg, "line")
    assert res.metrics.fell and res.metrics.fell_at is not None
    assert res.status.startswith("fell at t = ")
    assert abs(math.degrees(res.states[-1, 4])) == pytest.approx(60.0, abs=1e-6)


def test_small_torque_limit_cannot_catch_a_large_tilt():
    x0 = np.array([0, 0, 0, 0, math.radians(40), 0, 0, 0])
    law = law_from_config(CFG)
    ref = line_reference((0.0, 0.0), 0.0, 0.0 + 1e-3)
    settings = CFG.simulation
    weak = replace(law, robot=replace(law.robot, tau_max=1.0))
    res = simulate(law=weak, reference=ref, x0=x0, duration=5.0, settings=settings, name="weak")
    assert res.metrics.fell and res.metrics.saturated_time > 0
    strong = simulate(law=law, reference=ref, x0=x0, duration=5.0, settings=settings, name="strong")
    assert not strong.metrics.fell  # unlimited torque catches even 40 deg: that is the model


def test_figure8_and_waypoints_scenarios(tmp_path):
    (tmp_path / "wp.csv").write_text("t,x,y\n0,0,0\n3,1.5,0\n6,3,1\n9,3,3\n12,1.5,4\n15,0,4\n")
    text = EXAMPLE + (
        '\n[scenarios.eight]\nreference = "figure8"\ncenter = [0.0, 0.0]\nsize = 2.0\nperiod = 20.0\n'
        "initial = { x = 0.0, y = -0.3, theta = 0.7 }\nduration = 20.0\n"
        '\n[scenarios.wp]\nreference = "waypoints"\nfile = "wp.csv"\ninitial = { x = 0.0, y = 0.2 }\nduration = 15.0\n'
    )
    (tmp_path / "b.toml").write_text(text)
    cfg = load_config(tmp_path / "b.toml")
    # the along-track error only gets feedback quadratic in d (e1 = w1(d) sgn(d_v) d), so
    # on references whose speed varies (figure eight, spline) a lag of some decimetres remains
    for name, limit in (("eight", 0.3), ("wp", 0.3)):
        res = simulate_scenario(cfg, name)
        assert not res.metrics.fell
        assert res.metrics.final_error < limit, name


@pytest.mark.slow
def test_cli_writes_outputs(tmp_path):
    out = tmp_path / "run"
    r = runner.invoke(app, ["simulate", "line", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "max |alpha|" in r.stdout and "final error d" in r.stdout  # the metrics, as without --out
    assert r.stdout.rstrip().endswith(f"wrote {out}/ (trajectory.csv, metrics.json and the figures)")
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    for col in "t x y theta alpha v theta_dot x_ref y_ref theta_ref v_ref v_d theta_dot_d tau1 tau2 d".split():
        assert col in header
    data = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    assert data.shape[1] == len(header) and data.shape[0] == 2001
    m = json.loads((out / "metrics.json").read_text())
    for key in ("max_tilt_deg", "rms_error", "final_error", "settling_time", "peak_torque", "min_v", "fell"):
        assert key in m
    assert m["loop"] == "continuous" and "controller" not in m
    for name in ("path", "velocity_heading", "tilt"):
        img = mpimg.imread(out / f"{name}.png")
        assert img.shape[0] > 200 and img.shape[1] > 300
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp leftovers


def test_cli_json_summary_list_and_errors(tmp_path):
    r = runner.invoke(app, ["simulate", "circle", "--json"])
    assert r.exit_code == 0
    assert json.loads(r.stdout)["fell"] is False
    r = runner.invoke(app, ["simulate", "line"])
    assert r.exit_code == 0 and "max |alpha|" in r.stdout
    r = runner.invoke(app, ["simulate", "--list"])
    assert r.exit_code == 0 and "circle" in r.stdout and "line" in r.stdout
    r = runner.invoke(app, ["simulate", "circel"])
    assert r.exit_code == 2 and "did you mean 'circle'" in r.stderr
    r = runner.invoke(app, ["simulate"])
    assert r.exit_code == 2 and "name a scenario" in r.stderr


@pytest.mark.slow
def test_cli_fall_exits_1_and_still_writes_the_run(tmp_path):
    text = EXAMPLE.replace("poles = [-4.0, -6.0, -8.0]", "k10 = 5.0\nk11 = 1.0\nk20 = 1.0")
    (tmp_path / "bad.toml").write_text(text)
    out = tmp_path / "run"
    r = runner.invoke(app, ["simulate", "line", "--config", str(tmp_path / "bad.toml"), "--out", str(out)])
    assert r.exit_code == 1 and "fell at t =" in r.stderr
    assert json.loads((out / "metrics.json").read_text())["fell"] is True
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["trajectory.csv", "metrics.json", "path.png", "velocity_heading.png", "tilt.png", "torque.png"]
    )


@pytest.mark.slow
def test_cli_out_keeps_other_files_and_works_in_the_current_folder(tmp_path, monkeypatch):
    out = tmp_path / "keep"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    r = runner.invoke(app, ["simulate", "line", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert (out / "notes.txt").read_text() == "mine" and (out / "metrics.json").exists()
    monkeypatch.chdir(tmp_path)
    r = runner.invoke(app, ["simulate", "line", "--out", "."])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "trajectory.csv").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_start_beyond_the_fall_limit_is_a_fall_at_zero():
    law = law_from_config(CFG)
    x0 = np.array([0, 0, 0, 0, math.radians(70), 0, 0, 0])
    res = simulate(
        law=law, reference=line_reference((0.0, 0.0), 0.0, 1.0), x0=x0, duration=2.0, settings=CFG.simulation
    )
    assert res.metrics.fell and res.metrics.fell_at == 0.0 and len(res.t) == 1


def test_robot_resting_on_a_resting_reference(tmp_path):
    """d_v = 0 identically: no chattering restarts, nothing moves."""
    from balbot_cli.reference import waypoints_reference

    ref = waypoints_reference([(0, 0, 0), (1, 0, 0), (2, 0, 0), (3, 0, 0)])
    law = law_from_config(CFG)
    res = simulate(law=law, reference=ref, x0=np.zeros(8), duration=3.0, settings=CFG.simulation)
    assert res.metrics.switches == 0 and not res.metrics.fell
    assert np.abs(res.states).max() < 1e-12 and len(res.t) == 301


def test_last_sample_is_at_the_end_despite_round_off():
    law = law_from_config(CFG)
    res = simulate(
        law=law,
        reference=line_reference((0.0, 0.0), 0.0, 1.0),
        x0=np.zeros(8),
        duration=0.07,
        settings=CFG.simulation,
    )
    assert res.t[-1] == 0.07 and len(res.t) == 8 and np.all(np.diff(res.t) > 0)


def test_cli_out_is_a_file(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    r = runner.invoke(app, ["simulate", "line", "--out", str(f)])
    assert r.exit_code == 2 and "not a folder" in r.stderr
    assert f.read_text() == "x"


@pytest.mark.slow
def test_a_firmware_run_says_it_was_the_firmware_loop(tmp_path):
    fw = ROOT / "examples" / "firmware.toml"
    text = fw.read_text(encoding="utf-8").replace("duration = 20.0", "duration = 2.0")
    short = tmp_path / "fw.toml"
    short.write_text(text, encoding="utf-8")
    out = tmp_path / "run"
    r = runner.invoke(app, ["simulate", "line", "--config", str(short), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "firmware loop, Ts = 0.01 s" in r.stdout and "max |alpha|" in r.stdout
    m = json.loads((out / "metrics.json").read_text())
    assert m["loop"] == "firmware" and m["controller"] == "python"
    assert (m["sample_time"], m["delay"], m["sensors"], m["motor"]) == (0.01, 0.002, True, True)
    r = runner.invoke(app, ["simulate", "line", "--config", str(short), "--ideal", "--json"])
    assert json.loads(r.stdout)["loop"] == "continuous"

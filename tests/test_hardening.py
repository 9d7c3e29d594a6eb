"""Issue 10, items 4, 9, 15 and 16, each played through the commands.

- 4: a pole placement that the closed loop does not achieve is refused (exit 2, the pole
  named) in design, validate and every command that places a config's poles; physical
  inputs outside the ranges of a real robot are refused with the range.
- 9: a body mass of 1e-300 kg blames robot.m0, in the file it is in.
- 15: waypoints that repeat a place are a stop: the robot stops there without spinning,
  turns in place when the path leaves in a new direction, and a path whose heading jumps
  between stops is refused.
- 16: missing tables are reported together; the README and the example document the
  scenario keys and the ranges.
"""

from __future__ import annotations

import csv
import io
import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from balbot_cli.cli import app
from balbot_cli.config import load_config
from balbot_cli.config.bounds import RANGES
from balbot_cli.design import PLACEMENT_TOL, inner_loop_gains, verify_placement
from balbot_cli.design import inner as design_inner
from balbot_cli.errors import DesignError
from balbot_cli.model import RobotParams
from balbot_cli.reference import WaypointError, waypoints_reference

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = (ROOT / "examples" / "robot.toml").read_text(encoding="utf-8")
POLES = "poles = [-4.0, -6.0, -8.0]"
runner = CliRunner()
ROBOT = RobotParams(m0=8.0, mw=0.5, Jx=0.3, Jy=0.255, Jz=0.075, l=0.3, r=0.1, b=0.4)


def write(tmp_path: Path, text: str, name: str = "balbot.toml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def run(*args: str):
    return runner.invoke(app, list(args))


def _not_warnings(stderr: str) -> list[str]:
    """stderr without the plausibility warnings (issue 19.13) an implausible robot gets beside its error."""
    return [ln for ln in stderr.splitlines() if not ln.startswith("balbot: warning: ")]


def one_line_error(r, *patterns: str) -> str:
    assert r.exit_code == 2, (r.exit_code, r.output)
    lines = _not_warnings(r.stderr)
    assert len(lines) == 1 and lines[0].startswith("balbot: error: "), r.stderr
    for p in patterns:
        assert re.search(p, lines[0]), (p, lines[0])
    return lines[0]


def set_robot(text: str, **values: float) -> str:
    for key, v in values.items():
        text, n = re.subn(rf"^{key} = [^#\n]*", f"{key} = {v!r} ", text, count=1, flags=re.M)
        assert n == 1, key
    return text


# --------------------------------------------------------------------------- item 4


def test_design_refuses_the_1e300_pole_and_writes_nothing(tmp_path):
    cfg = write(tmp_path, EXAMPLE)
    r = run("design", "--config", str(cfg), "--poles=-1e300,-6,-8", "--write", str(cfg))
    one_line_error(r, r"--poles: pole -1e\+300 is faster than 10000 1/s")
    assert cfg.read_text(encoding="utf-8") == EXAMPLE


def test_the_placement_check_alone_catches_the_1e300_pole(monkeypatch):
    """Without the 1e4 1/s bound, the achieved poles (-1e300, -14, 0) are what refuses it."""
    monkeypatch.setattr(design_inner, "MAX_POLE_RATE", math.inf)
    with pytest.raises(DesignError, match=r"pole -[68] of -1e\+300, -6, -8 is not achieved: .* has -?(0|14)"):
        inner_loop_gains(ROBOT, [-1e300, -6, -8])


def test_verify_placement_accepts_round_off_and_refuses_a_wrong_gain():
    for poles in ([-4, -6, -8], [-5, -5, -5], ["-1+50j", "-1-50j", -3], [-1e-3, -1, -1e3], [2, -5, -6]):
        wanted = [complex(z) for z in poles]
        gains = inner_loop_gains(ROBOT, wanted)  # verifies
        verify_placement(ROBOT, wanted, gains)
    gains = inner_loop_gains(ROBOT, [-4, -6, -8])
    off = type(gains)(k10=gains.k10 * (1 + 1e-4), k11=gains.k11, k20=gains.k20)
    with pytest.raises(DesignError, match=r"pole -\d of -4, -6, -8 is not achieved: .* relative error of [0-9.e-]+ "):
        verify_placement(ROBOT, [-4, -6, -8], off)
    assert PLACEMENT_TOL == 1e-7


# a robot at the corners of the ranges (light, tall, small wheels, low gravity) for which
# a triple pole at -1e4 1/s is placed by eq. (39) but not achieved by the closed loop
CORNER = dict(m0=0.01, mw=0.001, Jx=1e-9, Jy=1e-9, Jz=1e-9, l=10.0, r=0.001, g=0.1)


@pytest.mark.parametrize("command", ["validate", "design", "analyze", "simulate", "check", "report"])
def test_a_placement_not_achieved_is_refused_in_every_command(tmp_path, command):
    text = set_robot(EXAMPLE, **CORNER).replace(POLES, "poles = [-1e4, -1e4, -1e4]")
    cfg = write(tmp_path, text)
    args = [command, "--config", str(cfg)]
    if command == "simulate":
        args.append("line")
    if command == "report":
        args += ["--out", str(tmp_path / "r.html")]
    line = one_line_error(run(*args), re.escape(str(cfg)), r"controller\.inner\.poles = \[-10000, -10000, -10000\]")
    assert "pole -10000 of -10000, -10000, -10000 is not achieved" in line
    assert "relative error" in line and "round-off allows" in line
    assert not (tmp_path / "r.html").exists()


def test_design_poles_option_not_achieved(tmp_path):
    cfg = write(tmp_path, set_robot(EXAMPLE, **CORNER))
    r = run("design", "--config", str(cfg), "--poles=-1e4,-1e4,-1e4", "--write", str(cfg))
    one_line_error(r, r"--poles -10000,-10000,-10000: pole -10000 of .* is not achieved")
    assert "poles = [-4.0, -6.0, -8.0]" in cfg.read_text(encoding="utf-8")


def test_gravity_1e300_is_refused_with_the_range_everywhere(tmp_path):
    cfg = write(tmp_path, set_robot(EXAMPLE, g=1e300))
    for args in (["validate"], ["design"], ["simulate", "line"], ["analyze"], ["check"]):
        one_line_error(
            run(*args, "--config", str(cfg)), re.escape(f"{cfg}: robot.g = 1e+300: must be in [0.1, 30] m/s^2")
        )


def test_given_gains_of_1e300_are_refused(tmp_path):
    cfg = write(tmp_path, EXAMPLE.replace(POLES, "k10 = -1e300\nk11 = -2.9\nk20 = -2.9"))
    for args in (["validate"], ["design"], ["simulate", "line"], ["analyze"], ["check"]):
        one_line_error(
            run(*args, "--config", str(cfg)), rf"{re.escape(str(cfg))}: controller\.inner: the gains .*faster"
        )


@pytest.mark.parametrize("key", ["m0", "mw", "Jx", "l", "r", "b", "g", "tau_max"])
def test_each_robot_range_is_enforced_at_both_ends(tmp_path, key):
    rng = RANGES[f"robot.{key}"]
    text = EXAMPLE.replace("# tau_max = 6.0 ", "tau_max = 6.0 ")
    for bad in (rng.lo / 2 if rng.lo > 0 else -1.0, rng.hi * 2):
        cfg = write(tmp_path, set_robot(text, **{key: bad}))
        one_line_error(run("validate", "--config", str(cfg)), re.escape(f"robot.{key} = {bad!r}: must be {rng.text()}"))
    if key not in ("Jx",):  # a box inertia at the edge would break the triangle inequality
        for ok in (rng.lo, rng.hi):
            cfg = write(tmp_path, set_robot(text, **{key: ok}))
            r = run("validate", "--config", str(cfg))
            assert r.exit_code in (0, 2), r.output
            assert f"robot.{key} =" not in "\n".join(_not_warnings(r.stderr)), r.stderr  # the edge is allowed


# --------------------------------------------------------------------------- item 9


def test_a_vanishing_body_mass_blames_m0_in_its_file(tmp_path):
    cfg = write(tmp_path, set_robot(EXAMPLE, m0=1e-300))
    for args in (["validate"], ["design"], ["simulate", "line"]):
        line = one_line_error(run(*args, "--config", str(cfg)))
        assert line == f"balbot: error: {cfg}: robot.m0 = 1e-300: must be in [0.01, 1000] kg (body mass)"
        assert "robot.l" not in line and "pendulum" not in line


def test_the_singular_message_of_the_core_names_all_three_factors():
    robot = RobotParams(m0=1e-300, mw=0.5, Jx=0.3, Jy=0.255, Jz=0.075, l=0.3, r=0.1, b=0.4)
    with pytest.raises(DesignError, match=r"c0 = -m0 l g = .* with m0 = 1e-300 kg, l = 0\.3 m, g = 9\.81"):
        inner_loop_gains(robot, [-4, -6, -8])


# --------------------------------------------------------------------------- item 15


def waypoint_config(tmp_path: Path, rows: list[tuple[float, float, float]], duration: float) -> Path:
    (tmp_path / "route.csv").write_text("t,x,y\n" + "".join(f"{t},{x},{y}\n" for t, x, y in rows))
    text = EXAMPLE + (
        f'\n[scenarios.route]\nreference = "waypoints"\nfile = "route.csv"\n'
        f"initial = {{ x = 0.0, y = 0.0 }}\nduration = {duration}\n"
    )
    return write(tmp_path, text)


def simulate_route(tmp_path: Path, rows, duration: float) -> dict[str, np.ndarray]:
    cfg = waypoint_config(tmp_path, rows, duration)
    out = tmp_path / "run"
    r = run("simulate", "route", "--config", str(cfg), "--out", str(out))
    assert r.exit_code == 0, r.output
    data = list(csv.reader(io.StringIO((out / "trajectory.csv").read_text())))
    cols = np.array(data[1:], dtype=float)
    return {name: cols[:, i] for i, name in enumerate(data[0])}


STOP = [(0, 0, 0), (0.5, 0.5, 0), (1, 1, 0), (2, 1, 0), (3, 1, 0), (4, 2, 0), (5, 3, 0), (6, 4, 0)]


def test_a_stop_is_exact_rest_and_the_spline_does_not_overshoot():
    ref = waypoints_reference(STOP)
    for t in np.linspace(1.0, 3.0, 41):
        s = ref(float(t))
        assert s.speed == 0.0 and tuple(s.pos) == (1.0, 0.0) and s.theta == 0.0 and s.theta_dot == 0.0
    xs = [ref(float(t)).pos[0] for t in np.linspace(0.0, 6.0, 601)]
    assert np.all(np.diff(xs) >= -1e-12)  # x never goes back: no overshoot and reversal
    assert max(xs) <= 4.0 + 1e-12


def test_the_robot_stops_at_a_stop_without_spinning(tmp_path):
    d = simulate_route(tmp_path, STOP, 6.0)
    assert np.all(np.abs(np.unwrap(d["theta_ref"])) < 1e-9)  # the reference never turns
    assert np.max(np.abs(d["theta"])) < math.radians(1.0)  # nor does the robot
    wait = (d["t"] >= 2.0) & (d["t"] <= 3.0)
    assert np.ptp(d["x"][wait]) < 0.1 and np.max(np.abs(d["y"])) < 0.01
    assert np.max(np.abs(np.degrees(d["alpha"]))) < 20.0


@pytest.mark.parametrize(("rows", "turn_deg"), [
    ([(0, 0, 0), (1, 1, 0), (2, 2, 0), (3, 2, 0), (5, 2, 0), (6, 2, 1), (7, 2, 2), (8, 2, 3)], 90.0),
    ([(0, 0, 0), (1, 1, 0), (2, 2, 0), (3, 2, 0), (5, 2, 0), (6, 1, 0), (7, 0, 0), (8, -1, 0)], -180.0),
], ids=["new direction", "reversal"])  # fmt: skip
def test_stop_and_go_in_a_new_direction_turns_in_place(tmp_path, rows, turn_deg):
    ref = waypoints_reference(rows)  # the stop lasts from t = 2 s to t = 5 s
    # while waiting the reference heading turns smoothly, with rate and acceleration consistent
    h = 1e-5
    for t in np.linspace(2.1, 4.9, 7):
        a, b, c = ref(float(t) - h), ref(float(t)), ref(float(t) + h)
        rate = math.remainder(c.theta - a.theta, 2 * math.pi) / (2 * h)
        assert b.speed == 0.0 and rate == pytest.approx(b.theta_dot, rel=1e-5, abs=1e-8)
        assert (c.theta_dot - a.theta_dot) / (2 * h) == pytest.approx(b.theta_ddot, rel=1e-4, abs=1e-6)
    turned = sum(ref(float(t)).theta_dot for t in np.linspace(2.0, 5.0, 3001)[:-1]) * 1e-3  # integral of theta'
    assert math.degrees(turned) == pytest.approx(turn_deg, abs=1e-3)
    assert ref(2.0).theta_dot == 0.0 and ref(5.0).theta_dot == 0.0
    d = simulate_route(tmp_path, rows, 8.0)
    wait = (d["t"] >= 3.0) & (d["t"] <= 5.0)
    theta = np.degrees(np.unwrap(d["theta"]))
    # the robot turns in place by the turn of the path (within a few degrees), not by more
    assert theta[d["t"] <= 5.0][-1] == pytest.approx(turn_deg, abs=5.0)
    assert np.max(np.abs(theta)) < abs(turn_deg) + 5.0
    assert np.ptp(d["x"][wait]) < 0.05 and np.ptp(d["y"][wait]) < 0.05
    assert np.max(np.abs(np.degrees(d["alpha"]))) < 20.0


@pytest.mark.parametrize("rows", [
    [(0, 0, 0), (1, 1, 0), (2, 2, 0), (3, 1, 0), (4, 0, 0)],  # reversal without a stop
    [(0, 0, 0), (1, 1, 0), (2, 1, 1e-3), (3, 0, 0), (4, -1, 0)],  # a hairpin tighter than a robot can turn
], ids=["reversal", "hairpin"])  # fmt: skip
def test_a_heading_jump_between_stops_is_refused(tmp_path, rows):
    cfg = waypoint_config(tmp_path, rows, 4.0)
    for args in (["validate"], ["simulate", "route"], ["check"]):
        one_line_error(
            run(*args, "--config", str(cfg)),
            r"route\.csv: the path reverses or has a cusp near t = [0-9.]+ s: its heading jumps by \d+ deg",
            r"repeat the waypoint",
        )
    with pytest.raises(WaypointError):
        waypoints_reference(rows)


def test_a_waypoint_path_faster_than_a_robot_is_refused(tmp_path):
    cfg = waypoint_config(tmp_path, [(0, 0, 0), (1, 500, 0), (2, 1000, 0)], 2.0)
    one_line_error(run("validate", "--config", str(cfg)), r"reaches 500 m/s at t = .*, faster than 100 m/s")


# --------------------------------------------------------------------------- item 16


def test_missing_controller_tables_are_reported_together(tmp_path):
    start, end = EXAMPLE.index("[controller.inner]"), EXAMPLE.index("[simulation]")
    cfg = write(tmp_path, EXAMPLE[:start] + EXAMPLE[end:])
    line = one_line_error(run("validate", "--config", str(cfg)))
    assert line == f"balbot: error: {cfg}: missing tables [controller.inner], [controller.yaw], [controller.outer]"
    typo = write(tmp_path, EXAMPLE.replace("[controller.yaw]", "[controller.yaww]").replace("[robot]", "[robo]"))
    line = one_line_error(run("validate", "--config", str(typo)))
    assert line.endswith(
        ": unknown tables [robo] (did you mean [robot]?), [controller.yaww] (did you mean [controller.yaw]?)"
    )


def test_the_example_documents_figure8_and_waypoints_and_its_examples_load(tmp_path):
    text = EXAMPLE
    for kind in ("figure8", "waypoints"):
        assert f'#   reference = "{kind}"' in text
    # uncomment the two example tables: they must load as they are written
    head, block = text.split("# Two more kinds of reference", 1)
    body, tail = block.split("\n[requirements]", 1)
    body = "\n".join(ln[4:] if ln.startswith("#   ") else ln for ln in body.splitlines())
    lines = (head + "#" + body + "\n[requirements]" + tail).splitlines()
    (tmp_path / "route.csv").write_text("t,x,y\n0,0,0\n2,1,0\n4,1,0\n6,2,1\n8,3,1\n")
    cfg = load_config(write(tmp_path, "\n".join(lines) + "\n"))
    assert {s.name: s.reference for s in cfg.scenarios} == {
        "circle": "circle",
        "line": "line",
        "eight": "figure8",
        "route": "waypoints",
    }
    assert (ROOT / "balbot_cli" / "data" / "robot.toml").read_text(encoding="utf-8") == text


def test_the_readme_states_every_range_and_the_scenario_keys():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    for key, rng in RANGES.items():
        assert f"| `{key}` | {rng.text()} |" in readme, key
    for kind, keys in {
        "circle": ("radius", "center", "speed"),
        "line": ("start", "heading", "heading_deg", "speed"),
        "figure8": ("center", "size", "period"),
        "waypoints": ("file",),
    }.items():
        row = next(ln for ln in readme.splitlines() if ln.startswith(f"| `{kind}` |"))
        for k in keys:
            assert f"`{k}" in row, (kind, k)
    assert "1e-7" in readme and "1e4 1/s" in readme


def test_ranges_and_example_agree():
    """The example robot sits inside every range (the ranges are not tighter than a real robot)."""
    data = tomllib.loads(EXAMPLE)
    for key, value in data["robot"].items():
        assert value in RANGES[f"robot.{key}"], key


# --------------------------------------------------------------------------- item 14 (progress)


@pytest.mark.parametrize("command", ["simulate", "check", "report"])
def test_progress_is_shown_on_a_terminal_and_silent_otherwise(tmp_path, monkeypatch, command):
    from balbot_cli.cli import common

    text = EXAMPLE.replace("duration = 20.0", "duration = 2.0")
    cfg = write(tmp_path, text)
    args = [command, "--config", str(cfg)]
    args += {"simulate": ["line"], "check": [], "report": ["--out", str(tmp_path / "r.html")]}[command]
    quiet = run(*args)
    assert quiet.exit_code in (0, 1), quiet.output  # short runs fail check's settling limits: exit 1
    assert quiet.stderr == ""  # CliRunner's stderr is not a terminal: no progress
    monkeypatch.setattr(common, "is_tty", lambda: True)
    loud = run(*args)
    assert loud.exit_code == quiet.exit_code, loud.output
    assert loud.stdout == quiet.stdout  # progress goes to stderr only
    # rich redraws ten times a second: some stage of the run is on the bar, with its percentage
    assert f"{command}: " in loud.stderr and "%" in loud.stderr, loud.stderr


def test_simulation_reports_its_progress_to_the_end():
    from balbot_cli.config import load_config as load
    from balbot_cli.pipeline import simulate_scenario

    cfg = load(None)
    seen: list[float] = []
    simulate_scenario(cfg, "line", progress=seen.append, engine="scipy")
    assert len(seen) >= 50 and seen == sorted(seen) and seen[0] < 0.05 and seen[-1] >= 0.99
    seen.clear()
    simulate_scenario(cfg, "line", progress=seen.append, engine="compiled")  # milliseconds: done at once
    assert seen == [1.0]


@pytest.mark.slow
def test_sigterm_during_simulate_out_of_a_long_run_leaves_nothing(tmp_path):
    """Item 14: ``simulate --out`` killed while it writes a long run: exit 143, one line, no staging folder."""
    import signal
    import subprocess
    import sys
    import time

    cfg = write(tmp_path, EXAMPLE.replace("duration = 20.0", "duration = 600.0"))
    out = tmp_path / "run"
    cmd = [
        sys.executable,
        "-c",
        "from balbot_cli.cli import app; app()",
        "simulate",
        "line",
        "-c",
        str(cfg),
        "-o",
        str(out),
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    staged = False
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if out.exists() and any(p.name.startswith(".balbot-") for p in out.iterdir()):
            staged = True
            break
        time.sleep(0.01)
    assert staged, "the run ended before it wrote anything"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert err.strip() == "balbot: error: terminated"
    assert not out.exists() or not any(p.name.startswith(".balbot-") for p in out.iterdir())
    assert not out.exists() or not list(out.iterdir())  # nothing half-written

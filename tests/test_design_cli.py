"""``balbot design``: output, JSON, --write, and one clear line for every bad input."""

from __future__ import annotations

import json
import math
import re
import tomllib
from pathlib import Path

import control
import numpy as np
import pytest
import typer
from independent import eq31_state_space, example_outer_rate
from typer.testing import CliRunner

from balbot_cli.cli import app
from balbot_cli.config import edit as toml_edit
from balbot_cli.config import load_config
from balbot_cli.model import RobotParams
from balbot_cli.numfmt import fmt_num

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "robot.toml"
BASE = EXAMPLE.read_text(encoding="utf-8")
POLES_LINE = "poles = [-4.0, -6.0, -8.0]"
runner = CliRunner()


def closed_loop_poles_pc(p: RobotParams, k10: float, k11: float, k20: float) -> list[complex]:
    """Poles of eq. (31) closed by u2 = -[k10, k11, k20] x, with python-control."""
    A, B = eq31_state_space(p)
    loop = control.feedback(control.ss(A, B, np.eye(3), np.zeros((3, 1))), np.array([[k10, k11, k20]]))
    return [complex(z) for z in loop.poles()]


def assert_same_poles(wanted, got, rtol=1e-9):
    left = [complex(z) for z in got]
    assert len(left) == len(wanted)
    for z in wanted:
        i = int(np.argmin([abs(z - w) for w in left]))
        assert abs(left.pop(i) - z) <= rtol * abs(z), (wanted, got)


def invoke(*args: str):
    return runner.invoke(app, ["design", *args])


def write_config(tmp_path: Path, text: str, name: str = "balbot.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# --------------------------------------------------------------------------- success


def test_json_gains_place_exactly_the_requested_poles():
    """``--poles --json`` gains place exactly the requested poles, on examples/robot.toml."""
    r = invoke("--config", str(EXAMPLE), "--poles", "-5,-6,-7", "--json")
    assert r.exit_code == 0, r.output
    data = json.loads(r.stdout)  # exactly one JSON object on stdout
    assert {"k10", "k11", "k20", "poles", "coefficients", "yaw_pole", "separation"} <= set(data)
    robot = load_config(EXAMPLE).robot
    assert_same_poles([-5, -6, -7], closed_loop_poles_pc(robot, data["k10"], data["k11"], data["k20"]))
    assert_same_poles([-5, -6, -7], [complex(re, im) for re, im in data["poles"]])
    assert set(data["coefficients"]) == {"c0", "c1", "c2", "c3", "d1"}
    assert data["coefficients"]["c0"] == pytest.approx(-8.0 * 0.3 * 9.81)
    assert data["yaw_pole"] == -8.0
    # max(a1 = 0.5, decay rates 0.397 and 1.603 of s^2 + 2 s + 2/pi at v_r = 1 m/s)
    assert data["separation"]["outer_rate"] == pytest.approx(1 + math.sqrt(1 - 2 / math.pi))
    assert data["separation"]["ratio"] == pytest.approx(5.0 / (1 + math.sqrt(1 - 2 / math.pi)))  # slowest inner: -5
    assert data["separation"]["ok"] is True  # 3.1x
    assert data["k10"] < 0 and data["k11"] < 0 and data["k20"] < 0  # docs/errata.md
    assert "warning" not in r.stderr


def test_complex_poles():
    r = invoke("--poles", "-4+2j, -4-2j, -6", "--json")
    assert r.exit_code == 0, r.output
    data = json.loads(r.stdout)
    robot = load_config(None).robot
    assert_same_poles([-4 + 2j, -4 - 2j, -6], closed_loop_poles_pc(robot, data["k10"], data["k11"], data["k20"]))
    assert sorted(data["zeta"]) == pytest.approx([4 / 20**0.5, 4 / 20**0.5, 1.0], rel=1e-12)


def test_i_for_the_imaginary_unit():
    r = invoke("--poles", "-4+2i,-4-2i,-6", "--json")
    assert r.exit_code == 0, r.output
    assert_same_poles([-4 + 2j, -4 - 2j, -6], [complex(*z) for z in json.loads(r.stdout)["poles"]])


def test_human_output_from_config_poles():
    r = invoke()
    assert r.exit_code == 0, r.output
    out = r.stdout
    for text in ("c0 =", "c3 =", "d1 =", "kg^2 m^3", "N m/rad", "N m s/rad", "N m s/m", "wn", "zeta"):
        assert text in out, text
    assert "poles -4, -6, -8 placed" in out
    assert "yaw pole (eq. 30): -8 1/s" in out
    # slowest inner pole -4 over the outer rate of eqs. (23)-(25) at the line speed, closed form
    ratio = f"{fmt_num(4.0 / example_outer_rate(), digits=3)}x"
    assert re.search(rf"separation: .* = {re.escape(ratio)} \(want >= 3x\)", out)
    assert re.search(r"^  -4 +4 +1$", out, re.M)  # pole, wn, zeta
    # one warning line on stderr, exit 0
    assert r.stderr.count("balbot: warning:") == 1 and f"time-scale separation {ratio} < 3x" in r.stderr


def test_fast_inner_poles_have_no_warning():
    r = invoke("--poles", "-10,-12,-14")
    assert r.exit_code == 0, r.output
    assert r.stderr == ""
    # the yaw pole -8 is now the slowest inner pole; the outer rate in closed form
    assert f"= {fmt_num(8.0 / example_outer_rate(), digits=3)}x (want >= 3x)" in r.stdout


def test_config_with_gains_is_judged(tmp_path):
    r = invoke("--poles", "-5,-6,-7", "--json")
    g = json.loads(r.stdout)
    text = BASE.replace(POLES_LINE, f"k10 = {g['k10']!r}\nk11 = {g['k11']!r}\nk20 = {g['k20']!r}")
    path = write_config(tmp_path, text)
    r = invoke("--config", str(path), "--json")
    assert r.exit_code == 0, r.output
    data = json.loads(r.stdout)
    assert data["requested_poles"] is None
    assert (data["k10"], data["k11"], data["k20"]) == (g["k10"], g["k11"], g["k20"])
    assert_same_poles([-5, -6, -7], [complex(*z) for z in data["poles"]])
    r = invoke("--config", str(path))
    assert "gains given in the config" in r.stdout


def test_unstable_given_gains_warn(tmp_path):
    path = write_config(tmp_path, BASE.replace(POLES_LINE, "k10 = 1.0\nk11 = 1.0\nk20 = 1.0"))
    r = invoke("--config", str(path))
    assert r.exit_code == 0, r.output
    assert "balbot: warning: the tilt/velocity loop is unstable" in r.stderr


def test_allow_unstable():
    r = invoke("--poles", "2,-6,-7", "--allow-unstable", "--json")
    assert r.exit_code == 0, r.output
    data = json.loads(r.stdout)
    assert_same_poles([2, -6, -7], closed_loop_poles_pc(load_config(None).robot, data["k10"], data["k11"], data["k20"]))
    assert "unstable" in r.stderr
    assert data["separation"]["ok"] is False


def test_every_option_has_help():
    command = typer.main.get_command(app).commands["design"]
    assert command.help
    for param in command.params:
        assert getattr(param, "help", None), param.name
    r = runner.invoke(app, ["design", "--help"])
    assert r.exit_code == 0
    assert "2/pi a2 v_r/d0" in r.stdout and "--allow-unstable" in r.stdout


# --------------------------------------------------------------------------- --write


def test_write_replaces_poles_by_gains_and_keeps_the_rest(tmp_path):
    path = write_config(tmp_path, BASE)
    r = invoke("--poles", "-5,-6,-7", "--write", str(path), "--json")
    assert r.exit_code == 0, r.output
    data = json.loads(r.stdout)
    assert data["written"] == str(path)
    new = path.read_text(encoding="utf-8")
    inner = tomllib.loads(new)["controller"]["inner"]
    assert inner == {"k10": data["k10"], "k11": data["k11"], "k20": data["k20"]}  # round-trip exact, no poles
    # only the poles line changed: it became a comment that keeps it (and its own comment),
    # then three gain lines; and the figures the old gains measured left [requirements]' comments
    from balbot_cli.config.edit import without_figures

    old_lines, new_lines = BASE.splitlines(), new.splitlines()
    i = old_lines.index(next(x for x in old_lines if x.startswith("poles =")))
    assert new_lines[:i] == old_lines[:i]
    start = old_lines.index("[requirements]")
    stale = {j for j in range(i + 1, len(old_lines)) if j > start and "#" in old_lines[j]}
    for j in range(i + 1, len(old_lines)):
        old_line, new_line = old_lines[j], new_lines[j + 3]
        if j in stale and "(" in old_line.split("#", 1)[1] and new_line != old_line:
            code, comment = old_line.split("#", 1)
            assert new_line.startswith(code.rstrip()) and new_line.endswith(without_figures("#" + comment)), j
        else:
            assert new_line == old_line, (j, old_line, new_line)
    assert new_lines[i].startswith("# replaced by balbot design") and new_lines[i].endswith(old_lines[i])
    assert [x.split(" = ")[0] for x in new_lines[i + 1 : i + 4]] == ["k10", "k11", "k20"]
    assert "# N m/rad" in new_lines[i + 1] and "poles -5, -6, -7" in new_lines[i + 1]
    # a gain line's own comment survives the next --write
    own = new.replace(new_lines[i + 2], new_lines[i + 2].split(" = ")[0] + " = -2.5  # tuned on the bench")
    path.write_text(own, encoding="utf-8")
    r = invoke("--poles", "-5,-6,-7", "--write", str(path))
    assert r.exit_code == 0, r.output
    k11_line = next(x for x in path.read_text(encoding="utf-8").splitlines() if x.startswith("k11 ="))
    assert "# tuned on the bench (N m s/rad, balbot design for poles -5, -6, -7)" in k11_line
    path.write_text(new, encoding="utf-8")
    # the written file is valid and closes the loop at the requested poles
    cfg = load_config(path)
    k = cfg.controller.inner
    assert_same_poles([-5, -6, -7], closed_loop_poles_pc(cfg.robot, k.k10, k.k11, k.k20))
    # writing again updates the gains in place
    r = invoke("--poles", "-10,-12,-14", "--write", str(path))
    assert r.exit_code == 0, r.output
    assert f"wrote k10, k11, k20 to {path}" in r.stdout
    again = path.read_text(encoding="utf-8").splitlines()
    assert len(again) == len(new_lines) and sum(x.startswith("k10 =") for x in again) == 1
    cfg = load_config(path)
    k = cfg.controller.inner
    assert_same_poles([-10, -12, -14], closed_loop_poles_pc(cfg.robot, k.k10, k.k11, k.k20))


def test_write_uses_the_written_file_as_config(tmp_path):
    heavy = BASE.replace("m0 = 8.0 ", "m0 = 12.0 ")
    path = write_config(tmp_path, heavy)
    r = invoke("--poles", "-5,-6,-7", "--write", str(path), "--json")
    assert r.exit_code == 0, r.output
    cfg = load_config(path)
    assert cfg.robot.m0 == 12.0
    k = cfg.controller.inner
    assert_same_poles([-5, -6, -7], closed_loop_poles_pc(cfg.robot, k.k10, k.k11, k.k20))


def test_write_refuses_a_file_with_another_robot(tmp_path):
    target = write_config(tmp_path, BASE.replace("m0 = 8.0 ", "m0 = 12.0 "), "other.toml")
    before = target.read_text(encoding="utf-8")
    r = invoke("--config", str(EXAMPLE), "--poles", "-5,-6,-7", "--write", str(target))
    assert r.exit_code == 2
    assert re.fullmatch(r"balbot: error: --write .*other\.toml: its \[robot\] differs .*\n", r.stderr)
    assert target.read_text(encoding="utf-8") == before
    assert r.stdout == ""


def test_write_never_leaves_a_broken_file(tmp_path, monkeypatch):
    path = write_config(tmp_path, BASE)
    monkeypatch.setattr(toml_edit, "with_gains", lambda text, gains, note="", changed=False: text + "\n[robot]\n")
    r = invoke("--poles", "-5,-6,-7", "--write", str(path))
    assert r.exit_code == 2
    assert "not valid TOML" in r.stderr and len(r.stderr.splitlines()) == 1
    assert path.read_text(encoding="utf-8") == BASE
    assert sorted(p.name for p in tmp_path.iterdir()) == ["balbot.toml"]  # no temporary left


def test_write_to_missing_file(tmp_path):
    r = invoke("--poles", "-5,-6,-7", "--write", str(tmp_path / "nope.toml"))
    assert r.exit_code == 2 and "no such file" in r.stderr
    assert not (tmp_path / "nope.toml").exists()


def test_with_gains_in_an_inline_table():
    text = BASE.replace(
        "[controller.inner]\n# Tilt/velocity law u2 = -k11 alpha' - k10 alpha + k20 (v_d - v), eq. (32).\n"
        "# Either poles (placed by eq. 39) or the gains k10, k11, k20 themselves.\n"
        + POLES_LINE
        + '   # 1/s; complex ones as strings, e.g. "-4+2j"\n',
        "",
    ).replace("[controller.yaw]", "[controller]\ninner = { poles = [-4, -6, -8] }\n\n[controller.yaw]")
    assert "[controller.inner]" not in text
    gains = type("G", (), {"k10": -1.5, "k11": -2.5, "k20": -3.5})()
    new = toml_edit.with_gains(text, gains)
    assert tomllib.loads(new)["controller"]["inner"] == {"k10": -1.5, "k11": -2.5, "k20": -3.5}


# --------------------------------------------------------------------------- bad input: one line, exit 2

BAD = [
    ("two poles", ["--poles", "-5,-6"], r"--poles: expected 3 poles for the tilt/velocity loop, got 2"),
    ("four poles", ["--poles", "-5,-6,-7,-8"], r"expected 3 poles .*got 4"),
    ("no conjugate", ["--poles", "-4+2j,-6,-7"], r"complex pole -4\+2j has no conjugate -4-2j"),
    ("wrong conjugate", ["--poles", "-4+2j,-4-3j,-7"], r"complex pole -4\+2j has no conjugate"),
    ("unstable", ["--poles", "5,-6,-7"], r"pole 5 has real part >= 0: .*unstable \(use --allow-unstable"),
    ("marginal", ["--poles", "0,-6,-7"], r"pole 0 has real part >= 0"),
    ("unstable pair", ["--poles", "1+2j,1-2j,-7"], r"pole 1\+2j has real part >= 0"),
    ("unparsable", ["--poles", "-5,x,-7"], r"--poles '-5,x,-7': item 2 \('x'\): cannot read 'x' as a number"),
    ("empty item", ["--poles", "-5,,-7"], r"--poles '-5,,-7': item 2 is empty"),
    ("empty", ["--poles", ""], r"item 1 is empty"),
    ("not finite", ["--poles", "nan,-6,-7"], r"item 1 \('nan'\): not finite"),
    # config.parse_complex maps every "i" to "j", so "-inf" reads as "-jnf": refused, as "cannot read"
    ("infinite", ["--poles", "-inf,-6,-7"], r"item 1 \('-inf'\): (not finite|cannot read)"),
]


@pytest.mark.parametrize("desc,args,pattern", BAD, ids=[b[0] for b in BAD])
def test_bad_input_is_one_line_and_exit_2(desc, args, pattern):
    r = invoke(*args)
    assert r.exit_code == 2, r.output
    assert r.stdout == ""
    assert "Traceback" not in r.output
    assert len(r.stderr.splitlines()) == 1, r.stderr
    assert r.stderr.startswith("balbot: error: ")
    assert re.search(pattern, r.stderr), r.stderr


def test_bad_input_with_json_prints_no_json():
    r = invoke("--poles", "-5,-6", "--json")
    assert r.exit_code == 2 and r.stdout == ""


def test_config_without_pendulum(tmp_path):
    path = write_config(tmp_path, BASE.replace("l = 0.30 ", "l = 0.0 "))
    r = invoke("--config", str(path), "--poles", "-5,-6,-7")
    assert r.exit_code == 2
    assert len(r.stderr.splitlines()) == 1
    assert re.search(r"robot\.l = 0\.0: must be in \[0\.001, 10\] m .*no pendulum", r.stderr), r.stderr


def test_config_with_numerically_no_pendulum(tmp_path):
    """l = 1e-300 is refused by the loader, with the file, the key and the range."""
    path = write_config(tmp_path, BASE.replace("l = 0.30 ", "l = 1e-300 "))
    r = invoke("--config", str(path))
    assert r.exit_code == 2
    assert len(r.stderr.splitlines()) == 1
    assert r.stderr.startswith(f"balbot: error: {path}: robot.l = 1e-300: must be in [0.001, 10] m"), r.stderr


def test_missing_config(tmp_path):
    r = invoke("--config", str(tmp_path / "nope.toml"))
    assert r.exit_code == 2 and "no such file" in r.stderr


def test_write_with_new_poles_drops_the_figures_the_old_gains_measured(tmp_path):
    """New poles: the figures quoted in [requirements]' comments (the example's "(peak 1.5 N m)")
    measured the old gains and are dropped, the comments' words kept; the config's own poles
    written as gains change nothing they measured, and the figures stay."""
    said = "(peak 1.5 N m)"
    line = next(x for x in BASE.splitlines() if x.startswith("max_torque ="))
    assert said in line
    own = write_config(tmp_path, BASE, "own.toml")
    assert invoke("--write", str(own)).exit_code == 0
    assert line in own.read_text(encoding="utf-8").splitlines()
    new = write_config(tmp_path, BASE, "new.toml")
    assert invoke("--poles", "-5,-6,-7", "--write", str(new)).exit_code == 0
    written = next(x for x in new.read_text(encoding="utf-8").splitlines() if x.startswith("max_torque ="))
    assert said not in written and written.endswith("# N m per wheel requested by the law, before saturation")

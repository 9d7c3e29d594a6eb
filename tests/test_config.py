"""Config loading: the example, the built-in default, and every class of user error."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from cli_run import one_line_error, run, write
from typer.testing import CliRunner

from balbot_cli.cli import app
from balbot_cli.config import default_config_text, load_config, loads_config
from balbot_cli.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "robot.toml"
runner = CliRunner()


def test_builtin_default_is_the_example_robot():
    assert default_config_text() == EXAMPLE.read_text(encoding="utf-8")
    a, b = load_config(None), load_config(EXAMPLE)
    assert a.robot == b.robot and a.controller == b.controller and a.scenarios == b.scenarios


def test_example_loads_with_the_paper_cases():
    cfg = load_config(EXAMPLE)
    assert cfg.robot.m0 == 8.0 and cfg.robot.g == 9.81
    names = [s.name for s in cfg.scenarios]
    assert "circle" in names and "line" in names
    circle = cfg.scenario("circle")
    assert (circle.initial.x, circle.initial.y, circle.initial.theta) == (0.5, 0.5, 0.0)
    line = cfg.scenario("line")
    assert (line.initial.x, line.initial.y, line.initial.theta) == (1.0, 0.0, 0.0)


def edit(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


BASE = EXAMPLE.read_text(encoding="utf-8")

# (description, old text, new text, regex the one-line message must match)
BAD = [
    ("unknown key with suggestion", "m0 = 8.0 ", "mo = 8.0 ", r"robot\.mo: unknown key; did you mean 'm0'\?"),
    ("missing key", "Jz = 0.075 ", "#Jz = 0.075", r"robot\.Jz: missing key"),
    ("wrong type", "m0 = 8.0 ", 'm0 = "heavy" ', r"robot\.m0 = 'heavy': expected a number"),
    ("bool is not a number", "mw = 0.5 ", "mw = true ", r"robot\.mw = True: expected a number"),
    ("negative mass", "m0 = 8.0 ", "m0 = -8.0 ", r"robot\.m0 = -8\.0: must be in \[0\.01, 1000\] kg \(body mass\)"),
    ("zero inertia", "Jy = 0.255 ", "Jy = 0.0 ", r"robot\.Jy = 0\.0: must be in \[1e-09, 100000\] kg m\^2"),
    ("triangle inequality", "Jx = 0.300 ", "Jx = 0.500 ", r"robot\.Jx = 0\.5: violates the triangle inequality"),
    ("r zero", "r = 0.10 ", "r = 0 ", r"robot\.r = 0\.0: must be in \[0\.001, 5\] m \(wheel radius"),
    ("b zero", "b = 0.40 ", "b = 0.0 ", r"robot\.b = 0\.0: must be in \[0\.001, 10\] m \(axle length"),
    ("l zero", "l = 0.30 ", "l = 0.0 ", r"robot\.l = 0\.0: must be in \[0\.001, 10\] m .*no pendulum"),
    (
        "pole count",
        "poles = [-4.0, -6.0, -8.0]",
        "poles = [-4.0, -6.0]",
        r"controller\.inner\.poles = .*expected 3 poles",
    ),
    ("pole without conjugate", "poles = [-4.0, -6.0, -8.0]", 'poles = ["-4+2j", -6.0, -8.0]', r"no conjugate"),
    ("unstable pole", "poles = [-4.0, -6.0, -8.0]", "poles = [4.0, -6.0, -8.0]", r"real part >= 0"),
    (
        "unparsable pole",
        "poles = [-4.0, -6.0, -8.0]",
        'poles = ["-4+x", -6.0, -8.0]',
        r"poles\[0\] = '-4\+x': cannot read",
    ),
    ("poles and gains", "poles = [-4.0, -6.0, -8.0]", "poles = [-4.0, -6.0, -8.0]\nk10 = 1.0", r"not both"),
    ("negative yaw gain", "k = 8.0 ", "k = -8.0 ", r"controller\.yaw\.k = -8\.0: must be in \[1e-06, 10000\] 1/s"),
    ("feedforward not bool", "feedforward = true", 'feedforward = "yes"', r"expected true or false"),
    ("unknown section", "[analysis]", "[analysys]", r"unknown table \[analysys\]; did you mean \[analysis\]\?"),
    (
        "unknown reference",
        'reference = "circle"',
        'reference = "circel"',
        r"reference = 'circel': expected one of .*did you mean 'circle'",
    ),
    ("bad centre", "center = [0.0, 1.0]", "center = [0.0]", r"scenarios\.circle\.center = \[0\.0\]: expected \[x, y\]"),
    (
        "missing initial y",
        "initial = { x = 0.5, y = 0.5, theta = 0.0 }",
        "initial = { x = 0.5, theta = 0.0 }",
        r"scenarios\.circle\.initial\.y: missing key",
    ),
    (
        "unknown requirement",
        "min_disk_margin = 0.4",
        "min_disc_margin = 0.4",
        r"requirements\.min_disc_margin: unknown key; did you mean 'min_disk_margin'\?",
    ),
    (
        "requirement wrong type",
        "max_tilt_deg = 15.0 ",
        'max_tilt_deg = "15" ',
        r"requirements\.max_tilt_deg = '15': expected a number",
    ),
    (
        "regression unknown",
        "max_tilt_increase_deg = 2.0",
        "max_tilt_increse_deg = 2.0",
        r"did you mean 'max_tilt_increase_deg'",
    ),
    ("fall limit range", "fall_deg = 60.0", "fall_deg = 120.0", r"simulation\.fall_deg = 120\.0: must be in \(0, 90\)"),
    ("not toml", "[robot]", "[robot", r"not valid TOML"),
    (
        "huge integer",
        "duration = 20.0\n\n# The paper's section 4, case 2",
        "duration = 1" + "0" * 400 + "\n\n#",
        r"duration = 1000.*expected a finite number",
    ),
    (
        "too many samples",
        "duration = 20.0\n\n# The paper's section 4, case 2",
        "duration = 1e6\n\n#",
        r"scenarios\.circle\.duration = 1000000\.0: gives more than 1e\+07 samples",
    ),
    ("coarse output", "output_dt = 0.01", "output_dt = 0.5", r"simulation\.output_dt = 0\.5: must be in \(0, 0\.02\]"),
    (
        "circle turn rate",
        "radius = 1.0\ncenter = [0.0, 1.0]\nspeed = 1.0\ninitial = { x = 0.5",
        "radius = 0.05\ncenter = [0.0, 1.0]\nspeed = 100.0\ninitial = { x = 0.5",
        r"scenarios\.circle\.speed = 100\.0: speed / radius must be <=",
    ),
]


@pytest.mark.parametrize("desc,old,new,pattern", BAD, ids=[b[0] for b in BAD])
def test_bad_config_is_one_line_error_with_file_key_value(tmp_path, desc, old, new, pattern):
    path = tmp_path / "balbot.toml"
    path.write_text(edit(BASE, old, new), encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(str(path)), msg
    assert re.search(pattern, msg), msg
    # through the command: exit 2, the same line on stderr, no traceback
    result = runner.invoke(app, ["validate", "--config", str(path)])
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output
    assert re.search(pattern, result.stderr), result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_waypoint_file_errors(tmp_path):
    base = (
        BASE
        + '\n[scenarios.wp]\nreference = "waypoints"\nfile = "wp.csv"\ninitial = { x = 0.0, y = 0.2 }\nduration = 4.0\n'
    )
    (tmp_path / "b.toml").write_text(base)
    (tmp_path / "wp.csv").write_bytes(b"\xff\xfe\x00binary\x00")
    with pytest.raises(ConfigError, match=r"scenarios\.wp\.file = 'wp\.csv': not a text CSV file"):
        load_config(tmp_path / "b.toml")
    (tmp_path / "wp.csv").write_text("1,0,0\n2,1,0\n3,2,1\n4,3,1\n")
    with pytest.raises(ConfigError, match=r"first waypoint is at t = 1 s; it must be at t <= 0"):
        load_config(tmp_path / "b.toml")
    (tmp_path / "wp.csv").unlink()
    with pytest.raises(ConfigError, match=r"cannot read"):
        load_config(tmp_path / "b.toml")


def test_missing_file_and_folder(tmp_path):
    r = runner.invoke(app, ["validate", "--config", str(tmp_path / "nope.toml")])
    assert r.exit_code == 2 and "no such file" in r.stderr
    r = runner.invoke(app, ["validate", "--config", str(tmp_path)])
    assert r.exit_code == 2 and "is a folder" in r.stderr


def test_gains_instead_of_poles():
    text = edit(BASE, "poles = [-4.0, -6.0, -8.0]", "k10 = -17.5\nk11 = -2.9\nk20 = -2.85")
    cfg = loads_config(text, "x.toml")
    assert cfg.controller.inner.poles is None
    assert cfg.controller.inner.k11 == -2.9


def test_partial_gains_are_missing_keys():
    text = edit(BASE, "poles = [-4.0, -6.0, -8.0]", "k10 = -17.5\nk20 = -2.85")
    with pytest.raises(ConfigError, match=r"controller\.inner\.k11: missing key"):
        loads_config(text, "x.toml")


def test_complex_poles_as_strings():
    text = edit(BASE, "poles = [-4.0, -6.0, -8.0]", 'poles = ["-4+2j", "-4 - 2j", -6]')
    cfg = loads_config(text, "x.toml")
    assert sorted(cfg.controller.inner.poles, key=lambda z: z.imag) == [-4 - 2j, -6 + 0j, -4 + 2j]


def test_scenario_override_of_limits():
    text = BASE.replace(
        "duration = 20.0\n\n# The paper's section 4, case 2",
        "duration = 20.0\nrequirements = { max_tilt_deg = 25.0 }\n\n# The paper's section 4, case 2",
        1,
    )
    cfg = loads_config(text, "x.toml")
    assert cfg.scenario("circle").limits.get("max_tilt_deg") == 25.0
    assert cfg.scenario("line").limits.get("max_tilt_deg") == 15.0
    assert cfg.scenario("circle").limits.get("max_final_error") == 0.05


def test_unknown_scenario_name():
    cfg = load_config(None)
    with pytest.raises(ConfigError, match="did you mean 'circle'"):
        cfg.scenario("circl")


def test_waypoints_csv(tmp_path):
    (tmp_path / "wp.csv").write_text("t,x,y\n0,0,0\n2,1,0\n4,2,1\n6,3,1\n8,4,0\n")
    text = (
        BASE
        + '\n[scenarios.wp]\nreference = "waypoints"\nfile = "wp.csv"\ninitial = { x = 0.0, y = 0.2 }\nduration = 8.0\n'
    )
    (tmp_path / "b.toml").write_text(text)
    cfg = load_config(tmp_path / "b.toml")
    assert len(cfg.scenario("wp").opt("points")) == 5
    (tmp_path / "wp.csv").write_text("t,x,y\n0,0,0\n2,1,0\n1,2,1\n6,3,1\n")
    with pytest.raises(ConfigError, match=r"wp\.csv: line 4: t = 1\.0 must increase"):
        load_config(tmp_path / "b.toml")


def test_waypoints_header_may_follow_leading_comments(tmp_path):
    """The header is the first row that is not blank or a comment, wherever it is; a
    second non-numeric row is still refused, naming its line."""
    (tmp_path / "wp.csv").write_text("# my route\n\nt,x,y\n0,0,0\n2,1,0\n4,2,1\n")
    text = (
        BASE
        + '\n[scenarios.wp]\nreference = "waypoints"\nfile = "wp.csv"\ninitial = { x = 0.0, y = 0.2 }\nduration = 4.0\n'
    )
    (tmp_path / "b.toml").write_text(text)
    assert len(load_config(tmp_path / "b.toml").scenario("wp").opt("points")) == 3
    (tmp_path / "wp.csv").write_text("# my route\nt,x,y\n0,0,0\nt,x,y\n2,1,0\n")
    with pytest.raises(ConfigError, match=r"wp\.csv: line 4: expected three numbers"):
        load_config(tmp_path / "b.toml")


def test_validate_summary():
    r = runner.invoke(app, ["validate"])
    assert r.exit_code == 0, r.output
    assert "k10 =" in r.stdout and "circle" in r.stdout


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        (
            "[scenarios.circle]",
            "[scenario.circle]",
            "unknown table [scenario.circle]; did you mean [scenarios.circle]?",
        ),
        ("[robot]", "[robots]", "unknown table [robots]; did you mean [robot]?"),
        ("[controller.yaw]", "[controler.yaw]", "unknown table [controler.yaw]; did you mean [controller.yaw]?"),
        (
            "[requirements.regression]",
            "[requirement.regression]",
            "unknown table [requirement.regression]; did you mean [requirements.regression]?",
        ),
    ],
)
def test_a_misspelt_table_is_an_unknown_table_with_the_right_name(tmp_path, old, new, message):
    text = (Path(__file__).resolve().parents[1] / "examples" / "robot.toml").read_text(encoding="utf-8")
    assert old in text
    p = tmp_path / "balbot.toml"
    p.write_text(text.replace(old, new), encoding="utf-8")
    with pytest.raises(ConfigError) as err:
        load_config(p)
    assert str(err.value) == f"{p}: {message}"


def test_missing_controller_tables_are_reported_together(tmp_path):
    start, end = BASE.index("[controller.inner]"), BASE.index("[simulation]")
    cfg = write(tmp_path, BASE[:start] + BASE[end:])
    line = one_line_error(run("validate", "--config", str(cfg)))
    assert line == f"balbot: error: {cfg}: missing tables [controller.inner], [controller.yaw], [controller.outer]"
    typo = write(tmp_path, BASE.replace("[controller.yaw]", "[controller.yaww]").replace("[robot]", "[robo]"))
    line = one_line_error(run("validate", "--config", str(typo)))
    assert line.endswith(
        ": unknown tables [robo] (did you mean [robot]?), [controller.yaww] (did you mean [controller.yaw]?)"
    )


def test_the_example_documents_figure8_and_waypoints_and_its_examples_load(tmp_path):
    text = BASE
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

"""The physical ranges of ``config/bounds.py``: a value outside is refused with its range.

Every robot key is refused just outside its range at both ends and accepted on the edge
(``validate``); gravity of 1e300 is refused with the range in every command; a body mass of
1e-300 kg blames ``robot.m0`` in the file it is in (not the pendulum length it makes
singular); the example robot sits inside every range; the README states every range and
the keys of each scenario kind.
"""

from __future__ import annotations

import re
import tomllib

import pytest
from cli_run import EXAMPLE, ROOT, not_warnings, one_line_error, run, set_robot, write

from balbot_cli.config.bounds import RANGES


def test_gravity_1e300_is_refused_with_the_range_everywhere(tmp_path):
    cfg = write(tmp_path, set_robot(EXAMPLE, g=1e300))
    for args in (["validate"], ["design"], ["simulate", "line"], ["analyze"], ["check"]):
        one_line_error(
            run(*args, "--config", str(cfg)), re.escape(f"{cfg}: robot.g = 1e+300: must be in [0.1, 30] m/s^2")
        )


@pytest.mark.slow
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
            assert f"robot.{key} =" not in "\n".join(not_warnings(r.stderr)), r.stderr  # the edge is allowed


def test_a_vanishing_body_mass_blames_m0_in_its_file(tmp_path):
    cfg = write(tmp_path, set_robot(EXAMPLE, m0=1e-300))
    for args in (["validate"], ["design"], ["simulate", "line"]):
        line = one_line_error(run(*args, "--config", str(cfg)))
        assert line == f"balbot: error: {cfg}: robot.m0 = 1e-300: must be in [0.01, 1000] kg (body mass)"
        assert "robot.l" not in line and "pendulum" not in line


def test_ranges_and_example_agree():
    """The example robot sits inside every range (the ranges are not tighter than a real robot)."""
    data = tomllib.loads(EXAMPLE)
    for key, value in data["robot"].items():
        assert value in RANGES[f"robot.{key}"], key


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

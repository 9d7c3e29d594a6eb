"""A pole placement the closed loop does not achieve is refused, in the core and in every command.

``inner_loop_gains`` places the inner poles by eq. (39), then ``verify_placement`` checks the
closed loop's own poles against the wanted ones (relative error within ``PLACEMENT_TOL``,
round-off allowed, a wrong gain refused). A pole beyond ``MAX_POLE_RATE`` (1e4 1/s), a
placement not achieved (a robot at the corners of the ranges), given gains that give such a
pole and a singular plant (a vanishing body mass) are each refused with exit 2 and one line
naming the pole or the factors, in ``design`` and in every command that places a config's
poles, and nothing is written.
"""

from __future__ import annotations

import math
import re

import pytest
from cli_run import EXAMPLE, POLES, one_line_error, run, set_robot, write

from balbot_cli.design import PLACEMENT_TOL, inner_loop_gains, verify_placement
from balbot_cli.design import inner as design_inner
from balbot_cli.errors import DesignError
from balbot_cli.model import RobotParams

ROBOT = RobotParams(m0=8.0, mw=0.5, Jx=0.3, Jy=0.255, Jz=0.075, l=0.3, r=0.1, b=0.4)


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


def test_given_gains_of_1e300_are_refused(tmp_path):
    cfg = write(tmp_path, EXAMPLE.replace(POLES, "k10 = -1e300\nk11 = -2.9\nk20 = -2.9"))
    for args in (["validate"], ["design"], ["simulate", "line"], ["analyze"], ["check"]):
        one_line_error(
            run(*args, "--config", str(cfg)), rf"{re.escape(str(cfg))}: controller\.inner: the gains .*faster"
        )


def test_the_singular_message_of_the_core_names_all_three_factors():
    robot = RobotParams(m0=1e-300, mw=0.5, Jx=0.3, Jy=0.255, Jz=0.075, l=0.3, r=0.1, b=0.4)
    with pytest.raises(DesignError, match=r"c0 = -m0 l g = .* with m0 = 1e-300 kg, l = 0\.3 m, g = 9\.81"):
        inner_loop_gains(robot, [-4, -6, -8])

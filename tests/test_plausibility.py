"""Physically implausible robots (unit slips inside every key's range) are named, not refused."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

from balbot_cli.config import load_config
from balbot_cli.model import RobotParams
from balbot_cli.model.plausibility import DENSITY_RANGE, plausibility_warnings

DEFAULT = load_config(None).robot
N20 = RobotParams(m0=0.6, mw=0.012, Jx=1.6e-3, Jy=1.2e-3, Jz=6e-4, l=0.072, r=0.021, b=0.12)
"""A 0.6 kg 3D-printed robot on N20 motors (42 mm wheels), CAD inertias."""
TRANSPORTER = RobotParams(m0=92.0, mw=4.0, Jx=18.0, Jy=16.5, Jz=3.2, l=0.95, r=0.24, b=0.55)
"""A 92 kg transporter with its rider."""


@pytest.mark.parametrize("robot", [DEFAULT, N20, TRANSPORTER], ids=["default", "n20", "transporter"])
def test_real_robots_raise_no_warning(robot):
    assert plausibility_warnings(robot) == []


@pytest.mark.parametrize(
    ("change", "pattern"),
    [
        ({"m0": 620.0}, r"denser than any material"),  # grams typed as kilograms
        ({"l": 7.2}, r"point mass on a 7\.2 m massless mast"),  # centimetres typed as metres
        ({"Jx": 1.6, "Jy": 1.2, "Jz": 0.6}, r"lighter than air"),  # g m^2 typed as kg m^2 ... x 1000
        ({"mw": 12.0}, r"one wheel .* is 20 of the body's mass"),  # grams typed as kilograms
        ({"Jz": 5e-3}, r"robot\.Jz = 0\.005 kg m\^2 exceeds Jx \+ Jy"),
    ],
)
def test_unit_slips_of_a_small_robot_are_named(change, pattern):
    robot = dataclasses.replace(N20, **change)
    warnings = plausibility_warnings(robot)
    assert any(re.search(pattern, w) for w in warnings), warnings


def test_a_motor_too_weak_to_hold_one_degree_of_tilt():
    need = N20.m0 * N20.g * N20.l * math.sin(math.radians(1.0)) / 2.0
    assert plausibility_warnings(N20, torque_limit=1.01 * need) == []
    (w,) = plausibility_warnings(N20, torque_limit=0.5 * need, limit_name="robot.tau_max")
    assert w.startswith("robot.tau_max = ") and "cannot hold the body at 1 deg" in w


def test_the_equivalent_box_is_the_box_with_those_inertias():
    """A uniform box d x w x h of mass m has Jx = m/12 (w^2 + h^2) ...: its density is m / (d w h)."""
    rng = np.random.default_rng(5)
    for _ in range(200):
        d, w, h = rng.uniform(0.02, 2.0, 3)
        lo, hi = DENSITY_RANGE
        rho = math.exp(rng.uniform(math.log(lo), math.log(hi)))
        m = rho * d * w * h
        robot = RobotParams(m0=m, mw=0.1 * m, Jx=m / 12 * (w * w + h * h), Jy=m / 12 * (d * d + h * h),
                            Jz=m / 12 * (d * d + w * w), l=h / 2, r=0.1, b=w + 0.1)  # fmt: skip
        assert not [x for x in plausibility_warnings(robot) if "kg/m^3" in x]
        heavy = dataclasses.replace(robot, m0=m * hi / rho * 1.5, mw=0.1 * m * hi / rho * 1.5)
        assert any("denser than any material" in x for x in plausibility_warnings(heavy))


def test_config_plausibility_takes_the_tightest_torque_limit():
    cfg = load_config(None)
    assert cfg.plausibility() == []
    weak = dataclasses.replace(cfg, robot=dataclasses.replace(cfg.robot, tau_max=0.01))
    assert any(w.startswith("robot.tau_max = 0.01 N m") for w in weak.plausibility())

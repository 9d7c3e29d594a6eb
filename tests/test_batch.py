"""The compiled batch simulator against the single run (scipy solve_ivp) of the same robot.

The batch kernel (Dormand-Prince 5(4), numba) and the single run (DOP853, scipy) are two
independent integrators of the same closed loop; every metric must agree to 1e-6 and
the discrete ones (fell, number of sgn(d_v) switches) exactly.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from balbot_cli.config import load_config
from balbot_cli.controller import ControlLaw
from balbot_cli.model import initial_state
from balbot_cli.pipeline import law_from_config, make_reference, scenario_initial_state
from balbot_cli.simulation import SimulationSettings, simulate
from balbot_cli.simulation.batch import ReferenceSpec, output_grid, simulate_batch

TOL = 1e-6


def assert_metrics_close(batch, single, label=""):
    b, s = batch.as_dict(), single.as_dict()
    assert b["fell"] == s["fell"], label
    assert b["switches"] == s["switches"], label
    for key, sv in s.items():
        bv = b[key]
        if key in ("fell", "switches"):
            continue
        if sv is None or bv is None:
            assert sv is None and bv is None, f"{label} {key}: batch {bv}, single {sv}"
            continue
        # the unclipped torque is the gains (|k10| ~ 20 N m/rad) times the state: 10 x TOL
        tol = 10 * TOL if key == "peak_torque_requested" else TOL
        assert abs(bv - sv) <= tol * max(1.0, abs(sv)), f"{label} {key}: batch {bv!r}, single {sv!r}"


def perturbed(law: ControlLaw, rng: np.random.Generator, tau_max: float | None) -> ControlLaw:
    p = law.robot
    robot = dataclasses.replace(
        p,
        m0=p.m0 * rng.uniform(0.7, 1.3),
        l=p.l * rng.uniform(0.8, 1.2),
        Jy=p.Jy * rng.uniform(0.8, 1.2),
        r=p.r * rng.uniform(0.95, 1.05),
        tau_max=tau_max,
    )
    return dataclasses.replace(law, robot=robot)


@pytest.fixture(scope="module")
def cfg():
    return load_config(None)


@pytest.mark.slow
def test_reference_kinematics_match_the_single_run_references(cfg):
    """The kernel's reference (circle, line, figure eight, waypoints) is the single run's."""
    from balbot_cli.simulation._batch_kernel import ref_raw

    specs = [
        ReferenceSpec(kind="circle", options=(("center", (0.0, 1.0)), ("radius", 1.5), ("speed", -0.7))),
        ReferenceSpec(kind="line", options=(("start", (1.0, -2.0)), ("heading", 0.3), ("speed", 1.2))),
        ReferenceSpec(kind="figure8", options=(("center", (0.5, 0.0)), ("size", 2.0), ("period", 13.0))),
        ReferenceSpec(kind="waypoints", options=(("points", ((0, 0, 0), (2, 1, 0), (4, 2, 1), (6, 2, 1), (8, 0, 4))),)),
    ]
    ts = np.linspace(0.0, 8.0, 37)
    for spec in specs:
        ref = spec.reference()
        kind, p, wx, wc, hg, hv = spec.arrays()
        for t in ts:
            want = np.array(ref.raw(float(t)))
            got = np.array(ref_raw(kind, p, wx, wc, hg, hv, float(t)))
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12, err_msg=f"{spec.kind} t={t}")


def test_output_grid_is_the_single_runs(cfg):
    res = simulate(
        law=law_from_config(cfg),
        reference=make_reference(cfg.scenario("line")),
        x0=scenario_initial_state(cfg, cfg.scenario("line")),
        duration=3.005,
        settings=cfg.simulation,
    )
    np.testing.assert_array_equal(output_grid(3.005, cfg.simulation.output_dt), res.t)


@pytest.mark.slow
@pytest.mark.parametrize(("name", "a0"), [("circle", 0.0), ("line", 0.0), ("line", 0.4)])
def test_batch_equals_single_run(cfg, name, a0):
    """Random robots (some torque-limited, saturating) through the config's scenarios;
    also with the along-track gain a0 of the outer law."""
    rng = np.random.default_rng(13 if name == "circle" else 14)
    sc = cfg.scenario(name)
    base = law_from_config(cfg)
    base = dataclasses.replace(base, outer=dataclasses.replace(base.outer, a0=a0))
    laws = [perturbed(base, rng, tau_max) for tau_max in (None, 1.2, None, 2.0)]
    x0 = np.array([scenario_initial_state(dataclasses.replace(cfg, robot=law.robot), sc) for law in laws])
    spec = ReferenceSpec(kind=sc.reference, options=sc.options)
    batch = simulate_batch(laws=laws, reference=spec, x0=x0, duration=sc.duration, settings=cfg.simulation)
    saturated = 0
    for i, law in enumerate(laws):
        single = simulate(
            law=law, reference=make_reference(sc), x0=x0[i], duration=sc.duration, settings=cfg.simulation
        )
        assert_metrics_close(batch.metrics(i), single.metrics, f"{name}[{i}]")
        np.testing.assert_allclose(batch.final_state[i], single.states[-1], rtol=1e-6, atol=1e-6)
        saturated += single.metrics.saturated_time > 0
    assert saturated >= 1  # the torque limit is exercised


@pytest.mark.slow
def test_batch_falls_like_the_single_run(cfg):
    """A robot pushed over (large initial tilt, small torque limit) falls at the same time."""
    base = law_from_config(cfg)
    robot = dataclasses.replace(base.robot, tau_max=1.0)
    law = dataclasses.replace(base, robot=robot)
    settings = SimulationSettings(fall_deg=45.0)
    spec = ReferenceSpec(kind="line", options=(("start", (0.0, 0.0)), ("heading", 0.0), ("speed", 0.0)))
    x0s = np.array(
        [initial_state(robot, alpha=a, alpha_dot=w) for a, w in ((0.25, 0.0), (0.05, 0.1), (0.3, 1.0), (0.9, 0.0))]
    )
    batch = simulate_batch(laws=[law] * len(x0s), reference=spec, x0=x0s, duration=4.0, settings=settings)
    fell = []
    for i in range(len(x0s)):
        single = simulate(law=law, reference=spec.reference(), x0=x0s[i], duration=4.0, settings=settings)
        assert_metrics_close(batch.metrics(i), single.metrics, f"hold[{i}]")
        fell.append(single.metrics.fell)
    assert fell[1] is False and fell[2] is True and fell[3] is True  # both outcomes exercised
    assert batch.metrics(3).fell_at == 0.0  # starts beyond the fall limit
    assert math.isclose(batch.metrics(2).max_tilt_deg, 45.0, rel_tol=1e-9)


@pytest.mark.slow
def test_numba_is_imported_only_by_the_batch_engine():
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from typer.testing import CliRunner\n"
        "from balbot_cli.cli import app\n"
        "import balbot_cli.simulation, balbot_cli.simulation.batch, balbot_cli.pipeline\n"
        "for args in (['--help'], ['simulate', 'line', '--json'], ['validate']):\n"
        "    r = CliRunner().invoke(app, args)\n"
        "    assert r.exit_code == 0, (args, r.output)\n"
        "print('numba' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "False"

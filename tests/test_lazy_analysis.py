"""The gate and ``analyze`` do only the work they read, and the work left for later is the same.

``balbot check`` and ``balbot analyze`` never import python-control (nor matplotlib), and
``check`` imports no spline (``scipy.interpolate``) without waypoints. The cascade's
broken-loop margins and the root-locus branches are computed on first read: the gate never
reads the margins, and read later they are the analysis of the same loops; the root-locus
summary made without python-control (crossings, stable interval) agrees with
``control.root_locus_map``'s branches.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from balbot_cli import analysis as an
from balbot_cli.config import load_config
from balbot_cli.pipeline import analyze_config, run_pipeline


@pytest.fixture(scope="module")
def cfg():
    return load_config(None)


@pytest.mark.slow
def test_check_and_analyze_do_not_import_python_control():
    code = (
        "import sys\n"
        "from typer.testing import CliRunner\n"
        "from balbot_cli.cli import app\n"
        "for args in (['check'], ['analyze', '--json', '--sample-time', '0.01']):\n"
        "    r = CliRunner().invoke(app, args)\n"
        "    assert r.exit_code == 0, r.output\n"
        "    print(args, sorted(m for m in ('control', 'matplotlib') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.splitlines() == [
        "['check'] []",
        "['analyze', '--json', '--sample-time', '0.01'] []",
    ], out.stderr


@pytest.mark.slow
def test_check_imports_no_spline_and_never_computes_the_cascade_margins(cfg):
    """The gate reads neither the cascade's broken-loop margins nor (without waypoints) a spline."""
    from balbot_cli.gate.requirements import evaluate_gate
    from balbot_cli.pipeline import summarize

    code = (
        "import sys\n"
        "from typer.testing import CliRunner\n"
        "from balbot_cli.cli import app\n"
        "r = CliRunner().invoke(app, ['check'])\n"
        "assert r.exit_code == 0, r.output\n"
        "print('scipy.interpolate' in sys.modules, 'scipy.integrate' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True"], out.stderr  # solve_ivp yes, CubicSpline no
    res = run_pipeline(cfg, loci=False)
    c = res.analysis.cascade
    evaluate_gate(summarize(res), None)
    assert c.available and "loops" not in c.__dict__  # not computed by the gate
    assert [la.loop.name for la in c.loops] == ["cascade-u1", "cascade-u2"]
    for la, loop in zip(c.loops, c.broken_loops, strict=True):  # on first read: the same analysis
        assert la.loop is loop
        assert la.margins == an.analyze_loop(loop).margins


@pytest.mark.slow
def test_root_locus_summary_without_control_agrees_with_its_branches(cfg):
    """Crossings and stable interval (no python-control) against control.root_locus_map."""
    a = analyze_config(cfg, sample_time=0.01, delay=0.002, cascade=False)
    loops = [an.tilt_loop(cfg.robot, a.gains), an.sampled_loop(an.tilt_loop(cfg.robot, a.gains), 0.01, 0.002)]
    loops.append(an.tilt_gain_loop(cfg.robot, a.gains, "k20"))  # a stable interval with both ends
    for loop in loops:
        rl = an.root_locus(loop)
        assert "loci" not in rl.__dict__  # not computed yet
        branches = rl.loci  # python-control, on first read
        assert branches is rl.loci and branches.shape == (rl.gains.size, loop.order)
        grow = np.abs(branches).max(axis=1) - 1.0 if loop.discrete else branches.real.max(axis=1)
        lo = rl.lower.kappa if rl.lower else 0.0
        hi = rl.upper.kappa if rl.upper else math.inf
        for kappa, g in zip(rl.gains, grow, strict=True):
            if any(abs(kappa - b.kappa) <= 2e-3 * b.kappa for b in rl.crossings):
                continue  # at a crossing the branch sits on the boundary
            assert (g < 0) == (lo < kappa < hi), (loop.name, kappa, g)
        for b in rl.crossings:  # a branch passes through each crossing pole
            i = int(np.argmin(np.abs(rl.gains - b.kappa)))
            assert rl.gains[i] == b.kappa
            assert np.min(np.abs(branches[i] - b.pole)) < 1e-6 * max(1.0, abs(b.pole))

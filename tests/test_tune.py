"""``balbot tune``: the search, its judge (the gate itself), --write and an independent ``balbot check``.

The test config is the default robot with slow inner poles (-1.5, -2, -2.5) that fail
its requirements (the circle never settles within 5 cm, the line settles in 9.05 s > 9 s),
12 s scenarios and a small budget, so that a search takes a few seconds.
"""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pytest
from typer.testing import CliRunner

from balbot_cli.cli.app import app
from balbot_cli.cli.commands.tune import robust_fraction
from balbot_cli.config import default_config_text, loads_config
from balbot_cli.gate.requirements import evaluate
from balbot_cli.pipeline import run_pipeline
from balbot_cli.pipeline.gate_spec import gate_limits
from balbot_cli.pipeline.summary import summarize
from balbot_cli.pipeline.tune import (
    Candidate,
    candidate_config,
    evaluate_candidates,
    pair_and_real,
    search_space,
    tune,
)

runner = CliRunner()
BUDGET = 80


def tune_text(extra: str = "") -> str:
    text = default_config_text()
    text = text.replace("poles = [-4.0, -6.0, -8.0]", "poles = [-1.5, -2.0, -2.5]", 1)
    text = text.replace("duration = 20.0", "duration = 12.0")
    i = text.index("[requirements]")
    return (
        text[:i]
        + """[requirements]
max_pole_real = -1.0
max_tilt_deg = 20.0
max_final_error = 0.1
max_settling_time = 9.0
max_torque = 5.0

[uncertainty]
samples = 12
seed = 3
m0 = "20%"
l = "10%"
"""
        + extra
    )


@pytest.fixture(scope="module")
def cfg():
    return loads_config(tune_text())


@pytest.fixture(scope="module")
def nominal(cfg):
    return tune(cfg, judge=evaluate, budget=BUDGET, seed=0)


def test_starting_gains_fail(cfg):
    checks = evaluate(gate_limits(cfg), summarize(run_pipeline(cfg, cascade=False, loci=False)))
    assert not all(c.passed for c in checks)


def test_search_space_keeps_every_pole_left_of_max_pole_real(cfg):
    space = search_space(cfg, ("inner", "yaw", "outer"))
    assert space.max_pole_real == -1.0
    rng = np.random.default_rng(1)
    lo, hi = np.array(space.bounds).T
    seen_pair = seen_real = False
    for _ in range(500):
        c = space.decode(lo + rng.random(lo.size) * (hi - lo))
        poles = np.array(c.poles)
        assert np.all(poles.real <= -1.0 + 1e-12) and c.yaw_k >= 1.0
        # real poles or one conjugate pair and a real pole
        if np.any(poles.imag != 0):
            assert poles[0] == np.conj(poles[1]) and poles[2].imag == 0
            seen_pair = True
        else:
            seen_real = True
    assert seen_pair and seen_real
    # the two forms meet at zeta = 1 (a double pole)
    np.testing.assert_allclose(pair_and_real(2.0, 1.0 - 1e-12, 3.0), pair_and_real(2.0, 1.0, 3.0), atol=1e-5)


def test_candidates_are_judged_as_balbot_check_judges_them(cfg):
    """The staged batch evaluation gives the same verdicts and objective as the full pipeline."""
    space = search_space(cfg, ("inner", "yaw", "outer"))
    rng = np.random.default_rng(2)
    lo, hi = np.array(space.bounds).T
    cands = [space.decode(lo + rng.random(lo.size) * (hi - lo)) for _ in range(4)]
    cands.append(Candidate(poles=None, yaw_k=cfg.controller.yaw.k, outer=cfg.controller.outer))
    evs = evaluate_candidates(cfg, cands, evaluate)
    for c, ev in zip(cands, evs, strict=True):
        full = summarize(run_pipeline(candidate_config(cfg, c), cascade=False, loci=False))
        checks = {x.label: x for x in evaluate(gate_limits(cfg), full)}
        # the same verdict; without loop limits the search skips the loops, whose closed-loop
        # stability the searched poles guarantee (the gate checks it: it passes)
        assert ev.complete and ev.passed == all(x.passed for x in checks.values())
        extra = set(checks) - {x.label for x in ev.checks}
        assert all(lab.endswith("closed_loop_stable") and checks[lab].passed for lab in extra)
        for b in ev.checks:
            a = checks[b.label]
            assert a.passed == b.passed
            if a.value is not None and b.value is not None:
                assert b.value == pytest.approx(a.value, rel=1e-5, abs=1e-6)


def test_tune_finds_gains_that_pass_and_same_seed_same_result(cfg, nominal):
    assert not nominal.start.passed
    assert nominal.best.passed and nominal.confirmed
    assert nominal.evaluations == BUDGET and nominal.stopped == "budget"
    assert math.isfinite(nominal.best.objective)
    again = tune(cfg, judge=evaluate, budget=BUDGET, seed=0)
    assert again.best.candidate == nominal.best.candidate
    assert again.best.gains == nominal.best.gains
    other = tune(cfg, judge=evaluate, budget=20, seed=1)
    assert other.best.candidate != nominal.best.candidate


def test_robust_tuning_is_at_least_as_robust_as_the_nominal(cfg, nominal):
    fraction = robust_fraction()
    nominal_frac = fraction(candidate_config(cfg, nominal.best.candidate))
    robust = tune(cfg, judge=evaluate, budget=BUDGET, seed=0, robust=fraction)
    assert robust.best.passed and robust.best.robust_fraction is not None
    assert robust.best.robust_fraction >= nominal_frac


def test_cli_write_then_an_independent_balbot_check_passes(tmp_path):
    f = tmp_path / "robot.toml"
    f.write_text(tune_text(), encoding="utf-8")
    assert runner.invoke(app, ["check", "--config", str(f)]).exit_code == 1
    res = runner.invoke(app, ["tune", "--config", str(f), "--budget", str(BUDGET), "--write", str(f)])
    assert res.exit_code == 0, res.output
    assert "meet every requirement" in res.stdout and "binding:" in res.stdout
    text = f.read_text(encoding="utf-8")
    assert set(tomllib.loads(text)["controller"]["inner"]) == {"k10", "k11", "k20"}
    assert "balbot tune (seed 0)" in text
    assert "# Tilt/velocity law u2" in text  # comments kept
    res = runner.invoke(app, ["check", "--config", str(f)])
    assert res.exit_code == 0, res.output


def test_cli_json_and_unmeetable_requirement(tmp_path):
    f = tmp_path / "hard.toml"
    f.write_text(tune_text().replace("max_tilt_deg = 20.0", "max_tilt_deg = 0.5"), encoding="utf-8")
    before = f.read_text(encoding="utf-8")
    res = runner.invoke(app, ["tune", "--config", str(f), "--budget", "15", "--json", "--write", str(f)])
    assert res.exit_code == 1
    data = json.loads(res.stdout)
    assert data["format"] == "balbot-tune/1" and data["passed"] is False
    assert any("max_tilt_deg" in lab for lab in data["could_not_meet"])
    assert "could not meet" in res.stderr and "max_tilt_deg" in res.stderr and "nothing written" in res.stderr
    assert f.read_text(encoding="utf-8") == before


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--vary", "inner,wheels"], "--vary 'inner,wheels': expected distinct groups"),
        (["--budget", "0"], "--budget 0: expected a whole number >= 1"),
        (["--samples", "5"], "--samples 5: expected a whole number >= 1, with --robust"),
        (["--time-limit", "-1"], "--time-limit -1: expected a positive number"),
    ],
)
def test_cli_bad_input_is_one_line(args, needle):
    res = runner.invoke(app, ["tune", *args])
    assert res.exit_code == 2 and needle in res.stderr and res.stderr.count("\n") == 1


def test_robust_needs_uncertainty():
    res = runner.invoke(app, ["tune", "--robust", "--budget", "1"])
    assert res.exit_code == 2 and "has no [uncertainty] table" in res.stderr


@pytest.mark.parametrize(
    ("table", "needle"),
    [
        ('[tune]\nvary = ["inner", "x"]\n', "tune.vary"),
        ("[tune]\nbudget = 0\n", "tune.budget = 0: expected a whole number >= 1"),
        ("[tune]\nmax_pole_real = 1.0\n", "tune.max_pole_real = 1.0: must be < 0"),
        ("[tune.bounds]\na1 = [2.0, 1.0]\n", "tune.bounds.a1 = [2.0, 1.0]: expected 1e-06 <= low <= high"),
        ("[tune.objective]\nmax_tilt = 1.0\n", "tune.objective.max_tilt: unknown key"),
    ],
)
def test_tune_table_errors(table, needle):
    with pytest.raises(Exception, match=r".*") as exc:
        loads_config(tune_text("\n" + table))
    assert needle in str(exc.value)


def test_tune_table_sets_the_defaults():
    cfg = loads_config(
        tune_text('\n[tune]\nvary = ["outer"]\nbudget = 7\nseed = 4\n[tune.objective]\npeak_torque = 0.0\n')
    )
    t = cfg.tune
    assert (t.vary, t.budget, t.seed, t.objective.peak_torque, t.objective.max_tilt_deg) == (("outer",), 7, 4, 0.0, 1.0)
    r = tune(cfg, judge=evaluate)
    assert r.evaluations == 7 and r.seed == 4 and r.space.names == ("a1", "a2", "a3")

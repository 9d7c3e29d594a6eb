"""``balbot tune``: the search, its judge (the gate itself), --write and an independent ``balbot check``.

The test config is the default robot with slow inner poles (-1.5, -2, -2.5) that fail
its requirements (the circle never settles within 5 cm, the line settles in 9.05 s > 9 s),
12 s scenarios and a small budget, so that a search takes a few seconds; it relaxes the
design rule of a 3x time-scale separation explicitly (``min_time_scale_separation = 0.01``),
as a config may (the rule itself: ``test_tune_holds_the_design_rules``).

The ranking (nominal tier, then with --robust the samples failing, then J or the
violations) is checked on made-up evaluations against the order it documents, and the
float the optimiser minimises against that order (hypothesis).
"""

from __future__ import annotations

import itertools
import json
import math
import tomllib
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from balbot_cli.cli.app import app
from balbot_cli.config import default_config_text, loads_config
from balbot_cli.gate.requirements import evaluate
from balbot_cli.gate.verdict import robust_checks, robustness
from balbot_cli.pipeline import robust as sweeps
from balbot_cli.pipeline import run_pipeline
from balbot_cli.pipeline.gate_spec import gate_limits
from balbot_cli.pipeline.summary import summarize
from balbot_cli.tune.evaluate import TuneJob, count_passing
from balbot_cli.tune.search import (
    TIER_ERROR,
    TIER_FAILS,
    TIER_PASSES,
    TIER_ROBUST,
    Candidate,
    Evaluation,
    candidate_config,
    evaluate_candidates,
    evaluate_part,
    fitness,
    pair_and_real,
    rank_key,
    search_space,
    split_parts,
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
min_time_scale_separation = 0.01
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
    return tune(cfg, budget=BUDGET, seed=0)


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


@pytest.mark.slow
def test_candidates_are_judged_as_balbot_check_judges_them(cfg):
    """The staged batch evaluation gives the same verdicts and objective as the full pipeline."""
    space = search_space(cfg, ("inner", "yaw", "outer"))
    rng = np.random.default_rng(2)
    lo, hi = np.array(space.bounds).T
    cands = [space.decode(lo + rng.random(lo.size) * (hi - lo)) for _ in range(4)]
    cands.append(Candidate(poles=None, yaw_k=cfg.controller.yaw.k, outer=cfg.controller.outer))
    evs = evaluate_candidates(cfg, cands)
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


@pytest.mark.slow
def test_tune_finds_gains_that_pass_and_same_seed_same_result(cfg, nominal):
    assert not nominal.start.passed
    assert nominal.best.passed and nominal.confirmed
    assert nominal.evaluations == BUDGET and nominal.stopped == "budget"
    assert math.isfinite(nominal.best.objective)
    again = tune(cfg, budget=BUDGET, seed=0)
    assert again.best.candidate == nominal.best.candidate
    assert again.best.gains == nominal.best.gains
    other = tune(cfg, budget=20, seed=1)
    assert other.best.candidate != nominal.best.candidate


ROBUST_BUDGET = 80


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_robust_tuning_is_at_least_as_robust_as_the_nominal(cfg, seed):
    """--robust returns gains at least as robust as the nominal tuning's.

    Seed 1: the nominal optimum meets every requirement on 6 of the 12 samples (so the
    assertion can fail: a search ranking feasible candidates by J alone returns it), the
    robust tuning, same seed and budget, on more of them, paying for it in J. Seed 2: the
    nominal optimum already passes every sample; ranking nominal failures by their
    fraction (tried) made the robust search miss every feasible candidate there.
    """
    n = cfg.uncertainty.samples
    nominal = tune(cfg, budget=ROBUST_BUDGET, seed=seed)
    assert nominal.best.passed and nominal.confirmed
    nominal_frac = count_passing(candidate_config(cfg, nominal.best.candidate), n) / n
    robust = tune(cfg, budget=ROBUST_BUDGET, seed=seed, robust=True)
    assert robust.best.passed and robust.confirmed and robust.best.robust is not None
    # the reported fraction is the sweep's, re-run independently on the chosen gains
    assert robust.best.robust_fraction == count_passing(candidate_config(cfg, robust.best.candidate), n) / n
    assert robust.best.robust_fraction >= nominal_frac
    if seed == 1:
        assert nominal_frac < 1.0  # there is robustness to gain, and it is gained
        assert robust.best.robust_fraction > nominal_frac
        assert robust.best.objective > nominal.best.objective  # the price: J


@pytest.mark.slow
def test_robust_search_is_the_nominal_one_until_a_candidate_is_feasible(cfg):
    """Nominal failures rank by their violations in both searches, so both evaluate the same candidates
    until the first one that meets every requirement (the fitness differs by the tier offset only)."""
    n = 6
    nominal = tune(cfg, budget=40, seed=3)
    robust = tune(cfg, budget=40, seed=3, robust=True, samples=n)
    first = next(i for i, f in enumerate(nominal.fitnesses) if f < 2.0)  # tier 0 in the nominal encoding
    assert first >= 20  # (35 for this seed)
    for f_nom, f_rob in zip(nominal.fitnesses[: first + 1], robust.fitnesses[: first + 1], strict=True):
        tier = int(f_nom // 2)
        r_nom, r_rob = f_nom - 2 * tier, f_rob - 2 * tier * (n + 1)
        if tier == TIER_PASSES:
            r_rob = math.fmod(f_rob, 2.0)  # 2 x samples failing + r / (1 + r)
        assert r_rob == pytest.approx(r_nom, abs=1e-9)
    assert robust.fitnesses[: first + 1] != nominal.fitnesses[: first + 1]  # the encodings differ


@pytest.mark.slow
def test_robust_sweeps_the_nominally_feasible_candidates_only(cfg):
    start = Candidate(poles=None, yaw_k=cfg.controller.yaw.k, outer=cfg.controller.outer)
    good = tune(cfg, budget=BUDGET, seed=0).best.candidate
    broken = Candidate(poles=(-1.0, -1.0, -1.0, -1.0), yaw_k=1.0, outer=cfg.controller.outer)  # four poles
    ev, ok, bad = evaluate_part(TuneJob(config=cfg, samples=6), [start, good, broken])
    assert ev.tier == TIER_FAILS and ev.robust is None
    assert ok.tier == TIER_PASSES and ok.robust == (count_passing(candidate_config(cfg, good), 6), 6)
    assert bad.tier == TIER_ERROR and bad.robust is None
    assert ok.fitness < ev.fitness < bad.fitness
    assert ev.fitness == fitness(rank_key(ev, 6), 6)


# --------------------------------------------------------------------------- the ranking


class _Check:
    def __init__(self, passed: bool, value: float = 1.0, limit: float = 1.0):
        self.name, self.scope, self.value, self.limit, self.passed = "x", "scenario:s", value, limit, passed

    @property
    def label(self) -> str:
        return f"{self.scope}: {self.name}"


def _ev(
    *,
    passes: bool | None,
    robust: tuple[int, int] | None,
    objective: float = 10.0,
    value: float = 2.0,
    robust_value: float | None = None,
):
    """A made-up evaluation: ``passes`` None is one that could not be evaluated; ``robust_value``
    the value of a robust requirement ``>= 1`` (none when ``None``)."""
    cand = Candidate(poles=None, yaw_k=1.0, outer=None)  # type: ignore[arg-type]
    if passes is None:
        return Evaluation(candidate=cand, gains=None, checks=(), complete=False, objective=math.inf, error="boom")
    checks = (_Check(True), _Check(passes, value=value))
    rc = () if robust_value is None else (_Check(robust_value >= 1.0, value=robust_value),)
    return Evaluation(
        candidate=cand, gains=None, checks=checks, complete=True, objective=objective, robust=robust, robust_checks=rc
    )


def test_ranking_is_the_documented_order():
    n = 10
    expected = [
        ("passes, 9/10, J 20", _ev(passes=True, robust=(9, n), objective=20.0)),
        ("passes, 9/10, J 30", _ev(passes=True, robust=(9, n), objective=30.0)),
        ("passes, 5/10, J 1", _ev(passes=True, robust=(5, n), objective=1.0)),  # J never buys robustness
        ("passes, 0/10, J 1", _ev(passes=True, robust=(0, n), objective=1.0)),
        # meets the nominal requirements, misses a robust one: by how far it misses
        ("robust miss, small, 10/10", _ev(passes=True, robust=(10, n), objective=1.0, robust_value=0.99)),
        ("robust miss, bigger, 10/10", _ev(passes=True, robust=(10, n), objective=0.5, robust_value=0.5)),
        # nominal failures: by their violations; what the samples would say plays no part
        ("fails, small violation, 0/10", _ev(passes=False, robust=(0, n), value=1.01)),
        ("fails, bigger violation, 3/10", _ev(passes=False, robust=(3, n), value=1.5)),
        ("fails, big violation, 10/10", _ev(passes=False, robust=(10, n), value=50.0)),
        ("not evaluated", _ev(passes=None, robust=None)),
    ]
    tiers = [TIER_PASSES] * 4 + [TIER_ROBUST] * 2 + [TIER_FAILS] * 3 + [TIER_ERROR]
    assert [e.tier for _, e in expected] == tiers
    assert [e.passed for _, e in expected] == [True] * 4 + [False] * 6
    keys = [rank_key(e, n) for _, e in expected]
    assert keys == sorted(keys)
    assert [k[1] for k in keys[4:]] == [0] * 6
    f = [fitness(k, n) for k in keys]
    assert all(a < b for a, b in itertools.pairwise(f)), f
    # without --robust: tiers, then J / violations (the samples play no part)
    nominal = {name: fitness(rank_key(e)) for name, e in expected}
    order = sorted(nominal, key=nominal.__getitem__)
    assert set(order[:2]) == {"passes, 5/10, J 1", "passes, 0/10, J 1"}
    assert order[2:] == [name for name, _ in expected[:2]] + [name for name, _ in expected[4:]]
    # a robust requirement judged nowhere (the config sets one): never feasible, after every judged miss
    unjudged = replace(expected[0][1], robust_checks=None)
    assert unjudged.tier == TIER_ROBUST and not unjudged.passed
    assert rank_key(expected[5][1], n) < rank_key(unjudged, n) < rank_key(expected[6][1], n)


def test_fitness_is_exact_at_the_edges():
    n = 100_000
    # one more failing sample outweighs any J, even an infinite one; a failing tier any sample count
    assert fitness((TIER_PASSES, 7, math.inf), n) < fitness((TIER_PASSES, 8, 0.0), n)
    assert fitness((TIER_PASSES, n, math.inf), n) < fitness((TIER_FAILS, 0, 0.0), n)
    assert fitness((TIER_FAILS, n, math.inf), n) < fitness((TIER_ERROR, 0, 0.0), n)
    assert fitness((TIER_PASSES, 3, 20.0), n) < fitness((TIER_PASSES, 3, 20.001), n)
    with pytest.raises(ValueError):
        fitness((TIER_PASSES, 11, 0.0), 10)


@settings(max_examples=300, deadline=None)
@given(
    n=st.integers(0, 5000),
    a=st.tuples(st.integers(0, 2), st.floats(0, 1), st.floats(0, 1e6, allow_nan=False)),
    b=st.tuples(st.integers(0, 2), st.floats(0, 1), st.floats(0, 1e6, allow_nan=False)),
)
def test_fitness_never_inverts_the_ranking(n, a, b):
    ka = (a[0], round(a[1] * n), a[2])
    kb = (b[0], round(b[1] * n), b[2])
    fa, fb = fitness(ka, n), fitness(kb, n)
    if ka[:2] != kb[:2]:  # tier or samples differ: strictly in key order
        assert (fa < fb) == (ka < kb)
    elif fa < fb:  # same tier and count: by r, up to r's round-off (ties allowed, no inversions)
        assert ka[2] < kb[2]


def test_split_parts_keeps_order_and_sizes():
    items = list(range(11))
    for k in (1, 2, 3, 4, 11, 20):
        parts = split_parts(items, k)
        assert [x for p in parts for x in p] == items
        assert len(parts) == min(k, 11) and max(map(len, parts)) - min(map(len, parts)) <= 1
    assert split_parts([], 3) == []


@pytest.mark.slow
def test_parts_do_not_change_the_search_bit_for_bit(cfg, nominal):
    """A generation cut into parts (as for Dask workers) gives the same search, every evaluation equal."""
    cut = tune(cfg, budget=BUDGET, seed=0, parts=3)
    assert cut.fitnesses == nominal.fitnesses and len(cut.fitnesses) == BUDGET
    assert cut.history == nominal.history
    assert cut.best.candidate == nominal.best.candidate and cut.best.gains == nominal.best.gains


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
def test_tune_table_sets_the_defaults():
    cfg = loads_config(
        tune_text('\n[tune]\nvary = ["outer"]\nbudget = 7\nseed = 4\n[tune.objective]\npeak_torque = 0.0\n')
    )
    t = cfg.tune
    assert (t.vary, t.budget, t.seed, t.objective.peak_torque, t.objective.max_tilt_deg) == (("outer",), 7, 4, 0.0, 1.0)
    r = tune(cfg)
    assert r.evaluations == 7 and r.seed == 4 and r.space.names == ("a1", "a2", "a3")


# --------------------------------------------------------------------------- robust requirements


def robust_req_text(line: str) -> str:
    return tune_text().replace("max_torque = 5.0\n", f"max_torque = 5.0\n{line}\n", 1)


def _robust_check(cfg, cand, name):
    config = candidate_config(cfg, cand)
    return next(c for c in robust_checks(config.requirements, robustness(config)) if c.name == name)


@pytest.mark.slow
def test_tune_meets_min_robust_fraction_and_balbot_check_passes(tmp_path):
    """The tuner judges min_robust_fraction as balbot check does: after --write an independent check passes.

    The assertion can fail: for this seed and budget the nominal optimum (what the tuner returned
    before it judged the robust requirements) meets every requirement on 6 of the 12 samples only.
    """
    f = tmp_path / "robust.toml"
    f.write_text(robust_req_text("min_robust_fraction = 0.9"), encoding="utf-8")
    cfg = loads_config(f.read_text(encoding="utf-8"))
    plain = tune(loads_config(tune_text()), budget=BUDGET, seed=1)
    assert plain.best.passed and not _robust_check(cfg, plain.best.candidate, "min_robust_fraction").passed
    res = runner.invoke(app, ["check", "--config", str(f)])
    assert res.exit_code == 1 and "min_robust_fraction" in res.stdout
    res = runner.invoke(
        app, ["tune", "--config", str(f), "--budget", str(BUDGET), "--seed", "1", "--json", "-w", str(f)]
    )
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    start = {c["label"]: c for c in data["start"]["checks"]}
    best = {c["label"]: c for c in data["best"]["checks"]}
    assert start["robust: min_robust_fraction"]["passed"] is False
    assert best["robust: min_robust_fraction"]["passed"] is True and best["robust: min_robust_fraction"]["value"] >= 0.9
    assert data["passed"] is True and data["written"] == str(f)
    res = runner.invoke(app, ["check", "--config", str(f), "--json"])  # independent: the written file alone
    assert res.exit_code == 0, res.output
    checked = {f"{c['scope']}: {c['name']}": c for c in json.loads(res.stdout)["checks"]}
    assert checked["robust: min_robust_fraction"]["value"] == best["robust: min_robust_fraction"]["value"]


@pytest.mark.slow
def test_robust_requirement_reuses_the_robust_sweep(cfg, monkeypatch):
    """With --robust on the same samples, min_robust_fraction reads the ranking's sweep: one sweep a candidate."""
    robust_cfg = loads_config(robust_req_text("min_robust_fraction = 0.9"))
    calls = []
    real = sweeps.run_robust

    def counted(config, **kw):
        calls.append(kw)
        return real(config, **kw)

    monkeypatch.setattr(sweeps, "run_robust", counted)
    r = tune(robust_cfg, budget=40, seed=1, robust=True)
    judged = [f for f in r.fitnesses if f < 2 * (TIER_ROBUST + 1) * (12 + 1)]  # tiers 0 and 1: swept
    # and the starting gains' (shown beside the best), and the confirmation's: the verdict of balbot check
    assert judged and len(calls) == len(judged) + 2
    assert r.best.robust is not None and r.best.robust_checks
    frac = next(c for c in r.best.robust_checks if c.name == "min_robust_fraction")
    monkeypatch.undo()
    again = count_passing(candidate_config(robust_cfg, r.best.candidate), 12)  # the count, swept independently
    assert r.best.robust == (again, 12) and frac.value == again / 12


@pytest.mark.slow
def test_a_candidate_failing_a_robust_requirement_is_not_feasible(cfg):
    robust_cfg = loads_config(robust_req_text("min_robust_fraction = 0.9"))
    good = tune(cfg, budget=BUDGET, seed=1).best.candidate  # 6 of 12 samples
    (ev,) = evaluate_part(TuneJob(config=robust_cfg), [good])
    assert ev.nominal_passed and ev.tier == TIER_ROBUST and not ev.passed
    assert [c.label for c in ev.failed] == ["robust: min_robust_fraction"]
    assert ev.failed[0].value == pytest.approx(0.5)
    (bare,) = evaluate_candidates(robust_cfg, [good])  # not judged: not feasible either
    assert bare.robust_checks is None and bare.tier == TIER_ROBUST and bare.fitness > ev.fitness


@pytest.mark.slow
def test_cli_unmeetable_robust_requirement_exits_1_naming_it(tmp_path):
    """No gains recover from more than the fall limit (60 deg): min_recoverable_tilt_deg = 70 cannot be met."""
    f = tmp_path / "tilt.toml"
    f.write_text(robust_req_text("min_recoverable_tilt_deg = 70.0"), encoding="utf-8")
    before = f.read_text(encoding="utf-8")
    res = runner.invoke(
        app, ["tune", "--config", str(f), "--budget", str(BUDGET), "--seed", "1", "--json", "-w", str(f)]
    )
    assert res.exit_code == 1
    data = json.loads(res.stdout)
    assert data["passed"] is False and data["could_not_meet"] == ["robust: min_recoverable_tilt_deg"]
    best = {c["label"]: c for c in data["best"]["checks"]}
    assert all(c["passed"] for lab, c in best.items() if not lab.startswith("robust:"))  # it got that far
    assert 0 < best["robust: min_recoverable_tilt_deg"]["value"] <= 60.0
    assert "could not meet: robust: min_recoverable_tilt_deg" in res.stderr and "nothing written" in res.stderr
    assert f.read_text(encoding="utf-8") == before
    text = runner.invoke(app, ["tune", "--config", str(f), "--budget", "20", "--seed", "1"])
    assert text.exit_code == 1 and "min_recoverable_tilt_deg" in text.stdout


# --- the design rules hold in the search, and what the result says ---------------------------


def _unrelaxed() -> str:
    text = tune_text()
    assert "min_time_scale_separation = 0.01\n" in text
    return text.replace("min_time_scale_separation = 0.01\n", "")


def test_tune_holds_the_design_rules():
    """Without min_time_scale_separation in [requirements] the 3x rule of `balbot design` judges every
    candidate (a candidate passes only when its separation, computed by the pipeline, is >= 3); a config
    that writes its own limit relaxes it."""
    from balbot_cli.pipeline import design_of
    from balbot_cli.tune.evaluate import with_design_rules

    plain = loads_config(_unrelaxed())
    judged = with_design_rules(plain)
    assert judged.requirements.get("min_time_scale_separation") == 3.0
    space = search_space(plain, ("inner", "yaw", "outer"))
    rng = np.random.default_rng(5)
    lo, hi = np.array(space.bounds).T
    cands = [space.decode(lo + rng.random(lo.size) * (hi - lo)) for _ in range(6)]
    fast_outer = Candidate(poles=(-2.0, -3.0, -4.0), yaw_k=8.0, outer=replace(plain.controller.outer, a1=2.0, a2=4.0))
    ratios = []
    for c, ev in zip([*cands, fast_outer], evaluate_candidates(judged, [*cands, fast_outer]), strict=True):
        ratio = design_of(candidate_config(plain, c)).separation.ratio
        ratios.append(ratio)
        (sep,) = [x for x in ev.checks if x.name == "min_time_scale_separation"]
        assert sep.value == pytest.approx(ratio) and sep.limit == 3.0 and sep.passed == (ratio >= 3.0)
        assert not ev.passed or ratio >= 3.0
    assert min(ratios) < 3.0 < max(ratios)  # both sides of the rule were judged
    relaxed = loads_config(
        _unrelaxed().replace("[requirements]\n", "[requirements]\nmin_time_scale_separation = 1.5\n")
    )
    assert with_design_rules(relaxed) == relaxed
    (ev,) = evaluate_candidates(with_design_rules(relaxed), [fast_outer])
    (sep,) = [x for x in ev.checks if x.name == "min_time_scale_separation"]
    assert sep.limit == 1.5 and sep.passed == (ratios[-1] >= 1.5)


@pytest.mark.slow
def test_a_tuned_result_holds_the_design_rule_design_warns_about(tmp_path):
    """The default robot (2.5x as configured, no min_time_scale_separation in [requirements]): tune's best
    gains hold the 3x rule, computed independently by `balbot design` on the written file, which then
    warns about nothing."""
    f = tmp_path / "robot.toml"
    f.write_text(default_config_text(), encoding="utf-8")
    res = runner.invoke(
        app, ["tune", "--config", str(f), "--budget", "400", "--seed", "0", "--json", "--write", str(f)]
    )
    assert res.exit_code == 0, res.output
    best = {c["label"]: c for c in json.loads(res.stdout)["best"]["checks"]}
    sep = best["design: min_time_scale_separation"]
    assert sep["passed"] and sep["limit"] == 3.0 and sep["value"] >= 3.0
    assert "min_time_scale_separation" not in f.read_text(encoding="utf-8")  # the rule is not written
    d = runner.invoke(app, ["design", "--config", str(f), "--json"])
    assert d.exit_code == 0 and "time-scale separation" not in d.stderr, d.stderr
    assert json.loads(d.stdout)["separation"]["ratio"] == pytest.approx(sep["value"], rel=1e-9)


def test_design_warns_at_the_config_s_own_separation_limit(tmp_path):
    text = default_config_text()  # 2.5x: below the rule's 3x
    f = tmp_path / "c.toml"
    f.write_text(text, encoding="utf-8")
    assert "time-scale separation 2.5x < 3x" in runner.invoke(app, ["design", "-c", str(f)]).stderr
    f.write_text(text.replace("[requirements]\n", "[requirements]\nmin_time_scale_separation = 2.0\n"))
    r = runner.invoke(app, ["design", "-c", str(f)])
    assert r.exit_code == 0 and r.stderr == "" and "(want >= 2x)" in r.stdout


def test_binding_leaves_out_limits_met_at_their_floor():
    from balbot_cli.gate.check import Check
    from balbot_cli.present.tune_text import binding

    zero = Check(name="max_saturated_time", scope="scenario:line", value=0.0, limit=0.0, unit="s", passed=True)
    close = Check(name="max_tilt_deg", scope="scenario:line", value=14.8, limit=15.0, unit="deg", passed=True)
    far = Check(name="max_torque", scope="scenario:line", value=1.0, limit=5.0, unit="N m", passed=True)
    cand = Candidate(poles=None, yaw_k=8.0, outer=loads_config(tune_text()).controller.outer)
    ev = Evaluation(candidate=cand, gains=None, checks=(zero, close, far), complete=True, objective=1.0)
    assert binding(ev) == [close]
    ev = replace(ev, checks=(zero, far))
    assert binding(ev) == [far]  # the tightest real one when none is within 5 %


def test_the_result_table_keeps_a_space_between_its_columns(nominal):
    from balbot_cli.present.tune_text import result_text

    text = result_text(nominal, "t.toml")
    (poles,) = [line for line in text.splitlines() if line.startswith("poles")]
    assert poles.startswith("poles        ") and "(as configured) " in poles  # start | best
    for z in nominal.best.candidate.poles:
        assert f"{complex(z).real:.4g}" in poles
    for line in text.splitlines()[5:]:  # the table: no two cells run together
        assert ")-" not in line and "j-" not in line.replace("j, -", "")


def test_an_infinite_margin_reads_as_every_output_shows_it(nominal):
    """A lower gain margin the loop does not limit (None, compared by size) reads -inf dB in tune's
    table, check's text, the summary and JUnit, as analyze and the report show it (-∞, numfmt.fmt_margin);
    an upper margin or a never-settled run reads inf."""
    from balbot_cli.gate.check import Check
    from balbot_cli.present.tune_text import result_text

    lower = Check(
        name="min_gain_margin_db (lower)", scope="yaw_loop", value=None, limit=6.0, unit="dB", passed=True,
        relation="|x| >=",
    )  # fmt: skip
    upper = replace(lower, name="min_gain_margin_db (upper)", relation=">=")
    assert lower.shown_value() == "-inf dB" and lower.describe() == "|-inf dB| >= 6 dB"
    assert upper.shown_value() == "inf dB" and upper.describe() == "inf dB >= 6 dB"
    best = replace(nominal.best, checks=(*nominal.best.checks, lower, upper))
    text = result_text(replace(nominal, best=best), "t.toml")
    (row,) = [line for line in text.splitlines() if "yaw_loop: min_gain_margin_db (lower)" in line]
    assert "| PASS -inf dB" in row
    (row,) = [line for line in text.splitlines() if "yaw_loop: min_gain_margin_db (upper)" in line]
    assert "| PASS inf dB" in row


@pytest.mark.slow
def test_the_starting_gains_robust_fraction_is_shown(cfg):
    from balbot_cli.present.tune_text import result_json, result_text

    r = tune(cfg, budget=10, seed=0, robust=True)
    assert not r.start.nominal_passed and r.start.robust is not None  # counted, though it fails nominally
    assert r.start.robust == (count_passing(cfg, 12), 12)
    (row,) = [line for line in result_text(r, "t.toml").splitlines() if line.startswith("--robust")]
    assert f"{r.start.robust[0]} of 12" in row and "samples meeting every requirement (of 12)" in row
    assert json.loads(result_json(r))["start"]["robust_fraction"] == r.start.robust[0] / 12


def _firmware_tune_config():
    from pathlib import Path

    fw = Path(__file__).resolve().parents[1] / "examples" / "firmware.toml"
    text = fw.read_text(encoding="utf-8").replace("duration = 20.0", "duration = 4.0")
    return loads_config(text, str(fw), fw.parent)


@pytest.mark.slow
def test_a_firmware_config_is_searched_on_the_compiled_firmware_kernel(monkeypatch):
    """Candidates of a [firmware] config run on the firmware batch kernel (balbot robust's), every check as
    the single firmware run of the same candidate gives it, to robust's tolerance (test_batch.TOL relative,
    10 x for the requested torque). The candidates are tuned versions of the example's design (each gain
    0.7-1.4 x); far out in the box, at gains that saturate the motor on encoder noise, a run is chaotic:
    the single run itself moves by 10 % between rtol 1e-8 and 1e-7, and only the full pipeline's
    confirmation of the result (which re-runs the chosen gains) can judge it."""
    from test_batch import TOL

    import balbot_cli.simulation.firmware_batch as fb

    cfg = _firmware_tune_config()
    rng = np.random.default_rng(7)
    o = cfg.controller.outer
    cands = [Candidate(poles=None, yaw_k=cfg.controller.yaw.k, outer=o)]
    for _ in range(3):
        f = rng.uniform(0.7, 1.4, 7)
        poles = tuple(complex(p * k) for p, k in zip((-4.0, -6.0, -8.0), f[:3], strict=True))
        cands.append(
            Candidate(poles=poles, yaw_k=8.0 * f[3], outer=replace(o, a1=o.a1 * f[4], a2=o.a2 * f[5], a3=o.a3 * f[6]))
        )
    calls = []
    real = fb.simulate_firmware_batch
    monkeypatch.setattr(fb, "simulate_firmware_batch", lambda **kw: calls.append(len(kw["laws"])) or real(**kw))
    batch = evaluate_candidates(cfg, cands, engine="batch")
    assert sum(calls) == len(cands) * len(cfg.scenarios)  # every candidate's every scenario, on the kernel
    calls.clear()
    single = evaluate_candidates(cfg, cands, engine="single")
    assert not calls
    compared = set()
    for a, b in zip(batch, single, strict=True):
        assert not a.error and a.passed == b.passed and a.objective == pytest.approx(b.objective, rel=TOL)
        for x, y in zip(a.checks, b.checks, strict=True):
            assert x.label == y.label and x.passed == y.passed
            if x.measured and isinstance(x.value, float) and isinstance(y.value, float):
                tol = 10 * TOL if x.name == "max_torque" else TOL
                assert abs(x.value - y.value) <= tol * max(1.0, abs(y.value)), x.label
                compared.add(x.name)
    assert {"max_tilt_deg", "max_final_error", "max_torque"} <= compared


@pytest.mark.slow
def test_tune_of_a_firmware_config_says_the_compiled_firmware_loop_ran():
    from balbot_cli.present.tune_text import result_json, result_text

    r = tune(_firmware_tune_config(), budget=6, seed=0)
    assert r.engine == "batch" and r.model == "firmware"
    assert "engine batch: the compiled firmware loop" in result_text(r, "fw.toml")
    assert json.loads(result_json(r))["model"] == "firmware"


@pytest.mark.slow
def test_write_leaves_the_file_alone_when_the_start_is_the_best(tmp_path, monkeypatch):
    """When no candidate beats the starting gains, --write does not replace the config's
    poles by the gains they give with a 'balbot tune' note: the file stays byte for byte,
    and the output says why."""
    from pathlib import Path

    import balbot_cli.tune.search as search_mod

    text = (Path(__file__).parents[1] / "examples" / "small.toml").read_text(encoding="utf-8")
    f = tmp_path / "robot.toml"
    f.write_text(text, encoding="utf-8")
    real = search_mod.tune

    def start_is_best(cfg, **kw):
        result = real(cfg, **kw)
        assert result.start.passed  # the small example robot meets its requirements as it is
        return replace(result, best=result.start, confirmed=True)

    monkeypatch.setattr(search_mod, "tune", start_is_best)
    res = runner.invoke(app, ["tune", "--config", str(f), "--budget", "2", "--write", str(f)])
    assert res.exit_code == 0, res.output
    assert f"the starting gains are the best found: {f} left as it is" in res.stdout
    assert "wrote k10" not in res.stdout
    assert f.read_text(encoding="utf-8") == text


def _failing(value: float, limit: float = 10.0, n: int = 1):
    """An evaluation failing ``n`` max-limits, each at ``value`` against ``limit``."""
    from balbot_cli.controller import OuterLoop
    from balbot_cli.gate.check import Check
    from balbot_cli.tune.rank import Evaluation
    from balbot_cli.tune.space import Candidate

    checks = tuple(
        Check(name=f"max_tilt_deg_{k}", scope="scenario:line", value=value, limit=limit, unit="deg", relation="<=",
              passed=value <= limit)
        for k in range(n)
    )  # fmt: skip
    cand = Candidate(poles=None, yaw_k=8.0, outer=OuterLoop(a1=0.5, a2=1.0, a3=2.0, d0=1.0))
    return Evaluation(candidate=cand, gains=None, checks=checks, complete=True, objective=math.inf)


def test_a_failing_best_says_how_far_it_and_the_start_miss():
    """With no candidate meeting the requirements, the text gives the figure the ranking compared
    (the summed relative violation of :func:`rank_key`), so a 'best' failing more requirements than
    the start reads as what it is; and it says when the best is no improvement."""
    from balbot_cli.present.tune_text import miss_lines
    from balbot_cli.tune.rank import rank_key

    start, best = _failing(12.0, n=1), _failing(10.5, n=3)  # misses 0.2 once vs 0.05 three times
    assert len(best.failed) > len(start.failed) and rank_key(best) < rank_key(start)
    (line,) = miss_lines(start, best)
    rs, rb = rank_key(start)[2], rank_key(best)[2]
    assert f"{rs:.4g} for the start and {rb:.4g} for the best (the best misses by less)" in line
    (same,) = miss_lines(start, start)
    assert "(no improvement on the start)" in same
    passing = replace(start, checks=(replace(start.checks[0], value=9.0, passed=True),))
    assert miss_lines(passing, best) == []  # other tiers: the tier decides, nothing to compare

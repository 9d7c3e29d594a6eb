"""The requirement catalogue: one entry per key, read by the config, the gate and the docs.

What is checked: every key is read by the config reader with the range and description
of its entry (inside accepted, outside refused naming both), lands in the gate's flat
limits under its table's prefix and is judged by the gate on the figures it names;
the units agree with the figure schema; the README lists the catalogue; no other module
keeps a list of requirement keys; and a new entry (a scenario figure, a model-scope
requirement) needs nothing but the entry and its computation.
"""

from __future__ import annotations

import ast
import dataclasses
import math
import re
from pathlib import Path

import pytest

from balbot_cli import catalogue
from balbot_cli.catalogue import REQUIREMENTS, Allowed, Requirement, requirement
from balbot_cli.config import DEFAULT_REQUIREMENTS, default_config_text, loads_config
from balbot_cli.errors import ConfigError
from balbot_cli.figures import LOOP_FIGURES, SCENARIO_FIGURES, figure, scenario_figure
from balbot_cli.gate.requirements import evaluate
from balbot_cli.pipeline.gate_spec import gate_limits, limit_kind
from balbot_cli.pipeline.summary_types import LOOP_FIELDS, DesignSummary, LoopSummary, ScenarioSummary, Summary

ROOT = Path(__file__).resolve().parents[1]
TEXT = default_config_text()
REQ = TEXT.index("[requirements]\n")
DESIGN = DesignSummary(k10=-17.5, k11=-2.9, k20=-2.9, poles=(), yaw_k=8.0, yaw_pole=-8.0)


def with_limit(r: Requirement, value: float) -> str:
    """The default config with ``r`` set to ``value`` in its table (and nothing else there changed)."""
    head = "[requirements.regression]" if r.regression else "[requirements]"
    at = TEXT.index("\n", TEXT.index(head + ("\n" if not r.regression else ""))) + 1
    body = re.sub(rf"^{r.key} = .*\n", "", TEXT[at:], flags=re.M)
    text = TEXT[:at] + f"{r.key} = {value!r}\n" + body
    if r.scope == "robust":  # the robust requirements need the robots and the region they judge
        text += '\n[uncertainty]\nsamples = 4\nm0 = "10%"\n'
    return text


def inside(a: Allowed) -> float:
    """A value ``a`` accepts."""
    if a.low is not None and a.high is not None:
        return 0.5 * (a.low + a.high)
    return (a.low or 0.0) + 1.0 if a.low is not None else -1.0


def outside(a: Allowed) -> float | None:
    """A value ``a`` refuses (``None``: it accepts every finite number)."""
    if a.low is not None:
        return a.low - 1.0
    if a.high is not None:
        return a.high + 1.0
    return None


@pytest.mark.parametrize("r", REQUIREMENTS, ids=lambda r: r.key)
def test_every_key_is_read_with_its_range_and_lands_in_the_gate(r):
    value = inside(r.allowed)
    assert value in r.allowed
    cfg = loads_config(with_limit(r, value))
    assert cfg.requirements.get(r.key) == value
    limits = gate_limits(cfg)
    if r.regression:
        assert limits[f"regression.{r.key}"] == value
    elif r.scope == "scenario":
        assert all(s.limits.get(r.key) == value for s in cfg.scenarios)
        assert all(limits[f"scenarios.{s.name}.{r.key}"] == value for s in cfg.scenarios)
    else:
        assert limits[r.key] == value
    assert limit_kind(r.key) == r.kind
    bad = outside(r.allowed)
    if bad is None:
        with pytest.raises(ConfigError, match=rf"{r.key} = inf: expected a finite number"):
            loads_config(with_limit(r, math.inf))
        return
    assert bad not in r.allowed
    expected = re.escape(f"{r.table}.{r.key} = {bad!r}: must be {r.allowed.text()} ({r.description})")
    with pytest.raises(ConfigError, match=expected):
        loads_config(with_limit(r, bad))


@pytest.mark.parametrize("r", REQUIREMENTS, ids=lambda r: r.key)
def test_the_figures_a_requirement_limits_exist_with_its_unit(r):
    for key, _part in r.figures:
        f = figure(key) if r.scope == "loop" else scenario_figure(key)
        assert f.unit == r.unit, (r.key, key)
        assert f.worse != "none" and f.parent is None
    if r.scope in ("loop", "scenario"):
        assert r.figures, f"{r.key}: a {r.scope} requirement limits a figure"
    parts = [p for _, p in r.figures]
    assert not parts or (len(parts) == 1 and parts == [None]) or (len(parts) > 1 and None not in parts), r.key


def test_kind_direction_and_strictness():
    for r in REQUIREMENTS:
        assert r.kind == r.key[:3]
        assert r.stricter(2.0, 1.0) == (r.kind == "min") and r.stricter(1.0, 2.0) == (r.kind == "max")
        assert r.direction == ("higher" if r.kind == "min" else "lower")
    assert Allowed(low=0.0, high=1.0, high_open=False).text() == "in (0, 1]"
    assert 1.0 in Allowed(low=0.0, high=1.0, high_open=False) and 0.0 not in Allowed(low=0.0, high=1.0)
    assert 0.0 in Allowed(low=0.0, low_open=False) and Allowed(low=0.0, low_open=False).text() == ">= 0"


def test_defaults_are_the_catalogues():
    want = {r.key: r.default for r in REQUIREMENTS if r.default is not None}
    assert dict(DEFAULT_REQUIREMENTS.limits.values) == want and DEFAULT_REQUIREMENTS.defaulted
    from balbot_cli.present.checks import DEFAULTS_NOTE

    for key, value in want.items():  # the prose note states each default (the delay margin in ms)
        shown = f"{value * 1e3:g} ms" if key == "min_delay_margin_s" else f"{value:g}"
        assert shown in DEFAULTS_NOTE, key


def test_the_readme_lists_the_catalogue():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    rows = [ln for ln in readme.splitlines() if ln.startswith("| `") and "` | `[requirements" in ln]
    want = []
    for r in REQUIREMENTS:
        default = "-" if r.default is None else f"{r.default:g}"
        desc = r.description.replace("|", "\\|")
        want.append(
            f"| `{r.key}` | `[{r.table}]` | {r.scope} | {r.unit or '-'} | {r.allowed.text()} | {default} | {desc} |"
        )
    assert rows == want


def _string_constants(path: Path) -> set[str]:
    return {n.value for n in ast.walk(ast.parse(path.read_text(encoding="utf-8"))) if isinstance(n, ast.Constant)
            and isinstance(n.value, str)}  # fmt: skip


@pytest.mark.slow
def test_no_module_keeps_a_list_of_requirement_keys():
    """Only the catalogue names more than two requirement keys; the others ask it.

    (A figure's key that a requirement shares, ``max_tilt_deg``, or the loop summary's
    ``max_pole_real``, names the figure, not the requirement.)
    """
    figures = {f.key for f in (*LOOP_FIGURES, *SCENARIO_FIGURES)} | {"max_pole_real"}
    names = {r.key for r in REQUIREMENTS} - figures
    offenders = {}
    for path in sorted((ROOT / "balbot_cli").rglob("*.py")):
        if path.name == "catalogue.py":
            continue
        found = _string_constants(path) & names
        if len(found) > 2:
            offenders[str(path.relative_to(ROOT))] = sorted(found)
    assert not offenders, offenders


def _add(monkeypatch, *entries: Requirement) -> None:
    """Add catalogue entries for one test (the entry is all a new requirement needs)."""
    table = (*REQUIREMENTS, *entries)
    monkeypatch.setattr(catalogue, "REQUIREMENTS", table)
    monkeypatch.setattr(catalogue, "_BY_KEY", {r.key: r for r in table})


def test_a_new_scenario_requirement_is_one_entry(monkeypatch):
    _add(
        monkeypatch,
        Requirement(key="max_rms_error", scope="scenario", unit="m", description="RMS tracking error d, m",
                    figures=(("rms_error", None),)),
    )  # fmt: skip
    text = TEXT[:REQ] + "[requirements]\nmax_rms_error = 0.2\n" + TEXT[REQ + len("[requirements]\n") :]
    cfg = loads_config(text)
    limits = gate_limits(cfg)
    assert [limits[f"scenarios.{s.name}.max_rms_error"] for s in cfg.scenarios] == [0.2, 0.2]
    runs = {name: ScenarioSummary(max_tilt_deg=1.0, final_error=0.0, rms_error=rms)
            for name, rms in (("circle", 0.25), ("line", 0.15))}  # fmt: skip
    summary = Summary(design=DESIGN, scenarios=runs)
    got = {c.scope: c for c in evaluate(limits, summary) if c.name == "max_rms_error"}
    assert not got["scenario:circle"].passed and got["scenario:circle"].value == 0.25
    assert got["scenario:line"].passed and got["scenario:line"].unit == "m"
    with pytest.raises(ConfigError, match=r"max_rms_error = -1.0: must be > 0 \(RMS tracking error d, m\)"):
        loads_config(text.replace("max_rms_error = 0.2", "max_rms_error = -1.0"))


def test_a_model_requirement_is_judged_on_each_replayed_log():
    """``min_model_fit`` (scope model): one row per [model_validation] log, at equality it holds, a diverged
    replay (no fit) fails, and without replayed logs it is not measured and fails."""
    from balbot_cli.pipeline.summary_types import ModelLogSummary, ModelSummary

    fit = requirement("min_model_fit")
    assert fit.scope == "model" and fit.unit == "%" and not fit.per_sample and fit.figures == ()
    text = TEXT[:REQ] + "[requirements]\nmin_model_fit = 90.0\n" + TEXT[REQ + len("[requirements]\n") :]
    limits = gate_limits(loads_config(text))
    assert limits["min_model_fit"] == 90.0
    base = Summary(design=DESIGN)
    (missing,) = [c for c in evaluate(limits, base) if c.scope.startswith("model")]
    assert not missing.passed and not missing.measured and "no [model_validation] logs" in missing.detail

    def log(value: float | None) -> ModelLogSummary:
        return ModelLogSummary(fit=value, channels={"tilt": value}, samples=100, sample_time=0.01)

    for value, ok in ((95.0, True), (90.0, True), (89.9, False), (None, False)):
        model = ModelSummary(horizon=0.5, logs={"a.csv": log(99.0), "b.csv": log(value)})
        rows = {c.scope: c for c in evaluate(limits, dataclasses.replace(base, model=model)) if c.name == fit.key}
        assert set(rows) == {"model:a.csv", "model:b.csv"} and rows["model:a.csv"].passed
        assert rows["model:b.csv"].passed is ok and rows["model:b.csv"].value == value
        assert rows["model:b.csv"].measured is (value is not None)


def test_an_entry_breaking_the_rules_is_refused_at_import(monkeypatch):
    bad = dataclasses.replace(requirement("max_torque"), key="torque_limit")
    monkeypatch.setattr(catalogue, "REQUIREMENTS", (*REQUIREMENTS, bad))
    with pytest.raises(ValueError, match="min_ or max_"):
        catalogue._check_catalogue()
    monkeypatch.setattr(catalogue, "REQUIREMENTS", (*REQUIREMENTS, requirement("max_torque")))
    with pytest.raises(ValueError, match="listed twice"):
        catalogue._check_catalogue()


def test_loop_figure_order_decides_the_check_order():
    """The checks of a loop follow LOOP_FIGURES, so the catalogue's order does not reorder outputs."""
    limits = gate_limits(loads_config(TEXT))
    loop = LoopSummary(**dict.fromkeys(LOOP_FIELDS, 1.0), max_growth_rate=-1.0, stability_tolerance=0.0)
    summary = Summary(design=DESIGN, tilt_loop=loop)
    names = [c.name for c in evaluate(limits, summary) if c.scope == "tilt_loop"]
    want = ["closed_loop_stable"]
    for f in LOOP_FIGURES:
        want += [r.name(p) for r in REQUIREMENTS if not r.regression for k, p in r.figures if k == f.key
                 and limits.get(r.key) is not None]  # fmt: skip
    assert names == want
    assert SCENARIO_FIGURES  # (the scenario checks follow SCENARIO_FIGURES the same way)

"""One verdict: ``balbot check``, ``balbot report`` and ``balbot tune``'s confirmation agree row for row.

On a matrix of configs (the robust requirements with and without ``[uncertainty]``, a
``[firmware]`` config, baselines that the candidate loosens, also a robust limit only the
baseline sets) the rows of ``balbot check --json``, the verdict table of the HTML report
and the confirmation of ``balbot tune`` (its judgement of the starting gains, made by the
full pipeline) are the same: every requirement, its scope, value, limit, detail and
result, and the verdict.
"""

from __future__ import annotations

import json
import re
from html import unescape
from pathlib import Path

import pytest
import tomlkit
from typer.testing import CliRunner

from balbot_cli.catalogue import keys
from balbot_cli.cli import app
from balbot_cli.config import load_config
from balbot_cli.numfmt import NOT_APPLICABLE, fmt_num
from balbot_cli.present.render import FigureWorkers
from balbot_cli.tune.evaluate import DESIGN_RULES
from balbot_cli.tune.search import tune

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()
ENV = {"SOURCE_DATE_EPOCH": "1700000000"}

UNCERTAINTY = {"samples": 6, "seed": 2, "m0": "10%"}
REGION = {"region": {"points": [3, 3], "duration": 2.0, "tilt_deg": [-20.0, 20.0]}}


def config(tmp: Path, name: str, base: str = "robot", **edits) -> Path:
    """An example config with one 4 s scenario and ``edits`` (``requirements``, tables) applied."""
    doc = tomlkit.parse((ROOT / "examples" / f"{base}.toml").read_text(encoding="utf-8"))
    for scen in [k for k in doc["scenarios"] if k != "circle"]:
        del doc["scenarios"][scen]
    doc["scenarios"]["circle"]["duration"] = 4.0
    for key, value in edits.pop("requirements", {}).items():
        if value is None:
            doc["requirements"].pop(key, None)
        else:
            doc["requirements"][key] = value
    for table, value in edits.items():
        doc[table] = value
    path = tmp / f"{name}.toml"
    path.write_text(tomlkit.dumps(doc), encoding="utf-8")
    return path


def check_rows(path: Path, *args: str) -> tuple[list[tuple], bool]:
    res = runner.invoke(app, ["check", "--config", str(path), "--json", *args])
    assert res.exit_code in (0, 1), res.output
    data = json.loads(res.stdout)
    rows = [
        (
            c["scope"],
            c["name"],
            c["passed"],
            fmt_num(c["value"]) if c["measured"] else NOT_APPLICABLE,
            fmt_num(c["limit"]),
            c["detail"],
        )
        for c in data["checks"]
    ]
    assert (res.exit_code == 0) == (data["verdict"] == "pass")
    return rows, data["verdict"] == "pass"


_ROW = re.compile(
    r'<tr class="(?:ok|bad)">\s*<td class="line1"><span class="badge (?P<status>pass|fail)">[^<]*</span></td>\s*'
    r'<td class="scope line1">(?P<scope>[^<]*)</td>\s*<th scope="row" class="name line1">(?P<name>[^<]*)</th>\s*'
    r'<td[^>]*data-k="check\.\d+\.value"[^>]*>(?P<value>[^<]*)</td>\s*<td class="op">[^<]*</td>\s*'
    r'<td[^>]*data-k="check\.\d+\.limit"[^>]*>(?P<limit>[^<]*)</td>\s*<td class="unit">[^<]*</td>\s*'
    r'<td class="wrap-text detail">(?P<detail>[^<]*)</td>',
)


def report_rows(path: Path, out: Path, monkeypatch, *args: str) -> tuple[list[tuple], bool]:
    monkeypatch.setattr("balbot_cli.present.report.render_figures", lambda result, fmt="svg", workers=None: {})
    monkeypatch.setattr("balbot_cli.cli.commands.report.figure_workers", lambda: FigureWorkers([]))
    res = runner.invoke(app, ["report", "--config", str(path), "--out", str(out), *args], env=ENV)
    assert res.exit_code == 0, res.output
    html = out.read_text(encoding="utf-8")
    section = html[html.index('<section id="verdict"') : html.index("</section>", html.index('<section id="verdict"'))]
    rows = [
        (
            unescape(m["scope"]),
            unescape(m["name"]),
            m["status"] == "pass",
            unescape(m["value"]).strip(),
            unescape(m["limit"]).strip(),
            unescape(m["detail"]).strip(),
        )
        for m in _ROW.finditer(section)
    ]
    passed = 'class="verdict pass"' in section
    assert res.stdout.splitlines()[-1].startswith("verdict: PASS" if passed else "verdict: FAIL")
    return rows, passed


def tune_rows(path: Path) -> tuple[list[tuple], bool]:
    """The rows of tune's confirmation of the starting gains (one evaluation of search besides)."""
    cfg = load_config(path)
    start = tune(cfg, budget=1, seed=0).start
    rows = [
        (c.scope, c.name, c.passed, fmt_num(c.value) if c.measured else NOT_APPLICABLE, fmt_num(c.limit), c.detail)
        for c in start.all_checks
    ]
    return rows, start.passed


ROBUST = {"min_robust_fraction": 0.5, "min_recoverable_tilt_deg": 10.0}

CASES = {
    # name: (edits of examples/robot.toml, or (base, edits))
    "plain": {},
    "tilt requirement, no [uncertainty]": {"requirements": {"min_recoverable_tilt_deg": 10.0}},
    "robust requirements": {"requirements": ROBUST, "uncertainty": UNCERTAINTY},
    "robust requirements and a region map": {"requirements": ROBUST, "uncertainty": UNCERTAINTY, "robust": REGION},
    "[uncertainty] without robust requirements": {"uncertainty": UNCERTAINTY},
    "loosened limits": {"requirements": {"min_phase_margin_deg": 70.0, "max_tilt_deg": 3.0}},
    "firmware": ("firmware", {}),
    "firmware, robust requirements": ("firmware", {"requirements": ROBUST, "uncertainty": UNCERTAINTY}),
}


def _make(tmp: Path, name: str) -> Path:
    case = CASES[name]
    base, edits = case if isinstance(case, tuple) else ("robot", case)
    return config(tmp, re.sub(r"\W+", "_", name), base, **edits)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(CASES))
def test_check_report_and_tune_give_the_same_rows_and_verdict(name, tmp_path, monkeypatch):
    path = _make(tmp_path, name)
    checked, passed = check_rows(path)
    reported, report_passed = report_rows(path, tmp_path / "r.html", monkeypatch)
    assert reported == checked and report_passed == passed
    tuned, tune_passed = tune_rows(path)
    # tune judges the design rules balbot design warns about besides (the configs set none of them)
    rules = [r for r in tuned if r[1] in DESIGN_RULES]
    assert [r for r in tuned if r[1] not in DESIGN_RULES] == checked
    assert [r[1] for r in rules] == list(DESIGN_RULES) and tune_passed == (passed and all(r[2] for r in rules))
    judged = load_config(path).requirements
    robust = [k for k in ROBUST if judged.get(k) is not None]
    assert [row[1] for row in checked if row[0] == "robust"] == robust


BASELINES = {
    # candidate, baseline: the candidate loosens the baseline's limits
    "loosened against a stricter baseline": ("plain", "loosened limits"),
    "a robust limit only the baseline sets": ("[uncertainty] without robust requirements", "robust requirements"),
    "a tilt limit only the baseline sets": ("plain", "tilt requirement, no [uncertainty]"),
    "a baseline that is looser": ("loosened limits", "plain"),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(BASELINES))
def test_with_a_baseline_check_and_report_agree(name, tmp_path, monkeypatch):
    cand, base = (_make(tmp_path, n) for n in BASELINES[name])
    checked, passed = check_rows(cand, "--baseline", str(base))
    reported, report_passed = report_rows(cand, tmp_path / "r.html", monkeypatch, "--baseline", str(base))
    assert reported == checked and report_passed == passed
    if name != "a baseline that is looser":
        assert not passed  # the candidate weakens the gate
    if "only the baseline sets" in name:  # the baseline's robust limit is applied and judged
        assert any(row[0] == "robust" for row in checked)
    # accepted: the candidate's own limits, and the regression checks against the baseline
    accepted, _ = check_rows(cand, "--baseline", str(base), "--accept-loosened")
    own, _ = check_rows(cand)
    assert [r for r in accepted if not r[1].startswith(keys(regression=True))] == own


@pytest.mark.slow
def test_the_report_judges_the_tilt_requirement_without_uncertainty(tmp_path, monkeypatch):
    """The case the report used to skip: min_recoverable_tilt_deg without [uncertainty]."""
    path = _make(tmp_path, "tilt requirement, no [uncertainty]")
    reported, _ = report_rows(path, tmp_path / "r.html", monkeypatch)
    (row,) = [r for r in reported if r[1] == "min_recoverable_tilt_deg"]
    assert row[0] == "robust" and row[2] is True and float(row[3]) > 10.0


@pytest.mark.slow
def test_a_check_of_the_config_itself_is_a_row_of_every_verdict(tmp_path, monkeypatch):
    """A check beyond [requirements] (a firmware target's step time, say) joins check, report and tune alike."""
    from balbot_cli.gate import verdict as verdict_mod
    from balbot_cli.gate.check import Check

    def step_time(cfg):
        return (Check(name="target_step_time", scope="firmware", value=0.004, limit=0.002, unit="s", passed=False),)

    monkeypatch.setattr(verdict_mod, "CONFIG_CHECKS", (step_time,))
    monkeypatch.setattr(verdict_mod, "CONFIG_WARNINGS", (lambda cfg: ["the delay is below the step"],))
    path = _make(tmp_path, "robust requirements")
    checked, passed = check_rows(path)
    names = [(scope, name) for scope, name, *_ in checked]
    assert names.index(("firmware", "target_step_time")) == names.index(("robust", "min_robust_fraction")) - 1
    assert not passed
    reported, report_passed = report_rows(path, tmp_path / "r.html", monkeypatch)
    assert reported == checked and not report_passed
    tuned, tune_passed = tune_rows(path)
    # tune judges the design rules balbot design warns about too (the config sets none of them)
    assert [r for r in tuned if r[1] not in DESIGN_RULES] == checked and not tune_passed
    assert [r[1] for r in tuned if r[0] == "design"] == ["max_pole_real", *DESIGN_RULES]
    res = runner.invoke(app, ["check", "--config", str(path)])
    assert "balbot: warning: the delay is below the step" in res.stderr

"""`balbot check`: the CI story on the example config, outputs, and the boundary rules."""

from __future__ import annotations

import json
import shutil
import subprocess
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import pytest
from typer.testing import CliRunner

from balbot_cli.cli import app
from balbot_cli.config import Limits, Requirements, load_config
from balbot_cli.gate.check import GateResult, at_least, at_most
from balbot_cli.gate.requirements import evaluate
from balbot_cli.pipeline.gate_spec import limits_from
from balbot_cli.pipeline.summary_types import DesignSummary, LoopSummary, ScenarioSummary, Summary
from balbot_cli.present.checks import junit_xml, markdown_summary, verdict

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = (ROOT / "examples" / "robot.toml").read_text()
POLES = "poles = [-4.0, -6.0, -8.0]"
runner = CliRunner()
pytestmark = pytest.mark.usefixtures("memo_pipeline")  # one pipeline run per config (see conftest)

# the example's gains (eq. 39 for poles -4, -6, -8), written out as a firmware repo would
K10, K11, K20 = -17.550089552238806, -2.9178707380528546, -2.8562691131498466


def gains_config(k10=K10, k11=K11, k20=K20) -> str:
    return EXAMPLE.replace(POLES, f"k10 = {k10!r}\nk11 = {k11!r}\nk20 = {k20!r}")


def write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    """`balbot check --json` of the shipped example, saved as a baseline file."""
    d = tmp_path_factory.mktemp("shipped")
    r = runner.invoke(
        app, ["check", "--config", str(ROOT / "examples" / "robot.toml"), "--json", "--junit", str(d / "j.xml")]
    )
    (d / "base.json").write_text(r.stdout)
    return r, d


def test_shipped_gains_pass(shipped):
    r, d = shipped
    assert r.exit_code == 0, r.output
    data = json.loads(r.stdout)
    assert data["verdict"] == "pass" and data["format"] == "balbot-check/1"
    assert all(c["passed"] for c in data["checks"])
    names = {c["name"] for c in data["checks"]}
    for key in ("min_phase_margin_deg", "min_disk_margin", "max_pole_real", "max_tilt_deg", "max_final_error"):
        assert key in names
    # JUnit parses, counts match the checks
    root = ET.parse(d / "j.xml").getroot()
    cases = root.findall(".//testcase")
    assert len(cases) == len(data["checks"]) == int(root.get("tests"))
    assert root.get("failures") == "0" and not root.findall(".//failure")
    assert sum(int(s.get("tests")) for s in root.findall("testsuite")) == len(cases)


def test_halving_k11_fails_with_the_requirement_named(tmp_path):
    cfg = write(tmp_path, "pr.toml", gains_config(k11=K11 / 2))
    junit = tmp_path / "junit.xml"
    md = tmp_path / "summary.md"
    r = runner.invoke(app, ["check", "--config", str(cfg), "--junit", str(junit), "--summary", str(md)])
    assert r.exit_code == 1, r.output
    assert "FAIL  tilt_loop: min_phase_margin_deg" in r.stdout
    assert "verdict: FAIL" in r.stdout.splitlines()[-1]
    root = ET.parse(junit).getroot()
    failures = root.findall(".//failure")
    assert int(root.get("failures")) == len(failures) >= 1
    msgs = [f.get("message") for f in failures]
    assert any("min_phase_margin_deg" in m and ">= 35 deg" in m for m in msgs)
    text = md.read_text()
    assert "❌ FAIL" in text and "min_phase_margin_deg" in text


def test_pole_in_the_right_half_plane_fails(tmp_path):
    # k20 beyond its root-locus boundary (kappa = 2.37): a real pole crosses into the RHP
    cfg = write(tmp_path, "pr.toml", gains_config(k20=K20 * 3))
    r = runner.invoke(app, ["check", "--config", str(cfg)])
    assert r.exit_code == 1, r.output
    assert "FAIL  tilt_loop: closed_loop_stable" in r.stdout
    assert "FAIL  design: max_pole_real" in r.stdout
    # the robot falls in simulation: said plainly
    assert "the robot fell at t =" in r.stderr


@pytest.mark.slow
def test_harmless_change_passes_and_the_diff_shows_it(tmp_path, shipped):
    cfg = write(tmp_path, "pr.toml", EXAMPLE.replace(POLES, "poles = [-4.2, -6.0, -8.0]"))
    md = tmp_path / "summary.md"
    base = shipped[1] / "base.json"
    r = runner.invoke(app, ["check", "--config", str(cfg), "--baseline", str(base), "--summary", str(md), "--json"])
    assert r.exit_code == 0, r.output
    data = json.loads(r.stdout)
    changed = {(c["group"], c["name"]) for c in data["changes"]}
    assert ("gains", "k10") in changed and ("poles", "pole 3") in changed
    names = {c["name"] for c in data["checks"]}
    assert "max_phase_margin_loss_deg" in names and "max_tilt_increase_deg" in names
    text = md.read_text()
    assert "Changes against the baseline" in text and "| gains | k10 |" in text
    # an older config works as a baseline too
    r2 = runner.invoke(app, ["check", "--config", str(cfg), "--baseline", str(ROOT / "examples" / "robot.toml")])
    assert r2.exit_code == 0, r2.output
    assert "max_phase_margin_loss_deg" in r2.stdout


@pytest.mark.slow
def test_regression_limit_catches_a_smaller_worsening(tmp_path, shipped):
    """Slower poles still meet the absolute limits but lose more phase margin than allowed."""
    text = EXAMPLE.replace(POLES, "poles = [-3.0, -6.0, -8.0]").replace(
        "max_phase_margin_loss_deg = 5.0", "max_phase_margin_loss_deg = 0.5"
    )
    cfg = write(tmp_path, "pr.toml", text)
    r = runner.invoke(app, ["check", "--config", str(cfg), "--baseline", str(shipped[1] / "base.json")])
    assert r.exit_code == 1, r.output
    assert "FAIL  tilt_loop: max_phase_margin_loss_deg" in r.stdout
    # the absolute limits alone still pass: it is the regression limit that refuses it
    plain = runner.invoke(app, ["check", "--config", str(cfg)])
    assert plain.exit_code == 0, plain.output


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("git") is None, reason="git not installed")
def test_baseline_from_a_git_revision(tmp_path):
    repo = tmp_path / "firmware"
    repo.mkdir()
    cfg = repo / "balbot.toml"
    cfg.write_text(gains_config())

    def git(*args):
        subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True)

    git("init", "-q")
    git("-c", "user.name=t", "-c", "user.email=t@example.invalid", "add", "balbot.toml")
    git("-c", "user.name=t", "-c", "user.email=t@example.invalid", "commit", "-qm", "gains")
    cfg.write_text(gains_config(k11=K11 / 2))  # the pull request
    md = tmp_path / "summary.md"
    r = runner.invoke(app, ["check", "--config", str(cfg), "--baseline-ref", "HEAD", "--summary", str(md)])
    assert r.exit_code == 1, r.output
    assert "tilt_loop: max_phase_margin_loss_deg" in r.stdout
    text = md.read_text()
    assert "balbot.toml@HEAD" in text and "| gains | k11 |" in text
    r = runner.invoke(app, ["check", "--config", str(cfg), "--baseline-ref", "no-such-ref"])
    assert r.exit_code == 2 and "--baseline-ref no-such-ref" in r.stderr


def test_baseline_ref_outside_git_and_usage_errors(tmp_path):
    cfg = write(tmp_path, "b.toml", EXAMPLE)
    r = runner.invoke(app, ["check", "--config", str(cfg), "--baseline-ref", "HEAD"])
    assert r.exit_code == 2 and "not a git repository" in r.stderr
    r = runner.invoke(app, ["check", "--baseline-ref", "HEAD"])
    assert r.exit_code == 2 and "needs --config" in r.stderr
    r = runner.invoke(app, ["check", "--baseline", str(cfg), "--baseline-ref", "HEAD", "--config", str(cfg)])
    assert r.exit_code == 2 and "not both" in r.stderr
    r = runner.invoke(app, ["check", "--junit", str(cfg / "j.xml")])  # a file as folder
    assert r.exit_code == 2 and "is not a folder" in r.stderr
    r = runner.invoke(app, ["check", "--summary", str(tmp_path)])
    assert r.exit_code == 2 and "is a folder" in r.stderr


@pytest.mark.parametrize(
    "old,new,pattern",
    [
        (
            "min_disk_margin = 0.4",
            "min_disk_margin = 4.0",
            r"requirements\.min_disk_margin = 4\.0: must be in \(0, 2\)",
        ),
        (
            "min_disk_margin = 0.4",
            "min_disk_margin = 'big'",
            r"requirements\.min_disk_margin = 'big': expected a number",
        ),
        (
            "max_tilt_deg = 15.0",
            "max_tilt_dg = 15.0",
            r"requirements\.max_tilt_dg: unknown key; did you mean 'max_tilt_deg'",
        ),
        (
            "max_tilt_increase_deg = 2.0",
            "max_tilt_increase_deg = -2.0",
            r"regression\.max_tilt_increase_deg = -2\.0: must be > 0",
        ),
    ],
)
def test_malformed_requirements_are_config_errors(tmp_path, old, new, pattern):
    import re

    cfg = write(tmp_path, "b.toml", EXAMPLE.replace(old, new))
    junit, md = tmp_path / "j.xml", tmp_path / "s.md"
    r = runner.invoke(app, ["check", "--config", str(cfg), "--junit", str(junit), "--summary", str(md)])
    assert r.exit_code == 2
    assert re.search(pattern, r.stderr), r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    # the CI steps still have something to show: one error testcase, a summary that states the error
    root = ET.parse(junit).getroot()
    assert root.get("errors") == "1" and root.get("failures") == "0"
    (err,) = root.iter("error")
    assert re.search(pattern, err.get("message"))
    text = md.read_text()
    assert "ERROR" in text and re.search(pattern, text)


@pytest.mark.slow
def test_scenario_override_of_a_limit(tmp_path):
    text = EXAMPLE.replace(
        "initial = { x = 1.0, y = 0.0, theta = 0.0 }\nduration = 20.0",
        "initial = { x = 1.0, y = 0.0, theta = 0.0 }\nduration = 20.0\nrequirements = { max_tilt_deg = 9.0 }",
    )
    cfg = write(tmp_path, "b.toml", text)
    r = runner.invoke(app, ["check", "--config", str(cfg)])
    assert r.exit_code == 1
    assert "FAIL  scenario:line: max_tilt_deg" in r.stdout and "<= 9 deg" in r.stdout
    assert "PASS  scenario:circle: max_tilt_deg" in r.stdout


# --------------------------------------------------------------- boundary rules (pure)


def test_boundaries_equality_holds():
    assert at_least(35.0, 35.0) and at_most(15.0, 15.0)
    assert not at_least(34.999999, 35.0) and not at_most(15.000001, 15.0)
    assert at_least(None, 35.0)  # infinite margin
    assert not at_most(None, 10.0)  # never settled


def _summary(pm=40.0, stable=True, settle=5.0, fell=False, lower=-7.0, disk=0.7):
    loop = LoopSummary(
        stable=stable,
        phase_margin_deg=pm,
        gain_margin_db=None,
        gain_margin_lower_db=lower,
        disk_margin=disk,
        delay_margin_s=0.05,
        peak_sensitivity_db=1.0,
        peak_complementary_db=5.0,
        max_pole_real=-4.0 if stable else 0.5,
    )
    design = DesignSummary(k10=-17.5, k11=-2.9, k20=-2.9, poles=((-4.0, 0.0), (-6.0, 0.0), (-8.0, 0.0)),
                           yaw_k=8.0, yaw_pole=-8.0)  # fmt: skip
    scenario = ScenarioSummary(
        max_tilt_deg=10.0, final_error=0.01, settling_time=settle, peak_torque=1.0, fell=fell,
        fell_at=1.5 if fell else None,
    )  # fmt: skip
    return Summary(
        design=design, tilt_loop=loop, yaw_loop=replace(loop, phase_margin_deg=90.0), scenarios={"s": scenario}
    )


CFG = load_config(None)
SCEN = (replace(CFG.scenarios[0], name="s", limits=Limits.of(max_tilt_deg=10.0, max_settling_time=5.0)),)


def test_evaluate_at_the_boundary():
    req = Requirements.of(min_phase_margin_deg=40.0, min_gain_margin_db=7.0)
    checks = evaluate(limits_from(req, SCEN), _summary(pm=40.0, lower=-7.0))
    assert verdict(checks), [c for c in checks if not c.passed]
    checks = evaluate(limits_from(req, SCEN), _summary(pm=39.99))
    assert not verdict(checks)


def test_unstable_loop_fails_every_margin_even_if_margins_are_missing():
    req = Requirements.of(min_phase_margin_deg=30.0, min_disk_margin=0.3)
    s = _summary(pm=None, stable=False, disk=None)
    checks = evaluate(limits_from(req), s)
    failed = {(c.scope, c.name) for c in checks if not c.passed}
    assert ("tilt_loop", "closed_loop_stable") in failed
    assert ("tilt_loop", "min_phase_margin_deg") in failed and ("tilt_loop", "min_disk_margin") in failed


def test_fallen_robot_fails_its_scenario_and_never_settled_fails_settling():
    checks = evaluate(limits_from(Requirements(), SCEN), _summary(fell=True))
    assert any(c.name == "stays_upright" and not c.passed and "fell at t = 1.5 s" in c.detail for c in checks)
    assert all(not c.passed for c in checks if c.scope == "scenario:s")
    checks = evaluate(limits_from(Requirements(), SCEN), _summary(settle=None))
    (settle,) = [c for c in checks if c.name == "max_settling_time"]
    assert not settle.passed and "never settled" in settle.detail


def test_strict_checks_show_a_strict_relation():
    checks = evaluate(limits_from(Requirements(), SCEN), _summary(fell=True))
    (upright,) = [c for c in checks if c.name == "stays_upright"]
    # the row must not read as true while it fails: it says the robot fell, not "60 < 60"
    assert upright.op == "<" and not upright.passed and upright.describe().startswith("fell at t = 1.5 s")
    assert "| < 60 deg |" in markdown_summary(GateResult(checks=checks), "x.toml")
    checks = evaluate(limits_from(Requirements(), SCEN), _summary())
    (upright,) = [c for c in checks if c.name == "stays_upright"]
    assert upright.passed and upright.describe() == "10 deg < 60 deg"


def test_junit_and_markdown_of_no_requirements():
    assert verdict(()) is True
    root = ET.fromstring(junit_xml(GateResult(checks=()), "x.toml"))
    assert root.get("tests") == "0"
    assert "PASS" in markdown_summary(GateResult(checks=()), "x.toml")


def test_ci_examples_use_real_options():
    """The shipped GitHub/GitLab jobs only use options `balbot check` has."""
    import re

    import typer.main

    cmd = typer.main.get_command(app).commands["check"]
    known = {opt for p in cmd.params for opt in p.opts}
    for name in ("github-actions.yml", "gitlab-ci.yml"):
        text = (ROOT / "examples" / "ci" / name).read_text()
        assert "balbot check" in text
        (command,) = re.findall(r"balbot check --config(?:[^\n\\]|\\\n)*", text)
        used = set(re.findall(r"(--[a-z][a-z-]+)", command))
        assert used <= known, used - known
        assert "--junit" in used and "--summary" in used and "--report" in used


def test_ci_examples_run_the_gate_whatever_file_a_pull_request_changes():
    """No path filter: a pull request that edits only a waypoint CSV (or a log, or the
    exported C) must still run the gate; a static filter cannot know what a config reads."""
    import re

    gh = (ROOT / "examples" / "ci" / "github-actions.yml").read_text()
    on = gh[gh.index("\non:") : gh.index("\npermissions:")]
    assert "pull_request" in on and not re.search(r"^\s+paths(-ignore)?:", on, re.M), on
    gl = (ROOT / "examples" / "ci" / "gitlab-ci.yml").read_text()
    rules = gl[gl.index("  rules:") : gl.index("  script:")]
    assert "merge_request_event" in rules and "changes:" not in rules.replace("`changes:`", ""), rules


def test_regression_against_an_unstable_baseline_and_to_an_unstable_loop():
    req = Requirements.of(max_phase_margin_loss_deg=5.0)
    good, bad = _summary(pm=60.0), _summary(pm=None, stable=False)
    checks = evaluate(limits_from(req), good, baseline=bad)
    reg = [c for c in checks if c.name == "max_phase_margin_loss_deg"]
    assert reg and all(c.passed for c in reg) and "was unstable" in reg[0].detail
    checks = evaluate(limits_from(req), bad, baseline=good)
    reg = [c for c in checks if c.name == "max_phase_margin_loss_deg" and c.scope == "tilt_loop"]
    assert not reg[0].passed and "unstable now" in reg[0].detail


def test_diff_names_an_unstable_loop():
    from balbot_cli.gate.diff import summary_diff

    changes = {(c.group, c.name): c for c in summary_diff(_summary(pm=None, stable=False), _summary(pm=60.0))}
    assert changes[("tilt_loop", "phase_margin_deg")].old == "unstable"
    assert changes[("tilt_loop", "stable")].old is False and changes[("tilt_loop", "stable")].new is True


@pytest.mark.slow
def test_sampled_loops_are_gated_when_the_config_has_a_sample_time(tmp_path):
    cfg = write(tmp_path, "ts.toml", EXAMPLE.replace("v0 = 0.0 ", "sample_time = 0.5\nv0 = 0.0 "))
    r = runner.invoke(app, ["check", "--config", str(cfg)])
    assert r.exit_code == 1, r.output
    assert "FAIL  tilt_loop_sampled: closed_loop_stable" in r.stdout
    cfg = write(tmp_path, "ts100hz.toml", EXAMPLE.replace("v0 = 0.0 ", "sample_time = 0.01\nv0 = 0.0 "))
    r = runner.invoke(app, ["check", "--config", str(cfg)])
    assert r.exit_code == 0, r.output
    assert "PASS  tilt_loop_sampled: min_phase_margin_deg" in r.stdout


def test_outputs_are_written_through_a_symlink(tmp_path):
    from balbot_cli.cli.output import write_file

    real = tmp_path / "real.md"
    real.write_text("old")
    link = tmp_path / "link.md"
    link.symlink_to(real)
    write_file(link, "new")
    assert link.is_symlink() and real.read_text() == "new"


def test_every_output_says_which_limit_is_applied_and_tells_redefined_from_loosened():
    """On the outputs alone: a loosening names the value applied; a redefined scenario is not a loosening."""
    from balbot_cli.gate.check import Check, ScenarioChange
    from balbot_cli.gate.limits import Loosening
    from balbot_cli.present.checks import text_report
    from balbot_cli.present.report_gate import verdict_section

    row = Check(name="max_tilt_deg", scope="scenario:path", value=9.0, limit=20.0, unit="deg", passed=True)
    lo = Loosening(key="max_tilt_deg", baseline=12.0, candidate=20.0, applied=12.0, what="loosened")
    redefined = ScenarioChange(name="path", fields=("options.points",))
    for accepted in (False, True):
        gate = GateResult(
            checks=(row,),
            loosened=(lo.accepted if accepted else lo,),
            changed_scenarios=(redefined,),
            accepted=accepted,
        )
        applied = "the config's 20 is applied" if accepted else "the baseline's 12 is applied"
        text, md, xml = text_report(gate, "c.toml"), markdown_summary(gate, "c.toml"), junit_xml(gate, "c.toml")
        section = verdict_section(gate)["against_baseline"]
        for out in (text, md, xml, str(section)):
            assert f"max_tilt_deg: loosened from 12 to 20; {applied}" in out
            assert "scenario path: redefined (options.points): another experiment" in out
        assert [s["kind"] for s in section] == ["loosened", "redefined"]
        assert "the pull request loosens 1 limit and redefines 1 scenario" in text.splitlines()[-1]
        assert ("ACCEPTED  " if accepted else "FAIL  ") + "scenario path: redefined" in text
    lone = GateResult(checks=(row,), changed_scenarios=(redefined,))
    for out in (text_report(lone, "c.toml"), markdown_summary(lone, "c.toml"), junit_xml(lone, "c.toml")):
        words = out.replace("--accept-loosened", "")
        assert "loosen" not in words and "weaken" not in words and "baseline's" not in words

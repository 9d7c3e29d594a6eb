"""Pull-request stories through `balbot check`, in a throw-away git repository.

Each story is a change a pull request could make to beat the gate; the gate must see
it. The rules are general (every limit, every scenario), so the stories use keys and
values of their own rather than any one listed case.
"""

from __future__ import annotations

import json
import re
import subprocess
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import pytest
from typer.testing import CliRunner

from balbot_cli.cli import app

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = (ROOT / "examples" / "robot.toml").read_text(encoding="utf-8")
runner = CliRunner()
pytestmark = pytest.mark.usefixtures("memo_pipeline")  # one pipeline run per config (see conftest)


def git(repo: Path, *args: str) -> str:
    return subprocess.run(
        ["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@example.invalid", *args],
        capture_output=True,
        text=True,
        check=True,
    ).stdout


@pytest.fixture
def repo(tmp_path: Path) -> Path:
    """A git repository whose HEAD holds the example config (the target branch)."""
    git(tmp_path, "init", "-q")
    (tmp_path / "balbot.toml").write_text(EXAMPLE, encoding="utf-8")
    git(tmp_path, "add", "balbot.toml")
    git(tmp_path, "commit", "-qm", "baseline")
    return tmp_path


def check(repo: Path, *extra: str) -> tuple[int, str, str]:
    r = runner.invoke(app, ["check", "--config", str(repo / "balbot.toml"), "--baseline-ref", "HEAD", *extra])
    return r.exit_code, r.stdout, r.stderr


def edit(repo: Path, *pairs: tuple[str, str]) -> None:
    p = repo / "balbot.toml"
    text = p.read_text(encoding="utf-8")
    for old, new in pairs:
        assert old in text, old
        text = text.replace(old, new)
    p.write_text(text, encoding="utf-8")


@pytest.mark.slow
def test_loosening_a_limit_in_the_same_pull_request_is_refused_and_listed(repo):
    # a worse design (slower poles: less phase margin? whatever it is, the limits are what matters)
    edit(
        repo,
        ("min_disk_margin = 0.4", "min_disk_margin = 0.1"),  # loosened
        ("max_tilt_deg = 15.0", "max_tilt_deg = 40.0"),  # loosened, per scenario in force too
        ("max_tilt_increase_deg = 2.0", ""),  # removed
        ("min_delay_margin_s = 0.02", "min_delay_margin_s = 0.03"),  # tightened: not a loosening
    )
    junit, md = repo / "j.xml", repo / "s.md"
    code, out, _ = check(repo, "--junit", str(junit), "--summary", str(md))
    assert code == 1, out
    listed = [
        line for line in out.splitlines() if line.startswith("  FAIL  ") and ("loosened" in line or "removed" in line)
    ]
    text = "\n".join(listed)
    assert "min_disk_margin: loosened from 0.4 to 0.1" in text
    assert "scenarios.circle.max_tilt_deg: loosened from 15 to 40" in text
    assert "regression.max_tilt_increase_deg: removed" in text
    assert "min_delay_margin_s" not in text
    # the stricter limit is what was applied
    assert re.search(r"PASS  tilt_loop: min_disk_margin +0\.72\d* >= 0\.4\b", out)
    assert re.search(r"PASS  scenario:circle: max_tilt_deg +11\.\d+ deg <= 15 deg", out)
    assert re.search(r"tilt_loop: min_delay_margin_s +0\.06\d* s >= 0\.03 s", out)
    assert "scenario:circle: max_tilt_increase_deg" in out  # the baseline's regression limit still runs
    # the same list in the Markdown summary and in the JUnit file
    summary = md.read_text(encoding="utf-8")
    assert "Loosened against the baseline" in summary and "min_disk_margin: loosened from 0.4 to 0.1" in summary
    root = ET.parse(junit).getroot()
    gate = [s for s in root.iter("testsuite") if s.get("name") == "balbot.gate"]
    assert gate and gate[0].get("failures") == "4"  # disk margin, tilt of both scenarios, the regression limit
    # accepted explicitly: the config's own limits apply, and every output records it
    code, out, _ = check(repo, "--accept-loosened", "--summary", str(md), "--junit", str(junit))
    assert code == 0, out
    assert "ACCEPTED  min_disk_margin: loosened from 0.4 to 0.1" in out
    assert re.search(r"PASS  tilt_loop: min_disk_margin +0\.72\d* >= 0\.1\b", out)
    assert "accepted with `--accept-loosened`" in md.read_text(encoding="utf-8")
    assert "accepted with --accept-loosened" in junit.read_text(encoding="utf-8")


@pytest.mark.slow
def test_a_worse_design_cannot_pass_by_relaxing_its_own_limits(repo):
    """Cut a gain and relax the limits it breaks, in one commit: still FAIL."""
    cfg = repo / "balbot.toml"
    text = cfg.read_text(encoding="utf-8")
    # a much slower yaw loop: delay margin pi/(2k) grows, but the phase-margin-based rules
    # stay; instead break the tilt loop's disk margin by detuning the poles
    text = text.replace("poles = [-4.0, -6.0, -8.0]", 'poles = ["-3+6j", "-3-6j", -8.0]')
    cfg.write_text(text, encoding="utf-8")
    base = check(repo, "--json")
    assert base[0] == 1  # the detuned design fails on its own against the baseline's limits
    failed = {(c["scope"], c["name"]) for c in json.loads(base[1])["checks"] if not c["passed"]}
    assert failed
    # relax exactly the limits that failed, in the same pull request
    relax = {
        "min_disk_margin": ("min_disk_margin = 0.4", "min_disk_margin = 0.01"),
        "min_phase_margin_deg": ("min_phase_margin_deg = 35.0", "min_phase_margin_deg = 1.0"),
        "max_sensitivity_db": ("max_sensitivity_db = 6.0", "max_sensitivity_db = 60.0"),
        "max_tilt_deg": ("max_tilt_deg = 15.0", "max_tilt_deg = 59.0"),
        "max_phase_margin_loss_deg": ("max_phase_margin_loss_deg = 5.0", "max_phase_margin_loss_deg = 90.0"),
        "max_tilt_increase_deg": ("max_tilt_increase_deg = 2.0", "max_tilt_increase_deg = 50.0"),
    }
    names = {n.split(" ")[0] for _, n in failed}
    edit(repo, *[relax[n] for n in names if n in relax])
    code, out, _ = check(repo, "--json")
    data = json.loads(out)
    assert code == 1 and data["verdict"] == "fail"
    assert {lo["key"].rsplit(".", 1)[-1] for lo in data["loosened"]} >= names & set(relax)
    still = {(c["scope"], c["name"]) for c in data["checks"] if not c["passed"]}
    assert still == failed  # judged by the baseline's limits, the same checks fail


@pytest.mark.slow
def test_a_redefined_scenario_is_reported_and_not_compared(repo):
    edit(
        repo, ("radius = 1.0", "radius = 3.0"), ("speed = 1.0\ninitial = { x = 0.5", "speed = 0.5\ninitial = { x = 0.5")
    )
    code, out, _ = check(repo, "--json")
    data = json.loads(out)
    assert code == 1
    (changed,) = data["changed_scenarios"]
    assert changed["name"] == "circle" and set(changed["fields"]) == {"options.radius", "options.speed"}
    regression = [c for c in data["checks"] if c["scope"] == "scenario:circle" and "increase" in c["name"]]
    assert regression == []  # another experiment: no tilt-increase check against the old one
    assert any(c["scope"] == "scenario:line" and c["name"] == "max_tilt_increase_deg" for c in data["checks"])
    code, out, _ = check(repo, "--accept-loosened", "--json")
    data = json.loads(out)
    assert data["accepted_loosened"] is True and data["changed_scenarios"]
    assert code == (0 if all(c["passed"] for c in data["checks"]) else 1)  # only the requirements decide now
    _, text, _ = check(repo, "--accept-loosened")
    assert "ACCEPTED  scenario circle: redefined (options.radius, options.speed)" in text


def test_a_removed_scenario_is_a_loosening(repo):
    text = (repo / "balbot.toml").read_text(encoding="utf-8")
    start = text.index("[scenarios.line]")
    end = text.index("[requirements]")
    (repo / "balbot.toml").write_text(text[:start] + text[end:], encoding="utf-8")
    code, out, _ = check(repo)
    assert code == 1
    assert "FAIL  scenarios.line: scenario removed" in out


@pytest.mark.slow
def test_baseline_ref_reads_data_files_at_the_revision(repo):
    points = "t,x,y\n0,0,0\n2,1,0\n4,2,0.5\n6,3,1.5\n8,4,2\n10,5,2\n"
    (repo / "path.csv").write_text(points, encoding="utf-8")
    scenario = (
        '\n[scenarios.path]\nreference = "waypoints"\nfile = "path.csv"\n'
        "initial = { x = 0.0, y = 0.2, theta = 0.0 }\nduration = 10.0\n"
    )
    text = (repo / "balbot.toml").read_text(encoding="utf-8")
    text = text.replace("[requirements]", scenario + "\n[requirements]")
    (repo / "balbot.toml").write_text(text, encoding="utf-8")
    git(repo, "add", "balbot.toml", "path.csv")
    git(repo, "commit", "-qm", "waypoints")
    # the pull request edits the data file only, and does not commit it
    (repo / "path.csv").write_text(points.replace("6,3,1.5", "6,3,2.8"), encoding="utf-8")
    code, out, _ = check(repo, "--json")
    data = json.loads(out)
    (changed,) = data["changed_scenarios"]
    assert changed["name"] == "path" and changed["fields"] == ["options.points"]
    # the baseline ran the committed file: its path differs from the work tree's
    moved = [ch for ch in data["changes"] if ch["group"] == "scenario:path"]
    assert moved, "the baseline must have run the committed waypoints, not the edited ones"
    # a data file that is not in the revision at all
    git(repo, "rm", "-q", "--cached", "path.csv")
    git(repo, "commit", "-qm", "untrack")
    code, _, err = check(repo)
    assert code == 2 and "path.csv does not exist at HEAD" in err and "git says:" in err


@pytest.mark.slow
def test_git_errors_name_the_revision_the_file_and_git(repo):
    code, _, _ = check(repo)
    assert code == 0
    for ref in ("no-such-branch", "HEAD~5"):
        r = runner.invoke(app, ["check", "--config", str(repo / "balbot.toml"), "--baseline-ref", ref])
        assert r.exit_code == 2
        (line,) = r.stderr.strip().splitlines()
        assert f"--baseline-ref {ref}: cannot read balbot.toml at {ref}" in line
        assert "no such revision" in line and "git says: fatal:" in line


def test_no_requirements_means_the_documented_defaults(tmp_path):
    text = EXAMPLE[: EXAMPLE.index("[requirements]")]
    cfg = tmp_path / "bare.toml"
    cfg.write_text(text, encoding="utf-8")
    md = tmp_path / "s.md"
    r = runner.invoke(app, ["check", "--config", str(cfg), "--json", "--summary", str(md)])
    data = json.loads(r.stdout)
    assert data["requirements_defaulted"] is True
    names = {c["name"] for c in data["checks"]}
    assert {
        "closed_loop_stable",
        "stays_upright",
        "min_phase_margin_deg",
        "min_gain_margin_db (upper)",
        "min_gain_margin_db (lower)",
        "min_delay_margin_s",
        "max_sensitivity_db (|S|)",
        "max_sensitivity_db (|T|)",
        "min_time_scale_separation",
    } <= names
    # the example's outer gains give a separation below 3: the defaulted gate fails it
    (sep,) = [c for c in data["checks"] if c["name"] == "min_time_scale_separation"]
    assert sep["limit"] == 3 and (sep["value"] >= 3) == sep["passed"]
    assert r.exit_code == (0 if all(c["passed"] for c in data["checks"]) else 1)
    assert "the documented defaults apply" in md.read_text(encoding="utf-8")
    r = runner.invoke(app, ["check", "--config", str(cfg)])
    assert "note: no [requirements] in the config: the documented defaults apply" in r.stdout


def test_time_scale_separation_is_gated(tmp_path):
    text = EXAMPLE.replace("max_pole_real = -1.0", "max_pole_real = -1.0\nmin_time_scale_separation = 3.0")
    cfg = tmp_path / "sep.toml"
    cfg.write_text(text, encoding="utf-8")
    r = runner.invoke(app, ["check", "--config", str(cfg), "--json"])
    data = json.loads(r.stdout)
    (sep,) = [c for c in data["checks"] if c["name"] == "min_time_scale_separation"]
    ratio = data["summary"]["design"]["separation"]["ratio"]
    assert sep["value"] == ratio and sep["passed"] is (ratio >= 3.0)
    assert r.exit_code == (0 if all(c["passed"] for c in data["checks"]) else 1)


def _holds(value: float | None, relation: str, limit: float) -> bool:
    if value is None:
        return relation in (">=", "|x| >=")
    v = abs(value) if relation == "|x| >=" else value
    return {">=": v >= limit, "|x| >=": v >= limit, "<=": v <= limit, "<": v < limit}[relation]


@pytest.mark.parametrize(
    "change",
    [
        ("# tau_max = 6.0   # N m per wheel; uncomment to simulate actuator saturation", "tau_max = 0.3"),
        ("poles = [-4.0, -6.0, -8.0]", "k10 = -10.0\nk11 = -0.5\nk20 = -1.0"),
        ("fall_deg = 60.0", "fall_deg = 5.0"),
    ],
)
def test_every_row_agrees_with_its_verdict(tmp_path, change):
    """A measured row passes exactly when its comparison holds; an unmeasured one says why."""
    cfg = tmp_path / "c.toml"
    cfg.write_text(EXAMPLE.replace(*change), encoding="utf-8")
    r = runner.invoke(app, ["check", "--config", str(cfg), "--json"])
    assert r.exit_code in (0, 1), r.output
    for c in json.loads(r.stdout)["checks"]:
        if c["measured"]:
            assert c["passed"] == _holds(c["value"], c["relation"], c["limit"]), c
        else:
            assert not c["passed"] or "baseline" in c["detail"], c
            assert c["detail"], c
    text = runner.invoke(app, ["check", "--config", str(cfg)]).stdout
    for line in text.splitlines():
        m = re.match(
            r"  (PASS|FAIL)  \S+: \S+(?: \([^)]*\))? +(\|)?(-?[\d.e+-]+|inf|-inf) \S*\|? ?(>=|<=|<) (-?[\d.e+-]+)", line
        )
        if m:
            value = None if m.group(3) in ("inf", "-inf") else float(m.group(3))
            rel = "|x| >=" if m.group(2) else m.group(4)
            assert (m.group(1) == "PASS") == _holds(value, rel, float(m.group(5))), line


@pytest.mark.slow
def test_lower_gain_margin_has_one_sign_and_diffs_say_worse(tmp_path):
    base = tmp_path / "base.toml"
    base.write_text(EXAMPLE, encoding="utf-8")
    pr = tmp_path / "pr.toml"
    pr.write_text(EXAMPLE.replace("poles = [-4.0, -6.0, -8.0]", "poles = [-2.0, -6.0, -8.0]"), encoding="utf-8")
    md = tmp_path / "s.md"
    r = runner.invoke(app, ["check", "--config", str(pr), "--baseline", str(base), "--json", "--summary", str(md)])
    data = json.loads(r.stdout)
    a = runner.invoke(app, ["analyze", "--config", str(pr), "--json"])
    lower = json.loads(a.stdout)["tilt_loop"]["gain_margin_lower_db"]
    assert lower < 0
    (c,) = [c for c in data["checks"] if c["scope"] == "tilt_loop" and c["name"] == "min_gain_margin_db (lower)"]
    assert c["value"] == pytest.approx(lower) and c["relation"] == "|x| >="  # the same signed number
    (ch,) = [ch for ch in data["changes"] if ch["group"] == "tilt_loop" and ch["name"] == "gain_margin_lower_db"]
    assert ch["old"] < 0 and ch["new"] < 0
    assert ch["verdict"] == ("worse" if abs(ch["new"]) < abs(ch["old"]) else "better")
    row = next(line for line in md.read_text(encoding="utf-8").splitlines() if "| gain_margin_lower_db |" in line)
    assert ch["verdict"] in row


def test_the_diff_shows_the_along_track_gain(tmp_path):
    from balbot_cli.gate.diff import summary_diff
    from balbot_cli.pipeline.summary_types import DesignSummary, OuterSummary, Summary

    design = DesignSummary(k10=-1.0, k11=-1.0, k20=-1.0, poles=(), yaw_k=8.0, yaw_pole=-8.0)
    base = Summary(design=replace(design, outer=OuterSummary(a1=0.5, a2=1.0, a3=2.0, d0=1.0)))
    pr = Summary(design=replace(design, outer=OuterSummary(a1=0.5, a2=1.0, a3=2.0, d0=1.0, a0=0.3)))
    (a0,) = [c for c in summary_diff(base, pr) if c.name == "a0"]
    assert a0.old == 0.0 and a0.new == 0.3 and a0.changed and a0.verdict == "changed"
    (same,) = [c for c in summary_diff(base, base) if c.name == "a0"]
    assert not same.changed


@pytest.mark.slow
def test_accept_loosened_says_the_loosened_limit_is_applied(repo):
    """Accepted, the config's own (loosened) limit is applied: every output says so, none says the baseline's."""
    edit(repo, ("max_tilt_deg = 15.0", "max_tilt_deg = 20.0"))
    junit, md = repo / "j.xml", repo / "s.md"
    code, out, _ = check(repo, "--junit", str(junit), "--summary", str(md))
    assert code == 1
    said = "scenarios.circle.max_tilt_deg: loosened from 15 to 20; the baseline's 15 is applied"
    assert f"FAIL  {said}" in out and re.search(r"PASS  scenario:circle: max_tilt_deg +\S+ deg <= 15 deg", out)
    assert said in md.read_text(encoding="utf-8") and said in junit.read_text(encoding="utf-8")
    code, out, _ = check(repo, "--accept-loosened", "--junit", str(junit), "--summary", str(md))
    assert code == 0, out
    said = "scenarios.circle.max_tilt_deg: loosened from 15 to 20; the config's 20 is applied"
    assert f"ACCEPTED  {said}" in out and re.search(r"PASS  scenario:circle: max_tilt_deg +\S+ deg <= 20 deg", out)
    for text in (out, md.read_text(encoding="utf-8"), junit.read_text(encoding="utf-8")):
        assert said in text
        assert "baseline's 15 is applied" not in text and "baseline's limits are applied" not in text
    _, out, _ = check(repo, "--accept-loosened", "--json")
    loose = {lo["key"]: lo for lo in json.loads(out)["loosened"]}
    assert loose["scenarios.circle.max_tilt_deg"]["applied"] == 20.0


@pytest.mark.slow
def test_a_changed_waypoint_file_is_a_redefined_scenario_not_a_weaker_gate(repo):
    (repo / "path.csv").write_text("t,x,y\n0,0,0\n4,1,0\n8,2,1\n", encoding="utf-8")
    scenario = '\n[scenarios.path]\nreference = "waypoints"\nfile = "path.csv"\ninitial = { x = 0.0, y = 0.1 }\nduration = 8.0\n'
    edit(repo, ("[requirements]", scenario + "\n[requirements]"))
    git(repo, "add", "balbot.toml", "path.csv")
    git(repo, "commit", "-qm", "waypoints")
    (repo / "path.csv").write_text("t,x,y\n0,0,0\n4,1,0\n8,2,1.2\n", encoding="utf-8")
    junit, md = repo / "j.xml", repo / "s.md"
    code, out, _ = check(repo, "--junit", str(junit), "--summary", str(md))
    assert code == 1
    said = "scenario path: redefined (options.points): another experiment"
    summary, xml = md.read_text(encoding="utf-8"), junit.read_text(encoding="utf-8")
    for text in (out, summary, xml):
        assert said in text
        words = text.replace("--accept-loosened", "")
        assert "weaken" not in words and "baseline's limit" not in words and "loosen" not in words
    assert "scenarios redefined against the baseline:" in out and "FAIL  " + said in out
    assert "the pull request redefines 1 scenario (see above))" in out.splitlines()[-1]
    (case,) = [c for c in ET.parse(junit).getroot().iter("testcase") if c.get("classname") == "balbot.gate"]
    assert case.get("name") == "not_redefined: scenarios.path"
    assert case.find("failure").get("type") == "ScenarioRedefined"


@pytest.mark.slow
def test_junit_gate_cases_are_named_by_what_they_check(repo):
    """Stable names: the same loosening has the same testcase name whatever else changed; no two cases share one."""
    junit = repo / "j.xml"

    def names() -> list[str]:
        return [f"{c.get('classname')}.{c.get('name')}" for c in ET.parse(junit).getroot().iter("testcase")]

    edit(repo, ("min_disk_margin = 0.4", "min_disk_margin = 0.1"))
    check(repo, "--junit", str(junit))
    first = names()
    assert "balbot.gate.not_loosened: min_disk_margin" in first
    edit(repo, ("max_tilt_deg = 15.0", "max_tilt_deg = 40.0"), ("radius = 1.0", "radius = 2.0"))
    text = (repo / "balbot.toml").read_text(encoding="utf-8")
    (repo / "balbot.toml").write_text(text[: text.index("[scenarios.line]")] + text[text.index("[requirements]") :])
    check(repo, "--junit", str(junit))
    second = names()
    assert len(second) == len(set(second)), second
    assert "balbot.gate.not_loosened: min_disk_margin" in second  # the same case, the same name
    assert "balbot.gate.not_loosened: scenarios.circle.max_tilt_deg" in second
    assert "balbot.gate.not_removed: scenarios.line" in second
    assert "balbot.gate.not_redefined: scenarios.circle" in second
    assert not [n for n in second if re.search(r"\.\d+$", n)]  # no positions


@pytest.mark.slow
def test_the_summary_puts_failures_and_changes_first_and_collapses_the_rest(repo):
    edit(repo, ("min_disk_margin = 0.4", "min_disk_margin = 0.1"), ("max_torque = 5.0", "max_torque = 1.0"))
    md = repo / "s.md"
    check(repo, "--summary", str(md))
    text = md.read_text(encoding="utf-8")
    failed = text.index("requirements failed")
    loosened = text.index("Loosened against the baseline")
    changes = text.index("### Changes against the baseline")
    details = text.index("<details>")
    assert failed < loosened < changes < details
    shown, rest = text[:details], text[details:]
    assert "max_torque" in shown and "| ✅ |" not in shown  # only the failures are listed before
    assert "| ❌ |" not in rest and rest.count("| ✅ |") > 20
    assert re.search(r"<summary>✅ \d+ requirements hold</summary>\n\n\| \| requirement", rest)
    assert rest.rstrip().endswith("</details>")


@pytest.mark.slow
def test_the_pull_request_that_adds_the_config_has_no_baseline(tmp_path):
    """A config absent at the revision: no baseline, said in one line; its own requirements judge it."""
    git(tmp_path, "init", "-q")
    (tmp_path / "README").write_text("a firmware repository\n", encoding="utf-8")
    git(tmp_path, "add", "README")
    git(tmp_path, "commit", "-qm", "before balbot")
    (tmp_path / "balbot.toml").write_text(EXAMPLE, encoding="utf-8")
    junit = tmp_path / "j.xml"
    code, out, err = check(tmp_path, "--json", "--junit", str(junit))
    data = json.loads(out)
    assert code == (0 if data["verdict"] == "pass" else 1) and code == 0
    assert data["baseline"] is None and data["changes"] is None and data["loosened"] == []
    (line,) = err.strip().splitlines()
    assert line.startswith("balbot: note: --baseline-ref HEAD: balbot.toml does not exist at HEAD (")
    assert line.endswith("): no baseline, the config's own requirements judge it")
    assert not [c for c in data["checks"] if "increase" in c["name"] or "loss" in c["name"]]  # no regression rows
    # committed (the pull request merged), the same revision is a baseline again
    git(tmp_path, "add", "balbot.toml")
    git(tmp_path, "commit", "-qm", "add balbot")
    code, out, err = check(tmp_path, "--json")
    assert code == 0 and json.loads(out)["baseline"] == "balbot.toml@HEAD" and "no baseline" not in err
    # a revision that does not exist stays a usage error
    r = runner.invoke(app, ["check", "--config", str(tmp_path / "balbot.toml"), "--baseline-ref", "no-such-branch"])
    assert r.exit_code == 2 and "no such revision" in r.stderr

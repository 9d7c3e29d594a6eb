"""The gate keeps the config true to the robot: ``[model_validation]`` logs replayed by ``balbot check``.

The story: a robot's own log (``balbot simulate --telemetry`` of the true robot with its
``[firmware.excitation]``, IMU noise and encoders) is committed beside its config with
``min_model_fit``. The true robot passes on it; a pull request that halves ``Jy`` fails on
the robot's own log (exit 1, the ``model:<log>`` row named), in text, JUnit, Markdown and
JSON alike; removing the requirement does not help (the baseline's limit applies); the
baseline reads the log at its revision. The fits are the library's
(:func:`balbot_cli.identify.model_fit`), checked against it, not against numbers written here.
"""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import pytest
from typer.testing import CliRunner

from balbot_cli.cli import app
from balbot_cli.config import load_config, loads_config
from balbot_cli.errors import EXIT_FAILURE, EXIT_OK, EXIT_USAGE, ConfigError
from balbot_cli.identify import TelemetryError, model_fit
from balbot_cli.pipeline import run_pipeline, summarize
from balbot_cli.pipeline.summary_types import Summary

ROOT = Path(__file__).resolve().parents[1]
FIRMWARE = (ROOT / "examples" / "firmware.toml").read_text(encoding="utf-8")
ROBOT = """[robot]
m0 = 8.0      # kg, body mass
Jx = 0.200    # kg m^2, about the forward axis
Jy = 0.255    # kg m^2, about the axle (tilt)
Jz = 0.075    # kg m^2, about the vertical axis
l = 0.30      # m, CG height above the axle
mw = 0.5
r = 0.10
b = 0.40
"""
CONTROLLER = """[controller.inner]
poles = [-4.0, -6.0, -8.0]
[controller.yaw]
k = 8.0
[controller.outer]
a1 = 0.5
a2 = 1.0
a3 = 2.0
d0 = 1.0
[scenarios.line]
reference = "line"
heading_deg = 90.0
speed = 0.5
initial = { x = 0.2, y = 0.0 }
duration = 1.0
"""
LOGGER = """[firmware]
sample_time = 0.01
delay = 0.0
[firmware.excitation]
amplitude = 1.2
period = 0.05
seed = 4
[sensors]
tilt_noise_deg = 0.1
gyro_noise_dps = 0.2
gyro_bias_dps = 0.3
encoder_cpr = 2048
seed = 2
"""
GATE = """[requirements]
min_model_fit = 90.0   # %, the robot explains its own logs
[model_validation]     # replayed on [robot] by balbot check
logs = ["logs/run1.csv"]
"""


def run(*args: str | Path):
    return CliRunner().invoke(app, [*map(str, args)])


@pytest.fixture(scope="module")
def repo(tmp_path_factory) -> Path:
    """A git repository with robot.toml (the true robot, gated on its log) and logs/run1.csv, committed."""
    folder = tmp_path_factory.mktemp("robot")
    (folder / "logger.toml").write_text(ROBOT + CONTROLLER.replace("duration = 1.0", "duration = 8.0") + LOGGER)
    r = run("simulate", "line", "-c", folder / "logger.toml", "--telemetry", folder / "logs" / "run1.csv")
    assert r.exit_code == EXIT_OK, r.output
    (folder / "robot.toml").write_text(ROBOT + CONTROLLER + GATE)
    for cmd in (["init", "-q"], ["add", "robot.toml", "logs/run1.csv"], ["commit", "-qm", "the robot and its log"]):
        subprocess.run(["git", "-C", str(folder), "-c", "user.name=t", "-c", "user.email=t@t", *cmd], check=True)
    return folder


def halved(text: str) -> str:
    assert "Jy = 0.255 " in text
    return text.replace("Jy = 0.255 ", "Jy = 0.1275")


def test_the_config_reads_its_logs_relative_to_itself(repo):
    cfg = load_config(repo / "robot.toml")
    mv = cfg.model_validation
    assert mv is not None and mv.files == ("logs/run1.csv",) and mv.horizon == 0.5
    (log,) = mv.logs
    assert log.source == "logs/run1.csv" and len(log) == 801
    assert cfg.requirements.get("min_model_fit") == 90.0
    assert hash(cfg) == hash(load_config(repo / "robot.toml"))  # a config with logs is still a key


def test_the_pipeline_replays_each_log_on_the_robot_and_the_summary_carries_the_fits(repo):
    cfg = load_config(repo / "robot.toml")
    result = run_pipeline(cfg, loci=False)
    (fit,) = result.model_fits
    own = model_fit(cfg.model_validation.logs[0], robot=cfg.robot, horizon=0.5, fall_deg=60.0)
    assert fit.fit == own.fit and fit.overall == own.overall and fit.file == "logs/run1.csv"
    summary = summarize(result)
    log = summary.model.logs["logs/run1.csv"]
    assert log.fit == fit.overall and list(log.channels) == list(fit.channels) and log.samples == 801
    back = Summary.from_json(json.loads(json.dumps(summary.to_json())), "saved.json")
    assert back.model == summary.model and back.to_json() == summary.to_json()
    assert "model" not in summarize(run_pipeline(loads_config(ROBOT + CONTROLLER), loci=False)).to_json()


@pytest.mark.slow
def test_the_true_robot_passes_on_its_own_log_and_halving_jy_fails_on_it(repo, tmp_path):
    r = run("check", "-c", repo / "robot.toml")
    assert r.exit_code == EXIT_OK, r.output
    row = next(ln for ln in r.output.splitlines() if "model:logs/run1.csv" in ln)
    assert re.match(r"\s+PASS\s+model:logs/run1.csv: min_model_fit\s+9\d\.\d+ % >= 90 %$", row), row
    pr = tmp_path / "robot.toml"
    (tmp_path / "logs").mkdir()
    (tmp_path / "logs" / "run1.csv").write_bytes((repo / "logs" / "run1.csv").read_bytes())
    pr.write_text(halved((repo / "robot.toml").read_text()))
    junit, md = tmp_path / "junit.xml", tmp_path / "summary.md"
    r = run("check", "-c", pr, "--junit", junit, "--summary", md)
    assert r.exit_code == EXIT_FAILURE, r.output
    (row,) = [ln for ln in r.output.splitlines() if ln.lstrip().startswith("FAIL")]
    assert "model:logs/run1.csv: min_model_fit" in row and "% >= 90 %" in row and "0.5 s prediction: tilt" in row
    assert "verdict: FAIL (1 of " in r.output and "model:logs/run1.csv: min_model_fit)" in r.output
    cfg = load_config(pr)
    want = model_fit(cfg.model_validation.logs[0], robot=cfg.robot, horizon=0.5, fall_deg=60.0).overall
    assert f"{want:.4g} %" in row and want < 90.0
    xml = junit.read_text()
    assert 'classname="balbot.model:logs/run1.csv" name="min_model_fit"' in xml and "RequirementFailed" in xml
    assert "model:logs/run1.csv" in md.read_text()
    doc = json.loads(run("check", "-c", pr, "--json").stdout)
    assert doc["summary"]["model"]["logs"]["logs/run1.csv"]["fit"] == pytest.approx(want, rel=1e-12)


@pytest.mark.slow
def test_a_pull_request_cannot_loosen_the_model_gate_and_the_baseline_reads_the_log_at_its_revision(repo):
    """Against --baseline-ref HEAD: the PR halves Jy and drops min_model_fit -> the baseline's 90 % applies
    and fails, the loosening is listed, the diff shows the fit's fall; the baseline's replay is of the
    committed log even when the work tree's log is replaced."""
    original = (repo / "robot.toml").read_text()
    log = (repo / "logs" / "run1.csv").read_bytes()
    try:
        (repo / "robot.toml").write_text(halved(original).replace("min_model_fit = 90.0", "# min_model_fit = 90.0"))
        r = run("check", "-c", repo / "robot.toml", "--baseline-ref", "HEAD", "--summary", repo / "s.md")
        assert r.exit_code == EXIT_FAILURE, r.output
        assert re.search(r"FAIL\s+model:logs/run1.csv: min_model_fit\s+[\d.]+ % >= 90 %", r.output)
        assert "min_model_fit: removed (baseline 90); the baseline's 90 is applied" in r.output
        md = (repo / "s.md").read_text()
        assert re.search(r"model:logs/run1.csv.*fit.*worse", md), md
        # a replaced log in the work tree: the baseline (HEAD) still replays the committed one
        lines = log.decode().splitlines()
        (repo / "logs" / "run1.csv").write_text("\n".join(lines[: len(lines) // 2]) + "\n")
        (repo / "robot.toml").write_text(original)
        r = run("check", "-c", repo / "robot.toml", "--baseline-ref", "HEAD", "--json")
        doc = json.loads(r.stdout)
        assert doc["summary"]["model"]["logs"]["logs/run1.csv"]["samples"] < 801
        changes = {(c["group"], c["name"]): c for c in doc["changes"]}
        base = changes[("model:logs/run1.csv", "fit")]["old"]
        cfg = load_config(repo / "robot.toml")
        head = loads_config(original, "robot.toml", repo, lambda p: log.decode() if p.name == "run1.csv" else "")
        want = model_fit(head.model_validation.logs[0], robot=cfg.robot, horizon=0.5, fall_deg=60.0).overall
        assert base == pytest.approx(want, rel=1e-12)
    finally:
        (repo / "robot.toml").write_text(original)
        (repo / "logs" / "run1.csv").write_bytes(log)


@pytest.mark.slow
def test_the_report_has_a_model_vs_robot_section_when_logs_are_declared(repo, tmp_path):
    r = run("report", "-c", repo / "robot.toml", "--out", tmp_path / "r.html")
    assert r.exit_code == EXIT_OK, r.output
    html = (tmp_path / "r.html").read_text()
    assert '<section id="model"' in html and "Model vs robot" in html and "logs/run1.csv: fit and whiteness" in html
    assert html.count('id="fig-model0-') == 2
    cfg_plain = tmp_path / "plain.toml"
    cfg_plain.write_text(ROBOT + CONTROLLER)
    assert run("report", "-c", cfg_plain, "--out", tmp_path / "p.html").exit_code == EXIT_OK
    assert '<section id="model"' not in (tmp_path / "p.html").read_text()


def test_a_model_requirement_without_logs_is_not_measured_and_fails(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text(ROBOT + CONTROLLER + "[requirements]\nmin_model_fit = 90.0\n")
    r = run("check", "-c", cfg)
    assert r.exit_code == EXIT_FAILURE
    assert "FAIL  model: min_model_fit" in r.output and "no [model_validation] logs" in r.output


@pytest.mark.slow
def test_logs_without_a_model_requirement_are_said_to_be_judged_by_nothing(repo):
    """Logs named but no min_model_fit: one warning on stderr (the gate judges no model row), the
    verdict unchanged; with the requirement, no warning."""
    unjudged = repo / "unjudged.toml"
    unjudged.write_text((repo / "robot.toml").read_text().replace("min_model_fit = 90.0", ""))
    r = run("check", "-c", unjudged)
    assert r.exit_code == EXIT_OK, r.output
    warnings = [ln for ln in r.stderr.splitlines() if "[model_validation]" in ln]
    assert len(warnings) == 1 and "sets no min_model_fit" in warnings[0] and "model:" not in r.stdout
    judged = run("check", "-c", repo / "robot.toml")
    assert "[model_validation]" not in judged.stderr and "model:logs/run1.csv" in judged.stdout


@pytest.mark.parametrize(
    ("table", "want"),
    [
        ('logs = ["logs/none.csv"]', r"model_validation.logs = 'logs/none.csv': cannot read: No such file"),
        ("logs = []", r"model_validation.logs = \[\]: expected a list of one or more log files"),
        ('logs = ["logs/run1.csv", "logs/run1.csv"]', r"names a log twice"),
        ('logs = ["logs/run1.csv"]\nhorizon = 0', r"model_validation.horizon = 0.0: must be in \(0, 60\]"),
        (
            'logs = ["logs/run1.csv"]\nhorizon = 10.0',
            r"logs/run1.csv, line \d+, column 't': .* too short for the horizon",
        ),
        ('logs = ["logs"]', r"model_validation.logs = 'logs': cannot read: Is a directory"),
        ('logs = ["logs/run1.csv"]\nhorzon = 1', r"model_validation.horzon: unknown key; did you mean 'horizon'\?"),
        ("", r"model_validation.logs: missing key"),
    ],
)
def test_a_bad_model_validation_table_is_one_line(repo, tmp_path, table, want):
    cfg = repo / "bad.toml"
    cfg.write_text(ROBOT + CONTROLLER + f"[model_validation]\n{table}\n")
    try:
        r = run("validate", "-c", cfg)
        assert r.exit_code == EXIT_USAGE, r.output
        (line,) = r.stderr.splitlines()
        assert re.search(want, line), line
    finally:
        cfg.unlink()


def test_a_bad_log_names_its_file_line_and_column_at_load(repo):
    text = (repo / "logs" / "run1.csv").read_text()
    lines = text.splitlines()
    head = next(i for i, ln in enumerate(lines) if not ln.startswith("#"))
    for row, cell, want in ((10, "nan", r"'nan' is not a finite number"), (10, "1.3", r"reaches fall_deg")):
        bad = list(lines)
        cells = bad[head + row].split(",")
        cells[1] = cell
        bad[head + row] = ",".join(cells)
        with pytest.raises(TelemetryError, match=rf"^logs/run1.csv, line {head + row + 1}, column 'tilt': .*{want}"):
            text = "\n".join(bad) + "\n"
            loads_config(ROBOT + CONTROLLER + GATE, "robot.toml", repo, lambda p, text=text: text)
    with pytest.raises(ConfigError, match="a relative path needs a config file"):
        loads_config(ROBOT + CONTROLLER + GATE)


def test_tune_leaves_the_model_rows_to_its_confirmation(repo):
    """The gains a candidate changes do not change the robot: the search judges no model row, the
    confirmation's verdict (the pipeline with the replay) does."""
    from balbot_cli.tune.evaluate import evaluate_candidates
    from balbot_cli.tune.space import Candidate

    cfg = load_config(repo / "robot.toml")
    ctl = cfg.controller
    (ev,) = evaluate_candidates(cfg, [Candidate(poles=None, yaw_k=ctl.yaw.k, outer=ctl.outer)], engine="single")
    assert ev.checks and not [c for c in ev.checks if c.scope.startswith("model")]

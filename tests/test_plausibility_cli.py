"""Every command names a physically implausible robot on stderr (a warning, not a failure)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from balbot_cli.cli import app
from balbot_cli.config import load_config

ROOT = Path(__file__).resolve().parents[1]
SMALL = ROOT / "examples" / "small.toml"
runner = CliRunner()

# The cheapest invocation of each command that loads the config and goes on past it (a
# command the robot cannot run, such as robust without [uncertainty], stops after it).
INVOCATIONS: dict[str, list[str]] = {
    "validate": [],
    "design": ["--json"],
    "analyze": ["--json"],
    "simulate": ["--list"],
    "export c": ["--out", "{tmp}/c"],
    "check": ["--baseline", "{tmp}/missing.toml"],
    "report": ["--out", "{tmp}/r.html", "--baseline", "{tmp}/missing.toml"],
    "robust": ["--json"],
    "tune": ["--robust", "--json"],
    "identify": ["{tmp}/missing.csv", "--fit", "l"],
}
JSON_OUT = {"design", "analyze"}
"""Commands whose invocation above prints JSON on stdout (and exits 0)."""
SLOW = {"analyze", "report"}  # the analysis itself; the report's figure workers start before the baseline
COMMANDS = [pytest.param(c, marks=pytest.mark.slow) if c in SLOW else c for c in sorted(INVOCATIONS)]


def _commands() -> set[str]:
    names = {c.name or c.callback.__name__ for c in app.registered_commands}
    for group in app.registered_groups:
        names |= {f"{group.name} {c.name}" for c in group.typer_instance.registered_commands}
    return names


def test_every_command_is_covered():
    assert _commands() == set(INVOCATIONS)


def _grams_robot(tmp_path: Path) -> Path:
    """The small example with its body mass typed in grams (600 for 0.6 kg): inside the key's range."""
    text = SMALL.read_text(encoding="utf-8")
    assert "m0 = 0.6 " in text
    path = tmp_path / "grams.toml"
    path.write_text(text.replace("m0 = 0.6 ", "m0 = 600 "), encoding="utf-8")
    return path


def _run(command: str, config: Path, tmp_path: Path):
    args = [a.replace("{tmp}", str(tmp_path)) for a in INVOCATIONS[command]]
    return runner.invoke(app, [*command.split(), "--config", str(config), *args])


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_warns_about_grams_typed_as_kilograms(command, tmp_path):
    config = _grams_robot(tmp_path)
    r = _run(command, config, tmp_path)
    warnings = [line for line in r.stderr.splitlines() if line.startswith("balbot: warning: ")]
    assert any("robot.m0 = 600 kg" in w and "denser than any material" in w for w in warnings), r.stderr
    assert any("is one of them in grams?" in w for w in warnings), r.stderr
    assert all(w.startswith(f"balbot: warning: {config}: ") for w in warnings if "robot." in w)
    if command in JSON_OUT or command in ("validate", "simulate", "export c"):
        assert r.exit_code == 0, r.output  # a warning, not a failure
    if command in JSON_OUT:
        json.loads(r.stdout)  # stdout stays one JSON object


@pytest.mark.parametrize("example", sorted(p.name for p in (ROOT / "examples").glob("*.toml")))
def test_the_examples_are_plausible(example):
    path = ROOT / "examples" / example
    assert load_config(path).plausibility() == []
    r = runner.invoke(app, ["validate", "--config", str(path)])
    assert r.exit_code == 0 and r.stderr == "", r.stderr


@pytest.mark.parametrize("command", COMMANDS)
def test_no_command_warns_about_a_plausible_robot(command, tmp_path):
    r = _run(command, SMALL, tmp_path)
    assert "balbot: warning:" not in r.stderr, r.stderr

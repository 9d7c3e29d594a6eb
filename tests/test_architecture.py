"""Layering: the pure core imports no presentation libraries and no layer above it."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "balbot_cli"
CORE = [
    "model",
    "config",
    "design",
    "control",
    "trajectories",
    "simulate",
    "analysis",
    "pipeline",
    "requirements",
    "diff",
    "gate",
    "errors",
]
FORBIDDEN = ("matplotlib", "jinja2", "typer", "click")
ABOVE = ("cli", "commands", "plots_sim", "plots_analysis", "report")


def imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            names.add(("." * node.level) + mod)
            if node.level and not mod:
                names.update("." + a.name for a in node.names)
    return names


@pytest.mark.parametrize("name", CORE)
def test_core_module_is_pure(name):
    mods = imported_modules(PKG / f"{name}.py")
    for m in mods:
        top = m.lstrip(".").split(".")[0]
        assert top not in FORBIDDEN, f"{name}.py imports {m}"
        if m.startswith("."):
            assert top not in ABOVE, f"{name}.py imports the upper layer {m}"
    src = (PKG / f"{name}.py").read_text(encoding="utf-8")
    assert "print(" not in src, f"{name}.py prints"


def test_help_imports_no_heavy_modules():
    code = (
        "import sys\n"
        "from typer.testing import CliRunner\n"
        "from balbot_cli.cli import app\n"
        "r = CliRunner().invoke(app, ['--help'])\n"
        "assert r.exit_code == 0\n"
        "heavy = [m for m in ('scipy', 'matplotlib', 'control') if m in sys.modules]\n"
        "print(','.join(heavy))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "", f"balbot --help imported {out}"


def test_every_command_and_option_has_help():
    import typer.main

    from balbot_cli.cli import app

    group = typer.main.get_command(app)
    assert set(group.commands) >= {"validate", "design", "simulate", "analyze", "check"}
    for name, cmd in group.commands.items():
        assert cmd.help, f"{name} has no help"
        for p in cmd.params:
            if p.param_type_name == "option" and p.name not in ("help",):
                assert p.help, f"{name} {p.opts} has no help"

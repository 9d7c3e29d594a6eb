"""Layering: the import graph between balbot's layers, no cycles, a pure core.

Every import counts, also one inside a function (``from ..x import y`` to keep start-up
fast is still a dependency). The allowed graph is written down once, here and in
``docs/architecture.md``.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "balbot_cli"

BASE = {"errors", "version", "numfmt", "figures", "catalogue"}
"""Modules every layer may import (they import nothing of balbot's)."""

LAYERS: dict[str, set[str]] = {
    # base
    "errors": set(),
    "version": set(),
    "numfmt": set(),
    "figures": set(),
    "catalogue": set(),
    # pure core
    "model": {"errors"},
    "reference": {"errors"},
    "controller": {"model", "reference", "errors"},
    "design": {"model", "controller", "errors"},
    "simulation": {"model", "controller", "reference", "errors"},
    "analysis": {"model", "controller", "design", "reference", "errors"},
    "robust": {"model", "controller", "reference", "simulation", "errors"},
    "identify": {"model", "simulation", "errors"},
    # the file format
    "config": {"model", "controller", "design", "reference", "simulation", "robust", "errors"},
    # the only layer that turns a Config into core inputs
    "pipeline": {
        "config",
        "model",
        "controller",
        "design",
        "reference",
        "simulation",
        "analysis",
        "robust",
        "errors",
        "version",
    },
    # requirement checks, baselines, diffs
    "gate": {"pipeline", "config", "analysis", "robust", "simulation", "errors", "version"},
    # the gain search of balbot tune, each candidate judged by the gate
    "tune": {
        "gate",
        "pipeline",
        "config",
        "controller",
        "design",
        "reference",
        "simulation",
        "analysis",
        "robust",
        "errors",
        "version",
    },
    # the verified controller as code for the firmware (C from Jinja templates, compiled via ctypes)
    "export": {"pipeline", "config", "controller", "reference", "errors", "version"},
    # figures, report, the outputs of the commands
    "present": {
        "tune",
        "gate",
        "robust",
        "pipeline",
        "config",
        "analysis",
        "simulation",
        "design",
        "model",
        "controller",
        "errors",
        "version",
    },
    # the command line
    "cli": {
        "tune",
        "export",
        "present",
        "robust",
        "gate",
        "pipeline",
        "config",
        "analysis",
        "simulation",
        "design",
        "model",
        "controller",
        "reference",
        "errors",
        "version",
    },
    "main": {"cli"},
}
"""Layer -> the layers it may import."""

CORE = ("model", "reference", "controller", "design", "simulation", "analysis", "robust", "identify")
FORBIDDEN_IN_CORE = ("matplotlib", "jinja2", "typer", "click", "rich", "markupsafe", "tomlkit")
NO_CONFIG = CORE
"""Layers that must not know the config (they take RobotParams, gains and arrays)."""


def layer_of(module: str) -> str:
    """The layer of a module ``balbot_cli.<...>``."""
    parts = module.split(".")
    if parts == ["balbot_cli"]:
        return "version"
    top = parts[1]
    if top == "__main__":
        return "main"
    return top


def modules() -> dict[str, Path]:
    """Every module of the package by dotted name."""
    out = {}
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(PKG.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def imports_of(name: str, path: Path, known: set[str]) -> set[str]:
    """balbot_cli modules that ``name`` imports, anywhere in the file (functions included)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    is_pkg = path.name == "__init__.py"
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("balbot_cli"):
                    found.add(a.name)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = base[: len(base) - (node.level - 1)]
                target = ".".join(anchor + ([node.module] if node.module else []))
            elif (node.module or "").startswith("balbot_cli"):
                target = node.module or ""
            else:
                continue
            if node.module is None or f"{target}" in known:
                # ``from . import x`` or ``from .pkg import x``: x may be a submodule
                for a in node.names:
                    sub = f"{target}.{a.name}"
                    found.add(sub if sub in known else target)
            else:
                found.add(target)
    return {m for m in found if m in known}


def graph() -> dict[str, set[str]]:
    mods = modules()
    known = set(mods)
    return {name: imports_of(name, path, known) - {name} for name, path in mods.items()}


def test_every_module_belongs_to_a_layer():
    for name in modules():
        assert layer_of(name) in LAYERS, f"{name}: no layer (add it to LAYERS and docs/architecture.md)"


def test_imports_follow_the_layer_graph():
    bad = []
    for name, deps in graph().items():
        mine = layer_of(name)
        for dep in deps:
            theirs = layer_of(dep)
            if theirs != mine and theirs not in LAYERS[mine] and not (theirs in BASE and mine not in BASE):
                bad.append(f"{name} ({mine}) imports {dep} ({theirs})")
    assert not bad, "imports against the layer graph:\n" + "\n".join(bad)


def test_no_import_cycles():
    g = graph()
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(n: str) -> None:
        state[n] = 1
        stack.append(n)
        for m in sorted(g[n]):
            if state.get(m) == 1:
                cycles.append([*stack[stack.index(m) :], m])
            elif m not in state:
                visit(m)
        stack.pop()
        state[n] = 2

    for n in sorted(g):
        if n not in state:
            visit(n)
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_cycle_detector_finds_a_cycle(tmp_path):
    """The detector above is not vacuous: a planted cycle (in a function) is found."""
    pkg = tmp_path / "balbot_cli"
    (pkg / "model").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "model" / "__init__.py").write_text("")
    (pkg / "model" / "a.py").write_text("from .b import x\n")
    (pkg / "model" / "b.py").write_text("def f():\n    from .a import y\n")
    known = {"balbot_cli", "balbot_cli.model", "balbot_cli.model.a", "balbot_cli.model.b"}
    a = imports_of("balbot_cli.model.a", pkg / "model" / "a.py", known)
    b = imports_of("balbot_cli.model.b", pkg / "model" / "b.py", known)
    assert a == {"balbot_cli.model.b"} and b == {"balbot_cli.model.a"}


@pytest.mark.parametrize("name", sorted(n for n in modules() if layer_of(n) in CORE))
def test_core_module_is_pure(name):
    path = modules()[name]
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and not node.level:
            names = [node.module or ""]
        for m in names:
            assert m.split(".")[0] not in FORBIDDEN_IN_CORE, f"{name} imports {m}"
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            assert node.func.id not in ("print", "open", "input"), f"{name} calls {node.func.id}()"
        if isinstance(node, ast.Global):
            pytest.fail(f"{name} uses global state ({', '.join(node.names)})")
    for dep in graph()[name]:
        assert layer_of(dep) != "config", f"{name} takes the config ({dep}): pass typed values instead"


PRESENTED = {
    "balbot_cli.gate.check": {"Check", "GateResult", "fmt_value"},
    "balbot_cli.gate.diff": {"Change"},
    "balbot_cli.gate.verdict": {"Verdict", "Robustness"},
    "balbot_cli.gate.robust_summary": {"RobustSummary", "WorstSample", "fall_limit_note"},
}
"""What presentation may take from the gate: the types it shows and their formatters."""


@pytest.mark.parametrize("name", sorted(n for n in modules() if layer_of(n) == "present"))
def test_presentation_never_checks_or_sweeps(name):
    """``present`` shows a verdict: it imports no check, no sweep and no pipeline run."""
    tree = ast.parse(modules()[name].read_text(encoding="utf-8"))
    base = name.split(".")[:-1]
    for node in ast.walk(tree):
        if not isinstance(node, ast.ImportFrom):
            continue
        anchor = base[: len(base) - (node.level - 1)]
        target = ".".join([*anchor, node.module or ""]) if node.level else node.module
        names = {a.name for a in node.names}
        assert not (target or "").startswith(("balbot_cli.pipeline.robust", "balbot_cli.gate.robust_checks")), (
            f"{name} imports the robust sweep or its checks ({target})"
        )
        if target in PRESENTED:
            assert names <= PRESENTED[target], f"{name} takes {sorted(names - PRESENTED[target])} from {target}"
        elif (target or "").startswith("balbot_cli.gate"):
            pytest.fail(f"{name} imports {target}: presentation takes only the types of PRESENTED from the gate")
        if target == "balbot_cli.pipeline":
            assert not names & {"run_pipeline", "summarize"}, f"{name} runs or summarises the pipeline"


def test_no_command_imports_another():
    """A command parses, calls the library, presents and writes: what two commands share lives below
    them (``cli/common.py``, ``cli/output.py``, ``cli/reporting.py``, the library), not in a command."""
    commands = {n for n in modules() if n.startswith("balbot_cli.cli.commands.")}
    bad = [f"{name} imports {dep}" for name in sorted(commands) for dep in sorted(graph()[name] & commands)]
    assert not bad, "commands importing commands:\n" + "\n".join(bad)


def test_state_unpacking_matches_the_named_state():
    """Every fast path that unpacks a whole state vector uses the names of STATE_NAMES."""
    from balbot_cli.model import STATE_ALIASES, STATE_NAMES

    checked = 0
    for name, path in modules().items():
        if layer_of(name) not in CORE:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not (isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Tuple)):
                continue
            targets = [e.id if isinstance(e, ast.Name) else "?" for e in node.targets[0].elts]
            if len(targets) != len(STATE_NAMES) or ("phi1" not in targets and "phi2" not in targets):
                continue
            for i, (got, want) in enumerate(zip(targets, STATE_NAMES, strict=True)):
                assert got == want or got in STATE_ALIASES[want], (
                    f"{name}:{node.lineno}: component {i} unpacked as {got!r}, the state has {want!r} there"
                )
            checked += 1
    assert checked >= 3  # dynamics_core, the closed-loop rhs, the signal logger


def test_constant_tuples_unpack_in_field_order():
    """The fast paths unpack ModelConstants and InnerConstants in the order of their fields."""
    from balbot_cli.controller import InnerConstants
    from balbot_cli.model import ModelConstants

    fields = {len(ModelConstants._fields): ModelConstants._fields, len(InnerConstants._fields): InnerConstants._fields}
    checked = 0
    for name in ("balbot_cli.model.dynamics", "balbot_cli.controller.inner"):
        tree = ast.parse(modules()[name].read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Assign)
                and isinstance(node.targets[0], ast.Tuple)
                and isinstance(node.value, ast.Name)
                and node.value.id == "c"
            ):
                targets = tuple(e.id for e in node.targets[0].elts if isinstance(e, ast.Name))
                assert targets == fields[len(targets)], f"{name}:{node.lineno}: {targets}"
                checked += 1
    assert checked == 2


def test_help_imports_no_heavy_modules():
    code = (
        "import sys\n"
        "from typer.testing import CliRunner\n"
        "from balbot_cli.cli import app\n"
        "r = CliRunner().invoke(app, ['--help'])\n"
        "assert r.exit_code == 0\n"
        "heavy = [m for m in ('numpy', 'scipy', 'matplotlib', 'control') if m in sys.modules]\n"
        "print(','.join(heavy))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "", f"balbot --help imported {out}"


def test_every_command_and_option_has_help():
    import typer.main

    from balbot_cli.cli import app

    group = typer.main.get_command(app)
    assert set(group.commands) >= {"validate", "design", "simulate", "analyze", "check", "report"}
    for name, cmd in group.commands.items():
        assert cmd.help, f"{name} has no help"
        for p in cmd.params:
            if p.param_type_name == "option" and p.name not in ("help",):
                assert p.help, f"{name} {p.opts} has no help"


def test_command_functions_are_importable_at_module_level():
    import importlib

    for name in ("validate", "design", "simulate", "analyze", "report", "check"):
        module = importlib.import_module(f"balbot_cli.cli.commands.{name}")
        assert callable(getattr(module, name)), f"balbot_cli.cli.commands.{name}.{name}"

"""Layering: the import graph between balbot's layers, no cycles, a pure core.

Every import counts, also one inside a function (``from ..x import y`` to keep start-up
fast is still a dependency). The allowed graph is written down once, here and in
``docs/architecture.md``.

And the code's own order by subject: every test file is named for what it tests, and no
docstring or comment of the package, the tests or the benchmarks cites an issue or item
number (the errata's own items excepted).
"""

from __future__ import annotations

import ast
import io
import math
import re
import subprocess
import sys
import tokenize
from functools import lru_cache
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
    "config": {"model", "controller", "design", "reference", "simulation", "robust", "identify", "errors"},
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
        "identify",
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
        "identify",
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
        "identify",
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


@lru_cache(maxsize=1)
def modules() -> dict[str, Path]:
    """Every module of the package by dotted name (read once per session; treat as read-only)."""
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


@lru_cache(maxsize=1)
def graph() -> dict[str, set[str]]:
    """The import graph of the package (parsed once per session: the parametrized tests share it)."""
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


TABLE_MODULES = (
    "balbot_cli.simulation._batch_kernel",
    "balbot_cli.simulation.batch",
    "balbot_cli.simulation.compiled",
    "balbot_cli.simulation._firmware_kernel",
    "balbot_cli.simulation.firmware_batch",
)
"""The modules that pack and unpack the compiled kernels' tables (simulation/tables.py names them)."""
ALLOCATORS = ("empty", "zeros", "ones", "full")


def _int_literal(node: ast.AST) -> int | None:
    """The value of an integer literal (``3``, ``-1``), else None."""
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        inner = _int_literal(node.operand)
        return None if inner is None else -inner
    if isinstance(node, ast.Constant) and isinstance(node.value, int) and not isinstance(node.value, bool):
        return node.value
    return None


def literal_table_positions(source: str) -> list[str]:
    """Where ``source`` indexes by an integer literal (``row[10]``, ``info[0, 1]``, but not an
    array's extent ``a.shape[0]``) or gives a new array a literal extent other than 0 or 1
    rows (``np.empty((n, 11))``): ``line: code`` for each."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Subscript) and not (
            isinstance(node.value, ast.Attribute) and node.value.attr == "shape"
        ):
            index = node.slice
            parts = index.elts if isinstance(index, ast.Tuple) else [index]
            if any(_int_literal(p) is not None for p in parts):
                found.append(f"{node.lineno}: {ast.unparse(node)}")
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr in ALLOCATORS
            and node.args
        ):
            shape = node.args[0]
            extents = shape.elts if isinstance(shape, ast.Tuple) else [shape]
            if any(_int_literal(e) not in (None, 0, 1) for e in extents):
                found.append(f"{node.lineno}: {ast.unparse(node)}")
    return found


def test_literal_table_positions_are_found():
    """The check below finds what it is for (and leaves names and slices alone)."""
    code = (
        "a = row[10]\nb = info[0, I_T]\nc = np.empty((n, 11))\nd = x[-1]\n"
        "e = row[M_X]\nf = np.zeros((0, N))\ng = y[1:]\nh = a.shape[0]\ni = np.zeros((1, N))\n"
    )
    assert [f.split(":")[0] for f in literal_table_positions(code)] == ["1", "2", "3", "4"]


@pytest.mark.parametrize("name", TABLE_MODULES)
def test_kernel_tables_have_no_literal_widths_or_columns(name):
    """The kernel and batch modules size and index their tables by the names of
    simulation/tables.py (from the NamedTuple fields and the column tuples), never by a
    literal width or position: a field added to ModelConstants or InnerConstants, or a
    column to METRIC_COLUMNS, then widens every table that holds it."""
    found = literal_table_positions(modules()[name].read_text(encoding="utf-8"))
    assert not found, f"{name}: literal table widths or columns:\n" + "\n".join(found)


def test_kernel_table_fields_are_the_unpacking_orders():
    """The tables named in simulation/tables.py hold their fields in the order the compiled
    functions unpack them: the sensor table as measure_core unpacks SensorConstants, the outer
    gains in the order of outer_core's parameters."""
    import inspect
    import typing

    from balbot_cli.controller.outer import outer_core
    from balbot_cli.simulation import sensors
    from balbot_cli.simulation.tables import OUTER_FIELDS, SENSOR_FIELDS

    tree = ast.parse(inspect.getsource(sensors.measure_core))
    (unpack,) = [n for n in ast.walk(tree) if isinstance(n, ast.Assign) and ast.unparse(n.value) == "c"]
    assert tuple(ast.unparse(e) for e in unpack.targets[0].elts) == SENSOR_FIELDS
    assert len(typing.get_args(sensors.SensorConstants)) == len(SENSOR_FIELDS)
    params = tuple(inspect.signature(outer_core).parameters)
    start = params.index(OUTER_FIELDS[0])
    assert params[start : start + len(OUTER_FIELDS)] == OUTER_FIELDS


def test_firmware_kernel_tables_are_the_controllers_and_sensors_layouts():
    """The firmware kernel's dropout, excitation and controller-state tables are those of the
    sensors and the sampled controller: a dropout row per measurement field (drop_core's),
    the excitation's constants in the order of its fields, the controller's state as
    STATE_FIELDS with sgn(d_v) where the kernel reads it."""
    import inspect

    from balbot_cli.controller import sampled
    from balbot_cli.simulation.sensors import SensorModel, drop_core, dropout_draws
    from balbot_cli.simulation.tables import (
        CS_SGN,
        EX_LFSR0,
        EXCITATION_FIELDS,
        N_CONTROLLER_STATE,
        N_DROP,
        N_EXCITATION,
    )

    assert dropout_draws(SensorModel(dropout_rate=0.5), 4).shape == (4, N_DROP)
    lost = drop_core(tuple(float(i) for i in range(N_DROP)), [1.0] + [0.0] * (N_DROP - 1))
    assert len(lost) == N_DROP and math.isnan(lost[0]) and lost[1:] == tuple(float(i) for i in range(1, N_DROP))
    values = tuple(range(1, N_EXCITATION + 1))
    assert sampled.Excitation(*values).constants() == tuple(float(v) for v in values)
    assert len(sampled.NO_EXCITATION) == N_EXCITATION and EXCITATION_FIELDS[EX_LFSR0] == "lfsr0"
    assert len(sampled.initial_state(3.0)) == N_CONTROLLER_STATE
    tree = ast.parse(inspect.getsource(sampled.sampled_core))
    (new,) = [n for n in ast.walk(tree) if isinstance(n, ast.Assign) and ast.unparse(n.targets[0]) == "new"]
    names = [ast.unparse(e) for e in new.value.elts]
    assert len(names) == N_CONTROLLER_STATE and names.index("sgn") == CS_SGN


# --------------------------------------------------------------------------- by subject

ROOT = PKG.parent

CITATION = re.compile(r"\b(?P<word>issues?|items?)\s*#?\s*\d+", re.IGNORECASE)
"""An issue or item number: the word issue(s) or item(s), then a number (a ``#`` between allowed)."""

ERRATA_BEFORE = re.compile(r"errata(\.md)?`{0,2}\s*[,(]?\s*$", re.IGNORECASE)
"""What may come right before ``item N``: the errata's own numbering (``docs/errata.md``, item 3)."""

CITING_FOR_NOW: set[str] = set()
"""Files still citing an issue that another change is editing; each must still cite one."""

SUBJECT_NAME = re.compile(r"test_[a-z][a-z0-9]*(_[a-z0-9]+)*\.py")
"""A test file's name: lower-case words after ``test_``."""

NOT_A_SUBJECT = {"issue", "issues", "item", "items", "hardening", "misc", "various", "fixes", "bugs", "todo", "pr"}
"""Words that name where a test came from or a grab-bag, not what it tests."""


def comments_and_docstrings(source: str) -> list[tuple[int, str]]:
    """``(line, text)`` of every comment and every docstring (a bare string statement) of ``source``."""
    out = [
        (tok.start[0], tok.string)
        for tok in tokenize.generate_tokens(io.StringIO(source).readline)
        if tok.type == tokenize.COMMENT
    ]
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str):
            out.append((node.lineno, node.value.value))
    return out


def issue_citations(source: str) -> list[str]:
    """The issue and item numbers the comments and docstrings of ``source`` cite (errata items excepted)."""
    found: list[str] = []
    if not CITATION.search(source):
        return found  # nothing to look for (most files): no need to tokenize
    for line, text in comments_and_docstrings(source):
        for m in CITATION.finditer(text):
            if m["word"].lower().startswith("item") and ERRATA_BEFORE.search(text[max(0, m.start() - 30) : m.start()]):
                continue
            found.append(f"{line}: {m.group(0)!r}")
    return found


def own_sources() -> list[Path]:
    return sorted([*PKG.rglob("*.py"), *(ROOT / "tests").glob("*.py"), *(ROOT / "benchmarks").glob("*.py")])


def test_no_docstring_or_comment_cites_an_issue_number():
    """Docstrings and comments say what is checked or done; where it came from is in git."""
    citing = {}
    for path in own_sources():
        rel = path.relative_to(ROOT).as_posix()
        found = issue_citations(path.read_text(encoding="utf-8"))
        if rel in CITING_FOR_NOW:
            assert found, f"{rel} cites no issue any more: take it out of CITING_FOR_NOW"
        elif found:
            citing[rel] = found
    assert not citing, "issue or item numbers in docstrings or comments:\n" + "\n".join(
        f"{rel}:{line}" for rel, lines in citing.items() for line in lines
    )


def test_the_citation_finder_sees_comments_and_docstrings_only():
    """The finder above is not vacuous: planted citations are found, errata items and strings are not."""
    source = (
        '"""Issue 10, items 4 and 9, played through the commands."""\n'
        "X = 1  # the fix of issue #12\n"
        "def f():\n"
        '    """Eq. (27) as corrected (``docs/errata.md``, item 3)."""\n'
        "    return \"item 2 ('x') is not a number\"  # docs/errata.md (item 7)\n"
        "class C:\n"
        '    """See item 5."""\n'
    )
    assert issue_citations(source) == ["2: 'issue #12'", "1: 'Issue 10'", "1: 'items 4'", "7: 'item 5'"]


def test_every_test_file_is_named_for_its_subject():
    """``test_<subject>.py``: what it tests (end-to-end stories may say ``stories``), never where it came from."""
    bad = [
        p.name
        for p in (ROOT / "tests").glob("test_*.py")
        if not SUBJECT_NAME.fullmatch(p.name)
        or NOT_A_SUBJECT & set(p.stem.split("_")[1:])
        or any(word.isdigit() for word in p.stem.split("_"))
    ]
    assert not bad, f"test files not named for what they test: {sorted(bad)}"
    for planted in ("test_hardening.py", "test_issue_18.py", "test_misc.py", "test_items.py", "test_Config.py"):
        words = set(planted[:-3].split("_")[1:])
        assert not SUBJECT_NAME.fullmatch(planted) or words & NOT_A_SUBJECT or any(w.isdigit() for w in words)

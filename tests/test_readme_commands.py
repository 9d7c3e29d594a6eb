"""The README's command table and the commands' ``--help`` agree: every command has a row, every option a row
names is one the command takes, and every option of a command is in its row.

(``--config``, ``--help`` and the short forms are common to every command and not repeated in the rows.)
"""

from __future__ import annotations

import re
from pathlib import Path

import typer.main

from balbot_cli.cli import app

ROOT = Path(__file__).resolve().parents[1]
COMMON = {"--config", "--help"}


def _rows() -> dict[str, str]:
    """``balbot NAME`` (or ``balbot GROUP NAME``) -> the usage cell of its README row."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    table = readme[readme.index("## Commands") : readme.index("## The config file")]
    out = {}
    for line in table.splitlines():
        m = re.match(r"\| `(balbot [a-z]+(?: [a-z]+)?)((?: [^`]*)?)` \|", line)
        if m:
            words = m.group(1).split()
            name = " ".join(w for w in words[1:] if not w.isupper())
            out[name] = m.group(2)
    return out


def _commands() -> dict[str, typer.main.click.Command]:
    group = typer.main.get_command(app)
    out = {}
    for name, cmd in group.commands.items():  # type: ignore[attr-defined]
        subs = getattr(cmd, "commands", None)
        if subs:
            out.update({f"{name} {sub}": c for sub, c in subs.items()})
        else:
            out[name] = cmd
    return out


def _options(cmd) -> set[str]:
    opts = [o for p in cmd.params for o in (*getattr(p, "opts", ()), *getattr(p, "secondary_opts", ()))]
    return {o for o in opts if o.startswith("--")}


def _either(cmd) -> set[str]:
    """The options of a flag pair (``--region/--no-region``): a row names one of the two."""
    return {o for p in cmd.params if getattr(p, "secondary_opts", ()) for o in (*p.opts, *p.secondary_opts)}


def test_every_command_has_a_row_and_every_row_a_command():
    assert set(_rows()) == set(_commands())


def test_the_options_of_a_row_are_the_options_of_its_command():
    rows, commands = _rows(), _commands()
    for name, cmd in commands.items():
        usage = rows[name]
        named = set(re.findall(r"--[a-z][a-z-]*", usage))
        took = _options(cmd)
        assert named <= took, (name, named - took)
        pairs = _either(cmd)
        missing = took - COMMON - named - (pairs if named & pairs else set())
        assert not missing, (name, missing)


def test_every_example_file_the_docs_and_examples_name_exists():
    """A path ``examples/...`` named in the README, docs/, CHANGELOG.md or an example's own
    comments is a file or folder of the repository (one named a ``large.toml`` that never existed)."""
    texts = [ROOT / "README.md", ROOT / "CHANGELOG.md", *(ROOT / "docs").glob("*.md"), *(ROOT / "examples").rglob("*")]
    missing = set()
    for path in texts:
        if path.is_file() and path.suffix in {".md", ".toml", ".c", ".ino", ".yml", ".yaml"}:
            for name in re.findall(r"examples/[A-Za-z0-9_./-]*[A-Za-z0-9_/-]", path.read_text(encoding="utf-8")):
                if not (ROOT / name).exists():
                    missing.add(f"{path.relative_to(ROOT)}: {name}")
    assert not missing, sorted(missing)

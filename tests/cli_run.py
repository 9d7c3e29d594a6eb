"""Running balbot's commands in a test: the example config, a config file, the one-line error.

Used by the tests that play a bad input through the commands (a refused pole placement, a
value outside its range, a waypoint path no robot can follow, a missing table): each
expects exit 2 and one line on stderr naming the file, the key and the value.
"""

from __future__ import annotations

import re
from pathlib import Path

from click.testing import Result
from typer.testing import CliRunner

from balbot_cli.cli import app

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = (ROOT / "examples" / "robot.toml").read_text(encoding="utf-8")
"""The example config's text (``examples/robot.toml``)."""
POLES = "poles = [-4.0, -6.0, -8.0]"
"""The example's inner-loop poles line, for edits that replace it."""
runner = CliRunner()


def write(tmp_path: Path, text: str, name: str = "balbot.toml") -> Path:
    """Write ``text`` to ``tmp_path / name`` and return the path."""
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def run(*args: str) -> Result:
    """``balbot *args`` in this process."""
    return runner.invoke(app, list(args))


def not_warnings(stderr: str) -> list[str]:
    """The lines of ``stderr`` but the ``balbot: warning:`` ones (an implausible robot gets
    plausibility warnings beside its error)."""
    return [ln for ln in stderr.splitlines() if not ln.startswith("balbot: warning: ")]


def one_line_error(r: Result, *patterns: str) -> str:
    """Assert exit 2 and one ``balbot: error:`` line on stderr (warnings aside) matching every regex; return it."""
    assert r.exit_code == 2, (r.exit_code, r.output)
    lines = not_warnings(r.stderr)
    assert len(lines) == 1 and lines[0].startswith("balbot: error: "), r.stderr
    for p in patterns:
        assert re.search(p, lines[0]), (p, lines[0])
    return lines[0]


def set_robot(text: str, **values: float) -> str:
    """``text`` with the first ``key = ...`` line of each key set to its value."""
    for key, v in values.items():
        text, n = re.subn(rf"^{key} = [^#\n]*", f"{key} = {v!r} ", text, count=1, flags=re.M)
        assert n == 1, key
    return text

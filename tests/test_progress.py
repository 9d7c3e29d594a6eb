"""Progress of the long commands: a bar on a terminal, silence otherwise, to the end of a run.

``simulate``, ``check`` and ``report`` draw a progress bar on stderr only when stderr is a
terminal (stdout is the same bytes either way); the simulation reports its progress from
near 0 to 1, in order, on the scipy engine and once, at the end, on the compiled one.
"""

from __future__ import annotations

import pytest
from cli_run import EXAMPLE, run, write


@pytest.mark.slow
@pytest.mark.parametrize("command", ["simulate", "check", "report"])
def test_progress_is_shown_on_a_terminal_and_silent_otherwise(tmp_path, monkeypatch, command):
    from balbot_cli.cli import common

    text = EXAMPLE.replace("duration = 20.0", "duration = 2.0")
    cfg = write(tmp_path, text)
    args = [command, "--config", str(cfg)]
    args += {"simulate": ["line"], "check": [], "report": ["--out", str(tmp_path / "r.html")]}[command]
    quiet = run(*args)
    assert quiet.exit_code in (0, 1), quiet.output  # short runs fail check's settling limits: exit 1
    assert quiet.stderr == ""  # CliRunner's stderr is not a terminal: no progress
    monkeypatch.setattr(common, "is_tty", lambda: True)
    loud = run(*args)
    assert loud.exit_code == quiet.exit_code, loud.output
    assert loud.stdout == quiet.stdout  # progress goes to stderr only
    # rich redraws ten times a second: some stage of the run is on the bar, with its percentage
    assert f"{command}: " in loud.stderr and "%" in loud.stderr, loud.stderr


def test_simulation_reports_its_progress_to_the_end():
    from balbot_cli.config import load_config as load
    from balbot_cli.pipeline import simulate_scenario

    cfg = load(None)
    seen: list[float] = []
    simulate_scenario(cfg, "line", progress=seen.append, engine="scipy")
    assert len(seen) >= 50 and seen == sorted(seen) and seen[0] < 0.05 and seen[-1] >= 0.99
    seen.clear()
    simulate_scenario(cfg, "line", progress=seen.append, engine="compiled")  # milliseconds: done at once
    assert seen == [1.0]

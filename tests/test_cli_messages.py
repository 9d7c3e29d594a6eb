"""What a user sees when something goes wrong: one line, the documented exit code, no library noise."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import typer

from balbot_cli.cli.common import guarded
from balbot_cli.errors import EXIT_NUMERICAL, EXIT_USAGE, ConfigError, NumericalError, SimulationError


def test_a_library_warning_never_reaches_the_terminal(capsys):
    def noisy() -> int:
        warnings.warn("invalid value encountered in dot", RuntimeWarning, stacklevel=1)
        with np.errstate(invalid="warn"):
            np.log(np.array([-1.0]))
        return 0

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # as pytest's own filter: a warning that escaped would raise here
        assert guarded(noisy) == 0
    out = capsys.readouterr()
    assert out.out == "" and out.err == ""


@pytest.mark.parametrize(
    ("exc", "code"),
    [
        (ConfigError("robot.m0 = -1: must be in [0.01, 1000] kg"), EXIT_USAGE),
        (NumericalError("design: the Riccati solver did not converge"), EXIT_NUMERICAL),
        (SimulationError("circle: solver failed at t = 3.2 s: step size too small"), EXIT_NUMERICAL),
    ],
)
def test_every_balbot_error_is_one_line_with_its_exit_code(capsys, exc, code):
    def failing() -> int:
        raise exc

    with pytest.raises(typer.Exit) as info:
        guarded(failing)
    assert info.value.exit_code == code
    err = capsys.readouterr().err.splitlines()
    assert err == [f"balbot: error: {exc}"]


def _help_texts(command) -> list[str]:
    texts = [command.help or ""]
    texts += [getattr(p, "help", None) or "" for p in command.params]
    return texts


def test_every_help_text_keeps_its_square_brackets():
    """Words in square brackets ("[uncertainty] samples", "balbot[distributed]") are text, not markup."""
    import re

    import typer.main
    from typer.testing import CliRunner

    from balbot_cli.cli import app

    group = typer.main.get_command(app)
    runner = CliRunner()
    names = list(group.commands)  # type: ignore[attr-defined]
    assert {"validate", "design", "analyze", "simulate", "report", "check", "robust", "tune"} <= set(names)
    checked = 0
    for name in names:
        cmd = group.commands[name]  # type: ignore[attr-defined]
        subs = list(getattr(cmd, "commands", {}).items()) or [(None, cmd)]
        for sub, c in subs:
            args = [name, sub, "--help"] if sub else [name, "--help"]
            out = " ".join(runner.invoke(app, args, terminal_width=200).output.split())
            for text in _help_texts(c):
                for bracket in re.findall(r"\S*\[[^\]\s][^\]]*\]\S*", text):
                    assert " ".join(bracket.split()) in out, (args, bracket)
                    checked += 1
    assert checked >= 5  # the help texts do use brackets: the test looks at something


def test_help_shows_no_markup_escapes_and_lists_every_command_in_a_whole_line():
    """Plain-text help: no ``\\[`` escape left from rich markup in any command's help, and the
    command list gives each command a whole line of its own (click would cut a help text at its
    first full stop, "by eq.", or at a fixed width with "...")."""
    import typer.main
    from typer.testing import CliRunner

    from balbot_cli.cli import app
    from balbot_cli.cli.app import SHORT_HELP

    runner = CliRunner()
    group = typer.main.get_command(app)
    names = list(group.commands)  # type: ignore[attr-defined]
    assert set(names) == set(SHORT_HELP)
    top = runner.invoke(app, ["--help"], terminal_width=200).output
    for name in names:
        line = next(ln for ln in top.splitlines() if ln.strip().startswith(name + " "))
        assert line.split(None, 1)[1] == SHORT_HELP[name], line
        assert not line.endswith("...") and not line.endswith("eq."), line
        cmd = group.commands[name]  # type: ignore[attr-defined]
        subs = list(getattr(cmd, "commands", {})) or [None]
        for sub in subs:
            args = [name, sub, "--help"] if sub else [name, "--help"]
            out = runner.invoke(app, args, terminal_width=200).output
            assert "\\[" not in out, (args, out)
            if sub:
                listing = runner.invoke(app, [name, "--help"], terminal_width=200).output.split("Commands:")[1]
                assert "..." not in listing, listing


@pytest.mark.parametrize(
    ("argv", "line"),
    [
        (["analyze", "--lqr"], "balbot: error: balbot analyze: No such option: --lqr (see balbot analyze -h)"),
        (
            ["robust", "--samples", "-3"],
            "balbot: error: balbot robust: Invalid value for '--samples' / '-n': ",
        ),
        (["nosuch"], "balbot: error: balbot: No such command 'nosuch'. (see balbot -h)"),
        (["export", "c"], "balbot: error: balbot export c: Missing option '--out'"),
    ],
)
def test_a_usage_error_of_the_console_script_is_one_line_exit_2(monkeypatch, capsys, argv, line):
    """click's own usage errors (unknown option or command, bad or missing value) are one
    line on stderr with exit 2, as every other error of balbot, not click's usage block."""
    from balbot_cli.cli import main

    monkeypatch.setattr("sys.argv", ["balbot", *argv])
    with pytest.raises(SystemExit) as info:
        main()
    assert info.value.code == EXIT_USAGE
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(line), err


def test_the_console_script_keeps_exit_codes_and_the_help_of_a_bare_group(monkeypatch, capsys):
    """``balbot`` alone shows the help (exit 2, as click does); ``--version`` exits 0."""
    from balbot_cli.cli import main

    monkeypatch.setattr("sys.argv", ["balbot"])
    with pytest.raises(SystemExit) as info:
        main()
    assert info.value.code == EXIT_USAGE and "Commands:" in capsys.readouterr().err
    monkeypatch.setattr("sys.argv", ["balbot", "--version"])
    with pytest.raises(SystemExit) as info:
        main()
    assert info.value.code == 0 and capsys.readouterr().out.startswith("balbot ")

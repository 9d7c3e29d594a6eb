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

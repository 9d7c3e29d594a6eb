"""One exception hierarchy for every user-facing error of balbot.

The core raises these; only the CLI turns them into a one-line message and an exit
code (see :data:`EXIT_USAGE` and friends).
"""

from __future__ import annotations

EXIT_OK = 0
"""Everything held."""
EXIT_FAILURE = 1
"""A requirement failed, or the robot fell over in simulation."""
EXIT_USAGE = 2
"""A usage or configuration error: nothing was computed or written."""
EXIT_NUMERICAL = 3
"""A numerical failure: a solver failed or did not converge."""


class BalbotError(Exception):
    """Base class of all errors balbot reports to a user."""

    exit_code: int = EXIT_USAGE


class ConfigError(BalbotError, ValueError):
    """A configuration file or option is malformed or physically invalid."""


class DesignError(BalbotError, ValueError):
    """A controller design request cannot be met (bad poles, singular robot)."""


class SimulationError(BalbotError, RuntimeError):
    """A simulation could not be carried out."""

    exit_code = EXIT_FAILURE


class NumericalError(BalbotError, RuntimeError):
    """A solver failed or did not converge (exit code 3)."""

    exit_code = EXIT_NUMERICAL

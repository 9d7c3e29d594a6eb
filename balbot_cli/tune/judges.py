"""How ``balbot tune`` judges a candidate beyond its nominal run: the robust requirements and ``--robust``'s count.

Both call the gate (:mod:`balbot_cli.gate.verdict`) with the candidate's config; both are
picklable, so a Dask worker runs them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import Config
from ..errors import ConfigError
from ..gate.check import Check
from ..gate.robust_checks import sample_verdicts
from ..gate.verdict import robust_checks, robustness
from ..pipeline import robust as sweeps

__all__ = ["RobustCount", "RobustRequirements"]


@dataclass(frozen=True)
class RobustCount:
    """``balbot tune --robust``'s judge: how many ``[uncertainty]`` samples meet every requirement.

    The sweep of ``balbot robust`` (:func:`~balbot_cli.pipeline.robust.run_robust`, no
    region of attraction) with the gains of the config it is called with, judged by
    :func:`~balbot_cli.gate.robust_checks.sample_verdicts` (a sample failing a solver run
    fails).

    Attributes
    ----------
    samples : int or None
        Samples per candidate (``None``: ``[uncertainty] samples``).
    """

    samples: int | None = None

    def size(self, config: Config) -> int:
        """Samples each candidate is judged on."""
        if self.samples is not None:
            return int(self.samples)
        if config.uncertainty is None:
            raise ConfigError(f"{config.source}: no [uncertainty] table: nothing varies (see balbot robust --help)")
        return int(config.uncertainty.samples)

    def __call__(self, config: Config) -> int:
        """Samples meeting every requirement with the gains of ``config``."""
        run = sweeps.run_robust(config, samples=self.samples, region=False)
        return int(np.count_nonzero(sample_verdicts(run).passed))


@dataclass(frozen=True)
class RobustRequirements:
    """``balbot tune``'s judge of ``min_robust_fraction`` and ``min_recoverable_tilt_deg``.

    The gate's :func:`~balbot_cli.gate.verdict.robustness` and its checks on a candidate's
    config, so a candidate passes here exactly when ``balbot check``'s robust checks pass
    with its gains. The ``[uncertainty]`` sweep is run without the region map (the largest
    tilt from rest, which the requirement reads, is found alone: the same figure). When
    ``--robust``'s :class:`RobustCount` sweeps the same samples, that sweep is run once and
    serves both: the returned count is its samples meeting every requirement.
    """

    def __call__(self, config: Config, count: Any = None) -> tuple[int | None, tuple[Check, ...]]:
        """The robust checks of ``config`` and, when the sweep is ``count``'s, its passing samples (else ``None``)."""
        run = None
        if config.requirements.get("min_robust_fraction") is not None and config.uncertainty is not None:
            run = sweeps.run_robust(config, region=False)
        evidence = robustness(config, run=run)
        checks = robust_checks(config.requirements, evidence)
        if run is None or evidence is None or evidence.summary is None:
            return None, checks
        if not isinstance(count, RobustCount) or count.size(config) != run.samples:
            return None, checks
        return evidence.summary.passed, checks

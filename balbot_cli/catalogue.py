"""The requirement catalogue: every ``[requirements]`` key, once.

Each :class:`Requirement` says what the key is: its kind (``min_*``: the value must be at
least the limit, a larger limit is stricter; ``max_*``: at most, a smaller limit is
stricter), its scope (what it judges: a loop, a scenario, the design, the robustness of
a design over its uncertain robots, or the identified model), its unit and description,
the values a config may give it, the documented default applied without a
``[requirements]`` table, and the figures of merit (:mod:`balbot_cli.figures`) it limits.

The config parser, the flat limits of the gate, the checks, the summary, ``balbot tune``,
``balbot robust`` and the report read this table and keep no list of their own. Adding a
requirement is one entry here plus its computation: a requirement on a figure a loop or
a scenario already reports needs nothing else (the checks read the figure by its key).

Order matters where it is seen: the config is read, the flat limits are written and the
README lists the keys in this order; the checks of the loops and scenarios come in the
order of the figures they limit (:data:`~balbot_cli.figures.LOOP_FIGURES`,
:data:`~balbot_cli.figures.SCENARIO_FIGURES`).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Literal

__all__ = [
    "REGRESSION_TABLE",
    "REQUIREMENTS",
    "REQUIREMENTS_TABLE",
    "Allowed",
    "Kind",
    "Requirement",
    "Scope",
    "keys",
    "limiting",
    "requirement",
    "requirements",
]

Kind = Literal["min", "max"]
"""``min``: the value must be >= the limit; ``max``: <= the limit."""

Scope = Literal["loop", "scenario", "design", "robust", "model"]
"""What a requirement judges.

* ``loop``: every analysed loop (tilt and yaw, and the sampled ones), by its margins;
* ``scenario``: every scenario run (``[requirements]`` gives the default, a scenario's
  own ``requirements`` table overrides it);
* ``design``: the gains and poles of the design;
* ``robust``: the design over the ``[uncertainty]`` robots or from tilted starts;
* ``model``: the config's robot against the robot's own telemetry (``[model_validation]``
  logs replayed on ``[robot]``: how well it explains them).
"""

REQUIREMENTS_TABLE = "requirements"
"""The TOML table of the limits."""
REGRESSION_TABLE = "requirements.regression"
"""The TOML table of the limits on the change against a baseline."""


@dataclass(frozen=True, kw_only=True)
class Allowed:
    """The values a config may give a limit: an interval, each end open or closed.

    ``None`` for an end means unbounded on that side.
    """

    low: float | None = None
    high: float | None = None
    low_open: bool = True
    high_open: bool = True

    def __contains__(self, value: float) -> bool:
        if self.low is not None and (value <= self.low if self.low_open else value < self.low):
            return False
        return not (self.high is not None and (value >= self.high if self.high_open else value > self.high))

    @property
    def bounded(self) -> bool:
        """Whether any value is refused (else every finite number is accepted)."""
        return self.low is not None or self.high is not None

    def text(self) -> str:
        """``"> 0"``, ``">= 0"``, ``"in (0, 180)"``, ``"in (0, 1]"`` or ``"any number"``."""
        if self.low is not None and self.high is not None:
            left, right = "(" if self.low_open else "[", ")" if self.high_open else "]"
            return f"in {left}{self.low:g}, {self.high:g}{right}"
        if self.low is not None:
            return f"{'>' if self.low_open else '>='} {self.low:g}"
        if self.high is not None:
            return f"{'<' if self.high_open else '<='} {self.high:g}"
        return "any number"


POSITIVE = Allowed(low=0.0)
NON_NEGATIVE = Allowed(low=0.0, low_open=False)
ANY = Allowed()


@dataclass(frozen=True, kw_only=True)
class Requirement:
    """One key of ``[requirements]`` (or ``[requirements.regression]``).

    Attributes
    ----------
    key : str
        The TOML key (``min_phase_margin_deg``); its prefix is its kind.
    scope : Scope
        What it judges (see :data:`Scope`).
    unit : str
        Unit of the limit and of the value compared with it.
    description : str
        What it limits, for a reader (config errors name it).
    allowed : Allowed
        The limits a config may set.
    figures : tuple of (str, str or None)
        The figures of merit it limits (their keys in the loop or scenario summary) and
        which part of a shared requirement each is (``upper``/``lower``, ``|S|``/``|T|``).
        Empty for a requirement computed on its own (design, robust).
    regression : bool
        A limit on the change of its figures against a baseline (``[requirements.regression]``).
    default : float or None
        The limit applied when the config has no ``[requirements]`` table.
    per_sample : bool
        Judged on each ``[uncertainty]`` sample too (``balbot robust``): False for what a
        sample cannot change or the sweep does not compute (the robust requirements
        themselves, the nominal design's time-scale separation). Regression limits are
        never (a sample has no baseline).
    """

    key: str
    scope: Scope
    unit: str
    description: str
    allowed: Allowed = POSITIVE
    figures: tuple[tuple[str, str | None], ...] = ()
    regression: bool = False
    default: float | None = None
    per_sample: bool = True

    @property
    def kind(self) -> Kind:
        """``min`` or ``max``, from the key's prefix."""
        return "min" if self.key.startswith("min_") else "max"

    @property
    def direction(self) -> str:
        """Which limit is stricter: ``higher`` for a minimum, ``lower`` for a maximum."""
        return "higher" if self.kind == "min" else "lower"

    @property
    def table(self) -> str:
        """The TOML table that holds the key."""
        return REGRESSION_TABLE if self.regression else REQUIREMENTS_TABLE

    def stricter(self, a: float, b: float) -> bool:
        """Whether limit ``a`` is strictly stricter than ``b``."""
        return a > b if self.kind == "min" else a < b

    def name(self, part: str | None) -> str:
        """The check's name: the key, with the part of a shared requirement in brackets."""
        return self.key if part is None else f"{self.key} ({part})"


_LOOP_DEG = (("phase_margin_deg", None),)
_GAIN = (("gain_margin_db", "upper"), ("gain_margin_lower_db", "lower"))

REQUIREMENTS: tuple[Requirement, ...] = (
    Requirement(
        key="min_phase_margin_deg",
        scope="loop",
        unit="deg",
        description="phase margin, degrees",
        allowed=Allowed(low=0.0, high=180.0),
        figures=_LOOP_DEG,
        default=35.0,
    ),
    Requirement(
        key="min_gain_margin_db",
        scope="loop",
        unit="dB",
        description="upper and lower gain margin, dB",
        figures=_GAIN,
        default=6.0,
    ),
    Requirement(
        key="min_disk_margin",
        scope="loop",
        unit="",
        description="symmetric disk margin",
        allowed=Allowed(low=0.0, high=2.0),
        figures=(("disk_margin", None),),
    ),
    Requirement(
        key="min_delay_margin_s",
        scope="loop",
        unit="s",
        description="delay margin, s",
        figures=(("delay_margin_s", None),),
        default=0.02,
    ),
    Requirement(
        key="max_pole_real",
        scope="design",
        unit="1/s",
        description="largest real part of any closed-loop pole, 1/s",
        allowed=ANY,
    ),
    Requirement(
        key="max_sensitivity_db",
        scope="loop",
        unit="dB",
        description="peak |S| and |T|, dB",
        figures=(("peak_sensitivity_db", "|S|"), ("peak_complementary_db", "|T|")),
        default=6.0,
    ),
    Requirement(
        key="min_time_scale_separation",
        scope="design",
        unit="x",
        description="slowest inner / outer decay rate (design), dimensionless",
        default=3.0,
        per_sample=False,
    ),
    Requirement(
        key="min_robust_fraction",
        scope="robust",
        unit="",
        description="fraction of the [uncertainty] samples meeting every requirement (balbot robust)",
        allowed=Allowed(low=0.0, high=1.0, high_open=False),
        per_sample=False,
    ),
    Requirement(
        key="min_recoverable_tilt_deg",
        scope="robust",
        unit="deg",
        description="largest initial tilt recovered from rest, degrees ([robust.region])",
        allowed=Allowed(low=0.0, high=90.0),
        per_sample=False,
    ),
    Requirement(
        key="max_tilt_deg",
        scope="scenario",
        unit="deg",
        description="max |alpha| in every scenario, degrees",
        figures=(("max_tilt_deg", None),),
    ),
    Requirement(
        key="max_final_error",
        scope="scenario",
        unit="m",
        description="final tracking error d, m",
        figures=(("final_error", None),),
    ),
    Requirement(
        key="max_settling_time",
        scope="scenario",
        unit="s",
        description="time to stay within 5 cm, s",
        figures=(("settling_time", None),),
    ),
    Requirement(
        key="max_torque",
        scope="scenario",
        unit="N m",
        description="peak |tau| per wheel requested by the control law (before saturation), N m",
        figures=(("peak_torque_requested", None),),
    ),
    Requirement(
        key="max_saturated_time",
        scope="scenario",
        unit="s",
        description="time with a torque at its limit, s (0: never saturate)",
        allowed=NON_NEGATIVE,
        figures=(("saturated_time", None),),
    ),
    Requirement(
        key="min_model_fit",
        scope="model",
        unit="%",
        description="lowest overall fit of the [model_validation] logs replayed on [robot], percent",
        allowed=Allowed(low=0.0, high=100.0, high_open=False),
        per_sample=False,
    ),
    Requirement(
        key="max_phase_margin_loss_deg",
        scope="loop",
        unit="deg",
        description="allowed PM loss, degrees",
        figures=_LOOP_DEG,
        regression=True,
    ),
    Requirement(
        key="max_gain_margin_loss_db",
        scope="loop",
        unit="dB",
        description="allowed GM loss, dB",
        figures=_GAIN,
        regression=True,
    ),
    Requirement(
        key="max_tilt_increase_deg",
        scope="scenario",
        unit="deg",
        description="allowed tilt increase, degrees",
        figures=(("max_tilt_deg", None),),
        regression=True,
    ),
    Requirement(
        key="max_final_error_increase",
        scope="scenario",
        unit="m",
        description="allowed error increase, m",
        figures=(("final_error", None),),
        regression=True,
    ),
)
"""Every requirement, in the order the config is read and the limits are listed."""

_BY_KEY = {r.key: r for r in REQUIREMENTS}


def requirement(key: str) -> Requirement:
    """The requirement called ``key`` (KeyError for an unknown key)."""
    return _BY_KEY[key]


def requirements(*, scope: Scope | None = None, regression: bool | None = False) -> tuple[Requirement, ...]:
    """The requirements of one scope (any with ``None``), in catalogue order.

    ``regression=False`` (the default) gives those of ``[requirements]``, ``True`` those
    of ``[requirements.regression]``, ``None`` both.
    """
    return tuple(
        r
        for r in REQUIREMENTS
        if (scope is None or r.scope == scope) and (regression is None or r.regression == regression)
    )


def keys(*, scope: Scope | None = None, regression: bool | None = False) -> tuple[str, ...]:
    """The keys of :func:`requirements`."""
    return tuple(r.key for r in requirements(scope=scope, regression=regression))


def limiting(figure: str, *, scope: Scope, regression: bool = False) -> Iterator[tuple[Requirement, str | None]]:
    """The requirements of ``scope`` that limit the figure ``figure``, each with its part."""
    for r in requirements(scope=scope, regression=regression):
        for key, part in r.figures:
            if key == figure:
                yield r, part


def _check_catalogue() -> None:
    """The rules every entry keeps (a broken entry fails at import, not in a user's CI)."""
    seen: set[str] = set()
    for r in REQUIREMENTS:
        if r.key in seen:
            raise ValueError(f"requirement {r.key}: listed twice")
        seen.add(r.key)
        if not r.key.startswith(("min_", "max_")):
            raise ValueError(f"requirement {r.key}: its name must say min_ or max_")
        if r.regression and r.scope not in ("loop", "scenario"):
            raise ValueError(f"requirement {r.key}: a regression limit compares loop or scenario figures")
        if r.scope == "robust" and r.per_sample:
            raise ValueError(f"requirement {r.key}: a robust requirement is judged on the sweep, not per sample")
        if r.scope == "model" and r.per_sample:
            raise ValueError(f"requirement {r.key}: a model requirement judges the config's robot, not a sample")
        if r.default is not None and not (math.isfinite(r.default) and r.default in r.allowed):
            raise ValueError(f"requirement {r.key}: default {r.default} outside {r.allowed.text()}")


_check_catalogue()

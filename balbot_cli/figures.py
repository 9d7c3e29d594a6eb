"""One schema for the figures of merit: what each is called, its unit, its JSON key, and
which way it gets worse.

The requirement checks, the baseline diff, ``balbot analyze``'s table, the JSON summary
and the report all read these tables instead of keeping lists of their own; which
requirement limits a figure is written in the requirement catalogue
(:mod:`balbot_cli.catalogue`), by the figure's key.

Sign conventions (the same in every output):

* The lower gain margin is a gain *reduction*: it is reported in dB as a negative number
  (``-7.05 dB``: the loop gain may fall by 7.05 dB, to 0.44 of its value, before the
  loop goes unstable). ``min_gain_margin_db`` limits its size, ``|GM_lower| >= limit``,
  and it gets worse as it moves towards 0 dB.
* A margin that does not exist because the loop tolerates any change (``None`` in data,
  ``inf`` on screen) is the best possible value of a margin.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

__all__ = [
    "LOOP_FIGURES",
    "MODEL_FIGURES",
    "SCENARIO_FIGURES",
    "Figure",
    "Worse",
    "figure",
    "scenario_figure",
]

Worse = Literal["lower", "higher", "toward_zero", "none"]
"""Which change makes a figure worse: a smaller value, a larger one, a smaller magnitude
(the lower gain margin, a negative number), or none (informational)."""


@dataclass(frozen=True, kw_only=True)
class Figure:
    """One figure of merit.

    Attributes
    ----------
    key : str
        Its key in the JSON summary (and the attribute of ``Margins`` or ``Metrics``).
    label : str
        Its name for a reader.
    unit : str
        Unit of the value as stored (SI, degrees for ``*_deg``, dB for ``*_db``).
    worse : Worse
        Which change makes it worse.
    display_key : str or None
        Key of the displayed quantity when it is shown in another unit (e.g. the delay
        margin in ms); default ``key``.
    display_unit : str or None
        Unit it is shown in; default ``unit``.
    display_scale : float
        Factor from ``unit`` to ``display_unit``.
    parent : str or None
        The figure this one qualifies (a crossover frequency of a margin).
    none_text : str
        How a missing value reads (``inf`` margin, ``never`` settled, ...).
    """

    key: str
    label: str
    unit: str
    worse: Worse
    display_key: str | None = None
    display_unit: str | None = None
    display_scale: float = 1.0
    parent: str | None = None
    none_text: str = "inf"

    @property
    def shown_key(self) -> str:
        """Key of the quantity as shown."""
        return self.display_key or self.key

    @property
    def shown_unit(self) -> str:
        """Unit of the quantity as shown."""
        return self.unit if self.display_unit is None else self.display_unit

    def shown(self, value: float | None) -> float | None:
        """The value in the display unit."""
        return None if value is None else value * self.display_scale

    def magnitude(self, value: float | None) -> float | None:
        """The value a requirement compares: its size for ``toward_zero`` figures."""
        if value is None or self.worse != "toward_zero":
            return value
        return abs(value)

    def change(self, old: float | None, new: float | None, tolerance: float = 0.0) -> str:
        """``better``, ``worse`` or ``unchanged`` for a move from ``old`` to ``new``.

        ``None`` is the best value of a margin (infinite, ``none_text == "inf"``) and the
        worst of a figure whose absence means failure (never settled, a diverged fit).
        Changes of at most ``tolerance`` (in ``unit``) are ``unchanged``.
        """
        if self.worse == "none":
            return "unchanged" if old == new else "changed"
        if old is None or new is None:
            if old is None and new is None:
                return "unchanged"
            none_is_best = self.none_text == "inf"  # a margin; a metric that never settled, a diverged fit: worst
            return ("worse" if none_is_best else "better") if old is None else ("better" if none_is_best else "worse")
        a, b = float(old), float(new)
        if self.worse == "toward_zero":
            a, b = abs(a), abs(b)
        if abs(b - a) <= tolerance:
            return "unchanged"
        grew = b > a
        if self.worse == "higher":
            return "worse" if grew else "better"
        return "better" if grew else "worse"  # lower / toward_zero: smaller is worse


LOOP_FIGURES: tuple[Figure, ...] = (
    Figure(
        key="gain_margin_db",
        label="gain margin, upper",
        unit="dB",
        worse="lower",
    ),
    Figure(
        key="phase_crossover_rad_s", label="at phase crossover", unit="rad/s", worse="none", parent="gain_margin_db"
    ),
    Figure(
        key="gain_margin_lower_db",
        label="gain margin, lower",
        unit="dB",
        worse="toward_zero",
    ),
    Figure(
        key="phase_crossover_lower_rad_s",
        label="at phase crossover",
        unit="rad/s",
        worse="none",
        parent="gain_margin_lower_db",
    ),
    Figure(
        key="phase_margin_deg",
        label="phase margin",
        unit="deg",
        worse="lower",
    ),
    Figure(
        key="gain_crossover_rad_s", label="at gain crossover", unit="rad/s", worse="none", parent="phase_margin_deg"
    ),
    Figure(
        key="delay_margin_s",
        label="delay margin",
        unit="s",
        worse="lower",
        display_key="delay_margin_ms",
        display_unit="ms",
        display_scale=1e3,
    ),
    Figure(key="disk_margin", label="disk margin \u03b1 (skew 0)", unit="", worse="lower"),
    Figure(key="disk_gain_margin_db", label="disk gain margin", unit="\u00b1dB", worse="lower", parent="disk_margin"),
    Figure(
        key="disk_phase_margin_deg", label="disk phase margin", unit="\u00b1deg", worse="lower", parent="disk_margin"
    ),
    Figure(
        key="peak_sensitivity_db",
        label="peak |S|",
        unit="dB",
        worse="higher",
    ),
    Figure(
        key="peak_complementary_db",
        label="peak |T|",
        unit="dB",
        worse="higher",
    ),
)
"""Every figure of a loop, in the order the tables show them (margins of
:class:`balbot_cli.analysis.Margins`)."""


SCENARIO_FIGURES: tuple[Figure, ...] = (
    Figure(
        key="max_tilt_deg",
        label="max |\u03b1|",
        unit="deg",
        worse="higher",
    ),
    Figure(key="rms_error", label="RMS tracking error d", unit="m", worse="higher"),
    Figure(
        key="final_error",
        label="final tracking error d",
        unit="m",
        worse="higher",
    ),
    Figure(
        key="settling_time",
        label="settling time (d stays below 5 cm)",
        unit="s",
        worse="higher",
        none_text="never",
    ),
    Figure(
        key="peak_torque_requested",
        label="peak |\u03c4| asked for by the controller, per wheel",
        unit="N m",
        worse="higher",
    ),
    Figure(key="peak_torque", label="peak |\u03c4| applied per wheel", unit="N m", worse="higher"),
    Figure(key="min_v", label="minimum path velocity v", unit="m/s", worse="none"),
    Figure(
        key="saturated_time",
        label="time at the torque limit",
        unit="s",
        worse="higher",
    ),
    Figure(key="switches", label="sgn(d_v) switches", unit="", worse="none"),
)
"""Every figure of a scenario run (:class:`balbot_cli.simulation.Metrics`), in table order."""


MODEL_FIGURES: tuple[Figure, ...] = (
    Figure(key="fit", label="fit of the log replayed on the robot", unit="%", worse="lower", none_text="diverged"),
)
"""The figures of a ``[model_validation]`` log replayed on the config's robot (``min_model_fit``)."""


def figure(key: str) -> Figure:
    """The loop figure with JSON key ``key``."""
    for f in LOOP_FIGURES:
        if f.key == key:
            return f
    raise KeyError(key)


def scenario_figure(key: str) -> Figure:
    """The scenario figure with JSON key ``key``."""
    for f in SCENARIO_FIGURES:
        if f.key == key:
            return f
    raise KeyError(key)

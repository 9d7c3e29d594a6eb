"""The one rule for showing a number: terminal, Markdown, JUnit, the report and plots.

Every figure a person reads goes through :func:`fmt_num` (4 significant digits unless
asked otherwise, ``-0`` shown as ``0``, no round-off tails such as ``16.990000000000002``)
or :func:`fmt_complex` for a pole. JSON outputs keep full precision: they are data.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

__all__ = ["INFINITE", "NEG_INFINITE", "NOT_APPLICABLE", "fmt_complex", "fmt_margin", "fmt_num", "fmt_quantity"]

INFINITE = "\u221e"
"""How a margin that does not exist (``None``: the loop tolerates any change) is shown."""
NEG_INFINITE = "-" + INFINITE
"""How a lower gain margin that does not exist (the gain may fall to zero: -inf dB) is shown."""
NOT_APPLICABLE = "\u2013"
"""How a figure that does not apply (no crossover, unstable loop) is shown."""


def fmt_num(value: Any, *, none: str = INFINITE, digits: int = 4) -> str:
    """Format a figure for a reader.

    Parameters
    ----------
    value : float, int, bool or None
        The figure. Floats get ``digits`` significant digits (``-0`` shows as ``0``),
        ints are shown whole, bools as ``yes``/``no``.
    none : str
        Text for ``None`` (default: infinity, the meaning of a missing margin).
    digits : int
        Significant digits of a float.

    Returns
    -------
    str
    """
    if value is None:
        return none
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    x = float(value)
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return INFINITE if x > 0 else "-" + INFINITE
    text = f"{x:.{digits}g}"
    return "0" if text == "-0" else text


def fmt_margin(value: Any, unit: str = "", *, toward_zero: bool = False, digits: int = 4) -> str:
    """A stability margin for a reader: the one rule of ``balbot analyze`` and the report.

    A margin that does not exist because the loop tolerates any change of that kind
    (``None``) is infinite in the direction the margin measures: ``∞`` (the gain may grow
    without limit, any phase or delay) or, for a lower gain margin (``toward_zero``, in
    dB), ``-∞`` (the gain may fall to zero). Other values as :func:`fmt_num`; the unit
    follows after a space when given.

    Parameters
    ----------
    value : float or None
        The margin in its display unit.
    unit : str
        Its unit (``"dB"``, ``"deg"``, ``"ms"``); empty for a table cell with a unit column.
    toward_zero : bool
        A lower gain margin (worse towards zero: a negative number of dB).
    digits : int
        Significant digits.
    """
    text = fmt_num(value, none=NEG_INFINITE if toward_zero else INFINITE, digits=digits)
    return f"{text} {unit}" if unit else text


def fmt_quantity(value: Any, unit: str = "", *, none: str = "inf", digits: int = 4) -> str:
    """:func:`fmt_num` followed by the unit (``"42.1 deg"``); ``None`` reads ``inf`` by default."""
    text = fmt_num(value, none=none, digits=digits)
    if text == INFINITE:
        text = "inf"
    elif text == "-" + INFINITE:
        text = "-inf"
    return f"{text} {unit}" if unit else text


def fmt_complex(z: complex | Sequence[float], *, digits: int = 4) -> str:
    """A pole as ``re`` or ``re+imj`` with :func:`fmt_num`'s rule for both parts.

    An imaginary part below ``1e-9`` of ``max(1, |z|)`` counts as zero.

    Parameters
    ----------
    z : complex or (re, im)
        The number (the summary stores poles as ``[re, im]`` pairs).
    digits : int
        Significant digits of each part.
    """
    if isinstance(z, Sequence):
        z = complex(float(z[0]), float(z[1]))
    z = complex(z)
    if abs(z.imag) <= 1e-9 * max(1.0, abs(z)):
        return fmt_num(z.real, digits=digits)
    sign = "+" if z.imag >= 0 else "-"
    return f"{fmt_num(z.real, digits=digits)}{sign}{fmt_num(abs(z.imag), digits=digits)}j"

"""The outputs of ``balbot design``: the design as JSON, as text, and the warnings of a doubtful one."""

from __future__ import annotations

import json
import math
from pathlib import Path

from ..config.edit import GAIN_UNITS
from ..design import OUTER_RATE_TEXT, DesignResult
from ..numfmt import fmt_complex, fmt_num

__all__ = ["COEFFICIENT_UNITS", "GAIN_UNITS", "design_note", "fmt_pole", "result_json", "result_text", "warnings_for"]


COEFFICIENT_UNITS = {
    "c0": ("N m", "-m0 l g"),
    "c1": ("kg m", "-(m0 l + (m0 + 3 mw) r)"),
    "c2": ("kg m^2", "Jy + m0 l^2 + m0 l r"),
    "c3": ("kg^2 m^3", "((Jy + m0 l^2)(m0 + 3 mw) - (m0 l)^2) r"),
    "d1": ("kg^2 m^3/s^2", "-m0 l g r (m0 + 3 mw)"),
}
"""Unit and formula of each coefficient of eq. (33), eqs. (34)-(36)."""


def fmt_pole(z: complex, digits: int = 6) -> str:
    """A pole as text with ``digits`` significant digits; an imaginary part below that
    precision (relative to |z|) is not shown."""
    z = complex(z)
    if abs(z.imag) <= max(1e-12, 10.0 ** (1 - digits)) * max(1.0, abs(z)):
        z = complex(z.real, 0.0)
    return fmt_complex(z, digits=digits)


def design_note(result: DesignResult) -> str:
    """Who wrote the gains into a file, and from what: ``balbot design for poles -4, -6, -8``."""
    note = "balbot design"
    if result.requested is not None:
        note += " for poles " + ", ".join(fmt_pole(z) for z in result.requested)
    elif result.lqr is not None:
        note += f" by LQR {result.lqr.text()}"
    return note


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def result_json(result: DesignResult, written: Path | None = None) -> str:
    """The result as one JSON object (see ``balbot design --help``)."""
    from ..design import pole_info

    info = pole_info(result.poles)
    c = result.coefficients
    s = result.separation
    data = {
        "k10": result.gains.k10,
        "k11": result.gains.k11,
        "k20": result.gains.k20,
        "poles": [[z.real, z.imag] for z in result.poles],
        "wn": [i.wn for i in info],
        "zeta": [i.zeta for i in info],
        "coefficients": {"c0": c.c0, "c1": c.c1, "c2": c.c2, "c3": c.c3, "d1": c.d1},
        "yaw_pole": result.yaw_pole,
        "separation": {
            "inner_rate": s.inner_rate,
            "outer_rate": s.outer_rate,
            "ratio": _finite(s.ratio),
            "required": s.required,
            "ok": s.ok,
        },
        "requested_poles": None if result.requested is None else [[z.real, z.imag] for z in result.requested],
        "lqr": None
        if result.lqr is None
        else {"q": list(result.lqr.q), "r": result.lqr.r, "riccati_residual": result.lqr_residual},
        "config": result.source,
        "written": None if written is None else str(written),
    }
    return json.dumps(data, allow_nan=False)


def result_text(result: DesignResult) -> str:
    """A few lines for a human."""
    from ..design import pole_info

    c = result.coefficients
    g = result.gains
    s = result.separation
    if result.requested is not None:
        head = "poles " + ", ".join(fmt_pole(z) for z in result.requested) + " placed by eq. (39)"
    elif result.lqr is not None:
        head = (
            f"LQR on eq. (31), {result.lqr.text()} (weights on alpha^2, alpha'^2, (v - v_d)^2; u2^2); "
            f"Riccati residual {result.lqr_residual:.1e}"
        )
    else:
        head = "gains given in the config"
    lines = [f"{result.source}: {head}", "coefficients of eq. (33), eqs. (34)-(36):"]
    for key, (unit, formula) in COEFFICIENT_UNITS.items():
        lines.append(f"  {key} = {getattr(c, key):>12.6g}  {unit:<13} {formula}")
    lines.append("gains, u2 = -k11 alpha' - k10 alpha + k20 (v_d - v) (eq. 32):")
    for key, unit in GAIN_UNITS.items():
        lines.append(f"  {key} = {getattr(g, key):>12.6g}  {unit}")
    lines.append("tilt/velocity poles (roots of eq. 33):")
    lines.append(f"  {'pole, 1/s':<22} {'wn, rad/s':>10} {'zeta':>8}")
    for i in pole_info(result.poles):
        lines.append(f"  {fmt_pole(i.pole, 4):<22} {fmt_num(i.wn):>10} {fmt_num(i.zeta):>8}")
    lines.append(f"yaw pole (eq. 30): {fmt_num(result.yaw_pole)} 1/s (k = {fmt_num(result.yaw_k)} 1/s)")
    lines.append(
        f"separation: slowest inner -Re {fmt_num(s.inner_rate)} 1/s / outer rate {fmt_num(s.outer_rate)} 1/s "
        f"= {fmt_num(s.ratio, digits=3)}x (want >= {fmt_num(s.required)}x)"
    )
    return "\n".join(lines)


def warnings_for(result: DesignResult) -> list[str]:
    """Warnings about a valid but doubtful design (printed on stderr)."""
    out = []
    if result.unstable:
        out.append(
            "the tilt/velocity loop is unstable: pole(s) "
            + ", ".join(fmt_pole(z) for z in result.poles if z.real >= 0)
            + " have real part >= 0"
        )
    s = result.separation
    if not s.ok:
        out.append(
            f"time-scale separation {fmt_num(s.ratio, digits=3)}x < {fmt_num(s.required)}x: the slowest inner pole "
            f"(-Re = {fmt_num(s.inner_rate)} 1/s) should be at least {fmt_num(s.required)} times the outer rate "
            f"{fmt_num(s.outer_rate)} 1/s ({OUTER_RATE_TEXT}); make the inner poles "
            "faster or the outer gains smaller"
        )
    return out

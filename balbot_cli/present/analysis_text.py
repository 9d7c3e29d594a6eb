"""The terminal table of ``balbot analyze``."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ..controller import outer_law
from ..figures import LOOP_FIGURES, Figure
from ..numfmt import fmt_complex, fmt_margin, fmt_num, fmt_quantity

__all__ = ["format_text"]


def _f(x: float | None, unit: str = "") -> str:
    return fmt_quantity(None if x is None or not math.isfinite(x) else x, unit)


def _z(z: complex) -> str:
    return fmt_complex(z)


def _cell(m: Any, f: Figure) -> str:
    value = getattr(m, f.key)
    if f.parent is not None and getattr(m, f.parent) is None:
        return "-"  # no crossover: the margin it qualifies does not exist
    if f.worse == "none":  # a crossover frequency, not a margin
        return _f(f.shown(value), f.shown_unit)
    v = f.shown(value)
    finite = None if v is None or not math.isfinite(v) else v
    return fmt_margin(finite, f.shown_unit, toward_zero=f.worse == "toward_zero")  # the report's rule too


def _rows(la: Any) -> list[str]:
    m = la.margins
    nyquist = f"{m.encirclements} / {m.open_loop_unstable_poles}"
    if not m.stable:
        return ["UNSTABLE"] + ["-"] * len(LOOP_FIGURES) + [nyquist]
    return ["stable"] + [_cell(m, f) for f in LOOP_FIGURES] + [nyquist]


_LABELS = (
    ["closed loop"] + [("  " if f.parent else "") + f.label for f in LOOP_FIGURES] + ["Nyquist ccw enc. / OL unstable"]
)


def format_text(source: str, a: Any, out_dir: Path | None = None) -> str:
    """The human-readable table of an :class:`~balbot_cli.analysis.Analysis`."""
    cols = [("tilt @u2", a.tilt), ("yaw @u1", a.yaw)]
    if a.tilt_sampled is not None:
        cols += [("tilt sampled", a.tilt_sampled), ("yaw sampled", a.yaw_sampled)]
    c = a.cascade
    if c.available:
        cols += [(f"cascade @{la.loop.name.removeprefix('cascade-')}", la) for la in c.loops]
    table = [_rows(la) for _, la in cols]
    w0 = max(len(s) for s in _LABELS) + 2
    widths = [max(len(name), *(len(r) for r in rows)) + 2 for (name, _), rows in zip(cols, table, strict=True)]
    g = a.gains
    lines = [
        f"balbot analyze: {source}",
        f"operating point v0 = {a.v0:g} m/s (the matrices of eq. 31 do not depend on v0 for this model)",
        f"gains: k10 = {g.k10:.6g} N m/rad, k11 = {g.k11:.6g} N m s/rad, k20 = {g.k20:.6g} N m s/m, "
        f"yaw k = {a.yaw_k:g} 1/s",
    ]
    if a.sample_time is not None:
        lines.append(
            f"sampled: Ts = {a.sample_time:g} s ({1 / a.sample_time:g} Hz), ZOH plant, plant-input delay "
            f"{a.delay:g} s as exact extra discrete states; their delay margin is the extra delay on top "
            "(the exact critical delay)"
        )
        if a.firmware is not None and a.firmware.extras:
            lines.append("  as the firmware runs them: " + ", ".join(a.firmware.extras))
    lines.append("")
    lines.append(" " * w0 + "".join(name.rjust(wd) for (name, _), wd in zip(cols, widths, strict=True)))
    for i, label in enumerate(_LABELS):
        lines.append(label.ljust(w0) + "".join(rows[i].rjust(wd) for rows, wd in zip(table, widths, strict=True)))
    lines.append("")
    lines.append("closed-loop poles:")
    for name, la in cols:
        if name.startswith("cascade"):
            continue
        dom = "z" if la.loop.discrete else "s"
        txt = ", ".join(_z(z) for z in la.poles)
        if la.loop.discrete:
            txt += "  (s-equivalent ln(z)/Ts: " + ", ".join(_z(z) for z in la.poles_s) + ")"
        lines.append(f"  {name} [{dom}]: {txt}")
    lines.append("root loci (stable kappa interval, gain scale of the loop; kappa = 1 the design):")
    for rl in a.loci:
        what = "all tilt gains" if rl.name == "tilt" else ("yaw k" if rl.name == "yaw" else rl.name)
        dp = np.asarray(rl.design_poles)
        if np.any(np.abs(dp) >= 1.0) if rl.discrete else np.any(dp.real >= 0.0):
            cross = ", ".join(f"{b.kappa:.4g}" for b in rl.crossings) or "none"
            lines.append(f"  {what}: UNSTABLE at kappa = 1 (axis crossings at kappa = {cross})")
            continue
        lo = "0" if rl.lower is None else _f(rl.lower.kappa)
        hi = _f(rl.upper.kappa if rl.upper else None)
        lines.append(f"  {what}: {lo} < kappa < {hi}")
    lines.append("")
    if c.available:
        lines.append(f"cascade: {c.reason}")
        lines.append(f"  outer law: {outer_law(c.along_track_gain)}")
        lines.append("  eigenvalues (error coordinates): " + ", ".join(_z(z) for z in c.eigenvalues))
        lines.append(
            "  inner: "
            + ", ".join(_z(z) for z in c.inner_poles)
            + "; outer: "
            + ", ".join(_z(z) for z in c.outer_poles)
        )
        if c.marginal.size:
            lines.append(
                "  marginal to first order: "
                + ", ".join(_z(z) for z in c.marginal)
                + " (along-track error: e1 = w1(d) sgn(d_v) d is quadratic in d, no linear feedback)"
            )
        if c.along_track_mode is not None and c.along_track_predicted is not None:
            lines.append(
                f"  along-track mode: {_z(c.along_track_mode)} 1/s (predicted from eq. 31 with a0 = "
                f"{c.along_track_gain:g} 1/s: {_z(c.along_track_predicted)}; -a0 to first order)"
            )
        for la in a.cascade_sampled:
            m = la.margins
            where = la.loop.name.removeprefix("cascade-")
            if not m.stable:
                lines.append(f"  sampled @{where} (every firmware state): UNSTABLE")
                continue
            fig = {f.key: f for f in LOOP_FIGURES}
            gm = f"{_cell(m, fig['gain_margin_db'])} / {_cell(m, fig['gain_margin_lower_db'])}"
            lines.append(
                f"  sampled @{where} (every firmware state): GM {gm}, PM {_cell(m, fig['phase_margin_deg'])}, "
                f"delay margin {_cell(m, fig['delay_margin_s'])}; Nyquist {m.encirclements} / "
                f"{m.open_loop_unstable_poles}"
            )
        ts = c.time_scale
        if ts is not None:
            lines.append(
                f"  time-scale separation (as balbot design): slowest inner pole -Re {fmt_num(ts.inner_rate)} 1/s "
                f"(eqs. 30, 33) / fastest outer rate {fmt_num(ts.outer_rate)} 1/s (ideal inner loop) = "
                f"{fmt_num(ts.ratio, digits=3)}x"
            )
    else:
        lines.append(f"cascade: not analysed ({c.reason})")
    if out_dir is not None:
        lines.append(f"figures: {out_dir}/ (root_locus_*.png, bode_*.png, nyquist_*.png, analysis.json)")
    return "\n".join(lines)

"""``balbot design``: place the inner-loop poles (eqs. 31-39) and judge the cascade."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from ...errors import ConfigError, DesignError
from ...numfmt import fmt_complex, fmt_num
from ..common import ConfigOption, JsonOption, guarded
from ..output import write_file

if TYPE_CHECKING:  # the core imports numpy: keep ``balbot --help`` fast
    from ...config import Config
    from ...design import DesignResult, InnerGains, LqrWeights

__all__ = ["design", "parse_lqr", "parse_poles", "run_design", "with_gains"]

_UNSTABLE_HINT = " (use --allow-unstable to place it anyway)"

COEFFICIENT_UNITS = {
    "c0": ("N m", "-m0 l g"),
    "c1": ("kg m", "-(m0 l + (m0 + 3 mw) r)"),
    "c2": ("kg m^2", "Jy + m0 l^2 + m0 l r"),
    "c3": ("kg^2 m^3", "((Jy + m0 l^2)(m0 + 3 mw) - (m0 l)^2) r"),
    "d1": ("kg^2 m^3/s^2", "-m0 l g r (m0 + 3 mw)"),
}
"""Unit and formula of each coefficient of eq. (33), eqs. (34)-(36)."""

GAIN_UNITS = {"k10": "N m/rad", "k11": "N m s/rad", "k20": "N m s/m"}
"""Unit of each gain of eq. (32)."""

HELP = (
    "Place the tilt/velocity poles by eq. (39) and judge the whole cascade.\n\n"
    "Without --poles the config's controller.inner table is used: its poles are placed, or, if it gives "
    "k10, k11, k20, those gains are judged (their poles are shown).\n\n"
    "Prints the coefficients c0..c3, d1 of eq. (33) with units, the gains of eq. (32) "
    "(u2 = -k11 alpha' - k10 alpha + k20 (v_d - v); for the usual robot all three are negative), "
    "the achieved poles with natural frequency and damping, the yaw pole -k of eq. (30), and the "
    "time-scale separation: the slowest inner decay rate -Re (tilt/velocity and yaw poles; = |Re| when "
    "stable) over the fastest rate of the outer loop with an ideal inner loop, "
    "which is the largest of a1 + a0, a2 (the along-track and heading errors at large distance) and the decay "
    "rates of s^2 + a3 s + 2/pi a2 v_r/d0 (the cross-track and heading errors at small distance, tracking at "
    "v_r: analysis.v0, else the line scenario's speed), all in 1/s; analyze and the report show the same "
    "number.\n\n"
    "--lqr Q1,Q2,Q3 --r R computes the gains by LQR on eq. (31) instead (Riccati equation, scipy): "
    "weights on alpha^2, alpha'^2, (v - v_d)^2 and on u2^2; K = [k10, k11, k20]; the same poles and "
    "judgement are shown. The config may also hold controller.inner.lqr = { q = [...], r = ... }.\n\n"
    "A warning goes to stderr (exit 0) when the inner loop is not at least 3x faster than "
    "the outer rate, or when the loop is unstable.\n\n"
    "--write FILE replaces the poles (or gains, or lqr weights) in FILE's controller.inner table by "
    "k10, k11, k20, keeps "
    "every other line and comment, checks the new file and writes it atomically; without --config, FILE "
    "is also the config that is designed for. Bad input: one line on stderr, exit 2."
)


def parse_poles(text: str) -> tuple[complex, ...]:
    """Parse ``--poles``: comma-separated numbers, complex ones like ``-4+2j``.

    Raises
    ------
    DesignError
        Naming the item that cannot be read.
    """
    from ...config import parse_complex

    out = []
    for i, item in enumerate(text.split(","), start=1):
        if not item.strip():
            raise DesignError(f"--poles {text!r}: item {i} is empty (expected three comma-separated poles)")
        try:
            out.append(parse_complex(item))
        except ValueError as exc:
            raise DesignError(f"--poles {text!r}: item {i} ({item.strip()!r}): {exc}") from None
    return tuple(out)


def parse_lqr(q_text: str, r: float | None) -> LqrWeights:
    """Parse ``--lqr Q1,Q2,Q3`` and ``--r R`` into LQR weights.

    Raises
    ------
    DesignError
        Naming the option and what was expected.
    """
    from ...design import check_lqr_weights

    items = q_text.split(",")
    q = []
    for i, item in enumerate(items, start=1):
        try:
            q.append(float(item))
        except ValueError:
            raise DesignError(
                f"--lqr {q_text!r}: item {i} ({item.strip()!r}) is not a number (expected q_alpha,q_alpha_dot,q_v)"
            ) from None
    if r is None:
        raise DesignError(f"--lqr {q_text!r}: needs --r R (the weight on u2^2, > 0)")
    try:
        return check_lqr_weights(tuple(q), r)
    except ValueError as exc:
        name = f"--r {r!r}" if "r (the weight" in str(exc) else f"--lqr {q_text!r}"
        raise DesignError(f"{name}: {exc}") from None


def run_design(
    cfg: Config,
    poles: Sequence[complex] | None = None,
    *,
    allow_unstable: bool = False,
    lqr: LqrWeights | None = None,
) -> DesignResult:
    """The design for a config, with the config's, the ``--poles`` or the ``--lqr`` given (no I/O).

    Raises
    ------
    DesignError
        For a malformed or (unless ``allow_unstable``) unstable pole set, or a robot
        for which eq. (39) is singular; messages name ``--poles``. For LQR weights
        without a stabilising Riccati solution.
    """
    from ...design import check_poles
    from ...pipeline import design_of

    if poles is not None and lqr is not None:
        raise DesignError("give --poles or --lqr, not both")
    if lqr is not None:
        return design_of(cfg, lqr=lqr)

    if poles is not None:
        try:
            poles = check_poles(tuple(poles), allow_unstable=allow_unstable)
        except DesignError as exc:
            msg = f"--poles: {exc}"
            raise DesignError(msg + _UNSTABLE_HINT if "real part >= 0" in msg else msg) from None
    return design_of(cfg, poles)


def with_gains(text: str, gains: InnerGains, *, note: str = "") -> str:
    """TOML text with ``[controller.inner]`` set to the gains k10, k11, k20.

    ``poles`` and ``lqr`` keys are removed (the config allows one of them or gains); existing
    gain keys are updated in place; every other line and comment is kept: a replaced
    ``poles``/``lqr`` line stays as a comment (with its own comment), and a gain line's
    own comment is kept beside the unit and ``note``. Values are written with full
    (round-trip) precision.

    Raises
    ------
    ConfigError
        When the text is not TOML tomlkit can edit, or has no ``[controller.inner]``.
    """
    import tomlkit
    from tomlkit.exceptions import TOMLKitError
    from tomlkit.items import InlineTable, Whitespace

    try:
        doc = tomlkit.parse(text)
    except TOMLKitError as exc:
        raise ConfigError(f"cannot edit the TOML: {exc}") from None
    try:
        inner = doc["controller"]["inner"]
    except (KeyError, TypeError):
        raise ConfigError("no [controller.inner] table to write the gains into") from None
    replaced = []
    for key in ("poles", "lqr"):
        if key in inner:
            old = inner[key]
            comment = getattr(getattr(old, "trivia", None), "comment", "") or ""
            gap = getattr(getattr(old, "trivia", None), "comment_ws", "  ") or "  "
            replaced.append(f"{key} = {old.as_string().strip()}" + (f"{gap}{comment}" if comment else ""))
            del inner[key]
    trailing = []
    if replaced and not isinstance(inner, InlineTable):
        # the new lines go where the old one was, before the blank lines that end the table
        body = inner.value.body
        while body and body[-1][0] is None and isinstance(body[-1][1], Whitespace):
            trailing.append(body.pop()[1])
        # the replaced line (with its comment) stays readable in the file
        for line in replaced:
            inner.add(tomlkit.comment(f"replaced by {note or 'balbot design'}: {line}"))
    for key, unit in GAIN_UNITS.items():
        value = float(getattr(gains, key))
        item = tomlkit.item(value)
        if not isinstance(inner, InlineTable):  # inline tables cannot hold comments
            old = inner.get(key)
            mine = unit + (f", {note}" if note else "")
            item.trivia.comment_ws = "  "
            user = ""
            if old is not None and getattr(old, "trivia", None) is not None and old.trivia.comment:
                item.trivia.comment_ws = old.trivia.comment_ws
                user = old.trivia.comment.lstrip("#").strip()
            ws = item.trivia.comment_ws
            if user and "balbot design" not in user:
                item.comment(f"{user} ({mine})")  # the user's own comment is kept
            else:
                item.comment(mine)
            item.trivia.comment_ws = ws
        inner[key] = item
    for ws in reversed(trailing):
        inner.value.body.append((None, ws))
    return tomlkit.dumps(doc)


def _write(path: Path, result: DesignResult) -> None:
    from ...config import load_config, loads_config

    target = load_config(path)  # the file must be valid before we touch it
    if target.robot != result.robot:
        raise DesignError(
            f"--write {path}: its [robot] differs from the robot of {result.source} the gains were designed "
            f"for; use --config {path}"
        )
    note = "balbot design"
    if result.requested is not None:
        note += " for poles " + ", ".join(_fmt_z(z) for z in result.requested)
    elif result.lqr is not None:
        note += f" by LQR {result.lqr.text()}"
    new_text = with_gains(target.text, result.gains, note=note)
    new = loads_config(new_text, str(path), path.parent)  # never write a file balbot would reject
    g = new.controller.inner
    if (g.k10, g.k11, g.k20) != (result.gains.k10, result.gains.k11, result.gains.k20):
        raise DesignError(f"--write {path}: the gains did not survive the round trip through TOML")
    write_file(path, new_text, option="--write")


def _fmt_z(z: complex, digits: int = 6) -> str:
    """A pole as text with ``digits`` significant digits; an imaginary part below that
    precision (relative to |z|) is not shown."""
    z = complex(z)
    if abs(z.imag) <= max(1e-12, 10.0 ** (1 - digits)) * max(1.0, abs(z)):
        z = complex(z.real, 0.0)
    return fmt_complex(z, digits=digits)


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def result_json(result: DesignResult, written: Path | None = None) -> str:
    """The result as one JSON object (see ``balbot design --help``)."""
    from ...design import pole_info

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
    from ...design import pole_info

    c = result.coefficients
    g = result.gains
    s = result.separation
    if result.requested is not None:
        head = "poles " + ", ".join(_fmt_z(z) for z in result.requested) + " placed by eq. (39)"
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
        lines.append(f"  {_fmt_z(i.pole, 4):<22} {fmt_num(i.wn):>10} {fmt_num(i.zeta):>8}")
    lines.append(f"yaw pole (eq. 30): {fmt_num(result.yaw_pole)} 1/s (k = {fmt_num(result.yaw_k)} 1/s)")
    lines.append(
        f"separation: slowest inner -Re {fmt_num(s.inner_rate)} 1/s / outer rate {fmt_num(s.outer_rate)} 1/s "
        f"= {fmt_num(s.ratio, digits=3)}x (want >= {fmt_num(s.required)}x)"
    )
    return "\n".join(lines)


def warnings_for(result: DesignResult) -> list[str]:
    """Warnings about a valid but doubtful design (printed on stderr)."""
    from ...design import OUTER_RATE_TEXT

    out = []
    if result.unstable:
        out.append(
            "the tilt/velocity loop is unstable: pole(s) "
            + ", ".join(_fmt_z(z) for z in result.poles if z.real >= 0)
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


def design(
    config: ConfigOption = None,
    poles: Annotated[
        str | None,
        typer.Option(
            "--poles",
            "-p",
            help="Three wanted tilt/velocity poles, 1/s, comma-separated; complex ones with their "
            'conjugate, e.g. "-4+2j,-4-2j,-6". Default: the config\'s.',
        ),
    ] = None,
    allow_unstable: Annotated[
        bool,
        typer.Option("--allow-unstable", help="Place poles with real part >= 0 too (warns instead of refusing)."),
    ] = False,
    lqr: Annotated[
        str | None,
        typer.Option(
            "--lqr",
            help="LQR state weights q_alpha,q_alpha_dot,q_v on alpha^2, alpha'^2, (v - v_d)^2 (with --r); "
            "instead of --poles.",
        ),
    ] = None,
    r_weight: Annotated[
        float | None,
        typer.Option("--r", help="LQR weight on u2^2, 1/(N m)^2 (with --lqr)."),
    ] = None,
    json_out: JsonOption = False,
    write: Annotated[
        Path | None,
        typer.Option(
            "--write",
            "-w",
            help="Store k10, k11, k20 in this TOML file's \\[controller.inner] (replacing poles), "
            "keeping its comments; the file is checked and written atomically.",
        ),
    ] = None,
) -> None:
    def run() -> None:
        from ...config import load_config

        if lqr is not None and poles is not None:
            raise DesignError("give --poles or --lqr, not both")
        if r_weight is not None and lqr is None:
            raise DesignError(f"--r {r_weight!r}: needs --lqr Q1,Q2,Q3")
        wanted = parse_poles(poles) if poles is not None else None
        weights = parse_lqr(lqr, r_weight) if lqr is not None else None
        cfg = load_config(config if config is not None else write)
        result = run_design(cfg, wanted, allow_unstable=allow_unstable, lqr=weights)
        if write is not None:
            _write(write, result)
        if json_out:
            typer.echo(result_json(result, write))
            if write is not None:
                typer.echo(f"balbot: wrote k10, k11, k20 to {write}", err=True)
        else:
            typer.echo(result_text(result))
            if write is not None:
                typer.echo(f"wrote k10, k11, k20 to {write}")
        for w in warnings_for(result):
            typer.echo(f"balbot: warning: {w}", err=True)

    guarded(run)

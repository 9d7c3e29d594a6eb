"""``balbot design``: place the inner-loop poles (eqs. 31-39) and judge the cascade."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from ...errors import DesignError
from ..common import ConfigOption, JsonOption, guarded, load
from ..output import write_file

if TYPE_CHECKING:  # the core imports numpy: keep ``balbot --help`` fast
    from ...config import Config
    from ...design import DesignResult, LqrWeights

__all__ = ["design", "parse_lqr", "parse_poles", "run_design"]

_UNSTABLE_HINT = " (use --allow-unstable to place it anyway)"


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


def _write(path: Path, result: DesignResult) -> None:
    """Store the design's gains in ``path`` (comments kept; checked; atomic)."""
    from ...config import load_config
    from ...config.edit import checked, with_gains
    from ...present.design_text import design_note

    target = load_config(path)  # the file must be valid before we touch it
    if target.robot != result.robot:
        raise DesignError(
            f"--write {path}: its [robot] differs from the robot of {result.source} the gains were designed "
            f"for; use --config {path}"
        )
    gains = (result.gains.k10, result.gains.k11, result.gains.k20)
    changed = _gains_change(target, gains)
    text = with_gains(target.text, result.gains, note=design_note(result), changed=changed)

    def survived(cfg: Config) -> bool:
        g = cfg.controller.inner
        return (g.k10, g.k11, g.k20) == gains

    write_file(path, checked(text, str(path), path.parent, survived, f"--write {path}: the gains"), option="--write")


def _gains_change(target: Config, gains: tuple[float, float, float]) -> bool:
    """Whether ``gains`` differ from the gains the file's own inner loop gives (its gains, or
    those its poles or LQR weights give): then what its old gains measured is stale."""
    from ...errors import BalbotError
    from ...pipeline.from_config import design_of

    try:
        own = design_of(target).gains
    except BalbotError:
        return True
    before = (own.k10, own.k11, own.k20)
    return any(not math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12) for a, b in zip(before, gains, strict=True))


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
            help="Store k10, k11, k20 in this TOML file's [controller.inner] (replacing poles), "
            "keeping its comments; the file is checked and written atomically.",
        ),
    ] = None,
) -> None:
    def run() -> None:
        from ...present.design_text import result_json, result_text, warnings_for

        if lqr is not None and poles is not None:
            raise DesignError("give --poles or --lqr, not both")
        if r_weight is not None and lqr is None:
            raise DesignError(f"--r {r_weight!r}: needs --lqr Q1,Q2,Q3")
        wanted = parse_poles(poles) if poles is not None else None
        weights = parse_lqr(lqr, r_weight) if lqr is not None else None
        cfg = load(config if config is not None else write)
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

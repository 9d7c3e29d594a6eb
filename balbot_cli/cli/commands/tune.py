"""``balbot tune``: search gains that meet every requirement and minimise an objective."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from ...errors import EXIT_FAILURE, ConfigError
from ..common import ConfigOption, JsonOption, executor, fail, guarded, is_tty
from ..output import check_file_target, write_file

if TYPE_CHECKING:  # the core imports numpy: keep ``balbot --help`` fast
    from ...config import Config
    from ...tune.search import Evaluation, TuneResult

__all__ = ["TUNE_FORMAT", "result_json", "result_text", "tune", "with_tuned_gains"]

TUNE_FORMAT = "balbot-tune/1"
"""Format tag of ``balbot tune --json``."""

HELP = (
    "Search the gains that meet every \\[requirements] limit and minimise an objective.\n\n"
    "A seeded differential evolution (scipy) searches the groups of --vary: inner (three tilt/velocity "
    "poles, real or a conjugate pair plus a real one, placed by eq. 39), yaw (k of eq. 29), outer (a1, a2, "
    "a3 of eq. 25; a0 too when tune.bounds.a0 has an upper bound > 0). Every searched pole, the yaw pole "
    "included, lies left of max_pole_real (\\[tune], else \\[requirements], else -0.5 1/s). Each candidate is "
    "judged by the checks of balbot check (scenarios on the compiled batch engine, or the firmware loop of "
    "a \\[firmware] config; margins only for candidates that pass the rest). Objective J (default): the sum "
    "over the scenarios of max tilt (deg) + settling time (s; the duration if it never settles) + peak "
    "requested torque (N m), weights in \\[tune.objective]. Ranking: candidates meeting every requirement "
    "first (by J), then those failing one (by their summed relative violations), then those that could not be "
    "evaluated. The robust requirements (min_robust_fraction, min_recoverable_tilt_deg) are judged as "
    "balbot check judges them on every candidate meeting the others: one failing them is not feasible, it ranks "
    "after the feasible ones by how far it misses and before the nominal failures. --robust judges every "
    "candidate that meets the requirements also on the \\[uncertainty] "
    "samples (as balbot robust): among those the number of samples failing a requirement comes first, J "
    "second, so the tuned gains do not trade robustness for nominal speed; nominal failures rank by their "
    "violations as before, and the result still passes balbot check (docs/tune.md).\n\n"
    "--workers N evaluates each generation on a local Dask cluster (127.0.0.1), --scheduler ADDRESS on an "
    'existing one (pip install "balbot[distributed]"); the same seed gives the same result either way.\n\n'
    "The best candidates are re-run by the full pipeline (what balbot check runs); the first that passes "
    "is shown beside the starting gains with its requirement table and the binding requirements. "
    "--write FILE stores k10, k11, k20, the yaw k and the outer gains in FILE (comments kept; checked; "
    "atomic), after which balbot check passes. Exit 1 when no candidate meets every requirement (the "
    "requirements that could not be met and the best attempt are shown); bad input: exit 2."
)


def _gain_rows(ev: Evaluation) -> dict[str, Any]:
    g = ev.gains
    c = ev.candidate
    o = c.outer
    return {
        "k10": None if g is None else g.k10,
        "k11": None if g is None else g.k11,
        "k20": None if g is None else g.k20,
        "poles": None if c.poles is None else [[complex(z).real, complex(z).imag] for z in c.poles],
        "yaw_k": c.yaw_k,
        "a1": o.a1,
        "a2": o.a2,
        "a3": o.a3,
        "a0": o.a0,
        "d0": o.d0,
    }


def _check_dict(c: Any) -> dict[str, Any]:
    v = c.value
    return {
        "label": c.label,
        "value": None if v is None or (isinstance(v, float) and not math.isfinite(v)) else v,
        "limit": c.limit,
        "unit": c.unit,
        "passed": c.passed,
    }


def binding(ev: Evaluation, within: float = 0.05) -> list[Any]:
    """The checks of ``ev`` within ``within`` (relative) of their limit, tightest first (at least one)."""
    rows = []
    for c in ev.all_checks:
        if c.value is None or not c.passed or isinstance(c.value, bool):
            continue
        slack = abs(c.value - c.limit) / max(abs(c.limit), 1e-9)
        rows.append((slack, c))
    rows.sort(key=lambda r: r[0])
    close = [c for s, c in rows if s <= within]
    return close or [c for _, c in rows[:1]]


def result_json(result: TuneResult, written: Path | None = None) -> str:
    """The outcome as one JSON object (format :data:`TUNE_FORMAT`)."""

    def ev_dict(ev: Evaluation) -> dict[str, Any]:
        return {
            **_gain_rows(ev),
            "objective": None if not math.isfinite(ev.objective) else ev.objective,
            "passed": ev.passed,
            "checks": [_check_dict(c) for c in ev.all_checks],
            "error": ev.error or None,
            "robust_fraction": ev.robust_fraction,
        }

    data = {
        "format": TUNE_FORMAT,
        "vary": [n for n in ("inner", "yaw", "outer") if n in _groups(result)],
        "searched": list(result.space.names),
        "bounds": [list(b) for b in result.space.bounds],
        "max_pole_real": result.space.max_pole_real,
        "seed": result.seed,
        "engine": result.engine,
        "evaluations": result.evaluations,
        "elapsed_s": result.elapsed,
        "evals_per_s": result.evals_per_s if math.isfinite(result.evals_per_s) else None,
        "stopped": result.stopped,
        "passed": result.best.passed and result.confirmed,
        "start": ev_dict(result.start),
        "best": ev_dict(result.best),
        "binding": [c.label for c in binding(result.best)] if result.best.passed else [],
        "could_not_meet": [c.label for c in result.best.failed],
        "written": None if written is None else str(written),
    }
    return json.dumps(data, allow_nan=False)


def _groups(result: TuneResult) -> set[str]:
    names = set(result.space.names)
    out = set()
    if "sigma_pair" in names:
        out.add("inner")
    if "yaw_k" in names:
        out.add("yaw")
    if names & {"a1", "a2", "a3"}:
        out.add("outer")
    return out


def _fmt(v: Any, unit: str = "") -> str:
    if v is None:
        return "inf"
    if isinstance(v, bool):
        return str(v)
    return f"{v:.4g}" + (f" {unit}" if unit else "")


def _poles(ev: Evaluation) -> str:
    if ev.candidate.poles is None:
        return "(as configured)"
    out = []
    for z in ev.candidate.poles:
        z = complex(z)
        out.append(f"{z.real:.4g}" if z.imag == 0 else f"{z.real:.4g}{z.imag:+.4g}j")
    return ", ".join(out)


def result_text(result: TuneResult, source: str) -> str:
    """The outcome for a human: gains and requirement tables of start and best side by side."""
    s, b = result.start, result.best
    rate = f"{result.evals_per_s:.3g}" if math.isfinite(result.evals_per_s) else "-"
    lines = [
        f"balbot tune: {source}",
        f"searched {', '.join(result.space.names)} (seed {result.seed}, engine {result.engine}); "
        f"every pole left of {result.space.max_pole_real:g} 1/s",
        f"{result.evaluations} evaluations in {result.elapsed:.3g} s ({rate} per s); stopped: {result.stopped}",
        "",
        f"{'':<12}{'start':>24}{'best':>24}",
    ]
    gs, gb = _gain_rows(s), _gain_rows(b)
    for key, unit in (
        ("k10", "N m/rad"),
        ("k11", "N m s/rad"),
        ("k20", "N m s/m"),
        ("yaw_k", "1/s"),
        ("a1", "1/s"),
        ("a2", "rad/s"),
        ("a3", "1/s"),
        ("a0", "1/s"),
    ):
        lines.append(f"{key:<12}{_fmt(gs[key], unit):>24}{_fmt(gb[key], unit):>24}")
    lines.append(f"{'poles':<12}{_poles(s):>24}{_poles(b):>24}")
    obj_s = _fmt(s.objective) if math.isfinite(s.objective) else "-"
    obj_b = _fmt(b.objective) if math.isfinite(b.objective) else "-"
    lines.append(f"{'objective J':<12}{obj_s:>24}{obj_b:>24}")
    if s.robust_fraction is not None or b.robust_fraction is not None:
        rs = "-" if s.robust_fraction is None else f"{s.robust_fraction:.3f}"
        rb = "-" if b.robust_fraction is None else f"{b.robust_fraction:.3f}"
        lines.append(f"{'robust frac.':<12}{rs:>24}{rb:>24}")
    lines.append("")
    lines.append("requirements (start | best):")
    by_label = {c.label: c for c in b.all_checks}
    start_by = {c.label: c for c in s.all_checks}
    labels = list(start_by) + [lab for lab in by_label if lab not in start_by]
    width = max((len(x) for x in labels), default=10) + 2
    for label in labels:
        cs, cb = start_by.get(label), by_label.get(label)

        def cell(c: Any) -> str:
            if c is None:
                return "-"
            return f"{'PASS' if c.passed else 'FAIL'} {_fmt(c.value, c.unit)}"

        limit = cs or cb
        lim = f"{limit.op} {_fmt(limit.limit, limit.unit)}" if limit is not None else ""
        lines.append(f"  {label:<{width}}{cell(cs):>22} | {cell(cb):<22} {lim}")
    lines.append("")
    if b.passed and result.confirmed:
        lines.append("verdict: the best gains meet every requirement (re-run by the full pipeline, as balbot check)")
        lines.append("binding: " + "; ".join(f"{c.label} ({c.describe()})" for c in binding(b)))
    else:
        failed = b.failed or ()
        why = "; ".join(f"{c.label} ({c.describe()})" for c in failed) or (b.error or "not evaluated")
        lines.append(f"verdict: no candidate met every requirement; could not meet: {why}")
    return "\n".join(lines)


def with_tuned_gains(text: str, result: TuneResult) -> str:
    """TOML text with the best gains: inner as k10, k11, k20 (poles/lqr removed), yaw k, outer gains.

    Every other line and comment is kept.
    """
    import tomlkit
    from tomlkit.exceptions import TOMLKitError

    from .design import with_gains

    b = result.best
    note = f"balbot tune (seed {result.seed})"
    assert b.gains is not None
    text = with_gains(text, b.gains, note=note + (f" for poles {_poles(b)}" if b.candidate.poles else ""))
    try:
        doc = tomlkit.parse(text)
    except TOMLKitError as exc:  # pragma: no cover - with_gains parsed it already
        raise ConfigError(f"cannot edit the TOML: {exc}") from None
    ctl = doc["controller"]

    def put(table: Any, key: str, value: float, unit: str) -> None:
        item = tomlkit.item(float(value))
        old = table.get(key) if hasattr(table, "get") else None
        if old is not None and getattr(old, "trivia", None) is not None and old.trivia.comment:
            item.trivia.comment_ws = old.trivia.comment_ws
            item.comment(old.trivia.comment.lstrip("# ").split(", balbot tune")[0] + f", {note}")
        else:
            item.comment(f"{unit}, {note}")
        table[key] = item

    put(ctl["yaw"], "k", b.candidate.yaw_k, "1/s")
    o = b.candidate.outer
    for key, unit in (("a1", "1/s"), ("a2", "rad/s"), ("a3", "1/s")):
        put(ctl["outer"], key, getattr(o, key), unit)
    if o.a0 or "a0" in ctl["outer"]:
        put(ctl["outer"], "a0", o.a0, "1/s")
    return tomlkit.dumps(doc)


def _write(path: Path, cfg: Config, result: TuneResult) -> None:
    from ...config import load_config, loads_config

    target = load_config(path)  # the file must be valid before we touch it
    if target.robot != cfg.robot:
        raise ConfigError(f"--write {path}: its [robot] differs from the robot of {cfg.source} that was tuned")
    new_text = with_tuned_gains(target.text, result)
    new = loads_config(new_text, str(path), path.parent)  # never write a file balbot would reject
    b = result.best
    g = new.controller.inner
    ok = (
        b.gains is not None
        and (g.k10, g.k11, g.k20) == (b.gains.k10, b.gains.k11, b.gains.k20)
        and new.controller.yaw.k == b.candidate.yaw_k
        and new.controller.outer == b.candidate.outer
    )
    if not ok:
        raise ConfigError(f"--write {path}: the gains did not survive the round trip through TOML")
    write_file(path, new_text, option="--write")


def tune(
    config: ConfigOption = None,
    vary: Annotated[
        str | None,
        typer.Option(
            "--vary", help="Gain groups to search, comma-separated: inner, yaw, outer. Default: \\[tune] vary."
        ),
    ] = None,
    budget: Annotated[
        int | None, typer.Option("--budget", help="Most candidate evaluations. Default: \\[tune] budget (300).")
    ] = None,
    seed: Annotated[
        int | None, typer.Option("--seed", help="Seed of the optimiser. Default: \\[tune] seed (0).")
    ] = None,
    time_limit: Annotated[
        float | None,
        typer.Option("--time-limit", help="Wall-clock limit of the search, s. Default: \\[tune] time_limit (600)."),
    ] = None,
    write: Annotated[
        Path | None,
        typer.Option(
            "--write",
            "-w",
            help="Store the best gains in this TOML file (comments kept; checked; atomic); only when they pass.",
        ),
    ] = None,
    robust: Annotated[
        bool,
        typer.Option(
            "--robust",
            help="Judge each candidate that meets the requirements also on the \\[uncertainty] samples (as balbot "
            "robust): the fraction of samples meeting them ranks first, the objective second.",
        ),
    ] = False,
    samples: Annotated[
        int | None,
        typer.Option("--samples", help="With --robust: samples per candidate. Default: \\[uncertainty] samples."),
    ] = None,
    json_out: JsonOption = False,
    workers: Annotated[
        int | None, typer.Option("--workers", min=1, help="Evaluate on a local Dask cluster of N worker processes.")
    ] = None,
    scheduler: Annotated[
        str | None, typer.Option("--scheduler", help="Evaluate on the Dask cluster at ADDRESS (e.g. tcp://host:8786).")
    ] = None,
) -> None:
    def run() -> None:
        from ...config import load_config
        from ...config.tune import parse_vary
        from ...tune.search import tune as search

        if workers is not None and scheduler is not None:
            fail("give --workers or --scheduler, not both")
        if samples is not None and (samples < 1 or not robust):
            fail(f"--samples {samples}: expected a whole number >= 1, with --robust")
        groups = parse_vary(vary, f"--vary {vary!r}") if vary is not None else None
        if budget is not None and budget < 1:
            fail(f"--budget {budget}: expected a whole number >= 1")
        if seed is not None and seed < 0:
            fail(f"--seed {seed}: expected a whole number >= 0")
        if time_limit is not None and not (math.isfinite(time_limit) and time_limit > 0):
            fail(f"--time-limit {time_limit:g}: expected a positive number of seconds")
        check_file_target("--write", write)
        cfg = load_config(config if config is not None else write)
        if robust and cfg.uncertainty is None:
            fail(f"--robust: {cfg.source} has no [uncertainty] table (see balbot robust --help)")
        show = is_tty() and not json_out

        def progress(n: int, total: int, best: Any) -> None:
            if not show:
                return
            state = "-" if best is None else ("feasible" if best.passed else "infeasible")
            j = "" if best is None or not best.passed else f", J = {best.objective:.4g}"
            typer.echo(f"\rbalbot tune: {n}/{total} evaluations, best {state}{j}   ", err=True, nl=False)

        with executor(workers, scheduler) as where:
            result = search(
                cfg,
                vary=groups,
                budget=budget,
                seed=seed,
                time_limit=time_limit,
                progress=progress,
                robust=robust,
                samples=samples,
                executor=where,
            )
        if show:
            typer.echo("", err=True)
        ok = result.best.passed and result.confirmed
        if write is not None and ok:
            _write(write, cfg, result)
        if json_out:
            typer.echo(result_json(result, write if ok else None))
        else:
            typer.echo(result_text(result, cfg.source))
            if write is not None and ok:
                typer.echo(f"wrote k10, k11, k20, yaw k and the outer gains to {write}")
        if not ok:
            why = ", ".join(c.label for c in result.best.failed) or result.best.error or "no candidate evaluated"
            fail(
                f"no candidate met every requirement; could not meet: {why}" + (" (nothing written)" if write else ""),
                EXIT_FAILURE,
            )

    guarded(run)

"""``balbot tune``: search gains that meet every requirement and minimise an objective."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from ...errors import EXIT_FAILURE, ConfigError
from ..common import ConfigOption, JsonOption, executor, fail, guarded, is_tty, load
from ..output import check_file_target, write_file

if TYPE_CHECKING:  # the core imports numpy: keep ``balbot --help`` fast
    from ...config import Config
    from ...tune.search import TuneResult

__all__ = ["tune"]


HELP = (
    "Search the gains that meet every [requirements] limit and minimise an objective.\n\n"
    "A seeded differential evolution (scipy) searches the groups of --vary: inner (three tilt/velocity "
    "poles, real or a conjugate pair plus a real one, placed by eq. 39), yaw (k of eq. 29), outer (a1, a2, "
    "a3 of eq. 25; a0 too when tune.bounds.a0 has an upper bound > 0). Every searched pole, the yaw pole "
    "included, lies left of max_pole_real ([tune], else [requirements], else -0.5 1/s). Each candidate is "
    "judged by the checks of balbot check (scenarios on the compiled batch engine, or the compiled firmware "
    "loop of a [firmware] config, as balbot robust runs it; margins only for candidates that pass the rest) "
    "and by the 3x time-scale separation balbot design warns about, unless [requirements] sets "
    "min_time_scale_separation itself. Objective J (default): the sum "
    "over the scenarios of max tilt (deg) + settling time (s; the duration if it never settles) + peak "
    "requested torque (N m), weights in [tune.objective]. Ranking: candidates meeting every requirement "
    "first (by J), then those failing one (by their summed relative violations), then those that could not be "
    "evaluated. The robust requirements (min_robust_fraction, min_recoverable_tilt_deg) are judged as "
    "balbot check judges them on every candidate meeting the others: one failing them is not feasible, it ranks "
    "after the feasible ones by how far it misses and before the nominal failures. --robust judges every "
    "candidate that meets the requirements also on the [uncertainty] "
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


def _unchanged(result: TuneResult) -> bool:
    """The best candidate is the start itself (the same gains, yaw k and outer gains):
    ``--write`` would only replace the config's poles by the gains they give."""
    best, start = result.best, result.start
    return (
        best.gains is not None
        and start.gains is not None
        and (best.gains.k10, best.gains.k11, best.gains.k20) == (start.gains.k10, start.gains.k11, start.gains.k20)
        and best.candidate.yaw_k == start.candidate.yaw_k
        and best.candidate.outer == start.candidate.outer
    )


def _write(path: Path, cfg: Config, result: TuneResult) -> None:
    """Store the best gains in ``path``: k10, k11, k20, the yaw k, the outer gains (comments kept; checked; atomic)."""
    from ...config import load_config
    from ...config.edit import checked, with_tuned_gains
    from ...present.tune_text import poles_text

    target = load_config(path)  # the file must be valid before we touch it
    if target.robot != cfg.robot:
        raise ConfigError(f"--write {path}: its [robot] differs from the robot of {cfg.source} that was tuned")
    b = result.best
    assert b.gains is not None
    gains = b.gains
    text = with_tuned_gains(
        target.text,
        gains,
        b.candidate.yaw_k,
        b.candidate.outer,
        note=f"balbot tune (seed {result.seed})",
        poles=poles_text(b) if b.candidate.poles else None,
    )

    def survived(new: Config) -> bool:
        g = new.controller.inner
        return (
            (g.k10, g.k11, g.k20) == (gains.k10, gains.k11, gains.k20)
            and new.controller.yaw.k == b.candidate.yaw_k
            and new.controller.outer == b.candidate.outer
        )

    write_file(path, checked(text, str(path), path.parent, survived, f"--write {path}: the gains"), option="--write")


def tune(
    config: ConfigOption = None,
    vary: Annotated[
        str | None,
        typer.Option("--vary", help="Gain groups to search, comma-separated: inner, yaw, outer. Default: [tune] vary."),
    ] = None,
    budget: Annotated[
        int | None, typer.Option("--budget", help="Most candidate evaluations. Default: [tune] budget (300).")
    ] = None,
    seed: Annotated[int | None, typer.Option("--seed", help="Seed of the optimiser. Default: [tune] seed (0).")] = None,
    time_limit: Annotated[
        float | None,
        typer.Option("--time-limit", help="Wall-clock limit of the search, s. Default: [tune] time_limit (600)."),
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
            help="Judge each candidate that meets the requirements also on the [uncertainty] samples (as balbot "
            "robust): the fraction of samples meeting them ranks first, the objective second.",
        ),
    ] = False,
    samples: Annotated[
        int | None,
        typer.Option("--samples", help="With --robust: samples per candidate. Default: [uncertainty] samples."),
    ] = None,
    json_out: JsonOption = False,
    workers: Annotated[
        int | None, typer.Option("--workers", min=1, help="Evaluate on a local Dask cluster of N worker processes.")
    ] = None,
    scheduler: Annotated[
        str | None, typer.Option("--scheduler", help="Evaluate on the Dask cluster at ADDRESS (e.g. tcp://host:8786).")
    ] = None,
    timings: Annotated[
        bool, typer.Option("--timings", help="Print where the wall time went on stderr (no output carries it).")
    ] = False,
) -> None:
    def run() -> None:
        from ...config.tune import parse_vary
        from ...present.tune_text import result_json, result_text, timings_text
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
        cfg = load(config if config is not None else write)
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
        if timings:
            typer.echo(timings_text(result), err=True)
        ok = result.best.passed and result.confirmed
        writes = write is not None and ok and not _unchanged(result)
        if writes:
            assert write is not None
            _write(write, cfg, result)
        if json_out:
            typer.echo(result_json(result, write if writes else None))
        else:
            typer.echo(result_text(result, cfg.source))
            if writes:
                typer.echo(f"wrote k10, k11, k20, yaw k and the outer gains to {write}")
            elif write is not None and ok:
                typer.echo(f"the starting gains are the best found: {write} left as it is")
        if not ok:
            why = ", ".join(c.label for c in result.best.failed) or result.best.error or "no candidate evaluated"
            fail(
                f"no candidate met every requirement; could not meet: {why}" + (" (nothing written)" if write else ""),
                EXIT_FAILURE,
            )

    guarded(run)

"""``balbot robust``: Monte Carlo over uncertain robots, and the region of attraction."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from ...errors import EXIT_FAILURE, EXIT_OK
from ..common import ConfigOption, JsonOption, executor, fail, guarded, is_tty
from ..output import check_folder_target, write_folder

if TYPE_CHECKING:
    from ...gate.robust_summary import RobustSummary

HELP = (
    "Will the gains hold on the real robot? Draws the robots of the config's \\[uncertainty] table (the "
    "controller keeps its nominal gains), runs every scenario on the nonlinear model (compiled batch "
    "engine) and, when \\[requirements] has loop limits, the tilt loop's margins, checks every sample "
    "against \\[requirements], and prints the fraction that meets them all (95 % Wilson interval), the "
    "fraction failing each requirement, the worst sample of each metric and the parameters the failures "
    "correlate with. With \\[robust.region] it maps the region of attraction (initial tilt x tilt rate, "
    "holding a point, under the torque limit). --out writes robust.json and samples.csv (one row per "
    "sample); --export-sample K writes sample K as a config (to --out, else to stdout) that `balbot "
    "simulate` reproduces. --workers N runs on a local Dask cluster (127.0.0.1), --scheduler ADDRESS on an "
    'existing one (pip install "balbot[distributed]"); results are identical either way. Exit 1 when '
    "min_robust_fraction or min_recoverable_tilt_deg of \\[requirements] fails."
)


def summary_text(s: RobustSummary) -> str:
    """One screen of results."""
    from ...gate.robust_summary import fall_limit_note

    ci = s.confidence_95
    frac = s.fraction
    lines = [
        f"balbot robust: {s.config}: {s.samples} samples (seed {s.seed}), nominal gains",
        "  varying: " + ", ".join(f"{p.name} ({p.distribution})" for p in s.parameters),
        f"  meet every requirement: {s.passed} of {s.samples} = {100 * (frac or 0):.1f} % "
        f"(95 % {ci.method} interval {100 * ci.low:.1f}-{100 * ci.high:.1f} %)",
    ]
    if s.model == "firmware":
        lines.append(
            "  scenarios: the firmware-faithful loop of [firmware], compiled; region of attraction: the continuous loop"
        )
    if not s.margins_checked:
        lines.append("  (no loop limits in [requirements]: margins not computed)")
    elif s.sampled_loops_checked:
        lines.append("  loops: continuous, and sampled at the firmware's sample time with each sample's own delay")
    elif s.sampled_loops_skipped:
        lines.append(
            "  loops: continuous only per sample (the sampled loops of [analysis] sample_time are checked per sample "
            "only with [firmware])"
        )
    if s.solver_failures:
        lines.append(f"  batch engine could not finish {s.solver_failures} samples (counted as failing)")
    failing = [f for f in s.requirements if f.fraction_failing > 0]
    if failing:
        lines.append("  failing:")
        for f in sorted(failing, key=lambda f: -f.fraction_failing):
            lines.append(f"    {100 * f.fraction_failing:5.1f} %  {f.requirement}")
    if s.correlations:
        lines.append("  failures correlate with:")
        for c in s.correlations[:5]:
            lines.append(
                f"    {c.parameter:<8} r = {c.r:+.2f}  (mean {c.mean_failing:.4g} failing, "
                f"{c.mean_passing:.4g} passing)"
            )
    lines.append("  worst samples:")
    for w in s.worst:
        params = ", ".join(f"{k}={v:.4g}" for k, v in w.parameters.items())
        value = "none" if w.value is None else f"{w.value:.4g}"
        lines.append(f"    {w.scope}: {w.metric} = {value} (sample {w.sample}: {params})")
    r = s.region
    if r is not None:
        tau = "unlimited" if r.tau_max is None else f"{r.tau_max:g} N m"
        lines.append(
            f"  region of attraction (torque {tau}): {100 * r.fraction_recovered:.1f} % of the grid recovered; "
            f"largest tilt recovered from rest {r.max_tilt_at_rest_deg:.2f} deg"
            + fall_limit_note(r.at_fall_limit, r.fall_deg)
        )
    sec = s.seconds
    lines.append(
        f"  time: sweep {sec['sweep']:.2f} s (simulation {sec['simulation']:.2f} s, margins {sec['margins']:.2f} s), "
        f"region {sec['region']:.2f} s"
    )
    return "\n".join(lines)


def robust(
    config: ConfigOption = None,
    samples: Annotated[
        int | None, typer.Option("--samples", "-n", min=1, help="Number of samples (default: [uncertainty] samples).")
    ] = None,
    seed: Annotated[int | None, typer.Option("--seed", min=0, help="Seed (default: [uncertainty] seed).")] = None,
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="Folder for robust.json and samples.csv (and sample-K.toml).")
    ] = None,
    json_out: JsonOption = False,
    workers: Annotated[
        int | None, typer.Option("--workers", min=1, help="Run on a local Dask cluster of N worker processes.")
    ] = None,
    scheduler: Annotated[
        str | None, typer.Option("--scheduler", help="Run on the Dask cluster at ADDRESS (e.g. tcp://host:8786).")
    ] = None,
    export_sample: Annotated[
        int | None, typer.Option("--export-sample", min=0, help="Write sample K's robot as a config.")
    ] = None,
    region: Annotated[
        bool, typer.Option("--region/--no-region", help="Map the region of attraction of [robust.region].")
    ] = True,
    chunk: Annotated[int, typer.Option("--chunk", min=1, help="Samples per chunk (unit of work).")] = 250,
) -> None:
    def run() -> int:
        from ...config import load_config
        from ...gate.robust_checks import samples_csv
        from ...gate.verdict import robust_checks, robustness
        from ...pipeline.robust import run_robust, sample_config

        if workers is not None and scheduler is not None:
            fail("give --workers or --scheduler, not both")
        check_folder_target("--out", out)
        cfg = load_config(config)
        n_total = samples if samples is not None else (cfg.uncertainty.samples if cfg.uncertainty else 0)

        def sweep(executor: Any, progress: Any) -> Any:
            return run_robust(
                cfg, samples=samples, seed=seed, chunk=chunk, executor=executor, progress=progress, region=region
            )

        def with_progress(executor: Any) -> Any:
            if not is_tty():
                return sweep(executor, None)
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

            with Progress(
                TextColumn("balbot robust"), BarColumn(), TextColumn("{task.completed}/{task.total} samples"),
                TimeElapsedColumn(), transient=True, console=_stderr_console(),
            ) as bar:  # fmt: skip
                task = bar.add_task("samples", total=n_total)
                return sweep(executor, lambda k: bar.advance(task, k))

        with executor(workers, scheduler) as where:
            result = with_progress(where)
        evidence = robustness(cfg, run=result)  # judged as balbot check judges them
        assert evidence is not None and evidence.samples is not None and evidence.summary is not None
        verdicts, summ = evidence.samples, evidence.summary
        checks = robust_checks(cfg.requirements, evidence)
        data = summ.to_json()
        data["checks"] = [
            {"name": c.name, "value": c.value, "limit": c.limit, "passed": c.passed, "detail": c.detail} for c in checks
        ]
        exported = sample_config(result, export_sample) if export_sample is not None else None
        if out is not None:
            files: dict[str, Any] = {
                "robust.json": lambda: json.dumps(data, indent=2, allow_nan=False) + "\n",
                "samples.csv": lambda: samples_csv(result, verdicts),
            }
            if exported is not None:
                files[f"sample-{export_sample}.toml"] = exported
            write_folder(out, files, option="--out")
        if exported is not None and out is None:
            typer.echo(exported, nl=False)
        elif json_out:
            typer.echo(json.dumps(data, indent=2, allow_nan=False))
        else:
            typer.echo(summary_text(summ))
            for c in checks:
                typer.echo(f"  {'PASS' if c.passed else 'FAIL'}  {c.name}: {c.describe()}  ({c.detail})")
            if out is not None:
                typer.echo(f"wrote {out}/")
        return EXIT_OK if all(c.passed for c in checks) else EXIT_FAILURE

    raise typer.Exit(guarded(run))


def _stderr_console() -> Any:
    from rich.console import Console

    return Console(stderr=True)

"""``balbot robust``: Monte Carlo over uncertain robots, and the region of attraction."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from ...errors import EXIT_FAILURE, EXIT_OK
from ..common import ConfigOption, JsonOption, executor, fail, guarded, is_tty, load
from ..output import check_folder_target, write_folder

if TYPE_CHECKING:
    from ...config import Config

HELP = (
    "Will the gains hold on the real robot? Draws the robots of the config's [uncertainty] table (the "
    "controller keeps its nominal gains), runs every scenario on the nonlinear model (compiled batch "
    "engine) and, when [requirements] has loop limits, the tilt loop's margins, checks every sample "
    "against [requirements], and prints the fraction that meets them all (95 % Wilson interval), the "
    "fraction failing each requirement, the worst sample of each metric and the parameters the failures "
    "correlate with. With [robust.region] it maps the region of attraction (initial tilt x tilt rate, "
    "holding a point, under the torque limit). --out writes robust.json and samples.csv (one row per "
    "sample); --export-sample K runs sample K alone (its index is checked first) and writes it as a config "
    "(to --out, else to stdout) that `balbot simulate` reproduces, saying on stderr which requirements it "
    "fails. --workers N runs on a local Dask cluster (127.0.0.1), --scheduler ADDRESS on an "
    'existing one (pip install "balbot[distributed]"); results are identical either way. Exit 1 when '
    "min_robust_fraction or min_recoverable_tilt_deg of [requirements] fails."
)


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
    timings: Annotated[
        bool, typer.Option("--timings", help="Print where the wall time went on stderr (no output carries it).")
    ] = False,
) -> None:
    def run() -> int:
        from ...gate.robust_checks import samples_csv
        from ...gate.verdict import judge_sweep
        from ...present.robust_text import checks_text, compile_notice_text, robust_json, summary_text, timings_text

        if workers is not None and scheduler is not None:
            fail("give --workers or --scheduler, not both")
        check_folder_target("--out", out)
        cfg = load(config)
        if export_sample is not None:
            return _export(cfg, export_sample, samples, seed, out)
        n_total = samples if samples is not None else (cfg.uncertainty.samples if cfg.uncertainty else 0)
        if is_tty():  # beside the progress bar: say so before a first compilation takes its seconds
            notice = compile_notice_text(cfg, samples=n_total, in_process=workers is None and scheduler is None)
            if notice is not None:
                typer.echo(notice, err=True)
        with executor(workers, scheduler) as where, _progress_bar(n_total) as advance:
            evidence, checks = judge_sweep(
                cfg, samples=samples, seed=seed, chunk=chunk, executor=where, progress=advance, region=region
            )
        run, verdicts, summ = evidence.run, evidence.samples, evidence.summary
        assert run is not None and verdicts is not None and summ is not None
        if timings:
            typer.echo(timings_text(run.timings), err=True)
        if out is not None:
            files: dict[str, Any] = {
                "robust.json": lambda: robust_json(summ, checks) + "\n",
                "samples.csv": lambda: samples_csv(run, verdicts),
            }
            write_folder(out, files, option="--out")
        if json_out:
            typer.echo(robust_json(summ, checks))
        else:
            typer.echo(summary_text(summ))
            if checks:
                typer.echo(checks_text(checks))
            if out is not None:
                typer.echo(f"wrote {out}/")
        return EXIT_OK if all(c.passed for c in checks) else EXIT_FAILURE

    raise typer.Exit(guarded(run))


def _export(cfg: Config, k: int, samples: int | None, seed: int | None, out: Path | None) -> int:
    """``--export-sample K``: sample K alone (its index checked first), its config to ``out`` or stdout,
    what it meets on stderr."""
    from ...config import DEFAULT_CONFIG_NAME
    from ...config.edit import rebased_data_files
    from ...gate.robust_checks import judge_sample
    from ...numfmt import fmt_num
    from ...pipeline.robust import sample_config

    run, checks = judge_sample(cfg, k, samples=samples, seed=seed)
    text = sample_config(run, k)
    if cfg.source != DEFAULT_CONFIG_NAME:  # its data files are relative to the config's folder, not out's
        text = rebased_data_files(text, Path(cfg.source).parent, out)
    params = ", ".join(f"{name} = {fmt_num(float(v))}" for name, v in zip(run.names, run.values[0], strict=True))
    failed = [c.label for c in checks if not c.passed]
    verdict = "fails " + ", ".join(failed) if failed else "meets every requirement"
    typer.echo(f"balbot: sample {k} ({params}) {verdict}", err=True)
    if out is None:
        typer.echo(text, nl=False)
    else:
        write_folder(out, {f"sample-{k}.toml": text}, option="--out")
        typer.echo(f"wrote {out}/sample-{k}.toml")
    return EXIT_OK


@contextmanager
def _progress_bar(total: int) -> Iterator[Callable[[int], None] | None]:
    """A bar of the samples done on stderr (a terminal only): the callback of the sweep, or ``None``."""
    if not is_tty():
        yield None
        return
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(
        TextColumn("balbot robust"), BarColumn(), TextColumn("{task.completed}/{task.total} samples"),
        TimeElapsedColumn(), transient=True, console=_stderr_console(),
    ) as bar:  # fmt: skip
        task = bar.add_task("samples", total=total)
        yield lambda k: bar.advance(task, k)


def _stderr_console() -> Any:
    from rich.console import Console

    return Console(stderr=True)

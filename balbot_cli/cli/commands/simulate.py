"""``balbot simulate``: the cascade controller on the nonlinear model."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from ...errors import EXIT_FAILURE, EXIT_OK
from ..common import ConfigOption, JsonOption, StageProgress, fail, guarded, load
from ..output import check_file_target, check_folder_target, write_file, write_folder

if TYPE_CHECKING:
    from ...simulation import SimResult


def write_run(res: SimResult, out: Path, loop: dict[str, object] | None = None) -> None:
    """Write trajectory.csv, metrics.json (with ``loop``: which loop ran) and the PNG figures into ``out``.

    All or nothing, other files in ``out`` kept (:func:`balbot_cli.cli.output.write_folder`).
    """
    from ...present.plots_sim import SIM_FIGURES, figure_bytes
    from ...present.simulate_text import metrics_json, trajectory_csv

    files: dict[str, Any] = {
        "trajectory.csv": lambda: trajectory_csv(res),
        "metrics.json": lambda: metrics_json(res, loop),
    }
    for stem, make in SIM_FIGURES:
        files[f"{stem}.png"] = lambda make=make: figure_bytes(make(res), "png")
    write_folder(out, files, option="--out")


def simulate(
    scenario: Annotated[str | None, typer.Argument(help="Scenario name from the config (e.g. circle, line).")] = None,
    config: ConfigOption = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out", "-o", help="Folder for trajectory.csv, metrics.json and the PNG figures (path, v, tilt, torque)."
        ),
    ] = None,
    json_out: JsonOption = False,
    list_: Annotated[bool, typer.Option("--list", help="List the config's scenarios and exit.")] = False,
    ideal: Annotated[
        bool,
        typer.Option("--ideal", help="Run the ideal continuous loop even when the config has a [firmware] table."),
    ] = False,
    controller: Annotated[
        str,
        typer.Option(
            "--controller",
            help="Controller in the firmware loop: python, or c (the `balbot export c` code, compiled with cc "
            "and called through ctypes).",
        ),
    ] = "python",
    telemetry: Annotated[
        Path | None,
        typer.Option(
            "--telemetry",
            help="Also write the run as a balbot-telemetry/1 log (CSV, one row per controller sample: what the "
            "firmware saw and the torques it commanded), the input of balbot identify; needs [firmware].",
        ),
    ] = None,
    engine: Annotated[
        str | None,
        typer.Option(
            "--engine",
            help="What integrates the continuous loop: auto (the compiled kernel when numba's cache already "
            "holds it, else scipy), scipy (solve_ivp), or compiled (the numba kernel; compiles it the first "
            "time, ~10 s, then cached). Default: [simulation] engine, else auto.",
        ),
    ] = None,
) -> None:
    r"""Simulate a scenario: the full cascade controller on the nonlinear model.

    With a [firmware] table the scenario runs as the firmware runs it: the sampled
    controller at firmware.sample_time with its delay, the [sensors] and [motor] models;
    --ideal runs the continuous controller with exact state instead. --telemetry F.csv
    writes that run as the firmware would log it (balbot-telemetry/1: a row per sample,
    the sensors as the controller saw them and the torques it commanded; with
    [firmware.excitation] an identification run), the input of balbot identify. Exit
    code 1 when the robot falls over (|alpha| beyond simulation.fall_deg).
    """

    def run(bar: StageProgress | None) -> int:
        from ...pipeline import simulate_scenario
        from ...present.simulate_text import loop_of, metrics_json, model_text, summary_text

        check_folder_target("--out", out)
        check_file_target("--telemetry", telemetry)
        cfg = load(config)
        if list_:
            for s in cfg.scenarios:
                typer.echo(f"{s.name}\t{s.reference}\t{s.duration:g} s")
            return EXIT_OK
        if scenario is None:
            names = ", ".join(s.name for s in cfg.scenarios) or "none"
            fail(f"name a scenario (known in {cfg.source}: {names}), or use --list")
        if controller not in ("python", "c"):
            fail(f"--controller {controller}: expected python or c")
        from ...pipeline import simulation_engine

        which = simulation_engine(cfg, ideal=ideal, engine=engine)  # usage errors before any work
        sampled = None
        if controller == "c":
            if cfg.firmware is None or ideal:
                fail("--controller c runs the exported C controller in the firmware loop: it needs a [firmware] table"
                     + (" and no --ideal" if ideal else f" in {cfg.source}"))  # fmt: skip
            from ...export import CompiledController, find_compiler, render_c

            find_compiler()
            export = render_c(cfg, "double")
            sampled = CompiledController(export.files, "double", [r.cname for r in export.references])
        if bar is not None:
            bar.stage(f"scenario {scenario}")
        if which == "compiled" and engine == "compiled":
            from ...simulation.batch import kernel_cached

            if not kernel_cached():
                typer.echo("balbot: compiling the simulation kernel (once, ~10 s; then cached by numba)", err=True)
        tick = bar.tick if bar is not None else None
        log = None
        if telemetry is not None:
            from ...pipeline.identify import telemetry_comments, telemetry_run

            if ideal:
                fail("--telemetry writes the firmware's samples: not with --ideal")
            res, log = telemetry_run(cfg, scenario, controller=sampled, progress=tick)
        else:
            res = simulate_scenario(cfg, scenario, ideal=ideal, controller=sampled, progress=tick, engine=which)
        if bar is not None and out is not None:
            bar.stage(f"writing {out}/")
        model = model_text(cfg, ideal, controller, res.engine)
        loop = loop_of(cfg, ideal, controller)
        if out is not None:
            write_run(res, out, loop)
        if log is not None and telemetry is not None:
            from ...identify import format_telemetry

            text = format_telemetry(log, comments=telemetry_comments(cfg, res.scenario))
            write_file(telemetry, text, option="--telemetry")
            where = f"balbot: wrote {telemetry} ({len(log)} samples)"
            typer.echo(where, err=True)
        if json_out:
            typer.echo(metrics_json(res, loop), nl=False)
        else:
            typer.echo(summary_text(res, model))
            if out is not None:
                typer.echo(f"wrote {out}/ (trajectory.csv, metrics.json and the figures)")
        if res.metrics.fell:
            typer.echo(f"balbot: {res.scenario}: the robot {res.status}", err=True)
            return EXIT_FAILURE
        return EXIT_OK

    code = guarded(run, progress="simulate")
    raise typer.Exit(code)

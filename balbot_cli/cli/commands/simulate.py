"""``balbot simulate``: the cascade controller on the nonlinear model."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from ...errors import EXIT_FAILURE, EXIT_OK
from ..common import ConfigOption, JsonOption, StageProgress, fail, guarded
from ..output import check_folder_target, write_folder

if TYPE_CHECKING:
    from ...config import Config
    from ...simulation import SimResult

CSV_COLUMNS = (
    "t", "x", "y", "theta", "alpha", "alpha_dot", "v", "theta_dot",
    "x_ref", "y_ref", "theta_ref", "v_ref", "theta_dot_ref", "v_d", "theta_dot_d",
    "tau1", "tau2", "d", "d_v", "d_n", "e1", "e2", "e3", "saturated", "tau1_requested", "tau2_requested",
)  # fmt: skip
"""Columns of trajectory.csv; a firmware run adds the measurement its controller saw
(:data:`balbot_cli.simulation.MEASURED_NAMES`)."""


def trajectory_csv(res: SimResult) -> str:
    """The run as CSV text, one row per logged sample, SI units and radians."""
    import numpy as np

    cols = [res.t, res.states[:, 0], res.states[:, 1], res.theta, res.states[:, 4], res.states[:, 5],
            res.states[:, 6], res.states[:, 7]]  # fmt: skip
    names = list(CSV_COLUMNS)
    names += [n for n in res.signal_names if n not in CSV_COLUMNS and n not in names]
    cols += [res.signal(n) for n in names[8:]]
    table = np.column_stack(cols)
    lines = [",".join(names)]
    lines += [",".join(f"{v:.10g}" for v in row) for row in table]
    return "\n".join(lines) + "\n"


def metrics_json(res: SimResult) -> str:
    """The run's metrics as pretty JSON."""
    data = {"scenario": res.scenario, "status": res.status, **res.metrics.as_dict(), "engine": res.engine}
    return json.dumps(data, indent=2, sort_keys=False) + "\n"


def write_run(res: SimResult, out: Path) -> None:
    """Write trajectory.csv, metrics.json and the PNG figures into ``out``.

    All or nothing, other files in ``out`` kept (:func:`balbot_cli.cli.output.write_folder`).
    """
    from ...present.plots_sim import SIM_FIGURES, figure_bytes

    files: dict[str, Any] = {
        "trajectory.csv": lambda: trajectory_csv(res),
        "metrics.json": lambda: metrics_json(res),
    }
    for stem, make in SIM_FIGURES:
        files[f"{stem}.png"] = lambda make=make: figure_bytes(make(res), "png")
    write_folder(out, files, option="--out")


def summary_text(res: SimResult, model: str = "") -> str:
    """One screen of metrics; ``model`` says which loop ran."""
    m = res.metrics
    settle = "never" if m.settling_time is None else f"{m.settling_time:.2f} s"
    rows = [
        f"scenario {res.scenario}: {res.status}" + (f" ({model})" if model else ""),
        f"  max |alpha|        {m.max_tilt_deg:9.3f} deg",
        f"  RMS error d        {m.rms_error:9.4f} m",
        f"  final error d      {m.final_error:9.4f} m",
        f"  settling (5 cm)    {settle:>9}",
        f"  peak |tau|         {m.peak_torque:9.3f} N m applied",
        f"  peak |tau| asked   {m.peak_torque_requested:9.3f} N m requested by the law",
        f"  min v              {m.min_v:9.3f} m/s",
        f"  time saturated     {m.saturated_time:9.3f} s",
        f"  sgn(d_v) switches  {m.switches:9d}",
        f"  duration           {res.t[-1]:9.2f} s ({res.nfev} rhs evaluations)",
    ]
    return "\n".join(rows)


ENGINE_TEXT = {
    "scipy": "scipy solve_ivp",
    "compiled": "compiled engine, Dormand-Prince 5(4)",
}
"""How :func:`model_text` names the engine of a continuous-loop run."""


def model_text(cfg: Config, ideal: bool, controller: str = "python", engine: str | None = None) -> str:
    """Which loop a run used, e.g. ``firmware loop, Ts = 0.01 s, delay 0.002 s`` or
    ``ideal continuous loop, compiled engine, Dormand-Prince 5(4)``."""
    fw = cfg.firmware
    if fw is None or ideal:
        text = "ideal continuous loop"
        if engine is not None:
            method = f" {cfg.simulation.method}" if engine == "scipy" else ""
            text += f", {ENGINE_TEXT.get(engine, engine)}{method}"
        return text
    parts = [f"firmware loop, Ts = {fw.sample_time:g} s, delay {fw.delay:g} s"]
    parts.append("sensors modelled" if cfg.sensors is not None else "exact sensors")
    if cfg.motor is not None:
        parts.append("motor limit")
    if controller != "python":
        parts.append(f"{controller} controller")
    return ", ".join(parts)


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
        typer.Option("--ideal", help="Run the ideal continuous loop even when the config has a \\[firmware] table."),
    ] = False,
    controller: Annotated[
        str,
        typer.Option(
            "--controller",
            help="Controller in the firmware loop: python, or c (the `balbot export c` code, compiled with cc "
            "and called through ctypes).",
        ),
    ] = "python",
    engine: Annotated[
        str | None,
        typer.Option(
            "--engine",
            help="What integrates the continuous loop: auto (the compiled kernel when numba's cache already "
            "holds it, else scipy), scipy (solve_ivp), or compiled (the numba kernel; compiles it the first "
            "time, ~20 s, then cached). Default: \\[simulation] engine, else auto.",
        ),
    ] = None,
) -> None:
    r"""Simulate a scenario: the full cascade controller on the nonlinear model.

    With a \[firmware] table the scenario runs as the firmware runs it: the sampled
    controller at firmware.sample_time with its delay, the \[sensors] and \[motor] models;
    --ideal runs the continuous controller with exact state instead. Exit code 1 when
    the robot falls over (|alpha| beyond simulation.fall_deg).
    """

    def run(bar: StageProgress | None) -> int:
        from ...config import load_config
        from ...pipeline import simulate_scenario

        check_folder_target("--out", out)
        cfg = load_config(config)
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
                typer.echo("balbot: compiling the simulation kernel (once, ~20 s; then cached by numba)", err=True)
        tick = bar.tick if bar is not None else None
        res = simulate_scenario(cfg, scenario, ideal=ideal, controller=sampled, progress=tick, engine=which)
        if bar is not None and out is not None:
            bar.stage(f"writing {out}/")
        model = model_text(cfg, ideal, controller, res.engine)
        if out is not None:
            write_run(res, out)
        if json_out:
            typer.echo(metrics_json(res), nl=False)
        elif out is None:
            typer.echo(summary_text(res, model))
        else:
            typer.echo(f"{res.scenario}: {res.status}; wrote {out}/")
        if res.metrics.fell:
            typer.echo(f"balbot: {res.scenario}: the robot {res.status}", err=True)
            return EXIT_FAILURE
        return EXIT_OK

    code = guarded(run, progress="simulate")
    raise typer.Exit(code)

"""``balbot identify``: the robot's keys from its own telemetry (grey-box, eq. 12), with honest uncertainty."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from ...errors import ConfigError
from ..common import ConfigOption, JsonOption, fail, guarded, load
from ..output import check_file_target, check_folder_target, write_file, write_folder

if TYPE_CHECKING:
    from ...identify import IdentifyResult

__all__ = ["HELP", "identify", "read_log"]

HELP = (
    "Identify the robot from its own telemetry: fit --fit keys of [robot] (and the sensors' gyro_bias_dps, "
    "tilt_offset_deg) to one or more balbot-telemetry/1 logs (CSV: t, tilt, tilt_rate, phi_right, phi_left, "
    "tau_right, tau_left [, yaw_rate]; other names and units through [identify.columns]).\n\n"
    "The config gives the start and every key not fitted. A row's torque acts from its t plus [firmware] delay "
    "(0 without [firmware]) until the next row's. Each log is cut into segments of --horizon seconds, each "
    "with its own initial state (multiple shooting), and the keys are fitted by Levenberg-Marquardt with the "
    "initial states profiled out.\n\n"
    "Prints each key's start, estimate, sd, 95 % interval and change (a key the logs cannot determine is "
    "reported not identifiable, with the reason), the strong correlations, the fit of each log per channel "
    "(% of the horizon's prediction, as MATLAB's compare) and the whiteness of the residuals. --json prints "
    "the balbot-identify/1 document; --out DIR writes identify.json and, per log, fit-LOG.png (measured and "
    "predicted) and whiteness-LOG.png (residual autocorrelation with its 95 % band).\n\n"
    "--write F stores the estimates in F's [robot] / [sensors] and each fitted key's sd as its "
    '[uncertainty] entry { normal = "x%" } (so that balbot robust sweeps the robot as measured), keeping '
    "every comment; a key that is not identifiable is not written. Without --config, F is also the config.\n\n"
    "Exit 0; 2 for bad input (one line naming the file, line and column of a bad log), 3 when the estimator "
    "does not converge."
)


def read_log(path: Path, option: str = "LOG") -> bytes:
    """The bytes of a log file a user named; ConfigError (one line, exit 2) when it cannot be read."""
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"{option} {path}: no such file") from None
    except IsADirectoryError:
        raise ConfigError(f"{option} {path}: is a folder, expected a balbot-telemetry/1 log (CSV)") from None
    except OSError as exc:
        raise ConfigError(f"{option} {path}: cannot read: {exc.strerror or exc}") from None


def _out_files(result: IdentifyResult) -> dict[str, Any]:
    from ...present.identify_text import identify_json
    from ...present.plots_identify import figure_files
    from ...present.plots_sim import figure_bytes

    files: dict[str, Any] = {"identify.json": lambda: identify_json(result)}
    for name, draw in figure_files(result.logs):
        files[name] = lambda draw=draw: figure_bytes(draw(), "png")
    return files


def identify(
    logs: Annotated[
        list[Path],
        typer.Argument(
            help="Telemetry logs (balbot-telemetry/1 CSV) to estimate from.", metavar="LOG...", show_default=False
        ),
    ],
    config: ConfigOption = None,
    fit: Annotated[
        str | None,
        typer.Option(
            "--fit",
            help="Keys to fit, comma-separated: any [robot] key but tau_max (m0, mw, Jx, Jy, Jz, l, r, b, g), "
            "gyro_bias_dps, tilt_offset_deg; e.g. l,Jy,Jz,gyro_bias_dps. The others keep the config's values.",
        ),
    ] = None,
    validate: Annotated[
        list[Path] | None,
        typer.Option("--validate", help="A log only replayed on the estimate (its fit shows overfitting); repeatable."),
    ] = None,
    horizon: Annotated[
        float, typer.Option("--horizon", help="Prediction horizon of the segments and of the fits, s.")
    ] = 0.5,
    json_out: JsonOption = False,
    out: Annotated[
        Path | None,
        typer.Option("--out", "-o", help="Folder for identify.json and the fit and whiteness PNGs of each log."),
    ] = None,
    write: Annotated[
        Path | None,
        typer.Option(
            "--write",
            "-w",
            help="Store the estimates in this TOML file's [robot] / [sensors] and their sds in [uncertainty], "
            "keeping its comments; checked and written atomically.",
        ),
    ] = None,
) -> None:
    def run() -> None:
        from ...config import load_config
        from ...pipeline.identify import firmware_delay, fit_keys, identified_config, identify_config, read_logs
        from ...present.identify_text import identify_json, identify_text

        check_folder_target("--out", out)
        check_file_target("--write", write)
        if fit is None:
            fail("--fit KEYS is required: the keys to fit, e.g. --fit l,Jy,gyro_bias_dps")
        if not (math.isfinite(horizon) and horizon > 0.0):
            fail(f"--horizon {horizon!r}: expected a positive number of seconds")
        cfg = load(config if config is not None else write)
        keys = fit_keys(cfg, fit)
        est = read_logs(cfg, [(str(p), read_log(p)) for p in logs])
        val = read_logs(cfg, [(str(p), read_log(p, "--validate")) for p in validate or ()])
        result = identify_config(cfg, est, fit=keys, validate=val, horizon=horizon)
        written = None
        if write is not None:
            target = cfg if config is None else load_config(write)
            written = identified_config(target, cfg, result, folder=write.parent)
        if out is not None:
            write_folder(out, _out_files(result), option="--out")
        if written is not None and write is not None:
            write_file(write, written.text, option="--write")

        def say(message: str) -> None:
            typer.echo(f"balbot: {message}" if json_out else message, err=json_out)

        if json_out:
            typer.echo(identify_json(result), nl=False)
        else:
            typer.echo(identify_text(result, config=cfg.source, delay=firmware_delay(cfg)))
        if written is not None:
            keys_written = ", ".join(written.written) or "no key"
            say(f"wrote {keys_written} and their [uncertainty] to {write}")
            for key, why in written.skipped:
                say(f"not written: {key}: {why}")
        if out is not None:
            say(f"wrote {out}/")

    guarded(run)

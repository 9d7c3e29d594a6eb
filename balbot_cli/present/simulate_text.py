"""The outputs of ``balbot simulate``: the trajectory as CSV, the metrics as JSON, a screen of text."""

from __future__ import annotations

import json

from ..config import Config
from ..simulation import FirmwareSettings, SimResult

__all__ = [
    "CSV_COLUMNS",
    "ENGINE_TEXT",
    "engine_text",
    "excitation_text",
    "loop_of",
    "metrics_json",
    "model_text",
    "summary_text",
    "trajectory_csv",
]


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


def loop_of(cfg: Config, ideal: bool, controller: str = "python") -> dict[str, object]:
    """Which loop a run is, for ``metrics.json``: ``{"loop": "continuous"}``, or the firmware
    loop with the controller that ran in it (``python``, or ``c``: the compiled export), its
    sample time and delay (s) and whether sensors and a motor were modelled."""
    fw = cfg.firmware
    if fw is None or ideal:
        return {"loop": "continuous"}
    return {
        "loop": "firmware",
        "controller": controller,
        "sample_time": fw.sample_time,
        "delay": fw.delay,
        "sensors": cfg.sensors is not None,
        "motor": cfg.motor is not None,
    }


def metrics_json(res: SimResult, loop: dict[str, object] | None = None) -> str:
    """The run's metrics as pretty JSON, with the engine and, given, the loop (:func:`loop_of`)."""
    data = {"scenario": res.scenario, "status": res.status, **res.metrics.as_dict(), "engine": res.engine}
    data.update(loop or {})
    return json.dumps(data, indent=2, sort_keys=False) + "\n"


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


def excitation_text(fw: FirmwareSettings) -> str:
    """``PRBS excitation 0.3 N m from 2 s to 12 s``: the ``[firmware.excitation]`` of a
    firmware loop (amplitude, N m; its window, s), or ``""`` without one."""
    exc = fw.excitation
    if exc is None:
        return ""
    until = "" if exc.stop < 0 else f" to {exc.stop * fw.sample_time:g} s"
    return f"PRBS excitation {exc.amplitude:g} N m from {exc.start * fw.sample_time:g} s{until}"


def model_text(cfg: Config, ideal: bool, controller: str = "python", engine: str | None = None) -> str:
    """Which loop a run used, e.g. ``firmware loop, Ts = 0.01 s, delay 0.002 s`` or
    ``ideal continuous loop, compiled engine, Dormand-Prince 5(4)``; a firmware loop with
    ``[firmware.excitation]`` names its PRBS (amplitude, N m; start and stop, s)."""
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
    if fw.excitation is not None:  # the identification PRBS is in every torque of the run: say so
        parts.append(excitation_text(fw))
    if controller != "python":
        parts.append(f"{controller} controller")
    return ", ".join(parts)


def engine_text(cfg: Config, engine: str, *, firmware: bool) -> str:
    """What integrated a run, for the report: the firmware loop's stepper, the compiled kernel or scipy.

    Parameters
    ----------
    cfg : Config
        The config the run is of (its ``[simulation] method`` and ``[firmware]``).
    engine : str
        The run's ``engine`` (:attr:`balbot_cli.simulation.SimResult.engine`).
    firmware : bool
        The run is the firmware-faithful loop (it takes its own stepper whatever the engine).
    """
    if firmware and cfg.firmware is not None:
        return (
            f"the firmware loop (the sampled controller every {cfg.firmware.sample_time:g} s), "
            "integrated between its instants by scipy DOP853"
        )
    if engine == "scipy":
        return f"{ENGINE_TEXT['scipy']} {cfg.simulation.method}"
    return ENGINE_TEXT.get(engine, engine)

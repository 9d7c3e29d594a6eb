"""Loading and validating ``balbot.toml``: one file for robot, controller, scenarios, limits.

Every user error raises :class:`~balbot_cli.errors.ConfigError` with a one-line
message naming the file, the key path and the value, and what was expected.

Units are SI; angles are radians unless the key name ends in ``_deg``.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import replace
from importlib import resources
from pathlib import Path
from typing import Any

from ..catalogue import Requirement, requirements
from ..controller import OuterLoop, YawLoop
from ..design import check_lqr_weights, check_poles
from ..errors import ConfigError
from ..model import RobotParams
from ..simulation import COMPILED_METHODS, ENGINES, SimulationSettings
from .bounds import RANGES
from .firmware import read_firmware
from .identify import read_identify, read_model_validation
from .reader import Table, fmt_toml_value, parse_complex
from .schema import (
    DEFAULT_CONFIG_NAME,
    DEFAULT_REQUIREMENTS,
    AnalysisSettings,
    Config,
    Controller,
    Initial,
    InnerLoop,
    Limits,
    Requirements,
    Scenario,
)
from .tune import read_tune
from .uncertainty import parse_robust_tables
from .waypoints import DataReader, load_waypoints

__all__ = ["config_mapping", "default_config_text", "load_config", "loads_config", "read_user_file"]

REFERENCE_KINDS = ("circle", "line", "figure8", "waypoints")

REQUIRED_TABLES = ("robot", "controller.inner", "controller.yaw", "controller.outer")
"""Tables every config must have (reported together when several are missing)."""

MAX_OUTPUT_DT = 0.02
"""Largest logging step, s: the metrics (max tilt, peak torque, ...) come from the samples."""
MAX_SAMPLES = 1e7
"""Most logged samples a scenario may ask for."""
MAX_RATE = 1e3
"""Largest turn rate of a circle reference, rad/s."""


def _robot(t: Table) -> RobotParams:
    t.declare("m0", "mw", "Jx", "Jy", "Jz", "l", "r", "b", "g", "tau_max")
    p: dict[str, Any] = dict(
        m0=t.ranged("m0", "body mass, kg", RANGES["robot.m0"]),
        mw=t.ranged("mw", "mass of one wheel, kg", RANGES["robot.mw"]),
        Jx=t.ranged("Jx", "body inertia about the forward axis, kg m^2", RANGES["robot.Jx"]),
        Jy=t.ranged("Jy", "body inertia about the axle, kg m^2", RANGES["robot.Jy"]),
        Jz=t.ranged("Jz", "body inertia about the vertical axis, kg m^2", RANGES["robot.Jz"]),
        l=t.ranged("l", "CG height above the axle; l = 0 would be no pendulum", RANGES["robot.l"]),
        r=t.ranged("r", "wheel radius, m", RANGES["robot.r"]),
        b=t.ranged("b", "axle length, m", RANGES["robot.b"]),
        g=t.ranged("g", "gravity, m/s^2", RANGES["robot.g"], default=9.81),
        tau_max=t.ranged("tau_max", "actuator limit per wheel, N m", RANGES["robot.tau_max"], default=None),
    )
    t.finish()
    jx, jy, jz = p["Jx"], p["Jy"], p["Jz"]
    for name, a, others in (("Jx", jx, jy + jz), ("Jy", jy, jx + jz), ("Jz", jz, jx + jy)):
        if a > others * (1 + 1e-12):
            raise t.error(
                name,
                a,
                f"violates the triangle inequality of principal inertias (Jx = {jx:g}, Jy = {jy:g}, Jz = {jz:g} "
                f"kg m^2: each must be <= the sum of the other two, here {others:g} kg m^2)",
            )
    return RobotParams(**p)


def _lqr(t: Table) -> InnerLoop:
    t.declare("q", "r")
    q = t.raw("q") if t.has("q") else None
    if q is None:
        raise t.missing("q", "state weights [q_alpha, q_alpha_dot, q_v]")
    if not isinstance(q, list) or len(q) != 3 or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in q):
        raise t.error("q", q, "expected three numbers [q_alpha, q_alpha_dot, q_v] (weights on eq. 31's states)")
    r = t.number("r", "weight on u2^2, 1/(N m)^2")
    try:
        weights = check_lqr_weights(tuple(q), r)
    except (ValueError, OverflowError) as exc:
        bad = "r" if "r (the weight" in str(exc) else "q"
        raise t.error(bad, t.data[bad], str(exc)) from None
    t.finish()
    return InnerLoop(lqr=weights)


def _inner(t: Table) -> InnerLoop:
    t.declare("poles", "k10", "k11", "k20", "lqr", "acceleration_feedforward")
    ff = t.boolean(
        "acceleration_feedforward", "feed the reference's acceleration forward (not the paper's)", default=False
    )
    return replace(_inner_law(t), acceleration_feedforward=ff)


def _inner_law(t: Table) -> InnerLoop:
    gains = [k for k in ("k10", "k11", "k20") if t.has(k)]
    given = [k for k in ("poles", "lqr") if t.has(k)] + gains[:1]
    if len(given) > 1:
        what = {"poles": "poles", "lqr": "lqr", **dict.fromkeys(gains, "k10, k11, k20")}
        raise t.error(
            given[1],
            t.data[given[1]],
            f"give one of poles, k10, k11, k20 or lqr, not both {what[given[0]]} and {what[given[1]]}",
        )
    if t.has("lqr"):
        inner = _lqr(t.sub("lqr"))
        t.finish()
        return inner
    if t.has("poles"):
        raw = t.raw("poles")
        if not isinstance(raw, list):
            raise t.error("poles", raw, "expected a list of three poles, e.g. [-4, -6, -8] or ['-4+2j', '-4-2j', -6]")
        poles = []
        for i, v in enumerate(raw):
            try:
                poles.append(parse_complex(v))
            except ValueError as exc:
                raise ConfigError(f"{t.source}: {t.key('poles')}[{i}] = {fmt_toml_value(v)}: {exc}") from None
        try:
            check_poles(tuple(poles), allow_unstable=False)
        except ValueError as exc:
            raise t.error("poles", raw, str(exc)) from None
        t.finish()
        return InnerLoop(poles=tuple(poles))
    if not gains:
        raise ConfigError(
            f"{t.source}: {t.path}: missing key: give poles = [...], k10, k11, k20 or lqr = {{ q = [...], r = ... }}"
        )
    inner = InnerLoop(
        k10=t.number("k10", "tilt gain, N m/rad"),
        k11=t.number("k11", "tilt-rate gain, N m s/rad"),
        k20=t.number("k20", "velocity gain, N m s/m"),
    )
    t.finish()
    return inner


def _controller(t: Table) -> Controller:
    inner = _inner(t.sub("inner"))
    t.declare("inner", "yaw", "outer")
    y = t.sub("yaw").declare("k", "feedforward")
    yaw = YawLoop(
        k=y.ranged("k", "yaw-rate gain of eq. 29, 1/s", RANGES["controller.yaw.k"]),
        feedforward=y.boolean("feedforward", "feed theta''_d forward", default=True),
    )
    y.finish()
    o = t.sub("outer").declare("a1", "a2", "a3", "d0", "a0")
    outer = OuterLoop(
        a1=o.ranged("a1", "velocity gain of eq. 25, 1/s", RANGES["controller.outer.a1"]),
        a2=o.ranged("a2", "lateral gain of eq. 25, rad/s", RANGES["controller.outer.a2"]),
        a3=o.ranged("a3", "heading gain of eq. 25, 1/s", RANGES["controller.outer.a3"]),
        d0=o.ranged("d0", "distance scale of eq. 24, m", RANGES["controller.outer.d0"]),
        a0=o.ranged("a0", "along-track gain on d_v (0: the paper's law)", RANGES["controller.outer.a0"], default=0.0),
    )
    o.finish()
    t.finish()
    return Controller(inner=inner, yaw=yaw, outer=outer)


def _limit(t: Table, r: Requirement, default: float | None) -> float | None:
    """One limit of ``[requirements]`` (or a scenario's ``requirements``), read as the catalogue says."""
    if not r.allowed.bounded:
        return t.number(r.key, r.description, default=default)
    allowed = r.allowed
    return t.number(r.key, r.description, default=default, check=lambda v: v in allowed, expected=allowed.text())


def _scenario_limits(t: Table | None, base: Limits) -> Limits:
    """A scenario's limits in force: ``[requirements]``'s (``base``), overridden by its own table ``t``."""
    if t is None:
        return base
    vals = {r.key: _limit(t, r, base.get(r.key)) for r in requirements(scope="scenario")}
    t.finish()
    return Limits.of(**vals)


def _scenario(
    t: Table,
    name: str,
    base_dir: Path | None,
    defaults: Limits,
    output_dt: float,
    read_file: DataReader | None = None,
) -> Scenario:
    kind = t.string("reference", "reference trajectory", choices=REFERENCE_KINDS)
    opts: dict[str, Any] = {}
    if kind == "circle":
        opts["radius"] = t.ranged("radius", "circle radius, m", RANGES["scenario.radius"])
        opts["center"] = t.point("center", "circle centre, m", rng=RANGES["scenario.position"])
        opts["speed"] = t.ranged(
            "speed", "path speed, m/s; negative = clockwise", RANGES["scenario.speed"], nonzero=True
        )
        if abs(opts["speed"]) / opts["radius"] > MAX_RATE:
            raise t.error(
                "speed", opts["speed"], f"speed / radius must be <= {MAX_RATE:g} rad/s (the reference's turn rate)"
            )
    elif kind == "line":
        opts["start"] = t.point(
            "start", "reference position at t = 0, m", default=(0.0, 0.0), rng=RANGES["scenario.position"]
        )
        if t.has("heading_deg") and t.has("heading"):
            raise t.error("heading", t.data["heading"], "give heading or heading_deg, not both")
        if t.has("heading"):
            opts["heading"] = t.ranged("heading", "line direction, rad", RANGES["scenario.heading"])
        else:
            opts["heading"] = math.radians(
                t.ranged("heading_deg", "line direction, degrees", RANGES["scenario.heading_deg"], default=0.0)
            )
        opts["speed"] = t.ranged("speed", "path speed, m/s", RANGES["scenario.speed"], nonzero=True)
    elif kind == "figure8":
        opts["center"] = t.point(
            "center", "centre of the lemniscate, m", default=(0.0, 0.0), rng=RANGES["scenario.position"]
        )
        opts["size"] = t.ranged("size", "half-width of the lemniscate, m", RANGES["scenario.size"])
        opts["period"] = t.ranged("period", "time for one full figure eight, s", RANGES["scenario.period"])
        peak = math.sqrt(2.0) * 2.0 * math.pi * opts["size"] / opts["period"]  # at the crossing
        if peak > RANGES["scenario.speed"].hi:
            raise t.error(
                "period",
                opts["period"],
                f"gives a peak speed of {peak:.4g} m/s (2 sqrt(2) pi size / period), more than "
                f"{RANGES['scenario.speed'].hi:g} m/s",
            )
    else:
        opts["points"] = load_waypoints(t, base_dir, read_file)
    it = t.sub("initial").declare("x", "y", "theta", "alpha", "v", "theta_dot", "alpha_dot")
    initial = Initial(
        x=it.ranged("x", "initial x, m", RANGES["initial.x"]),
        y=it.ranged("y", "initial y, m", RANGES["initial.y"]),
        theta=it.ranged("theta", "initial heading, rad", RANGES["initial.theta"], default=0.0),
        alpha=it.number(
            "alpha", "initial tilt, rad", default=0.0, check=lambda v: abs(v) < math.pi / 2, expected="in (-pi/2, pi/2)"
        ),
        v=it.ranged("v", "initial path velocity, m/s", RANGES["initial.v"], default=0.0),
        theta_dot=it.ranged("theta_dot", "initial yaw rate, rad/s", RANGES["initial.theta_dot"], default=0.0),
        alpha_dot=it.ranged("alpha_dot", "initial tilt rate, rad/s", RANGES["initial.alpha_dot"], default=0.0),
    )
    it.finish()
    duration = t.ranged("duration", "simulated time, s", RANGES["scenario.duration"])
    if duration / output_dt > MAX_SAMPLES:
        raise t.error(
            "duration", duration, f"gives more than {MAX_SAMPLES:g} samples at simulation.output_dt = {output_dt:g} s"
        )
    if kind == "waypoints":
        t_last = opts["points"][-1][0]
        if duration > t_last + 1e-12:
            raise t.error("duration", duration, f"must be <= the last waypoint time {t_last:g} s")
    limits = _scenario_limits(t.sub("requirements", required=False), defaults)
    t.finish()
    return Scenario(
        name=name,
        reference=kind,
        options=tuple(opts.items()),
        initial=initial,
        duration=duration,
        limits=limits,
    )


def _max_evaluations(t: Table) -> int | None:
    """``[simulation] max_evaluations``: a whole number of right-hand-side evaluations per run."""
    rng = RANGES["simulation.max_evaluations"]
    value = t.ranged("max_evaluations", "right-hand-side evaluations of one run", rng, default=None)
    if value is None:
        return None
    if value != int(value):
        raise t.error("max_evaluations", value, f"expected a whole number {rng.text()}")
    return int(value)


def _simulation(t: Table | None) -> SimulationSettings:
    if t is None:
        return SimulationSettings()
    d = SimulationSettings()
    s = SimulationSettings(
        rtol=t.ranged("rtol", "relative tolerance", RANGES["simulation.rtol"], default=d.rtol),
        atol=t.ranged("atol", "absolute tolerance", RANGES["simulation.atol"], default=d.atol),
        method=t.string("method", "solve_ivp method", choices=("DOP853", "RK45", "Radau", "LSODA"), default=d.method),
        fall_deg=t.number(
            "fall_deg",
            "tilt at which the robot has fallen, degrees",
            default=d.fall_deg,
            check=lambda v: 0 < v < 90,
            expected="in (0, 90)",
        ),
        output_dt=t.number(
            "output_dt",
            "spacing of logged samples, s; the metrics are taken from them",
            default=d.output_dt,
            check=lambda v: 0 < v <= MAX_OUTPUT_DT,
            expected=f"in (0, {MAX_OUTPUT_DT:g}]",
        ),
        engine=t.string("engine", "simulation engine", choices=ENGINES, default=d.engine),
        max_evaluations=_max_evaluations(t),
    )
    if s.engine == "compiled" and s.method not in COMPILED_METHODS:
        raise t.error(
            "engine",
            s.engine,
            f"the compiled engine is explicit Runge-Kutta (Dormand-Prince 5(4)); simulation.method = {s.method} "
            "(a stiff solver) needs engine = scipy or auto",
        )
    t.finish()
    return s


def _analysis(t: Table | None) -> AnalysisSettings:
    if t is None:
        return AnalysisSettings()
    a = AnalysisSettings(
        v0=t.ranged("v0", "speed of the linearisation, m/s", RANGES["analysis.v0"], default=0.0),
        sample_time=t.ranged("sample_time", "controller sample time, s", RANGES["analysis.sample_time"], default=None),
        delay=t.ranged("delay", "loop delay, s", RANGES["analysis.delay"], default=0.0),
    )
    t.finish()
    return a


def _requirements(t: Table | None) -> Requirements:
    """``[requirements]`` and ``[requirements.regression]``: every key of the catalogue, in its order."""
    if t is None:
        return DEFAULT_REQUIREMENTS
    vals = {r.key: _limit(t, r, None) for r in requirements()}
    reg_t = t.sub("regression", required=False)
    if reg_t is not None:
        vals.update({r.key: _limit(reg_t, r, None) for r in requirements(regression=True)})
        reg_t.finish()
    t.finish()
    return Requirements(limits=Limits.of(**vals))


def loads_config(
    text: str,
    source: str = DEFAULT_CONFIG_NAME,
    base_dir: Path | None = None,
    read_file: DataReader | None = None,
) -> Config:
    """Parse and validate the text of a ``balbot.toml``.

    Parameters
    ----------
    text : str
        TOML text.
    source : str
        Name used in error messages (normally the file path).
    base_dir : pathlib.Path or None
        Folder relative to which data files (waypoints, ``[model_validation]`` logs) are found.
    read_file : callable or None
        Reads a data file's text (default: from the file system); the baseline of
        ``balbot check --baseline-ref`` reads them at the git revision.

    Raises
    ------
    ConfigError
        On any malformed, unknown, missing or physically invalid entry.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from None
    top = Table(source, "", data).declare("robot", "controller", "simulation", "analysis", "requirements", "scenarios")
    missing = top.missing_paths(REQUIRED_TABLES)
    if missing and "robot" in data:  # the robot's own errors first, then every missing table at once
        _robot(top.sub("robot"))
    if missing:
        raise ConfigError(f"{source}: {_missing_message(missing)}")
    robot = _robot(top.sub("robot"))
    controller = _controller(top.sub("controller"))
    simulation = _simulation(top.sub("simulation", required=False))
    analysis = _analysis(top.sub("analysis", required=False))
    requirements = _requirements(top.sub("requirements", required=False))
    scenarios = []
    st = top.sub("scenarios", required=False)
    if st is not None:
        for name in st.data:
            scenarios.append(
                _scenario(st.sub(name), name, base_dir, requirements.scenario, simulation.output_dt, read_file)
            )
    firmware, sensors, motor, analysis = read_firmware(top, analysis, tuple(scenarios))
    robust = parse_robust_tables(top, robot, simulation.fall_deg, firmware, sensors, motor)
    tune = read_tune(top.sub("tune", required=False))
    columns = read_identify(top.sub("identify", required=False), sensors)
    validation = read_model_validation(
        top.sub("model_validation", required=False),
        base_dir=base_dir,
        read_file=read_file,
        columns=columns,
        firmware=firmware,
        fall_deg=simulation.fall_deg,
    )
    top.finish()
    return Config(
        source=source,
        text=text,
        robot=robot,
        controller=controller,
        scenarios=tuple(scenarios),
        simulation=simulation,
        analysis=analysis,
        requirements=requirements,
        firmware=firmware,
        sensors=sensors,
        motor=motor,
        tune=tune,
        identify=columns,
        model_validation=validation,
        **robust,
    )


def _missing_message(missing: list[tuple[str, str | None]]) -> str:
    """``unknown table [robo]; did you mean [robot]?`` for the misspelt ones, then the missing ones."""
    typos = [(want, typo) for want, typo in missing if typo]
    absent = [want for want, typo in missing if not typo]
    parts = []
    if len(typos) == 1:
        parts.append(f"unknown table [{typos[0][1]}]; did you mean [{typos[0][0]}]?")
    elif typos:
        parts.append("unknown tables " + ", ".join(f"[{t}] (did you mean [{w}]?)" for w, t in typos))
    if absent:
        parts.append(f"missing table{'s' if len(absent) > 1 else ''} " + ", ".join(f"[{w}]" for w in absent))
    return "; ".join(parts)


def default_config_text() -> str:
    """Text of the built-in default config (identical to ``examples/robot.toml``)."""
    return resources.files("balbot_cli").joinpath("data", "robot.toml").read_text(encoding="utf-8")


def load_config(path: str | Path | None = None) -> Config:
    """Load and validate a config file; ``None`` gives the built-in default robot.

    Raises
    ------
    ConfigError
        When the file cannot be read or any entry is invalid; the message names the
        file, the key path and the value.
    """
    if path is None:
        return loads_config(default_config_text(), DEFAULT_CONFIG_NAME, None)
    p = Path(path)
    text = read_user_file(p, "", "a .toml file")
    return loads_config(text, str(p), p.parent)


def read_user_file(path: Path, prefix: str, expected: str) -> str:
    """Read a UTF-8 file a user named; ConfigError ``<prefix><path>: ...`` otherwise.

    Parameters
    ----------
    path : pathlib.Path
        The file.
    prefix : str
        Text before the path in messages (e.g. ``"baseline "``).
    expected : str
        What the file should be, for the message when it is a folder.
    """
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{prefix}{path}: no such file") from None
    except IsADirectoryError:
        raise ConfigError(f"{prefix}{path}: is a folder, expected {expected}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{prefix}{path}: cannot read: {getattr(exc, 'strerror', None) or exc}") from None


def config_mapping(config: Config) -> Mapping[str, Any]:
    """The parsed TOML of a config (for tools that edit or diff it)."""
    return tomllib.loads(config.text)

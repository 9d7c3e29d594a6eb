"""Loading and validating ``balbot.toml``: one file for robot, controller, scenarios, limits.

Every user error raises :class:`~balbot_cli.errors.ConfigError` with a one-line
message naming the file, the key path and the value, and what was expected.

Units are SI; angles are radians unless the key name ends in ``_deg``.
"""

from __future__ import annotations

import csv
import difflib
import math
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from .errors import ConfigError
from .model import RobotParams

__all__ = [
    "DEFAULT_CONFIG_NAME",
    "AnalysisSettings",
    "Config",
    "Controller",
    "Initial",
    "InnerLoop",
    "OuterLoop",
    "RegressionLimits",
    "Requirements",
    "Scenario",
    "ScenarioLimits",
    "SimulationSettings",
    "YawLoop",
    "default_config_text",
    "load_config",
    "loads_config",
    "parse_complex",
]

DEFAULT_CONFIG_NAME = "<built-in default>"
"""Name used in messages for the built-in default robot (same as examples/robot.toml)."""

REFERENCE_KINDS = ("circle", "line", "figure8", "waypoints")

MAX_OUTPUT_DT = 0.02
"""Largest logging step, s: the metrics (max tilt, peak torque, ...) come from the samples."""
MAX_SAMPLES = 1e7
"""Most logged samples a scenario may ask for."""
MAX_RATE = 1e3
"""Largest turn rate of a circle reference, rad/s."""


# --------------------------------------------------------------------------- dataclasses


@dataclass(frozen=True, kw_only=True)
class InnerLoop:
    """Tilt/velocity law of eq. (32), given by its poles or by its gains.

    Exactly one of ``poles`` and ``(k10, k11, k20)`` is set.

    Attributes
    ----------
    poles : tuple of complex or None
        Wanted closed-loop poles of eq. (33), 1/s.
    k10 : float or None
        Tilt gain, N m/rad.
    k11 : float or None
        Tilt-rate gain, N m s/rad.
    k20 : float or None
        Velocity-error gain, N m s/m.
    """

    poles: tuple[complex, ...] | None = None
    k10: float | None = None
    k11: float | None = None
    k20: float | None = None


@dataclass(frozen=True, kw_only=True)
class YawLoop:
    """Yaw-rate law of eq. (29).

    Attributes
    ----------
    k : float
        Yaw-rate error gain, 1/s (the yaw error pole is -k, eq. 30).
    feedforward : bool
        Feed theta''_d forward (the grey term of Fig. 5).
    """

    k: float
    feedforward: bool = True


@dataclass(frozen=True, kw_only=True)
class OuterLoop:
    """Kinematic tracking law, eqs. (23)-(25).

    Attributes
    ----------
    a1 : float
        Gain from e1 to v_d, 1/s.
    a2 : float
        Gain from e2 to theta'_d, rad/s.
    a3 : float
        Gain from e3 to theta'_d, 1/s.
    d0 : float
        Distance scale of the weights w1, w2 of eq. (24), m.
    """

    a1: float
    a2: float
    a3: float
    d0: float


@dataclass(frozen=True, kw_only=True)
class Controller:
    """The cascade controller of section 3."""

    inner: InnerLoop
    yaw: YawLoop
    outer: OuterLoop


@dataclass(frozen=True, kw_only=True)
class Initial:
    """Initial state of a scenario (m, m, rad, rad, m/s, rad/s, rad/s)."""

    x: float
    y: float
    theta: float = 0.0
    alpha: float = 0.0
    v: float = 0.0
    theta_dot: float = 0.0
    alpha_dot: float = 0.0


@dataclass(frozen=True, kw_only=True)
class ScenarioLimits:
    """Per-scenario requirements (all optional; ``None`` = not checked)."""

    max_tilt_deg: float | None = None
    max_final_error: float | None = None
    max_settling_time: float | None = None
    max_torque: float | None = None


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """A reference trajectory, an initial state and a duration.

    Attributes
    ----------
    name : str
        Table name under ``[scenarios]``.
    reference : str
        One of ``circle``, ``line``, ``figure8``, ``waypoints``.
    options : tuple of (str, value)
        The reference's own parameters (SI), validated for its kind; use :meth:`opt`.
    initial : Initial
        Initial state.
    duration : float
        Simulated time, s.
    limits : ScenarioLimits
        Overrides of the scenario-level requirements.
    """

    name: str
    reference: str
    options: tuple[tuple[str, Any], ...]
    initial: Initial
    duration: float
    limits: ScenarioLimits = field(default_factory=ScenarioLimits)

    def opt(self, key: str) -> Any:
        """Value of one reference option."""
        return dict(self.options)[key]


@dataclass(frozen=True, kw_only=True)
class SimulationSettings:
    """Solver settings shared by all scenarios.

    Attributes
    ----------
    rtol, atol : float
        Relative and absolute tolerances of ``solve_ivp``.
    method : str
        ``solve_ivp`` method.
    fall_deg : float
        |alpha| beyond which the robot counts as fallen, degrees.
    output_dt : float
        Spacing of the logged samples, s.
    """

    rtol: float = 1e-8
    atol: float = 1e-10
    method: str = "DOP853"
    fall_deg: float = 60.0
    output_dt: float = 0.01


@dataclass(frozen=True, kw_only=True)
class AnalysisSettings:
    """Linear-analysis settings.

    Attributes
    ----------
    v0 : float
        Speed of the operating point of the linearisation, m/s.
    sample_time : float or None
        Controller sample time for the discrete analysis, s.
    delay : float
        Extra computation/transport delay of the sampled loop, s.
    """

    v0: float = 0.0
    sample_time: float | None = None
    delay: float = 0.0


@dataclass(frozen=True, kw_only=True)
class RegressionLimits:
    """Limits on the change against a baseline (``balbot check --baseline``)."""

    max_phase_margin_loss_deg: float | None = None
    max_gain_margin_loss_db: float | None = None
    max_tilt_increase_deg: float | None = None
    max_final_error_increase: float | None = None


@dataclass(frozen=True, kw_only=True)
class Requirements:
    """Limits checked by ``balbot check`` (all optional; ``None`` = not checked)."""

    min_phase_margin_deg: float | None = None
    min_gain_margin_db: float | None = None
    min_disk_margin: float | None = None
    min_delay_margin_s: float | None = None
    max_pole_real: float | None = None
    max_sensitivity_db: float | None = None
    scenario: ScenarioLimits = field(default_factory=ScenarioLimits)
    regression: RegressionLimits = field(default_factory=RegressionLimits)


@dataclass(frozen=True, kw_only=True)
class Config:
    """A whole ``balbot.toml``.

    Attributes
    ----------
    source : str
        Path of the file, or :data:`DEFAULT_CONFIG_NAME`.
    text : str
        The file's text (for provenance hashes).
    """

    source: str
    text: str
    robot: RobotParams
    controller: Controller
    scenarios: tuple[Scenario, ...]
    simulation: SimulationSettings
    analysis: AnalysisSettings
    requirements: Requirements

    def scenario(self, name: str) -> Scenario:
        """The scenario called ``name``; ConfigError with the known names otherwise."""
        for s in self.scenarios:
            if s.name == name:
                return s
        known = ", ".join(s.name for s in self.scenarios) or "none"
        hint = _did_you_mean(name, [s.name for s in self.scenarios])
        raise ConfigError(f"{self.source}: no scenario {name!r}{hint} (known: {known})")


# --------------------------------------------------------------------------- validation


def _did_you_mean(word: str, options: list[str]) -> str:
    match = difflib.get_close_matches(word, options, n=1, cutoff=0.5)
    return f"; did you mean {match[0]!r}?" if match else ""


def _fmt(value: Any) -> str:
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, dict):
        return "{...}"
    return repr(value)


class _Table:
    """One TOML table being read: tracks its path and the keys consumed."""

    def __init__(self, source: str, path: str, data: Any):
        self.source = source
        self.path = path
        if not isinstance(data, dict):
            raise ConfigError(f"{source}: {path} = {_fmt(data)}: expected a table")
        self.data = data
        self.used: set[str] = set()
        self.asked: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def error(self, name: str, value: Any, problem: str) -> ConfigError:
        return ConfigError(f"{self.source}: {self.key(name)} = {_fmt(value)}: {problem}")

    def declare(self, *names: str) -> _Table:
        """Name the keys this table may hold before reading any (for typo hints)."""
        self.asked.update(names)
        return self

    def has(self, name: str) -> bool:
        return name in self.data

    def missing(self, name: str, what: str) -> ConfigError:
        """Error for a missing key; a misspelt key present instead is named first."""
        typo = difflib.get_close_matches(name, [k for k in self.data if k not in self.asked], n=1, cutoff=0.5)
        if typo:
            return ConfigError(f"{self.source}: {self.key(typo[0])}: unknown key; did you mean {name!r}?")
        return ConfigError(f"{self.source}: {self.key(name)}: missing key ({what})")

    def raw(self, name: str) -> Any:
        self.used.add(name)
        return self.data[name]

    def number(
        self,
        name: str,
        what: str,
        *,
        default: Any = ...,
        check: Callable[[float], bool] | None = None,
        expected: str = "",
    ) -> float | None:
        """A real number (int or float, not bool), optionally range-checked."""
        self.asked.add(name)
        if name not in self.data:
            if default is ...:
                raise self.missing(name, what)
            return default
        value = self.raw(name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(name, value, f"expected a number ({what})")
        try:
            value = float(value)
        except OverflowError:
            raise self.error(name, value, f"expected a finite number ({what})") from None
        if not math.isfinite(value):
            raise self.error(name, value, f"expected a finite number ({what})")
        if check is not None and not check(value):
            raise self.error(name, value, f"must be {expected} ({what})")
        return value

    def positive(self, name: str, what: str, *, default: Any = ...) -> float | None:
        return self.number(name, what, default=default, check=lambda v: v > 0, expected="> 0")

    def boolean(self, name: str, what: str, *, default: Any = ...) -> bool:
        self.asked.add(name)
        if name not in self.data:
            if default is ...:
                raise self.missing(name, what)
            return default
        value = self.raw(name)
        if not isinstance(value, bool):
            raise self.error(name, value, f"expected true or false ({what})")
        return value

    def string(self, name: str, what: str, *, choices: tuple[str, ...] | None = None, default: Any = ...) -> str:
        self.asked.add(name)
        if name not in self.data:
            if default is ...:
                raise self.missing(name, what)
            return default
        value = self.raw(name)
        if not isinstance(value, str):
            raise self.error(name, value, f"expected a string ({what})")
        if choices is not None and value not in choices:
            hint = _did_you_mean(value, list(choices))
            raise self.error(name, value, f"expected one of {', '.join(choices)}{hint}")
        return value

    def point(self, name: str, what: str, *, default: Any = ...) -> tuple[float, float]:
        self.asked.add(name)
        if name not in self.data:
            if default is ...:
                raise self.missing(name, what)
            return default
        value = self.raw(name)
        if (
            not isinstance(value, list)
            or len(value) != 2
            or any(isinstance(c, bool) or not isinstance(c, (int, float)) for c in value)
            or not all(abs(c) < 1e300 and math.isfinite(c) for c in value)
        ):
            raise self.error(name, value, f"expected [x, y], two numbers ({what})")
        return float(value[0]), float(value[1])

    def sub(self, name: str, *, required: bool = True) -> _Table | None:
        self.asked.add(name)
        if name not in self.data:
            if required:
                raise self.missing(name, "table")
            return None
        return _Table(self.source, self.key(name), self.raw(name))

    def finish(self) -> None:
        """Reject keys nobody read, with a suggestion."""
        for name in self.data:
            if name not in self.used:
                known = sorted(self.asked)
                hint = _did_you_mean(name, known)
                raise ConfigError(
                    f"{self.source}: {self.key(name)}: unknown key{hint}"
                    + ("" if hint else f" (known here: {', '.join(known) or 'none'})")
                )


def parse_complex(value: Any) -> complex:
    """Parse a pole: a number, or a string such as ``"-4+2j"`` or ``"-4 + 2i"``.

    Raises
    ------
    ValueError
        When the value is not a finite number.
    """
    if isinstance(value, bool):
        raise ValueError("expected a number")
    if isinstance(value, (int, float)):
        z = complex(value)
    elif isinstance(value, str):
        text = value.strip().replace(" ", "")
        if text.endswith("i"):  # engineers' notation "-4+2i"; "inf" stays as it is
            text = text[:-1] + "j"
        if not text:
            raise ValueError("empty")
        try:
            z = complex(text)
        except ValueError:
            raise ValueError(f"cannot read {value!r} as a number") from None
    else:
        raise ValueError("expected a number or a string like '-4+2j'")
    if not (math.isfinite(z.real) and math.isfinite(z.imag)):
        raise ValueError("not finite")
    return z


def _robot(t: _Table) -> RobotParams:
    t.declare("m0", "mw", "Jx", "Jy", "Jz", "l", "r", "b", "g", "tau_max")
    p = dict(
        m0=t.positive("m0", "body mass, kg"),
        mw=t.positive("mw", "mass of one wheel, kg"),
        Jx=t.positive("Jx", "body inertia about the forward axis, kg m^2"),
        Jy=t.positive("Jy", "body inertia about the axle, kg m^2"),
        Jz=t.positive("Jz", "body inertia about the vertical axis, kg m^2"),
        l=t.positive("l", "CG height above the axle, m; l = 0 is no pendulum"),
        r=t.positive("r", "wheel radius, m"),
        b=t.positive("b", "axle length, m"),
        g=t.positive("g", "gravity, m/s^2", default=9.81),
        tau_max=t.positive("tau_max", "actuator limit per wheel, N m", default=None),
    )
    t.finish()
    jx, jy, jz = p["Jx"], p["Jy"], p["Jz"]
    for name, a, others in (("Jx", jx, jy + jz), ("Jy", jy, jx + jz), ("Jz", jz, jx + jy)):
        if a > others * (1 + 1e-12):
            raise t.error(
                name,
                a,
                "violates the triangle inequality of principal inertias "
                f"(must be <= the sum of the other two, {others:g} kg m^2)",
            )
    return RobotParams(**p)


def _inner(t: _Table) -> InnerLoop:
    t.declare("poles", "k10", "k11", "k20")
    gains = [k for k in ("k10", "k11", "k20") if t.has(k)]
    if t.has("poles") and gains:
        raise t.error(gains[0], t.data[gains[0]], "give either poles or k10, k11, k20, not both")
    if t.has("poles"):
        raw = t.raw("poles")
        if not isinstance(raw, list):
            raise t.error("poles", raw, "expected a list of three poles, e.g. [-4, -6, -8] or ['-4+2j', '-4-2j', -6]")
        poles = []
        for i, v in enumerate(raw):
            try:
                poles.append(parse_complex(v))
            except ValueError as exc:
                raise ConfigError(f"{t.source}: {t.key('poles')}[{i}] = {_fmt(v)}: {exc}") from None
        from .design import check_poles  # local: design imports numpy only

        try:
            check_poles(tuple(poles), allow_unstable=False)
        except ValueError as exc:
            raise t.error("poles", raw, str(exc)) from None
        t.finish()
        return InnerLoop(poles=tuple(poles))
    if not gains:
        raise ConfigError(f"{t.source}: {t.path}: missing key: give poles = [...] or k10, k11, k20")
    inner = InnerLoop(
        k10=t.number("k10", "tilt gain, N m/rad"),
        k11=t.number("k11", "tilt-rate gain, N m s/rad"),
        k20=t.number("k20", "velocity gain, N m s/m"),
    )
    t.finish()
    return inner


def _controller(t: _Table) -> Controller:
    inner = _inner(t.sub("inner"))
    t.declare("inner", "yaw", "outer")
    y = t.sub("yaw").declare("k", "feedforward")
    yaw = YawLoop(
        k=y.positive("k", "yaw-rate gain of eq. 29, 1/s"),
        feedforward=y.boolean("feedforward", "feed theta''_d forward", default=True),
    )
    y.finish()
    o = t.sub("outer").declare("a1", "a2", "a3", "d0")
    outer = OuterLoop(
        a1=o.positive("a1", "velocity gain of eq. 25, 1/s"),
        a2=o.positive("a2", "lateral gain of eq. 25, rad/s"),
        a3=o.positive("a3", "heading gain of eq. 25, 1/s"),
        d0=o.positive("d0", "distance scale of eq. 24, m"),
    )
    o.finish()
    t.finish()
    return Controller(inner=inner, yaw=yaw, outer=outer)


_SCENARIO_LIMIT_KEYS = {
    "max_tilt_deg": "max |alpha| in every scenario, degrees",
    "max_final_error": "final tracking error d, m",
    "max_settling_time": "time to stay within 5 cm, s",
    "max_torque": "peak |tau| per wheel, N m",
}


def _scenario_limits(t: _Table | None, base: ScenarioLimits | None = None) -> ScenarioLimits:
    base = base or ScenarioLimits()
    if t is None:
        return base
    vals = {}
    for key, what in _SCENARIO_LIMIT_KEYS.items():
        vals[key] = t.positive(key, what, default=getattr(base, key))
    t.finish()
    return ScenarioLimits(**vals)


def _load_waypoints(t: _Table, base_dir: Path | None) -> tuple[tuple[float, float, float], ...]:
    name = t.string("file", "CSV of t, x, y (s, m, m), relative to the config file")
    path = Path(name)
    if not path.is_absolute():
        if base_dir is None:
            raise t.error("file", name, "a relative path needs a config file to be relative to")
        path = base_dir / path
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise t.error("file", name, f"cannot read: {exc.strerror}") from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise t.error("file", name, f"not a text CSV file: {exc}") from None
    pts = []
    for i, row in enumerate(rows, start=1):
        if not row or all(not c.strip() for c in row) or row[0].lstrip().startswith("#"):
            continue
        try:
            vals = [float(c) for c in row]
        except ValueError:
            if not pts and i == 1:
                continue  # header row
            raise ConfigError(f"{path}: line {i}: expected three numbers t, x, y, found {row!r}") from None
        if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
            raise ConfigError(f"{path}: line {i}: expected three numbers t, x, y, found {row!r}")
        if pts and vals[0] <= pts[-1][0]:
            raise ConfigError(f"{path}: line {i}: t = {vals[0]} must increase (previous {pts[-1][0]})")
        pts.append(tuple(vals))
    if len(pts) < 4:
        raise ConfigError(f"{path}: need at least 4 waypoints for a cubic spline, found {len(pts)}")
    if pts[0][0] > 0:
        raise ConfigError(
            f"{path}: the first waypoint is at t = {pts[0][0]:g} s; it must be at t <= 0 (the run starts at 0)"
        )
    return tuple(pts)  # type: ignore[return-value]


def _scenario(t: _Table, name: str, base_dir: Path | None, defaults: ScenarioLimits, output_dt: float) -> Scenario:
    kind = t.string("reference", "reference trajectory", choices=REFERENCE_KINDS)
    opts: dict[str, Any] = {}
    if kind == "circle":
        opts["radius"] = t.positive("radius", "circle radius, m")
        opts["center"] = t.point("center", "circle centre, m")
        opts["speed"] = t.number(
            "speed", "path speed, m/s; negative = clockwise", check=lambda v: v != 0, expected="non-zero"
        )
        if abs(opts["speed"]) / opts["radius"] > MAX_RATE:
            raise t.error(
                "speed", opts["speed"], f"speed / radius must be <= {MAX_RATE:g} rad/s (the reference's turn rate)"
            )
    elif kind == "line":
        opts["start"] = t.point("start", "reference position at t = 0, m", default=(0.0, 0.0))
        if t.has("heading_deg") and t.has("heading"):
            raise t.error("heading", t.data["heading"], "give heading or heading_deg, not both")
        if t.has("heading"):
            opts["heading"] = t.number("heading", "line direction, rad")
        else:
            opts["heading"] = math.radians(t.number("heading_deg", "line direction, degrees", default=0.0))
        opts["speed"] = t.number("speed", "path speed, m/s", check=lambda v: v != 0, expected="non-zero")
    elif kind == "figure8":
        opts["center"] = t.point("center", "centre of the lemniscate, m", default=(0.0, 0.0))
        opts["size"] = t.positive("size", "half-width of the lemniscate, m")
        opts["period"] = t.positive("period", "time for one full figure eight, s")
    else:
        opts["points"] = _load_waypoints(t, base_dir)
    it = t.sub("initial").declare("x", "y", "theta", "alpha", "v", "theta_dot", "alpha_dot")
    initial = Initial(
        x=it.number("x", "initial x, m"),
        y=it.number("y", "initial y, m"),
        theta=it.number("theta", "initial heading, rad", default=0.0),
        alpha=it.number(
            "alpha", "initial tilt, rad", default=0.0, check=lambda v: abs(v) < math.pi / 2, expected="in (-pi/2, pi/2)"
        ),
        v=it.number("v", "initial path velocity, m/s", default=0.0),
        theta_dot=it.number("theta_dot", "initial yaw rate, rad/s", default=0.0),
        alpha_dot=it.number("alpha_dot", "initial tilt rate, rad/s", default=0.0),
    )
    it.finish()
    duration = t.positive("duration", "simulated time, s")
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


def _simulation(t: _Table | None) -> SimulationSettings:
    if t is None:
        return SimulationSettings()
    d = SimulationSettings()
    s = SimulationSettings(
        rtol=t.number("rtol", "relative tolerance", default=d.rtol, check=lambda v: 0 < v < 1, expected="in (0, 1)"),
        atol=t.positive("atol", "absolute tolerance", default=d.atol),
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
    )
    t.finish()
    return s


def _analysis(t: _Table | None) -> AnalysisSettings:
    if t is None:
        return AnalysisSettings()
    a = AnalysisSettings(
        v0=t.number("v0", "speed of the linearisation, m/s", default=0.0),
        sample_time=t.positive("sample_time", "controller sample time, s", default=None),
        delay=t.number("delay", "loop delay, s", default=0.0, check=lambda v: v >= 0, expected=">= 0"),
    )
    t.finish()
    return a


def _requirements(t: _Table | None) -> Requirements:
    if t is None:
        return Requirements()
    pos = t.positive
    vals = dict(
        min_phase_margin_deg=t.number(
            "min_phase_margin_deg",
            "phase margin, degrees",
            default=None,
            check=lambda v: 0 < v < 180,
            expected="in (0, 180)",
        ),
        min_gain_margin_db=pos("min_gain_margin_db", "upper and lower gain margin, dB", default=None),
        min_disk_margin=t.number(
            "min_disk_margin",
            "symmetric disk margin",
            default=None,
            check=lambda v: 0 < v < 2,
            expected="in (0, 2)",
        ),
        min_delay_margin_s=pos("min_delay_margin_s", "delay margin, s", default=None),
        max_pole_real=t.number("max_pole_real", "largest real part of any closed-loop pole, 1/s", default=None),
        max_sensitivity_db=pos("max_sensitivity_db", "peak |S| and |T|, dB", default=None),
    )
    scen = {}
    for key, what in _SCENARIO_LIMIT_KEYS.items():
        scen[key] = pos(key, what, default=None)
    reg_t = t.sub("regression", required=False)
    reg = RegressionLimits()
    if reg_t is not None:
        reg = RegressionLimits(
            max_phase_margin_loss_deg=reg_t.positive(
                "max_phase_margin_loss_deg", "allowed PM loss, degrees", default=None
            ),
            max_gain_margin_loss_db=reg_t.positive("max_gain_margin_loss_db", "allowed GM loss, dB", default=None),
            max_tilt_increase_deg=reg_t.positive(
                "max_tilt_increase_deg", "allowed tilt increase, degrees", default=None
            ),
            max_final_error_increase=reg_t.positive(
                "max_final_error_increase", "allowed error increase, m", default=None
            ),
        )
        reg_t.finish()
    t.finish()
    return Requirements(**vals, scenario=ScenarioLimits(**scen), regression=reg)


def loads_config(text: str, source: str = DEFAULT_CONFIG_NAME, base_dir: Path | None = None) -> Config:
    """Parse and validate the text of a ``balbot.toml``.

    Parameters
    ----------
    text : str
        TOML text.
    source : str
        Name used in error messages (normally the file path).
    base_dir : pathlib.Path or None
        Folder relative to which data files (waypoints) are found.

    Raises
    ------
    ConfigError
        On any malformed, unknown, missing or physically invalid entry.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from None
    top = _Table(source, "", data).declare("robot", "controller", "simulation", "analysis", "requirements", "scenarios")
    robot = _robot(top.sub("robot"))
    controller = _controller(top.sub("controller"))
    simulation = _simulation(top.sub("simulation", required=False))
    analysis = _analysis(top.sub("analysis", required=False))
    requirements = _requirements(top.sub("requirements", required=False))
    scenarios = []
    st = top.sub("scenarios", required=False)
    if st is not None:
        for name in st.data:
            scenarios.append(_scenario(st.sub(name), name, base_dir, requirements.scenario, simulation.output_dt))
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
    )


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

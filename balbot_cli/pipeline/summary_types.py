"""The typed result summary: what the pipeline hands the gate, the report and the tuner.

One frozen dataclass per part of the JSON summary (format ``balbot-result/1``, the
``summary`` of ``balbot check --json``). ``to_json`` gives the JSON-ready dict: the fields
in their order (the order they have always been written, so saved results and golden
outputs do not change), poles as ``[re, im]`` lists, and a few fields written only when
they differ from their default (``_omitted``: a config without them keeps its summary).
``Summary.from_json`` reads one back, checking every field it reads and naming the first
that is wrong; a saved result of an older balbot may lack what later versions added, so
those fields are optional.

A summary for the gate alone may be partial: the tuner judges a candidate's design and
scenarios before its loops (``tilt_loop`` is ``None`` then), a robust sample has no cascade.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import TypeAlias

from ..errors import ConfigError
from ..figures import LOOP_FIGURES, SCENARIO_FIGURES
from .json_reader import JSON, JsonReader, is_number
from .summary_model import ModelLogSummary, ModelSummary
from .summary_part import _Part

__all__ = [
    "JSON",
    "LOOPS",
    "SUMMARY_FORMAT",
    "CascadeSummary",
    "Coefficients",
    "ConfigRef",
    "DesignSummary",
    "FirmwareSummary",
    "Limits",
    "LoopSummary",
    "ModelLogSummary",
    "ModelSummary",
    "MotorSummary",
    "OuterSummary",
    "Pole",
    "ScenarioDefinition",
    "ScenarioSummary",
    "SensorsSummary",
    "SeparationSummary",
    "Summary",
]

SUMMARY_FORMAT = "balbot-result/1"
"""Format tag of the summary; a baseline with another tag is refused."""

Pole: TypeAlias = tuple[float, float]
"""A pole (or eigenvalue) as ``(real, imaginary)``, 1/s (``[re, im]`` in JSON)."""
Limits: TypeAlias = Mapping[str, float | bool]
"""The gate's flat limits (:func:`~balbot_cli.pipeline.gate_spec.gate_limits`)."""
LOOPS = ("tilt_loop", "yaw_loop", "tilt_loop_sampled", "yaw_loop_sampled")
"""The loops of a summary (the sampled ones with ``[analysis] sample_time``)."""


@dataclass(frozen=True, kw_only=True)
class ConfigRef(_Part):
    """Which config a summary is of: its path (or the built-in name) and the SHA-256 of its text."""

    source: str
    sha256: str

    @classmethod
    def read(cls, r: JsonReader) -> ConfigRef:
        return cls(source=r.text("source") or "unknown", sha256=r.text("sha256") or "unknown")


@dataclass(frozen=True, kw_only=True)
class OuterSummary(_Part):
    """The outer gains of eqs. (23)-(25): a1 (1/s), a2 (rad/s), a3 (1/s), d0 (m); the along-track
    gain a0 (1/s) is written only when on (the paper's law keeps its summary)."""

    _omitted = ("a0",)
    a1: float | None = None
    a2: float | None = None
    a3: float | None = None
    d0: float | None = None
    a0: float = 0.0

    @classmethod
    def read(cls, r: JsonReader) -> OuterSummary:
        g = {name: r.number(name) for name in r.data}  # every outer gain present is a number
        return cls(a1=g.get("a1"), a2=g.get("a2"), a3=g.get("a3"), d0=g.get("d0"), a0=g.get("a0", 0.0))


@dataclass(frozen=True, kw_only=True)
class Coefficients(_Part):
    """c0..c3 and d1 of eq. (33), eqs. (34)-(36) (units in the report's design section)."""

    c0: float
    c1: float
    c2: float
    c3: float
    d1: float

    @classmethod
    def read(cls, r: JsonReader) -> Coefficients:
        return cls(c0=r.number("c0"), c1=r.number("c1"), c2=r.number("c2"), c3=r.number("c3"), d1=r.number("d1"))


@dataclass(frozen=True, kw_only=True)
class SeparationSummary(_Part):
    """The time-scale separation: the inner and outer rates (1/s), their ratio and the ratio required."""

    inner_rate: float | None
    outer_rate: float | None
    ratio: float | None
    required: float | None
    ok: bool | None

    @classmethod
    def read(cls, r: JsonReader) -> SeparationSummary:
        n = r.optional_number
        return cls(
            inner_rate=n("inner_rate"), outer_rate=n("outer_rate"), ratio=n("ratio"), required=n("required"),
            ok=r.flag("ok"),
        )  # fmt: skip


@dataclass(frozen=True, kw_only=True)
class DesignSummary(_Part):
    """The design: gains of eq. (32), poles, yaw loop, outer gains, coefficients, separation.

    Attributes
    ----------
    k10, k11, k20 : float
        Gains of eq. (32), N m/rad, N m s/rad, N m s/m.
    poles : tuple of Pole
        The tilt/velocity loop's closed-loop poles, 1/s.
    requested_poles : tuple of Pole or None
        The poles asked for (``None``: gains given, or LQR).
    yaw_k : float
        Yaw gain k of eq. (29), 1/s.
    yaw_pole : float
        The yaw error pole -k, 1/s.
    feedforward : bool or None
        The yaw loop feeds theta''_d forward (``None``: not recorded).
    acceleration_feedforward : bool
        The tilt law feeds the reference's acceleration forward (written only when on).
    outer : OuterSummary
    coefficients : Coefficients or None
    separation : SeparationSummary or None
    """

    _omitted = ("acceleration_feedforward",)
    k10: float
    k11: float
    k20: float
    poles: tuple[Pole, ...]
    requested_poles: tuple[Pole, ...] | None = None
    yaw_k: float
    yaw_pole: float
    feedforward: bool | None = None
    acceleration_feedforward: bool = False
    outer: OuterSummary = field(default_factory=OuterSummary)
    coefficients: Coefficients | None = None
    separation: SeparationSummary | None = None

    @property
    def max_pole_real(self) -> float:
        """Largest real part over the tilt/velocity poles and the yaw pole, 1/s."""
        return max([re for re, _ in self.poles] + [self.yaw_pole])

    @classmethod
    def read(cls, r: JsonReader) -> DesignSummary:
        gains = {name: r.number(name) for name in ("k10", "k11", "k20", "yaw_k", "yaw_pole")}
        outer, coefficients, separation = (r.optional_table(k) for k in ("outer", "coefficients", "separation"))
        return cls(
            k10=gains["k10"],
            k11=gains["k11"],
            k20=gains["k20"],
            poles=r.poles("poles", required=True) or (),
            requested_poles=r.poles("requested_poles"),
            yaw_k=gains["yaw_k"],
            yaw_pole=gains["yaw_pole"],
            feedforward=r.flag("feedforward"),
            acceleration_feedforward=bool(r.flag("acceleration_feedforward", False)),
            outer=OuterSummary() if outer is None else OuterSummary.read(outer),
            coefficients=None if coefficients is None else Coefficients.read(coefficients),
            separation=None if separation is None else SeparationSummary.read(separation),
        )


LOOP_FIELDS = (
    "gain_margin_db",
    "gain_margin_lower_db",
    "phase_margin_deg",
    "delay_margin_s",
    "disk_margin",
    "peak_sensitivity_db",
    "peak_complementary_db",
    "gain_crossover_rad_s",
    "phase_crossover_rad_s",
    "phase_crossover_lower_rad_s",
)
"""The figures of :class:`LoopSummary` (keys of :data:`balbot_cli.figures.LOOP_FIGURES`), in written order."""


@dataclass(frozen=True, kw_only=True)
class LoopSummary(_Part):
    """One analysed loop: stability, its margins (``None``: infinite), poles and growth rate.

    The margins are those of :class:`balbot_cli.analysis.Margins` (units in
    :data:`balbot_cli.figures.LOOP_FIGURES`). ``max_growth_rate`` is the growth rate of
    the slowest closed-loop mode, 1/s (the s-plane equivalent for a sampled loop), and
    ``stability_tolerance`` the rate below which the analysis counts a loop as stable.
    """

    stable: bool = True
    gain_margin_db: float | None = None
    gain_margin_lower_db: float | None = None
    phase_margin_deg: float | None = None
    delay_margin_s: float | None = None
    disk_margin: float | None = None
    peak_sensitivity_db: float | None = None
    peak_complementary_db: float | None = None
    gain_crossover_rad_s: float | None = None
    phase_crossover_rad_s: float | None = None
    phase_crossover_lower_rad_s: float | None = None
    poles: tuple[Pole, ...] = ()
    max_pole_real: float | None = None
    max_growth_rate: float | None = None
    stability_tolerance: float | None = None

    def figure(self, key: str) -> float | None:
        """The figure ``key`` (:data:`LOOP_FIELDS`); KeyError for one a loop summary does not carry."""
        if key not in LOOP_FIELDS:
            raise KeyError(f"a loop summary carries no figure {key!r}")
        value: float | None = getattr(self, key)
        return value

    @classmethod
    def read(cls, r: JsonReader) -> LoopSummary:
        numbers = {k: r.optional_number(k) for k in (*LOOP_FIELDS, "max_pole_real")}
        stable = r.flag("stable", True)
        return cls(
            stable=stable is not False,
            gain_margin_db=numbers["gain_margin_db"],
            gain_margin_lower_db=numbers["gain_margin_lower_db"],
            phase_margin_deg=numbers["phase_margin_deg"],
            delay_margin_s=numbers["delay_margin_s"],
            disk_margin=numbers["disk_margin"],
            peak_sensitivity_db=numbers["peak_sensitivity_db"],
            peak_complementary_db=numbers["peak_complementary_db"],
            gain_crossover_rad_s=numbers["gain_crossover_rad_s"],
            phase_crossover_rad_s=numbers["phase_crossover_rad_s"],
            phase_crossover_lower_rad_s=numbers["phase_crossover_lower_rad_s"],
            poles=r.poles("poles") or (),
            max_pole_real=numbers["max_pole_real"],
            max_growth_rate=r.optional_number("max_growth_rate"),
            stability_tolerance=r.optional_number("stability_tolerance"),
        )


@dataclass(frozen=True, kw_only=True)
class CascadeSummary(_Part):
    """The linearised cascade: eigenvalues (1/s), the marginal ones, speed (m/s) and separation."""

    available: bool
    speed: float | None
    eigenvalues: tuple[Pole, ...]
    marginal: tuple[Pole, ...]
    separation: float | None

    @classmethod
    def read(cls, r: JsonReader) -> CascadeSummary:
        return cls(
            available=bool(r.flag("available", False)),
            speed=r.optional_number("speed"),
            eigenvalues=r.poles("eigenvalues") or (),
            marginal=r.poles("marginal") or (),
            separation=r.optional_number("separation"),
        )


@dataclass(frozen=True, kw_only=True)
class SensorsSummary(_Part):
    """``[sensors]`` in SI: noise and bias (rad, rad/s), encoder counts per revolution, yaw-rate source, seed."""

    tilt_noise: float
    gyro_noise: float
    gyro_bias: float
    encoder_cpr: int | None
    yaw_rate: str
    seed: int

    @classmethod
    def read(cls, r: JsonReader) -> SensorsSummary:
        return cls(
            tilt_noise=r.number("tilt_noise"),
            gyro_noise=r.number("gyro_noise"),
            gyro_bias=r.number("gyro_bias"),
            encoder_cpr=r.integer("encoder_cpr") if r.has("encoder_cpr") else None,
            yaw_rate=r.text("yaw_rate") or "encoders",
            seed=r.integer("seed"),
        )


@dataclass(frozen=True, kw_only=True)
class MotorSummary(_Part):
    """``[motor]``: torque constant (N m/A), resistance (ohm), supply voltage (V)."""

    kt: float
    resistance: float
    supply_voltage: float

    @classmethod
    def read(cls, r: JsonReader) -> MotorSummary:
        return cls(kt=r.number("kt"), resistance=r.number("resistance"), supply_voltage=r.number("supply_voltage"))


@dataclass(frozen=True, kw_only=True)
class FirmwareSummary(_Part):
    """How the scenarios ran: ``[firmware]`` (sample time, delay in s; cut-off in Hz), ``[sensors]``, ``[motor]``."""

    sample_time: float
    delay: float
    velocity_cutoff_hz: float | None
    sensors: SensorsSummary | None
    motor: MotorSummary | None

    @classmethod
    def read(cls, r: JsonReader) -> FirmwareSummary:
        sensors, motor = r.optional_table("sensors"), r.optional_table("motor")
        return cls(
            sample_time=r.number("sample_time"),
            delay=r.number("delay"),
            velocity_cutoff_hz=r.optional_number("velocity_cutoff_hz"),
            sensors=None if sensors is None else SensorsSummary.read(sensors),
            motor=None if motor is None else MotorSummary.read(motor),
        )


@dataclass(frozen=True, kw_only=True)
class ScenarioDefinition(_Part):
    """What makes a scenario the experiment it is: reference, its options (SI), start, duration (s).

    Its limits are not part of it (they are compared as limits).
    """

    reference: str
    options: Mapping[str, object]
    initial: Mapping[str, float]
    duration: float

    @classmethod
    def read(cls, r: JsonReader) -> ScenarioDefinition:
        options, initial = r.optional_table("options"), r.optional_table("initial")
        return cls(
            reference=r.text("reference") or "",
            options={} if options is None else dict(options.data),
            initial={} if initial is None else {k: initial.number(k) for k in initial.data},
            duration=r.optional_number("duration") or 0.0,
        )


METRIC_FIELDS = tuple(f.key for f in SCENARIO_FIGURES)
"""The scenario figures a scenario summary carries (keys of :data:`balbot_cli.figures.SCENARIO_FIGURES`)."""


@dataclass(frozen=True, kw_only=True)
class ScenarioSummary(_Part):
    """One scenario run: the metrics of :class:`balbot_cli.simulation.Metrics`, its status and definition.

    Metrics that are not finite are ``None``; the count of sgn(d_v) ``switches`` is a
    number as every metric (``6.0``). ``duration`` is the last logged time (the fall time
    of a robot that fell), s; ``fall_deg`` the fall limit it ran with; ``engine`` what
    integrated it (``None``: not recorded).
    """

    _omitted = ("definition", "engine")
    max_tilt_deg: float
    rms_error: float | None = None
    final_error: float
    settling_time: float | None = None
    peak_torque: float | None = None
    peak_torque_requested: float | None = None
    min_v: float | None = None
    saturated_time: float | None = None
    fell: bool = False
    fell_at: float | None = None
    switches: float = 0.0
    status: str | None = None
    fall_deg: float | None = None
    duration: float | None = None
    definition: ScenarioDefinition | None = None
    engine: str | None = None

    def figure(self, key: str) -> float | None:
        """The scenario figure ``key`` (:data:`METRIC_FIELDS`); KeyError for another key."""
        if key not in METRIC_FIELDS:
            raise KeyError(f"a scenario summary carries no figure {key!r}")
        value: float | None = getattr(self, key)
        return value

    @classmethod
    def read(cls, r: JsonReader) -> ScenarioSummary:
        expected = "a number, a boolean, a string or null"
        for name, v in r.data.items():
            if name != "definition" and v is not None and not isinstance(v, bool | str) and not is_number(v):
                raise r.bad(name, v, expected)
        n = r.optional_number
        definition = r.optional_table("definition")
        return cls(
            max_tilt_deg=r.number("max_tilt_deg"),
            rms_error=n("rms_error", expected),
            final_error=r.number("final_error"),
            settling_time=n("settling_time", expected),
            peak_torque=n("peak_torque", expected),
            peak_torque_requested=n("peak_torque_requested", expected),
            min_v=n("min_v", expected),
            saturated_time=n("saturated_time", expected),
            fell=bool(r.flag("fell", False)),
            fell_at=n("fell_at", expected),
            switches=r.optional_number("switches", expected) or 0.0,
            status=r.text("status"),
            fall_deg=n("fall_deg", expected),
            duration=n("duration", expected),
            definition=None if definition is None else ScenarioDefinition.read(definition),
            engine=r.text("engine"),
        )


@dataclass(frozen=True, kw_only=True)
class Summary(_Part):
    """The result summary (format :data:`SUMMARY_FORMAT`).

    Attributes
    ----------
    balbot_version : str or None
    config : ConfigRef or None
    design : DesignSummary
    tilt_loop, yaw_loop : LoopSummary or None
        The loops at u2 and u1 (``None`` in a partial summary).
    sample_time, delay : float or None
        Of the sampled loops, s.
    tilt_loop_sampled, yaw_loop_sampled : LoopSummary or None
        The loops sampled at ``[analysis] sample_time`` with its delay (``None``: none).
    cascade : CascadeSummary or None
        The linearised cascade.
    limits : dict or None
        The flat limits of the config's gate (``None``: a saved result from before they
        were recorded).
    requirements_defaulted : bool
        The config has no ``[requirements]``: the defaults apply.
    scenarios : dict of str to ScenarioSummary
        Each scenario's run, in config order.
    firmware : FirmwareSummary or None
        How the scenarios ran, for a config with ``[firmware]`` (written only then).
    model : ModelSummary or None
        How well the robot explains its own ``[model_validation]`` logs, which the
        model-scope requirements judge (written only for a config with the table).
    settings : dict or None
        Every setting of the config that changes what runs, ``table.key`` to a JSON
        scalar (:func:`~balbot_cli.pipeline.settings.config_settings`; ``None``: a saved
        result from before they were recorded).
    """

    _omitted = ("firmware", "model", "settings")
    format: str = SUMMARY_FORMAT
    balbot_version: str | None = None
    config: ConfigRef | None = None
    design: DesignSummary
    tilt_loop: LoopSummary | None = None
    yaw_loop: LoopSummary | None = None
    sample_time: float | None = None
    delay: float | None = None
    tilt_loop_sampled: LoopSummary | None = None
    yaw_loop_sampled: LoopSummary | None = None
    cascade: CascadeSummary | None = None
    limits: Limits | None = None
    requirements_defaulted: bool = False
    scenarios: Mapping[str, ScenarioSummary] = field(default_factory=dict)
    firmware: FirmwareSummary | None = None
    model: ModelSummary | None = None
    settings: Mapping[str, float | int | bool | str | None] | None = None

    def loop(self, name: str) -> LoopSummary | None:
        """The loop called ``name`` (one of :data:`LOOPS`)."""
        if name not in LOOPS:
            raise KeyError(f"a summary has no loop {name!r}")
        loop: LoopSummary | None = getattr(self, name)
        return loop

    @classmethod
    def from_json(cls, data: Mapping[str, object], where: str, path: str = "") -> Summary:
        """A summary read back (``where`` names the file in errors, ``path`` the summary's key in it).

        Raises
        ------
        ConfigError
            For another format tag, a missing part the gate reads (the design, the tilt
            and yaw loops) or any field of the wrong type; the message names it.
        """
        if data.get("format") != SUMMARY_FORMAT:
            raise ConfigError(f"{where}: format {data.get('format')!r} is not supported (expected {SUMMARY_FORMAT!r})")
        r = JsonReader(data, where, path)
        design = DesignSummary.read(r.table("design"))
        tilt, yaw = LoopSummary.read(r.table("tilt_loop")), LoopSummary.read(r.table("yaw_loop"))
        sampled = {k: None if (t := r.optional_table(k)) is None else LoopSummary.read(t) for k in LOOPS[2:]}
        limits = r.optional_table("limits")
        if limits is not None:
            for name, v in limits.data.items():
                if not isinstance(v, bool) and not is_number(v):
                    raise limits.bad(name, v, "a number or true/false")
        scenarios = r.table("scenarios") if "scenarios" in data else None
        cascade, firmware, config, model = (r.optional_table(k) for k in ("cascade", "firmware", "config", "model"))
        settings = r.optional_table("settings")
        if settings is not None:
            for name, v in settings.data.items():
                if v is not None and not isinstance(v, bool | int | float | str):
                    raise settings.bad(name, v, "a number, true/false, a string or null")
        return cls(
            balbot_version=r.text("balbot_version"),
            config=None if config is None else ConfigRef.read(config),
            design=design,
            tilt_loop=tilt,
            yaw_loop=yaw,
            sample_time=r.optional_number("sample_time"),
            delay=r.optional_number("delay"),
            tilt_loop_sampled=sampled["tilt_loop_sampled"],
            yaw_loop_sampled=sampled["yaw_loop_sampled"],
            cascade=None if cascade is None else CascadeSummary.read(cascade),
            limits=None if limits is None else {k: v for k, v in limits.data.items() if isinstance(v, float | bool)},
            requirements_defaulted=bool(r.flag("requirements_defaulted", False)),
            scenarios={}
            if scenarios is None
            else {name: ScenarioSummary.read(scenarios.sub(name, v)) for name, v in scenarios.data.items()},
            firmware=None if firmware is None else FirmwareSummary.read(firmware),
            model=None if model is None else ModelSummary.read(model),
            settings=None if settings is None else dict(settings.data),  # type: ignore[arg-type]  # checked above
        )


def _check_fields() -> None:
    """The summary's figures are the figure schema's (a test of the module, run at import)."""
    schema = {f.key for f in LOOP_FIGURES}
    if not set(LOOP_FIELDS) <= schema:
        raise ValueError(f"loop summary figures outside the schema: {set(LOOP_FIELDS) - schema}")
    names = {f.name for f in fields(ScenarioSummary)}
    if not set(METRIC_FIELDS) <= names:
        raise ValueError(f"scenario figures the summary does not carry: {set(METRIC_FIELDS) - names}")


_check_fields()

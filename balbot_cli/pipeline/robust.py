"""The ``balbot robust`` sweep: a config's uncertain robots through its loops and scenarios.

The controller keeps the nominal design (gains placed on the nominal robot); only the
plant varies. Work is cut into chunks of sample indices; each chunk draws its own
samples (sample ``i`` from its own seeded stream), runs every scenario through the
compiled batch engine and, when the requirements need them, the tilt-loop margins of
all its robots at once. A chunk's result depends only on its indices, so the sweep is
the same, bit for bit, in one process or spread over a Dask cluster.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..analysis import analyze_loop, firmware_tilt_loop, firmware_yaw_loop
from ..analysis.batch_margins import BatchMargins, tilt_margins_batch
from ..analysis.loops import yaw_loop
from ..catalogue import requirements
from ..config import Config, Scenario
from ..config.firmware import firmware_with, sensors_with
from ..controller import ControlLaw
from ..errors import ConfigError
from ..robust import FirmwarePlant, RegionMap, draw_samples, plant_of, region_of_attraction, robot_of
from ..simulation import COMPILED_METHODS, FirmwareSettings, MotorModel, SensorModel
from ..simulation.batch import BatchResult, ReferenceSpec, simulate_batch
from ..simulation.firmware_batch import simulate_firmware_batch
from .executor import Executor, InProcess
from .from_config import firmware_model_of, law_from_config, scenario_initial_state
from .summary import loop_summary
from .summary_types import LoopSummary

__all__ = [
    "DEFAULT_CHUNK",
    "Chunk",
    "RobustRun",
    "SampledLoops",
    "chunk_task",
    "evaluate_values",
    "firmware_plant",
    "needs_margins",
    "nominal_values",
    "plant_models",
    "run_chunk",
    "run_robust",
    "sample_config",
]

DEFAULT_CHUNK = 250
"""Samples per chunk (the unit of work of a worker)."""


def needs_margins(config: Config) -> bool:
    """Whether the requirements need the tilt loop of every sample.

    They do when a requirement judged per sample (:attr:`~balbot_cli.catalogue.Requirement.per_sample`)
    reads the loop: a loop limit, or a design limit (the sample's closed-loop poles).
    """
    return any(
        config.requirements.get(r.key) is not None
        for r in requirements()
        if r.per_sample and r.scope in ("loop", "design")
    )


@dataclass(frozen=True, kw_only=True)
class Chunk:
    """The result for samples ``start .. stop - 1``.

    Attributes
    ----------
    start, stop : int
        Sample indices.
    values : numpy.ndarray, shape (m, k)
        The varying parameters of each sample.
    runs : tuple of BatchResult
        One per scenario (config order).
    margins : BatchMargins or None
        Tilt-loop margins, when the requirements need them.
    sampled : tuple of SampledLoops or None
        With ``[firmware]`` and the margins: each sample's sampled loops at the firmware's
        sample time and the sample's own delay.
    timings : dict of str to float
        Wall time of the chunk's parts (simulation, margins), s: not part of the result
        (not compared; ``balbot robust --timings`` shows them).
    """

    start: int
    stop: int
    values: np.ndarray
    runs: tuple[BatchResult, ...]
    margins: BatchMargins | None
    timings: dict[str, float] = field(default_factory=dict, compare=False)
    sampled: tuple[SampledLoops, ...] | None = None


def _laws(config: Config, values: np.ndarray) -> list[ControlLaw]:
    assert config.uncertainty is not None
    nominal = law_from_config(config)
    names = config.uncertainty.names
    return [dataclasses.replace(nominal, robot=robot_of(nominal.robot, names, row)) for row in values]


def run_chunk(config: Config, start: int, stop: int, margins: bool) -> Chunk:
    """Draw samples ``start .. stop - 1`` and run every scenario (and the margins if asked)."""
    if config.uncertainty is None:
        raise ConfigError(f"{config.source}: no [uncertainty] table: nothing varies")
    try:
        values = draw_samples(config.uncertainty, config.robot, start, stop)
    except ValueError as exc:
        raise ConfigError(f"{config.source}: [uncertainty]: {exc}") from None
    return evaluate_values(config, values, start, margins)


def nominal_values(config: Config) -> np.ndarray:
    """The varying parameters at their nominal values (the config's robot and firmware models), one row."""
    unc = config.uncertainty
    assert unc is not None
    values = [unc.nominal(config.robot, name) for name in unc.names]
    return np.array([[np.nan if v is None else float(v) for v in values]])


def evaluate_values(config: Config, values: np.ndarray, start: int, margins: bool) -> Chunk:
    """Every scenario (and the margins if asked) of the robots with the parameter ``values``
    (rows; the first is sample ``start``): the work of :func:`run_chunk`, for drawn samples
    or the nominal robot (:func:`nominal_values`)."""
    stop = start + int(values.shape[0])
    laws = _laws(config, values)
    t0 = time.perf_counter()
    runs = []
    for sc in config.scenarios:
        x0 = np.array([scenario_initial_state(dataclasses.replace(config, robot=law.robot), sc) for law in laws])
        if config.firmware is not None:
            runs.append(_firmware_runs(config, sc, laws, x0, values))
            continue
        spec = ReferenceSpec(kind=sc.reference, options=sc.options)
        runs.append(simulate_batch(laws=laws, reference=spec, x0=x0, duration=sc.duration, settings=config.simulation))
    t1 = time.perf_counter()
    bm = tilt_margins_batch([law.robot for law in laws], laws[0].gains) if margins and laws else None
    sampled = None
    if bm is not None and config.firmware is not None:
        sampled = tuple(_sampled_loops(config, law, row) for law, row in zip(laws, values, strict=True))
    t2 = time.perf_counter()
    values.setflags(write=False)
    return Chunk(
        start=start,
        stop=stop,
        values=values,
        runs=tuple(runs),
        margins=bm,
        timings={"simulation": t1 - t0, "margins": t2 - t1},
        sampled=sampled,
    )


@dataclass(frozen=True, kw_only=True)
class SampledLoops:
    """One sample's loops as its firmware runs them (the summary's ``tilt_loop_sampled``, ``yaw_loop_sampled``)."""

    tilt_loop_sampled: LoopSummary
    yaw_loop_sampled: LoopSummary


def _sampled_loops(config: Config, law: ControlLaw, row: Sequence[float]) -> SampledLoops:
    """A sample's loops as its firmware runs them: ZOH at the sample time, its own delay,
    the velocity filter and the measurement path (:mod:`balbot_cli.analysis.firmware_loop`).

    The exact analysis of :func:`balbot_cli.analysis.analyze` (what ``balbot check`` gates
    on for the nominal robot), one sample at a time (its cost per sample:
    ``benchmarks/bench_robust_firmware.py``).
    """
    assert config.uncertainty is not None
    firmware, sensors, _ = plant_models(config, config.uncertainty.names, row)
    fw = firmware_model_of(config, firmware.sample_time, firmware.delay, firmware=firmware, sensors=sensors)
    tilt = firmware_tilt_loop(law.robot, law.gains, fw)
    yaw = firmware_yaw_loop(law.yaw.k, fw)
    return SampledLoops(
        tilt_loop_sampled=loop_summary(analyze_loop(tilt)), yaw_loop_sampled=loop_summary(analyze_loop(yaw))
    )


def firmware_plant(config: Config) -> FirmwarePlant | None:
    """The loop the firmware runs (``[firmware]``, ``[sensors]``, ``[motor]``), or ``None``."""
    if config.firmware is None:
        return None
    return FirmwarePlant(firmware=config.firmware, sensors=config.sensors, motor=config.motor)


def plant_models(
    config: Config, names: Sequence[str], row: Sequence[float]
) -> tuple[FirmwareSettings, SensorModel | None, MotorModel | None]:
    """The firmware, sensors and motor of one sample: the config's, with the sample's values.

    The values are in the config's units (degrees for the sensor keys), converted as the
    config loader converts them, so a sample exported as a config runs the same models.
    """
    assert config.firmware is not None
    plant = plant_of(names, row)
    firmware, sensors, motor = config.firmware, config.sensors, config.motor
    if "firmware" in plant:
        firmware = firmware_with(firmware, plant["firmware"])
    if "sensors" in plant:
        sensors = sensors_with(sensors, plant["sensors"])
    if "motor" in plant:
        assert motor is not None  # the config refuses to vary a motor it does not have
        motor = dataclasses.replace(motor, **plant["motor"])
    return firmware, sensors, motor


def _firmware_runs(
    config: Config, scenario: Scenario, laws: Sequence[ControlLaw], x0: np.ndarray, values: np.ndarray
) -> BatchResult:
    """The firmware-faithful loop of each sample (``[firmware]``) on the compiled firmware kernel.

    The loop of :func:`~balbot_cli.simulation.simulate_firmware` (sampled controller,
    delay, sensors with the config's seed, motor), exactly as ``balbot simulate`` runs it
    but compiled (:func:`~balbot_cli.simulation.firmware_batch.simulate_firmware_batch`:
    the same functions; between the firmware's instants Dormand-Prince 5(4) instead of
    DOP853, so each row agrees with the single run to 1e-6). When the firmware model's
    own keys vary (``[uncertainty.motor]`` ...), each sample runs with its own models.
    """
    assert config.firmware is not None and config.uncertainty is not None
    spec = ReferenceSpec(kind=scenario.reference, options=scenario.options)

    def run(
        ls: Sequence[ControlLaw], xs: np.ndarray, fw: FirmwareSettings, se: SensorModel | None, mo: MotorModel | None
    ) -> BatchResult:
        return simulate_firmware_batch(
            laws=ls,
            reference=spec,
            x0=xs,
            duration=scenario.duration,
            settings=config.simulation,
            firmware=fw,
            sensors=se,
            motor=mo,
        )

    if not config.uncertainty.plant:
        return run(laws, x0, config.firmware, config.sensors, config.motor)
    names = config.uncertainty.names
    return _concat([run([law], x0[i : i + 1], *plant_models(config, names, values[i])) for i, law in enumerate(laws)])


@dataclass(frozen=True, kw_only=True)
class RobustRun:
    """A whole sweep.

    Attributes
    ----------
    config : Config
    law : ControlLaw
        The nominal law (its gains are used for every sample).
    names : tuple of str
        Varying parameters.
    values : numpy.ndarray, shape (n, k)
        Their values per sample.
    runs : dict of str to BatchResult
        Scenario name -> metrics of every sample.
    margins : BatchMargins or None
        Tilt-loop margins of every sample (when a loop requirement is set).
    sampled : tuple of SampledLoops or None
        With ``[firmware]`` and the margins: each sample's sampled loops (see :class:`Chunk`).
    yaw_loop : LoopSummary
        The yaw loop's summary (``L = k/s`` does not depend on the robot).
    yaw_pole : float
        The yaw error pole -k, 1/s.
    region : RegionMap or None
        Region of attraction of the nominal robot (with ``[firmware]`` on the loop the
        firmware runs, :func:`firmware_plant`).
    model : str
        ``"continuous"`` (batch engine) or ``"firmware"`` (the firmware-faithful loop,
        compiled too).
    timings : dict of str to float
        Wall time by part, s (simulation and margins summed over chunks): not part of the
        result (not compared, in no output but ``balbot robust --timings``).
    nominal : Chunk or None
        The nominal robot run and measured as the samples are (``run.of(run.nominal)``
        is it as a one-sample sweep); ``None`` for a sweep of selected samples.
    first : int
        The index of the first sample in :attr:`values` (0, or ``K`` for sample ``K`` alone).
    """

    config: Config
    law: ControlLaw
    names: tuple[str, ...]
    values: np.ndarray
    runs: dict[str, BatchResult]
    margins: BatchMargins | None
    yaw_loop: LoopSummary
    yaw_pole: float
    region: RegionMap | None
    model: str
    timings: dict[str, float] = field(default_factory=dict, compare=False)
    sampled: tuple[SampledLoops, ...] | None = None
    nominal: Chunk | None = None
    first: int = 0

    @property
    def samples(self) -> int:
        """Number of samples."""
        return int(self.values.shape[0])

    def of(self, chunk: Chunk) -> RobustRun:
        """This sweep with ``chunk``'s robots in place of its samples (the nominal robot, say)."""
        return dataclasses.replace(
            self,
            values=chunk.values,
            runs={name: chunk.runs[j] for j, name in enumerate(self.runs)},
            margins=chunk.margins,
            sampled=chunk.sampled,
            nominal=None,
            first=chunk.start,
        )


def chunk_task(job: tuple[Config, bool], bounds: tuple[int, int]) -> Chunk:
    """One unit of work of a sweep for an :class:`~balbot_cli.pipeline.executor.Executor`: :func:`run_chunk`."""
    config, margins = job
    return run_chunk(config, bounds[0], bounds[1], margins)


def _concat(parts: Sequence[BatchResult]) -> BatchResult:
    table = np.concatenate([p.table for p in parts])
    final = np.concatenate([p.final_state for p in parts])
    table.setflags(write=False)
    final.setflags(write=False)
    return BatchResult(table=table, final_state=final)


def _concat_margins(parts: Sequence[BatchMargins | None]) -> BatchMargins | None:
    if not parts or any(p is None for p in parts):
        return None
    ps = [p for p in parts if p is not None]
    arrays = [np.concatenate([getattr(p, f) for p in ps]) for f in ("stable", "poles", "values")]
    for a in arrays:
        a.setflags(write=False)
    return BatchMargins(stable=arrays[0], poles=arrays[1], values=arrays[2])


def run_robust(
    config: Config,
    *,
    samples: int | None = None,
    seed: int | None = None,
    chunk: int = DEFAULT_CHUNK,
    executor: Executor | None = None,
    progress: Callable[[int], None] | None = None,
    region: bool = True,
    margins: bool | None = None,
    only: int | None = None,
) -> RobustRun:
    """The sweep of a config's ``[uncertainty]`` (and its ``[robust.region]``), with the nominal robot beside it.

    Parameters
    ----------
    config : Config
        A loaded config with an ``[uncertainty]`` table.
    samples, seed : int or None
        Override ``[uncertainty] samples`` and ``seed``.
    chunk : int
        Samples per chunk.
    executor : Executor or None
        Runs the chunks (:class:`~balbot_cli.pipeline.executor.InProcess` by default, or
        a Dask cluster: :func:`~balbot_cli.pipeline.executor.dask_executor`).
    progress : callable or None
        Called with the number of samples finished, after each chunk.
    region : bool
        Map the region of attraction when the config has ``[robust.region]``.
    margins : bool or None
        Compute the tilt-loop margins of every sample; default: when the requirements
        have a loop limit.
    only : int or None
        Run sample ``only`` alone (the robot it is in the whole sweep: each sample has its
        own seeded stream), without the nominal robot and the region.

    Raises
    ------
    ConfigError
        No ``[uncertainty]``, or ``only`` outside the samples.
    """
    unc = config.uncertainty
    if unc is None:
        raise ConfigError(f"{config.source}: no [uncertainty] table: nothing varies (see balbot robust --help)")
    if samples is not None or seed is not None:
        unc = dataclasses.replace(
            unc, samples=unc.samples if samples is None else samples, seed=unc.seed if seed is None else seed
        )
        config = dataclasses.replace(config, uncertainty=unc)
    need = needs_margins(config) if margins is None else margins
    bounds = [(a, min(a + chunk, unc.samples)) for a in range(0, unc.samples, chunk)]
    if only is not None:
        if not 0 <= only < unc.samples:
            raise ConfigError(
                f"--export-sample {only}: expected a sample index in [0, {unc.samples - 1}] ({unc.samples} samples)"
            )
        bounds, region = [(only, only + 1)], False
    t0 = time.perf_counter()
    done = None if progress is None else (lambda c: progress(c.stop - c.start))
    chunks = (executor or InProcess()).map(chunk_task, (config, need), bounds, done)
    t1 = time.perf_counter()
    law = law_from_config(config)
    runs = {sc.name: _concat([c.runs[j] for c in chunks]) for j, sc in enumerate(config.scenarios)}
    yaw = analyze_loop(yaw_loop(law.yaw.k))
    rmap = None
    if region and config.region is not None:
        rmap = region_of_attraction(law, config.region, config.simulation, firmware=firmware_plant(config))
    t2 = time.perf_counter()
    values = np.concatenate([c.values for c in chunks]) if chunks else np.zeros((0, len(unc.parameters)))
    values.setflags(write=False)
    nominal = None
    if only is None:
        nominal = evaluate_values(config, nominal_values(config), 0, need)
    return RobustRun(
        config=config,
        law=law,
        names=unc.names,
        values=values,
        runs=runs,
        margins=_concat_margins([c.margins for c in chunks]) if need else None,
        sampled=None if any(c.sampled is None for c in chunks) else tuple(x for c in chunks for x in (c.sampled or ())),
        yaw_loop=loop_summary(yaw),
        yaw_pole=-law.yaw.k,
        region=rmap,
        model="continuous" if config.firmware is None else "firmware",
        timings={
            "sweep": t1 - t0,
            "simulation": sum(c.timings["simulation"] for c in chunks),
            "margins": sum(c.timings["margins"] for c in chunks),
            "region": t2 - t1,
        },
        nominal=nominal,
        first=bounds[0][0] if bounds else 0,
    )


def sample_config(run: RobustRun, k: int) -> str:
    """The config text of sample ``k``: its robot, the nominal gains, no ``[uncertainty]``.

    ``balbot simulate --config`` on it reproduces sample ``k``'s runs: the config pins the
    engine the sweep ran (``[simulation] engine = "compiled"``, the batch kernel as a
    single run, with ``method = "RK45"`` when the config's was a stiff one: the kernel
    integrates with Dormand-Prince 5(4)), so each metric equals the sweep's row to
    round-off (1e-9). A ``[firmware]`` sweep runs the compiled firmware loop, a single
    run the firmware loop of :func:`~balbot_cli.simulation.simulate_firmware`: they
    agree to 1e-6.
    """
    from ..config.edit import sample_config_text

    if not run.first <= k < run.first + run.samples:
        raise ConfigError(f"--export-sample {k}: expected a sample index in [0, {run.samples - 1}]")
    row = run.values[k - run.first]
    robot = robot_of(run.config.robot, run.names, row)
    g = run.law.gains
    assert run.config.uncertainty is not None
    note = (
        f"sample {k} of balbot robust (seed {run.config.uncertainty.seed}) from {run.config.source}: "
        "its robot, the nominal gains"
    )
    plant = plant_of(run.names, row)
    settings: list[tuple[str, str, object]] = []
    if run.model == "continuous":
        settings.append(("simulation", "engine", "compiled"))
        if run.config.simulation.method not in COMPILED_METHODS:
            settings.append(("simulation", "method", "RK45"))
    return sample_config_text(run.config.text, robot, (g.k10, g.k11, g.k20), note, plant, settings)

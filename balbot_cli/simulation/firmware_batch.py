"""The firmware-faithful loop for many robots, compiled (numba): ``balbot robust`` with ``[firmware]``.

The loop of :func:`~balbot_cli.simulation.simulate_firmware` (the sampled controller at
``sample_time`` with its velocity filter and sgn(d_v) rule, the command held from
``t_k + delay``, the ``[sensors]`` odometry and IMU with the same seeded draws, the
``[motor]`` torque-speed limit) with the functions it calls compiled as they are
(:mod:`._firmware_kernel`); the plant between two instants is integrated by the batch
engine's Dormand-Prince 5(4) at the simulation tolerances instead of DOP853, so a batch
row agrees with the single run of the same robot to the solvers' accuracy (a test holds
every metric to 1e-6). The result is a :class:`~balbot_cli.simulation.batch.BatchResult`
like the continuous batch's; like it, it imports numba only when called.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from functools import lru_cache
from typing import Any

import numpy as np

from ..controller import ControlLaw, filter_coefficient
from ..controller import sampled as _sampled_mod
from ..controller import switching as _switching_mod
from ..controller.sampled import NO_EXCITATION, NO_FILTER
from . import motor as _motor_mod
from . import sensors as _sensors_mod
from .batch import (
    _DIGEST_MODULES,
    KERNEL_FILES,
    BatchResult,
    ReferenceSpec,
    _cache_folder,
    batch_constants,
    kernel_cached,
    outer_table,
    run_rows,
    shared_outer,
    source_digest,
)
from .firmware import FirmwareSettings, firmware_grid
from .metrics import SETTLE_RADIUS
from .motor import MotorModel
from .sensors import SensorModel, dropout_draws, noise_draws, sensor_constants
from .settings import SimulationSettings, evaluation_budget
from .tables import MOTOR_FIELDS, N_DROP, N_METRICS, N_MOTOR, N_NOISE, N_SENSOR, N_STATES

__all__ = ["COMPILE_NOTICE", "compile_notice", "firmware_kernel_cached", "simulate_firmware_batch"]


def simulate_firmware_batch(
    *,
    laws: Sequence[ControlLaw],
    reference: ReferenceSpec,
    x0: np.ndarray,
    duration: float,
    settings: SimulationSettings,
    firmware: FirmwareSettings,
    sensors: SensorModel | None = None,
    motor: MotorModel | None = None,
) -> BatchResult:
    """Each law from its initial state through one reference, as the firmware runs it (compiled).

    Parameters
    ----------
    laws : sequence of ControlLaw
        One robot and controller per run; all must share the outer gains.
    reference : ReferenceSpec
        The reference trajectory.
    x0 : numpy.ndarray, shape (n, 8)
        Initial states (each run's odometry starts from its pose).
    duration : float
        End time, s.
    settings : SimulationSettings
        Tolerances of the integration between instants, fall limit, output spacing.
    firmware, sensors, motor
        As for :func:`~balbot_cli.simulation.simulate_firmware` (one sensor seed for all:
        every run sees the same draws, as each single run would).
    """
    if not laws:
        return BatchResult(table=np.zeros((0, N_METRICS)), final_state=np.zeros((0, N_STATES)))
    o = shared_outer(laws)
    x0 = np.atleast_2d(np.asarray(x0, dtype=float))
    if x0.shape != (len(laws), N_STATES):
        raise ValueError(f"x0 must have shape ({len(laws)}, {N_STATES}), got {x0.shape}")
    ts = float(firmware.sample_time)
    beta = filter_coefficient(ts, firmware.velocity_cutoff_hz)
    n_samples = math.floor(duration / ts + 1e-9) + 1
    drop = np.zeros((1, N_DROP))  # one row: no dropouts (the kernel reads a row per sample only with more)
    if sensors is None:
        sensing, noise, sens = 0, np.zeros((1, N_NOISE)), np.zeros((len(laws), N_SENSOR))
    else:
        sensing, noise = 1, noise_draws(sensors, n_samples)
        if sensors.dropout_rate > 0.0:
            drop = dropout_draws(sensors, max(n_samples, 2))
        sens = np.array(
            [
                [float(v) for v in sensor_constants(sensors, law.robot.r, law.robot.b, ts, x0[i])]
                for i, law in enumerate(laws)
            ]
        )
    exc = NO_EXCITATION if firmware.excitation is None else firmware.excitation.constants()
    mot = np.zeros(N_MOTOR)
    if motor is not None:
        mot[:] = [1.0 if f == "present" else float(getattr(motor, f)) for f in MOTOR_FIELDS]
    mc, ic = batch_constants(laws)
    kind, rp, wx, wc, hg, hv = reference.arrays()

    def arr(a: Any) -> np.ndarray:
        return np.array(a, dtype=float, order="C")

    budget = evaluation_budget(settings, duration, restarts=2 * n_samples)  # a sample and a command each
    args = (
        arr(mc), arr(ic), arr(outer_table(o)), float(NO_FILTER if beta is None else beta), int(kind),
        arr(rp), arr(wx), arr(wc), arr(hg), arr(hv), arr(x0), arr(firmware_grid(duration, settings.output_dt)),
        float(duration), ts, float(firmware.delay), int(sensing), arr(sens), arr(noise), arr(drop),
        float(firmware.max_hold), arr(exc), arr(mot),
        float(settings.rtol), float(settings.atol), math.radians(settings.fall_deg), int(budget), float(SETTLE_RADIUS),
    )  # fmt: skip
    table, final = run_rows(_firmware_kernel(), args, PER_ROBOT)
    table.setflags(write=False)
    final.setflags(write=False)
    return BatchResult(table=table, final_state=final)


PER_ROBOT = ("mc", "ic", "x0", "sens")
"""The firmware kernel's arguments with one row per robot (:func:`~.batch.run_rows` splits them)."""


def _source_digest() -> str:
    """Digest of every source the firmware kernel compiles (ties numba's cache entry to them)."""
    modules = (*_DIGEST_MODULES, _sampled_mod, _switching_mod, _sensors_mod, _motor_mod)
    return source_digest(modules, (*KERNEL_FILES, "_firmware_kernel.py"))


FIRMWARE_INDEX_PATTERN = "_firmware_kernel.make_firmware_kernel.locals.firmware_kernel-*.py{major}{minor}*.nbi"
"""numba's index file of the firmware kernel (see :data:`~.batch.KERNEL_INDEX_PATTERN`)."""


def firmware_kernel_cached() -> bool:
    """Whether numba's cache folder holds an index of the firmware kernel (or it is loaded).

    A quicker, looser probe than :func:`~.batch.kernel_cached`: an index written for other
    sources answers True (numba then compiles anyway); no index answers False. Imports no numba.
    """
    if _firmware_kernel.cache_info().currsize > 0:
        return True
    folder = _cache_folder()
    pattern = FIRMWARE_INDEX_PATTERN.format(major=sys.version_info.major, minor=sys.version_info.minor)
    return folder is not None and any(folder.glob(pattern))


COMPILE_NOTICE = "balbot: compiling the {what} (once per machine and balbot version, ~10 s; then cached by numba)"
"""The progress line a command prints before a kernel's first compilation (:func:`compile_notice`)."""


def compile_notice(firmware: bool = False) -> str | None:
    """The line to print before a run that will compile a kernel first, else ``None``.

    ``firmware``: the firmware-faithful kernel (:mod:`.firmware_batch`, whose cache is
    judged by its index file alone), else the continuous one (:func:`kernel_cached`).
    Nothing is compiled or loaded.
    """
    if firmware:
        return None if firmware_kernel_cached() else COMPILE_NOTICE.format(what="firmware simulation kernel")
    return None if kernel_cached() else COMPILE_NOTICE.format(what="simulation kernel")


@lru_cache(maxsize=1)
def _firmware_kernel() -> Any:
    """The compiled firmware kernel (built and loaded from numba's disk cache once per process)."""
    from ._firmware_kernel import make_firmware_kernel

    return make_firmware_kernel(_source_digest())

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

import hashlib
import inspect
import math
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
from .batch import _DIGEST_MODULES, METRIC_COLUMNS, BatchResult, ReferenceSpec, batch_constants
from .firmware import FirmwareSettings, firmware_grid
from .metrics import SETTLE_RADIUS
from .motor import MotorModel
from .sensors import SensorModel, dropout_draws, noise_draws, sensor_constants
from .settings import SimulationSettings

__all__ = ["simulate_firmware_batch"]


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
        return BatchResult(table=np.zeros((0, len(METRIC_COLUMNS))), final_state=np.zeros((0, 8)))
    o = laws[0].outer
    if any(law.outer != o for law in laws):
        raise ValueError("every law of a batch must share the outer gains")
    x0 = np.atleast_2d(np.asarray(x0, dtype=float))
    if x0.shape != (len(laws), 8):
        raise ValueError(f"x0 must have shape ({len(laws)}, 8), got {x0.shape}")
    ts = float(firmware.sample_time)
    beta = filter_coefficient(ts, firmware.velocity_cutoff_hz)
    n_samples = math.floor(duration / ts + 1e-9) + 1
    drop = np.zeros((1, 7))
    if sensors is None:
        sensing, noise, sens = 0, np.zeros((1, 3)), np.zeros((len(laws), 14))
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
    mot = np.zeros(4) if motor is None else np.array([1.0, motor.kt, motor.resistance, motor.supply_voltage])
    mc, ic = batch_constants(laws)
    kind, rp, wx, wc, hg, hv = reference.arrays()

    def arr(a: Any) -> np.ndarray:
        return np.array(a, dtype=float, order="C")

    table, final = _firmware_kernel()(
        arr(mc), arr(ic), arr([o.a1, o.a2, o.a3, o.d0, o.a0]), float(NO_FILTER if beta is None else beta), int(kind),
        arr(rp), arr(wx), arr(wc), arr(hg), arr(hv), arr(x0), arr(firmware_grid(duration, settings.output_dt)),
        float(duration), ts, float(firmware.delay), int(sensing), arr(sens), arr(noise), arr(drop),
        float(firmware.max_hold), arr(exc), arr(mot),
        float(settings.rtol), float(settings.atol), math.radians(settings.fall_deg), float(SETTLE_RADIUS),
    )  # fmt: skip
    table.setflags(write=False)
    final.setflags(write=False)
    return BatchResult(table=table, final_state=final)


def _source_digest() -> str:
    """Digest of every source the firmware kernel compiles (ties numba's cache entry to them)."""
    h = hashlib.sha256()
    for mod in (*_DIGEST_MODULES, _sampled_mod, _switching_mod, _sensors_mod, _motor_mod):
        h.update(inspect.getsource(mod).encode("utf-8"))
    return h.hexdigest()


@lru_cache(maxsize=1)
def _firmware_kernel() -> Any:
    """The compiled firmware kernel (built and loaded from numba's disk cache once per process)."""
    from ._firmware_kernel import make_firmware_kernel

    return make_firmware_kernel(_source_digest())

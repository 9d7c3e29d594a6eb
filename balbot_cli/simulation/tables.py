"""The layouts of the compiled kernels' tables: every width and column index, by name.

The kernels (:mod:`._batch_kernel`, :mod:`._firmware_kernel`) take and return plain
float arrays. Each array's columns are named here, once, from the NamedTuple or the
tuple of names it holds (:class:`~balbot_cli.model.ModelConstants`,
:class:`~balbot_cli.controller.InnerConstants`, :data:`METRIC_COLUMNS`,
:data:`~.signals.SIGNAL_NAMES`, ...), so that the code packing a table (``batch.py``)
and the code unpacking it (the kernels) cannot drift apart: a field added to a
NamedTuple widens its table everywhere (``tests/test_architecture.py`` refuses a
literal width or column index in the kernel and batch modules).

numba freezes these module globals into the compiled code as constants.
"""

from __future__ import annotations

import dataclasses

from ..controller import InnerConstants, OuterLoop
from ..controller.sampled import MEASUREMENT_FIELDS, STATE_FIELDS, Excitation
from ..model import N_STATES, ModelConstants
from ..reference import REF_FIELDS
from .signals import SIGNAL_NAMES

__all__ = [
    "COMMAND_FIELDS",
    "CONTROLLER_STATE_FIELDS",
    "CS_SGN",
    "C_TAU1",
    "C_TAU1_REQ",
    "C_TAU2",
    "C_TAU2_REQ",
    "DROP_COLUMNS",
    "EXCITATION_FIELDS",
    "EX_LFSR0",
    "INFO_COLUMNS",
    "I_SAMPLES",
    "I_T_END",
    "LOG_COLUMNS",
    "LOG_SIGNALS",
    "LOG_STATE",
    "LOG_T",
    "MC_B2R",
    "MC_INV_R",
    "MC_RB",
    "METRIC_COLUMNS",
    "MOTOR_FIELDS",
    "MO_KT",
    "MO_PRESENT",
    "MO_RESISTANCE",
    "MO_VOLTAGE",
    "M_FELL_AT",
    "M_NFEV",
    "M_STATUS",
    "M_SWITCHES",
    "NOISE_COLUMNS",
    "N_COMMAND",
    "N_CONTROLLER_STATE",
    "N_DROP",
    "N_EXCITATION",
    "N_INFO",
    "N_INNER",
    "N_METRICS",
    "N_MODEL",
    "N_MOTOR",
    "N_NOISE",
    "N_OUTER",
    "N_SENSOR",
    "N_SIGNALS",
    "N_STATES",
    "OUTER_FIELDS",
    "R_THETA",
    "R_THETA_DOT",
    "R_V",
    "R_X",
    "R_Y",
    "SENSOR_FIELDS",
    "STATUS_CHATTER",
    "STATUS_OK",
    "STATUS_STALLED",
    "STATUS_STEP",
    "metric",
    "signal",
]

STATUS_OK = 0
"""The run ended normally (reached the end, or fell: a fall is a result)."""
STATUS_CHATTER = 1
"""sgn(d_v) switched :data:`~.continuous.MAX_SWITCHES` times (the single run raises SimulationError)."""
STATUS_STEP = 2
"""The step size fell below round-off (the single run's solver would fail)."""
STATUS_STALLED = 3
"""The run used up its budget of right-hand-side evaluations (:func:`~.settings.evaluation_budget`)."""

METRIC_COLUMNS: tuple[str, ...] = (
    "max_tilt_deg",
    "rms_error",
    "final_error",
    "settling_time",
    "peak_torque",
    "min_v",
    "saturated_time",
    "fell",
    "fell_at",
    "switches",
    "status",
    "nfev",
    "peak_torque_requested",
)
"""Columns of the kernels' metric table (``nan`` for ``None``; fell, switches, status, nfev as floats)."""

N_METRICS = len(METRIC_COLUMNS)


def metric(name: str) -> int:
    """The column of ``name`` in :data:`METRIC_COLUMNS`."""
    return METRIC_COLUMNS.index(name)


M_FELL_AT = metric("fell_at")
M_SWITCHES = metric("switches")
M_STATUS = metric("status")
M_NFEV = metric("nfev")

N_MODEL = len(ModelConstants._fields)
"""Width of the model table: one :class:`~balbot_cli.model.ModelConstants` per robot."""
N_INNER = len(InnerConstants._fields)
"""Width of the inner table: one :class:`~balbot_cli.controller.InnerConstants` per law
(``feedforward`` as 0/1, an unlimited ``lim`` as ``inf``)."""

OUTER_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(OuterLoop))
"""The outer gains as the kernels take them: the fields of
:class:`~balbot_cli.controller.OuterLoop`, in the order of ``outer_core``'s parameters."""
N_OUTER = len(OUTER_FIELDS)

N_SIGNALS = len(SIGNAL_NAMES)


def signal(name: str) -> int:
    """The column of ``name`` in :data:`~.signals.SIGNAL_NAMES`."""
    return SIGNAL_NAMES.index(name)


INFO_COLUMNS: tuple[str, ...] = ("samples", "t_end")
"""Columns of the batch kernel's ``info``: samples logged, time reached (s)."""
N_INFO = len(INFO_COLUMNS)
I_SAMPLES = INFO_COLUMNS.index("samples")
I_T_END = INFO_COLUMNS.index("t_end")

LOG_T = 0
"""Column of the time in a logged row; the state follows, then the signals."""
LOG_STATE = LOG_T + 1
LOG_SIGNALS = LOG_STATE + N_STATES
LOG_COLUMNS = LOG_SIGNALS + N_SIGNALS
"""A logged row of the batch kernel: t, the state (N_STATES), the signals (N_SIGNALS)."""

R_X = REF_FIELDS.index("x")
R_Y = REF_FIELDS.index("y")
R_V = REF_FIELDS.index("v")
R_THETA = REF_FIELDS.index("theta")
R_THETA_DOT = REF_FIELDS.index("theta_dot")
"""Fields of the reference (:data:`~balbot_cli.reference.REF_FIELDS`) the kernels log."""

MC_RB = ModelConstants._fields.index("rb")
MC_INV_R = ModelConstants._fields.index("inv_r")
MC_B2R = ModelConstants._fields.index("b2r")
"""Columns of the model table the kernels read besides the dynamics (r/b, 1/r, b/(2r))."""

SENSOR_FIELDS: tuple[str, ...] = (
    "tilt_noise",
    "gyro_noise",
    "gyro_bias",
    "quantum",
    "yaw_gyro",
    "r",
    "rb",
    "ts",
    "phi1_0",
    "phi2_0",
    "theta0",
    "v0",
    "w0",
    "tilt_offset",
)
"""The sensor table of the firmware kernel: :data:`~.sensors.SensorConstants` per robot
(``yaw_gyro`` as 0/1), in the order ``measure_core`` unpacks them."""
N_SENSOR = len(SENSOR_FIELDS)

NOISE_COLUMNS: tuple[str, ...] = ("tilt", "tilt_rate", "yaw_rate")
"""The draws of one controller sample (:func:`~.sensors.noise_draws`), in ``measure_core``'s order."""
N_NOISE = len(NOISE_COLUMNS)

MOTOR_FIELDS: tuple[str, ...] = ("present", "kt", "resistance", "supply_voltage")
"""The motor row of the firmware kernel (``present`` 0: no motor model, the command as it is)."""
N_MOTOR = len(MOTOR_FIELDS)
MO_PRESENT, MO_KT, MO_RESISTANCE, MO_VOLTAGE = (MOTOR_FIELDS.index(f) for f in MOTOR_FIELDS)

COMMAND_FIELDS: tuple[str, ...] = ("tau1", "tau2", "tau1_requested", "tau2_requested")
"""A command of the firmware kernel's history: the torques commanded and those the law asked for, N m."""
N_COMMAND = len(COMMAND_FIELDS)
C_TAU1, C_TAU2, C_TAU1_REQ, C_TAU2_REQ = (COMMAND_FIELDS.index(f) for f in COMMAND_FIELDS)

DROP_COLUMNS: tuple[str, ...] = MEASUREMENT_FIELDS
"""The dropout table of the firmware kernel: one row per controller sample
(:func:`~.sensors.dropout_draws`), 1.0 where that measurement field is lost, in the order of
:data:`~balbot_cli.controller.sampled.MEASUREMENT_FIELDS` (``drop_core``'s); one row of
zeros: no dropouts."""
N_DROP = len(DROP_COLUMNS)

EXCITATION_FIELDS: tuple[str, ...] = Excitation._fields
"""The excitation row of the firmware kernel: :meth:`~balbot_cli.controller.sampled.Excitation.constants`
(or ``NO_EXCITATION``), in the order ``sampled_core`` unpacks them."""
N_EXCITATION = len(EXCITATION_FIELDS)
EX_LFSR0 = EXCITATION_FIELDS.index("lfsr0")

CONTROLLER_STATE_FIELDS: tuple[str, ...] = STATE_FIELDS
"""The sampled controller's state the firmware kernel threads through ``sampled_core``
(:data:`~balbot_cli.controller.sampled.STATE_FIELDS`: sgn(d_v), the filter, the sample count,
the fault policy's held values and ages, the excitation's LFSR)."""
N_CONTROLLER_STATE = len(CONTROLLER_STATE_FIELDS)
CS_SGN = CONTROLLER_STATE_FIELDS.index("sgn")

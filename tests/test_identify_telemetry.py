"""The ``balbot-telemetry/1`` log: reading (units, column map, every bad input) and writing.

Every bad input the format refuses raises one ``TelemetryError`` whose one-line message
names the file, the line and the column; the writer's log is checked against what a
wrapped controller itself recorded at each sample (the measurement it saw, the command it
gave), not against balbot's own log signals.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from balbot_cli.errors import EXIT_USAGE, BalbotError
from balbot_cli.identify import (
    COLUMNS,
    TELEMETRY_FORMAT,
    ColumnSpec,
    Telemetry,
    TelemetryColumns,
    TelemetryError,
    check_log,
    format_telemetry,
    parse_telemetry,
    telemetry_from_firmware,
)

HEADER = ",".join(COLUMNS)


def _rows(n: int = 6, ts: float = 0.01) -> list[list[float]]:
    rng = np.random.default_rng(0)
    return [[k * ts, *(0.01 * rng.normal(size=6)).tolist()] for k in range(n)]


def _text(rows: list[list[float]], header: str = HEADER, comments: str = "# a log\n") -> str:
    return comments + header + "\n" + "\n".join(",".join(repr(v) for v in r) for r in rows) + "\n"


def _log(n: int = 50, ts: float = 0.005, yaw: bool = False) -> Telemetry:
    rng = np.random.default_rng(1)
    t = np.arange(n) * ts
    cols = rng.normal(size=(6, n))
    return Telemetry(
        source="x.csv",
        t=t,
        tilt=cols[0],
        tilt_rate=cols[1],
        phi1=cols[2],
        phi2=cols[3],
        tau1=cols[4],
        tau2=cols[5],
        yaw_rate=rng.normal(size=n) if yaw else None,
        lines=np.arange(n) + 1,
        sample_time=ts,
    )


@pytest.mark.parametrize("yaw", [False, True])
def test_write_then_read_gives_the_log_back(yaw):
    log = _log(yaw=yaw)
    text = format_telemetry(log, comments=("robot: example",))
    assert text.startswith(f"# {TELEMETRY_FORMAT}\n# robot: example\n")
    back = parse_telemetry(text, source="x.csv")
    for name in ("t", "tilt", "tilt_rate", "phi1", "phi2", "tau1", "tau2"):
        assert np.allclose(getattr(back, name), getattr(log, name), rtol=1e-11, atol=1e-14), name
    assert (back.yaw_rate is None) == (not yaw)
    if yaw:
        assert np.allclose(back.yaw_rate, log.yaw_rate, rtol=1e-11)
    assert back.sample_time == pytest.approx(0.005, rel=1e-12)
    assert back.channels[-1] == ("yaw_rate" if yaw else "phi_left")
    # the file lines of the samples: the comments (3 or 4) and the header come first
    assert back.lines[0] == text.splitlines().index(",".join((*COLUMNS, *(["yaw_rate"] if yaw else [])))) + 2


def test_bytes_with_a_bom_and_crlf_read_as_text():
    text = _text(_rows()).replace("\n", "\r\n")
    log = parse_telemetry(b"\xef\xbb\xbf" + text.encode(), source="w.csv")
    assert len(log) == 6 and log.lines[0] == 3


def test_a_users_names_and_units_are_converted_to_si():
    """pitch in deg, gyro in deg/s, encoders in counts, torques in mN m; an ignored column."""
    rows = _rows(8)
    cpr = 1000
    cols = TelemetryColumns(
        columns={
            "tilt": ColumnSpec("pitch", "deg"),
            "tilt_rate": ColumnSpec("gyro_y", "deg/s"),
            "phi_right": ColumnSpec("encR", "counts"),
            "phi_left": ColumnSpec("encL", "counts"),
            "tau_right": ColumnSpec("tauR", "mN m"),
            "tau_left": ColumnSpec("tauL", "mN m"),
            "yaw_rate": ColumnSpec("gyro_z", "rad/s"),
        },
        encoder_cpr=cpr,
        ignore=("vbat",),
    )
    header = "t,pitch,gyro_y,encR,encL,tauR,tauL,vbat,gyro_z"
    rows_user = [[r[0], *r[1:7], 12.0, 0.5] for r in rows]
    log = parse_telemetry(_text(rows_user, header), source="mine.csv", columns=cols)
    arr = np.array(rows)
    assert np.allclose(log.tilt, np.radians(arr[:, 1]))
    assert np.allclose(log.tilt_rate, np.radians(arr[:, 2]))
    assert np.allclose(log.phi1, arr[:, 3] * 2 * math.pi / cpr)
    assert np.allclose(log.phi2, arr[:, 4] * 2 * math.pi / cpr)
    assert np.allclose(log.tau1, arr[:, 5] * 1e-3) and np.allclose(log.tau2, arr[:, 6] * 1e-3)
    assert np.allclose(log.yaw_rate, 0.5)
    assert log.column("tilt") == "pitch" and log.column("t") == "t"


def _bad(text: str | bytes, columns: TelemetryColumns | None = None) -> TelemetryError:
    with pytest.raises(TelemetryError) as info:
        parse_telemetry(text, source="logs/run1.csv", columns=columns)
    err = info.value
    msg = str(err)
    assert msg.startswith("logs/run1.csv") and "\n" not in msg
    assert isinstance(err, BalbotError) and err.exit_code == EXIT_USAGE
    return err


def _with(rows, r, c, value):
    rows = [list(x) for x in rows]
    rows[r][c] = value
    return rows


def _raw(rows, header=HEADER):
    return "# c\n" + header + "\n" + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n"


@pytest.mark.parametrize(
    ("cell", "word"), [("nan", "not a finite number"), ("inf", "not a finite number"), ("-inf", "not a finite number"),
                       ("abc", "not a number"), ("", "not a number")]
)  # fmt: skip
def test_a_cell_that_is_not_a_finite_number(cell, word):
    err = _bad(_raw(_with(_rows(), 3, 2, cell)))
    assert (err.line, err.column) == (6, "tilt_rate")  # comment, header, rows from line 3
    assert word in str(err) and "line 6" in str(err) and "column 'tilt_rate'" in str(err)


def test_t_not_increasing():
    rows = _rows()
    rows[4][0] = rows[3][0]
    err = _bad(_raw(rows))
    assert (err.line, err.column) == (7, "t") and "t must increase" in str(err)
    rows[4][0] = rows[2][0]
    assert _bad(_raw(rows)).line == 7


def test_irregular_sampling_beyond_one_percent():
    rows = _rows(10)
    for r in rows[6:]:
        r[0] += 0.0002  # one interval 2 % long
    err = _bad(_raw(rows))
    assert (err.line, err.column) == (9, "t") and "differs from the log's 0.01 s by 2 %" in str(err)
    ok = _rows(10)
    for r in ok[6:]:
        r[0] += 0.00009  # 0.9 %: within the tolerance
    assert len(parse_telemetry(_raw(ok), source="a.csv")) == 10


def test_missing_unknown_and_duplicated_columns():
    rows = _rows()
    err = _bad(_raw([r[:6] for r in rows], ",".join(COLUMNS[:6])))
    assert (err.line, err.column) == (2, "tau_left") and "missing from the header" in str(err)
    err = _bad(_raw([[*r, 1.0] for r in rows], HEADER + ",vbat"))
    assert (err.line, err.column) == (2, "vbat") and "unknown column" in str(err)
    err = _bad(_raw([[*r, 1.0] for r in rows], HEADER + ",tilt"))
    assert err.column == "tilt" and "twice" in str(err)
    mapped = TelemetryColumns(columns={"tilt": ColumnSpec("pitch", "deg")})
    err = _bad(_raw(rows), mapped)
    assert err.column == "pitch" and "column map" in str(err)
    err = _bad(_raw(rows), TelemetryColumns(columns={"tlt": ColumnSpec("tilt", "rad")}))
    assert "unknown channel 'tlt'" in str(err)


def test_unknown_or_unfitting_units():
    rows = _rows()
    err = _bad(_raw(rows), TelemetryColumns(columns={"tilt": ColumnSpec("tilt", "degree")}))
    assert (err.line, err.column) == (2, "tilt") and "unknown unit" in str(err) and "rad or deg" in str(err)
    err = _bad(_raw(rows), TelemetryColumns(columns={"tau_right": ColumnSpec("tau_right", "deg/s")}))
    assert "is not a unit of tau_right" in str(err) and "N m or mN m" in str(err)
    err = _bad(_raw(rows), TelemetryColumns(columns={"phi_left": ColumnSpec("phi_left", "counts")}))
    assert "encoder_cpr" in str(err)
    err = _bad(_raw(rows), TelemetryColumns(columns={"tilt": ColumnSpec("tilt", "counts")}))
    assert "is not a unit of tilt" in str(err)


@pytest.mark.parametrize(
    ("text", "word", "line"),
    [
        ("", "empty log", None),
        ("# only\n# comments\n\n", "empty log", None),
        (HEADER + "\n", "no data rows", 1),
        (HEADER + "\n0,1,2,3,4,5,6\n", "at least two", 2),
        (HEADER + "\n0,1,2,3,4,5,6\n0.01,1,2,3\n", "4 cells, the header has 7", 3),
        (HEADER.replace(",tilt,", ",,") + "\n", "header cell 2 is empty", 1),
    ],
)
def test_empty_or_malformed_logs(text, word, line):
    err = _bad(text)
    assert word in str(err) and err.line == line


def test_bytes_that_are_not_utf8():
    err = _bad(b"t,tilt\n0,1\n\xff\xfe,2\n")
    assert err.line == 3 and "UTF-8" in str(err)


def test_too_short_for_the_horizon_and_the_fall():
    text = _text(_rows(40, 0.01))
    log = parse_telemetry(text, source="short.csv")
    with pytest.raises(TelemetryError) as info:
        check_log(log, horizon=0.5, delay=0.0, fall_deg=60.0)
    assert info.value.line == 42 and info.value.column == "t" and "too short for the horizon" in str(info.value)
    assert check_log(log, horizon=0.4, delay=0.0, fall_deg=60.0) == 40
    with pytest.raises(TelemetryError, match="expected at least 41"):
        check_log(log, horizon=0.4, delay=0.005, fall_deg=60.0)  # the delay's first sample
    rows = _with(_rows(60, 0.01), 50, 1, math.radians(-61.0))
    cols = TelemetryColumns(columns={"tilt": ColumnSpec("pitch", "rad")})
    fell = parse_telemetry(_text(rows, HEADER.replace("tilt,", "pitch,", 1)), source="fell.csv", columns=cols)
    with pytest.raises(TelemetryError) as info:
        check_log(fell, horizon=0.1, delay=0.0, fall_deg=60.0)
    assert (info.value.line, info.value.column) == (53, "pitch") and "the robot fell" in str(info.value)
    assert "fall_deg = 60 deg" in str(info.value)


@pytest.mark.slow
def test_reading_a_log_imports_no_numba():
    code = (
        "import sys\n"
        "from balbot_cli.identify import parse_telemetry\n"
        "parse_telemetry('t,tilt,tilt_rate,phi_right,phi_left,tau_right,tau_left\\n0,0,0,0,0,0,0\\n"
        "0.01,0,0,0,0,0,0\\n', source='a.csv')\n"
        "print('numba' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "False"


class Recorder:
    """A sampled controller that records what it saw and what it commanded, sample by sample."""

    name = "recorder"

    def __init__(self, inner, kick: float) -> None:
        self.inner, self.kick = inner, kick
        self.seen: list[tuple[float, ...]] = []
        self.sent: list[tuple[float, float]] = []

    def initial(self):
        return self.inner.initial()

    def step(self, state, meas, ref_raw):
        new, out = self.inner.step(state, meas, ref_raw)
        e = self.kick * (1.0 if len(self.sent) % 7 < 3 else -1.0)  # a torque that changes between samples
        t1, t2 = out[0] + e, out[1] - 0.5 * e
        self.seen.append(tuple(meas))
        self.sent.append((t1, t2))
        return new, (t1, t2, t1, t2, False)


@pytest.mark.parametrize("delay", [0.0, 0.002, 0.005, 0.013])
def test_the_writer_logs_what_the_firmware_saw_and_commanded(delay):
    from balbot_cli.config import load_config
    from balbot_cli.controller import SampledController
    from balbot_cli.model import PHI1, PHI2, initial_state
    from balbot_cli.pipeline import law_from_config
    from balbot_cli.reference import line_reference
    from balbot_cli.simulation import FirmwareSettings, SensorModel, SimulationSettings, simulate_firmware

    law = law_from_config(load_config(None))
    ts, cpr = 0.005, 512
    sensors = SensorModel(tilt_noise=0.002, gyro_noise=0.003, gyro_bias=0.01, encoder_cpr=cpr, yaw_rate="gyro", seed=4)
    rec = Recorder(SampledController(law, ts), kick=0.2)
    fw = FirmwareSettings(sample_time=ts, delay=delay)
    x0 = initial_state(law.robot, v=0.3, theta_dot=0.4)
    res = simulate_firmware(
        law=law, reference=line_reference((0.0, 0.0), 0.0, 0.3), x0=x0, duration=0.6,
        settings=SimulationSettings(output_dt=ts), firmware=fw, sensors=sensors, controller=rec,
    )  # fmt: skip
    log = telemetry_from_firmware(res, firmware=fw, sensors=sensors, source="sim.csv")
    lag = math.ceil(delay / ts - 1e-9)
    assert len(log) == len(rec.sent) - lag  # the last samples' commands had not acted yet
    n = len(log)
    seen, sent = np.array(rec.seen)[:n], np.array(rec.sent)[:n]
    assert np.allclose(log.t, np.arange(n) * ts, atol=1e-12)
    assert np.array_equal(log.tilt, seen[:, 3]) and np.array_equal(log.tilt_rate, seen[:, 4])
    assert np.array_equal(log.yaw_rate, seen[:, 6])  # gyro yaw rate, as the controller saw it
    assert np.array_equal(log.tau1, sent[:, 0]) and np.array_equal(log.tau2, sent[:, 1])
    q = 2 * math.pi / cpr
    for enc, col in ((log.phi1, PHI1), (log.phi2, PHI2)):
        counts = enc / q
        assert np.allclose(counts, np.round(counts), atol=1e-9)  # whole counts
        rel = res.states[:n, col] - x0[col]  # the grid is the sample grid
        assert np.all((rel - enc >= -1e-12) & (rel - enc < q + 1e-12))  # floor, as a counter


def test_the_writer_needs_every_sample_on_the_grid():
    from balbot_cli.config import load_config
    from balbot_cli.controller import SampledController
    from balbot_cli.model import initial_state
    from balbot_cli.pipeline import law_from_config
    from balbot_cli.reference import line_reference
    from balbot_cli.simulation import FirmwareSettings, SimulationSettings, simulate_firmware

    law = law_from_config(load_config(None))
    fw = FirmwareSettings(sample_time=0.01)
    res = simulate_firmware(
        law=law, reference=line_reference((0.0, 0.0), 0.0, 0.0), x0=initial_state(law.robot), duration=0.2,
        settings=SimulationSettings(output_dt=0.015), firmware=fw, controller=SampledController(law, 0.01),
    )  # fmt: skip
    with pytest.raises(ValueError, match="every sample time"):
        telemetry_from_firmware(res, firmware=fw, sensors=None)

"""``balbot identify``: the command over the library, its outputs, ``[identify.columns]``, ``--write``, bad input.

The logs are the example robot's firmware-faithful run (tests/identify_logs.py: IMU noise,
a gyro bias, a mounting offset, 2048-count encoders, a 2 ms delay, PRBS torques on tilt and
yaw), identified from a config whose ``l``, ``Jy`` and ``Jz`` start 20 % off. What the
command prints and writes is checked against the library's own result for the same logs
(:func:`balbot_cli.pipeline.identify.identify_config`), not against numbers written here.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from balbot_cli.cli import app
from balbot_cli.config import load_config
from balbot_cli.errors import EXIT_NUMERICAL, EXIT_OK, EXIT_USAGE
from balbot_cli.identify import format_telemetry, parse_telemetry
from balbot_cli.present.identify_text import with_sd
from balbot_cli.simulation import SensorModel

ROOT = Path(__file__).resolve().parents[1]
FIRMWARE = (ROOT / "examples" / "firmware.toml").read_text(encoding="utf-8")
NO_FIRMWARE = FIRMWARE[: FIRMWARE.index("\n[firmware]\n") + 1]
KEYS = "l,Jy,Jz,gyro_bias_dps,tilt_offset_deg"
TRUE = {"l": 0.30, "Jy": 0.255, "Jz": 0.075, "gyro_bias_dps": 0.3, "tilt_offset_deg": 0.5}


def start_text(text: str = FIRMWARE) -> str:
    """The firmware example with l, Jy, Jz 20 % off (the comments beside them kept)."""
    for old, new in (("l = 0.30 ", "l = 0.36 "), ("Jy = 0.255 ", "Jy = 0.306 "), ("Jz = 0.075 ", "Jz = 0.06  ")):
        assert old in text
        text = text.replace(old, new)
    return text


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> Path:
    """A folder with est.csv and val.csv (two seeds) and start.toml."""
    from identify_logs import firmware_log

    folder = tmp_path_factory.mktemp("identify")
    robot = load_config(ROOT / "examples" / "firmware.toml").robot
    sensors = SensorModel(
        tilt_noise=math.radians(0.05), gyro_noise=math.radians(0.2), gyro_bias=math.radians(0.3), encoder_cpr=2048,
        seed=5,
    )  # fmt: skip
    for name, seed in (("est", 1), ("val", 2)):
        log = firmware_log(robot, duration=8.0, sample_time=0.01, delay=0.002, sensors=sensors, seed=seed,
                           yaw_amp=0.3, tilt_offset=math.radians(0.5))  # fmt: skip
        (folder / f"{name}.csv").write_text(format_telemetry(log))
    (folder / "start.toml").write_text(start_text())
    return folder


def run(*args: str | Path):
    result = CliRunner().invoke(app, ["identify", *map(str, args)])
    return result


def library(folder: Path, fit: str = KEYS, validate: bool = True):
    from balbot_cli.pipeline.identify import fit_keys, identify_config, read_logs

    cfg = load_config(folder / "start.toml")
    est = read_logs(cfg, [(str(folder / "est.csv"), (folder / "est.csv").read_bytes())])
    val = read_logs(cfg, [(str(folder / "val.csv"), (folder / "val.csv").read_bytes())]) if validate else ()
    return identify_config(cfg, est, fit=fit_keys(cfg, fit), validate=val)


@pytest.fixture(scope="module")
def result(logs):
    return library(logs)


# --------------------------------------------------------------------------- outputs


def test_an_estimate_and_its_interval_show_the_digits_its_sd_resolves():
    """Two digits of the sd, at least four in all: a precise estimate's interval does not
    collapse onto the estimate (``12 .. 12.02`` for 12.0104 +- 0.0035), a loose one keeps four."""
    assert with_sd(12.0104, 0.003525) == "12.0104"
    assert f"{with_sd(12.0035, 0.003525)} .. {with_sd(12.0173, 0.003525)}" == "12.0035 .. 12.0173"
    assert with_sd(0.9004, 1.816e-4) == "0.90040" and with_sd(0.90076, 1.816e-4) == "0.90076"
    assert with_sd(0.08002, 0.01) == "0.08002" and with_sd(2.347e-05, 0.001305) == "2.347e-05"
    assert with_sd(1.5, None) == "1.5"
    assert f"{with_sd(0.89947, 1.863e-4)} .. {with_sd(0.9002, 1.863e-4)}" == "0.89947 .. 0.90020"  # same digits


def test_the_text_shows_every_key_the_fits_and_the_whiteness(logs, result):
    r = run(logs / "est.csv", "--validate", logs / "val.csv", "-c", logs / "start.toml", "--fit", KEYS)
    assert r.exit_code == EXIT_OK, r.output
    out = r.output
    head = next(ln for ln in out.splitlines() if "estimate" in ln)
    assert head.split() == ["key", "unit", "start", "estimate", "sd", "95", "%", "interval", "change"]
    for e in result.estimates:
        row = next(ln for ln in out.splitlines() if ln.split()[:1] == [e.key])
        assert with_sd(e.value, e.sd) in row and f"{e.sd:.4g}" in row, row
        assert f"{with_sd(e.ci95[0], e.sd)} .. {with_sd(e.ci95[1], e.sd)}" in row
        assert abs(e.value - TRUE[e.key]) <= 4 * e.sd + 0.01 * abs(TRUE[e.key]), (e.key, e.value, e.sd)
        change = f"{100 * (e.value - e.start) / e.start:+.3g} %" if e.start else f"{e.value - e.start:+.4g} {e.unit}"
        assert row.endswith(change), (row, change)
    assert "a row's torque acts 2 ms after its t" in out
    for f in result.logs:
        row = next(ln for ln in out.splitlines() if ln.split()[:2] == [f.file, f.role])
        assert [f"{v:.1f}" for v in (*f.fit, f.overall)] == row.split()[-5:]
    white = out[out.index("whiteness") :]
    assert all(str(logs / n) in white for n in ("est.csv", "val.csv")) and "/25 " in white


@pytest.mark.slow
def test_json_is_the_library_document_byte_for_byte_and_out_writes_it_with_the_figures(logs, result, tmp_path):
    args = (logs / "est.csv", "--validate", logs / "val.csv", "-c", logs / "start.toml", "--fit", KEYS, "--json")
    first, second = run(*args), run(*args, "--out", tmp_path / "out")
    assert first.exit_code == EXIT_OK and second.exit_code == EXIT_OK
    assert first.stdout == second.stdout == result.to_json() + "\n"
    doc = json.loads(first.stdout)
    assert doc["format"] == "balbot-identify/1" and list(doc["estimates"]) == KEYS.split(",")
    assert [g["role"] for g in doc["logs"]] == ["estimation", "validation"]
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert names == ["fit-est.png", "fit-val.png", "identify.json", "whiteness-est.png", "whiteness-val.png"]
    assert (tmp_path / "out" / "identify.json").read_text() == first.stdout
    assert all((tmp_path / "out" / n).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for n in names if n.endswith(".png"))
    assert f"wrote {tmp_path / 'out'}/" in second.stderr


@pytest.mark.slow
def test_a_log_in_the_users_names_and_units_reads_as_the_format_does(logs, result, tmp_path):
    """[identify.columns]: degrees, encoder counts, mN m, other names, an ignored column: the same estimates."""
    log = parse_telemetry((logs / "est.csv").read_text(), source="est.csv")
    q = 2 * math.pi / 2048
    rows = ["time,pitch,gyro,enc_r,enc_l,tr,tl,vbat"]
    for k in range(len(log)):
        rows.append(
            f"{float(log.t[k])!r},{math.degrees(log.tilt[k])!r},{math.degrees(log.tilt_rate[k])!r},"
            f"{round(log.phi1[k] / q)},{round(log.phi2[k] / q)},{float(1e3 * log.tau1[k])!r},"
            f"{float(1e3 * log.tau2[k])!r},12.1"
        )
    (tmp_path / "mine.csv").write_text("\n".join(rows) + "\n")
    cfg = tmp_path / "mine.toml"
    cfg.write_text(
        start_text()
        + '\n[identify]\nignore = ["vbat"]\n[identify.columns]\nt = "time"\n'
        + 'tilt = { column = "pitch", unit = "deg" }\ntilt_rate = { column = "gyro", unit = "deg/s" }\n'
        + 'phi_right = { column = "enc_r", unit = "counts" }\nphi_left = { column = "enc_l", unit = "counts" }\n'
        + 'tau_right = { column = "tr", unit = "mN m" }\ntau_left = { column = "tl", unit = "mN m" }\n'
    )
    r = run(tmp_path / "mine.csv", "-c", cfg, "--fit", KEYS, "--json")
    assert r.exit_code == EXIT_OK, r.output
    mine = json.loads(r.stdout)["estimates"]
    own = library(logs, validate=False)
    for e in own.estimates:
        assert mine[e.key]["value"] == pytest.approx(e.value, rel=1e-6, abs=1e-9), e.key
        assert mine[e.key]["sd"] == pytest.approx(e.sd, rel=1e-4), e.key


# --------------------------------------------------------------------------- --write


@pytest.mark.slow
def test_write_stores_the_estimates_and_their_sds_keeping_every_comment(logs, tmp_path):
    from balbot_cli.robust import Normal, draw_samples

    target = tmp_path / "robot.toml"
    target.write_text(start_text())
    r = run(logs / "est.csv", "--fit", KEYS, "--write", target)
    assert r.exit_code == EXIT_OK, r.output
    assert f"wrote l, Jy, Jz, gyro_bias_dps, tilt_offset_deg and their [uncertainty] to {target}" in r.output
    own = library(logs, validate=False)
    cfg = load_config(target)
    for e in own.estimates:
        if e.key in ("gyro_bias_dps", "tilt_offset_deg"):
            shown = math.degrees(getattr(cfg.sensors, {"gyro_bias_dps": "gyro_bias"}.get(e.key, "tilt_offset")))
            assert shown == pytest.approx(e.value, rel=1e-12)
        else:
            assert getattr(cfg.robot, e.key) == e.value
    spread = dict(cfg.uncertainty.parameters)
    for e in own.estimates:
        name = e.key if e.key in ("l", "Jy", "Jz") else f"sensors.{e.key}"
        assert isinstance(spread[name], Normal) and spread[name].fraction == pytest.approx(e.sd / e.value, rel=1e-3)
    # balbot robust draws the robot as measured: the Jy of the samples has the estimate's sd
    draws = draw_samples(cfg.uncertainty, cfg.robot)
    jy = draws[:, cfg.uncertainty.names.index("Jy")]
    est = own.estimate("Jy")
    assert np.mean(jy) == pytest.approx(est.value, abs=4 * est.sd / math.sqrt(jy.size))
    assert np.std(jy) == pytest.approx(est.sd, rel=0.1)
    # every comment survives; a value's own comment is kept beside the note of who wrote it
    text = target.read_text()
    comments = [ln.split("#", 1)[1].strip() for ln in start_text().splitlines() if "#" in ln]
    assert all(c in text for c in comments)
    assert re.search(r"^l = 0\.\d+ +# m, CG height above the axle \(balbot identify: sd [\d.e-]+ m\)$", text, re.M)
    # writing again replaces the note instead of piling them up
    assert run(logs / "est.csv", "--fit", "l,Jy", "--write", target).exit_code == EXIT_OK
    line = next(ln for ln in target.read_text().splitlines() if ln.startswith("l = "))
    assert line.count("balbot identify") == 1


def test_write_leaves_out_what_the_logs_cannot_determine_and_says_so(logs, tmp_path):
    """Jz from a log of the robot balancing on the spot (no turns): not identifiable, not written."""
    from identify_logs import firmware_log

    robot = load_config(ROOT / "examples" / "firmware.toml").robot
    (tmp_path / "still.csv").write_text(format_telemetry(firmware_log(robot, duration=4.0, sample_time=0.01,
                                                                      delay=0.002, seed=3)))  # fmt: skip
    target = tmp_path / "robot.toml"
    before = start_text()
    target.write_text(before)
    r = run(tmp_path / "still.csv", "--fit", "l,Jy,Jz", "--write", target)
    assert r.exit_code == EXIT_OK, r.output
    assert re.search(r"^not written: Jz: not identifiable: the logs do not determine it", r.output, re.M)
    assert "not identifiable" in next(ln for ln in r.output.splitlines() if ln.split()[:1] == ["Jz"])
    cfg = load_config(target)
    assert cfg.robot.Jz == 0.06 and "Jz" not in dict(cfg.uncertainty.parameters)
    assert cfg.robot.l != 0.36


@pytest.mark.slow
def test_write_of_sensor_keys_needs_firmware_and_a_robot_the_estimate_started_from(logs, tmp_path):
    plain = tmp_path / "plain.toml"
    no_fw = start_text(NO_FIRMWARE)
    plain.write_text(no_fw)
    r = run(logs / "est.csv", "-c", logs / "start.toml", "--fit", "l,Jy,gyro_bias_dps", "--write", plain)
    assert r.exit_code == EXIT_OK, r.output
    assert f"not written: gyro_bias_dps: [sensors] needs a [firmware] table, which {plain} has not" in r.output
    assert load_config(plain).sensors is None and "\n[sensors]" not in plain.read_text()
    other = tmp_path / "other.toml"
    other.write_text(FIRMWARE)  # the true robot: not the start the estimates were made from
    r = run(logs / "est.csv", "-c", logs / "start.toml", "--fit", "l", "--write", other)
    assert r.exit_code == EXIT_USAGE and "differ from the config the estimates started from" in r.stderr
    assert other.read_text() == FIRMWARE


# --------------------------------------------------------------------------- bad input


def _edit(text: str, line: int, column: int, cell: str) -> str:
    """``text`` with cell ``column`` of data row ``line`` (1-based, after the header) replaced."""
    lines = text.splitlines()
    data = [i for i, ln in enumerate(lines) if ln and not ln.startswith("#")][1:]
    cells = lines[data[line - 1]].split(",")
    cells[column] = cell
    lines[data[line - 1]] = ",".join(cells)
    return "\n".join(lines) + "\n"


def _renamed(text: str, old: str, new: str) -> str:
    """``text`` with header column ``old`` called ``new``."""
    lines = text.splitlines()
    h = _header_line(text) - 1
    lines[h] = ",".join(new if c == old else c for c in lines[h].split(","))
    return "\n".join(lines) + "\n"


def _with_column(text: str, name: str, cell: str) -> str:
    """``text`` with one more column ``name`` (``cell`` in every row)."""
    lines = text.splitlines()
    h = _header_line(text) - 1
    lines[h] += f",{name}"
    lines[h + 1 :] = [ln + f",{cell}" if ln and not ln.startswith("#") else ln for ln in lines[h + 1 :]]
    return "\n".join(lines) + "\n"


def _header_line(text: str) -> int:
    return next(i for i, ln in enumerate(text.splitlines(), start=1) if ln and not ln.startswith("#"))


def _bad_logs(text: str) -> dict[str, tuple[str, str]]:
    """name -> (log text, what the one line must say, as a regex)."""
    h = _header_line(text)
    at = h + 5  # the file line of data row 5
    return {
        "nan": (_edit(text, 5, 1, "nan"), rf"line {at}, column 'tilt': 'nan' is not a finite number"),
        "inf": (_edit(text, 5, 2, "inf"), rf"line {at}, column 'tilt_rate': 'inf' is not a finite number"),
        "word": (_edit(text, 5, 5, "1.2Nm"), rf"line {at}, column 'tau_right': '1.2Nm' is not a number"),
        "t backwards": (_edit(text, 5, 0, "0.02"), rf"line {at}, column 't': t = 0.02 s is not after"),
        "irregular": (_edit(text, 5, 0, "0.0415"), rf"line {at}, column 't': sample interval .* \(expected uniform"),
        "missing column": (
            _renamed(text, "tau_left", "torque_l"),
            rf"line {h}, column 'tau_left': missing from the header",
        ),
        "unknown column": (_with_column(text, "vbat", "12.1"), rf"line {h}, column 'vbat': unknown column"),
        "empty": ("# balbot-telemetry/1\n", r"empty log: no header row"),
        "header only": (text[: text.index("\n", text.index("t,tilt")) + 1], r"no data rows after the header"),
        "fallen": (_edit(text, 5, 1, "1.2"), rf"line {at}, column 'tilt': \|tilt\| = 68.75 deg reaches fall_deg"),
    }


@pytest.mark.parametrize(
    "case",
    ["nan", "inf", "word", "t backwards", "irregular", "missing column", "unknown column", "empty", "header only",
     "fallen"],
)  # fmt: skip
def test_a_bad_log_is_one_line_naming_file_line_and_column_and_nothing_is_written(logs, tmp_path, case):
    text = (logs / "est.csv").read_text()
    bad, want = _bad_logs(text)[case]
    path = tmp_path / "bad.csv"
    path.write_text(bad)
    target = tmp_path / "w.toml"
    target.write_text(start_text())
    for args in ((path,), (logs / "est.csv", "--validate", path)):
        r = run(*args, "--fit", "l,Jy", "--out", tmp_path / "out", "--write", target)
        assert r.exit_code == EXIT_USAGE, (case, r.output)
        (line,) = r.stderr.splitlines()
        assert line.startswith(f"balbot: error: {path}") and re.search(want, line), line
        assert not (tmp_path / "out").exists() and target.read_text() == start_text()


@pytest.mark.parametrize(
    ("args", "want"),
    [
        (("--fit", "l,Jyy"), r"--fit 'l,Jyy': unknown key 'Jyy'; did you mean 'Jy'\?"),
        (("--fit", "l,tau_max"), r"tau_max cannot be fitted: it is not in the equations of motion"),
        (("--fit", "tilt_noise_deg"), r"\[sensors\] tilt_noise_deg cannot be fitted"),
        (("--fit", "l,,Jy"), r"--fit 'l,,Jy': an empty item"),
        ((), r"--fit KEYS is required"),
        (("--fit", "l", "--horizon", "-1"), r"--horizon -1.0: expected a positive number of seconds"),
        (
            ("--fit", "l", "--horizon", "100"),
            r"est.csv, line \d+, column 't': 800 samples .* too short for the horizon",
        ),
    ],
)
def test_bad_options_are_one_line_and_exit_2(logs, args, want):
    r = run(logs / "est.csv", "-c", logs / "start.toml", *args)
    assert r.exit_code == EXIT_USAGE, r.output
    (line,) = r.stderr.splitlines()
    assert re.search(want, line), line


def test_a_folder_or_a_missing_file_is_one_line(logs, tmp_path):
    for path, want in ((tmp_path, "is a folder, expected a balbot-telemetry/1 log"), (tmp_path / "no.csv", "no such")):
        r = run(path, "-c", logs / "start.toml", "--fit", "l")
        assert r.exit_code == EXIT_USAGE and r.stderr.splitlines() == [f"balbot: error: LOG {path}: {want}" + (
            " file" if want == "no such" else " (CSV)")]  # fmt: skip


def test_a_config_whose_column_map_is_wrong_is_one_line(logs, tmp_path):
    cfg = tmp_path / "c.toml"
    for table, want in (
        ('tilt = { column = "pitch", unit = "degree" }', r"identify.columns.tilt.unit = 'degree': expected rad or deg"),
        ('pitch = "p"', r"identify.columns.pitch = 'p': unknown channel"),
        ('phi_right = { column = "e", unit = "counts" }', r"needs \[identify\] encoder_cpr"),
    ):
        cfg.write_text(start_text(NO_FIRMWARE) + f"\n[identify.columns]\n{table}\n")
        r = run(logs / "est.csv", "-c", cfg, "--fit", "l")
        assert r.exit_code == EXIT_USAGE, r.output
        assert re.search(want, r.stderr.splitlines()[0]), r.stderr


def test_an_estimator_that_does_not_converge_is_exit_3(logs, tmp_path, monkeypatch):
    """The estimator's Levenberg-Marquardt held to two steps: it stops unconverged, the command says so."""
    import functools

    from balbot_cli.identify import estimator, identification

    monkeypatch.setattr(identification, "fit_problem", functools.partial(estimator.fit_problem, max_iter=2))
    r = run(logs / "est.csv", "-c", logs / "start.toml", "--fit", "l,Jy", "--out", tmp_path / "out")
    assert r.exit_code == EXIT_NUMERICAL, r.output
    (line,) = r.stderr.splitlines()
    assert line.startswith("balbot: error: the estimator did not converge in 2 iterations")
    assert "shorten the horizon (--horizon" in line  # the cure for a fast (short) robot's log
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------- simulate --telemetry


def _short(text: str, seconds: float = 2.0) -> str:
    return text.replace("duration = 20.0", f"duration = {seconds!r}")


def test_simulate_writes_the_firmware_run_as_a_telemetry_log(tmp_path):
    from balbot_cli.pipeline.identify import telemetry_run

    cfg_path = tmp_path / "fw.toml"
    cfg_path.write_text(_short(FIRMWARE) + "\n[firmware.excitation]\namplitude = 1.0\nperiod = 0.05\nseed = 2\n")
    r = CliRunner().invoke(app, ["simulate", "line", "-c", str(cfg_path), "--telemetry", str(tmp_path / "t.csv")])
    assert r.exit_code == EXIT_OK, r.output
    text = (tmp_path / "t.csv").read_text()
    assert text.startswith("# balbot-telemetry/1\n# balbot simulate line --telemetry: scenario line of")
    assert "a row's torque acts from t + delay = t + 0.002 s" in text and "PRBS amplitude 1.0 N m" in text
    log = parse_telemetry(text, source="t.csv")
    _, want = telemetry_run(load_config(cfg_path), "line")
    assert len(log) == len(want) == 200 and log.sample_time == pytest.approx(0.01)
    for name in ("t", "tilt", "tilt_rate", "phi1", "phi2", "tau1", "tau2"):
        np.testing.assert_allclose(getattr(log, name), getattr(want, name), rtol=1e-11, atol=1e-12)
    assert f"wrote {tmp_path / 't.csv'} (200 samples)" in r.stderr


@pytest.mark.parametrize(
    ("text", "args", "want"),
    [
        (_short(NO_FIRMWARE), (), r"--telemetry: needs a \[firmware\] table in .*c.toml"),
        (_short(FIRMWARE), ("--ideal",), r"--telemetry writes the firmware's samples: not with --ideal"),
        (_short(FIRMWARE).replace("dropout_rate = 0.0", "dropout_rate = 0.01"), (), r"dropout_rate = 0.01 .* \(NaN\)"),
    ],
)
def test_simulate_telemetry_refuses_what_a_log_cannot_hold(tmp_path, text, args, want):
    (tmp_path / "c.toml").write_text(text)
    out = tmp_path / "t.csv"
    r = CliRunner().invoke(app, ["simulate", "line", "-c", str(tmp_path / "c.toml"), "--telemetry", str(out), *args])
    assert r.exit_code == EXIT_USAGE, r.output
    (line,) = r.stderr.splitlines()
    assert re.search(want, line), line
    assert not out.exists()


def _robot_config(robot, *, ts: float, seed: int, start: dict[str, float] | None = None) -> str:
    """A config of ``robot`` (keys in ``start`` replaced) with its own tilt poles, [firmware] at ``ts`` with a
    delay, the example's IMU and encoders with a gyro bias and a mounting offset, and a PRBS excitation."""
    from identify_logs import divergence_rate

    lam = divergence_rate(robot)
    keys = {k: getattr(robot, k) for k in ("m0", "mw", "Jx", "Jy", "Jz", "l", "r", "b", "g")} | (start or {})
    poles = ", ".join(repr(-f * lam) for f in (1.2, 1.6, 2.0))
    return (
        "[robot]\n" + "".join(f"{k} = {v!r}\n" for k, v in keys.items())
        + f"[controller.inner]\npoles = [{poles}]\n[controller.yaw]\nk = 8.0\n"
        + "[controller.outer]\na1 = 0.5\na2 = 1.0\na3 = 2.0\nd0 = 1.0\n"
        + f"[simulation]\noutput_dt = {ts!r}\n"
        + f"[firmware]\nsample_time = {ts!r}\ndelay = {0.3 * ts!r}\n"
        + f"[firmware.excitation]\namplitude = {0.1 * robot.m0 * robot.l * robot.g!r}\nperiod = {5 * ts!r}\n"
        + f"seed = {seed}\n"
        + "[sensors]\ntilt_noise_deg = 0.1\ngyro_noise_dps = 0.2\nencoder_cpr = 2048\n"
        + ("gyro_bias_dps = 0.3\ntilt_offset_deg = 0.4\n" if start is None else "")
        + f"seed = {seed}\n"
        + '[scenarios.hold]\nreference = "line"\nspeed = 0.05\ninitial = { x = 0.0, y = 0.0 }\nduration = 10.0\n'
    )  # fmt: skip


@pytest.mark.slow
def test_round_trip_through_the_commands_on_random_robots(random_robot, tmp_path):
    """simulate --telemetry (noise, 2048-count encoders, a delay, a gyro bias, a mounting offset, the firmware's
    own PRBS excitation) -> identify from a start 25 % off: l within 1 %, Jy within 2 %."""
    from dataclasses import replace

    from identify_logs import divergence_rate

    rng = np.random.default_rng(21)
    done = 0
    while done < 3:
        robot = replace(random_robot(rng), g=9.81)
        if robot.Jy < 0.05 * robot.m0 * robot.l**2:
            continue  # Jy a few % of Jy + m0 l^2: only the sum is measurable to 2 %
        ts = float(f"{min(0.01, 0.04 / divergence_rate(robot)):.1g}")
        (tmp_path / "true.toml").write_text(_robot_config(robot, ts=ts, seed=done + 1))
        jx, jz = robot.Jx, robot.Jz
        jy = next(f * robot.Jy for f in (0.75, 1.25) if max(jx, jz, f * robot.Jy) <= (jx + jz + f * robot.Jy) / 2)
        start = {"l": 1.25 * robot.l, "Jy": jy}  # a start the triangle inequality of inertias allows
        (tmp_path / "start.toml").write_text(_robot_config(robot, ts=ts, seed=done + 1, start=start))
        log = tmp_path / f"robot{done}.csv"
        r = CliRunner().invoke(app, ["simulate", "hold", "-c", str(tmp_path / "true.toml"), "--telemetry", str(log)])
        assert r.exit_code == EXIT_OK, (robot, r.output)
        r = run(log, "-c", tmp_path / "start.toml", "--fit", "l,Jy,gyro_bias_dps,tilt_offset_deg", "--json")
        assert r.exit_code == EXIT_OK, (robot, r.output)
        est = json.loads(r.stdout)["estimates"]
        for key, tol in (("l", 0.01), ("Jy", 0.02)):
            e, true = est[key], getattr(robot, key)
            assert abs(e["value"] / true - 1) < tol, (key, e, true, robot)
            assert abs(e["value"] - true) < 4.5 * e["sd"], (key, e, true, robot)
        assert abs(est["gyro_bias_dps"]["value"] - 0.3) < 4.5 * est["gyro_bias_dps"]["sd"] + 0.01
        assert abs(est["tilt_offset_deg"]["value"] - 0.4) < 4.5 * est["tilt_offset_deg"]["sd"] + 0.01
        done += 1


@pytest.mark.slow
def test_the_figures_keep_their_text_inside_and_clear_of_the_other_axes(result):
    """Fixed margins (present/layout.py): every title, label and tick label inside the figure, a title
    above its axes, nothing of one axes over another's frame (the tick labels of stacked axes included)."""
    from balbot_cli.present.plots_identify import prediction_figure, whiteness_figure

    def box(t, r):
        return t.get_window_extent(r)

    for fit in result.logs:
        for fig in (prediction_figure(fit), whiteness_figure(fit)):
            fig.draw_without_rendering()
            r = fig._get_renderer()
            page = fig.bbox
            for ax in fig.axes:
                texts = [ax.title, ax.xaxis.label, ax.yaxis.label]
                texts += [t.label1 for axis in (ax.xaxis, ax.yaxis) for t in axis._update_ticks()]
                texts = [t for t in texts if t.get_visible() and t.get_text()]
                for t in texts:
                    bb = box(t, r)
                    assert page.x0 - 0.5 <= bb.x0 and bb.x1 <= page.x1 + 0.5, t.get_text()
                    assert page.y0 - 0.5 <= bb.y0 and bb.y1 <= page.y1 + 0.5, t.get_text()
                assert ax.title.get_text() == "" or box(ax.title, r).y0 >= ax.get_window_extent(r).y1 - 0.5
                for other in fig.axes:
                    if other is ax:
                        continue
                    frame = other.get_window_extent(r)
                    for t in texts:
                        bb = box(t, r)
                        over = bb.x0 < frame.x1 - 0.5 and frame.x0 < bb.x1 - 0.5
                        over &= bb.y0 < frame.y1 - 0.5 and frame.y0 < bb.y1 - 0.5
                        assert not over, f"{t.get_text()!r} of one axes over another"


def test_a_figure_title_names_the_log_without_its_folders_and_elides_a_long_name():
    from balbot_cli.present.plots_identify import _title_name

    assert _title_name("/a/very/long/folder/run.csv") == "run.csv"
    assert _title_name("C:\\logs\\run.csv") == "run.csv"
    long = "x" * 20 + "-middle-" + "y" * 20 + ".csv"
    short = _title_name(long)
    assert len(short) == 32 and short.startswith("xxxx") and short.endswith("y.csv") and "\u2026" in short

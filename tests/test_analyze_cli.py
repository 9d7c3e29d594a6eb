"""``balbot analyze``: table, JSON, figures written atomically, one clear line per bad input."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from independent import example_outer_rate, example_tilt_margins, example_toml, yaw_margins
from typer.testing import CliRunner

from balbot_cli.cli import app
from balbot_cli.numfmt import fmt_num, fmt_quantity

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "robot.toml"
runner = CliRunner()
PNGS = (
    "root_locus_tilt.png",
    "root_locus_yaw.png",
    "bode_tilt.png",
    "bode_yaw.png",
    "nyquist_tilt.png",
    "nyquist_yaw.png",
)


def _run(*args: str):
    return runner.invoke(app, ["analyze", *args])


def _one_line_error(res, *needles: str) -> None:
    assert res.exit_code == 2, (res.exit_code, res.stdout, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("balbot: error: "), res.stderr
    for n in needles:
        assert n in lines[0]
    assert res.stdout == ""


@pytest.fixture(scope="module")
def json_default():
    res = _run("--json", "--sample-time", "0.01")
    assert res.exit_code == 0, res.stderr
    return json.loads(res.stdout)


@pytest.fixture(scope="module")
def json_continuous():
    """``balbot analyze --json`` of the default config (no sample time), run once."""
    res = _run("--json")
    assert res.exit_code == 0, res.stderr
    return json.loads(res.stdout)


@pytest.mark.slow
def test_text_table():
    res = _run()
    assert res.exit_code == 0, res.stderr
    out = res.stdout
    assert "v0 = 0 m/s" in out and "do not depend on v0" in out
    tilt = example_tilt_margins()  # python-control on eq. (31), independent of balbot's analysis
    yaw_pm, yaw_dm = yaw_margins(example_toml()["controller"]["yaw"]["k"])  # closed form of k / s
    # shown through the one number formatter (4 significant digits)
    assert fmt_quantity(tilt.gain_margin_lower_db, "dB") in out  # lower gain margin of the tilt loop
    assert fmt_quantity(tilt.phase_margin_deg, "deg") in out and fmt_quantity(yaw_pm, "deg") in out
    assert fmt_quantity(1e3 * yaw_dm, "ms") in out  # yaw delay margin pi / (2 k)
    row = next(line for line in out.splitlines() if line.startswith("gain margin, upper"))
    assert row.split()[3:7] == ["\u221e", "dB", "\u221e", "dB"]  # a missing margin is shown as infinite
    lower = next(line for line in out.splitlines() if line.startswith("gain margin, lower"))
    assert lower.split()[5:7] == ["-\u221e", "dB"]  # the yaw loop's gain may fall to zero, as in the report
    assert "marginal to first order" in out and "along-track" in out
    assert "tilt sampled" not in out  # no sample time: no sampled columns


@pytest.mark.slow
def test_json_keys_and_nulls(json_default):
    d = json_default
    for key in ("tilt_loop", "yaw_loop", "cascade"):
        for m in (
            "gain_margin_db",
            "gain_margin_lower_db",
            "phase_margin_deg",
            "delay_margin_s",
            "disk_margin",
            "poles",
        ):
            assert m in d[key], (key, m)
        assert all(len(p) == 2 for p in d[key]["poles"])
    t, y = d["tilt_loop"], d["yaw_loop"]
    # infinite ("inf") is not "does not exist" (null): the gain may grow without limit, so there
    # is no phase crossover; the yaw loop's gain may fall to zero (factor 0, -inf dB)
    assert t["gain_margin_db"] == "inf" and t["gain_margin"] == "inf" and t["phase_crossover_rad_s"] is None
    assert y["gain_margin_db"] == "inf" and y["gain_margin_lower_db"] == "-inf" and y["gain_margin_lower"] == 0.0
    assert y["phase_crossover_lower_rad_s"] is None
    assert t["peak_sensitivity_rad_s"] == "inf" or isinstance(t["peak_sensitivity_rad_s"], float)
    tilt = example_tilt_margins()
    yaw_pm, yaw_dm = yaw_margins(example_toml()["controller"]["yaw"]["k"])
    # both find the boundary gain to ~1e-9 relative; 1e-6 dB leaves room for round-off
    assert t["gain_margin_lower_db"] == pytest.approx(tilt.gain_margin_lower_db, abs=1e-6)
    assert t["phase_margin_deg"] == pytest.approx(tilt.phase_margin_deg, abs=1e-6)  # crossover solved to 1e-6
    assert y["delay_margin_s"] == pytest.approx(yaw_dm, rel=1e-9)
    assert y["phase_margin_deg"] == pytest.approx(yaw_pm, abs=1e-9)
    assert t["gain_crossover_rad_s"] > 0 and t["phase_crossover_lower_rad_s"] > 0
    s = t["sampled"]
    assert s["sample_time_s"] == 0.01 and s["poles_domain"] == "z"
    sampled = example_tilt_margins(0.01)  # python-control's ZOH c2d of the same loop
    assert sampled.gain_margin_db is not None and tilt.gain_margin_db is None  # 100 Hz costs the upper GM
    assert s["gain_margin_db"] == pytest.approx(sampled.gain_margin_db, abs=1e-6)  # boundary gains to ~1e-9 rel.
    assert s["gain_margin_lower_db"] == pytest.approx(sampled.gain_margin_lower_db, abs=1e-6)
    assert s["phase_margin_deg"] == pytest.approx(sampled.phase_margin_deg, abs=1e-6)
    assert s["phase_margin_deg"] < t["phase_margin_deg"]
    assert all(math.hypot(*p) < 1 for p in s["poles"])
    c = d["cascade"]
    assert c["available"] and len(c["poles"]) == 7 and len(c["marginal_poles"]) == 1
    # slowest inner pole (the placed poles and the yaw pole -k) over the outer loop's closed-form rate
    ctl = example_toml()["controller"]
    inner_rate = min(min(-p for p in ctl["inner"]["poles"]), ctl["yaw"]["k"])
    assert c["time_scale_separation"] == pytest.approx(inner_rate / example_outer_rate(), rel=1e-6)
    assert set(c["loops"]) == {"u1", "u2"}


@pytest.mark.slow
def test_json_matches_config_defaults_and_delay():
    res = _run("--json", "--sample-time", "0.01", "--delay", "0.015")
    assert res.exit_code == 0, res.stderr
    d = json.loads(res.stdout)
    s = d["tilt_loop"]["sampled"]
    assert s["delay_s"] == 0.015 and len(s["poles"]) == 3 + 2  # two delay states (1.5 samples)
    assert s["phase_margin_deg"] < 45


@pytest.mark.parametrize(
    ("args", "needles"),
    [
        (["--sample-time", "0"], ["--sample-time", "positive"]),
        (["--sample-time", "-0.01"], ["--sample-time"]),
        (["--sample-time", "nan"], ["--sample-time"]),
        (["--sample-time", "0.01", "--delay", "-1"], ["--delay"]),
        (["--delay", "0.01"], ["--sample-time"]),
        (["--config", "/nonexistent/balbot.toml"], ["no such file"]),
    ],
)
def test_user_errors(args, needles):
    _one_line_error(_run(*args), *needles)


@pytest.mark.slow
def test_long_sample_time_is_one_line_error():
    """--sample-time 100 overflowed the ZOH and ended in a LinAlgError traceback."""
    _one_line_error(_run("--sample-time", "100"), "sample time 100 s", "too long", "tilt")
    _one_line_error(_run("--sample-time", "100", "--json"), "sample time 100 s")


@pytest.mark.slow
def test_fast_sample_times_give_the_continuous_figures(json_continuous):
    """1e-4: delay margin 34.49 ms before (false crossover); 1e-5: no lower GM and 2 encirclements;
    1e-6: PM 0.14 deg, disk 0.017, -16 encirclements. Now they tend to the continuous loop.

    The figures at the analysis layer (the sampled tilt loop alone, as ``analyze --json``
    serialises it); the command once, for the text."""
    from balbot_cli import analysis as an
    from balbot_cli.config import load_config
    from balbot_cli.pipeline import law_from_config

    law = law_from_config(load_config(None))
    tilt = an.tilt_loop(law.robot, law.gains)
    cont = json_continuous["tilt_loop"]
    for ts in (1e-4, 1e-5, 1e-6):
        s = an.margins_dict(an.margins(an.sampled_loop(tilt, ts)))
        assert s["stable"] and s["encirclements"] == s["open_loop_unstable_poles"] == 1
        assert s["delay_margin_s"] == pytest.approx(cont["delay_margin_s"] - ts / 2, abs=1e-7)
        assert s["phase_margin_deg"] == pytest.approx(cont["phase_margin_deg"], abs=1e3 * ts)
        assert s["gain_margin_lower_db"] == pytest.approx(cont["gain_margin_lower_db"], abs=1e2 * ts)
        assert s["disk_margin"] == pytest.approx(cont["disk_margin"], rel=1e2 * ts)
        assert s["gain_crossovers_rad_s"] == [pytest.approx(cont["gain_crossover_rad_s"], rel=1e-4)]
    res = _run("--sample-time", "1e-6")
    # at 1e-6 s the sampled PM is within ~1e-4 deg of the continuous one (python-control)
    assert "UNSTABLE" not in res.stdout and f"{example_tilt_margins().phase_margin_deg:.2f} deg" in res.stdout


def _yaw_config(tmp_path, k: str) -> str:
    text = EXAMPLE.read_text(encoding="utf-8")
    line = "k = 8.0             # 1/s, yaw-rate gain of eq. (29); the yaw error pole is -k"
    assert line in text
    cfg = tmp_path / f"yaw_{k}.toml"
    cfg.write_text(text.replace(line, f"k = {k}"))
    return str(cfg)


@pytest.mark.slow
def test_extreme_yaw_gains(tmp_path):
    """The ends of the physical range of controller.yaw.k (1e-6 .. 1e4 1/s)."""
    big = _run("--config", _yaw_config(tmp_path, "1e4"))
    assert big.exit_code == 0, big.stderr
    assert "1 marginal (zero to first order) mode(s)" in big.stdout
    assert "n/a (an unstable mode)" not in big.stdout
    # the yaw pole -1e4 no longer limits: slowest inner pole -4 over the closed-form outer rate
    sep = f"fastest outer rate {fmt_num(example_outer_rate())} 1/s (ideal inner loop) = "
    assert sep + f"{fmt_num(4.0 / example_outer_rate(), digits=3)}x\n" in big.stdout
    tiny = _run("--config", _yaw_config(tmp_path, "1e-6"), "--json")
    assert tiny.exit_code == 0, tiny.stderr
    d = json.loads(tiny.stdout)
    y = d["yaw_loop"]
    assert y["stable"] and y["phase_margin_deg"] == pytest.approx(90.0)
    assert y["gain_crossover_rad_s"] == pytest.approx(1e-6)
    u1 = d["cascade"]["loops"]["u1"]
    assert u1["stable"] and min(u1["gain_crossovers_rad_s"]) > 1e-3  # no 7.8e-19 rad/s crossover
    assert u1["phase_margin_deg"] > 45


def test_out_errors(tmp_path):
    f = tmp_path / "file.txt"
    f.write_text("x")
    _one_line_error(_run("--out", str(f)), "not a folder")
    _one_line_error(_run("--out", str(f / "sub")), "is not a folder")


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write anywhere")
def test_out_unwritable(tmp_path):  # pragma: no cover - CI runs as root
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o500)
    _one_line_error(_run("--out", str(d / "figs")), "cannot write")


@pytest.mark.slow
def test_out_writes_all_figures_deterministically_and_keeps_other_files(tmp_path):
    """Two runs: into a new folder, and into an existing one holding an old ``analysis.json``
    and a file of the user's; the same bytes both times."""
    a, b = tmp_path / "a", tmp_path / "b"
    b.mkdir()
    (b / "keep.txt").write_text("mine")
    (b / "analysis.json").write_text("old")
    for d in (a, b):
        res = _run("--out", str(d), "--sample-time", "0.01")
        assert res.exit_code == 0, res.stderr
    for name in PNGS:
        data = (a / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
        assert data == (b / name).read_bytes(), name
    d = json.loads((a / "analysis.json").read_text())
    assert d["tilt_loop"]["sampled"] is not None
    assert (b / "analysis.json").read_bytes() == (a / "analysis.json").read_bytes()  # the old one replaced
    assert (b / "keep.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "b"]  # no temporary folders left
    assert sorted(p.name for p in a.iterdir()) == sorted([*PNGS, "analysis.json"])  # none inside either
    assert sorted(p.name for p in b.iterdir()) == sorted([*PNGS, "analysis.json", "keep.txt"])
    assert all((b / n).stat().st_mode & 0o777 == 0o644 for n in PNGS)


@pytest.mark.slow
def test_out_failure_while_drawing_is_one_line_and_leaves_nothing(tmp_path, monkeypatch):
    """End to end; the writer's own rules are tested in test_output.py."""
    from balbot_cli.present import plots_analysis

    calls = []
    real = plots_analysis.figure_png

    def boom(fig):
        calls.append(fig)
        if len(calls) == 2:
            raise RuntimeError("renderer on fire")
        return real(fig)

    monkeypatch.setattr(plots_analysis, "figure_png", boom)
    target = tmp_path / "x" / "figs"
    _one_line_error(_run("--out", str(target)), "--out", "cannot write", "renderer on fire")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_config_file_and_sample_time_from_config(tmp_path, json_continuous):
    text = EXAMPLE.read_text(encoding="utf-8").replace(
        "v0 = 0.0             # m/s, operating point of the linearisation",
        "v0 = 2.0\nsample_time = 0.005\ndelay = 0.005",
    )
    assert "sample_time = 0.005" in text
    cfg = tmp_path / "balbot.toml"
    cfg.write_text(text)
    res = _run("--config", str(cfg), "--json")
    assert res.exit_code == 0, res.stderr
    d = json.loads(res.stdout)
    assert d["v0_m_s"] == 2.0 and d["sample_time_s"] == 0.005 and d["delay_s"] == 0.005
    assert d["cascade"]["speed_m_s"] == 2.0
    # eq. (31) does not depend on v0: the continuous tilt loop is unchanged
    ref = json_continuous
    assert d["tilt_loop"]["phase_margin_deg"] == pytest.approx(ref["tilt_loop"]["phase_margin_deg"], rel=1e-12)
    np.testing.assert_allclose(d["tilt_loop"]["poles"], ref["tilt_loop"]["poles"])


@pytest.mark.slow
def test_help_stays_light():
    code = (
        "import sys; from balbot_cli.cli import app; "
        "print(any(m in sys.modules for m in ('control', 'matplotlib', 'scipy')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
    res = runner.invoke(app, ["analyze", "--help"])
    assert res.exit_code == 0 and "--sample-time" in res.stdout and "--out" in res.stdout


def test_json_tells_infinite_from_missing(tmp_path):
    """An unstable loop has no margins (null); a stable loop's unbounded ones are "inf"; a peak
    reached as w -> infinity says so ("inf"); float() reads them all back."""
    base = EXAMPLE.read_text(encoding="utf-8")
    text = base.replace("poles = [-4.0, -6.0, -8.0]", "k10 = -5.0\nk11 = -1.0\nk20 = -1.0")  # too weak
    assert text != base
    path = tmp_path / "u.toml"
    path.write_text(text)
    res = _run("--config", str(path), "--json")
    assert res.exit_code == 0, res.stderr
    d = json.loads(res.stdout)
    t, y = d["tilt_loop"], d["yaw_loop"]
    assert t["stable"] is False
    assert all(t[k] is None for k in ("gain_margin_db", "gain_margin_lower_db", "phase_margin_deg", "delay_margin_s"))
    assert y["stable"] and float(y["gain_margin_db"]) == math.inf and float(y["gain_margin_lower_db"]) == -math.inf
    assert y["peak_sensitivity_rad_s"] == "inf"  # |S| of k/s rises towards 1 as w -> infinity

"""`balbot export c`: the sampled controller as C99, compiled and compared with the Python one.

The C is compiled (``cc -std=c99 -Wall -Wextra -Werror -pedantic -O2 -ffp-contract=off``; the
strict flags on every compiler are :mod:`test_export_matrix`'s), loaded with ctypes and compared with :func:`balbot_cli.controller.sampled_step` on 10,000 random
measurements, references and controller states (saturation and both signs of d_v
included): 1e-12 relative in double, 1e-5 in float (relative to max(|value|, 1)).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from balbot_cli import __version__
from balbot_cli.cli import app
from balbot_cli.config import load_config, loads_config
from balbot_cli.controller import SWITCH_HYSTERESIS, SampledController
from balbot_cli.export import C_FILES, CompiledController, render_c
from balbot_cli.pipeline import law_from_config, make_reference, simulate_scenario

ROOT = Path(__file__).resolve().parents[1]
FIRMWARE_TOML = ROOT / "examples" / "firmware.toml"
FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]
FLOAT_FLAGS = ["-Wdouble-promotion", "-Wfloat-conversion"]
runner = CliRunner()
CC = shutil.which("cc") or shutil.which("gcc")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler on this machine")


def _config(tau_max: float | None = 1.0, figure8: bool = True):
    """examples/firmware.toml with a torque limit (saturation) and a figure-8 scenario."""
    text = FIRMWARE_TOML.read_text()
    if tau_max is not None:
        text = text.replace("# tau_max = 6.0 ", f"tau_max = {tau_max} #")
    if figure8:
        text = text.replace(
            "[requirements]\n",
            '[scenarios.eight-shape]\nreference = "figure8"\ncenter = [0.5, -0.25]\nsize = 1.5\nperiod = 12.0\n'
            "initial = { x = 0.0, y = 0.0 }\nduration = 10.0\n\n[requirements]\n",
            1,
        )
    return loads_config(text, "test.toml", FIRMWARE_TOML.parent)


def full_state(sgn: float, v_f: float, thd_f: float, rng: np.random.Generator, max_hold: int = 3) -> tuple:
    """A controller state (``STATE_FIELDS``) with the given sign and filter values, random held
    values, ages (0 .. max_hold + 1), step count and excitation LFSR."""
    held = tuple(float(v) for v in rng.normal(0, 1, 7))
    ages = tuple(float(a) for a in rng.integers(0, max_hold + 2, 7))
    lfsr, prbs = float(rng.integers(1, 2**32)), float(rng.integers(0, 4))
    return (sgn, v_f, thd_f, float(rng.integers(0, 1000)), *held, *ages, lfsr, prbs)


def _random_cases(rng: np.random.Generator, n: int):
    """(state, measurement, reference) triples: poses about the reference, both signs of d_v."""
    for i in range(n):
        sgn = float(rng.choice([0.0, 1.0, -1.0]))
        state = full_state(sgn, float(rng.normal(0, 1)), float(rng.normal(0, 1)), rng)
        rx, ry = rng.uniform(-5, 5, 2)
        dist = [rng.uniform(0, 3), rng.uniform(0, 1e-3), 10 ** rng.uniform(-9, -7)][i % 3]  # incl. near d = 0
        ang = rng.uniform(-math.pi, math.pi)
        theta = float(rng.uniform(-math.pi, math.pi) + 2 * math.pi * rng.integers(-3, 4))
        meas = (
            float(rx + dist * math.cos(ang)),
            float(ry + dist * math.sin(ang)),
            theta,
            float(rng.normal(0, 0.3)),
            float(rng.normal(0, 2)),
            float(rng.normal(0, 1.5)),
            float(rng.normal(0, 2)),
        )
        speed = float(rng.uniform(0, 2))
        th_r = float(rng.uniform(-math.pi, math.pi))
        ref = (
            float(rx),
            float(ry),
            speed * math.cos(th_r),
            speed * math.sin(th_r),
            speed,
            th_r,
            float(rng.normal(0, 1)),
            float(rng.normal(0, 1)),
            float(rng.normal(0, 1)),
            float(rng.normal(0, 1)),
        )
        yield state, meas, ref


def _compare(c: CompiledController, precision: str, cfg, rtol: float) -> dict[str, int]:
    law = law_from_config(cfg)
    py = SampledController(law, cfg.firmware.sample_time, cfg.firmware.velocity_cutoff_hz)
    seen = {"saturated": 0, "switch_to_minus": 0, "switch_to_plus": 0, "d_v_negative": 0, "d_v_positive": 0}
    worst = 0.0
    for state, meas, ref in _random_cases(np.random.default_rng(2024), 10_000):
        if precision == "float":  # the float controller sees the inputs rounded to float
            state, meas, ref = (tuple(float(np.float32(v)) for v in x) for x in (state, meas, ref))
        new, out = py.step(state, meas, ref)
        s, o = c.step(state, meas, ref)
        got = (o.tau1, o.tau2, o.tau1_requested, o.tau2_requested, s[1], s[2])
        want = (out.tau1, out.tau2, out.tau1_requested, out.tau2_requested, new[1], new[2])
        for g, w in zip(got, want, strict=True):
            err = abs(g - w) / max(abs(w), 1.0)
            worst = max(worst, err)
            assert err <= rtol, (precision, state, meas, ref, got, want)
        assert s[0] == new[0] and o.saturated == out.saturated and o.fault == out.fault == 0
        assert s[3:] == new[3:]  # the step count, the held values (the measurement) and their ages
        d_v = (ref[0] - meas[0]) * math.cos(meas[2]) + (ref[1] - meas[1]) * math.sin(meas[2])
        seen["saturated"] += out.saturated
        seen["d_v_negative" if d_v < 0 else "d_v_positive"] += 1
        seen["switch_to_minus"] += state[0] == 1.0 and new[0] == -1.0
        seen["switch_to_plus"] += state[0] == -1.0 and new[0] == 1.0
    seen["worst_relative_error_x1e15"] = int(worst * 1e15)
    return seen


@pytest.mark.slow
@needs_cc
@pytest.mark.parametrize(("precision", "rtol"), [("double", 1e-12), ("float", 1e-5)])
def test_c_step_equals_the_python_controller_on_10000_random_cases(tmp_path, precision, rtol):
    cfg = _config(tau_max=4.0)
    seen = _compare(CompiledController(render_c(cfg, precision).files, precision), precision, cfg, rtol)
    assert 1000 < seen["saturated"] < 9000 and seen["d_v_negative"] > 1000 and seen["d_v_positive"] > 1000, seen
    assert seen["switch_to_minus"] > 500 and seen["switch_to_plus"] > 500, seen


@needs_cc
def test_hysteresis_band_in_c(tmp_path):
    cfg = _config()
    c = CompiledController(render_c(cfg).files)
    py = SampledController(law_from_config(cfg), 0.01, 20.0)
    rng = np.random.default_rng(1)
    for sgn in (1.0, -1.0):
        for dv in (-2 * SWITCH_HYSTERESIS, -0.5 * SWITCH_HYSTERESIS, 0.0, 0.5 * SWITCH_HYSTERESIS, 2e-9):
            meas = (0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0)
            ref = (dv, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            state = full_state(sgn, 0.0, 0.0, rng)
            assert c.step(state, meas, ref)[0][0] == py.step(state, meas, ref)[0][0]
    assert c.initial() == py.initial()
    assert c.step(c.initial(), meas, (0.0,) * 10)[0][0] == 1.0  # sgn(0) = +1 at the first step


@needs_cc
def test_c_reference_generators_equal_the_python_references():
    cfg = _config()
    export = render_c(cfg)
    names = [r.cname for r in export.references]
    assert names == ["circle", "line", "eight_shape"]
    c = CompiledController(export.files, "double", names)
    rng = np.random.default_rng(5)
    for scen, cname in zip(cfg.scenarios, names, strict=True):
        ref = make_reference(scen)
        for t in rng.uniform(0, 40, 300):
            got, want = c.reference(cname, float(t)), ref.raw(float(t))
            assert np.allclose(got, want, rtol=1e-12, atol=1e-12), (cname, t, got, want)


@pytest.mark.slow
@needs_cc
def test_simulate_with_the_c_controller_equals_the_python_one():
    cfg = _config(tau_max=1.2, figure8=False)
    export = render_c(cfg)
    c = CompiledController(export.files)
    short = loads_config(cfg.text.replace("duration = 20.0", "duration = 6.0"), "short.toml", FIRMWARE_TOML.parent)
    a = simulate_scenario(short, "line")
    b = simulate_scenario(short, "line", controller=c)
    assert a.metrics.saturated_time > 0  # the limit is exercised
    assert np.allclose(a.states, b.states, rtol=0, atol=1e-9)
    assert np.allclose(a.signals, b.signals, rtol=0, atol=1e-9)


@pytest.mark.slow
def test_simulate_cli_controller_c_and_without_a_compiler(monkeypatch):
    if CC is not None:
        r = runner.invoke(app, ["simulate", "line", "--config", str(FIRMWARE_TOML), "--controller", "c", "--json"])
        assert r.exit_code == 0, r.output
        run = json.loads(r.stdout)
        assert run["loop"] == "firmware" and run["controller"] == "c"  # metrics.json says what ran
    monkeypatch.setenv("PATH", "/nonexistent")
    monkeypatch.delenv("CC", raising=False)
    r = runner.invoke(app, ["simulate", "line", "--config", str(FIRMWARE_TOML), "--controller", "c"])
    assert r.exit_code == 2
    assert r.stderr == "balbot: error: no C compiler found (set CC, or install cc/gcc/clang) to run the C controller\n"
    r = runner.invoke(app, ["simulate", "line", "--controller", "c"])
    assert r.exit_code == 2 and "needs a [firmware] table" in r.stderr


def test_export_is_freestanding_and_carries_its_provenance():
    cfg = load_config(FIRMWARE_TOML)
    for precision in ("double", "float"):
        files = render_c(cfg, precision).files
        h, c = files["balbot_controller.h"], files["balbot_controller.c"]
        sha = hashlib.sha256(cfg.text.encode()).hexdigest()
        assert f'#define BALBOT_CONFIG_SHA256 "{sha}"' in h and f'#define BALBOT_VERSION "{__version__}"' in h
        assert "#define BALBOT_SAMPLE_TIME 0.01" in h and "k10 = -17.550089552238806" in h
        std = ["stdint.h", "float.h"] if precision == "double" else ["stdint.h"]  # float.h: the 64-bit check
        assert re.findall(r"#include\s*[<\"]([^>\"]+)", h + c) == [*std, "math.h", "balbot_controller.h"]
        code = re.sub(r"static (double|float|int) balbot_(wrap|finite|hold)\(", "", c)  # the helper functions
        for banned in ("malloc", "free(", "static ", "printf"):
            assert banned not in code
        assert ("double" in c) == (precision == "double")
        for decl in ("balbot_measurement", "balbot_reference", "balbot_output", "void balbot_init(balbot_state *s);"):
            assert decl in h


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None, reason="gcc-arm-none-eabi not installed")
def test_float_export_cross_compiles_for_a_cortex_m4(tmp_path):
    for name in C_FILES:
        shutil.copy(ROOT / "examples" / "firmware" / name, tmp_path / name)
    shutil.copy(ROOT / "examples" / "firmware" / "main.c", tmp_path / "main.c")
    arm = [
        "arm-none-eabi-gcc",
        *FLAGS,
        *FLOAT_FLAGS,
        "-mcpu=cortex-m4",
        "-mthumb",
        "-mfloat-abi=hard",
        "-mfpu=fpv4-sp-d16",
    ]
    for src in ("balbot_controller.c", "main.c"):
        proc = subprocess.run([*arm, "-c", src, "-o", f"{src}.o"], cwd=tmp_path, capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
    size = subprocess.run(
        ["arm-none-eabi-size", "balbot_controller.c.o"], cwd=tmp_path, capture_output=True, text=True, check=True
    )
    text, data, bss = (int(v) for v in size.stdout.splitlines()[1].split()[:3])
    assert 200 < text < 8192 and data == 0 and bss == 0, size.stdout  # no globals


@pytest.mark.slow
def test_export_cli_writes_and_checks(tmp_path):
    out = tmp_path / "fw"
    r = runner.invoke(app, ["export", "c", "--config", str(FIRMWARE_TOML), "--out", str(out), "--float", "float"])
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in out.iterdir()) == sorted(C_FILES)
    args = ["export", "c", "--config", str(FIRMWARE_TOML), "--out", str(out), "--float", "float", "--check"]
    r = runner.invoke(app, args)
    assert r.exit_code == 0 and "up to date" in r.stderr + r.stdout
    r = runner.invoke(app, [*args[:-3], "--check"])  # double is not what the folder holds: say which check
    assert r.exit_code == 1 and r.stdout == ""
    assert r.stderr == (
        f"balbot: {out}: holds the float export, this check was of the double one; check it with "
        f"`balbot export c --config {FIRMWARE_TOML} --out {out} --float float --check`\n"
    )
    c = out / "balbot_controller.c"
    c.write_text(c.read_text().replace("0.5f * (u2 + u1)", "0.6f * (u2 + u1)"))
    r = runner.invoke(app, args)
    assert r.exit_code == 1
    assert (
        "-    const float raw1 = 0.6f * (u2 + u1);" in r.stdout
        and "+    const float raw1 = 0.5f * (u2 + u1);" in r.stdout
    )
    assert r.stderr.endswith(
        f"regenerate it with `balbot export c --config {FIRMWARE_TOML} --out {out} --float float`\n"
    )
    (out / "balbot_controller.h").unlink()
    r = runner.invoke(app, args)
    assert r.exit_code == 1 and "balbot_controller.h: missing" in r.stdout
    r = runner.invoke(app, ["export", "c", "--out", str(tmp_path / "x")])
    assert r.exit_code == 2 and "needs a [firmware] table" in r.stderr and not (tmp_path / "x").exists()


def test_check_compares_the_controller_not_its_provenance(tmp_path):
    """A comment-only edit of the config changes the header's SHA-256, not the controller: the
    check passes (and says the provenance is older); a changed gain fails it."""
    cfg_file = tmp_path / "robot.toml"
    cfg_file.write_text(FIRMWARE_TOML.read_text())
    out = tmp_path / "fw"
    assert runner.invoke(app, ["export", "c", "--config", str(cfg_file), "--out", str(out)]).exit_code == 0
    cfg_file.write_text("# reviewed by the firmware team\n" + FIRMWARE_TOML.read_text().replace("# kg, body", "# body"))
    r = runner.invoke(app, ["export", "c", "--config", str(cfg_file), "--out", str(out), "--check"])
    assert r.exit_code == 0, r.output
    assert "up to date" in r.stdout and "provenance in balbot_controller.h, balbot_controller.c is older" in r.stdout
    cfg_file.write_text(FIRMWARE_TOML.read_text().replace("k = 8.0 ", "k = 9.0 "))
    r = runner.invoke(app, ["export", "c", "--config", str(cfg_file), "--out", str(out), "--check"])
    assert r.exit_code == 1 and "BALBOT_YAW_K" in r.stdout


def test_the_example_firmware_folder_is_up_to_date():
    r = runner.invoke(
        app,
        [
            "export",
            "c",
            "--config",
            str(FIRMWARE_TOML),
            "--out",
            str(ROOT / "examples" / "firmware"),
            "--float",
            "float",
            "--check",
        ],
    )
    assert r.exit_code == 0, r.output


def test_ci_examples_check_the_export_with_real_options():
    import typer.main

    group = typer.main.get_command(app).commands["export"]
    known = {opt for p in group.commands["c"].params for opt in p.opts}
    for name in ("github-actions.yml", "gitlab-ci.yml"):
        text = (ROOT / "examples" / "ci" / name).read_text()
        (command,) = re.findall(r"balbot export c [^\n]*", text)
        used = set(re.findall(r"(--[a-z][a-z-]+)", command))
        assert "--check" in used and used <= known, used - known

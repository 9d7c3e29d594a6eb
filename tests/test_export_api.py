"""The exported C as firmware uses it: from C++, on a 32-bit-double target, and the example loops.

* the header links from C++ (``extern "C"``): a C++ program calls the C object and gets the
  torque Python gets;
* the double export refuses to compile where ``double`` is not 64-bit (avr-gcc), naming
  ``--float float``;
* ``examples/firmware/main.c`` (its odometry: integer count differences across a counter
  wrap, the heading kept in [-pi, pi), the reference time from a step counter), built for
  this machine with a board-support file that replays a Python firmware run's encoder
  counts and IMU readings, commands the torques the Python sensors and controller give;
* ``balbot_robot.ino``, built with g++ and a minimal Arduino shim on a stack filled with
  NaN patterns, computes the torques of its inputs (every measurement field initialised);
* angles beyond +-pi are wrapped before the trigonometry, in Python and C alike.
"""

from __future__ import annotations

import dataclasses
import math
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from c_targets import ROOT, STRICT, matrix_config, write_export

from balbot_cli.config import load_config
from balbot_cli.controller import SampledController
from balbot_cli.export import CompiledController, render_c
from balbot_cli.model import ALPHA, OMEGA3, PHI1, PHI2
from balbot_cli.pipeline import law_from_config, make_reference, scenario_initial_state, simulate_scenario
from balbot_cli.simulation.sensors import SensorModel, Sensors

FIRMWARE = ROOT / "examples" / "firmware"
FIRMWARE_TOML = ROOT / "examples" / "firmware.toml"
GCC, GXX = shutil.which("gcc"), shutil.which("g++")
needs_gcc = pytest.mark.skipif(GCC is None, reason="gcc not installed")
needs_gxx = pytest.mark.skipif(GCC is None or GXX is None, reason="gcc/g++ not installed")


def _run(cmd: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, capture_output=True, text=True, check=False, cwd=cwd)


def _hex_floats(text: str) -> list[float]:
    return [float.fromhex(v) for v in re.findall(r"-?0x[0-9a-fA-F.p+-]+|-?inf|nan", text)]


CPP = r"""
#include <cstdio>
#include "balbot_controller.h"

int main() {
    balbot_state s;
    balbot_measurement m = {0.1f, -0.2f, 0.3f, 0.05f, -0.4f, 0.6f, 0.1f};
    balbot_reference r;
    balbot_output o;
    balbot_init(&s);
    balbot_ref_line(1.5f, &r);
    balbot_step(&s, &m, &r, &o);
    std::printf("%a %a %u\n", (double)o.tau1, (double)o.tau2, o.fault);
    return 0;
}
"""


@pytest.mark.slow
@needs_gxx
def test_the_header_links_from_cpp(tmp_path):
    cfg = load_config(FIRMWARE_TOML)
    export = render_c(cfg, "float")
    write_export(export.files, tmp_path)
    (tmp_path / "use.cpp").write_text(CPP)
    assert _run([GCC, *STRICT, "-O2", "-c", "balbot_controller.c", "-o", "c.o"], tmp_path).returncode == 0
    proc = _run([GXX, "-std=c++11", "-Wall", "-Wextra", "-Werror", "-O2", "use.cpp", "c.o", "-o", "use", "-lm"],
                tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    tau1, tau2, fault = _run([str(tmp_path / "use")], tmp_path).stdout.split()
    c = CompiledController(export.files, "float", ["line"])
    meas = tuple(float(np.float32(v)) for v in (0.1, -0.2, 0.3, 0.05, -0.4, 0.6, 0.1))
    _, out = c.step(c.initial(), meas, c.reference("line", 1.5))
    assert (float.fromhex(tau1), float.fromhex(tau2), int(fault)) == (out.tau1, out.tau2, 0)


@pytest.mark.skipif(shutil.which("avr-gcc") is None, reason="avr-gcc not installed")
def test_the_double_export_refuses_a_32_bit_double(tmp_path):
    cfg = load_config(FIRMWARE_TOML)
    src = write_export(render_c(cfg, "double").files, tmp_path / "double")
    proc = _run(["avr-gcc", "-mmcu=atmega328p", *STRICT, "-Os", "-c", str(src), "-o", "x.o"], tmp_path)
    assert proc.returncode != 0 and "#error" in proc.stderr and "--float float" in proc.stderr, proc.stderr
    src = write_export(render_c(cfg, "float").files, tmp_path / "float")
    assert _run(["avr-gcc", "-mmcu=atmega328p", *STRICT, "-Os", "-c", str(src), "-o", "x.o"], tmp_path).returncode == 0
    assert "#define BALBOT_REAL_BITS 64" in render_c(cfg, "double").files["balbot_controller.h"]


HAL = r"""
#include <stdint.h>
#include <stdio.h>
#include "replay.h"

static int step = -1;
void hal_wait_for_tick(void) { step++; }
int32_t hal_encoder_counts(int wheel) { return wheel == 1 ? C1[step] : C2[step]; }
void hal_imu(float *alpha, float *alpha_dot) { *alpha = ALPHA[step]; *alpha_dot = ALPHA_DOT[step]; }
void hal_set_torques(float tau1, float tau2) { printf("%a %a\n", (double)tau1, (double)tau2); }
int hal_running(void) { return step + 1 < N; }
void hal_serial_write(const char *text) { printf("S:%s", text); }
"""


def _c_array(ctype: str, name: str, values) -> str:
    fmt = (lambda v: f"{int(v)}") if ctype == "int32_t" else (lambda v: f"{float(v)!r}f")
    return f"static const {ctype} {name}[] = {{{', '.join(fmt(v) for v in values)}}};\n"


@pytest.mark.slow
@needs_gcc
@pytest.mark.parametrize("offset", [0, 2**31 - 3000], ids=["counts-from-0", "counts-wrap-int32"])
def test_main_c_odometry_commands_what_the_simulated_firmware_commands(tmp_path, offset):
    """The circle scenario (three laps: the heading passes +pi six times) run in Python with
    quantised encoders: its logged states give the counts (the counters start at ``offset``;
    near 2^31 they wrap during the run) and the IMU readings; main.c built with them (and the
    circle's reference and start pose) must command the Python controller's torques on the
    Python sensors' measurements (float against double: 2e-4 of the torque scale)."""
    cfg = dataclasses.replace(load_config(FIRMWARE_TOML), sensors=SensorModel(encoder_cpr=2048), motor=None)
    sc = cfg.scenario("circle")
    run = simulate_scenario(cfg, "circle")
    ts = cfg.firmware.sample_time
    n = 2000
    assert np.allclose(run.t[:n], ts * np.arange(n))  # one logged state per sample
    states = run.states[:n]
    x0 = scenario_initial_state(cfg, sc)
    quantum = 2 * math.pi / 2048
    counts = np.floor((states[:, [PHI1, PHI2]] - x0[[PHI1, PHI2]]) / quantum).astype(np.int64) + offset
    counts = ((counts + 2**31) % 2**32 - 2**31).astype(np.int64)  # int32 counters
    alpha = states[:, ALPHA].astype(np.float32)
    alpha_dot = states[:, OMEGA3].astype(np.float32)
    # Python: the same readings through the simulation's sensors and controller
    sens = Sensors(SensorModel(encoder_cpr=2048), cfg.robot.r, cfg.robot.b, ts, x0)
    py = SampledController(law_from_config(cfg), ts, cfg.firmware.velocity_cutoff_hz, cfg.firmware.max_hold)
    ref = make_reference(sc)
    state, want = py.initial(), []
    for k in range(n):
        s = states[k].copy()
        s[ALPHA], s[OMEGA3] = float(alpha[k]), float(alpha_dot[k])
        state, out = py.step(state, sens.measure(s), ref.raw(k * ts))
        want.append((out.tau1, out.tau2))
    assert run.theta[n - 1] > 5 * math.pi  # three laps
    # C: main.c with the float export and the replaying board support
    write_export(render_c(cfg, "float").files, tmp_path)
    shutil.copy(FIRMWARE / "main.c", tmp_path / "main.c")
    (tmp_path / "replay.h").write_text(
        f"#define N {n}\n" + _c_array("int32_t", "C1", counts[:, 0]) + _c_array("int32_t", "C2", counts[:, 1])
        + _c_array("float", "ALPHA", alpha) + _c_array("float", "ALPHA_DOT", alpha_dot)
    )  # fmt: skip
    (tmp_path / "hal.c").write_text(HAL)
    cc = [GCC, *STRICT, "-O2", "-ffp-contract=off", "-c"]
    for cmd in (
        [*cc, "-Dbalbot_ref_line=balbot_ref_circle", "-DSTART_X=0.5f", "-DSTART_Y=0.5f", "main.c"],
        [*cc, "balbot_controller.c"],
        [*cc, "-Wno-missing-prototypes", "hal.c"],
        [GCC, "main.o", "balbot_controller.o", "hal.o", "-o", "fw", "-lm"],
    ):
        proc = _run(cmd, tmp_path)
        assert proc.returncode == 0, proc.stderr
    stdout = _run([str(tmp_path / "fw")], tmp_path).stdout
    serial = [line[2:] for line in stdout.splitlines() if line.startswith("S:")]
    got = np.array(_hex_floats("\n".join(line for line in stdout.splitlines() if not line.startswith("S:"))))
    got = got.reshape(-1, 2)
    assert got.shape == (n + 1, 2) and np.all(got[-1] == 0.0)  # and zero torque at the end
    want_ = np.array(want)
    scale = np.max(np.abs(want_))
    assert scale > 0.2 and np.max(np.abs(got[:n] - want_)) < 2e-4 * scale, np.max(np.abs(got[:n] - want_))
    # the serial port: one balbot-telemetry/1 row per sample
    assert (
        serial[0].startswith("# balbot-telemetry/1")
        and serial[1] == "t,tilt,tilt_rate,phi_right,phi_left,tau_right,tau_left"
    )
    rows = np.array([[float(v) for v in line.split(",")] for line in serial[2:]])
    assert rows.shape == (n, 7)
    np.testing.assert_array_equal(rows[:, 0], np.round(np.arange(n) * ts, 6))  # exact sample times
    np.testing.assert_allclose(rows[:, 1], alpha, atol=6e-7)
    np.testing.assert_allclose(rows[:, 2], alpha_dot, atol=6e-7)
    phi = (counts - counts[0] + 2**31) % 2**32 - 2**31  # relative to the start, across the wrap
    np.testing.assert_allclose(rows[:, 3:5], phi * quantum, rtol=1e-6, atol=6e-7)
    np.testing.assert_allclose(rows[:, 5:7], got[:n], atol=6e-7)


SHIM = r"""
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
static uint32_t now_us = 0;
static uint32_t micros() { now_us += 2500u; return now_us; }
static struct {
    void begin(long) {}
    void println(const char *s) { printf("S:%s\n", s); }
} Serial;
"""

SKETCH_MAIN = r"""
int32_t readEncoder(int wheel) { return wheel == 1 ? 100 : -40; }
void readImu(float *alpha, float *alpha_dot) { *alpha = 0.03f; *alpha_dot = -0.2f; }
void setTorques(float tau1, float tau2) { printf("%a %a\n", (double)tau1, (double)tau2); }

static void dirty_stack() {  /* NaN bit patterns where loop()'s locals will be */
    volatile unsigned char junk[4096];
    memset((void *)junk, 0xff, sizeof junk);
}

int main() {
    setup();
    for (int i = 0; i < 3; i++) {
        dirty_stack();
        loop();
    }
    return 0;
}
"""


@pytest.mark.slow
@needs_gxx
def test_the_sketch_sets_every_measurement_field(tmp_path):
    cfg = load_config(FIRMWARE_TOML)
    export = render_c(cfg, "float")
    write_export(export.files, tmp_path)
    (tmp_path / "sketch.cpp").write_text(SHIM + (FIRMWARE / "balbot_robot.ino").read_text() + SKETCH_MAIN)
    assert _run([GCC, *STRICT, "-O2", "-c", "balbot_controller.c", "-o", "c.o"], tmp_path).returncode == 0
    flags = ["-std=c++11", "-Wall", "-Wextra", "-Werror", "-Wshadow", "-O2"]
    proc = _run([GXX, *flags, "sketch.cpp", "c.o", "-o", "sketch", "-lm"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    stdout = _run([str(tmp_path / "sketch")], tmp_path).stdout
    serial = [line[2:] for line in stdout.splitlines() if line.startswith("S:")]
    got = np.array(_hex_floats("\n".join(line for line in stdout.splitlines() if not line.startswith("S:"))))
    got = got.reshape(-1, 2)
    assert serial[1] == "t,tilt,tilt_rate,phi_right,phi_left,tau_right,tau_left" and len(serial) == 5
    rows = np.array([[float(v) for v in line.split(",")] for line in serial[2:]])
    np.testing.assert_allclose(
        rows[:, [0, 1, 2, 3, 4]], [[k * 0.01, 0.03, -0.2, 0.0, 0.0] for k in range(3)], atol=1e-6
    )
    np.testing.assert_allclose(rows[:, 5:7], got, atol=6e-7)
    # the same three samples through the C controller: the start pose, then the (constant) counts
    c = CompiledController(export.files, "float", ["line"])
    state, want = c.initial(), []
    for k in range(3):
        meas = (1.0, 0.0, 0.0, float(np.float32(0.03)), float(np.float32(-0.2)), 0.0, 0.0)
        state, out = c.step(state, meas, c.reference("line", k * float(np.float32(0.01))))
        want.append((out.tau1, out.tau2))
        assert out.fault == 0
    np.testing.assert_array_equal(got, np.array(want))


@needs_gcc
def test_angles_beyond_pi_are_wrapped_before_the_trigonometry():
    """A heading many turns out (and a tilt past pi) gives the torque of the wrapped angle, in
    Python and in C (to the rounding of the angle itself)."""
    cfg = matrix_config()
    law = law_from_config(cfg)
    py = SampledController(law, 0.01, 20.0)
    c = CompiledController(render_c(cfg, "double").files)
    ref = make_reference(cfg.scenario("line")).raw(2.0)
    base = (0.2, -0.1, 0.7, 0.03, 0.1, 0.5, 0.1)
    for ctl in (py, c):
        _, want = ctl.step(ctl.initial(), base, ref)
        for turns in (1, -7, 10**6, 10**12):
            meas = (*base[:2], base[2] + 2 * math.pi * turns, base[3] + 2 * math.pi * (turns % 3), *base[4:])
            _, got = ctl.step(ctl.initial(), meas, ref)
            tol = 1e-15 * abs(meas[2]) * 50 + 1e-13
            assert abs(got.tau1 - want.tau1) <= tol and abs(got.tau2 - want.tau2) <= tol, (turns, got, want)
    # Python and C agree on the huge angle itself (the same wrap before the same sin and cos)
    huge = (*base[:2], 1e300, *base[3:])
    _, a = py.step(py.initial(), huge, ref)
    _, b = c.step(c.initial(), huge, ref)
    assert abs(a.tau1 - b.tau1) <= 1e-12 * max(1.0, abs(a.tau1))

"""Every config exports C that compiles strictly, on every compiler, and computes what Python does.

The matrix (:mod:`c_targets`): yaw feedforward, torque limit, ``[motor]``, velocity
filter, acceleration feedforward, along-track gain ``a0`` (each on/off), in double and
float, each config with a circle, a line and a figure-8 scenario (every reference kind
the export generates). All of it is compiled with gcc (``-std=c99 -pedantic -Wall
-Wextra -Werror -Wshadow -Wconversion -Wdouble-promotion -Wfloat-conversion``, slow);
a strength-2 covering set of it (every pair of switches in all four combinations, six
configs) with gcc, clang, arm-none-eabi-gcc (Cortex-M4F) and avr-gcc (ATmega328P: the
double export refuses there, its ``double`` being 32-bit), and
run against the Python sampled controller on random inputs (double to 1e-12, float to
1e-5 relative to max(|value|, 1)).
"""

from __future__ import annotations

import itertools
import math
from functools import cache

import numpy as np
import pytest
from c_targets import COMPILERS, FACTORS, Compiler, compile_object, covering_rows, matrix_config, write_export
from test_export_c import _random_cases

from balbot_cli.config import Config
from balbot_cli.controller import SampledController
from balbot_cli.export import CExport, CompiledController, controller_code, find_compiler, render_c
from balbot_cli.pipeline import law_from_config, make_reference

COVERING = covering_rows(len(FACTORS) + 1)  # the factors and the precision
COVERING_IDS = ["-".join(f"{n}={int(v)}" for n, v in zip((*FACTORS, "float"), row, strict=True)) for row in COVERING]


def _corner(row: tuple[bool, ...]) -> tuple[dict[str, bool], str]:
    return dict(zip(FACTORS, row[: len(FACTORS)], strict=True)), "float" if row[-1] else "double"


@cache
def _covering_export(k: int) -> tuple[Config, CExport]:
    corner, precision = _corner(COVERING[k])
    cfg = matrix_config(**corner)
    return cfg, render_c(cfg, precision)


def test_the_covering_rows_cover_every_pair():
    for i, j in itertools.combinations(range(len(FACTORS) + 1), 2):
        assert {(r[i], r[j]) for r in COVERING} == {(False, False), (False, True), (True, False), (True, True)}


@pytest.mark.slow
def test_every_corner_of_the_matrix_compiles_strictly_with_gcc(tmp_path):
    """All 64 configs in double and float; the motor (a plant model) does not change the C."""
    gcc = Compiler("gcc", "gcc", ("-O2",))
    if not gcc.available:
        pytest.skip("gcc not installed")
    seen: dict[str, str] = {}
    for i, row in enumerate(itertools.product((False, True), repeat=len(FACTORS))):
        corner = dict(zip(FACTORS, row, strict=True))
        cfg = matrix_config(**corner)
        for precision in ("double", "float"):
            files = render_c(cfg, precision).files
            code = controller_code(files["balbot_controller.h"] + files["balbot_controller.c"])
            key = repr(sorted((k, v) for k, v in corner.items() if k != "motor")) + precision
            if key in seen:
                assert code == seen[key], (corner, precision)
                continue
            seen[key] = code
            src = write_export(files, tmp_path / f"{i}-{precision}")
            proc = compile_object(gcc, src, ("-fsyntax-only",))
            assert proc.returncode == 0, (corner, precision, proc.stderr)
    assert len(seen) == 64


@pytest.mark.slow
@pytest.mark.parametrize("compiler", COMPILERS, ids=[c.name for c in COMPILERS])
def test_the_covering_configs_compile_strictly_on_every_compiler(tmp_path, compiler):
    if not compiler.available:
        pytest.skip(f"{compiler.command} not installed")
    for k in range(len(COVERING)):
        src = write_export(_covering_export(k)[1].files, tmp_path / str(k))
        proc = compile_object(compiler, src)
        if _corner(COVERING[k])[1] == "double" and compiler.double_bits != 64:  # refused, naming the fix
            assert proc.returncode != 0 and "--float float" in proc.stderr, (COVERING_IDS[k], proc.stderr)
        else:
            assert proc.returncode == 0, (COVERING_IDS[k], proc.stderr)


def _float(values):
    return tuple(float(np.float32(v)) for v in values)


@pytest.mark.slow
@pytest.mark.parametrize("row", COVERING, ids=COVERING_IDS)
def test_the_covering_configs_compute_what_python_computes(row):
    try:
        find_compiler()
    except Exception:
        pytest.skip("no C compiler")
    corner, precision = _corner(row)
    cfg, export = _covering_export(COVERING.index(row))
    names = [r.cname for r in export.references]
    assert names == ["circle", "line", "eight"]
    c = CompiledController(export.files, precision, names)
    fw = cfg.firmware
    py = SampledController(law_from_config(cfg), fw.sample_time, fw.velocity_cutoff_hz)
    rtol = 1e-12 if precision == "double" else 1e-5
    saturated = 0
    for state, meas, ref in _random_cases(np.random.default_rng(len(COVERING_IDS[0]) + sum(row)), 2000):
        if precision == "float":
            state, meas, ref = _float(state), _float(meas), _float(ref)
        (want_s, want), (got_s, got) = py.step(state, meas, ref), c.step(state, meas, ref)
        for g, w in zip((*got[:4], *got_s[1:3]), (*want[:4], *want_s[1:3]), strict=True):
            assert abs(g - w) <= rtol * max(abs(w), 1.0), (COVERING_IDS, state, meas, ref, got, want)
        assert got_s[0] == want_s[0] and got.saturated == want.saturated
        saturated += want.saturated
    assert (saturated > 100) == corner["tau_max"]
    # the reference generators, with the speed rates the acceleration feedforward reads
    rng = np.random.default_rng(3)
    for scen, cname in zip(cfg.scenarios, names, strict=True):
        ref = make_reference(scen)
        for t in rng.uniform(0, 30, 50):
            t = float(np.float32(t)) if precision == "float" else float(t)
            got, want = c.reference(cname, t), ref.raw(t)
            scale = max(1.0, *(abs(v) for v in want))
            tol = 1e-12 if precision == "double" else 2e-5 * (1.0 + abs(t))  # sin(w t): t's float rounding
            assert all(math.isclose(g, w, rel_tol=0, abs_tol=tol * scale) for g, w in zip(got, want, strict=True)), (
                cname,
                t,
                got,
                want,
            )

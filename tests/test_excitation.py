"""``[firmware.excitation]``: the identification PRBS, in the simulation and in the exported C.

The LFSR is shown maximal (its update is linear over GF(2): the 32x32 matrix has order
exactly 2^32 - 1, checked by repeated squaring against each prime factor), the torque it
adds is +-A on u2 and on u1 inside [start, stop) and 0 outside, its signs change only
every ``period`` samples, and the C export adds the same sequence bit for bit (LFSR state,
sign bits and torques) in double and float.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from c_targets import COMPILERS, FIRMWARE_TOML, compile_object, matrix_config, write_export

from balbot_cli.config import loads_config
from balbot_cli.controller import SampledController
from balbot_cli.controller.sampled import PRBS_TAPS, Excitation, lfsr_shift
from balbot_cli.errors import ConfigError
from balbot_cli.export import CompiledController, find_compiler, render_c
from balbot_cli.pipeline import law_from_config, make_reference, simulate_scenario

EXCITATION = "\n[firmware.excitation]\namplitude = 0.4\nperiod = 0.03\nstart = 0.05\nstop = 0.5\nseed = 7\n"
MEAS = (0.2, -0.1, 0.3, 0.02, -0.05, 0.4, 0.1)


def _gf2_matmul(a: list[int], b: list[int]) -> list[int]:
    """Product of two 32x32 GF(2) matrices stored as column bit masks (column j = image of bit j)."""
    out = []
    for col in b:
        v = 0
        for i in range(32):
            if col >> i & 1:
                v ^= a[i]
        out.append(v)
    return out


def _gf2_pow(m: list[int], e: int) -> list[int]:
    result = [1 << i for i in range(32)]
    while e:
        if e & 1:
            result = _gf2_matmul(m, result)
        m = _gf2_matmul(m, m)
        e >>= 1
    return result


def test_the_lfsr_is_maximal_length():
    """The state update s -> lfsr_shift(s)[0] is linear over GF(2); its matrix T has order
    2^32 - 1 = 3 * 5 * 17 * 257 * 65537 exactly: every non-zero state is on one cycle."""
    identity = [1 << i for i in range(32)]
    t = [lfsr_shift(1 << j)[0] for j in range(32)]
    for _ in range(20):  # linear: T(a ^ b) = T a ^ T b
        a, b = (int(v) for v in np.random.default_rng(_).integers(1, 2**32, 2))
        assert lfsr_shift(a ^ b)[0] == lfsr_shift(a)[0] ^ lfsr_shift(b)[0]
    n = 2**32 - 1
    assert 3 * 5 * 17 * 257 * 65537 == n
    assert _gf2_pow(t, n) == identity
    for q in (3, 5, 17, 257, 65537):
        assert _gf2_pow(t, n // q) != identity
    assert PRBS_TAPS == (1 << 31) | (1 << 21) | (1 << 1) | 1  # x^32 + x^22 + x^2 + x + 1


def _cfg(extra: str = EXCITATION, **corner):
    return matrix_config(extra=extra, **corner)


def test_the_config_reads_the_excitation_in_samples():
    exc = _cfg().firmware.excitation
    assert exc == Excitation(amplitude=0.4, period=3, start=5, stop=50, lfsr0=7 ^ 0x9E3779B9)
    assert _cfg(extra="\n[firmware.excitation]\namplitude = 0.1\nperiod = 0.01\n").firmware.excitation == Excitation(
        amplitude=0.1, period=1, start=0, stop=-1, lfsr0=1 ^ 0x9E3779B9
    )
    assert _cfg(extra="").firmware.excitation is None


def test_simulate_names_the_excitation_in_its_loop_line():
    """A firmware run with ``[firmware.excitation]`` has the PRBS in every torque: the line
    that says which loop ran names it (amplitude, window), and a run without it says nothing."""
    from balbot_cli.present.simulate_text import model_text

    text = model_text(_cfg(), ideal=False)
    assert "PRBS excitation 0.4 N m from 0.05 s to 0.5 s" in text
    forever = _cfg(extra="\n[firmware.excitation]\namplitude = 0.1\nperiod = 0.01\n")
    assert model_text(forever, ideal=False).endswith("PRBS excitation 0.1 N m from 0 s")
    assert "excitation" not in model_text(_cfg(extra=""), ideal=False)
    assert "excitation" not in model_text(_cfg(), ideal=True)


def test_the_reports_firmware_settings_name_the_excitation():
    """The report's table of how the firmware runs the controller has a row for the PRBS
    (which is in every torque of the runs it shows), and none without one."""
    from balbot_cli.numfmt import fmt_num
    from balbot_cli.present.report_firmware import _settings_rows

    rows = {r["label"]: r["value"] for r in _settings_rows(_cfg(), fmt_num)}
    assert rows["identification excitation"] == "PRBS excitation 0.4 N m from 0.05 s to 0.5 s"
    assert "identification excitation" not in {r["label"] for r in _settings_rows(_cfg(extra=""), fmt_num)}


@pytest.mark.slow
def test_check_warns_that_an_excited_config_is_judged_with_the_prbs_on(tmp_path):
    """The gate judges every scenario as the config runs it: with [firmware.excitation]
    that is with the PRBS on, which it says in one warning line (the exit code stays the verdict's)."""
    from typer.testing import CliRunner

    from balbot_cli.cli import app

    text = FIRMWARE_TOML.read_text()
    text = text[: text.index("\n[scenarios.line]")] + text[text.index("\n[requirements]") :]
    path = tmp_path / "fw.toml"
    path.write_text(text.replace("duration = 20.0", "duration = 1.0") + EXCITATION, encoding="utf-8")
    r = CliRunner().invoke(app, ["check", "-c", str(path)])
    assert r.exit_code in (0, 1), r.output
    warning = [ln for ln in r.stderr.splitlines() if "[firmware.excitation] is on" in ln]
    assert len(warning) == 1 and warning[0].startswith(f"balbot: warning: {path}: ")
    path.write_text(text.replace("duration = 20.0", "duration = 1.0"), encoding="utf-8")
    assert "excitation" not in CliRunner().invoke(app, ["check", "-c", str(path)]).stderr


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ("amplitude = 0.0\nperiod = 0.02", "firmware.excitation.amplitude = 0.0: must be in (0, 10000] N m"),
        ("amplitude = 0.1\nperiod = 0.025", "firmware.excitation.period = 0.025: expected a whole number of samples"),
        ("amplitude = 0.1\nperiod = 0.005", "firmware.excitation.period = 0.005: must be at least sample_time"),
        ("amplitude = 0.1\nperiod = 0.02\nstart = 2.0\nstop = 1.0", "firmware.excitation.stop = 1.0: must be > start"),
        ("period = 0.02", "firmware.excitation.amplitude"),
        ("amplitude = 0.1\nperiod = 0.02\nseed = -1", "firmware.excitation.seed = -1: expected a whole number >= 0"),
        ("amplitude = 0.1\nperiod = 0.02\nperiod_s = 1", "firmware.excitation.period_s: unknown key"),
    ],
)
def test_excitation_config_errors(table, message):
    with pytest.raises(ConfigError) as exc:
        loads_config(FIRMWARE_TOML.read_text() + f"\n[firmware.excitation]\n{table}\n", "x.toml", FIRMWARE_TOML.parent)
    assert message in str(exc.value), str(exc.value)


def test_the_excitation_adds_plus_or_minus_a_to_u2_and_u1_inside_its_window():
    cfg = _cfg()
    law, fw = law_from_config(cfg), cfg.firmware
    on = SampledController(law, fw.sample_time, fw.velocity_cutoff_hz, fw.max_hold, fw.excitation)
    off = SampledController(law, fw.sample_time, fw.velocity_cutoff_hz, fw.max_hold)
    ref = make_reference(cfg.scenario("line")).raw(1.0)
    state = on.initial()
    lfsr, signs = fw.excitation.lfsr0, []
    for k in range(70):
        plain_state = (*state[:18], 0.0, 0.0)
        _, want = off.step(plain_state, MEAS, ref)
        state, got = on.step(state, MEAS, ref)
        u2_extra = (got.tau1 + got.tau2) - (want.tau1 + want.tau2)  # tau1 + tau2 = u2
        u1_extra = (got.tau1 - got.tau2) - (want.tau1 - want.tau2)  # tau1 - tau2 = u1
        if 5 <= k < 50:
            if (k - 5) % 3 == 0:  # a new period: two bits of the LFSR, written out here
                bits = []
                for _ in range(2):
                    bit = lfsr & 1
                    lfsr = (lfsr >> 1) ^ (PRBS_TAPS if bit else 0)
                    bits.append(bit)
            e = (0.4 if bits[0] else -0.4, 0.4 if bits[1] else -0.4)
            assert u2_extra == pytest.approx(e[0], abs=1e-12) and u1_extra == pytest.approx(e[1], abs=1e-12)
            signs.append(e)
        else:
            assert u2_extra == 0.0 and u1_extra == 0.0
        assert state[18] == lfsr
    assert len({s for s in signs}) == 4  # all four sign pairs occur
    assert all(signs[i] == signs[i - 1] for i in range(1, len(signs)) if i % 3)  # held over each period


@pytest.mark.slow
@pytest.mark.parametrize(("precision", "rtol"), [("double", 1e-12), ("float", 1e-5)])
def test_c_adds_the_same_prbs_bit_for_bit(precision, rtol):
    try:
        find_compiler()
    except Exception:
        pytest.skip("no C compiler")
    cfg = _cfg(tau_max=True)
    law, fw = law_from_config(cfg), cfg.firmware
    py = SampledController(law, fw.sample_time, fw.velocity_cutoff_hz, fw.max_hold, fw.excitation)
    c = CompiledController(render_c(cfg, precision).files, precision)
    assert c.initial() == py.initial()
    ref = make_reference(cfg.scenario("eight"))
    rng = np.random.default_rng(3)
    sc = sp = py.initial()
    for k in range(120):
        meas = tuple(float(v) for v in np.array(MEAS) + rng.normal(0, 0.05, 7))
        if k % 17 == 0:
            meas = (math.nan, *meas[1:])  # faults too: the sequence goes on
        r = ref.raw(k * 0.01)
        if precision == "float":
            meas, r = tuple(float(np.float32(v)) for v in meas), tuple(float(np.float32(v)) for v in r)
        sc, oc = c.step(sp, meas, r)
        sp, op = py.step(sp, meas, r)
        assert sc[18:] == sp[18:] and sc[3] == sp[3] and oc.fault == op.fault  # LFSR, sign bits, count
        for g, w in zip(oc[:4], op[:4], strict=True):
            assert abs(g - w) <= rtol * max(abs(w), 1.0), (k, oc, op)


@pytest.mark.slow
def test_the_simulated_run_is_excited_inside_the_window_only():
    cfg = _cfg(extra="\n[firmware.excitation]\namplitude = 0.3\nperiod = 0.05\nstart = 1.0\nstop = 3.0\n")
    plain = _cfg(extra="")
    a, b = simulate_scenario(cfg, "line"), simulate_scenario(plain, "line")
    before = a.t < 1.0 + cfg.firmware.delay
    np.testing.assert_array_equal(a.states[before], b.states[before])
    assert np.max(np.abs(a.states[~before] - b.states[~before])) > 1e-3
    assert not a.metrics.fell


@pytest.mark.slow
@pytest.mark.parametrize("compiler", COMPILERS, ids=[c.name for c in COMPILERS])
def test_the_excitation_compiles_strictly(tmp_path, compiler):
    """With and without a start and a stop (the template leaves out comparisons that would
    always hold: -Wtype-limits)."""
    if not compiler.available:
        pytest.skip(f"{compiler.command} not installed")
    for i, extra in enumerate((EXCITATION, "\n[firmware.excitation]\namplitude = 0.1\nperiod = 0.01\n")):
        for precision in ("float", "double") if compiler.double_bits == 64 else ("float",):
            src = write_export(render_c(_cfg(extra=extra), precision).files, tmp_path / f"{i}{precision}")
            proc = compile_object(compiler, src)
            assert proc.returncode == 0, proc.stderr

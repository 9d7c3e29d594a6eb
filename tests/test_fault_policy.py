"""The sampled controller's fault policy, in Python and in the exported C, and sensor dropouts.

The policy (:mod:`balbot_cli.controller.sampled`): a non-finite measurement field never
enters the state: its last finite value is used for up to ``max_hold`` samples, then the
step commands zero torque and restarts the controller; a non-finite torque is replaced by
zero (and a restart). Checked here against a twin controller fed the substituted
measurement and a freshly initialised one, on random garbage for the torque's bounds, and
C against Python sample by sample on sequences with NaN and +-Inf in every field (fault
bits, held values and ages exactly, torques to 1e-12 / 1e-5).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from c_targets import FIRMWARE_TOML, matrix_config

from balbot_cli.config import loads_config
from balbot_cli.controller import SampledController
from balbot_cli.controller.sampled import FAULT_NONFINITE, FAULT_STALE, MEASUREMENT_FIELDS, STATE_FIELDS
from balbot_cli.errors import ConfigError
from balbot_cli.export import CompiledController, find_compiler, render_c
from balbot_cli.pipeline import law_from_config, make_reference, scenario_initial_state, simulate_scenario
from balbot_cli.pipeline.robust import plant_models
from balbot_cli.simulation import SensorModel
from balbot_cli.simulation.sensors import Sensors, dropout_draws

CFG = matrix_config(tau_max=True)
LAW = law_from_config(CFG)
GOOD = (0.3, -0.2, 0.4, 0.02, -0.1, 0.5, 0.2)
REF = make_reference(CFG.scenario("line")).raw(1.0)
BAD = (math.nan, math.inf, -math.inf)


def _controller(max_hold: int = 3) -> SampledController:
    return SampledController(LAW, CFG.firmware.sample_time, CFG.firmware.velocity_cutoff_hz, max_hold)


def _needs_cc() -> None:
    try:
        find_compiler()
    except Exception:
        pytest.skip("no C compiler")


def test_the_fault_bits_are_one_bit_each():
    assert len(STATE_FIELDS) == 6 + 2 * len(MEASUREMENT_FIELDS)
    bits = [1 << i for i in range(len(MEASUREMENT_FIELDS))] + [FAULT_STALE, FAULT_NONFINITE]
    assert len(set(bits)) == len(bits) and all(b & (b - 1) == 0 for b in bits)


@pytest.mark.parametrize("bad", BAD, ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize("field", range(len(MEASUREMENT_FIELDS)), ids=MEASUREMENT_FIELDS)
def test_a_bad_field_is_held_for_max_hold_samples_then_zero_torque_then_restart(field, bad):
    c = _controller(max_hold=3)
    state = c.initial()
    for _ in range(5):
        state, _ = c.step(state, GOOD, REF)
    moved = tuple(g + 0.01 for g in GOOD)
    bad_meas = tuple(bad if i == field else v for i, v in enumerate(moved))
    held_meas = tuple(GOOD[field] if i == field else v for i, v in enumerate(moved))  # what the policy must use
    for n in range(1, 4):
        twin_state, want = c.step(state, held_meas, REF)
        state, got = c.step(state, bad_meas, REF)
        assert got.fault == 1 << field and tuple(got[:4]) == tuple(want[:4])
        assert state[:4] == twin_state[:4] and state[4 + field] == GOOD[field]
        assert state[4 + len(MEASUREMENT_FIELDS) + field] == n  # its age
    state, out = c.step(state, bad_meas, REF)  # the fourth: stale
    assert out.fault == (1 << field) | FAULT_STALE and tuple(out[:5]) == (0.0, 0.0, 0.0, 0.0, False)
    assert state[0] == 0.0  # restarted
    fresh, want = c.step(c.initial(), moved, REF)
    state, got = c.step(state, moved, REF)  # the next finite sample controls again, as after balbot_init
    assert got.fault == 0 and tuple(got) == tuple(want) and state[:3] == fresh[:3]


def test_no_finite_value_since_init_is_zero_torque():
    c = _controller()
    meas = (math.nan, *GOOD[1:])
    state, out = c.step(c.initial(), meas, REF)
    assert out.fault == 1 | FAULT_STALE and (out.tau1, out.tau2) == (0.0, 0.0)
    state, out = c.step(state, GOOD, REF)
    assert out.fault == 0 and out.tau1 != 0.0


def test_max_hold_zero_stops_at_the_first_bad_sample():
    c = _controller(max_hold=0)
    state, _ = c.step(c.initial(), GOOD, REF)
    _, out = c.step(state, (*GOOD[:3], math.inf, *GOOD[4:]), REF)
    assert out.fault == 1 << 3 | FAULT_STALE and (out.tau1, out.tau2) == (0.0, 0.0)


def _garbage(rng: np.random.Generator, n: int, huge: float) -> list[float]:
    pool = [math.nan, math.inf, -math.inf, huge, -huge, 0.0]
    return [float(rng.choice(pool)) if rng.random() < 0.3 else float(rng.normal(0, 2)) for _ in range(n)]


def test_the_applied_torque_is_always_finite_and_within_the_limit():
    """Random sequences with NaN, +-Inf and 1e300 in the measurement and the reference."""
    rng = np.random.default_rng(11)
    c = _controller(max_hold=2)
    lim = LAW.robot.tau_max
    seen = {"held": 0, "stale": 0, "nonfinite": 0}
    state = c.initial()
    for _ in range(3000):
        meas = _garbage(rng, 7, 1e300)
        ref = _garbage(rng, 10, 1e300) if rng.random() < 0.2 else REF
        state, out = c.step(state, meas, ref)
        assert all(math.isfinite(v) for v in out[:4]) and all(math.isfinite(v) for v in state)
        assert abs(out.tau1) <= lim and abs(out.tau2) <= lim
        seen["held"] += bool(out.fault & 0x7F)
        seen["stale"] += bool(out.fault & FAULT_STALE)
        seen["nonfinite"] += bool(out.fault & FAULT_NONFINITE)
        if out.fault & (FAULT_STALE | FAULT_NONFINITE):
            assert (out.tau1, out.tau2, out.tau1_requested, out.tau2_requested) == (0.0, 0.0, 0.0, 0.0)
    assert min(seen.values()) > 50, seen
    for _ in range(3):  # and no fault latches: finite samples control again
        state, out = c.step(state, GOOD, REF)
    assert out.fault == 0 and out.tau1 != 0.0


def _fault_sequence(rng: np.random.Generator, n: int, huge: float) -> list[tuple[tuple[float, ...], tuple[float, ...]]]:
    """Measurements along a small random walk with runs of NaN/+-Inf in random fields (some
    longer than max_hold), a few non-finite references and a few huge values."""
    meas = np.array(GOOD)
    out = []
    run_field, run_left = 0, 0
    for _ in range(n):
        meas = meas + rng.normal(0, 0.02, 7)
        m = [float(v) for v in meas]
        if run_left == 0 and rng.random() < 0.15:
            run_field, run_left = int(rng.integers(7)), int(rng.integers(1, 7))
        if run_left:
            m[run_field] = float(rng.choice(BAD))
            run_left -= 1
        if rng.random() < 0.05:
            m[int(rng.integers(7))] = float(rng.choice([huge, -huge]))
        ref = list(REF)
        if rng.random() < 0.03:
            ref[int(rng.integers(10))] = float(rng.choice(BAD))
        out.append((tuple(m), tuple(ref)))
    return out


@pytest.mark.parametrize(("precision", "rtol", "huge"), [("double", 1e-12, 1e300), ("float", 1e-5, 3.0)])
def test_c_and_python_apply_the_same_policy_sample_by_sample(precision, rtol, huge):
    """The same sequence through both: fault bits, sign, step count, held values and ages equal,
    torques within rtol (float: the inputs rounded to float for Python too). In double, 1e300
    overflows the law in both alike (NONFINITE); a float law on huge inputs would only cancel
    its rounding (and a float wrap of a large angle rounds it), so there the large values are 3."""
    _needs_cc()
    cfg = replace(CFG, firmware=replace(CFG.firmware, max_hold=2))
    c = CompiledController(render_c(cfg, precision).files, precision)
    py = SampledController(LAW, cfg.firmware.sample_time, cfg.firmware.velocity_cutoff_hz, 2)
    assert c.initial() == py.initial()
    sc = sp = py.initial()
    faults = set()
    for meas, ref in _fault_sequence(np.random.default_rng(5 if precision == "double" else 6), 1500, huge):
        if precision == "float":
            meas, ref = tuple(float(np.float32(v)) for v in meas), tuple(float(np.float32(v)) for v in ref)
        sc, oc = c.step(sc, meas, ref)
        sp, op = py.step(sp, meas, ref)
        assert oc.fault == op.fault and oc.saturated == op.saturated, (meas, ref, oc, op)
        assert sc[0] == sp[0] and sc[3:] == sp[3:] if precision == "double" else sc[0] == sp[0] and sc[11:] == sp[11:]
        for g, w in zip((*oc[:4], sc[1], sc[2]), (*op[:4], sp[1], sp[2]), strict=True):
            assert abs(g - w) <= rtol * max(abs(w), 1.0), (meas, ref, oc, op)
        faults.add(op.fault)
        sc = sp  # each step from the same state (the float C's filter state rounds)
    kinds = {f & 0x7F for f in faults} | {f & FAULT_STALE for f in faults} | {f & FAULT_NONFINITE for f in faults}
    assert {1 << i for i in range(7)} <= kinds and FAULT_STALE in kinds and FAULT_NONFINITE in kinds, faults


def test_sensor_dropouts_are_seeded_at_their_rate_and_leave_the_noise_alone():
    x0 = scenario_initial_state(CFG, CFG.scenario("line"))
    clean = SensorModel(tilt_noise=0.01, gyro_noise=0.02, encoder_cpr=1024, seed=4)
    lossy = replace(clean, dropout_rate=0.1)
    a, b = Sensors(clean, 0.1, 0.4, 0.01, x0), Sensors(lossy, 0.1, 0.4, 0.01, x0)
    rng = np.random.default_rng(0)
    lost = []
    for _ in range(2000):
        s = x0 + rng.normal(0, 0.01, 8)
        ma, mb = a.measure(s), b.measure(s)
        lost.append([math.isnan(v) for v in mb])
        assert all(math.isnan(vb) or vb == va for va, vb in zip(ma, mb, strict=True))
    lost_ = np.array(lost)
    assert np.all(np.abs(lost_.mean(axis=0) - 0.1) < 4 * math.sqrt(0.1 * 0.9 / 2000))
    np.testing.assert_array_equal(lost_, dropout_draws(lossy, 2000) == 1.0)  # what the batch draws
    assert not np.array_equal(lost_, dropout_draws(replace(lossy, seed=5), 2000) == 1.0)


def test_the_tilt_offset_shifts_the_measured_tilt_only():
    x0 = scenario_initial_state(CFG, CFG.scenario("line"))
    off = math.radians(2.0)
    a = Sensors(SensorModel(encoder_cpr=2048), 0.1, 0.4, 0.01, x0)
    b = Sensors(SensorModel(encoder_cpr=2048, tilt_offset=off), 0.1, 0.4, 0.01, x0)
    rng = np.random.default_rng(1)
    for _ in range(50):
        s = x0 + rng.normal(0, 0.05, 8)
        ma, mb = a.measure(s), b.measure(s)
        assert mb[3] == pytest.approx(ma[3] + off, abs=1e-15)
        assert mb[:3] == pytest.approx(ma[:3], abs=1e-12) and mb[4:] == pytest.approx(ma[4:], abs=1e-12)


@pytest.mark.slow
def test_the_firmware_loop_rides_through_dropouts():
    """5 % of every field lost: the robot balances and tracks, every torque finite."""
    cfg = matrix_config(extra="")
    text = cfg.text.replace("dropout_rate = 0.0 ", "dropout_rate = 0.05", 1)
    lossy = loads_config(text, "lossy.toml", FIRMWARE_TOML.parent)
    assert lossy.sensors.dropout_rate == 0.05
    r, r0 = simulate_scenario(lossy, "line"), simulate_scenario(cfg, "line")
    tau = r.signals[:, [r.signal_names.index("tau1"), r.signal_names.index("tau2")]]
    assert np.all(np.isfinite(r.signals)) and np.all(np.isfinite(tau))
    assert not r.metrics.fell and r.metrics.max_tilt_deg < 1.5 * r0.metrics.max_tilt_deg
    assert r.metrics.final_error < 0.05


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        ("[firmware]\nmax_hold = -1", "firmware.max_hold = -1: expected a whole number >= 0"),
        ("[firmware]\nmax_hold = 5000", "firmware.max_hold = 5000: expected a whole number in [0, 1000]"),
        ("[sensors]\ndropout_rate = 1.5", "sensors.dropout_rate = 1.5: must be in [0, 1]"),
        ("[sensors]\ntilt_offset_deg = 60", "sensors.tilt_offset_deg = 60.0: must be in [-45, 45] deg"),
    ],
)
def test_fault_policy_config_errors(edit, message):
    table, line = edit.split("\n")
    key = line.split("=")[0].strip()
    lines = [s for s in CFG.text.split("\n") if s.split("=")[0].strip() != key]
    at = next(i for i, s in enumerate(lines) if s.split("#")[0].strip() == table)
    text = "\n".join([*lines[: at + 1], line, *lines[at + 1 :]])
    with pytest.raises(ConfigError) as exc:
        loads_config(text, "fw.toml", FIRMWARE_TOML.parent)
    assert message in str(exc.value), str(exc.value)


def test_uncertainty_varies_the_dropout_rate_and_the_tilt_offset():
    text = CFG.text + (
        "\n[uncertainty]\nsamples = 4\n[uncertainty.sensors]\ndropout_rate = { uniform = [0.0, 0.2] }\n"
        "tilt_offset_deg = { uniform = [-2.0, 2.0] }\n"
    )
    cfg = loads_config(text, "u.toml", FIRMWARE_TOML.parent)
    assert cfg.uncertainty.names == ("sensors.dropout_rate", "sensors.tilt_offset_deg")
    _, sensors, _ = plant_models(cfg, cfg.uncertainty.names, [0.15, -1.5])
    assert sensors.dropout_rate == 0.15 and sensors.tilt_offset == pytest.approx(math.radians(-1.5), rel=1e-15)
    assert sensors.encoder_cpr == cfg.sensors.encoder_cpr  # the rest is the config's

"""The exported controller on real microcontroller targets, run instruction by instruction.

An ATmega328P (``avr-gcc -Os``, in simavr) and a Cortex-M4F (``arm-none-eabi-gcc -O2``, QEMU's
STM32F405 with semihosting) run ``balbot_step`` over a sequence recorded from a Python
firmware run of a config with every feature on (yaw and acceleration feedforward, a0,
torque limit, velocity filter, the identification PRBS) and sensor dropouts (NaN fields
through the fault policy), with a heading 10^4 turns out every 25th sample. Every applied torque is compared with the
Python controller's on the same inputs (float: 1e-5 of the torque scale; double on the
M4F: 1e-12), the fault bits exactly, and the step's measured cost must stay within the
table the export's header and ``[firmware] target`` use (:mod:`balbot_cli.config.targets`),
the huge heading costing at most 1.5x the others. A test is skipped, naming the missing
tool, only when that tool is not installed; ``.ci/run`` installs them.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from mcu_targets import TARGETS, Target, build, python_torques, record_sequence, rounded, run, worst_case_config

from balbot_cli.config.targets import MCU_TARGETS
from balbot_cli.export import render_c

CASES = [(t, p) for t in TARGETS for p in t.precisions]
HUGE_EVERY = 25


@cache
def _sequence() -> list:
    return record_sequence(worst_case_config(), "eight", 200, huge_theta_every=HUGE_EVERY)


@pytest.mark.slow
@pytest.mark.parametrize(("target", "precision"), CASES, ids=[f"{t.name}-{p}" for t, p in CASES])
def test_the_target_computes_every_torque_python_computes(tmp_path, target: Target, precision: str):
    missing = target.missing()
    if missing:
        pytest.skip(
            f"{target.name}: not installed: {', '.join(missing)} (apt-get install {' '.join(missing)}; .ci/run does)"
        )
    cfg = worst_case_config()
    seq = rounded(_sequence(), precision)
    want, want_faults = python_torques(cfg, seq)
    b = build(target, render_c(cfg, precision).files, seq, precision, tmp_path)
    assert b.data_bytes == 0  # no globals
    r = run(target, b.elf, precision)
    assert r.tau.shape == want.shape
    assert r.faults == want_faults and sum(1 for f in want_faults if f) > 10  # the fault policy ran on target
    huge = np.array([abs(m[2]) > 1e3 for m, _ in seq])
    scale = float(np.max(np.abs(want)))
    err = np.max(np.abs(r.tau - want), axis=1) / scale
    if precision == "double":
        assert err.max() <= 1e-12, err.max()
    else:  # a float holds a heading of 10^4 turns only to 4e-3 rad: those samples test the cost
        assert err[~huge].max() <= 1e-5, err[~huge].max()
    assert np.all(np.isfinite(r.tau))
    assert r.cost[huge].max() <= 1.5 * r.cost[~huge].max()  # the wrap bounds the trigonometry's cost
    table = MCU_TARGETS[target.name]
    assert r.cost.max() <= table.cost[precision] * 1.02, (r.cost.max(), table.cost[precision])
    if r.ticks_per_instruction is not None:  # SysTick runs at the chip's clock (QEMU's STM32F405: 168 MHz)
        assert r.ticks_per_instruction == pytest.approx(table.clock_hz / 1e9, rel=1e-3)

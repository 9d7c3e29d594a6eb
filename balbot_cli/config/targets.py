"""The microcontrollers the export is measured on, and what one controller step costs there.

The names ``[firmware] target`` accepts, with the measured cost of the controller's step.

``benchmarks/bench_mcu.py`` builds the export of ``examples/firmware.toml`` and of the
same config with every controller feature on for each target, runs each over a recorded
firmware sequence (with sensor dropouts and far-out headings) in the target's emulator
and records the worst step of either: on the ATmega328P in CPU
cycles (simavr is cycle-accurate), on the Cortex-M4F in instructions (QEMU counts them,
one per virtual nanosecond). ``tests/test_mcu.py`` holds every measured step to these
numbers. The export's header quotes them; ``[firmware] target`` makes ``balbot check``
hold the sample period to them.

A Cortex-M executes an instruction in one cycle or more (a divide or square root 14, a
load 2, a taken branch 2-4, flash wait states at high clocks): its step time is taken as
:data:`CORTEX_M_CYCLES_PER_INSTRUCTION` cycles per instruction, an upper estimate (typical
code runs at 1.2-1.6). ``docs/firmware.md`` shows how to measure the step on the board.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

__all__ = ["CORTEX_M_CYCLES_PER_INSTRUCTION", "MCU_TARGETS", "McuTarget", "cost_lines", "describe_step"]

CORTEX_M_CYCLES_PER_INSTRUCTION = 2.0
"""Cycles per instruction assumed for a Cortex-M step time (an upper estimate)."""


@dataclass(frozen=True)
class McuTarget:
    """A benchmarked microcontroller and the cost of the worst controller step on it.

    Attributes
    ----------
    name : str
        ``<chip>@<clock>MHz``, as ``[firmware] target`` names it.
    clock_hz : float
        Core clock, Hz.
    precision : str
        The export it runs: ``float`` (the ATmega328P's double is 32-bit, the M4F's FPU is
        single-precision).
    cost : mapping
        Worst step per export precision, in :attr:`unit`.
    unit : str
        ``cycles`` (counted exactly) or ``instructions``.
    emulator : str
        What measured it.
    """

    name: str
    clock_hz: float
    precision: str
    cost: Mapping[str, float]
    unit: str
    emulator: str

    def step_time(self, precision: str | None = None) -> float:
        """The worst step's time on the chip, s (Cortex-M: at :data:`CORTEX_M_CYCLES_PER_INSTRUCTION`)."""
        n = self.cost[precision or self.precision]
        cycles = n if self.unit == "cycles" else n * CORTEX_M_CYCLES_PER_INSTRUCTION
        return cycles / self.clock_hz


MCU_TARGETS: dict[str, McuTarget] = {
    t.name: t
    for t in (
        McuTarget(
            name="atmega328p@16MHz",
            clock_hz=16e6,
            precision="float",
            cost={"float": 35219.0},
            unit="cycles",
            emulator="simavr",
        ),
        McuTarget(
            name="cortex-m4f@168MHz",
            clock_hz=168e6,
            precision="float",
            cost={"float": 874.0, "double": 21951.0},
            unit="instructions",
            emulator="QEMU netduinoplus2, an STM32F405",
        ),
    )
}
"""The benchmarked targets by name (numbers: ``benchmarks/bench_mcu.py``, every feature on)."""


def cost_lines(precision: str) -> list[str]:
    """The header's lines on the cost of one step on each target that runs ``precision``."""
    out = []
    for t in MCU_TARGETS.values():
        if precision not in t.cost:
            continue
        n = t.cost[precision]
        time = _duration(t.step_time(precision))
        if t.unit == "cycles":
            out.append(f"{t.name}: {n:,.0f} cycles = {time} ({t.emulator})")
        else:
            per = CORTEX_M_CYCLES_PER_INSTRUCTION
            out.append(f"{t.name}: {n:,.0f} instructions, at most {time} at {per:g} cycles each ({t.emulator})")
    return out


def describe_step(t: McuTarget) -> str:
    """``"34,278 cycles = 2.14 ms"``: the worst step of ``t``'s own export, in words."""
    n = t.cost[t.precision]
    time = _duration(t.step_time())
    if t.unit == "cycles":
        return f"{n:,.0f} cycles = {time}"
    return f"{n:,.0f} instructions, at most {time} at {CORTEX_M_CYCLES_PER_INSTRUCTION:g} cycles each"


def _duration(seconds: float) -> str:
    return f"{seconds * 1e3:.3g} ms" if seconds >= 1e-3 else f"{seconds * 1e6:.3g} us"

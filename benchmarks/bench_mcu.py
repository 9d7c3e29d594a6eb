"""Benchmark: the exported controller on microcontrollers: code size, stack, time per step.

Run:  python benchmarks/bench_mcu.py [--samples N] [--markdown]

For each target (ATmega328P at 16 MHz in simavr; Cortex-M4F at 168 MHz in QEMU's
netduinoplus2) and each precision it runs, the export of two configs is built as the
tests build it (``tests/mcu_targets.py``: the controller with the strict flags and
``-fstack-usage``) and run over N samples of a recorded firmware run (its figure-8, with
sensor dropouts and a heading 10^4 turns out every 25th sample):

* ``examples/firmware.toml`` (the paper's law with the yaw feedforward and the filter);
* the same with every controller feature on (acceleration feedforward, a0, tau_max): the
  worst case, the numbers of ``balbot_cli/config/targets.py`` (the header's cost lines and
  ``[firmware] target``).

Printed per row: ``.text`` bytes of ``balbot_controller.o`` (code and constants; the libm
functions it calls come on top, linked once), ``balbot_step``'s stack frame
(``-fstack-usage``, the libm calls' own frames not included), and the step's cost: mean
and worst, in cycles (simavr) or instructions (QEMU), with the time at the chip's clock.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--markdown", action="store_true", help="print the README's table")
    args = ap.parse_args()
    from c_targets import FIRMWARE_TOML
    from mcu_targets import TARGETS, build, record_sequence, rounded, run, worst_case_config

    from balbot_cli.config import load_config
    from balbot_cli.config.targets import CORTEX_M_CYCLES_PER_INSTRUCTION
    from balbot_cli.export import render_c

    example = load_config(FIRMWARE_TOML)
    example_seq = record_sequence(example, "line", args.samples, 25)
    worst = worst_case_config()
    worst_seq = record_sequence(worst, "eight", args.samples, 25)
    rows = []
    for target in TARGETS:
        missing = target.missing()
        if missing:
            print(f"{target.name}: skipped ({', '.join(missing)} not installed)")
            continue
        for precision in target.precisions:
            for label, cfg, seq in (
                ("examples/firmware.toml", example, example_seq),
                ("every feature", worst, worst_seq),
            ):
                with tempfile.TemporaryDirectory() as tmp:
                    s = rounded(seq, precision)
                    b = build(target, render_c(cfg, precision).files, s, precision, Path(tmp))
                    r = run(target, b.elf, precision)
                cost = r.cost
                unit = "cycles" if r.ticks_per_instruction is None else "instr."
                per = 1.0 if r.ticks_per_instruction is None else CORTEX_M_CYCLES_PER_INSTRUCTION
                worst_us = cost.max() * per / target.clock_hz * 1e6
                rows.append((target.name, precision, label, b.text_bytes, b.stack_bytes, cost.mean(), cost.max(),
                             unit, worst_us))  # fmt: skip
    for name in dict.fromkeys(r[0] for r in rows):
        for prec in dict.fromkeys(r[1] for r in rows if r[0] == name):
            worst_cost = max(r[6] for r in rows if r[0] == name and r[1] == prec)
            print(f"# balbot_cli/config/targets.py: {name} {prec} worst step {worst_cost:.0f}")
    if args.markdown:
        print("| target | export | config | code (B) | stack (B) | mean step | worst step | worst time |")
        print("|---|---|---|---:|---:|---:|---:|---:|")
        for name, prec, label, text, stack, mean, mx, unit, us in rows:
            t = f"{us / 1000:.2f} ms" if us >= 1000 else f"{us:.1f} us"
            bound = "" if unit == "cycles" else f" (at {CORTEX_M_CYCLES_PER_INSTRUCTION:g} cycles/instr.)"
            print(f"| {name} | {prec} | {label} | {text} | {stack} | {mean:,.0f} {unit} | {mx:,.0f} {unit} | "
                  f"{t}{bound} |")  # fmt: skip
        return
    print(f"{'target':20s} {'export':6s} {'config':22s} {'code B':>7s} {'stack B':>7s} {'mean':>9s} {'worst':>9s}")
    for name, prec, label, text, stack, mean, mx, unit, us in rows:
        print(f"{name:20s} {prec:6s} {label:22s} {text:7d} {stack:7d} {mean:9,.0f} {mx:9,.0f} {unit:7s} {us:9.1f} us")


if __name__ == "__main__":
    main()

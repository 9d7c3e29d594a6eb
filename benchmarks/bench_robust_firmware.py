"""Benchmark of ``balbot robust`` on a ``[firmware]`` config: the cost per sample.

With ``[firmware]`` each sample runs the firmware-faithful single-run simulator (the
batch engine models the continuous loop only) and, when the requirements have loop
limits, the exact analysis of its sampled loops at its own delay. This times both
parts over 20 samples of ``examples/firmware.toml`` (its two 20 s scenarios), varying
the mass, the motor's torque constant and the delay, and scales to 1000 samples.

Run:  python benchmarks/bench_robust_firmware.py [--samples N]

Figure recorded behind ``balbot_cli/pipeline/robust.py``: the exact analysis of one
sample's sampled loops takes about 0.2 s.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

UNCERTAINTY = """
[uncertainty]
samples = {n}
seed = 1
m0 = "20%"
[uncertainty.motor]
kt = "10%"
[uncertainty.firmware]
delay = {{ uniform = [0.0, 0.006] }}
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=20)
    args = ap.parse_args()
    cpu = platform.processor() or platform.machine()
    print(f"machine: {cpu}, {os.cpu_count()} cores, python {platform.python_version()}")
    print(f"load average at start: {os.getloadavg()[0]:.2f}")

    from balbot_cli.config import loads_config
    from balbot_cli.pipeline.robust import run_robust

    text = (ROOT / "examples" / "firmware.toml").read_text() + UNCERTAINTY.format(n=args.samples)
    cfg = loads_config(text, "firmware+uncertainty.toml")
    t0 = time.perf_counter()
    run = run_robust(cfg, region=False)
    wall = time.perf_counter() - t0
    n, scen = run.samples, len(cfg.scenarios)
    sim, margins = run.timings["simulation"], run.timings["margins"]
    print(
        f"{n} samples x {scen} scenarios (20 s each, firmware-faithful): {wall:.2f} s wall; "
        f"simulation {sim / n:.3f} s/sample ({sim / (n * scen):.3f} s per run), "
        f"margins incl. the sampled loops {margins / n:.3f} s/sample; "
        f"1000 samples would take {1000 * wall / n:.0f} s on one core"
    )
    print(f"load average at the end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()

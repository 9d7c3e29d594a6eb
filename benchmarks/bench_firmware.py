"""Benchmark: the firmware-faithful 20 s circle at 100 Hz, as a ratio to the continuous run.

Run:  python benchmarks/bench_firmware.py [--repeat N]

Three firmware runs of examples/firmware.toml's circle (Ts = 10 ms, delay 2 ms): exact
sensors without a motor model; the whole firmware model (odometry from 2048-count encoders,
IMU noise, velocity filter, motor line); and the compiled C controller in that loop (when a
C compiler is installed). Each is timed as the best of N and divided by the ideal
continuous run of the same scenario (solve_ivp DOP853 with sgn(d_v) events, same
tolerances).
"""

from __future__ import annotations

import argparse
import platform
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def best_of(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    from balbot_cli.config import load_config
    from balbot_cli.pipeline import simulate_scenario

    cfg = load_config(ROOT / "examples" / "firmware.toml")
    bare = replace(cfg, sensors=None, motor=None)
    simulate_scenario(cfg, "circle")  # warm the caches (imports, constants)
    tc, cont = best_of(lambda: simulate_scenario(cfg, "circle", ideal=True), args.repeat)
    rows = [("ideal continuous loop", tc, cont)]
    rows.append(("firmware loop, exact sensors", *best_of(lambda: simulate_scenario(bare, "circle"), args.repeat)))
    rows.append(("firmware loop, full model", *best_of(lambda: simulate_scenario(cfg, "circle"), args.repeat)))
    try:
        from balbot_cli.export import CompiledController, render_c

        c = CompiledController(render_c(cfg).files)
        tf, res = best_of(lambda: simulate_scenario(cfg, "circle", controller=c), args.repeat)
        rows.append(("firmware loop, C controller", tf, res))
    except Exception as exc:  # no compiler: the Python rows still stand
        print(f"(C controller not timed: {exc})")
    print(f"machine: {platform.machine()} {platform.processor() or ''} python {platform.python_version()}")
    print(f"scenario circle, 20 s, Ts = {cfg.firmware.sample_time:g} s, delay {cfg.firmware.delay:g} s")
    for label, t, res in rows:
        print(f"{label:30s} {t * 1e3:8.1f} ms  {t / tc:5.2f} x continuous  ({res.nfev} rhs evaluations)")


if __name__ == "__main__":
    main()

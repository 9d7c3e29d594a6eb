"""Benchmark: the whole `balbot check` on the example config (design, analysis, scenarios, gate).

Run:  python benchmarks/bench_check.py [--repeat N]

Times the command end to end in a fresh process (imports included, as CI sees it),
and the pipeline alone in this process.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    config = ROOT / "examples" / "robot.toml"
    cmd = [sys.executable, "-m", "balbot_cli", "check", "--config", str(config)]
    walls = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        walls.append(time.perf_counter() - t0)
        if proc.returncode not in (0, 1):
            sys.exit(f"balbot check failed: {proc.stderr}")

    from balbot_cli.config import load_config

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the CLI (before numpy is imported)
    from balbot_cli.gate.requirements import evaluate
    from balbot_cli.pipeline import run_pipeline, summarize

    cfg = load_config(config)
    run_pipeline(cfg, loci=False)  # warm-up (imports)
    inner = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        s = summarize(run_pipeline(cfg, loci=False))
        evaluate(cfg.requirements, cfg.scenarios, s)
        inner.append(time.perf_counter() - t0)
    print(f"machine: {platform.machine()} {platform.processor() or ''}, python {platform.python_version()}")
    print(f"balbot check (fresh process, imports included): best {min(walls):.2f} s of {args.repeat}")
    print(f"pipeline + requirement evaluation (warm):       best {min(inner):.2f} s of {args.repeat}")


if __name__ == "__main__":
    main()

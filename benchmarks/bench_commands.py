"""Benchmark: the everyday commands against the imports they are measured by.

Run:  python benchmarks/bench_commands.py [--repeat N] [--config FILE]

Each command runs in a fresh interpreter (imports included, as a user or CI sees it),
``--repeat`` times, round-robin so that a change in the machine's load hits all of them
alike; the median wall time is reported, with the ratio to its reference:

=====================  =============================  ======
command                reference                      target
=====================  =============================  ======
``balbot check``       ``python -c "import control"``  0.7x
``balbot analyze``     ``python -c "import control"``  0.7x
``balbot report``      ``python -c "import control"``  2x
``balbot --help``      ``python -c "import typer"``    3x
=====================  =============================  ======

The report is written to a temporary folder with ``SOURCE_DATE_EPOCH`` set. Exit status 0
when every target holds, 1 otherwise (a benchmark, not a test: the numbers depend on the
machine and its load; the ratios much less).

Figure recorded behind ``balbot_cli/analysis/rootlocus.py`` (the root-locus branches and
python-control imported only when something reads them): importing python-control takes
about 1 s.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def cpu_model() -> str:
    """The CPU model name (Linux ``/proc/cpuinfo``; elsewhere :func:`platform.processor`)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def usable_cores() -> int:
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def run_once(cmd: list[str], env: dict[str, str]) -> tuple[float, float]:
    """Wall time and CPU time (user + system, the process and its children) of one run, s.

    The exit status must be 0 or 1 (1: a requirement failed, still a complete run).
    """
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, env=env, check=False)
    t = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode not in (0, 1):
        sys.exit(f"{' '.join(cmd)} failed (exit {proc.returncode}): {proc.stderr.decode(errors='replace')}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return t, cpu


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7, help="runs of each command (default 7)")
    ap.add_argument("--config", type=Path, default=None, help="balbot.toml (default: the built-in example)")
    args = ap.parse_args()
    py = sys.executable
    balbot = [py, "-m", "balbot_cli"]
    cfg = [] if args.config is None else ["--config", str(args.config)]
    env = {**os.environ, "SOURCE_DATE_EPOCH": "1700000000"}
    with tempfile.TemporaryDirectory() as tmp:
        out = str(Path(tmp) / "report.html")
        commands: dict[str, list[str]] = {
            'python -c "import control"': [py, "-c", "import control"],
            'python -c "import typer"': [py, "-c", "import typer"],
            "balbot check": [*balbot, "check", *cfg],
            "balbot analyze": [*balbot, "analyze", *cfg],
            "balbot report": [*balbot, "report", *cfg, "--out", out],
            "balbot --help": [*balbot, "--help"],
        }
        for cmd in commands.values():  # warm the file-system cache and .pyc files
            run_once(cmd, env)
        times: dict[str, list[float]] = {name: [] for name in commands}
        cpus: dict[str, list[float]] = {name: [] for name in commands}
        for _ in range(args.repeat):
            for name, cmd in commands.items():
                t, cpu = run_once(cmd, env)
                times[name].append(t)
                cpus[name].append(cpu)
    med = {name: statistics.median(ts) for name, ts in times.items()}
    med_cpu = {name: statistics.median(ts) for name, ts in cpus.items()}

    print(f"machine: {cpu_model()}, {usable_cores()} cores (os.cpu_count() = {os.cpu_count()})")
    print(f"python {platform.python_version()} ({platform.python_implementation()}), {platform.platform()}")
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    if load is not None:
        print(f"load average after the run: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    print(f"median of {args.repeat} fresh processes each, run round-robin")
    print()
    w = max(len(n) for n in commands)
    print(f"{'command':<{w}}  {'wall: median':>12}  {'min':>7}  {'max':>7}  {'CPU: median':>11}")
    for name, ts in times.items():
        print(f"{name:<{w}}  {med[name]:11.3f}s  {min(ts):6.3f}s  {max(ts):6.3f}s  {med_cpu[name]:10.3f}s")
    print()
    print("ratios of the median wall times (CPU = user + system time of the process and its workers):")
    ctl, typ = med['python -c "import control"'], med['python -c "import typer"']
    targets = (
        ("balbot check", "import control", ctl, 0.7),
        ("balbot analyze", "import control", ctl, 0.7),
        ("balbot report", "import control", ctl, 2.0),
        ("balbot --help", "import typer", typ, 3.0),
    )
    ok = True
    for name, ref_name, ref, limit in targets:
        ratio = med[name] / ref
        ref_cpu = med_cpu[f'python -c "{ref_name}"']
        good = ratio <= limit
        ok &= good
        print(
            f"{name:<{w}}  {ratio:5.2f}x {ref_name:<15} target <= {limit:g}x  {'ok    ' if good else 'MISSED'}"
            f"  (CPU {med_cpu[name] / ref_cpu:5.2f}x)"
        )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

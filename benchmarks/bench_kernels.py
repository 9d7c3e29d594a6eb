"""Benchmark of the compiled kernels: cold compilation and warm speed, beside another revision.

Run:  python benchmarks/bench_kernels.py [--against REV] [--rounds N]

For this tree and, with ``--against``, a git revision of it (exported with ``git archive``
into a temporary folder and put first on ``PYTHONPATH``), in turns (this, other, this,
other, ...) so that a change in the machine's load hits both alike:

1. cold compilation of the batch kernel and of the firmware kernel: a fresh process with an
   empty ``NUMBA_CACHE_DIR`` runs one 1 s circle, and reports the CPU time (user + system,
   what the compilation costs whatever the load) and the wall time of that first call;
2. warm speed on one thread (``NUMBA_NUM_THREADS=1``): CPU seconds of 200 runs of the 20 s
   circle on the batch kernel (best of 3), and the runs' ``nfev`` and RMS error, which must
   agree between the revisions.

Medians over the rounds; the load (``os.getloadavg``) before and after. A benchmark, not a
test: the figures depend on the machine and its load, the ratios much less.

Figures recorded behind the kernels' structure (``simulation/_stepper.py``, ``_batch_kernel.py``,
``_firmware_kernel.py``, ``batch.run_rows``), measured with ``--against`` on the 2-core machine
(two rounds, load about 2.5-3): cold compilation, batch kernel 12.2 s CPU before, 6.5 s
after; firmware kernel 15.2 s before, 6.6 s after (12.6 s and 14.8 s before on the idle
machine); warm speed 0.628 s before, 0.654 s after, nfev and RMS error equal. Where the cold time went
before (numba's compile events and its code libraries, batch kernel, about 12 s): numba
compiles each compiled function into a code library of its own, links into it the
libraries of everything it calls, optimises the whole (LLVM O3) and emits its machine code,
so a chain of thin layers compiled the code below it once per layer (the reference's code
about 14 times); the prange loop added four more copies of the whole kernel (its body,
two wrappers, the kernel), about 2.5 s; every helper had a CPython and a cfunc wrapper
compiled for nothing; the firmware kernel's slice assignment ``final[:] = x`` compiled
numba's shape-error message with its string formatting (about 1.5 s); literal arguments
compiled ``finish`` and ``measure_core`` twice. Type inference was under 1 s throughout,
LLVM (optimisation and machine code) about 7 s. Step by step (one process each, batch /
firmware kernel, s CPU): 12 / 14.8; thin layers inlined before typing 10.2 / 13.5; no slice
assignment, no literal arguments 10.2 / 10.6; helpers without wrappers 9.4 / 9.3; kernels
without cfunc wrapper 9.0 / 8.4; serial kernels 7.3 / 6.5. A serial kernel passing its
arrays as they are ran 25 % slower than the prange one: every call passing an array on
counted its references atomically (perf: a third of the time in the atomic increment),
while prange hands its body arrays without a reference count; ``_stepper.borrowed``
passes such views and the speed is back.
Not taken: ``NUMBA_OPT=1`` (cold 0.7 s less, warm 15 % faster, but a process-wide setting);
``error_model="numpy"`` (0.7 s less, but a division by zero would give inf, not raise as
the Python engine does); inlining everything before typing (45 s).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

COLD = """
import json, os, sys, time
import numpy as np
from balbot_cli.config import load_config
from balbot_cli.pipeline import law_from_config
from balbot_cli.simulation.batch import ReferenceSpec, simulate_batch
cfg = load_config(None); law = law_from_config(cfg); sc = cfg.scenario("circle")
spec = ReferenceSpec(kind=sc.reference, options=sc.options)
c0, w0 = time.process_time(), time.perf_counter()
if sys.argv[1] == "batch":
    simulate_batch(laws=[law], reference=spec, x0=np.zeros((1, 8)), duration=1.0, settings=cfg.simulation)
else:
    from balbot_cli.simulation.firmware import FirmwareSettings
    from balbot_cli.simulation.firmware_batch import simulate_firmware_batch
    simulate_firmware_batch(laws=[law], reference=spec, x0=np.zeros((1, 8)), duration=1.0,
                            settings=cfg.simulation, firmware=FirmwareSettings(sample_time=0.01))
print(json.dumps({"cpu": time.process_time() - c0, "wall": time.perf_counter() - w0}))
"""

WARM = """
import json, time
import numpy as np
from balbot_cli.config import load_config
from balbot_cli.pipeline import law_from_config
from balbot_cli.simulation.batch import ReferenceSpec, simulate_batch
cfg = load_config(None); law = law_from_config(cfg); sc = cfg.scenario("circle")
spec = ReferenceSpec(kind=sc.reference, options=sc.options)
run = lambda n: simulate_batch(laws=[law] * n, reference=spec, x0=np.zeros((n, 8)), duration=20.0,
                               settings=cfg.simulation)
run(1)
best = float("inf")
for _ in range(3):
    c0 = time.process_time(); r = run(200); best = min(best, time.process_time() - c0)
print(json.dumps({"cpu": best, "nfev": float(r.table[0, r.columns.index("nfev")]),
                  "rms": float(r.table[0, r.columns.index("rms_error")])}))
"""


def export_revision(rev: str, folder: Path) -> Path:
    """The package of revision ``rev`` exported into ``folder`` (``git archive``)."""
    archive = folder / "rev.tar"
    with archive.open("wb") as fh:
        subprocess.run(["git", "-C", str(ROOT), "archive", rev], check=True, stdout=fh)
    with tarfile.open(archive) as tar:
        tar.extractall(folder / "src", filter="data")
    return folder / "src"


def run(code: str, arg: str, pythonpath: Path | None, cache: str, threads: str | None = None) -> dict[str, float]:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache}
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
    if threads is not None:
        env["NUMBA_NUM_THREADS"] = threads
    # run in the tree itself: ``python -c`` puts the working folder first on sys.path, before PYTHONPATH
    cwd = ROOT if pythonpath is None else pythonpath
    out = subprocess.run(
        [sys.executable, "-c", code, arg], capture_output=True, text=True, env=env, check=True, cwd=cwd
    )
    result: dict[str, float] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", default=None, help="a git revision to compare with (e.g. main)")
    ap.add_argument("--rounds", type=int, default=2, help="rounds of each measurement (default 2)")
    args = ap.parse_args()
    print(f"load before: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    with tempfile.TemporaryDirectory() as tmp:
        trees: dict[str, Path | None] = {"this": None}
        if args.against:
            trees[args.against] = export_revision(args.against, Path(tmp))
        figures: dict[tuple[str, str], list[dict[str, float]]] = {}
        for r in range(args.rounds):
            for name, path in trees.items():
                for kernel in ("batch", "firmware"):
                    cache = tempfile.mkdtemp(dir=tmp)  # empty: a cold compilation
                    figures.setdefault((name, kernel), []).append(run(COLD, kernel, path, cache))
                warm_cache = str(Path(tmp) / f"warm-{name}")
                figures.setdefault((name, "warm"), []).append(run(WARM, "", path, warm_cache, threads="1"))
            print(f"round {r + 1} done, load {os.getloadavg()[0]:.2f}")
        for kernel in ("batch", "firmware"):
            for name in trees:
                rows = figures[(name, kernel)]
                cpu = statistics.median(x["cpu"] for x in rows)
                wall = statistics.median(x["wall"] for x in rows)
                print(f"1. cold compile, {kernel} kernel, {name}: CPU {cpu:.1f} s, wall {wall:.1f} s")
        for name in trees:
            rows = figures[(name, "warm")]
            cpu = statistics.median(x["cpu"] for x in rows)
            print(f"2. warm, 200 x 20 s circle, one thread, {name}: CPU {cpu:.3f} s "
                  f"(nfev {rows[0]['nfev']:.0f}, rms error {rows[0]['rms']:.12g} m)")  # fmt: skip
    print(f"load after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Evaluations per second of ``balbot tune`` (the search only, start and confirmation excluded).

Run: ``python benchmarks/bench_tune.py [budget] [workers] [case ...]`` (defaults 100, 2 and
every case). Cases on the default robot with its two 20 s scenarios and its requirements:

* ``batch, no loop limits``: the margin requirements removed, scenarios on the compiled
  batch engine (the first run compiles or loads numba's cache: a warm-up run comes first);
* ``batch, with loop limits``: the default requirements (margins for every candidate that
  passes the scenario checks);
* ``single``: the scenarios on the solve_ivp single run, no loop limits;
* ``--robust``: no loop limits, every nominally feasible candidate also judged on 20
  ``[uncertainty]`` samples (m0 20 %, l 10 %; the line says how many were swept);

* ``firmware``: ``examples/firmware.toml`` (its ``[firmware]``, ``[sensors]`` and
  ``[motor]``, its requirements with the sampled loops), the scenarios as the firmware
  runs them: on the compiled firmware kernel (the one ``balbot robust`` runs, ``budget``
  evaluations) and, as before, on the Python firmware loop one candidate at a time
  (``engine="single"``, ``budget // 5`` evaluations);

the batch and robust cases again on a local Dask cluster of ``workers`` processes
(``--workers``; skipped without the ``distributed`` extra), each checked to give the
in-process search bit for bit. The cluster is started (and its workers warmed up) before
the timing.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import Any

from balbot_cli.config import default_config_text, loads_config
from balbot_cli.tune.search import TuneResult, tune

_LOOP_KEYS = (
    "min_phase_margin_deg",
    "min_gain_margin_db",
    "min_disk_margin",
    "min_delay_margin_s",
    "max_sensitivity_db",
)
_UNCERTAINTY = '\n[uncertainty]\nsamples = 20\nseed = 1\nm0 = "20%"\nl = "10%"\n'


def _without_loop_limits(text: str) -> str:
    return "\n".join(line for line in text.splitlines() if not line.startswith(_LOOP_KEYS)) + "\n"


def _line(name: str, r: TuneResult, total: float) -> None:
    swept = ""
    if r.best.robust is not None:  # tier 0 of the robust encoding: fitness below 2 (N + 1)
        n = r.best.robust[1]
        swept = f", {sum(f < 2 * (n + 1) for f in r.fitnesses)} swept"
    print(
        f"{name:<40} {r.evaluations:4d} evaluations  {r.evals_per_s:8.2f} per s  "
        f"(search {r.elapsed:.2f} s, with start and confirmation {total:.2f} s; "
        f"best {'passes' if r.best.passed else 'fails'}, J = {r.best.objective:.4g}{swept})",
        flush=True,
    )


def _run(name: str, cfg: Any, **kw: Any) -> TuneResult:
    t0 = time.perf_counter()
    r = tune(cfg, seed=0, **kw)
    _line(name, r, time.perf_counter() - t0)
    return r


def main() -> None:
    budget = int(sys.argv[1]) if len(sys.argv) > 1 else 100
    workers = int(sys.argv[2]) if len(sys.argv) > 2 else 2
    cases = set(sys.argv[3:]) or {"batch", "single", "robust", "firmware", "dask"}
    print(f"cpus {os.cpu_count()}, load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if "firmware" in cases:
        fw = Path(__file__).resolve().parents[1] / "examples" / "firmware.toml"
        firmware = loads_config(fw.read_text(encoding="utf-8"), str(fw), fw.parent)
        tune(firmware, budget=2, seed=0)  # warm-up: the firmware kernel's compile or cache load
        fast = _run("firmware, compiled firmware kernel", firmware, budget=budget)
        slow = _run("firmware, before: Python loop (single)", firmware, budget=max(10, budget // 5), engine="single")
        print(f"{'':<40} speed-up {fast.evals_per_s / slow.evals_per_s:.1f}x", flush=True)
    if not cases - {"firmware"}:
        print(f"load average after {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        return
    text = default_config_text()
    plain = loads_config(_without_loop_limits(text))
    full = loads_config(text)
    robust = loads_config(_without_loop_limits(text) + _UNCERTAINTY)
    tune(plain, budget=5, seed=0)  # warm-up: numba's compile or cache load
    local = {
        "plain": _run("batch, no loop limits", plain, budget=budget),
        "full": _run("batch, with loop limits", full, budget=budget),
    }
    _run("single (solve_ivp)", plain, budget=max(10, budget // 5), engine="single")
    local["robust"] = _run("--robust (20 samples)", robust, budget=budget, robust=True)
    try:
        import distributed  # noqa: F401
    except ImportError:  # pragma: no cover - the extra is missing
        print("(no distributed extra: Dask cases skipped)")
        return
    from balbot_cli.pipeline.executor import dask_executor

    with dask_executor(workers=workers) as ex:
        tune(plain, budget=5, seed=0, executor=ex)  # warm up the workers
        for key, name, cfg, kw in (
            ("plain", "batch, no loop limits", plain, {"budget": budget}),
            ("full", "batch, with loop limits", full, {"budget": budget}),
            ("robust", "--robust (20 samples)", robust, {"budget": budget, "robust": True}),
        ):
            r = _run(f"{name}, Dask {workers} workers", cfg, executor=ex, **kw)
            assert r.fitnesses == local[key].fitnesses, f"{name}: Dask and in-process searches differ"
    print(f"load average after {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()

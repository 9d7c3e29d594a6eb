"""Evaluations per second of ``balbot tune`` (the search only, start and confirmation excluded).

Run: ``python benchmarks/bench_tune.py [budget]`` (default 100). Three cases on the
default robot with its two 20 s scenarios and its requirements:

* ``batch, no loop limits``: the margin requirements removed, scenarios on the compiled
  batch engine (the first run compiles or loads numba's cache: a warm-up run comes first);
* ``batch, with loop limits``: the default requirements (margins for every candidate that
  passes the scenario checks);
* ``single``: the scenarios on the solve_ivp single run, no loop limits.
"""

from __future__ import annotations

import sys
import time

from balbot_cli.config import default_config_text, loads_config
from balbot_cli.gate.requirements import evaluate
from balbot_cli.pipeline.tune import tune

_LOOP_KEYS = (
    "min_phase_margin_deg",
    "min_gain_margin_db",
    "min_disk_margin",
    "min_delay_margin_s",
    "max_sensitivity_db",
)


def _without_loop_limits(text: str) -> str:
    return "\n".join(line for line in text.splitlines() if not line.startswith(_LOOP_KEYS)) + "\n"


def main() -> None:
    budget = int(sys.argv[1]) if len(sys.argv) > 1 else 100
    text = default_config_text()
    plain = loads_config(_without_loop_limits(text))
    full = loads_config(text)
    tune(plain, judge=evaluate, budget=5, seed=0)  # warm-up: numba's compile or cache load
    for name, cfg, engine, n in (
        ("batch, no loop limits", plain, "batch", budget),
        ("batch, with loop limits", full, "batch", budget),
        ("single (solve_ivp)", plain, "single", max(10, budget // 5)),
    ):
        t0 = time.perf_counter()
        r = tune(cfg, judge=evaluate, budget=n, seed=0, engine=engine)
        total = time.perf_counter() - t0
        print(
            f"{name:<26} {r.evaluations:4d} evaluations  {r.evals_per_s:8.2f} per s  "
            f"(search {r.elapsed:.2f} s, with start and confirmation {total:.2f} s; "
            f"best {'passes' if r.best.passed else 'fails'}, J = {r.best.objective:.4g})"
        )


if __name__ == "__main__":
    main()

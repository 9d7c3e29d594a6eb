"""Time ``balbot analyze`` on the default config: core analysis, sampled loops, figures.

Run: ``python benchmarks/bench_analyze.py`` (prints one line per stage, best of N).

Figure recorded behind ``balbot_cli.cli.common.import_numerics``: scipy.special's import
parses ~340 docstrings in a hot loop; first imported deep inside the analysis, that cost
``balbot analyze`` ~28,000 mmap/munmap pairs (~0.25 s) on CPython 3.11.
"""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path


def best_of(fn: Callable[[], object], n: int = 5) -> float:
    """Best wall time of ``n`` runs, s."""
    best = float("inf")
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the CLI (before numpy is imported)
    t0 = time.perf_counter()
    from balbot_cli import analysis as an
    from balbot_cli.analysis.rootlocus import locus_branches
    from balbot_cli.config import load_config
    from balbot_cli.pipeline import analyze_config, law_from_config, resolve_gains, tracking_speed

    print(f"import analysis             {time.perf_counter() - t0:8.3f} s")
    cfg = load_config(None)
    law = law_from_config(cfg)
    speed, heading, _ = tracking_speed(cfg)
    print(f"analyze (continuous)        {best_of(lambda: analyze_config(cfg, cascade=False)):8.3f} s")
    print(f"analyze (+ 100 Hz sampled)  {best_of(lambda: analyze_config(cfg, sample_time=0.01, cascade=False)):8.3f} s")
    print(f"cascade linearisation       {best_of(lambda: an.cascade_analysis(law, speed, heading)):8.3f} s")
    gains = resolve_gains(cfg)
    # a new loop each time: a loop keeps its frequency grid and stability boundaries
    print(f"margins (tilt loop)         {best_of(lambda: an.margins(an.tilt_loop(cfg.robot, gains)), 10):8.4f} s")
    print(f"root locus (tilt, pinned)   {best_of(lambda: an.root_locus(an.tilt_loop(cfg.robot, gains)), 10):8.4f} s")
    t0 = time.perf_counter()
    import control  # noqa: F401  (only the root-locus branches need it)

    print(f"import control              {time.perf_counter() - t0:8.3f} s")
    rl = an.root_locus(an.tilt_loop(cfg.robot, gains))
    print(f"root-locus branches (tilt)  {best_of(lambda: locus_branches(rl.loop, rl.gains), 10):8.4f} s")

    from balbot_cli.present.plots_analysis import make_figures, save_figure

    result = analyze_config(cfg, sample_time=0.01)

    def figures() -> None:
        with tempfile.TemporaryDirectory() as d:
            for name, fig in make_figures(result).items():
                save_figure(fig, Path(d) / name)

    print(f"figures (6 PNG)             {best_of(figures, 2):8.3f} s")


if __name__ == "__main__":
    main()

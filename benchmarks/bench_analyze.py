"""Time ``balbot analyze`` on the default config: core analysis, sampled loops, figures.

Run: ``python benchmarks/bench_analyze.py`` (prints one line per stage, best of N).
"""

from __future__ import annotations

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
    t0 = time.perf_counter()
    import control  # noqa: F401  (import cost is part of the command's start-up)

    from balbot_cli import analysis as an
    from balbot_cli.config import load_config
    from balbot_cli.pipeline import resolve_gains

    print(f"import control + analysis   {time.perf_counter() - t0:8.3f} s")
    cfg = load_config(None)
    print(f"analyze (continuous)        {best_of(lambda: an.analyze(cfg, cascade=False)):8.3f} s")
    print(f"analyze (+ 100 Hz sampled)  {best_of(lambda: an.analyze(cfg, sample_time=0.01, cascade=False)):8.3f} s")
    print(f"cascade linearisation       {best_of(lambda: an.cascade_analysis(cfg)):8.3f} s")
    tl = an.tilt_loop(cfg.robot, resolve_gains(cfg))
    print(f"margins (tilt loop)         {best_of(lambda: an.margins(tl), 10):8.4f} s")
    print(f"root locus (tilt, pinned)   {best_of(lambda: an.root_locus(tl), 10):8.4f} s")

    from balbot_cli.plots_analysis import make_figures, save_figure

    result = an.analyze(cfg, sample_time=0.01)

    def figures() -> None:
        with tempfile.TemporaryDirectory() as d:
            for name, fig in make_figures(result).items():
                save_figure(fig, Path(d) / name)

    print(f"figures (6 PNG)             {best_of(figures, 2):8.3f} s")


if __name__ == "__main__":
    main()

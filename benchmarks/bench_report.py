"""Time ``balbot report`` on the example config: the whole command, then stage by stage.

Run: ``python benchmarks/bench_report.py [CONFIG]`` (default ``examples/robot.toml``).
Prints the wall time of the command as a user runs it (a fresh process, best of 3),
then where the time goes inside one process.
"""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def command_time(config: Path, runs: int = 3) -> tuple[float, int]:
    """Best wall time of ``balbot report --config CONFIG`` in a fresh interpreter, and the file size."""
    best, size = float("inf"), 0
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "report.html"
        code = "import sys; from balbot_cli.cli import main; sys.argv = ['balbot', *sys.argv[1:]]; main()"
        env = {**os.environ, "SOURCE_DATE_EPOCH": "1700000000"}
        for _ in range(runs):
            t0 = time.perf_counter()
            subprocess.run(
                [sys.executable, "-c", code, "report", "--config", str(config), "--out", str(out)],
                check=True,
                capture_output=True,
                env=env,
            )
            best = min(best, time.perf_counter() - t0)
            size = out.stat().st_size
    return best, size


def stages(config: Path) -> None:
    """Where the time of one report goes (in this process, modules imported once)."""
    t0 = time.perf_counter()
    from balbot_cli.cli.reporting import environment
    from balbot_cli.config import load_config
    from balbot_cli.gate.verdict import verdict
    from balbot_cli.pipeline import run_pipeline
    from balbot_cli.present.report import build_context, render_figures, render_html

    cfg = load_config(config)
    print(f"  import + load config        {time.perf_counter() - t0:7.3f} s")
    marks: list[tuple[str, float]] = []
    t0 = time.perf_counter()
    result = run_pipeline(cfg, progress=lambda stage: marks.append((stage, time.perf_counter())))
    marks.append(("end", time.perf_counter()))
    for (stage, t), (_, t_next) in itertools.pairwise(marks):
        print(f"  {stage:<27} {t_next - t:7.3f} s")
    t0 = time.perf_counter()
    figures = render_figures(result)
    print(f"  figures ({len(figures)} inline SVG)      {time.perf_counter() - t0:7.3f} s")
    t0 = time.perf_counter()
    html = render_html(build_context(result, verdict(result), environment(cfg.source), figures=figures))
    print(f"  context + templates         {time.perf_counter() - t0:7.3f} s  ({len(html) / 1e6:.2f} MB)")


def main() -> None:
    config = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "examples" / "robot.toml"
    seconds, size = command_time(config)
    print(f"balbot report --config {config}: {seconds:.2f} s (best of 3, fresh process), {size / 1e6:.2f} MB")
    print("stages:")
    stages(config)


if __name__ == "__main__":
    main()

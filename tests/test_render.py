"""Drawing the figures (``present/render.py``): one layout pass, and the figure workers.

``savefig_bytes`` draws a figure that keeps constrained layout in one layout pass and gives
the bytes of matplotlib's ``savefig``. The figure workers give the results drawn in this
process, hand a batch over early and take back what they had not begun, fail in one line
(a raising renderer, a dying worker), end with their block and never outlive their parent;
``balbot report`` drawing with them writes the same markup, and a figure that cannot be
drawn is one line, exit 2, nothing written.
"""

from __future__ import annotations

import io
import multiprocessing
import os
import subprocess
import sys

import matplotlib
import numpy as np
import pytest
from typer.testing import CliRunner

from balbot_cli.cli import app
from balbot_cli.config import load_config
from balbot_cli.pipeline import run_pipeline
from balbot_cli.present import render
from balbot_cli.present.render import FigureError, FigureWorkers, Job, run_jobs, savefig_bytes

runner = CliRunner()


@pytest.fixture(scope="module")
def cfg():
    return load_config(None)


def _plain(fig, fmt: str, **kw) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, **kw)
    return buf.getvalue()


@pytest.mark.slow
@pytest.mark.parametrize(("fmt", "which"), [("svg", "histograms"), ("svg", "region"), ("png", "scatter")])
def test_one_layout_pass_draws_the_same_bytes(fmt, which):
    """The robustness figures keep constrained layout (a legend below the axes, a grid of panels)."""
    from balbot_cli.present.plots_robust import failure_scatter_figure, metric_histograms_figure, region_figure
    from balbot_cli.present.report import SVG_HASHSALT

    rng = np.random.default_rng(3)
    x, y = rng.normal(size=200), rng.normal(size=200)

    def make():
        if which == "histograms":
            return metric_histograms_figure([("max tilt", 10 + x, 12.0, "deg"), ("PM", 50 + y, None, "deg")] * 2)
        if which == "region":
            grid = np.linspace(-20, 20, 9)
            return region_figure(grid, 2 * grid, np.abs(grid)[None, :] < np.abs(grid)[:, None] + 5, 12.5, "2 N m")
        return failure_scatter_figure(x, y, x + y > 1, "m0 in kg", "l in m")

    meta = {"Software": None} if fmt == "png" else {"Date": None, "Creator": None}
    with matplotlib.rc_context({"svg.hashsalt": SVG_HASHSALT, "svg.fonttype": "path", "savefig.dpi": 100}):
        assert make().get_layout_engine() is not None
        fast = savefig_bytes(make(), fmt, metadata=meta)
        assert fast == _plain(make(), fmt, metadata=meta)  # constrained layout: two draws there, one here
    assert len(fast) > 10_000


def _square(x: int) -> bytes:
    return str(x * x).encode()


def _fail(x: int) -> bytes:
    raise RuntimeError(f"renderer on fire {x}")


def _die(x: int) -> bytes:
    os._exit(3)


def test_figure_workers_same_results_one_line_failures_and_no_leftovers():
    jobs = [Job(f"k{i}", _square, (i,), pin=0 if i == 3 else None) for i in range(8)]
    with FigureWorkers([(), ()]) as workers:
        assert workers.size == 2
        assert workers.run(jobs) == run_jobs(jobs) == {f"k{i}": str(i * i).encode() for i in range(8)}
        procs = list(workers._procs)
        assert all(p.is_alive() for p in procs)
    assert not any(p.is_alive() for p in procs)
    with pytest.raises(FigureError, match=r"^cannot draw the figure bad: RuntimeError: renderer on fire 5$"):
        run_jobs([Job("bad", _fail, (5,))])
    for fn, message in ((_fail, "RuntimeError: renderer on fire 1"), (_die, "its worker process died")):
        with FigureWorkers([()]) as workers:
            procs = list(workers._procs)
            with pytest.raises(FigureError, match=f"^cannot draw the figure bad: {message}$"):
                workers.run([Job("ok", _square, (2,)), Job("bad", fn, (1,))], local=False)
            assert not any(p.is_alive() for p in procs)  # ended on the failure
    assert multiprocessing.active_children() == []


@pytest.mark.slow
def test_report_drawing_failure_is_one_line_exit_2_and_leaves_nothing(tmp_path, monkeypatch):
    """End to end, with the worker processes: a figure that cannot be drawn."""

    def boom(fig, fmt, **kwargs):
        raise RuntimeError("renderer on fire")

    monkeypatch.setattr(render, "savefig_bytes", boom)  # forked workers inherit it
    out = tmp_path / "r.html"
    res = runner.invoke(app, ["report", "--out", str(out)])
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("balbot: error: cannot draw the figure "), res.stderr
    assert lines[0].endswith(": RuntimeError: renderer on fire")
    assert list(tmp_path.iterdir()) == []
    assert multiprocessing.active_children() == []


@pytest.mark.slow
def test_report_figures_drawn_early_by_workers_are_the_bytes_drawn_here(cfg):
    """The analysis figures handed over during the pipeline, the rest shared: the same markup."""
    from balbot_cli.present.report import figure_workers, render_figures, submit_analysis_figures

    with figure_workers(1) as workers:
        res = run_pipeline(cfg, analysed=lambda a: submit_analysis_figures(workers, a))
        early = render_figures(res, "svg", workers)
    here = render_figures(res, "svg")
    assert list(early) == list(here) and len(here) == 6 + 4 * len(res.runs)
    for key, fig in here.items():
        assert str(early[key].markup) == str(fig.markup), key
    assert multiprocessing.active_children() == []


def _where(x: int) -> bytes:
    return f"{x}@{os.getpid()}".encode()


def _slow_where(x: int) -> bytes:
    import time

    time.sleep(1.5)  # the parent sends "trim" within milliseconds of run(): long before this ends
    return _where(x)


@pytest.mark.slow
def test_submitted_batches_are_collected_and_what_was_not_begun_is_given_back():
    """submit() hands a batch over early; run() collects it and takes back the jobs not begun."""
    here = os.getpid()
    batch = [Job("slow", _slow_where, (0,), pin=0)] + [Job(f"b{i}", _where, (i,)) for i in range(1, 5)]
    rest = [Job(f"r{i}", _where, (i,)) for i in range(5, 7)]
    with FigureWorkers([()]) as workers:
        (worker,) = (p.pid for p in workers._procs)
        workers.submit(batch)
        with pytest.raises(FigureError, match="has a batch already"):
            workers.submit(batch[:1])
        out = workers.run(batch + rest)
    assert sorted(out) == sorted(job.key for job in batch + rest)
    where = {k: int(v.decode().split("@")[1]) for k, v in out.items()}
    assert where["slow"] == worker  # pinned: drawn by its worker
    # the worker was busy with "slow" when run() found nothing left to draw here: it gave the
    # rest of its batch back, and this process drew some of it (the worker, once free, the others)
    assert here in [where[f"b{i}"] for i in range(1, 5)]
    assert {k: v.decode().split("@")[0] for k, v in out.items()} == {j.key: str(j.args[0]) for j in batch + rest}
    with FigureWorkers([()]) as workers:
        procs = list(workers._procs)
        workers.submit([Job("ok", _square, (2,), pin=0), Job("bad", _fail, (1,), pin=0)])
        with pytest.raises(FigureError, match=r"^cannot draw the figure bad: RuntimeError: renderer on fire 1$"):
            workers.run([Job("ok", _square, (2,), pin=0), Job("bad", _fail, (1,), pin=0)])
        assert not any(p.is_alive() for p in procs)  # ended on the failure
    assert multiprocessing.active_children() == []


def _length(data: bytes) -> bytes:
    return str(len(data)).encode()


@pytest.mark.slow
def test_submit_returns_at_once_while_the_worker_still_imports(tmp_path, monkeypatch):
    """A batch larger than the pipe's buffer, to a worker busy importing: submit() does not wait."""
    import time

    (tmp_path / "slow_to_import.py").write_text("import time\ntime.sleep(1.5)\n")
    monkeypatch.syspath_prepend(str(tmp_path))  # forked workers inherit it
    big = b"x" * 4_000_000
    with FigureWorkers([("slow_to_import",)]) as workers:
        t0 = time.perf_counter()
        workers.submit([Job("big", _length, (big,))])
        assert time.perf_counter() - t0 < 1.0  # the worker reads it only after its import
        assert workers.run([Job("big", _length, (big,))], local=False) == {"big": b"4000000"}
    assert multiprocessing.active_children() == []


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc and PR_SET_PDEATHSIG")
def test_figure_workers_end_when_their_parent_is_killed():
    import time
    from pathlib import Path

    code = (
        "import os, sys\n"
        "from balbot_cli.present.render import FigureWorkers\n"
        "w = FigureWorkers([()])\n"
        "print(w._procs[0].pid, flush=True)\n"
        "os.kill(os.getpid(), 9)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert out.returncode == -9, out.stderr
    status = Path(f"/proc/{int(out.stdout)}/status")
    for _ in range(100):
        if not status.exists() or "State:\tZ" in status.read_text():
            break  # gone (or a zombie waiting for its new parent to reap it)
        time.sleep(0.05)
    else:
        pytest.fail("the worker outlived its killed parent")

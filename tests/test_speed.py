"""What makes the everyday commands fast keeps them right (issue 12, "Speed").

The timings themselves are a benchmark (benchmarks/bench_commands.py), not a test. Here:
the gate and ``analyze`` never import python-control; the root-locus summaries made
without it agree with python-control's branches; the masked solves at exact poles give
the digits of point-by-point solves; one layout pass draws the same bytes as
``savefig`` (the figures that keep constrained layout); figure workers give the same bytes, fail in one line and never outlive
their block.
"""

from __future__ import annotations

import io
import math
import multiprocessing
import os
import subprocess
import sys

import matplotlib
import numpy as np
import pytest
from typer.testing import CliRunner

from balbot_cli import analysis as an
from balbot_cli.analysis.frequency import _loop_at
from balbot_cli.cli import app
from balbot_cli.config import load_config
from balbot_cli.pipeline import analyze_config, run_pipeline
from balbot_cli.present import render
from balbot_cli.present.render import FigureError, FigureWorkers, Job, run_jobs, savefig_bytes

runner = CliRunner()


@pytest.fixture(scope="module")
def cfg():
    return load_config(None)


@pytest.fixture(scope="module")
def result(cfg):
    return run_pipeline(cfg)


# --------------------------------------------------------------------------- no python-control


@pytest.mark.slow
def test_check_and_analyze_do_not_import_python_control():
    code = (
        "import sys\n"
        "from typer.testing import CliRunner\n"
        "from balbot_cli.cli import app\n"
        "for args in (['check'], ['analyze', '--json', '--sample-time', '0.01']):\n"
        "    r = CliRunner().invoke(app, args)\n"
        "    assert r.exit_code == 0, r.output\n"
        "    print(args, sorted(m for m in ('control', 'matplotlib') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.splitlines() == [
        "['check'] []",
        "['analyze', '--json', '--sample-time', '0.01'] []",
    ], out.stderr


@pytest.mark.slow
def test_check_imports_no_spline_and_never_computes_the_cascade_margins(cfg):
    """The gate reads neither the cascade's broken-loop margins nor (without waypoints) a spline."""
    from balbot_cli.gate.requirements import evaluate_gate
    from balbot_cli.pipeline import summarize

    code = (
        "import sys\n"
        "from typer.testing import CliRunner\n"
        "from balbot_cli.cli import app\n"
        "r = CliRunner().invoke(app, ['check'])\n"
        "assert r.exit_code == 0, r.output\n"
        "print('scipy.interpolate' in sys.modules, 'scipy.integrate' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True"], out.stderr  # solve_ivp yes, CubicSpline no
    res = run_pipeline(cfg, loci=False)
    c = res.analysis.cascade
    evaluate_gate(summarize(res), None)
    assert c.available and "loops" not in c.__dict__  # not computed by the gate
    assert [la.loop.name for la in c.loops] == ["cascade-u1", "cascade-u2"]
    for la, loop in zip(c.loops, c.broken_loops, strict=True):  # on first read: the same analysis
        assert la.loop is loop
        assert la.margins == an.analyze_loop(loop).margins


@pytest.mark.slow
def test_root_locus_summary_without_control_agrees_with_its_branches(cfg):
    """Crossings and stable interval (no python-control) against control.root_locus_map."""
    a = analyze_config(cfg, sample_time=0.01, delay=0.002, cascade=False)
    loops = [an.tilt_loop(cfg.robot, a.gains), an.sampled_loop(an.tilt_loop(cfg.robot, a.gains), 0.01, 0.002)]
    loops.append(an.tilt_gain_loop(cfg.robot, a.gains, "k20"))  # a stable interval with both ends
    for loop in loops:
        rl = an.root_locus(loop)
        assert "loci" not in rl.__dict__  # not computed yet
        branches = rl.loci  # python-control, on first read
        assert branches is rl.loci and branches.shape == (rl.gains.size, loop.order)
        grow = np.abs(branches).max(axis=1) - 1.0 if loop.discrete else branches.real.max(axis=1)
        lo = rl.lower.kappa if rl.lower else 0.0
        hi = rl.upper.kappa if rl.upper else math.inf
        for kappa, g in zip(rl.gains, grow, strict=True):
            if any(abs(kappa - b.kappa) <= 2e-3 * b.kappa for b in rl.crossings):
                continue  # at a crossing the branch sits on the boundary
            assert (g < 0) == (lo < kappa < hi), (loop.name, kappa, g)
        for b in rl.crossings:  # a branch passes through each crossing pole
            i = int(np.argmin(np.abs(rl.gains - b.kappa)))
            assert rl.gains[i] == b.kappa
            assert np.min(np.abs(branches[i] - b.pole)) < 1e-6 * max(1.0, abs(b.pole))


# --------------------------------------------------------------------------- exact poles


@pytest.mark.slow
def test_loop_at_exact_poles_has_the_digits_of_single_solves(cfg, monkeypatch):
    a = analyze_config(cfg, cascade=False, loci=False)
    for loop in (a.tilt.loop, a.yaw.loop):
        w = np.concatenate([[0.0], np.asarray(an.frequency_grid(loop))])  # w = 0 is an open-loop pole
        p = 1j * w
        calls = []
        real_solve = np.linalg.solve

        def counting(*args, real_solve=real_solve, calls=calls):
            calls.append(1)
            return real_solve(*args)

        monkeypatch.setattr(np.linalg, "solve", counting)
        L = _loop_at(loop, p)
        monkeypatch.undo()
        assert len(calls) < 40  # not one per point (4001 points)
        A, b, c = loop.A, loop.B, loop.C.ravel()
        ref = np.empty(p.size, complex)
        for k, pk in enumerate(p):  # the old fallback, point by point
            try:
                ref[k] = np.linalg.solve(pk * np.eye(loop.order) - A, b.astype(complex))[:, 0] @ c
            except np.linalg.LinAlgError:
                ref[k] = complex(math.inf, 0.0)
        assert math.isinf(ref[0].real)
        np.testing.assert_array_equal(L, ref)


# --------------------------------------------------------------------------- drawing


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

"""A drawing job that cannot cross to or from a worker process fails with one line; nothing hangs.

``balbot report`` draws its figures in worker processes (``present/render.py``): the jobs
are pickled to them, the bytes pickled back. A job whose arguments cannot be pickled (a
figure of an object holding a lock, a lambda, an open file) once left the thread that
writes the batch dead and the report waiting for a reply that never came. Each case
runs in a fresh process under a timeout, so that a hang fails the test instead of the
suite.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT_S = 60.0

WORKERS = textwrap.dedent(
    """
    import sys, threading
    from balbot_cli.present.render import FigureError, FigureWorkers, Job

    def draw(x):
        return b"drawn"

    def unpicklable_result(x):
        return threading.Lock()

    case = sys.argv[1]
    jobs = {
        "submit": [Job("analysis/bode_tilt", draw, (threading.Lock(),))],
        "run": [Job("analysis/bode_yaw", draw, (1,)), Job("analysis/nyquist_tilt", draw, (threading.Lock(),))],
        "result": [Job("analysis/nyquist_yaw", unpicklable_result, (1,))],
    }[case]
    with FigureWorkers([[]]) as workers:
        try:
            if case == "submit":
                workers.submit(jobs)
            print(sorted(workers.run(jobs, local=False)))
        except FigureError as exc:
            print(f"FigureError: {exc}")
    """
)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("case", "key"),
    [("submit", "analysis/bode_tilt"), ("run", "analysis/nyquist_tilt"), ("result", "analysis/nyquist_yaw")],
)
def test_a_job_that_cannot_be_pickled_fails_with_one_line(case, key, tmp_path):
    script = tmp_path / "workers.py"
    script.write_text(WORKERS, encoding="utf-8")
    res = subprocess.run(
        [sys.executable, str(script), case], capture_output=True, text=True, timeout=TIMEOUT_S, cwd=ROOT
    )
    assert res.returncode == 0, res.stderr
    (line,) = res.stdout.splitlines()
    assert line.startswith(f"FigureError: cannot draw the figure {key}: ") and "pickle" in line.lower(), line
    assert "Traceback" not in res.stderr, res.stderr  # neither a thread's nor a worker's


REPORT = textwrap.dedent(
    """
    import sys, threading
    import balbot_cli.cli.commands.report as command
    import balbot_cli.present.report_figures as figures
    from balbot_cli.cli.app import app
    from balbot_cli.present.report import figure_workers

    command.figure_workers = lambda: figure_workers(1)  # a worker even on one core
    jobs = figures._analysis_jobs

    def with_a_lock(analysis, fmt):  # an analysis figure whose arguments hold a lock
        first, *rest = jobs(analysis, fmt)
        return [type(first)(first.key, first.fn, (*first.args, threading.Lock()), first.pin), *rest]

    figures._analysis_jobs = with_a_lock
    app(["report", "--out", sys.argv[1]])
    """
)


@pytest.mark.slow
def test_report_with_a_figure_that_cannot_reach_its_worker_exits_2_with_one_line(tmp_path):
    script, out = tmp_path / "report.py", tmp_path / "r.html"
    script.write_text(REPORT, encoding="utf-8")
    res = subprocess.run(
        [sys.executable, str(script), str(out)], capture_output=True, text=True, timeout=TIMEOUT_S, cwd=ROOT
    )
    assert res.returncode == 2, (res.returncode, res.stderr)
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("balbot: error:")]
    assert len(errors) == 1 and "cannot draw the figure analysis/" in errors[0], res.stderr
    assert "Traceback" not in res.stderr, res.stderr
    assert not out.exists()

"""One executor for the robust sweep and the gain search: a Dask cluster gives the in-process results bit for bit.

A two-worker LocalCluster on the loopback interface runs the chunks of a sweep and the
parts of every generation of a search; every sample's rows, every candidate's fitness in
the order of evaluation (``--robust``, so that the workers run sample sweeps too) and the
CLI's JSON equal the in-process ones.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_tune import tune_text
from typer.testing import CliRunner

from balbot_cli.cli.app import app
from balbot_cli.config import default_config_text, loads_config
from balbot_cli.gate.robust_checks import sample_verdicts, samples_csv
from balbot_cli.pipeline.executor import InProcess
from balbot_cli.pipeline.robust import run_robust
from balbot_cli.tune.search import tune

runner = CliRunner()


def test_in_process_maps_in_order_and_reports_each_result():
    seen: list[int] = []
    got = InProcess().map(lambda shared, x: shared * x, 3, [1, 2, 4], seen.append)
    assert got == [3, 6, 12] and seen == got and InProcess().workers == 1


@pytest.mark.slow
def test_dask_cluster_gives_the_in_process_results_bit_for_bit():
    pytest.importorskip("distributed")
    from balbot_cli.pipeline.executor import dask_executor

    text = default_config_text() + '\n[uncertainty]\nsamples = 30\nseed = 9\nm0 = "20%"\nl = { normal = "5%" }\n'
    cfg = loads_config(text, "dask.toml")
    local = run_robust(cfg, chunk=30, region=False)
    tuned = loads_config(tune_text(), "tune-dask.toml")
    searched = tune(tuned, budget=48, seed=1, robust=True, samples=6)
    with dask_executor(workers=2) as remote_ex:
        assert all(addr.startswith("tcp://127.0.0.1:") for addr in remote_ex.client.scheduler_info()["workers"])
        assert remote_ex.workers == 2
        remote = run_robust(cfg, chunk=7, executor=remote_ex, region=False)
        remote_search = tune(tuned, budget=48, seed=1, robust=True, samples=6, executor=remote_ex)
    np.testing.assert_array_equal(remote.values, local.values)
    for name in local.runs:
        assert remote.runs[name].table.tobytes() == local.runs[name].table.tobytes()
    assert remote.margins is not None and local.margins is not None
    assert remote.margins.values.tobytes() == local.margins.values.tobytes()
    assert samples_csv(remote, sample_verdicts(remote)) == samples_csv(local, sample_verdicts(local))
    # the search: 4 parts a generation on the cluster, 1 here; the same candidates, the same fitnesses
    assert len(searched.fitnesses) == 48
    assert sum(f < 2 * (6 + 1) for f in searched.fitnesses) >= 2  # feasible ones, swept on the workers
    assert remote_search.fitnesses == searched.fitnesses
    assert remote_search.history == searched.history
    best, other = remote_search.best, searched.best
    assert best.candidate == other.candidate and best.gains == other.gains
    assert best.robust == other.robust is not None
    assert [c.value for c in best.checks] == [c.value for c in other.checks]


@pytest.mark.slow
def test_cli_workers_gives_the_same_json_bytes(tmp_path):
    pytest.importorskip("distributed")
    f = tmp_path / "robot.toml"
    f.write_text(tune_text(), encoding="utf-8")
    args = ["tune", "--config", str(f), "--budget", "30", "--seed", "1", "--json"]
    a = runner.invoke(app, args)
    b = runner.invoke(app, [*args, "--workers", "2"])
    assert a.exit_code == b.exit_code, (a.output, b.output)
    assert json.loads(a.stdout)["evaluations"] == 30
    assert a.stdout == b.stdout  # the same bytes: no wall-clock time in the result


@pytest.mark.parametrize("command", ["tune", "robust"])
def test_cli_workers_and_scheduler_exclude_each_other(command):
    res = runner.invoke(app, [command, "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"])
    assert res.exit_code == 2 and "give --workers or --scheduler, not both" in res.stderr
    assert res.stderr.count("\n") == 1

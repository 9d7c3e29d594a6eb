"""``balbot tune`` on a two-worker Dask LocalCluster (loopback) equals the in-process search, bit for bit.

Every candidate's fitness, in the order of evaluation, is compared (``TuneResult.fitnesses``),
with ``--robust`` so that the workers run the sample sweeps too; and the CLI's
``--workers 2`` gives the same JSON result as the in-process command.
"""

from __future__ import annotations

import json

import pytest
from test_tune import tune_text
from typer.testing import CliRunner

from balbot_cli.cli.app import app
from balbot_cli.config import loads_config
from balbot_cli.gate.requirements import evaluate
from balbot_cli.tune.judges import RobustCount
from balbot_cli.tune.search import tune

pytest.importorskip("distributed")

runner = CliRunner()


@pytest.mark.slow
def test_dask_cluster_gives_the_in_process_search_bit_for_bit():
    from balbot_cli.tune.dask import dask_client, dask_parts, dask_tune_executor

    cfg = loads_config(tune_text(), "tune-dask.toml")
    count = RobustCount(samples=6)
    local = tune(cfg, judge=evaluate, budget=48, seed=1, robust=count)
    with dask_client(workers=2) as client:
        assert all(addr.startswith("tcp://127.0.0.1:") for addr in client.scheduler_info()["workers"])
        parts = dask_parts(client)
        assert parts == 4
        remote = tune(
            cfg, judge=evaluate, budget=48, seed=1, robust=count, executor=dask_tune_executor(client), parts=parts
        )
    assert len(local.fitnesses) == 48
    assert sum(f < 2 * (6 + 1) for f in local.fitnesses) >= 2  # feasible ones, swept on the workers
    assert remote.fitnesses == local.fitnesses
    assert remote.history == local.history
    assert remote.best.candidate == local.best.candidate and remote.best.gains == local.best.gains
    assert remote.best.robust == local.best.robust is not None
    assert [c.value for c in remote.best.checks] == [c.value for c in local.best.checks]


@pytest.mark.slow
def test_cli_workers_gives_the_same_result(tmp_path):
    f = tmp_path / "robot.toml"
    f.write_text(tune_text(), encoding="utf-8")
    args = ["tune", "--config", str(f), "--budget", "30", "--seed", "1", "--json"]
    a = runner.invoke(app, args)
    b = runner.invoke(app, [*args, "--workers", "2"])
    assert a.exit_code == b.exit_code, (a.output, b.output)
    da, db = json.loads(a.stdout), json.loads(b.stdout)
    for d in (da, db):
        for key in ("elapsed_s", "evals_per_s"):
            d.pop(key)
    assert da == db


def test_cli_workers_and_scheduler_exclude_each_other():
    res = runner.invoke(app, ["tune", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"])
    assert res.exit_code == 2 and "give --workers or --scheduler, not both" in res.stderr
    assert res.stderr.count("\n") == 1

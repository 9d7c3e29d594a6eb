"""The robust sweep on a two-worker Dask LocalCluster (loopback) equals the in-process sweep, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from balbot_cli.config import default_config_text, loads_config
from balbot_cli.gate.robust_checks import sample_verdicts, samples_csv
from balbot_cli.pipeline.robust import run_robust

pytest.importorskip("distributed")


@pytest.mark.slow
def test_dask_cluster_gives_the_in_process_result_bit_for_bit():
    from balbot_cli.pipeline.robust_dask import dask_client, dask_executor

    text = default_config_text() + '\n[uncertainty]\nsamples = 30\nseed = 9\nm0 = "20%"\nl = { normal = "5%" }\n'
    cfg = loads_config(text, "dask.toml")
    local = run_robust(cfg, chunk=30, region=False)
    with dask_client(workers=2) as client:
        assert all(addr.startswith("tcp://127.0.0.1:") for addr in client.scheduler_info()["workers"])
        remote = run_robust(cfg, chunk=7, executor=dask_executor(client), region=False)
    np.testing.assert_array_equal(remote.values, local.values)
    for name in local.runs:
        assert remote.runs[name].table.tobytes() == local.runs[name].table.tobytes()
    assert remote.margins.values.tobytes() == local.margins.values.tobytes()
    assert samples_csv(remote, sample_verdicts(remote)) == samples_csv(local, sample_verdicts(local))

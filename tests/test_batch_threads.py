"""The batch kernels run on threads over chunks of robots (``batch.run_rows``): the result
does not depend on the number of threads or chunks, and every robot is its own run."""

from __future__ import annotations

import numpy as np
import pytest

from balbot_cli.config import load_config
from balbot_cli.pipeline import law_from_config
from balbot_cli.simulation import batch
from balbot_cli.simulation.batch import ReferenceSpec, simulate_batch
from balbot_cli.simulation.firmware import FirmwareSettings
from balbot_cli.simulation.firmware_batch import simulate_firmware_batch
from balbot_cli.simulation.tables import N_STATES


def _case() -> tuple[object, ReferenceSpec, list[object], np.ndarray]:
    cfg = load_config(None)
    law = law_from_config(cfg)
    sc = cfg.scenario("circle")
    x0 = np.zeros((7, N_STATES))
    x0[:, 4] = np.linspace(-0.2, 0.2, 7)  # alpha: seven different robots' starts
    return cfg, ReferenceSpec(kind=sc.reference, options=sc.options), [law] * 7, x0


@pytest.mark.parametrize("firmware", [False, True])
def test_threads_and_chunks_do_not_change_the_result(monkeypatch: pytest.MonkeyPatch, firmware: bool) -> None:
    cfg, spec, laws, x0 = _case()

    def run() -> tuple[np.ndarray, np.ndarray]:
        if firmware:
            r = simulate_firmware_batch(laws=laws, reference=spec, x0=x0, duration=2.0, settings=cfg.simulation,
                                        firmware=FirmwareSettings(sample_time=0.01))  # fmt: skip
        else:
            r = simulate_batch(laws=laws, reference=spec, x0=x0, duration=2.0, settings=cfg.simulation)
        return r.table, r.final_state

    # the threads run_rows uses, set directly (NUMBA_NUM_THREADS is numba's to read once)
    monkeypatch.setattr(batch, "kernel_threads", lambda: 1)
    one = run()
    monkeypatch.setattr(batch, "kernel_threads", lambda: 3)  # 3 threads, 7 chunks of one robot
    many = run()
    for a, b in zip(one, many, strict=True):
        np.testing.assert_array_equal(a, b)
    # each robot alone gives its own row
    for i in (0, 6):
        monkeypatch.setattr(batch, "kernel_threads", lambda: 1)
        if firmware:
            alone = simulate_firmware_batch(laws=laws[:1], reference=spec, x0=x0[i : i + 1], duration=2.0,
                                            settings=cfg.simulation, firmware=FirmwareSettings(sample_time=0.01))  # fmt: skip
        else:
            alone = simulate_batch(laws=laws[:1], reference=spec, x0=x0[i : i + 1], duration=2.0,
                                   settings=cfg.simulation)  # fmt: skip
        np.testing.assert_array_equal(alone.table[0], one[0][i])
    assert not np.array_equal(one[0][0], one[0][6])  # the robots differ: the check above can fail

"""A loop's frequency response on its grid, in batched solves (``analysis.frequency``).

``_loop_at`` evaluates ``C (pI - A)^-1 B`` at every grid point with a few solves of many
right-hand sides, not one per point, and gives the digits of one solve per point; at an
open-loop pole (``w = 0``) it is infinite as the single solve's fallback is.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from balbot_cli import analysis as an
from balbot_cli.analysis.frequency import _loop_at
from balbot_cli.config import load_config
from balbot_cli.pipeline import analyze_config


@pytest.fixture(scope="module")
def cfg():
    return load_config(None)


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

"""The typed result summary: its JSON is the summary balbot has always written, and reads back exactly.

``to_json`` of a fresh summary is compared with the JSON the summary had before it was
typed (its keys in their order, every value), a saved result reads back into the same
object (``from_json(to_json(s)) == s``), and a saved result of an older balbot, which
lacks what later versions added, still loads and is judged.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from balbot_cli.config import load_config
from balbot_cli.gate.requirements import evaluate_gate
from balbot_cli.pipeline import run_pipeline, summarize
from balbot_cli.pipeline.summary_types import LOOP_FIELDS, METRIC_FIELDS, Summary
from balbot_cli.simulation import Metrics

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.usefixtures("memo_pipeline")

LOOP_KEYS = ["stable", *LOOP_FIELDS, "poles", "max_pole_real", "max_growth_rate", "stability_tolerance"]
TOP_KEYS = [
    "format", "balbot_version", "config", "design", "tilt_loop", "yaw_loop", "sample_time", "delay",
    "tilt_loop_sampled", "yaw_loop_sampled", "cascade", "limits", "requirements_defaulted", "scenarios",
]  # fmt: skip


@pytest.fixture(scope="module", params=["robot", pytest.param("firmware", marks=pytest.mark.slow), "robust"])
def summary(request):
    return summarize(run_pipeline(load_config(ROOT / "examples" / f"{request.param}.toml"), loci=False))


def test_the_json_has_its_keys_in_their_order(summary):
    data = summary.to_json()
    firmware = ["firmware"] if summary.firmware is not None else []
    assert list(data) == [*TOP_KEYS, *firmware, "settings"]  # settings: every config setting, last
    assert list(data["tilt_loop"]) == LOOP_KEYS and list(data["yaw_loop"]) == LOOP_KEYS
    for run in data["scenarios"].values():
        assert list(run)[: len(METRIC_FIELDS) + 2] == [
            "max_tilt_deg", "rms_error", "final_error", "settling_time", "peak_torque", "peak_torque_requested",
            "min_v", "saturated_time", "fell", "fell_at", "switches",
        ]  # fmt: skip
        assert list(run)[-5:] == ["status", "fall_deg", "duration", "definition", "engine"]
    assert list(data["design"]) == [
        "k10", "k11", "k20", "poles", "requested_poles", "yaw_k", "yaw_pole", "feedforward", "outer",
        "coefficients", "separation",
    ]  # fmt: skip
    json.dumps(data, allow_nan=False)  # JSON-ready: no inf, no NaN, no tuples left


def test_a_saved_summary_reads_back_exactly(summary):
    text = json.dumps(summary.to_json())
    again = Summary.from_json(json.loads(text), "saved.json")
    assert again == summary
    assert json.dumps(again.to_json()) == text


def test_the_scenario_metrics_are_the_simulations_and_the_figure_schemas():
    assert set(METRIC_FIELDS) <= set(Metrics.__dataclass_fields__)
    assert set(Metrics.__dataclass_fields__) - set(METRIC_FIELDS) == {"fell", "fell_at"}


def test_an_older_saved_result_loads_and_is_judged(summary):
    """What an older balbot did not write (limits, definitions, engines, growth rates, cascade) is optional."""
    data = summary.to_json()
    for key in ("limits", "cascade", "tilt_loop_sampled", "yaw_loop_sampled", "firmware", "requirements_defaulted"):
        data.pop(key, None)
    for loop in ("tilt_loop", "yaw_loop"):
        for key in ("max_growth_rate", "stability_tolerance", "poles"):
            data[loop].pop(key)
    for run in data["scenarios"].values():
        for key in ("definition", "engine", "status", "duration"):
            run.pop(key)
    for key in ("coefficients", "separation", "requested_poles"):
        data["design"].pop(key)
    old = Summary.from_json(data, "old.json")
    assert old.limits is None and old.design.coefficients is None
    gate = evaluate_gate(summary, old)
    assert gate.checks and not gate.loosened  # without limits the candidate's own apply

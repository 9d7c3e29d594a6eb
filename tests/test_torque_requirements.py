"""Torque requirements: `max_torque` is judged on the torque the law asked for, not the clipped one;
`max_saturated_time` limits the time at the limit; both are plotted and reported."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from balbot_cli.cli import app
from balbot_cli.config import loads_config
from balbot_cli.errors import ConfigError
from balbot_cli.pipeline import simulate_scenario

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = (ROOT / "examples" / "robot.toml").read_text()
runner = CliRunner()


def saturating(tau_max=1.2, max_torque=1.3, max_saturated_time="0.0") -> str:
    text = EXAMPLE.replace("# tau_max = 6.0 ", f"tau_max = {tau_max} #")
    text = text.replace("max_torque = 5.0 ", f"max_torque = {max_torque} #")
    return text.replace("# max_saturated_time = 0.0 ", f"max_saturated_time = {max_saturated_time} #")


def test_requested_torque_is_measured_before_clipping():
    cfg = loads_config(saturating(), "sat.toml")
    res = simulate_scenario(cfg, "circle")
    tau = np.column_stack([res.signal("tau1"), res.signal("tau2")])
    req = np.column_stack([res.signal("tau1_requested"), res.signal("tau2_requested")])
    assert np.all(np.abs(tau) <= 1.2 + 1e-15)
    assert np.allclose(np.clip(req, -1.2, 1.2), tau, rtol=0, atol=1e-15)
    assert res.metrics.peak_torque == pytest.approx(1.2)
    assert res.metrics.peak_torque_requested == pytest.approx(float(np.max(np.abs(req))))
    assert res.metrics.peak_torque_requested > 1.3
    sat = np.any(np.abs(req) > 1.2, axis=1)
    assert np.array_equal(res.signal("saturated").astype(bool), sat)
    assert res.metrics.saturated_time == pytest.approx(float(np.sum(sat[:-1] * np.diff(res.t))))


def test_check_fails_max_torque_on_the_request_and_gates_saturated_time(tmp_path):
    cfg = tmp_path / "sat.toml"
    cfg.write_text(saturating())
    r = runner.invoke(app, ["check", "--config", str(cfg), "--json"])
    assert r.exit_code == 1, r.output
    checks = {(c["scope"], c["name"]): c for c in json.loads(r.stdout)["checks"]}
    torque = checks[("scenario:circle", "max_torque")]
    assert not torque["passed"] and torque["value"] > 1.3  # the clip at 1.2 N m does not hide it
    sat = checks[("scenario:circle", "max_saturated_time")]
    assert not sat["passed"] and sat["value"] > 0 and sat["limit"] == 0.0
    cfg.write_text(saturating(tau_max=6.0, max_torque=5.0))
    r = runner.invoke(app, ["check", "--config", str(cfg), "--json"])
    assert r.exit_code == 0, r.output
    checks = {(c["scope"], c["name"]): c for c in json.loads(r.stdout)["checks"]}
    assert checks[("scenario:line", "max_saturated_time")]["passed"]


def test_max_saturated_time_config():
    with pytest.raises(ConfigError, match=r"requirements.max_saturated_time = -1.0: must be >= 0"):
        loads_config(saturating(max_saturated_time="-1"), "x.toml")
    text = saturating(max_saturated_time="0.5").replace(
        "duration = 20.0\n", "duration = 20.0\nrequirements = { max_saturated_time = 2.0 }\n", 1
    )
    cfg = loads_config(text, "x.toml")
    assert [s.limits.get("max_saturated_time") for s in cfg.scenarios] == [2.0, 0.5]


@pytest.mark.slow
def test_torque_figure_shows_requested_and_applied(tmp_path):
    from balbot_cli.present.plots_sim import torque_figure

    res = simulate_scenario(loads_config(saturating(), "sat.toml"), "circle")
    fig = torque_figure(res)
    ax = fig.axes[0]
    labels = [line.get_label() for line in ax.get_lines()]
    assert labels == ["requested by the law", "applied to the wheel"]
    assert np.array_equal(ax.get_lines()[0].get_ydata(), res.signal("tau1_requested"))
    assert np.array_equal(ax.get_lines()[1].get_ydata(), res.signal("tau1"))
    out = tmp_path / "run"
    cfg = tmp_path / "sat.toml"
    cfg.write_text(saturating())
    r = runner.invoke(app, ["simulate", "circle", "--config", str(cfg), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert (out / "torque.png").stat().st_size > 10_000

"""``[firmware] target``: the sample period and the delay held to the measured controller step."""

from __future__ import annotations

import json

import pytest
from c_targets import FIRMWARE_TOML
from typer.testing import CliRunner

from balbot_cli.cli import app
from balbot_cli.config import loads_config
from balbot_cli.config.targets import CORTEX_M_CYCLES_PER_INSTRUCTION, MCU_TARGETS, cost_lines
from balbot_cli.errors import ConfigError
from balbot_cli.export import render_c
from balbot_cli.gate.firmware_target import firmware_target_checks, firmware_target_warnings

runner = CliRunner()


def _config(target: str | None, sample_time: float = 0.01, delay: float = 0.002):
    text = FIRMWARE_TOML.read_text().replace("sample_time = 0.01 ", f"sample_time = {sample_time} ", 1)
    text = text.replace("delay = 0.002 ", f"delay = {delay} ", 1)
    if target is not None:
        text = text.replace("[firmware]\n", f'[firmware]\ntarget = "{target}"\n', 1)
    return text, loads_config(text, "fw.toml", FIRMWARE_TOML.parent)


def test_the_step_times_follow_from_the_measured_costs():
    uno, m4f = MCU_TARGETS["atmega328p@16MHz"], MCU_TARGETS["cortex-m4f@168MHz"]
    assert uno.step_time() == uno.cost["float"] / 16e6  # cycles, counted by simavr
    assert m4f.step_time("double") == m4f.cost["double"] * CORTEX_M_CYCLES_PER_INSTRUCTION / 168e6
    assert 1e-3 < uno.step_time() < 5e-3 and m4f.step_time() < 1e-4
    assert all(name.count("@") == 1 and name.endswith("MHz") for name in MCU_TARGETS)
    assert int(uno.name.split("@")[1][:-3]) * 1e6 == uno.clock_hz


def test_the_header_carries_the_cost_on_each_target():
    _, cfg = _config(None)
    h = render_c(cfg, "float").files["balbot_controller.h"]
    for line in cost_lines("float"):
        assert f" *   {line}\n" in h
    assert "atmega328p@16MHz: 35,219 cycles = 2.2 ms" in h
    assert "atmega328p" not in render_c(cfg, "double").files["balbot_controller.h"]  # refused there


def test_a_step_that_fits_passes_and_a_delay_below_it_warns():
    _, cfg = _config("atmega328p@16MHz")
    assert cfg.firmware.target == "atmega328p@16MHz"
    (c,) = firmware_target_checks(cfg)
    assert c.passed and c.scope == "firmware" and c.limit == 0.01
    assert c.value == MCU_TARGETS["atmega328p@16MHz"].step_time()
    (w,) = firmware_target_warnings(cfg)
    assert "firmware.delay = 0.002 s is below the controller's own step on atmega328p@16MHz" in w
    _, cfg = _config("atmega328p@16MHz", delay=0.003)
    assert firmware_target_warnings(cfg) == []
    _, cfg = _config("cortex-m4f@168MHz")
    assert firmware_target_checks(cfg)[0].passed and firmware_target_warnings(cfg) == []
    _, cfg = _config(None)
    assert firmware_target_checks(cfg) == () and firmware_target_warnings(cfg) == []


def test_a_step_longer_than_the_sample_period_fails():
    _, cfg = _config("atmega328p@16MHz", sample_time=0.002, delay=0.0025)
    (c,) = firmware_target_checks(cfg)
    assert not c.passed and c.value > c.limit == 0.002


def test_an_unknown_target_is_a_config_error():
    with pytest.raises(ConfigError, match=r"firmware.target = 'atmega328@16MHz': expected one of .*did you mean"):
        _config("atmega328@16MHz")


@pytest.mark.slow
def test_check_fails_on_a_step_that_does_not_fit(tmp_path):
    text, _ = _config("atmega328p@16MHz", sample_time=0.002, delay=0.001)
    f = tmp_path / "fast.toml"
    f.write_text(text)
    r = runner.invoke(app, ["check", "--config", str(f), "--json"])
    assert r.exit_code == 1, r.output
    row = next(c for c in json.loads(r.stdout)["checks"] if c["scope"] == "firmware")
    assert row["name"] == "target_step_time" and not row["passed"] and row["limit"] == 0.002
    assert "balbot: warning: " in r.stderr and "is below the controller's own step" in r.stderr

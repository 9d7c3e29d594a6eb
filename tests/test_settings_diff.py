"""Every config key that changes what balbot runs shows in the diff against a baseline.

The keys come from the config reader itself (every name its tables declare), so a key
added to a table is tested without a list to update: each one must be in FULL below (or
be an alternative to one that is, in ALTERNATIVES), and changing it must change a setting
of :func:`~balbot_cli.pipeline.settings.config_settings` that the diff reports.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
import tomlkit
from typer.testing import CliRunner

from balbot_cli.cli import app
from balbot_cli.config import loads_config
from balbot_cli.config.reader import Table
from balbot_cli.gate.diff import settings_diff
from balbot_cli.pipeline.settings import COMPARED_ELSEWHERE, config_settings
from balbot_cli.pipeline.summary_types import DesignSummary, LoopSummary, OuterSummary, Summary

ROOT = Path(__file__).resolve().parents[1]
PLANT_TABLES = ("motor", "sensors", "firmware")  # [uncertainty.<table>]
runner = CliRunner()

FULL = """
[robot]
m0 = 8.0
mw = 0.5
Jx = 0.3
Jy = 0.255
Jz = 0.075
l = 0.3
r = 0.1
b = 0.4
g = 9.81
tau_max = 6.0

[controller.inner]
poles = [-4.0, -6.0, -8.0]
acceleration_feedforward = false

[controller.yaw]
k = 8.0
feedforward = true

[controller.outer]
a1 = 0.5
a2 = 1.0
a3 = 2.0
d0 = 1.0
a0 = 0.0

[simulation]
rtol = 1e-8
atol = 1e-10
method = "DOP853"
fall_deg = 60.0
output_dt = 0.01
engine = "auto"
max_evaluations = 2000000

[analysis]
v0 = 0.0

[firmware]
sample_time = 0.01
delay = 0.002
velocity_cutoff_hz = 20.0
max_hold = 3
target = "cortex-m4f@168MHz"

[firmware.excitation]
amplitude = 0.3
period = 0.05
start = 2.0
stop = 12.0
seed = 1

[sensors]
tilt_noise_deg = 0.1
gyro_noise_dps = 0.2
gyro_bias_dps = 0.0
encoder_cpr = 2048
yaw_rate = "encoders"
seed = 1
dropout_rate = 0.0
tilt_offset_deg = 0.0

[motor]
kt = 0.5
resistance = 1.2
supply_voltage = 24.0

[uncertainty]
samples = 100
seed = 1
m0 = "10%"
mw = "10%"
Jx = "10%"
Jy = { normal = "5%" }
Jz = "10%"
l = "10%"
r = { uniform = [0.098, 0.102] }
b = "10%"
g = "1%"
tau_max = "10%"

[uncertainty.motor]
kt = "10%"
resistance = "10%"
supply_voltage = "10%"

[uncertainty.sensors]
tilt_noise_deg = "10%"
gyro_noise_dps = "10%"
gyro_bias_dps = { uniform = [-0.1, 0.1] }
dropout_rate = { uniform = [0.0, 0.01] }
tilt_offset_deg = { uniform = [-1.0, 1.0] }

[uncertainty.firmware]
delay = "10%"

[robust.region]
tilt_deg = [-40.0, 40.0]
tilt_rate_deg_s = [-200.0, 200.0]
points = [11, 11]
speed = 0.0
duration = 5.0

[scenarios.line]
reference = "line"
speed = 1.0
initial = { x = 0.0, y = 0.5 }
duration = 5.0
"""

ALTERNATIVES = {
    "controller.inner.k10": "the gains instead of the poles (their own test below)",
    "controller.inner.k11": "the gains instead of the poles",
    "controller.inner.k20": "the gains instead of the poles",
    "controller.inner.lqr": "LQR weights instead of the poles",
    "controller.inner.lqr.q": "LQR weights instead of the poles",
    "controller.inner.lqr.r": "LQR weights instead of the poles",
    "analysis.sample_time": "repeats [firmware] sample_time (may not contradict it)",
    "analysis.delay": "repeats [firmware] delay (may not contradict it)",
}

CHANGED = {
    "robot.Jx": 0.31,
    "simulation.method": "RK45",
    "simulation.engine": "scipy",
    "firmware.target": "atmega328p@16MHz",
    "firmware.excitation.period": 0.1,
    "firmware.excitation.start": 1.0,
    "firmware.excitation.stop": 10.0,
    "sensors.yaw_rate": "gyro",
    "sensors.encoder_cpr": 4096,
    "uncertainty.r": {"uniform": [0.097, 0.102]},
    "uncertainty.Jy": {"normal": "6%"},
    "uncertainty.sensors.gyro_bias_dps": {"uniform": [-0.2, 0.1]},
    "uncertainty.sensors.dropout_rate": {"uniform": [0.0, 0.02]},
    "uncertainty.sensors.tilt_offset_deg": {"uniform": [-2.0, 1.0]},
    "robust.region.points": [11, 13],
    "robust.region.tilt_deg": [-30.0, 40.0],
    "robust.region.tilt_rate_deg_s": [-100.0, 200.0],
    "controller.inner.poles": [-4.0, -6.0, -9.0],
}
"""New values where the generic change (numbers x 1.25 or +0.1, whole numbers + 1, flags
flipped, percentages doubled) would not be a valid config."""


def _declared() -> set[str]:
    """Every key the reader's tables declare while reading FULL (the schema)."""
    seen: set[str] = set()
    real = Table.declare

    def declare(self: Table, *names: str) -> Table:
        seen.update(self.key(n) for n in names)
        return real(self, *names)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Table, "declare", declare)
        loads_config(FULL, "full.toml", None)
    return seen


def _leaves(doc: dict, prefix: str = "") -> dict[str, object]:
    out: dict[str, object] = {}
    for k, v in doc.items():
        key = f"{prefix}{k}"
        # a table is walked into; an [uncertainty] key's inline table ({ normal = "5%" }) is one value
        if isinstance(v, dict) and (not key.startswith("uncertainty.") or (key.count(".") == 1 and k in PLANT_TABLES)):
            out.update(_leaves(v, key + "."))
        else:
            out[key] = v
    return out


def _elsewhere(key: str) -> bool:
    return key.split(".")[0] in COMPARED_ELSEWHERE


def _changed(key: str, value: object) -> object:
    if key in CHANGED:
        return CHANGED[key]
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return value + 1
    if isinstance(value, float):
        return value * 1.25 if value else 0.1
    if isinstance(value, str) and value.endswith("%"):
        return f"{2 * float(value[:-1]):g}%"
    raise AssertionError(f"no change for {key} = {value!r}: add it to CHANGED")


def _summary(text: str) -> Summary:
    cfg = loads_config(text, "c.toml", None)
    design = DesignSummary(k10=0, k11=0, k20=0, poles=(), yaw_k=0, yaw_pole=0,
                           outer=OuterSummary(a1=0.5, a2=1.0, a3=2.0, d0=1.0))  # fmt: skip
    return Summary(design=design, tilt_loop=LoopSummary(), yaw_loop=LoopSummary(), settings=config_settings(cfg))


def test_every_declared_key_is_in_the_full_config():
    declared = {k for k in _declared() if not _elsewhere(k)}
    leaves = set(_leaves(tomlkit.parse(FULL).unwrap()))
    tables = {k.rsplit(".", 1)[0] for k in leaves} | {"controller", "firmware", "robust", "uncertainty"}
    missing = declared - leaves - set(ALTERNATIVES) - tables
    assert not missing, f"keys the reader declares that the test does not change: {sorted(missing)}"


def _set(doc: tomlkit.TOMLDocument, key: str, value: object) -> None:
    parts = key.split(".")
    table = doc
    for p in parts[:-1]:
        table = table[p]
    table[parts[-1]] = value


def _keys() -> dict[str, object]:
    return {k: v for k, v in _leaves(tomlkit.parse(FULL).unwrap()).items() if not _elsewhere(k)}


def test_the_full_config_changes_nothing_against_itself():
    assert len(_keys()) > 60
    assert [c for c in settings_diff(_summary(FULL), _summary(FULL)) if c.changed] == []


@pytest.mark.parametrize("key", list(_keys()))
def test_changing_any_key_changes_a_setting_in_the_diff(key):
    value = _keys()[key]
    doc = tomlkit.parse(FULL)
    _set(doc, key, _changed(key, value))
    moved = [c for c in settings_diff(_summary(FULL), _summary(tomlkit.dumps(doc))) if c.changed]
    assert moved, f"{key}: {value!r} -> {_changed(key, value)!r} changes no setting"
    table = {"robust": "region"}.get(key.split(".")[0], key.split(".")[0])
    assert any(c.name.startswith(table + ".") for c in moved), [c.name for c in moved]
    assert all(c.verdict == "changed" for c in moved)


def test_the_law_alternatives_and_absent_tables_are_settings_too():
    base = _summary(FULL)
    gains = FULL.replace("poles = [-4.0, -6.0, -8.0]", "k10 = -17.5\nk11 = -2.9\nk20 = -2.8")
    lqr = FULL.replace("poles = [-4.0, -6.0, -8.0]", "lqr = { q = [100.0, 1.0, 10.0], r = 1.0 }")
    no_motor = FULL[: FULL.index("[motor]")] + FULL[FULL.index("[uncertainty]") :].replace(
        FULL[FULL.index("[uncertainty.motor]") : FULL.index("[uncertainty.sensors]")], ""
    )
    for text, expect in ((gains, "controller.inner.k10"), (lqr, "controller.inner.lqr.q"), (no_motor, "motor.kt")):
        moved = {c.name: c for c in settings_diff(base, _summary(text)) if c.changed}
        assert expect in moved, sorted(moved)
    moved = {c.name: c for c in settings_diff(base, _summary(no_motor)) if c.changed}
    assert moved["motor.kt"].old == 0.5 and moved["motor.kt"].new is None  # the table is gone: its keys are unset


def test_a_tiny_change_of_a_setting_is_a_change():
    """A setting is what the user wrote: any difference counts (a figure's round-off tolerance does not apply)."""
    base = _summary(FULL)
    moved = [c for c in settings_diff(base, _summary(FULL.replace("rtol = 1e-8", "rtol = 1e-9"))) if c.changed]
    assert [c.name for c in moved] == ["simulation.rtol"]


def test_settings_round_trip_through_a_saved_result():
    s = _summary(FULL)
    back = Summary.from_json(json.loads(json.dumps(s.to_json())), "saved.json")
    assert back.settings == s.settings
    assert [c for c in settings_diff(s, back) if c.changed] == []


@pytest.mark.slow
def test_controller_switches_show_in_the_summary_and_the_report(tmp_path):
    """Toggling the acceleration and yaw feedforwards shows in the Markdown diff, and the report shows the law run."""
    example = (ROOT / "examples" / "robot.toml").read_text(encoding="utf-8")
    base = tmp_path / "base.toml"
    base.write_text(example, encoding="utf-8")
    pr = tmp_path / "pr.toml"
    pr.write_text(
        example.replace(
            "poles = [-4.0, -6.0, -8.0]", "poles = [-4.0, -6.0, -8.0]\nacceleration_feedforward = true"
        ).replace("feedforward = true  #", "feedforward = false  #"),
        encoding="utf-8",
    )
    md, html = tmp_path / "s.md", tmp_path / "r.html"
    r = runner.invoke(app, ["check", "-c", str(pr), "--baseline", str(base), "--summary", str(md), "--report",
                            str(html), "--json"])  # fmt: skip
    assert r.exit_code in (0, 1), r.stderr
    changes = {c["name"]: c for c in json.loads(r.stdout)["changes"] if c["group"] == "config"}
    assert changes["controller.inner.acceleration_feedforward"]["new"] is True
    assert changes["controller.yaw.feedforward"]["new"] is False
    summary = md.read_text(encoding="utf-8")
    assert re.search(r"\| config \| controller\.inner\.acceleration_feedforward \| false \| true \|", summary)
    assert re.search(r"\| config \| controller\.yaw\.feedforward \| true \| false \|", summary)
    page = html.read_text(encoding="utf-8")
    assert "controller.inner.acceleration_feedforward" in page and "config settings that changed" in page
    assert "u2 = u_r \u2212 k11 (\u03b1\u2032 \u2212 \u03b1_r\u2032)" in page  # the law that ran
    assert "without the feed-forward of \u03b8\u2033_d" in page
    assert "Constants of the acceleration feedforward" in page

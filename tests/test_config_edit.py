"""Writing values back into a config (``config/edit.py``): only the edited lines change, and balbot loads the result.

The editor is the one of ``design --write``, ``tune --write`` and ``robust --export-sample``,
and of a later ``identify --write`` (``[robot]`` and ``[sensors]`` keys, ``[uncertainty]``
entries): each edit is checked line by line against the original text, and the edited
config is loaded by the config reader itself.
"""

from __future__ import annotations

import difflib
import tomllib
from pathlib import Path

import pytest

from balbot_cli.config import loads_config
from balbot_cli.config.edit import TomlEdit, checked, sample_config_text, with_gains
from balbot_cli.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
TEXT = (ROOT / "examples" / "robot.toml").read_text(encoding="utf-8")


def changed_lines(old: str, new: str) -> tuple[list[str], list[str]]:
    """The lines removed from ``old`` and added in ``new``."""
    diff = list(difflib.unified_diff(old.splitlines(), new.splitlines(), lineterm="", n=0))
    removed = [ln[1:] for ln in diff if ln.startswith("-") and not ln.startswith("---")]
    added = [ln[1:] for ln in diff if ln.startswith("+") and not ln.startswith("+++")]
    return removed, added


def test_identify_style_edits_touch_only_their_lines_and_load():
    """[robot] keys set (their comments kept), a [sensors] table made, [uncertainty] entries as inline tables."""
    edit = TomlEdit(TEXT)
    edit.set("robot", "m0", 8.25, comment="kg, balbot identify")
    edit.set("robot", "Jy", 0.2625)
    edit.set("sensors", "gyro_bias_dps", 0.05, comment="deg/s, balbot identify")
    edit.set("uncertainty", "m0", {"normal": "3%"})
    edit.set("uncertainty", "samples", 50)
    new = edit.text()
    removed, added = changed_lines(TEXT, new)
    assert [ln.split("=")[0].strip() for ln in removed] == ["m0", "Jy"]
    assert added[0].startswith("m0 = 8.25") and added[0].endswith("# kg, body mass (kg, balbot identify)")
    assert added[1].startswith("Jy = 0.2625") and added[1].endswith("# kg m^2, about the axle (tilt)")  # kept
    assert 'm0 = {normal = "3%"}' in added and "samples = 50" in added
    data = tomllib.loads(new)
    assert data["sensors"] == {"gyro_bias_dps": 0.05} and data["uncertainty"]["m0"] == {"normal": "3%"}
    cfg = loads_config(new + "\n[firmware]\nsample_time = 0.01\ndelay = 0.002\n")  # [sensors] needs [firmware]
    assert cfg.robot.m0 == 8.25 and cfg.robot.Jy == 0.2625
    assert cfg.uncertainty is not None and cfg.uncertainty.samples == 50


def test_a_note_replaces_the_last_note_and_keeps_the_users_comment():
    edit = TomlEdit(TEXT)
    edit.set("controller.yaw", "k", 9.0, comment="1/s, balbot tune (seed 0)")
    again = TomlEdit(edit.text())
    again.set("controller.yaw", "k", 9.5, comment="1/s, balbot tune (seed 1)")
    line = next(ln for ln in again.text().splitlines() if ln.startswith("k = "))
    assert line.endswith("# 1/s, yaw-rate gain of eq. (29); the yaw error pole is -k (1/s, balbot tune (seed 1))")
    assert "seed 0" not in again.text()


def test_remove_leaves_the_old_line_readable_and_drop_removes_a_table():
    edit = TomlEdit(TEXT)
    edit.remove("controller.inner", "poles", leave="replaced by hand")
    edit.drop("requirements.regression")
    new = edit.text()
    assert "# replaced by hand: poles = [-4.0, -6.0, -8.0]" in new
    assert "requirements" in tomllib.loads(new) and "regression" not in tomllib.loads(new)["requirements"]
    edit.remove("controller.inner", "nothing")  # nothing to remove: nothing happens
    assert edit.text() == new


def test_checked_refuses_what_balbot_would_reject():
    with pytest.raises(ConfigError, match=r"not valid TOML|robot"):
        checked(TEXT + "\n[robot]\n", "f.toml", None, lambda c: True, "the gains")
    with pytest.raises(ConfigError, match=r"^--write f.toml: the gains did not survive the round trip through TOML$"):
        checked(TEXT, "f.toml", None, lambda c: False, "--write f.toml: the gains")
    assert checked(TEXT, "f.toml", None, lambda c: True, "x") == TEXT
    with pytest.raises(ConfigError, match="cannot edit the TOML"):
        TomlEdit("[robot\nm0 = 1")


def test_gains_and_samples_are_written_with_every_digit():
    gains = type("G", (), {"k10": -17.550089552238806, "k11": -2.9178707380528546, "k20": -1.0 / 3.0})()
    cfg = loads_config(with_gains(TEXT, gains, note="balbot design"))
    assert (cfg.controller.inner.k10, cfg.controller.inner.k11, cfg.controller.inner.k20) == (
        gains.k10, gains.k11, gains.k20,
    )  # fmt: skip
    base = loads_config(TEXT)
    robot = type(base.robot)(**{**vars(base.robot), "m0": 8.123456789012345})
    text = sample_config_text(TEXT, robot, (gains.k10, gains.k11, gains.k20), "sample 3", {"motor": {"kt": 0.5}},
                              settings=[("simulation", "engine", "compiled")])  # fmt: skip
    assert text.startswith("# sample 3\n")
    data = tomllib.loads(text)
    assert data["robot"]["m0"] == 8.123456789012345 and data["motor"] == {"kt": 0.5}
    assert data["simulation"]["engine"] == "compiled" and "uncertainty" not in data


# --- comments that would go stale: the figures of values that changed ----------------


def test_without_figures_drops_figures_and_keeps_references():
    from balbot_cli.config.edit import without_figures

    cases = {
        "# N m per wheel requested by the law, before saturation (peak 1.5 N m)": (
            "# N m per wheel requested by the law, before saturation"
        ),
        "# s, every scenario (circle: 12.0 s)": "# s, every scenario",
        "# upper and lower (tilt: -8.2 dB lower, -7.7 dB at 200 Hz)": "# upper and lower",
        "# m, wheel radius (42 mm / 2)": "# m, wheel radius",
        "# (peak 3 N m), the stall": "# the stall",
        "# torque (peak about 0.02 N m)": "# torque",
        "# (peak 3 N m)": "",
        # references and words in brackets stay
        "# 1/s, yaw-rate gain of eq. (29); the yaw error pole is -k": None,
        "# feed theta''_d forward (the grey term of Fig. 5)": None,
        "# m, distance scale of the weights w1, w2 (eq. 24)": None,
        "# kg m^2, about the axle (tilt)": None,
    }
    for comment, expected in cases.items():
        assert without_figures(comment) == (comment if expected is None else expected), comment


def _firmware_sample(tmp_path):
    fw = (ROOT / "examples" / "firmware.toml").read_text(encoding="utf-8")
    return fw.replace("duration = 20.0", "duration = 2.0") + (
        '\n# balbot robust: the plausible robots, as built\n[uncertainty]\nsamples = 4\nseed = 2\nm0 = "20%"\n'
        '[uncertainty.motor]\nkt = "10%"\n\n# the end of the file: stays\n[tune]\nbudget = 10\n'
    )


@pytest.mark.slow
def test_an_exported_sample_keeps_no_comment_about_what_changed(tmp_path):
    """robust --export-sample: the figures quoted beside the sample's changed robot and motor keys and in
    [requirements] (measured on the nominal robot) are dropped, as are the comment lines about the dropped
    [uncertainty]; everything else (the descriptions, the unchanged keys' comments, the next table's
    comment lines) is kept, and the text loads."""
    from typer.testing import CliRunner

    from balbot_cli.cli.app import app

    src = tmp_path / "fw.toml"
    text = _firmware_sample(tmp_path)
    src.write_text(text, encoding="utf-8")
    res = CliRunner().invoke(app, ["robust", "-c", str(src), "--export-sample", "1"])
    assert res.exit_code in (0, 1), res.output
    out = res.stdout
    lines = {ln.split("=")[0].strip(): ln for ln in out.splitlines() if "=" in ln and not ln.startswith("#")}
    data = tomllib.loads(out)
    assert data["motor"]["kt"] != 0.5 and data["robot"]["m0"] != 8.0  # both changed
    assert lines["kt"].endswith("# N m/A at the wheel, gear included")  # "(stall 10 N m at 24 V)" dropped
    assert lines["m0"].endswith("# kg, body mass")
    assert lines["supply_voltage"].endswith("(no-load wheel speed 48 rad/s = 4.8 m/s)")  # unchanged: kept
    assert lines["Jy"].endswith("# kg m^2, about the axle (tilt)")
    for key, said in (("max_torque", "(peak 1.5 N m)"), ("max_settling_time", "(circle: 12.0 s)")):
        assert said in text and said not in lines[key] and lines[key].split("#")[1].strip(), key
    assert "plausible robots" not in out and "[uncertainty" not in out
    assert "# the end of the file: stays\n[tune]" in out
    assert "eq. (29)" in out and "(the grey term of Fig. 5)" in out
    loads_config(out)


def test_tune_write_drops_the_figures_the_old_gains_measured():
    from balbot_cli.config.edit import with_tuned_gains

    base = loads_config(TEXT)
    gains = type("G", (), {"k10": -20.0, "k11": -3.0, "k20": -3.0})()
    new = with_tuned_gains(TEXT, gains, 9.0, base.controller.outer, note="balbot tune (seed 0)")
    _, added = changed_lines(TEXT, new)
    for said in ("(peak 1.5 N m)", "(tilt: 64 ms)", "(circle: 12.0 s)"):
        assert said in TEXT and said not in new
    assert any(ln.startswith("max_torque = 5.0") and ln.endswith("before saturation") for ln in added)
    assert "yaw-rate gain of eq. (29)" in new  # a reference, not a figure
    assert loads_config(new).controller.yaw.k == 9.0


def test_rebased_data_files_name_the_same_files_from_the_new_folder(tmp_path):
    """Every scenario's ``file`` and every ``[model_validation]`` log, relative to the
    config's folder, is renamed relative to the target folder (absolute without one);
    absolute paths, comments and the rest of the text stay as they are."""
    from balbot_cli.config.edit import rebased_data_files

    text = (
        '[scenarios.route]\nfile = "data/route.csv"  # mine\n'
        '[scenarios.other]\nfile = "/abs/route.csv"\n'
        '[model_validation]\nlogs = ["logs/a.csv", "/abs/b.csv"]  # two logs\n'
    )
    cfg, out = tmp_path / "cfg", tmp_path / "out" / "deep"
    moved = tomllib.loads(rebased_data_files(text, cfg, out))
    assert moved["scenarios"]["route"]["file"] == "../../cfg/data/route.csv"
    assert moved["scenarios"]["other"]["file"] == "/abs/route.csv"
    assert moved["model_validation"]["logs"] == ["../../cfg/logs/a.csv", "/abs/b.csv"]
    assert "# mine" in rebased_data_files(text, cfg, out) and "# two logs" in rebased_data_files(text, cfg, out)
    absolute = tomllib.loads(rebased_data_files(text, cfg, None))
    assert absolute["scenarios"]["route"]["file"] == (cfg.resolve() / "data/route.csv").as_posix()
    assert rebased_data_files(text, cfg, cfg) == text  # the same folder: nothing changes

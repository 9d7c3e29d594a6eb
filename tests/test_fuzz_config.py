"""Every numeric config value, at the extremes, through every command.

Each numeric key of a config (robot, controller, simulation, analysis, requirements,
every scenario kind, waypoint file cells) is set in turn to values no robot has
(1e300, -1e300, 1e-300, -1e-300, 0, inf, nan) and to the edges of its physical range.
Whatever the value, every command must end in exit 0, 1, 2 or 3 without a traceback (and
without a warning: pytest turns warnings into errors), and an exit 2 must be exactly one
line ``balbot: error: ...``. The grid is deterministic.

The fast test runs ``validate``, ``design`` and ``simulate`` for every case and the other
commands where the config is refused at load; the slow one runs ``analyze``, ``check``
and ``report`` on corner robots and controllers at the edges of the ranges.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from pathlib import Path
from typing import Any

import pytest
import tomlkit
from typer.testing import CliRunner

from balbot_cli.cli import app
from balbot_cli.config.bounds import RANGES

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()

EXTREMES = (1e300, -1e300, 1e-300, -1e-300, 0.0, math.inf, math.nan)

WAYPOINTS = [(0.0, 0.0, 0.0), (0.5, 0.5, 0.0), (1.0, 1.0, 0.2), (1.5, 1.5, 0.2)]


def base_config() -> dict[str, Any]:
    """The example robot with short scenarios of every kind (1 s each) and all optional keys."""
    cfg = tomllib.loads((ROOT / "examples" / "robot.toml").read_text(encoding="utf-8"))
    cfg["robot"]["tau_max"] = 6.0
    cfg["requirements"]["regression"].update(max_gain_margin_loss_db=3.0, max_final_error_increase=0.1)
    line = dict(cfg["scenarios"]["line"], duration=1.0)
    line["initial"] = dict(line["initial"], alpha=0.01, v=0.1, theta_dot=0.1, alpha_dot=0.1)
    cfg["analysis"].update(sample_time=0.01, delay=0.002)
    cfg["scenarios"] = {
        "line": line,
        "circle": dict(cfg["scenarios"]["circle"], duration=1.0, requirements={"max_tilt_deg": 20.0}),
        "eight": {
            "reference": "figure8",
            "center": [0.0, 0.0],
            "size": 2.0,
            "period": 20.0,
            "initial": {"x": 0.0, "y": -0.1},
            "duration": 1.0,
        },
        "wp": {"reference": "waypoints", "file": "wp.csv", "initial": {"x": 0.0, "y": 0.0}, "duration": 1.0},
    }
    return cfg


def numeric_paths(node: Any, path: tuple = ()) -> list[tuple]:
    """Paths of every number in a parsed config (list items by index)."""
    if isinstance(node, dict):
        return [p for k, v in node.items() for p in numeric_paths(v, (*path, k))]
    if isinstance(node, list):
        return [p for i, v in enumerate(node) for p in numeric_paths(v, (*path, i))]
    if isinstance(node, (int, float)) and not isinstance(node, bool):
        return [path]
    return []


def set_path(cfg: dict, path: tuple, value: Any) -> dict:
    out = copy.deepcopy(cfg)
    node = out
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return out


def range_of(path: tuple):
    """The physical range of a config path, if it has one."""
    dotted = ".".join(str(p) for p in path if not isinstance(p, int))
    if dotted in RANGES:
        return RANGES[dotted]
    if path[0] == "scenarios":
        key = path[-1] if not isinstance(path[-1], int) else path[-2]
        if "initial" in path:
            return RANGES.get(f"initial.{key}")
        if key in ("center", "start"):
            return RANGES["scenario.position"]
        return RANGES.get(f"scenario.{key}")
    return None


def scenario_of(path: tuple) -> str:
    return str(path[1]) if path[0] == "scenarios" else "line"


def write_case(folder: Path, cfg: dict, waypoints=WAYPOINTS) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "wp.csv").write_text("t,x,y\n" + "".join(f"{t!r},{x!r},{y!r}\n" for t, x, y in waypoints))
    path = folder / "balbot.toml"
    path.write_text(tomlkit.dumps(cfg), encoding="utf-8")
    return path


def assert_clean(result, what: str) -> None:
    """Exit 0/1/2/3, no traceback; exit 2 or 3 is exactly one ``balbot: error:`` line."""
    exc = result.exception
    assert exc is None or isinstance(exc, SystemExit), f"{what}: {type(exc).__name__}: {exc}"
    assert result.exit_code in (0, 1, 2, 3), f"{what}: exit {result.exit_code}\n{result.output}"
    assert "Traceback" not in result.output, what
    if result.exit_code in (2, 3):
        lines = result.stderr.splitlines()
        assert len(lines) == 1 and lines[0].startswith("balbot: error: "), f"{what}: {result.stderr!r}"


def run(config: Path, *args: str):
    return runner.invoke(app, [*args, "--config", str(config)])


def lqr_config() -> dict[str, Any]:
    """The base config with the inner loop designed by LQR."""
    cfg = base_config()
    cfg["controller"]["inner"] = {"lqr": {"q": [100.0, 1.0, 10.0], "r": 1.0}}
    return cfg


def firmware_config() -> dict[str, Any]:
    """The base config run as the firmware runs it, with sensors and a motor model."""
    cfg = base_config()
    del cfg["analysis"]["sample_time"], cfg["analysis"]["delay"]  # [firmware] gives them
    cfg["firmware"] = {"sample_time": 0.01, "delay": 0.002, "velocity_cutoff_hz": 20.0}
    cfg["sensors"] = {"tilt_noise_deg": 0.1, "gyro_noise_dps": 0.1, "gyro_bias_dps": 0.05, "encoder_cpr": 2048}
    cfg["motor"] = {"kt": 1.0, "resistance": 1.0, "supply_voltage": 24.0}
    return cfg


FIRMWARE_TABLES = ("firmware", "sensors", "motor")


def config_for(path: tuple) -> dict[str, Any]:
    if path[:3] == ("controller", "inner", "lqr"):
        return lqr_config()
    return firmware_config() if path[0] in FIRMWARE_TABLES else base_config()


def cases() -> list[tuple[str, tuple, float]]:
    out = []
    paths = numeric_paths(base_config())
    paths += [p for p in numeric_paths(lqr_config()) if "lqr" in p]
    paths += [p for p in numeric_paths(firmware_config()) if p[0] in FIRMWARE_TABLES]
    for path in paths:
        values = list(EXTREMES)
        rng = range_of(path)
        if rng is not None:
            values += [rng.lo, rng.hi]
        out += [(".".join(map(str, path)), path, v) for v in values]
    return out


CASES = cases()


def test_the_grid_covers_every_kind_of_key():
    keys = {c[0] for c in CASES}
    for key in ("robot.m0", "robot.tau_max", "controller.inner.poles.0", "controller.outer.d0", "simulation.rtol",
                "analysis.v0", "requirements.max_torque", "requirements.regression.max_tilt_increase_deg",
                "scenarios.eight.period", "scenarios.circle.center.1", "scenarios.line.initial.alpha_dot",
                "firmware.sample_time", "sensors.encoder_cpr", "motor.kt", "controller.inner.lqr.q.2"):  # fmt: skip
        assert key in keys, key


CHUNKS = 4
"""The cases run in this many tests (a key's values all in one), which the suite's workers share."""


def chunk_of(key: str) -> int:
    """The chunk of a key: its place among the grid's keys, round robin."""
    keys = list(dict.fromkeys(c[0] for c in CASES))
    return keys.index(key) % CHUNKS


def test_the_chunks_cover_every_case_once():
    assert sorted(n for k in range(CHUNKS) for n, c in enumerate(CASES) if chunk_of(c[0]) == k) == list(
        range(len(CASES))
    )


@pytest.mark.slow
@pytest.mark.parametrize("chunk", range(CHUNKS))
def test_every_extreme_value_ends_cleanly(tmp_path, chunk):
    """validate for every case; where it refuses, the other commands refuse with the same
    line (all of them for one value per key); where it accepts, design and simulate run."""
    refused = 0
    seen: set[str] = set()
    mine = [(n, c) for n, c in enumerate(CASES) if chunk_of(c[0]) == chunk]
    for n, (key, path, value) in mine:
        cfg_path = write_case(tmp_path / str(n), set_path(config_for(path), path, value))
        what = f"{key} = {value!r}"
        v = run(cfg_path, "validate")
        assert_clean(v, f"validate {what}")
        if v.exit_code == 2:
            refused += 1
            name = [str(p) for p in path if not isinstance(p, int)][-1]
            assert re.search(rf"\b{name}\b", v.stderr), f"{what}: the message does not name {name}: {v.stderr}"
            commands = [("design",), ("simulate", scenario_of(path))]
            if key not in seen:
                seen.add(key)
                commands += [("analyze",), ("check",), ("report", "--out", str(tmp_path / f"r{n}.html"))]
            for args in commands:
                r = run(cfg_path, *args)
                assert_clean(r, f"{args[0]} {what}")
                assert r.exit_code == 2 and r.stderr == v.stderr, f"{args[0]} {what}: {r.stderr}"
        elif path[0] != "requirements":  # limits are only compared: nothing to compute
            assert_clean(run(cfg_path, "design"), f"design {what}")
            assert_clean(run(cfg_path, "simulate", scenario_of(path)), f"simulate {what}")
    assert refused > len(mine) // 3, (refused, len(mine))  # most extremes are refused at load, naming the key


@pytest.mark.slow
def test_extreme_waypoint_cells_end_cleanly(tmp_path):
    for n, (row, col, value) in enumerate((r, c, v) for r in (0, 2) for c in range(3) for v in EXTREMES):
        pts = [list(p) for p in WAYPOINTS]
        pts[row][col] = value
        cfg_path = write_case(tmp_path / str(n), base_config(), pts)
        what = f"waypoint line {row + 2} column {col} = {value!r}"
        v = run(cfg_path, "validate")
        assert_clean(v, f"validate {what}")
        assert_clean(run(cfg_path, "simulate", "wp"), f"simulate {what}")
        if v.exit_code == 2:
            assert "wp.csv" in v.stderr, v.stderr


CORNERS = {
    "tiny robot": dict(m0=0.01, mw=0.001, Jx=1e-9, Jy=1e-9, Jz=1e-9, l=0.001, r=0.001, b=0.001),
    "huge robot": dict(m0=1000.0, mw=500.0, Jx=1e5, Jy=1e5, Jz=1e5, l=10.0, r=5.0, b=10.0, g=30.0),
    "tall light robot, low gravity": dict(m0=0.01, mw=500.0, Jx=1e5, Jy=1e5, Jz=1e5, l=10.0, r=0.001, g=0.1),
    "fastest controller": dict(yaw=dict(k=1e4), outer=dict(a1=1e4, a2=1e4, a3=1e4, d0=0.001)),
    "slowest controller": dict(yaw=dict(k=1e-6), outer=dict(a1=1e-6, a2=1e-6, a3=1e-6, d0=1e4)),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(CORNERS))
def test_corners_of_the_ranges_through_every_command(tmp_path, name):
    cfg = base_config()
    cfg["scenarios"] = {"line": cfg["scenarios"]["line"]}
    corner = CORNERS[name]
    if "yaw" in corner:
        cfg["controller"]["yaw"].update(corner["yaw"])
        cfg["controller"]["outer"].update(corner["outer"])
    else:
        cfg["robot"].update(corner)
    cfg_path = write_case(tmp_path, cfg)
    for args in (
        ("validate",),
        ("design",),
        ("simulate", "line"),
        ("analyze",),
        ("check",),
        ("report", "--out", str(tmp_path / "r.html")),
    ):
        assert_clean(run(cfg_path, *args), f"{name}: {args[0]}")

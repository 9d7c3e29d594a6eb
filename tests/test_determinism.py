"""Deterministic outputs: every command's JSON, run twice in fresh processes, is the same bytes.

No output carries a wall-clock time (``--timings`` prints it on stderr), nothing depends
on what a process did before (the engine ``auto`` picks, the numba cache), and a sweep on
a two-worker Dask cluster prints the very bytes of the in-process one.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FIRMWARE = str(ROOT / "examples" / "firmware.toml")


@pytest.fixture(scope="module")
def robust(tmp_path_factory) -> str:
    """examples/robust.toml with 16 samples and a 5 x 5 region map (its robust requirements kept)."""
    text = (ROOT / "examples" / "robust.toml").read_text(encoding="utf-8")
    text = text.replace("samples = 1000", "samples = 16").replace("points = [41, 41]", "points = [5, 5]")
    path = tmp_path_factory.mktemp("robust") / "robust.toml"
    path.write_text(text, encoding="utf-8")
    return str(path)


@pytest.fixture(scope="module")
def log(tmp_path_factory) -> str:
    """A 4 s identification log of examples/firmware.toml (its [firmware.excitation] on), from simulate --telemetry."""
    text = (
        (ROOT / "examples" / "firmware.toml").read_text(encoding="utf-8").replace("duration = 20.0", "duration = 4.0")
    )
    folder = tmp_path_factory.mktemp("log")
    (folder / "fw.toml").write_text(text + "\n[firmware.excitation]\namplitude = 1.2\nperiod = 0.05\n")
    out = balbot("simulate", "line", "-c", str(folder / "fw.toml"), "--telemetry", str(folder / "line.csv"))
    assert out.returncode == 0, out.stderr.decode()
    return str(folder / "line.csv")


COMMANDS = {
    "design": ["design", "--json"],
    "analyze": ["analyze", "--json", "-c", FIRMWARE],
    "simulate": ["simulate", "line", "--json"],
    "simulate firmware": ["simulate", "circle", "--json", "-c", FIRMWARE],
    "check": ["check", "--json", "-c", "ROBUST"],
    "robust": ["robust", "--json", "-c", "ROBUST"],
    "tune": ["tune", "--json", "--budget", "6", "--vary", "yaw"],
    "identify": ["identify", "LOG", "--json", "-c", FIRMWARE, "--fit", "l,Jy,Jz,gyro_bias_dps"],
}
"""Every command with --json (``ROBUST``: the small robust config, ``LOG``: a telemetry log of the firmware example)."""


def _args(name: str, robust: str, log: str = "") -> list[str]:
    return [{"ROBUST": robust, "LOG": log}.get(a, a) for a in COMMANDS[name]]


def balbot(*args: str) -> subprocess.CompletedProcess[bytes]:
    """``balbot ARGS`` in a fresh process (no terminal, no progress bar)."""
    env = {**os.environ, "CI": "1", "COLUMNS": "120"}
    code = "import sys; from balbot_cli.cli import main; sys.argv = ['balbot', *sys.argv[1:]]; main()"
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, env=env, cwd=ROOT, check=False)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(COMMANDS))
def test_the_json_of_every_command_is_the_same_bytes_twice(name, robust, log):
    a, b = balbot(*_args(name, robust, log)), balbot(*_args(name, robust, log))
    assert a.returncode in (0, 1) and a.returncode == b.returncode, a.stderr.decode()
    assert a.stdout and a.stdout == b.stdout


@pytest.mark.slow
def test_robust_on_two_workers_prints_the_in_process_bytes(robust):
    pytest.importorskip("distributed")
    local = balbot(*_args("robust", robust))
    remote = balbot(*_args("robust", robust), "--workers", "2", "--chunk", "5")
    assert local.returncode == remote.returncode and local.stdout == remote.stdout


@pytest.mark.slow
def test_timings_go_to_stderr_only(robust):
    from typer.testing import CliRunner

    from balbot_cli.cli import app

    res = CliRunner().invoke(app, ["robust", "-c", robust, "-n", "4", "--no-region", "--json", "--timings"])
    assert res.exit_code in (0, 1), res.output
    assert "time: sweep" in res.stderr and "time: sweep" not in res.stdout and '"seconds"' not in res.stdout

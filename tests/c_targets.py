"""Test helpers for the C export: configs of the option matrix, the strict flags, the compilers.

``matrix_config`` edits ``examples/firmware.toml`` into one corner of the matrix the export
must compile for (yaw feedforward, torque limit, motor, velocity filter, acceleration
feedforward, along-track gain a0), always with a circle, a line and a figure-8 scenario
(every reference kind the export generates). ``COMPILERS`` are the four compilers a
firmware engineer builds with, each with its target flags; ``compile_object`` compiles an
export's ``balbot_controller.c`` with :data:`STRICT` and returns the compiler's message.
"""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass
from itertools import combinations
from pathlib import Path

from balbot_cli.config import Config, loads_config

ROOT = Path(__file__).resolve().parents[1]
FIRMWARE_TOML = ROOT / "examples" / "firmware.toml"

STRICT = (
    "-std=c99",
    "-pedantic",
    "-Wall",
    "-Wextra",
    "-Werror",
    "-Wshadow",
    "-Wconversion",
    "-Wdouble-promotion",
    "-Wfloat-conversion",
)
"""The strict warnings every export must compile with, warnings as errors."""

FACTORS = ("yaw_feedforward", "tau_max", "motor", "velocity_filter", "acceleration_feedforward", "a0")
"""The config switches of the matrix (each on or off)."""


ARM_M4F = ("-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16")
"""arm-none-eabi-gcc's flags for a Cortex-M4F (single-precision FPU, hard-float ABI)."""


@dataclass(frozen=True)
class Compiler:
    """A C compiler and the flags of its target."""

    name: str
    command: str
    flags: tuple[str, ...]
    double_bits: int = 64
    """Width of ``double`` on the target (avr-gcc: 32, where the double export must refuse)."""

    @property
    def available(self) -> bool:
        return shutil.which(self.command) is not None


COMPILERS = (
    Compiler("gcc", "gcc", ("-O2",)),
    Compiler("clang", "clang", ("-O2",)),
    Compiler("arm-none-eabi-gcc", "arm-none-eabi-gcc", ("-O2", *ARM_M4F)),
    Compiler("avr-gcc", "avr-gcc", ("-Os", "-mmcu=atmega328p"), double_bits=32),
)


def matrix_config(
    *,
    yaw_feedforward: bool = True,
    tau_max: bool = False,
    motor: bool = True,
    velocity_filter: bool = True,
    acceleration_feedforward: bool = False,
    a0: bool = False,
    extra: str = "",
) -> Config:
    """``examples/firmware.toml`` in one corner of the matrix, with a figure-8 scenario added.

    ``extra`` is TOML text appended at the end (e.g. a ``[firmware.excitation]`` table).
    """
    text = FIRMWARE_TOML.read_text()
    if not yaw_feedforward:
        text = text.replace("feedforward = true  #", "feedforward = false  #", 1)
    if tau_max:
        text = text.replace("# tau_max = 6.0 ", "tau_max = 4.0 #", 1)
    if not motor:
        text = text[: text.index("\n[motor]") + 1]
    if not velocity_filter:
        text = "\n".join(s for s in text.split("\n") if not s.startswith("velocity_cutoff_hz"))
    if acceleration_feedforward:
        text = text.replace("[controller.inner]\n", "[controller.inner]\nacceleration_feedforward = true\n", 1)
    if a0:
        text = text.replace("[controller.outer]\n", "[controller.outer]\na0 = 0.5\n", 1)
    text = text.replace(
        "[requirements]\n",
        '[scenarios.eight]\nreference = "figure8"\ncenter = [0.5, -0.25]\nsize = 1.5\nperiod = 12.0\n'
        "initial = { x = 0.0, y = 0.0 }\nduration = 10.0\n\n[requirements]\n",
        1,
    )
    return loads_config(text + extra, "matrix.toml", FIRMWARE_TOML.parent)


def covering_rows(n_factors: int) -> list[tuple[bool, ...]]:
    """Six rows in which every pair of ``n_factors`` (<= 10) on/off factors takes all four combinations.

    Row 0 is all off; factor j is on in rows 1-5 of the j-th 3-subset of {1, ..., 5}: two
    distinct 3-subsets of five rows intersect (both on), differ both ways (on/off, off/on),
    and row 0 has both off (a strength-2 covering array).
    """
    subsets = list(combinations(range(1, 6), 3))[:n_factors]
    assert len(subsets) == n_factors, "at most 10 factors"
    return [tuple(row in s for s in subsets) for row in range(6)]


def write_export(files: dict[str, str], folder: Path) -> Path:
    """Write the rendered files into ``folder``; returns the path of ``balbot_controller.c``."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        (folder / name).write_text(text)
    return folder / "balbot_controller.c"


def compile_object(compiler: Compiler, source: Path, extra: tuple[str, ...] = ()) -> subprocess.CompletedProcess[str]:
    """Compile ``source`` to an object file next to it with :data:`STRICT` and the target's flags."""
    obj = source.with_suffix(f".{compiler.name}.o")
    cmd = [compiler.command, *STRICT, *compiler.flags, *extra, "-c", str(source), "-o", str(obj)]
    return subprocess.run(cmd, capture_output=True, text=True, check=False, cwd=source.parent)

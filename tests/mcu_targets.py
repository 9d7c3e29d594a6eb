"""The exported controller on real microcontroller targets: build, run in an emulator, read back.

Two targets, each with the emulator that runs its code instruction by instruction:

* ``atmega328p@16MHz`` (an Arduino Uno): ``avr-gcc -mmcu=atmega328p -Os``, run in simavr
  (cycle-accurate: the step's cost is counted by Timer1 in CPU cycles);
* ``cortex-m4f@168MHz`` (an STM32F405): ``arm-none-eabi-gcc -mcpu=cortex-m4 -mfpu=fpv4-sp-d16
  -mfloat-abi=hard -O2``, run in QEMU's ``netduinoplus2`` with semihosting; with
  ``-icount shift=0`` QEMU executes one instruction per virtual nanosecond, so SysTick at
  the core clock counts instructions (calibrated on a loop of known length).

A recorded sequence of measurements and references (:func:`record_sequence`: what the
controller saw in a Python firmware run, faults included) is compiled into the image
(``tests/mcu/replay.c``); the target runs ``balbot_step`` over it and prints each applied
torque as its bit pattern, the fault bits and the step's cost. :func:`python_torques`
runs the Python controller over the same inputs (rounded to float for a float export).
Used by ``tests/test_mcu.py`` and ``benchmarks/bench_mcu.py``.
"""

from __future__ import annotations

import math
import re
import shutil
import struct
import subprocess
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from balbot_cli.config import Config, loads_config
from balbot_cli.controller import SampledController
from balbot_cli.pipeline import law_from_config, make_reference, scenario_initial_state
from balbot_cli.simulation import simulate_firmware

HERE = Path(__file__).resolve().parent / "mcu"
STRICT = ("-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-Wshadow", "-Wconversion",
          "-Wdouble-promotion", "-Wfloat-conversion")  # fmt: skip


@dataclass(frozen=True)
class Target:
    """A microcontroller, its compiler flags and the emulator that runs it."""

    name: str
    """As ``[firmware] target`` names it: ``<chip>@<clock>MHz``."""
    cc: str
    cflags: tuple[str, ...]
    ldflags: tuple[str, ...]
    emulator: str
    clock_hz: float
    precisions: tuple[str, ...]
    size: str
    packages: dict[str, str]
    """Debian package of each tool (and of the C library, keyed by the file that shows it)."""
    extra_sources: tuple[str, ...] = field(default=())

    def missing(self) -> list[str]:
        """The Debian packages of this target's tools and C library that are not installed."""
        out = [pkg for tool, pkg in self.packages.items() if "." not in tool and shutil.which(tool) is None]
        if out:
            return out
        for lib, pkg in self.packages.items():  # the C library, found by the compiler
            if "." in lib:
                where = subprocess.run([self.cc, *self.cflags, f"-print-file-name={lib}"], capture_output=True,
                                       text=True, check=False).stdout.strip()  # fmt: skip
                if not Path(where).is_file():
                    out.append(pkg)
        return out


AVR = Target(
    name="atmega328p@16MHz",
    cc="avr-gcc",
    cflags=("-mmcu=atmega328p", "-Os"),
    ldflags=("-mmcu=atmega328p",),
    emulator="simavr",
    clock_hz=16e6,
    precisions=("float",),  # avr-gcc's double is 32-bit: the double export refuses (#error)
    size="avr-size",
    packages={"avr-gcc": "gcc-avr", "avr-size": "binutils-avr", "simavr": "simavr", "libm.a": "avr-libc"},
)
M4F = Target(
    name="cortex-m4f@168MHz",
    cc="arm-none-eabi-gcc",
    cflags=("-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16", "-O2"),
    ldflags=(
        "-mcpu=cortex-m4",
        "-mthumb",
        "-mfloat-abi=hard",
        "-mfpu=fpv4-sp-d16",
        "-nostartfiles",
        "--specs=nano.specs",
        "--specs=nosys.specs",
        f"-T{HERE / 'stm32f405.ld'}",
    ),
    emulator="qemu-system-arm",
    clock_hz=168e6,
    precisions=("float", "double"),
    size="arm-none-eabi-size",
    packages={
        "arm-none-eabi-gcc": "gcc-arm-none-eabi",
        "arm-none-eabi-size": "binutils-arm-none-eabi",
        "qemu-system-arm": "qemu-system-arm",
        "libm.a": "libnewlib-arm-none-eabi",
    },
    extra_sources=("cortex_m_startup.c",),
)
TARGETS = (AVR, M4F)


def worst_case_config(extra: str = "") -> Config:
    """``examples/firmware.toml`` with every controller feature on (yaw and acceleration
    feedforward, along-track gain, torque limit, velocity filter, the identification PRBS), a
    figure-8 scenario and sensor dropouts: the most work a step does (the benchmark's and the
    cost table's config)."""
    from c_targets import FIRMWARE_TOML, matrix_config

    prbs = "\n[firmware.excitation]\namplitude = 0.2\nperiod = 0.03\nstart = 0.2\nstop = 1.5\nseed = 5\n"
    cfg = matrix_config(tau_max=True, acceleration_feedforward=True, a0=True, extra=prbs + extra)
    text = cfg.text.replace("dropout_rate = 0.0 ", "dropout_rate = 0.03", 1)
    assert text != cfg.text
    return loads_config(text, "worst-case.toml", FIRMWARE_TOML.parent)


class _Recorder:
    """A sampled controller that records what it is given (the firmware run's inputs)."""

    name = "python"

    def __init__(self, inner: SampledController) -> None:
        self.inner = inner
        self.seen: list[tuple[tuple[float, ...], tuple[float, ...]]] = []

    def initial(self) -> Any:
        return self.inner.initial()

    def step(self, state: Any, meas: Any, ref_raw: Any) -> Any:
        self.seen.append((tuple(float(v) for v in meas), tuple(float(v) for v in ref_raw)))
        return self.inner.step(state, meas, ref_raw)


def record_sequence(cfg: Config, scenario: str, n: int, huge_theta_every: int = 0) -> list[tuple[tuple, tuple]]:
    """The first ``n`` (measurement, reference) pairs the controller saw in the config's firmware
    run of ``scenario`` (its sensors' noise and dropouts included).

    ``huge_theta_every`` > 0 adds 2 pi * 10^4 turns to the heading of every such sample (the
    same angle to the law; the cost of its trigonometry is what a test bounds).
    """
    assert cfg.firmware is not None
    fw = cfg.firmware
    sc = cfg.scenario(scenario)
    rec = _Recorder(
        SampledController(law_from_config(cfg), fw.sample_time, fw.velocity_cutoff_hz, fw.max_hold, fw.excitation)
    )
    simulate_firmware(
        law=law_from_config(cfg),
        reference=make_reference(sc),
        x0=scenario_initial_state(cfg, sc),
        duration=(n - 1) * fw.sample_time,
        settings=cfg.simulation,
        firmware=fw,
        sensors=cfg.sensors,
        motor=cfg.motor,
        controller=rec,
    )
    seq = rec.seen[:n]
    assert len(seq) == n
    if huge_theta_every:
        seq = [
            ((m[0], m[1], m[2] + 2 * math.pi * 1e4, *m[3:]) if k % huge_theta_every == huge_theta_every - 1 else m, r)
            for k, (m, r) in enumerate(seq)
        ]
    return seq


def rounded(seq: list[tuple[tuple, tuple]], precision: str) -> list[tuple[tuple, tuple]]:
    """The sequence as the export's real type holds it (float: every value rounded to float)."""
    if precision == "double":
        return seq
    return [(tuple(float(np.float32(v)) for v in m), tuple(float(np.float32(v)) for v in r)) for m, r in seq]


def python_torques(cfg: Config, seq: list[tuple[tuple, tuple]]) -> tuple[np.ndarray, list[int]]:
    """The Python controller's applied torques (n, 2) and fault bits over the sequence."""
    assert cfg.firmware is not None
    fw = cfg.firmware
    c = SampledController(law_from_config(cfg), fw.sample_time, fw.velocity_cutoff_hz, fw.max_hold, fw.excitation)
    state, tau, faults = c.initial(), [], []
    for m, r in seq:
        state, out = c.step(state, m, r)
        tau.append((out.tau1, out.tau2))
        faults.append(out.fault)
    return np.array(tau), faults


def _data_header(seq: list[tuple[tuple, tuple]], precision: str) -> str:
    words_per = 2 if precision == "double" else 1
    rows = []
    for m, r in seq:
        words: list[int] = []
        for v in (*m, *r):
            if precision == "double":
                lo, hi = struct.unpack("<II", struct.pack("<d", v))
                words += [lo, hi]
            else:
                words.append(struct.unpack("<I", struct.pack("<f", v))[0])
        rows.append("{" + ", ".join(f"0x{w:08x}" for w in words) + "}")
    return (
        "#if defined(__AVR__)\n#include <avr/pgmspace.h>\n#define REPLAY_SECTION PROGMEM\n#else\n"
        "#define REPLAY_SECTION\n#endif\n"
        f"#define REPLAY_N {len(seq)}u\n"
        f"static const uint32_t REPLAY[{len(seq)}][{17 * words_per}] REPLAY_SECTION = {{\n"
        + ",\n".join(rows)
        + "\n};\n"
    )


@dataclass(frozen=True)
class Build:
    """A built replay image and what the compiler says about the controller in it."""

    elf: Path
    text_bytes: int
    """Code (and constant) bytes of ``balbot_controller.o`` (.text)."""
    data_bytes: int
    """.data + .bss of ``balbot_controller.o`` (0: no globals)."""
    stack_bytes: int
    """``balbot_step``'s own frame (``-fstack-usage``)."""


def build(target: Target, files: dict[str, str], seq: list[tuple[tuple, tuple]], precision: str, folder: Path) -> Build:
    """Compile the export and the replay of ``seq`` for ``target`` in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        (folder / name).write_text(text)
    (folder / "replay_data.h").write_text(_data_header(seq, precision))
    for name in ("replay.c", *target.extra_sources):
        shutil.copy(HERE / name, folder / name)

    def run(cmd: list[str]) -> str:
        proc = subprocess.run(cmd, cwd=folder, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)}:\n{proc.stderr}")
        return proc.stdout

    objs = []
    for src in ("balbot_controller.c", "replay.c", *target.extra_sources):
        obj = src.replace(".c", ".o")
        flags = (
            [*STRICT, "-fstack-usage"] if src == "balbot_controller.c" else ["-std=c99", "-Wall", "-Wextra", "-Werror"]
        )
        run([target.cc, *target.cflags, *flags, "-c", src, "-o", obj])
        objs.append(obj)
    elf = folder / f"replay-{precision}.elf"
    run([target.cc, *target.ldflags, *objs, "-o", elf.name, "-lm"])
    sizes = run([target.size, "balbot_controller.o"]).splitlines()[1].split()
    su = (folder / "balbot_controller.su").read_text()
    stack = int(re.search(r":balbot_step\t(\d+)", su).group(1))  # type: ignore[union-attr]
    return Build(elf=elf, text_bytes=int(sizes[0]), data_bytes=int(sizes[1]) + int(sizes[2]), stack_bytes=stack)


@dataclass(frozen=True)
class Replay:
    """What the target computed: applied torques (n, 2), fault bits, cost per step."""

    tau: np.ndarray
    faults: list[int]
    ticks: np.ndarray
    ticks_per_instruction: float | None
    """Cortex-M: SysTick ticks per executed instruction (``None``: AVR, ticks are cycles)."""

    @property
    def cost(self) -> np.ndarray:
        """Cycles (AVR) or instructions (Cortex-M) of each step."""
        return self.ticks if self.ticks_per_instruction is None else self.ticks / self.ticks_per_instruction


_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def run(target: Target, elf: Path, precision: str, timeout: float = 60.0) -> Replay:
    """Run a replay image in the target's emulator and parse what it printed."""
    if target.emulator == "simavr":
        cmd = ["simavr", "-m", "atmega328p", "-f", str(int(target.clock_hz)), str(elf)]
    else:
        cmd = ["qemu-system-arm", "-M", "netduinoplus2", "-nographic", "-monitor", "none", "-serial", "none",
               "-semihosting-config", "enable=on,target=native", "-icount", "shift=0", "-kernel", str(elf)]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)
    text = _ANSI.sub("", proc.stdout + "\n" + proc.stderr)
    hexw = 16 if precision == "double" else 8
    rows = re.findall(rf"^([0-9a-f]{{{hexw}}}) ([0-9a-f]{{{hexw}}}) ([0-9a-f]{{3}}) (\d+)\.?$", text, re.M)
    calib = re.search(r"^c (\d+)\.?$", text, re.M)
    if not rows:
        raise RuntimeError(f"{' '.join(cmd)} printed no replay rows (exit {proc.returncode}):\n{text[-2000:]}")
    fmt, size = ("<d", "<Q") if precision == "double" else ("<f", "<I")

    def real(h: str) -> float:
        return float(struct.unpack(fmt, struct.pack(size, int(h, 16)))[0])

    tau = np.array([(real(a), real(b)) for a, b, _, _ in rows])
    return Replay(
        tau=tau,
        faults=[int(f, 16) for _, _, f, _ in rows],
        ticks=np.array([float(t) for *_, t in rows]),
        ticks_per_instruction=None if calib is None else int(calib.group(1)) / 10000.0,
    )

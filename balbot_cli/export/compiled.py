"""The exported C controller, compiled with the system's C compiler and called through ctypes.

:class:`CompiledController` has the interface of the Python
:class:`~balbot_cli.controller.SampledController` (``initial()``, ``step(state, meas,
ref)``), so the firmware loop runs either; ``balbot simulate --controller c`` uses it.
The shared library is built in a temporary folder that is removed again once loaded.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..controller import MEASUREMENT_FIELDS, SampledOutput
from ..errors import BalbotError, ConfigError
from ..reference import REF_FIELDS

__all__ = ["CompiledController", "NoCompilerError", "build_shared_library", "find_compiler"]

COMPILE_FLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-ffp-contract=off")
"""Flags the export is built with (``-ffp-contract=off``: no fused multiply-add, as in Python)."""


class NoCompilerError(ConfigError):
    """No C compiler was found (exit 2)."""


def find_compiler() -> str:
    """The C compiler to use: ``$CC``, else ``cc``, ``gcc`` or ``clang`` on the PATH.

    Raises
    ------
    NoCompilerError
        When there is none.
    """
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name and shutil.which(name):
            return name
    raise NoCompilerError("no C compiler found (set CC, or install cc/gcc/clang) to run the C controller")


def build_shared_library(files: dict[str, str], folder: Path, extra_flags: Sequence[str] = ()) -> Path:
    """Write ``files`` into ``folder`` and compile ``balbot_controller.c`` to a shared library.

    Raises
    ------
    BalbotError
        When the compiler fails (its message in one line).
    """
    for name, text in files.items():
        (folder / name).write_text(text, encoding="utf-8")
    lib = folder / "libbalbot_controller.so"
    cmd = [find_compiler(), *COMPILE_FLAGS, *extra_flags, "-fPIC", "-shared", "-o", str(lib)]
    cmd += [str(folder / "balbot_controller.c"), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        first = (proc.stderr.strip().splitlines() or ["(no message)"])[0]
        raise BalbotError(f"the C compiler failed on the exported controller: {first}")
    return lib


def _structs(real: Any) -> tuple[type, type, type, type]:
    class Measurement(ctypes.Structure):
        _fields_ = [(n, real) for n in ("x", "y", "theta", "alpha", "alpha_dot", "v", "theta_dot")]

    class Reference(ctypes.Structure):
        _fields_ = [(n, real) for n in REF_FIELDS]

    class Output(ctypes.Structure):
        _fields_ = [(n, real) for n in ("tau1", "tau2", "tau1_requested", "tau2_requested")] + [
            ("saturated", ctypes.c_int),
            ("fault", ctypes.c_uint),
        ]

    n = len(MEASUREMENT_FIELDS)

    class State(ctypes.Structure):
        _fields_ = [
            *((name, real) for name in ("sgn", "v_f", "theta_dot_f")),
            ("k", ctypes.c_uint32),
            ("held", real * n),
            ("age", ctypes.c_uint16 * n),
            ("lfsr", ctypes.c_uint32),
            ("prbs", ctypes.c_uint8),
        ]

    return Measurement, Reference, Output, State


def state_to_c(state_type: type, state: Sequence[float]) -> Any:
    """A Python controller state (:data:`~balbot_cli.controller.sampled.STATE_FIELDS`) as ``balbot_state``."""
    n = len(MEASUREMENT_FIELDS)
    s = state_type()
    s.sgn, s.v_f, s.theta_dot_f = state[0], state[1], state[2]
    s.k = int(state[3])
    for i in range(n):
        s.held[i] = state[4 + i]
        s.age[i] = int(state[4 + n + i])
    s.lfsr, s.prbs = int(state[4 + 2 * n]), int(state[5 + 2 * n])
    return s


def state_from_c(s: Any) -> tuple[float, ...]:
    """``balbot_state`` as a Python controller state (floats, in the order of ``STATE_FIELDS``)."""
    return (s.sgn, s.v_f, s.theta_dot_f, float(s.k), *(float(v) for v in s.held), *(float(v) for v in s.age),
            float(s.lfsr), float(s.prbs))  # fmt: skip


class CompiledController:
    """The exported C controller as a sampled controller of the firmware loop.

    Parameters
    ----------
    files : dict
        The rendered export (:attr:`balbot_cli.export.CExport.files`).
    precision : {"double", "float"}
        The export's C type.
    references : sequence of str
        C names of the exported reference generators (``balbot_ref_<name>``).
    """

    name = "c"

    def __init__(self, files: dict[str, str], precision: str = "double", references: Sequence[str] = ()) -> None:
        real = ctypes.c_double if precision == "double" else ctypes.c_float
        self._M, self._R, self._O, self._S = _structs(real)
        folder = Path(tempfile.mkdtemp(prefix="balbot-c-"))
        try:
            lib = build_shared_library(files, folder)
            self._lib = ctypes.CDLL(str(lib))
        finally:
            shutil.rmtree(folder, ignore_errors=True)  # the loaded library stays mapped
        self._lib.balbot_init.argtypes = [ctypes.POINTER(self._S)]
        self._lib.balbot_step.argtypes = [
            ctypes.POINTER(self._S),
            ctypes.POINTER(self._M),
            ctypes.POINTER(self._R),
            ctypes.POINTER(self._O),
        ]
        self._refs = {}
        for cname in references:
            fn = getattr(self._lib, f"balbot_ref_{cname}")
            fn.argtypes = [real, ctypes.POINTER(self._R)]
            self._refs[cname] = fn

    def initial(self) -> tuple[float, ...]:
        """The state after ``balbot_init`` (as the Python controller's state tuple)."""
        s = self._S()
        self._lib.balbot_init(ctypes.byref(s))
        return state_from_c(s)

    def step(
        self, state: Sequence[float], meas: Sequence[float], ref_raw: Sequence[float]
    ) -> tuple[tuple[float, ...], SampledOutput]:
        """One ``balbot_step``; returns ``(new state, output)`` like the Python controller."""
        s = state_to_c(self._S, state)
        m = self._M(*meas)
        r = self._R(*ref_raw)
        o = self._O()
        self._lib.balbot_step(ctypes.byref(s), ctypes.byref(m), ctypes.byref(r), ctypes.byref(o))
        out = SampledOutput(o.tau1, o.tau2, o.tau1_requested, o.tau2_requested, bool(o.saturated), int(o.fault))
        return state_from_c(s), out

    def reference(self, cname: str, t: float) -> tuple[float, ...]:
        """``balbot_ref_<cname>(t)``: the fields of :meth:`balbot_cli.reference.Reference.raw`."""
        r = self._R()
        self._refs[cname](t, ctypes.byref(r))
        return tuple(getattr(r, n) for n in REF_FIELDS)

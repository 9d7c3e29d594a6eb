"""``balbot export c``: the sampled controller of a config as freestanding C99.

The generated ``balbot_controller.c`` performs the operations of the Python sampled
controller (:func:`balbot_cli.controller.sampled_step` with
:func:`~balbot_cli.controller.outer.outer_core` and
:func:`~balbot_cli.controller.inner.inner_core`) in the same order, with the constants
Python computes (written with 17 significant digits, so each is the same double): in
``double`` the two agree to rounding of the few library functions (sin, cos, atan,
hypot, fmod). The reference generators of the config's circle, line and figure-8
scenarios evaluate the closed forms of :mod:`balbot_cli.reference.shapes` the same way.
"""

from __future__ import annotations

import difflib
import hashlib
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .. import __version__
from ..config import Config
from ..config.targets import cost_lines
from ..controller import SWITCH_HYSTERESIS, filter_coefficient, inner_constants
from ..controller.sampled import FAULT_BITS
from ..errors import ConfigError
from ..pipeline import law_from_config
from ..reference import REST_SPEED

__all__ = [
    "C_FILES",
    "CExport",
    "CReference",
    "CheckReport",
    "check_export",
    "check_folder",
    "controller_code",
    "export_command",
    "render_c",
]

C_FILES = ("balbot_controller.h", "balbot_controller.c")
"""The files an export writes."""

_FUNCS = ("sin", "cos", "atan", "atan2", "hypot", "fmod", "sqrt")


@dataclass(frozen=True)
class CReference:
    """One scenario's reference generator: C name, description, body lines."""

    cname: str
    description: str
    body: tuple[str, ...]


@dataclass(frozen=True)
class CExport:
    """The rendered files (name -> text) and what they hold."""

    files: dict[str, str]
    references: tuple[CReference, ...]
    skipped: tuple[str, ...]


class _Lit:
    """Formats a constant as a C literal of the export's precision."""

    def __init__(self, real: str) -> None:
        self.real = real

    def __call__(self, value: float) -> str:
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"cannot export the non-finite constant {value!r} as C")
        text = repr(value) if self.real == "double" else f"{value:.9g}"
        if not re.search(r"[.e]", text):
            text += ".0"
        if self.real == "float":
            text += "f"
        return f"({text})" if text.startswith("-") else text


def _cname(name: str) -> str:
    c = re.sub(r"[^A-Za-z0-9_]", "_", name)
    return c if re.match(r"[A-Za-z_]", c) else f"s_{c}"


def _reference(scen: Any, lit: _Lit, real: str) -> CReference | None:
    o = dict(scen.options)
    kind = scen.reference
    fn = "" if real == "double" else "f"
    decl = f"const {real}"
    body: tuple[str, ...]
    if kind == "circle":
        (cx, cy), radius, speed = o["center"], o["radius"], o["speed"]
        om = speed / radius  # the expressions of circle_reference, constant parts first
        body = (
            f"{decl} s = sin{fn}({lit(om)} * t);",
            f"{decl} c = cos{fn}({lit(om)} * t);",
            f"px = {lit(cx)} + {lit(radius)} * s;",
            f"py = {lit(cy)} - {lit(radius)} * c;",
            f"vx = {lit(radius * om)} * c;",
            f"vy = {lit(radius * om)} * s;",
            f"ax = {lit(-radius * om**2)} * s;",
            f"ay = {lit(radius * om**2)} * c;",
            f"jx = {lit(-radius * om**3)} * c;",
            f"jy = {lit(-radius * om**3)} * s;",
        )
        desc = f"scenario {scen.name!r}: circle of radius {radius:g} m about ({cx:g}, {cy:g}) at {speed:g} m/s"
    elif kind == "line":
        (x0, y0), heading, speed = o["start"], o["heading"], o["speed"]
        vx, vy = speed * math.cos(heading), speed * math.sin(heading)
        body = (
            f"px = {lit(x0)} + {lit(vx)} * t;",
            f"py = {lit(y0)} + {lit(vy)} * t;",
            f"vx = {lit(vx)};",
            f"vy = {lit(vy)};",
            f"ax = {lit(0.0)};",
            f"ay = {lit(0.0)};",
            f"jx = {lit(0.0)};",
            f"jy = {lit(0.0)};",
        )
        desc = f"scenario {scen.name!r}: line from ({x0:g}, {y0:g}), heading {math.degrees(heading):g} deg"
        desc += f", {speed:g} m/s"
    elif kind == "figure8":
        (cx, cy), a, period = o["center"], o["size"], o["period"]
        w = 2.0 * math.pi / period
        body = (
            f"{decl} s1 = sin{fn}({lit(w)} * t);",
            f"{decl} c1 = cos{fn}({lit(w)} * t);",
            f"{decl} s2 = sin{fn}({lit(2 * w)} * t);",
            f"{decl} c2 = cos{fn}({lit(2 * w)} * t);",
            f"px = {lit(cx)} + {lit(a)} * s1;",
            f"py = {lit(cy)} + {lit(0.5 * a)} * s2;",
            f"vx = {lit(a * w)} * c1;",
            f"vy = {lit(a * w)} * c2;",
            f"ax = {lit(-a * w * w)} * s1;",
            f"ay = {lit(-2.0 * a * w * w)} * s2;",
            f"jx = {lit(-a * w**3)} * c1;",
            f"jy = {lit(-4.0 * a * w**3)} * c2;",
        )
        desc = f"scenario {scen.name!r}: figure eight of half-width {a:g} m about ({cx:g}, {cy:g}), period {period:g} s"
    else:
        return None
    return CReference(cname=_cname(scen.name), description=desc, body=body)


def _environment() -> Any:
    import jinja2

    return jinja2.Environment(
        loader=jinja2.PackageLoader("balbot_cli.export", "templates"),
        autoescape=False,
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
    )


def render_c(config: Config, precision: str = "double") -> CExport:
    """Render ``balbot_controller.h`` and ``balbot_controller.c`` for a config.

    Parameters
    ----------
    config : Config
        A loaded config with a ``[firmware]`` table (its sample time and velocity filter
        are part of the controller).
    precision : {"double", "float"}
        The C type used throughout.

    Raises
    ------
    ConfigError
        Without ``[firmware]``, or when two scenarios map to the same C name.
    """
    if precision not in ("double", "float"):
        raise ConfigError(f"--float {precision}: expected double or float")
    fw = config.firmware
    if fw is None:
        raise ConfigError(
            f"{config.source}: the C export needs a [firmware] table (sample_time, delay, velocity_cutoff_hz): "
            "the controller it exports is the sampled one (see examples/firmware.toml)"
        )
    real = precision
    lit = _Lit(real)
    law = law_from_config(config)
    ci = inner_constants(law)
    ff = law.acceleration_ff
    o = law.outer
    beta = filter_coefficient(fw.sample_time, fw.velocity_cutoff_hz)
    two_over_pi = 2.0 / math.pi
    sha = hashlib.sha256(config.text.encode("utf-8")).hexdigest()
    name = Path(config.source).name if config.source.endswith(".toml") else config.source
    p = law.robot
    constants = [
        ("BALBOT_SAMPLE_TIME", lit(fw.sample_time), "s, call balbot_step at this period"),
        ("BALBOT_DELAY", lit(fw.delay), "s, sensor-to-torque delay the config was verified with"),
        ("BALBOT_K10", lit(ci.k10), "N m/rad, tilt gain (eq. 32)"),
        ("BALBOT_K11", lit(ci.k11), "N m s/rad, tilt-rate gain"),
        ("BALBOT_K20", lit(ci.k20), "N m s/m, velocity gain"),
        ("BALBOT_YAW_K", lit(ci.k), "1/s, yaw-rate gain (eq. 29)"),
        ("BALBOT_FEEDFORWARD", "1" if ci.feedforward else "0", "theta''_d fed forward"),
        ("BALBOT_A1", lit(o.a1), "1/s, e1 -> v_d (eq. 25)"),
        ("BALBOT_A2", lit(o.a2), "rad/s, e2 -> theta'_d"),
        ("BALBOT_A3", lit(o.a3), "1/s, e3 -> theta'_d"),
        ("BALBOT_D0", lit(o.d0), "m, distance scale of w1, w2 (eq. 24)"),
        ("BALBOT_A0", lit(o.a0), "1/s, along-track gain (0: the paper's law)"),
        ("BALBOT_SWITCH_HYSTERESIS", lit(SWITCH_HYSTERESIS), "m, sgn(d_v) hysteresis"),
        ("BALBOT_MAX_HOLD", f"{fw.max_hold}u", "samples a non-finite measurement is bridged by its last value"),
        ("BALBOT_WHEEL_RADIUS", lit(p.r), "m, r: the odometry's wheel radius"),
        ("BALBOT_AXLE_LENGTH", lit(p.b), "m, b: distance between the wheel centres"),
    ]
    steps = 1.0 / fw.sample_time
    if abs(steps - round(steps)) <= 1e-9 * steps:
        constants.append(("BALBOT_STEPS_PER_SECOND", f"{round(steps)}u", "samples per second (1 / BALBOT_SAMPLE_TIME)"))
    exc = fw.excitation
    if exc is not None:
        constants += [
            ("BALBOT_EXCITATION_AMPLITUDE", lit(exc.amplitude), "N m, the identification PRBS on u1 and u2"),
            ("BALBOT_EXCITATION_PERIOD", f"{exc.period}u", "steps between its sign changes"),
            ("BALBOT_EXCITATION_START", f"{exc.start}u", "its first step"),
            ("BALBOT_EXCITATION_LFSR0", f"0x{exc.lfsr0:08x}u", "the LFSR at balbot_init (from its seed)"),
        ]
        if exc.stop >= 0:
            constants.append(("BALBOT_EXCITATION_STOP", f"{exc.stop}u", "the first step without it"))
    if config.sensors is not None and config.sensors.encoder_cpr is not None:
        constants.append(("BALBOT_ENCODER_CPR", f"{config.sensors.encoder_cpr}", "encoder counts per wheel revolution"))
    if beta is not None:
        constants.append(
            ("BALBOT_FILTER_BETA", lit(beta), f"1 - exp(-2 pi f_c Ts), f_c = {fw.velocity_cutoff_hz:g} Hz")
        )
    if ci.lim is not None:
        constants.append(("BALBOT_TAU_MAX", lit(ci.lim), "N m, torque limit per wheel"))
    refs: list[CReference] = []
    skipped: list[str] = []
    seen: dict[str, str] = {}
    for scen in config.scenarios:
        ref = _reference(scen, lit, real)
        if ref is None:
            skipped.append(f"scenario {scen.name!r} ({scen.reference}) has no closed-form generator: not exported")
            continue
        if ref.cname in seen:
            raise ConfigError(
                f"{config.source}: scenarios {seen[ref.cname]!r} and {scen.name!r} both become balbot_ref_{ref.cname}"
            )
        seen[ref.cname] = scen.name
        refs.append(ref)
    provenance = [
        f"tilt/velocity gains (eq. 32): k10 = {float(ci.k10)!r} N m/rad, k11 = {float(ci.k11)!r} N m s/rad,",
        f"    k20 = {float(ci.k20)!r} N m s/m",
        f"yaw (eq. 29): k = {float(ci.k)!r} 1/s, feed-forward {'on' if ci.feedforward else 'off'}",
        f"outer (eq. 25): a1 = {float(o.a1)!r} 1/s, a2 = {float(o.a2)!r} rad/s, a3 = {float(o.a3)!r} 1/s,",
        f"    d0 = {float(o.d0)!r} m, a0 = {float(o.a0)!r} 1/s",
        f"sample time {float(fw.sample_time)!r} s, delay {float(fw.delay)!r} s, velocity filter "
        + ("none" if fw.velocity_cutoff_hz is None else f"{float(fw.velocity_cutoff_hz)!r} Hz"),
        "torque limit " + ("none" if ci.lim is None else f"{float(ci.lim)!r} N m per wheel"),
        "acceleration feedforward "
        + ("off" if ff is None else f"on (n = {ff.n!r} kg m, m0 l g = {ff.mlg!r} N m, q = {ff.q!r} kg m^2)"),
    ]
    if exc is not None:
        provenance.append(
            f"excitation {exc.amplitude!r} N m every {exc.period} steps from step {exc.start}"
            + ("" if exc.stop < 0 else f" to {exc.stop}")
        )
    fns = {f: f if real == "double" else f + "f" for f in _FUNCS}
    ctx = {
        "version": __version__,
        "config_name": name,
        "sha256": sha,
        "float_option": "" if real == "double" else " --float float",
        "real": real,
        "bits": 64 if real == "double" else 32,
        "provenance": provenance,
        "costs": cost_lines(real),
        "constants": constants,
        "max_len": max(len(n) + len(v) for n, v, _ in constants),
        "fault_bits": [(n, f"0x{v:03x}u", meaning) for n, v, meaning in FAULT_BITS],
        "fault_len": max(len(n) for n, _, _ in FAULT_BITS) + 6,
        "references": refs,
        "skipped": skipped,
        "beta": beta,
        "a0": o.a0,
        "feedforward": ci.feedforward,
        "tau_max": ci.lim,
        "aff_note": "" if ff is None else " with the acceleration feedforward",
        "excitation": None if exc is None else {"start": exc.start, "stop": exc.stop if exc.stop >= 0 else None},
        "aff": None
        if ff is None
        else {
            "n": lit(ff.n),
            "mlg": lit(ff.mlg),
            "half_mlg": lit(0.5 * ff.mlg),
            "q": lit(ff.q),
            "two_q": lit(2.0 * ff.q),
            "rm": lit(ff.rm),
            "rml": lit(ff.rml),
        },
        "f": fns,
        "lit": lit,
        "zero": lit(0.0),
        "one": lit(1.0),
        "pi": lit(math.pi),
        "two_pi": lit(2.0 * math.pi),
        "two_over_pi": lit(two_over_pi),
        "rest_speed": REST_SPEED,
        "c": {
            "f0": lit(two_over_pi / o.d0),
            "g0": lit(two_over_pi / o.d0**3),
            "minus_k": lit(-ci.k),
            "minus_k11": lit(-ci.k11),
            "jx_ml2": lit(ci.jx_ml2),
            "jz": lit(ci.jz),
            "j5w": lit(ci.j5w),
            "two_r_b": lit(ci.two_r_b),
            "jxz": lit(ci.jxz),
            "ml": lit(ci.ml),
        },
    }
    env = _environment()
    files = {fname: env.get_template(f"{fname}.j2").render(**ctx) for fname in C_FILES}
    return CExport(files=files, references=tuple(refs), skipped=tuple(skipped))


_COMMENT = re.compile(r"/\*.*?\*/|//[^\n]*", re.S)
_PROVENANCE = re.compile(r"^#define BALBOT_(?:VERSION|CONFIG_SHA256) .*$", re.M)


def controller_code(text: str) -> str:
    """What an exported file *is* as a controller: its code and constants.

    Comments (the header's provenance, the config's name, explanations) and the
    ``BALBOT_VERSION`` / ``BALBOT_CONFIG_SHA256`` defines are removed, trailing white space
    is stripped and empty lines are dropped. Two exports with the same ``controller_code``
    compile to the same controller.
    """
    code = _PROVENANCE.sub("", _COMMENT.sub("", text))
    return "\n".join(line.rstrip() for line in code.splitlines() if line.strip())


def check_export(export: CExport, folder: Path, max_lines: int = 20) -> list[str]:
    """Differences between the controller rendered and the one in ``folder`` (empty: up to date).

    The files are compared as :func:`controller_code` (code and constants; comments and the
    provenance defines do not count: a comment-only edit of the config changes its SHA-256
    in the header, not the controller). Returns one line per missing file and the first
    ``max_lines`` lines of a unified diff (of that code) per differing file.
    """
    out: list[str] = []
    for fname, text in export.files.items():
        path = folder / fname
        try:
            have = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            out.append(f"{path}: missing")
            continue
        except (OSError, UnicodeDecodeError) as exc:
            out.append(f"{path}: cannot read: {getattr(exc, 'strerror', None) or exc}")
            continue
        mine, theirs = controller_code(have), controller_code(text)
        if mine == theirs:
            continue
        diff = list(
            difflib.unified_diff(
                mine.splitlines(),
                theirs.splitlines(),
                f"{path} (in the folder)",
                f"{fname} (from the config)",
                lineterm="",
            )
        )
        out.append(f"{path}: differs from what the config generates (code and constants, comments left out):")
        out += diff[:max_lines] + ([f"... ({len(diff) - max_lines} more diff lines)"] if len(diff) > max_lines else [])
    return out


@dataclass(frozen=True)
class CheckReport:
    """The outcome of ``balbot export c --check``: pass or fail, lines for stdout, one message."""

    ok: bool
    lines: tuple[str, ...]
    message: str


_BITS = re.compile(r"^#define BALBOT_REAL_BITS (\d+)", re.M)


def export_command(config_path: str, out: Path, precision: str, check: bool = False) -> str:
    """The ``balbot export c`` command line that writes (or checks) ``out`` in ``precision``."""
    return (
        f"balbot export c --config {config_path} --out {out}"
        + (" --float float" if precision == "float" else "")
        + (" --check" if check else "")
    )


def check_folder(export: CExport, folder: Path, config_path: str, precision: str) -> CheckReport:
    """``balbot export c --check``: is the controller in ``folder`` the one the config generates?

    On a difference the message names the command that fixes it: the same check with the
    other ``--float`` when the folder holds the other precision's export, else the export
    that regenerates the folder (with ``--float float`` for a float export). When only the
    provenance differs (a comment-only edit of the config, another balbot version), the
    check passes and says so.
    """
    diffs = check_export(export, folder)
    header = folder / "balbot_controller.h"
    if diffs:
        try:
            bits = _BITS.search(header.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError):
            bits = None
        held = None if bits is None else {"32": "float", "64": "double"}.get(bits.group(1))
        if held is not None and held != precision:  # every line differs: no diff, the right check
            message = (
                f"{folder}: holds the {held} export, this check was of the {precision} one; check it with "
                f"`{export_command(config_path, folder, held, check=True)}`"
            )
            return CheckReport(ok=False, lines=(), message=message)
        else:
            message = (
                f"{folder}: the exported controller is not what {config_path} generates; regenerate it with "
                f"`{export_command(config_path, folder, precision)}`"
            )
        return CheckReport(ok=False, lines=tuple(diffs), message=message)
    stale = [
        name for name, text in export.files.items() if (folder / name).read_text(encoding="utf-8") != text
    ]  # only provenance (comments, version, config SHA-256) differs
    note = (
        f" (the controller; the provenance in {', '.join(stale)} is older: "
        f"`{export_command(config_path, folder, precision)}` refreshes it)"
        if stale
        else ""
    )
    return CheckReport(ok=True, lines=(), message=f"{folder}: up to date with {config_path}{note}")

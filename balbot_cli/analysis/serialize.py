"""The analysis as JSON-ready values (``balbot analyze --json``, ``analysis.json``).

JSON has no infinity, and a margin can be infinite (the loop tolerates any change of
that kind) or not exist at all (an unstable loop has no margins; a frequency where no
crossover is). The two read differently here: an infinite value is the string ``"inf"``
(or ``"-inf"``), one that does not exist is ``null``; every other value is a number:

* stable loop, no boundary above: ``gain_margin`` and ``gain_margin_db`` ``"inf"``, their
  ``phase_crossover_rad_s`` ``null``; none below: ``gain_margin_lower`` ``0`` (the gain may
  fall to zero), ``gain_margin_lower_db`` ``"-inf"``, ``phase_crossover_lower_rad_s`` ``null``;
* no gain crossover: ``phase_margin_deg`` and ``delay_margin_s`` ``"inf"``, their
  crossover frequencies ``null``; a disk covering every gain: ``disk_gain_margin_db``
  ``"inf"``; T identically zero: ``peak_complementary_db`` ``"-inf"``;
* a peak reached as w -> infinity: its ``*_rad_s`` ``"inf"``;
* an unstable loop: every margin ``null``.

``float("inf")`` in Python and ``str2double("inf")`` in MATLAB read the strings back.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .cascade import CascadeAnalysis
from .margins import LoopAnalysis, Margins
from .rootlocus import RootLocus
from .run import Analysis

__all__ = ["as_dict", "cascade_dict", "loop_dict", "margins_dict"]


def _num(x: float | None) -> float | None:
    """A finite float, or ``None`` (JSON null) for a missing or infinite value."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _pairs(z: np.ndarray) -> list[list[float]]:
    return [[float(np.real(c)), float(np.imag(c))] for c in np.asarray(z, dtype=complex)]


def _value(x: float | None, missing: float | None = None) -> float | str | None:
    """A number; ``"inf"``/``"-inf"`` for an infinite one (or ``missing`` for ``None``); else ``null``."""
    if x is None:
        x = missing
    if x is None:
        return None
    x = float(x)
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return None if math.isnan(x) else x


def margins_dict(m: Margins) -> dict[str, Any]:
    """The margins as plain JSON values (see the module notes: ``"inf"`` infinite, ``null`` none)."""
    inf = math.inf if m.stable else None  # a stable loop's missing margin is infinite; an unstable loop has none
    zero = 0.0 if m.stable else None
    return {
        "stable": m.stable,
        "gain_margin_db": _value(m.gain_margin_db, inf),
        "gain_margin_lower_db": _value(m.gain_margin_lower_db, None if inf is None else -inf),
        "phase_margin_deg": _value(m.phase_margin_deg, inf),
        "delay_margin_s": _value(m.delay_margin_s, inf),
        "disk_margin": _value(m.disk_margin),
        "disk_gain_margin_db": _value(m.disk_gain_margin_db, inf),
        "disk_phase_margin_deg": _value(m.disk_phase_margin_deg),
        "peak_sensitivity_db": _value(m.peak_sensitivity_db),
        "peak_complementary_db": _value(m.peak_complementary_db, None if inf is None else -inf),
        "gain_margin": _value(m.gain_margin, inf),
        "gain_margin_lower": _value(m.gain_margin_lower, zero),
        "phase_crossover_rad_s": _value(m.phase_crossover_rad_s),
        "phase_crossover_lower_rad_s": _value(m.phase_crossover_lower_rad_s),
        "gain_crossover_rad_s": _value(m.gain_crossover_rad_s),
        "delay_crossover_rad_s": _value(m.delay_crossover_rad_s),
        "gain_crossovers_rad_s": [float(w) for w in m.gain_crossovers_rad_s],
        "phase_margins_deg": [float(p) for p in m.phase_margins_deg],
        "peak_sensitivity_rad_s": _value(m.peak_sensitivity_rad_s),
        "peak_complementary_rad_s": _value(m.peak_complementary_rad_s),
        "open_loop_unstable_poles": m.open_loop_unstable_poles,
        "encirclements": m.encirclements,
    }


def loop_dict(la: LoopAnalysis) -> dict[str, Any]:
    """One loop: its margins (flat), ``poles`` as [re, im] and a description."""
    d = {"loop": la.loop.description, **margins_dict(la.margins), "poles": _pairs(la.poles)}
    if la.loop.discrete:
        d["poles_domain"] = "z"
        d["poles_s"] = _pairs(la.poles_s)
        d["sample_time_s"] = la.loop.dt
        d["delay_s"] = la.loop.delay
    else:
        d["poles_domain"] = "s"
    return d


def _locus_dict(rl: RootLocus) -> dict[str, Any]:
    return {
        "nominal_gain": rl.nominal_gain,
        "kappa_range": [float(rl.gains[0]), float(rl.gains[-1])],
        "stable_kappa_lower": None if rl.lower is None else rl.lower.kappa,
        "stable_kappa_upper": None if rl.upper is None else rl.upper.kappa,
        "crossings": [
            {"kappa": b.kappa, "omega_rad_s": b.omega, "pole": _pairs(np.array([b.pole]))[0]} for b in rl.crossings
        ],
        "open_loop_poles": _pairs(rl.open_loop_poles),
        "open_loop_zeros": _pairs(rl.open_loop_zeros),
    }


_WORST = {
    "gain_margin_db": min,
    "gain_margin_lower_db": max,
    "phase_margin_deg": min,
    "delay_margin_s": min,
    "disk_margin": min,
    "peak_sensitivity_db": max,
    "peak_complementary_db": max,
}


def cascade_dict(c: CascadeAnalysis) -> dict[str, Any]:
    """The cascade as JSON values; its flat margin keys are the worst over the u1 and u2 breaks."""
    if not c.available:
        return {"available": False, "reason": c.reason, "poles": []}
    loops = {la.loop.name.removeprefix("cascade-"): loop_dict(la) for la in c.loops}
    flat: dict[str, Any] = {}
    for key, pick in _WORST.items():
        vals = [float(v[key]) for v in loops.values() if v[key] is not None]  # float("inf") reads "inf"
        flat[key] = _value(pick(vals)) if vals else None
    extra: dict[str, Any] = {}
    if c.along_track_gain != 0.0:  # the paper's law keeps its output as it was
        z, zp = c.along_track_mode, c.along_track_predicted
        extra["along_track"] = {
            "a0_per_s": c.along_track_gain,
            "mode": None if z is None else _pairs(np.array([z]))[0],
            "predicted": None if zp is None else _pairs(np.array([zp]))[0],
        }
    return {
        "available": True,
        "reason": c.reason,
        "speed_m_s": c.speed,
        "states": list(c.states),
        "poles": _pairs(c.eigenvalues),
        "marginal_poles": _pairs(c.marginal),
        "inner_poles": _pairs(c.inner_poles),
        "outer_poles": _pairs(c.outer_poles),
        "time_scale_separation": _num(c.separation),
        "along_track_coupling": _num(c.along_track_coupling),
        "margins_note": "flat margin keys: the worst of the loop-at-a-time margins at u1 and u2 (see loops)",
        **flat,
        **extra,
        "loops": loops,
    }


def as_dict(a: Analysis) -> dict[str, Any]:
    """The whole analysis as one JSON-ready object (keys ``tilt_loop``, ``yaw_loop``, ``cascade``,
    ``firmware_model``: the sampled controller the sampled loops are of, and with a sample time the
    cascade's ``sampled_loops``)."""
    loci = {rl.name: _locus_dict(rl) for rl in a.loci}
    tilt = loop_dict(a.tilt)
    tilt["sampled"] = loop_dict(a.tilt_sampled) if a.tilt_sampled else None
    tilt["root_loci"] = {"kappa": loci["tilt"], "k10": loci["k10"], "k11": loci["k11"], "k20": loci["k20"]}
    yaw = loop_dict(a.yaw)
    yaw["sampled"] = loop_dict(a.yaw_sampled) if a.yaw_sampled else None
    yaw["root_loci"] = {"k": loci["yaw"]}
    cascade = cascade_dict(a.cascade)
    if a.cascade_sampled_loops:
        cascade["sampled_loops"] = {la.loop.name.removeprefix("cascade-"): loop_dict(la) for la in a.cascade_sampled}
    fw = a.firmware
    return {
        "v0_m_s": a.v0,
        "gains": {"k10": a.gains.k10, "k11": a.gains.k11, "k20": a.gains.k20, "k": a.yaw_k},
        "sample_time_s": a.sample_time,
        "delay_s": a.delay,
        "notes": list(a.notes),
        "tilt_loop": tilt,
        "yaw_loop": yaw,
        "cascade": cascade,
        "firmware_model": None
        if fw is None
        else {
            "sample_time_s": fw.sample_time,
            "delay_s": fw.delay,
            "filter_beta": fw.beta,
            "velocity": fw.velocity,
            "yaw_rate": fw.yaw_rate,
            "odometry": fw.odometry,
        },
    }

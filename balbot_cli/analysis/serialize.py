"""The analysis as JSON-ready values (``balbot analyze --json``, ``analysis.json``)."""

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


def margins_dict(m: Margins) -> dict[str, Any]:
    """The margins as plain JSON values (``None`` where a margin does not exist)."""
    return {
        "stable": m.stable,
        "gain_margin_db": _num(m.gain_margin_db),
        "gain_margin_lower_db": _num(m.gain_margin_lower_db),
        "phase_margin_deg": _num(m.phase_margin_deg),
        "delay_margin_s": _num(m.delay_margin_s),
        "disk_margin": _num(m.disk_margin),
        "disk_gain_margin_db": _num(m.disk_gain_margin_db),
        "disk_phase_margin_deg": _num(m.disk_phase_margin_deg),
        "peak_sensitivity_db": _num(m.peak_sensitivity_db),
        "peak_complementary_db": _num(m.peak_complementary_db),
        "gain_margin": _num(m.gain_margin),
        "gain_margin_lower": _num(m.gain_margin_lower),
        "phase_crossover_rad_s": _num(m.phase_crossover_rad_s),
        "phase_crossover_lower_rad_s": _num(m.phase_crossover_lower_rad_s),
        "gain_crossover_rad_s": _num(m.gain_crossover_rad_s),
        "delay_crossover_rad_s": _num(m.delay_crossover_rad_s),
        "gain_crossovers_rad_s": [float(w) for w in m.gain_crossovers_rad_s],
        "phase_margins_deg": [float(p) for p in m.phase_margins_deg],
        "peak_sensitivity_rad_s": _num(m.peak_sensitivity_rad_s),
        "peak_complementary_rad_s": _num(m.peak_complementary_rad_s),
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
        vals = [v[key] for v in loops.values() if v[key] is not None]
        flat[key] = pick(vals) if vals else None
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

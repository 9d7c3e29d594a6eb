"""The report's robot and design sections: parameters, coefficients of eqs. (34)-(36), gains, poles."""

from __future__ import annotations

from typing import Any

from ..controller import outer_law
from ..numfmt import fmt_complex
from ..pipeline import PipelineResult
from ..pipeline.summary_types import Summary
from .report_common import cell, fmt_list

__all__ = ["design_section", "robot_section"]


_ROBOT_ROWS = (
    ("m0", "kg", "mass of the main body"),
    ("mw", "kg", "mass of one wheel (an ideal disk)"),
    ("Jx", "kg m\u00b2", "moment of inertia of the body about its CG, forward axis x"),
    ("Jy", "kg m\u00b2", "moment of inertia of the body about its CG, axle axis y (tilt)"),
    ("Jz", "kg m\u00b2", "moment of inertia of the body about its CG, vertical axis z"),
    ("l", "m", "distance of the body's CG from the wheel axle"),
    ("r", "m", "wheel radius"),
    ("b", "m", "axle length, distance between the wheel centres"),
    ("g", "m/s\u00b2", "gravitational acceleration"),
    ("tau_max", "N m", "actuator limit per wheel (the controller saturates at it)"),
)


def robot_section(cfg: Any) -> dict[str, Any]:
    """The robot section: every parameter of ``[robot]`` with its unit and meaning."""
    rows = []
    for name, unit, what in _ROBOT_ROWS:
        rows.append(
            {
                "symbol": name,
                "value": cell(f"robot.{name}", getattr(cfg.robot, name), none="unlimited"),
                "unit": unit,
                "description": what,
            }
        )
    return {"rows": rows}


_COEFFICIENTS = (
    ("c0", "N m", "-m0 l g", "34"),
    ("c1", "kg m", "-(m0 l + (m0 + 3 mw) r)", "34"),
    ("c2", "kg m\u00b2", "Jy + m0 l\u00b2 + m0 l r", "35"),
    ("c3", "kg\u00b2 m\u00b3", "((Jy + m0 l\u00b2)(m0 + 3 mw) - (m0 l)\u00b2) r", "35"),
    ("d1", "kg\u00b2 m\u00b3/s\u00b2", "-m0 l g r (m0 + 3 mw)", "36"),
)
_GAINS = (
    ("k10", "N m/rad", "tilt"),
    ("k11", "N m s/rad", "tilt rate"),
    ("k20", "N m s/m", "velocity error"),
)
_OUTER = (
    ("a0", "1/s", "d_v \u2192 v_d, along-track term (not in the paper; as in Kanayama's law)"),
    ("a1", "1/s", "e1 \u2192 v_d, eq. (23)"),
    ("a2", "rad/s", "e2 \u2192 \u03b8'_d, eq. (25)"),
    ("a3", "1/s", "e3 \u2192 \u03b8'_d, eq. (25)"),
    ("d0", "m", "distance scale of the weights w1, w2, eq. (24)"),
)


_FEEDFORWARD = (
    ("n", "n = m0 l + r (m0 + 3 mw)", "kg m"),
    ("mlg", "m0 l g", "N m"),
    ("q", "q = Jx \u2212 Jz + m0 l\u00b2 + r m0 l", "kg m\u00b2"),
    ("rm", "r (m0 + 3 mw)", "kg m"),
    ("rml", "r m0 l", "kg m\u00b2"),
)
TILT_LAW = "u2 = \u2212k11 \u03b1\u2032 \u2212 k10 \u03b1 + k20 (v_d \u2212 v), eq. (32)"
TILT_LAW_FF = (
    "u2 = u_r \u2212 k11 (\u03b1\u2032 \u2212 \u03b1_r\u2032) \u2212 k10 (\u03b1 \u2212 \u03b1_r) "
    "+ k20 (v_d \u2212 v), "
    "with \u03b1_r = n v_r\u2032 / D, D = m0 l g + q \u03b8_r\u2032\u00b2 (at least m0 l g / 2), "
    "u_r = r (m0 + 3 mw) v_r\u2032 \u2212 r m0 l \u03b8_r\u2032\u00b2 \u03b1_r: eq. (32) about the reference's lean"
)
YAW_LAW = "w = \u03b8\u2033_d \u2212 k (\u03b8\u2032 \u2212 \u03b8\u2032_d), eq. (29)"
YAW_LAW_NO_FF = "w = \u2212k (\u03b8\u2032 \u2212 \u03b8\u2032_d): eq. (29) without the feed-forward of \u03b8\u2033_d"


def _laws(cfg: Any) -> dict[str, Any]:
    """The tilt and yaw laws the controller runs, with the feedforward's constants when it is on."""
    from ..design import acceleration_feedforward

    on = cfg.controller.inner.acceleration_feedforward
    constants = []
    if on:
        ff = acceleration_feedforward(cfg.robot)
        constants = [
            {"name": formula, "value": cell(f"design.feedforward.{key}", getattr(ff, key)), "unit": unit}
            for key, formula, unit in _FEEDFORWARD
        ]
    return {
        "tilt_law": TILT_LAW_FF if on else TILT_LAW,
        "feedforward_constants": constants,
        "yaw_law": YAW_LAW if cfg.controller.yaw.feedforward else YAW_LAW_NO_FF,
    }


def design_section(result: PipelineResult, summary: Summary) -> dict[str, Any]:
    """The design section: coefficients of eqs. (34)-(36), gains, poles, yaw and outer gains, separation."""
    from ..design import pole_info

    d = result.design
    sd = summary.design
    assert sd.coefficients is not None and sd.separation is not None  # a fresh summary has them
    c = sd.coefficients.to_json()
    coeffs = [
        {"name": k, "value": cell(f"design.coefficients.{k}", c[k]), "unit": u, "formula": f, "eq": e}
        for k, u, f, e in _COEFFICIENTS
    ]
    gains = [{"name": k, "value": cell(f"design.{k}", getattr(sd, k)), "unit": u, "what": w} for k, u, w in _GAINS]
    poles = [
        {
            "pole": {"key": f"design.poles.{i}", "text": fmt_complex(p.pole)},
            "wn": cell(f"design.wn.{i}", p.wn),
            "zeta": cell(f"design.zeta.{i}", p.zeta),
            "stable": p.pole.real < 0,
        }
        for i, p in enumerate(pole_info(d.poles))
    ]
    requested = None if d.requested is None else fmt_list(d.requested)
    shown = sd.outer.to_json()  # a0 only when the along-track term is on
    outer = [
        {"name": k, "value": cell(f"design.outer.{k}", shown[k]), "unit": u, "what": w}
        for k, u, w in _OUTER
        if k in shown
    ]
    sep = sd.separation
    separation = {
        "inner_rate": cell("design.separation.inner_rate", sep.inner_rate),
        "outer_rate": cell("design.separation.outer_rate", sep.outer_rate),
        "ratio": cell("design.separation.ratio", sep.ratio),
        "required": cell("design.separation.required", sep.required),
        "ok": bool(sep.ok),
    }
    a0 = sd.outer.a0
    return {
        "source": "poles placed by eq. (39)"
        if d.requested is not None
        else (f"LQR on eq. (31), {d.lqr.text()}" if d.lqr is not None else "gains given in the config"),
        "requested": requested,
        "coefficients": coeffs,
        "gains": gains,
        "poles": poles,
        "yaw_k": cell("design.yaw_k", sd.yaw_k),
        "yaw_pole": cell("design.yaw_pole", sd.yaw_pole),
        "feedforward": "yes" if sd.feedforward else "no",
        "acceleration_feedforward": sd.acceleration_feedforward,
        "outer": outer,
        # the paper's law keeps the heading "eqs. (23)-(25)" alone (and its report as it was)
        "outer_law": None if a0 == 0 else outer_law(a0),
        "separation": separation,
        "unstable": d.unstable,
        **_laws(result.config),
    }

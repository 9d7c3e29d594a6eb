"""The output of ``balbot validate``: a short human summary of a valid config."""

from __future__ import annotations

from ..config import Config

__all__ = ["config_summary"]


def config_summary(cfg: Config) -> str:
    """A short human summary of a valid config."""
    from ..design import closed_loop_poles, pole_info
    from ..pipeline import resolve_gains

    p = cfg.robot
    c = cfg.controller
    gains = resolve_gains(cfg)
    poles = closed_loop_poles(p, gains)
    lines = [
        f"{cfg.source}: OK",
        f"robot: m0 = {p.m0:g} kg, mw = {p.mw:g} kg, l = {p.l:g} m, r = {p.r:g} m, b = {p.b:g} m, "
        f"Jx/Jy/Jz = {p.Jx:g}/{p.Jy:g}/{p.Jz:g} kg m^2, g = {p.g:g} m/s^2"
        + (f", tau_max = {p.tau_max:g} N m" if p.tau_max else ""),
        f"inner loop: k10 = {gains.k10:.6g} N m/rad, k11 = {gains.k11:.6g} N m s/rad, "
        f"k20 = {gains.k20:.6g} N m s/m"
        + (" (from poles)" if c.inner.poles else (" (LQR)" if c.inner.lqr else " (given)")),
        "  poles: " + ", ".join(f"{_z(i.pole)} (wn {i.wn:.3g} rad/s, zeta {i.zeta:.3g})" for i in pole_info(poles)),
        f"yaw loop: k = {c.yaw.k:g} 1/s (pole {-c.yaw.k:g}), feedforward {'on' if c.yaw.feedforward else 'off'}",
        f"outer loop: a1 = {c.outer.a1:g}, a2 = {c.outer.a2:g}, a3 = {c.outer.a3:g}, d0 = {c.outer.d0:g} m"
        + (f", a0 = {c.outer.a0:g} 1/s (along-track term, not the paper's law)" if c.outer.a0 else ""),
        "scenarios: " + (", ".join(f"{s.name} ({s.reference}, {s.duration:g} s)" for s in cfg.scenarios) or "none"),
    ]
    return "\n".join(lines)


def _z(z: complex) -> str:
    if abs(z.imag) < 1e-9 * max(1.0, abs(z)):
        return f"{z.real:.4g}"
    return f"{z.real:.4g}{z.imag:+.4g}j"

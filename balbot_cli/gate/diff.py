"""What changed between two result summaries (gains, poles, margins, metrics).

Pure functions over the JSON-ready summaries of :func:`balbot_cli.pipeline.summarize`;
used by ``balbot check --summary`` and by the report's baseline section.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["LOOP_GROUPS", "Change", "summary_diff"]

_LOOP_FIELDS = (
    ("phase_margin_deg", "deg"),
    ("gain_margin_db", "dB"),
    ("gain_margin_lower_db", "dB"),
    ("delay_margin_s", "s"),
    ("disk_margin", ""),
    ("peak_sensitivity_db", "dB"),
    ("peak_complementary_db", "dB"),
)
_METRIC_FIELDS = (
    ("max_tilt_deg", "deg"),
    ("rms_error", "m"),
    ("final_error", "m"),
    ("settling_time", "s"),
    ("peak_torque", "N m"),
    ("min_v", "m/s"),
    ("fell", ""),
)


@dataclass(frozen=True, kw_only=True)
class Change:
    """One compared figure.

    Attributes
    ----------
    group : str
        ``gains``, ``poles``, a loop of :data:`LOOP_GROUPS` or ``scenario:<name>``.
    name : str
        Figure name.
    old, new : float, str, bool or None
        Baseline and current values (``None``: infinite margin / never settled / absent;
        ``"unstable"``: the loop has no margins because it is unstable).
    unit : str
        Unit.
    """

    group: str
    name: str
    old: object
    new: object
    unit: str

    @property
    def changed(self) -> bool:
        """Whether old and new differ beyond round-off."""
        if isinstance(self.old, float) and isinstance(self.new, float):
            return abs(self.old - self.new) > 1e-9 * max(1.0, abs(self.old), abs(self.new))
        return self.old != self.new

    @property
    def delta(self) -> float | None:
        """new - old for two numbers, else None."""
        if isinstance(self.old, (int, float)) and isinstance(self.new, (int, float)):
            if isinstance(self.old, bool) or isinstance(self.new, bool):
                return None
            return float(self.new) - float(self.old)
        return None


LOOP_GROUPS = ("tilt_loop", "yaw_loop", "tilt_loop_sampled", "yaw_loop_sampled")
"""Summary keys of the loops that are compared (the sampled ones only when present)."""


def _get(loop: dict | None, key: str):
    return None if loop is None else loop.get(key)


def _margin(loop: dict | None, key: str):
    """A loop figure; ``"unstable"`` when the loop has none because it is unstable."""
    if loop is None:
        return None
    if not loop.get("stable", True):
        return "unstable"
    return loop.get(key)


def _pole_text(p) -> str:
    re, im = p
    return f"{re:.4g}" if abs(im) < 1e-12 else f"{re:.4g}{im:+.4g}j"


def summary_diff(baseline: dict, summary: dict) -> tuple[Change, ...]:
    """Every compared figure of two summaries, changed or not (see :attr:`Change.changed`)."""
    out: list[Change] = []
    bd, nd = baseline.get("design", {}), summary.get("design", {})
    for key, unit in (("k10", "N m/rad"), ("k11", "N m s/rad"), ("k20", "N m s/m"), ("yaw_k", "1/s")):
        out.append(Change(group="gains", name=key, old=bd.get(key), new=nd.get(key), unit=unit))
    for key, unit in (("a1", "1/s"), ("a2", "rad/s"), ("a3", "1/s"), ("d0", "m")):
        out.append(
            Change(
                group="gains", name=key, old=bd.get("outer", {}).get(key), new=nd.get("outer", {}).get(key), unit=unit
            )
        )
    bp, np_ = bd.get("poles", []), nd.get("poles", [])
    for i in range(max(len(bp), len(np_))):
        old = _pole_text(bp[i]) if i < len(bp) else None
        new = _pole_text(np_[i]) if i < len(np_) else None
        out.append(Change(group="poles", name=f"pole {i + 1}", old=old, new=new, unit="1/s"))
    for loop in LOOP_GROUPS:
        old_loop, new_loop = baseline.get(loop), summary.get(loop)
        if old_loop is None and new_loop is None:
            continue
        out.append(
            Change(group=loop, name="stable", old=_get(old_loop, "stable"), new=_get(new_loop, "stable"), unit="")
        )
        for key, unit in _LOOP_FIELDS:
            out.append(Change(group=loop, name=key, old=_margin(old_loop, key), new=_margin(new_loop, key), unit=unit))
    names = list(summary.get("scenarios", {}))
    names += [n for n in baseline.get("scenarios", {}) if n not in names]
    for name in names:
        old = baseline.get("scenarios", {}).get(name, {})
        new = summary.get("scenarios", {}).get(name, {})
        for key, unit in _METRIC_FIELDS:
            out.append(Change(group=f"scenario:{name}", name=key, old=old.get(key), new=new.get(key), unit=unit))
    return tuple(out)

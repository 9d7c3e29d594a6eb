"""What changed between two result summaries (gains, poles, margins, metrics), and whether
each change is better or worse.

Pure functions over the summaries of :func:`balbot_cli.pipeline.summarize`;
used by ``balbot check --summary`` and by the report's baseline section. Which direction
is worse comes from the figure schema (:mod:`balbot_cli.figures`): a smaller margin is
worse, a lower gain margin closer to 0 dB is worse, a larger tilt or error is worse.

A change counts as ``unchanged`` when it is within :func:`tolerance` of the baseline:
the larger of an absolute floor per unit (0.001 for deg and dB, 1e-6 otherwise) and
1e-6 of the larger magnitude, so that round-off never reads as a change.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..figures import LOOP_FIGURES, MODEL_FIGURES, SCENARIO_FIGURES, Figure
from ..pipeline.settings import setting_unit
from ..pipeline.summary_types import LOOPS, LoopSummary, Pole, Summary

__all__ = ["LOOP_GROUPS", "Change", "settings_diff", "summary_diff", "tolerance"]

LOOP_GROUPS = LOOPS
"""Summary keys of the loops that are compared (the sampled ones only when present)."""

_ABS_FLOOR = {"deg": 1e-3, "dB": 1e-3}
_COMPARED_LOOP_FIGURES = tuple(f for f in LOOP_FIGURES if f.parent is None)


def tolerance(unit: str, old: float, new: float) -> float:
    """The size of a change (in ``unit``) below which it reads ``unchanged``."""
    return max(_ABS_FLOOR.get(unit, 1e-6), 1e-6 * max(abs(old), abs(new)))


@dataclass(frozen=True, kw_only=True)
class Change:
    """One compared figure.

    Attributes
    ----------
    group : str
        ``config`` (a setting), ``gains``, ``poles``, a loop of :data:`LOOP_GROUPS`,
        ``scenario:<name>`` or ``model:<log>``.
    name : str
        Figure name (its summary key).
    old, new : float, str, bool or None
        Baseline and current values (``None``: infinite margin / never settled / absent;
        ``"unstable"``: the loop has no margins because it is unstable).
    unit : str
        Unit.
    figure : Figure or None
        The figure's schema entry (``None`` for gains and poles: no better or worse).
    exact : bool
        Any difference is a change (a config setting: what the user wrote), not only
        one beyond :func:`tolerance` (a computed figure).
    """

    group: str
    name: str
    old: object
    new: object
    unit: str
    figure: Figure | None = None
    exact: bool = False

    @property
    def changed(self) -> bool:
        """Whether old and new differ beyond :func:`tolerance` (at all, when :attr:`exact`)."""
        if self.exact:
            return self.old != self.new or type(self.old) is not type(self.new)
        if _is_number(self.old) and _is_number(self.new):
            a, b = float(self.old), float(self.new)  # type: ignore[arg-type]
            return abs(a - b) > tolerance(self.unit, a, b)
        return self.old != self.new

    @property
    def delta(self) -> float | None:
        """new - old for two numbers, else None."""
        if _is_number(self.old) and _is_number(self.new):
            return float(self.new) - float(self.old)  # type: ignore[arg-type]
        return None

    @property
    def verdict(self) -> str:
        """``better``, ``worse``, ``unchanged`` or ``changed`` (no direction: gains, poles)."""
        if not self.changed:
            return "unchanged"
        if self.old == "unstable" or self.new == "unstable":
            return "better" if self.old == "unstable" else "worse"
        if self.name == "stable" and isinstance(self.old, bool) and isinstance(self.new, bool):
            return "better" if self.new else "worse"
        if self.name == "fell" and isinstance(self.old, bool) and isinstance(self.new, bool):
            return "worse" if self.new else "better"
        if self.figure is None or self.figure.worse == "none":
            return "changed"
        old = self.old if _is_number(self.old) else None
        new = self.new if _is_number(self.new) else None
        return self.figure.change(old, new)  # type: ignore[arg-type]


def _is_number(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _margin(loop: LoopSummary | None, key: str) -> object:
    """A loop figure; ``"unstable"`` when the loop has none because it is unstable."""
    if loop is None:
        return None
    if not loop.stable:
        return "unstable"
    return loop.figure(key)


def _pole_text(p: Pole) -> str:
    from ..numfmt import fmt_complex

    return fmt_complex(p)


_GAINS = (("k10", "N m/rad"), ("k11", "N m s/rad"), ("k20", "N m s/m"), ("yaw_k", "1/s"))
_OUTER = (("a1", "1/s"), ("a2", "rad/s"), ("a3", "1/s"), ("d0", "m"), ("a0", "1/s"))


def settings_diff(baseline: Summary, summary: Summary) -> list[Change]:
    """Every setting of the two configs (group ``config``; none when the baseline is a
    saved result from before settings were recorded), in the config's order."""
    old, new = baseline.settings, summary.settings
    if old is None or new is None:
        return []
    keys = list(new) + [k for k in old if k not in new]
    return [
        Change(group="config", name=k, old=old.get(k), new=new.get(k), unit=setting_unit(k), exact=True) for k in keys
    ]


def summary_diff(baseline: Summary, summary: Summary) -> tuple[Change, ...]:
    """Every compared figure of two summaries, changed or not (see :attr:`Change.changed`):
    the config's settings, the gains, the poles, the loops, the scenarios."""
    out: list[Change] = settings_diff(baseline, summary)
    bd, nd = baseline.design, summary.design
    for key, unit in _GAINS:
        out.append(Change(group="gains", name=key, old=getattr(bd, key), new=getattr(nd, key), unit=unit))
    for key, unit in _OUTER:
        # a0 (the along-track gain) is in a summary only when it is on: absent means 0
        out.append(Change(group="gains", name=key, old=getattr(bd.outer, key), new=getattr(nd.outer, key), unit=unit))
    bp, np_ = bd.poles, nd.poles
    for i in range(max(len(bp), len(np_))):
        old = _pole_text(bp[i]) if i < len(bp) else None
        new = _pole_text(np_[i]) if i < len(np_) else None
        out.append(Change(group="poles", name=f"pole {i + 1}", old=old, new=new, unit="1/s"))
    for loop in LOOP_GROUPS:
        old_loop, new_loop = baseline.loop(loop), summary.loop(loop)
        if old_loop is None and new_loop is None:
            continue
        out.append(
            Change(
                group=loop,
                name="stable",
                old=None if old_loop is None else old_loop.stable,
                new=None if new_loop is None else new_loop.stable,
                unit="",
            )
        )
        for f in _COMPARED_LOOP_FIGURES:
            out.append(
                Change(
                    group=loop,
                    name=f.key,
                    old=_margin(old_loop, f.key),
                    new=_margin(new_loop, f.key),
                    unit=f.unit,
                    figure=f,
                )
            )
    names = list(summary.scenarios)
    names += [n for n in baseline.scenarios if n not in names]
    for name in names:
        old_run, new_run = baseline.scenarios.get(name), summary.scenarios.get(name)
        for f in SCENARIO_FIGURES:
            if f.key == "switches":  # a count of events, not a figure of merit
                continue
            out.append(
                Change(
                    group=f"scenario:{name}",
                    name=f.key,
                    old=None if old_run is None else old_run.figure(f.key),
                    new=None if new_run is None else new_run.figure(f.key),
                    unit=f.unit,
                    figure=f,
                )
            )
        out.append(
            Change(
                group=f"scenario:{name}",
                name="fell",
                old=None if old_run is None else old_run.fell,
                new=None if new_run is None else new_run.fell,
                unit="",
            )
        )
    out += _model_changes(baseline, summary)
    return tuple(out)


def _model_changes(baseline: Summary, summary: Summary) -> list[Change]:
    """The fit of every ``[model_validation]`` log either summary replayed (group ``model:<log>``)."""
    old_logs = {} if baseline.model is None else baseline.model.logs
    new_logs = {} if summary.model is None else summary.model.logs
    (fit,) = MODEL_FIGURES
    names = list(new_logs) + [n for n in old_logs if n not in new_logs]
    return [
        Change(
            group=f"model:{name}",
            name=fit.key,
            old=None if (o := old_logs.get(name)) is None else o.fit,
            new=None if (n := new_logs.get(name)) is None else n.fit,
            unit=fit.unit,
            figure=fit,
        )
        for name in names
    ]

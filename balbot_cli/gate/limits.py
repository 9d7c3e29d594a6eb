"""The rule that a pull request cannot loosen the gate it is judged by.

With a baseline, :func:`tighten` applies the stricter of the baseline's and the
candidate's value for every flat limit (:mod:`balbot_cli.pipeline.gate_spec`) and lists
every key the candidate loosened: a limit raised or lowered the easy way, a limit
removed, a scenario removed.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ..pipeline.gate_spec import is_stricter, limit_kind
from ..pipeline.summary_types import Limits

__all__ = ["Loosening", "tighten"]


@dataclass(frozen=True, kw_only=True)
class Loosening:
    """A limit the candidate made weaker than the baseline's.

    Attributes
    ----------
    key : str
        The flat limit key (or ``scenarios.<name>`` for a removed scenario).
    baseline, candidate : float, bool or None
        The two values (``None``: not set there).
    applied : float, bool or None
        The value the gate applies: the baseline's, or the candidate's when the
        loosening was accepted (``None``: no limit).
    what : str
        ``loosened``, ``removed`` or ``scenario removed``.
    """

    key: str
    baseline: float | bool | None
    candidate: float | bool | None
    applied: float | bool | None
    what: str

    def describe(self) -> str:
        """One line for a reader: what changed and which value the gate applies."""
        if self.what == "scenario removed":
            return f"{self.key}: scenario removed (its checks no longer run)"
        if self.applied == self.baseline:
            now = f"the baseline's {_show(self.applied)} is applied"
        elif self.applied is None:
            now = "no limit is applied"
        else:
            now = f"the config's {_show(self.applied)} is applied"
        if self.candidate is None:
            return f"{self.key}: removed (baseline {_show(self.baseline)}); {now}"
        return f"{self.key}: loosened from {_show(self.baseline)} to {_show(self.candidate)}; {now}"

    @property
    def accepted(self) -> Loosening:
        """This loosening accepted (``--accept-loosened``): the candidate's value is applied."""
        return dataclasses.replace(self, applied=self.candidate)


def _show(v: float | bool | None) -> str:
    from ..numfmt import fmt_num

    if isinstance(v, bool):
        return "gated" if v else "not gated"
    return fmt_num(v, none="none")


def _scenario_of(key: str) -> str:
    """The scenario of ``scenarios.<name>.<limit>`` (a name may contain dots)."""
    return key[len("scenarios.") : key.rindex(".")]


def tighten(
    candidate: Limits, baseline: Limits, candidate_scenarios: set[str] | None = None
) -> tuple[dict[str, float | bool], tuple[Loosening, ...]]:
    """The stricter of two gates, and what the candidate loosened.

    Parameters
    ----------
    candidate, baseline : mapping
        Flat limits (:func:`~balbot_cli.pipeline.gate_spec.gate_limits`) of the pull
        request and of the baseline.
    candidate_scenarios : set of str or None
        The candidate's scenario names; a baseline scenario missing there is a
        loosening (``scenario removed``) and its limits are not applied.

    Returns
    -------
    (dict, tuple of Loosening)
        The limits to apply, and every loosening in key order.
    """
    names = set(candidate_scenarios or ())
    removed = set()
    if candidate_scenarios is not None:
        for key in baseline:
            if key.startswith("scenarios."):
                scen = _scenario_of(key)
                if scen not in names:
                    removed.add(scen)
    out: dict[str, float | bool] = dict(candidate)
    loose: list[Loosening] = []
    for scen in sorted(removed):
        loose.append(
            Loosening(key=f"scenarios.{scen}", baseline=None, candidate=None, applied=None, what="scenario removed")
        )
    for key in sorted(baseline):
        if key.startswith("scenarios.") and _scenario_of(key) in removed:
            continue
        old = baseline[key]
        new = candidate.get(key)
        if new is None:
            if limit_kind(key) == "flag" and not old:
                continue
            out[key] = old
            loose.append(Loosening(key=key, baseline=old, candidate=None, applied=old, what="removed"))
        elif is_stricter(key, old, new):
            out[key] = old
            loose.append(Loosening(key=key, baseline=old, candidate=new, applied=old, what="loosened"))
    return out, tuple(loose)

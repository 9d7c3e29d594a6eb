"""What the gate checks, as flat data: a config's limits and its scenarios' definitions.

A config's gate is flattened into a mapping ``key -> limit`` (:func:`gate_limits`):

* ``<name>`` for every ``[requirements]`` limit (``min_phase_margin_deg``, ...),
* ``scenarios.<scenario>.<name>`` for every per-scenario limit in force (after the
  defaults of ``[requirements]``),
* ``regression.<name>`` for every ``[requirements.regression]`` limit,
* ``simulation.fall_deg`` (a higher fall limit lets a robot lean further before it
  counts as fallen) and ``analysis.sampled_loops`` (whether the sampled loops of the
  firmware's sample time are gated).

Which value is stricter follows from the name (:func:`limit_kind`): a ``min_*`` limit is
stricter when larger, a ``max_*`` limit when smaller, ``simulation.fall_deg`` when
smaller, and gated ``analysis.sampled_loops`` is stricter than none. Every limit a later
``[requirements]`` key adds is covered by the same rule. The summary of a run carries
these (``limits``; each scenario's ``definition`` is in :mod:`.summary`), so that a saved
result can be a baseline; :mod:`balbot_cli.gate.limits` compares two of them.
"""

from __future__ import annotations

from collections.abc import Iterable

from .. import catalogue
from ..config import Config, Requirements, Scenario

__all__ = ["gate_limits", "is_stricter", "limit_kind", "limits_from"]

_SPECIAL_KINDS = {"simulation.fall_deg": "max", "analysis.sampled_loops": "flag"}


def limit_kind(key: str) -> str:
    """``min`` (larger is stricter), ``max`` (smaller is stricter) or ``flag`` (True is stricter).

    A requirement's kind is its prefix (:attr:`balbot_cli.catalogue.Requirement.kind`),
    also for a key a saved baseline of another version may carry.
    """
    if key in _SPECIAL_KINDS:
        return _SPECIAL_KINDS[key]
    name = key.rsplit(".", 1)[-1]
    if name.startswith("min_"):
        return "min"
    if name.startswith("max_"):
        return "max"
    raise ValueError(f"limit {key!r}: its name does not say which way is stricter")


def is_stricter(key: str, a: float | bool, b: float | bool) -> bool:
    """True when limit value ``a`` is strictly stricter than ``b`` for ``key``."""
    kind = limit_kind(key)
    if kind == "flag":
        return bool(a) and not bool(b)
    return float(a) > float(b) if kind == "min" else float(a) < float(b)


def limits_from(
    requirements: Requirements,
    scenarios: Iterable[Scenario] = (),
    *,
    fall_deg: float = 60.0,
    sampled_loops: bool = False,
) -> dict[str, float | bool]:
    """The flat limits of requirements, scenarios (their limits in force) and settings.

    In the order of the catalogue (:mod:`balbot_cli.catalogue`): the ``[requirements]``
    limits but the scenario ones, each scenario's, the regression ones, then the settings.
    """
    out: dict[str, float | bool] = {}
    for r in catalogue.requirements():
        if r.scope != "scenario" and (v := requirements.get(r.key)) is not None:
            out[r.key] = v
    for scen in scenarios:
        out.update((f"scenarios.{scen.name}.{k}", v) for k, v in scen.limits.values)
    for r in catalogue.requirements(regression=True):
        if (v := requirements.get(r.key)) is not None:
            out[f"regression.{r.key}"] = v
    out["simulation.fall_deg"] = float(fall_deg)
    out["analysis.sampled_loops"] = bool(sampled_loops)
    return out


def gate_limits(config: Config) -> dict[str, float | bool]:
    """The flat limits of a config's gate (see the module notes)."""
    return limits_from(
        config.requirements,
        config.scenarios,
        fall_deg=config.simulation.fall_deg,
        sampled_loops=config.analysis.sample_time is not None,
    )

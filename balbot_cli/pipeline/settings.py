"""Every setting of a config that changes what balbot runs, flat: what the gate's diff compares.

:func:`config_settings` walks the typed config (:class:`~balbot_cli.config.Config`, its
frozen dataclasses table by table) and writes each leaf as ``table.key`` (the typed
field's name and value, SI: ``sensors.tilt_offset`` in rad for ``tilt_offset_deg``), so
that a key a later balbot adds to a table is compared without a list to update. The
config's parts that are compared elsewhere, or that change nothing a check reads, are
named in :data:`COMPARED_ELSEWHERE` with the reason; everything else is a setting.

A table that is absent is one entry whose value is ``None`` (``firmware: None``); a
table's values appear when it is present. Values are JSON scalars: numbers, booleans,
strings, ``None``; a tuple is written as text (``[-4, -6, -8]``, complex poles as
``-4+2j``), and a named entry of a tuple (``(name, value)`` pairs, items with a
``name``) becomes its own key, with its kind (``uncertainty.parameters.m0.kind =
"relative"``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, TypeAlias

from ..config import Config

__all__ = ["COMPARED_ELSEWHERE", "Setting", "config_settings", "setting_unit"]

Setting: TypeAlias = float | int | bool | str | None
"""The value of one setting (a JSON scalar)."""

COMPARED_ELSEWHERE: Mapping[str, str] = {
    "source": "the file's name (the summary's config)",
    "text": "the file itself (its SHA-256 is the summary's config)",
    "scenarios": "each scenario's definition is compared (a redefined scenario) and its limits are limits",
    "requirements": "the gate's limits, compared by the stricter-of-baseline rule (loosened limits)",
    "tune": "only balbot tune's search reads it: no checked figure depends on it",
}
"""The top-level fields of a :class:`~balbot_cli.config.Config` that are not settings, and why."""


def _text(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, complex):
        from ..numfmt import fmt_complex

        return fmt_complex(v) if v.imag else _text(v.real)
    if isinstance(v, float):
        return repr(int(v)) if v.is_integer() and abs(v) < 1e15 else repr(v)
    if isinstance(v, tuple | list):
        return "[" + ", ".join(_text(x) for x in v) + "]"
    return str(v)


def _scalar(v: object) -> Setting:
    if v is None or isinstance(v, bool | int | str):
        return v
    if isinstance(v, float):
        return v if math.isfinite(v) else _text(v)
    return _text(v)


def _named(items: tuple[Any, ...]) -> list[tuple[str, Any]] | None:
    """A tuple's entries by name: ``(name, value)`` pairs, or items with a ``name`` field."""
    if not items:
        return None
    if all(isinstance(x, tuple) and len(x) == 2 and isinstance(x[0], str) for x in items):
        return [(x[0], x[1]) for x in items]
    if all(dataclasses.is_dataclass(x) and isinstance(getattr(x, "name", None), str) for x in items):
        return [(x.name, x) for x in items]
    return None


def _parts(value: object) -> list[tuple[str, Any]] | None:
    """The fields of a dataclass or a named tuple, ``None`` for a leaf."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return [(f.name, getattr(value, f.name)) for f in dataclasses.fields(value)]
    if isinstance(value, tuple) and hasattr(value, "_fields"):
        return [(name, getattr(value, name)) for name in value._fields]
    return None


def _walk(prefix: str, value: object, out: dict[str, Setting], *, kind: bool = False) -> None:
    parts = _parts(value)
    if parts is not None:
        if kind:
            out[f"{prefix}.kind"] = type(value).__name__.lower()
        for name, v in parts:
            if name == "name" and kind:
                continue
            _walk(f"{prefix}.{name}", v, out)
        return
    named = _named(value) if isinstance(value, tuple) else None
    if named is not None:
        for name, v in named:
            _walk(f"{prefix}.{name}", v, out, kind=_parts(v) is not None)
        return
    out[prefix] = _scalar(value)


def config_settings(config: Config) -> dict[str, Setting]:
    """Every setting of ``config`` (see the module notes), ``table.key`` to value, in schema order."""
    out: dict[str, Setting] = {}
    for f in dataclasses.fields(config):
        if f.name not in COMPARED_ELSEWHERE:
            _walk(f.name, getattr(config, f.name), out)
    return out


def setting_unit(key: str) -> str:
    """The unit of a setting whose typed key is a config key with a range (``robot.m0``: kg), else ``""``."""
    from ..config.bounds import RANGES

    r = RANGES.get(key)
    return "" if r is None else r.unit

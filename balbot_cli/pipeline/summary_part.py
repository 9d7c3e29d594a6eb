"""The base of every part of the result summary (:mod:`.summary_types`): written field by field."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields
from typing import ClassVar

from .json_reader import JSON

__all__ = ["_Part"]


def _json(value: object) -> object:
    if isinstance(value, _Part):
        return value.to_json()
    if isinstance(value, tuple | list):
        return [_json(v) for v in value]
    if isinstance(value, Mapping):
        return {k: _json(v) for k, v in value.items()}
    return value


class _Part:
    """A part of the summary: written field by field, in field order."""

    _omitted: ClassVar[tuple[str, ...]] = ()
    """Fields written only when they differ from their default."""

    def to_json(self) -> JSON:
        """The JSON-ready dict."""
        out: JSON = {}
        for f in fields(self):  # type: ignore[arg-type]  # every _Part is a dataclass
            value = getattr(self, f.name)
            if f.name in self._omitted and value == f.default:
                continue
            out[f.name] = _json(value)
        return out

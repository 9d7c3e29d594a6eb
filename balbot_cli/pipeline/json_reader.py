"""Reading a JSON object field by field, with one-line errors that name the file and the key path.

Used to read saved results back (:meth:`balbot_cli.pipeline.summary_types.Summary.from_json`):
a wrong field is a :class:`~balbot_cli.errors.ConfigError` (exit 2) such as
``baseline b.json: summary.design.k10 = "x": expected a number``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import TypeAlias

from ..errors import ConfigError

__all__ = ["JSON", "JsonReader", "as_number", "is_number"]

JSON: TypeAlias = dict[str, object]
"""A JSON object as written (what :func:`json.dumps` takes) or read."""


def as_number(v: object) -> float | None:
    """``v`` as a float when it is a finite number (not a boolean), else ``None``."""
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        return None
    return float(v)


def is_number(v: object) -> bool:
    """Whether ``v`` is a finite number (not a boolean)."""
    return as_number(v) is not None


class JsonReader:
    """One JSON object being read.

    Parameters
    ----------
    data : mapping
        The object.
    where : str
        What holds it, for messages (``baseline b.json``).
    path : str
        Its key path in the file (``summary.design``; ``""`` at the top).
    """

    def __init__(self, data: Mapping[str, object], where: str, path: str) -> None:
        self.data = data
        self.where = where
        self.path = path

    def key(self, name: str) -> str:
        """The key path of ``name`` in this object."""
        return f"{self.path}.{name}" if self.path else name

    def bad(self, name: str, value: object, expected: str) -> ConfigError:
        """The error for a field of the wrong type."""
        return ConfigError(f"{self.where}: {self.key(name)} = {json.dumps(value)[:60]}: expected {expected}")

    def missing(self, name: str, expected: str) -> ConfigError:
        """The error for a missing field."""
        return ConfigError(f"{self.where}: {self.key(name)}: missing (expected {expected})")

    def has(self, name: str) -> bool:
        """Whether ``name`` is there and not null."""
        return self.data.get(name) is not None

    def table(self, name: str) -> JsonReader:
        """A required sub-object."""
        value = self.data.get(name)
        if value is None:
            raise self.missing(name, "an object")
        return self.sub(name, value)

    def optional_table(self, name: str) -> JsonReader | None:
        """A sub-object, ``None`` when absent or null."""
        value = self.data.get(name)
        return None if value is None else self.sub(name, value)

    def sub(self, name: str, value: object) -> JsonReader:
        """``value`` (the field ``name``) read as an object."""
        if not isinstance(value, dict):
            raise self.bad(name, value, "an object")
        return JsonReader(value, self.where, self.key(name))

    def number(self, name: str, expected: str = "a number") -> float:
        """A required finite number."""
        if name not in self.data:
            raise self.missing(name, "a number")
        value = as_number(self.data[name])
        if value is None:
            raise self.bad(name, self.data[name], expected)
        return value

    def optional_number(self, name: str, expected: str = "a number or null") -> float | None:
        """A finite number or ``None`` (absent or null)."""
        raw = self.data.get(name)
        if raw is None:
            return None
        value = as_number(raw)
        if value is None:
            raise self.bad(name, raw, expected)
        return value

    def integer(self, name: str, default: int = 0) -> int:
        """A whole number (``default`` when absent)."""
        value = self.data.get(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.bad(name, value, "a whole number")
        return value

    def flag(self, name: str, default: bool | None = None) -> bool | None:
        """``true``/``false`` (``default`` when absent or null)."""
        value = self.data.get(name, default)
        if value is None:
            return default
        if not isinstance(value, bool):
            raise self.bad(name, value, "true or false")
        return value

    def text(self, name: str) -> str | None:
        """A string, ``None`` when absent or null."""
        value = self.data.get(name)
        if value is not None and not isinstance(value, str):
            raise self.bad(name, value, "a string")
        return value

    def poles(self, name: str, *, required: bool = False) -> tuple[tuple[float, float], ...] | None:
        """A list of ``[re, im]`` pairs (``None`` when absent or null and not ``required``)."""
        value = self.data.get(name)
        if value is None and not required:
            return None
        if not isinstance(value, list):
            raise self.bad(name, value, "a list of [re, im] pairs")
        out = []
        for p in value:
            pair = [as_number(x) for x in p] if isinstance(p, list) and len(p) == 2 else [None, None]
            re, im = pair
            if re is None or im is None:
                raise self.bad(name, value, "a list of [re, im] pairs")
            out.append((re, im))
        return tuple(out)

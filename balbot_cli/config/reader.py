"""Reading one TOML table with one-line errors that name the file, key and value."""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable
from typing import Any, Literal, TypeVar, overload

from ..errors import ConfigError
from .bounds import Range

__all__ = ["Table", "did_you_mean", "fmt_toml_value", "parse_complex", "table_paths"]

_D = TypeVar("_D")  # the type of a reader's `default` (returned when the key is absent)


def did_you_mean(word: str, options: list[str]) -> str:
    match = difflib.get_close_matches(word, options, n=1, cutoff=0.5)
    return f"; did you mean {match[0]!r}?" if match else ""


def table_paths(data: dict[str, Any]) -> list[list[str]]:
    """The paths (lists of names) of the innermost tables of ``data``, ``[[]]`` when it holds
    no sub-table: ``{"c": {...}, "d": {...}}`` gives ``[["c"], ["d"]]``."""
    subs = [k for k, v in data.items() if isinstance(v, dict)]
    if not subs or len(subs) < len(data):
        return [[]]
    return [[k, *rest] for k in subs for rest in table_paths(data[k])]


def fmt_toml_value(value: Any) -> str:
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, dict):
        return "{...}"
    return repr(value)


class Table:
    """One TOML table being read: tracks its path and the keys consumed."""

    def __init__(self, source: str, path: str, data: Any):
        self.source = source
        self.path = path
        if not isinstance(data, dict):
            raise ConfigError(f"{source}: {path} = {fmt_toml_value(data)}: expected a table")
        self.data = data
        self.used: set[str] = set()
        self.asked: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def error(self, name: str, value: Any, problem: str) -> ConfigError:
        return ConfigError(f"{self.source}: {self.key(name)} = {fmt_toml_value(value)}: {problem}")

    def declare(self, *names: str) -> Table:
        """Name the keys this table may hold before reading any (for typo hints)."""
        self.asked.update(names)
        return self

    def has(self, name: str) -> bool:
        return name in self.data

    def missing(self, name: str, what: str) -> ConfigError:
        """Error for a missing key; a misspelt key present instead is named first."""
        typo = difflib.get_close_matches(name, [k for k in self.data if k not in self.asked], n=1, cutoff=0.5)
        if typo:
            return ConfigError(f"{self.source}: {self.key(typo[0])}: unknown key; did you mean {name!r}?")
        return ConfigError(f"{self.source}: {self.key(name)}: missing key ({what})")

    def missing_paths(self, paths: tuple[str, ...]) -> list[tuple[str, str | None]]:
        """``(missing table, misspelt table present instead or None)`` for each required
        (dotted) sub-table path absent below this table.

        ``("robot", "controller.inner")`` checks ``robot`` and ``controller`` then
        ``controller.inner``. A table present under a close name at any level of the path
        (``[robo]`` for ``[robot]``, ``[controler.yaw]`` for ``[controller.yaw]``) is
        named as the misspelling.
        """
        out: list[tuple[str, str | None]] = []
        for path in paths:
            parts = path.split(".")
            levels: list[Any] = [self.data]
            for part in parts:
                here = levels[-1]
                if not isinstance(here, dict) or part not in here:
                    break
                levels.append(here[part])
            i = len(levels) - 1
            if i == len(parts) or not isinstance(levels[-1], dict):
                continue
            full = f"{self.path}.{path}" if self.path else path
            typo = None
            for j in range(i, -1, -1):  # a close name at the failing level, or at one above it
                options = [str(k) for k in levels[j] if k != parts[j] and isinstance(levels[j][k], dict)]
                for name in difflib.get_close_matches(parts[j], options, n=3, cutoff=0.6):
                    node: Any = levels[j][name]
                    for rest in parts[j + 1 : i + 1]:
                        node = node.get(rest) if isinstance(node, dict) else None
                    if isinstance(node, dict):
                        found = [*parts[:j], name, *parts[j + 1 : i + 1]]
                        typo = ".".join([self.path, *found] if self.path else found)
                        break
                if typo:
                    break
            out.append((full, typo))
        return out

    def raw(self, name: str) -> Any:
        self.used.add(name)
        return self.data[name]

    @overload
    def number(
        self, name: str, what: str, *, check: Callable[[float], bool] | None = None, expected: str = ""
    ) -> float: ...
    @overload
    def number(
        self, name: str, what: str, *, default: _D, check: Callable[[float], bool] | None = None, expected: str = ""
    ) -> float | _D: ...
    def number(
        self,
        name: str,
        what: str,
        *,
        default: Any = ...,
        check: Callable[[float], bool] | None = None,
        expected: str = "",
    ) -> Any:
        """A real number (int or float, not bool), optionally range-checked."""
        self.asked.add(name)
        if name not in self.data:
            if default is ...:
                raise self.missing(name, what)
            return default
        value = self.raw(name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(name, value, f"expected a number ({what})")
        try:
            value = float(value)
        except OverflowError:
            raise self.error(name, value, f"expected a finite number ({what})") from None
        if not math.isfinite(value):
            raise self.error(name, value, f"expected a finite number ({what})")
        if check is not None and not check(value):
            raise self.error(name, value, f"must be {expected} ({what})")
        return value

    @overload
    def ranged(self, name: str, what: str, rng: Range, *, nonzero: bool = False) -> float: ...
    @overload
    def ranged(self, name: str, what: str, rng: Range, *, default: _D, nonzero: bool = False) -> float | _D: ...
    def ranged(self, name: str, what: str, rng: Range, *, default: Any = ..., nonzero: bool = False) -> Any:
        """A number inside a physical range (:mod:`.bounds`); the message states the range."""
        expected = rng.text() + (", non-zero" if nonzero else "")
        if rng.unit:
            what = what.removesuffix(", " + rng.unit)
        return self.number(
            name, what, default=default, check=lambda v: v in rng and (v != 0 or not nonzero), expected=expected
        )

    @overload
    def positive(self, name: str, what: str) -> float: ...
    @overload
    def positive(self, name: str, what: str, *, default: _D) -> float | _D: ...
    def positive(self, name: str, what: str, *, default: Any = ...) -> Any:
        return self.number(name, what, default=default, check=lambda v: v > 0, expected="> 0")

    def boolean(self, name: str, what: str, *, default: Any = ...) -> bool:
        self.asked.add(name)
        if name not in self.data:
            if default is ...:
                raise self.missing(name, what)
            return default
        value = self.raw(name)
        if not isinstance(value, bool):
            raise self.error(name, value, f"expected true or false ({what})")
        return value

    def string(self, name: str, what: str, *, choices: tuple[str, ...] | None = None, default: Any = ...) -> str:
        self.asked.add(name)
        if name not in self.data:
            if default is ...:
                raise self.missing(name, what)
            return default
        value = self.raw(name)
        if not isinstance(value, str):
            raise self.error(name, value, f"expected a string ({what})")
        if choices is not None and value not in choices:
            hint = did_you_mean(value, list(choices))
            raise self.error(name, value, f"expected one of {', '.join(choices)}{hint}")
        return value

    def point(self, name: str, what: str, *, default: Any = ..., rng: Range | None = None) -> tuple[float, float]:
        """``[x, y]``, two finite numbers (each inside ``rng`` when given)."""
        self.asked.add(name)
        if name not in self.data:
            if default is ...:
                raise self.missing(name, what)
            return default
        value = self.raw(name)
        if (
            not isinstance(value, list)
            or len(value) != 2
            or any(isinstance(c, bool) or not isinstance(c, (int, float)) for c in value)
            or not all(abs(c) < 1e300 and math.isfinite(c) for c in value)
        ):
            raise self.error(name, value, f"expected [x, y], two numbers ({what})")
        if rng is not None and not all(float(c) in rng for c in value):
            raise self.error(name, value, f"expected [x, y], each {rng.text()} ({what})")
        return float(value[0]), float(value[1])

    @overload
    def sub(self, name: str, *, required: Literal[True] = True) -> Table: ...
    @overload
    def sub(self, name: str, *, required: bool) -> Table | None: ...
    def sub(self, name: str, *, required: bool = True) -> Table | None:
        self.asked.add(name)
        if name not in self.data:
            if required:
                raise self.missing(name, "table")
            return None
        return Table(self.source, self.key(name), self.raw(name))

    def finish(self) -> None:
        """Reject keys nobody read, with a suggestion."""
        for name in self.data:
            if name not in self.used:
                known = sorted(self.asked)
                if isinstance(self.data[name], dict):  # a whole table under an unknown name
                    match = difflib.get_close_matches(name, known, n=1, cutoff=0.5)
                    leaves = table_paths(self.data[name])
                    found = ", ".join(f"[{self.key('.'.join([name, *leaf]))}]" for leaf in leaves)
                    if match:
                        names = (f"[{self.key('.'.join([match[0], *leaf]))}]" for leaf in leaves)
                        hint = "; did you mean " + ", ".join(names) + "?"
                    else:
                        hint = f" (known here: {', '.join(known) or 'none'})"
                    plural = "s" if len(leaves) > 1 else ""
                    raise ConfigError(f"{self.source}: unknown table{plural} {found}{hint}")
                hint = did_you_mean(name, known)
                raise ConfigError(
                    f"{self.source}: {self.key(name)}: unknown key{hint}"
                    + ("" if hint else f" (known here: {', '.join(known) or 'none'})")
                )


def parse_complex(value: Any) -> complex:
    """Parse a pole: a number, or a string such as ``"-4+2j"`` or ``"-4 + 2i"``.

    Raises
    ------
    ValueError
        When the value is not a finite number.
    """
    if isinstance(value, bool):
        raise ValueError("expected a number")
    if isinstance(value, (int, float)):
        z = complex(value)
    elif isinstance(value, str):
        text = value.strip().replace(" ", "")
        if text.endswith("i"):  # engineers' notation "-4+2i"; "inf" stays as it is
            text = text[:-1] + "j"
        if not text:
            raise ValueError("empty")
        try:
            z = complex(text)
        except ValueError:
            raise ValueError(f"cannot read {value!r} as a number") from None
    else:
        raise ValueError("expected a number or a string like '-4+2j'")
    if not (math.isfinite(z.real) and math.isfinite(z.imag)):
        raise ValueError("not finite")
    return z

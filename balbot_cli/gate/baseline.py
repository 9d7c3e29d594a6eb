"""The baseline of ``balbot report --baseline`` and ``balbot check --baseline``.

A baseline is the result summary (:func:`balbot_cli.pipeline.summarize`) of an earlier
design, given either as

* an older config (TOML), which is run through the same pipeline, or
* a saved result (JSON): the output of ``balbot check --json``, whose ``summary`` key
  holds the summary, or the summary itself; either way the summary must carry the
  format tag ``"format": "balbot-result/1"``.

Every problem raises :class:`~balbot_cli.errors.ConfigError` (exit code 2) with one
line that names the file.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..config import loads_config, read_user_file
from ..errors import BalbotError, ConfigError
from ..pipeline import LOOP_KEYS, SUMMARY_FORMAT, run_pipeline, summarize

__all__ = ["load_baseline", "summary_from_json", "summary_of_config_text"]

_LOOP_NUMBERS = (*(k for k in LOOP_KEYS if k != "stable"), "max_pole_real")
"""Loop figures a baseline summary must carry as numbers (or null)."""


def load_baseline(path: str | Path, *, progress: Callable[[str], None] | None = None) -> dict:
    """The result summary of a baseline file.

    Parameters
    ----------
    path : str or pathlib.Path
        A config (``.toml``; run through :func:`~balbot_cli.pipeline.run_pipeline`) or
        a saved result (``.json``). Other suffixes are told apart by content: a JSON
        file starts with ``{``.
    progress : callable or None
        Passed to the pipeline of a config baseline (stage names).

    Returns
    -------
    dict
        The summary, format ``balbot-result/1``.

    Raises
    ------
    ConfigError
        When the file cannot be read, is neither a valid config nor a balbot result,
        or its pipeline fails; the message starts with ``baseline <path>``.
    """
    p = Path(path)
    text = read_user_file(p, "baseline ", "a config (.toml) or a saved result (.json)")
    suffix = p.suffix.lower()
    if suffix == ".json" or (suffix != ".toml" and text.lstrip().startswith("{")):
        return summary_from_json(text, str(p))
    return summary_of_config_text(text, str(p), p.parent, progress)


def summary_of_config_text(
    text: str,
    source: str,
    folder: Path | None,
    progress: Callable[[str], None] | None = None,
    read_file: Callable[[Path], str] | None = None,
) -> dict:
    """Run the pipeline on the text of a baseline config and summarise it.

    Parameters
    ----------
    text : str
        TOML text of the older config.
    source : str
        Its name in messages (a path, or ``file@revision``).
    folder : pathlib.Path or None
        Folder relative to which its data files are found.
    progress : callable or None
        Stage callback of the pipeline.
    read_file : callable or None
        Reads its data files (default: the file system; at a git revision for
        ``--baseline-ref``).

    Raises
    ------
    ConfigError
        When the config is invalid or its pipeline fails; the message starts with
        ``baseline``.
    """
    try:
        cfg = loads_config(text, source, folder, read_file)
    except ConfigError as exc:
        raise ConfigError(f"baseline {_one_line(exc)}") from None
    try:
        return summarize(run_pipeline(cfg, progress=progress, loci=False))  # no root loci in a summary
    except BalbotError as exc:
        raise ConfigError(f"baseline {source}: {_one_line(exc)}") from None


def _one_line(exc: Exception) -> str:
    return str(exc).replace("\n", " ")


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number JSON allows")


def summary_from_json(text: str, source: str) -> dict:
    """The summary held by a saved result: ``balbot check --json`` or a bare summary.

    Parameters
    ----------
    text : str
        The JSON text.
    source : str
        Name of the file, for messages.

    Raises
    ------
    ConfigError
        For invalid JSON, a missing or different format tag, or a summary whose
        fields the comparison needs are missing or of the wrong type.
    """
    where = f"baseline {source}"
    try:
        data = json.loads(text, parse_constant=_reject_constant)
    except ValueError as exc:  # json.JSONDecodeError is a ValueError
        raise ConfigError(f"{where}: not valid JSON: {_one_line(exc)}") from None
    if not isinstance(data, dict):
        raise ConfigError(
            f"{where}: expected a JSON object (a saved `balbot check --json`, or its summary), "
            f"got {type(data).__name__}"
        )
    if "summary" in data:
        summary = data["summary"]
        path = "summary"
        if not isinstance(summary, dict):
            raise ConfigError(f"{where}: summary: expected an object, got {_kind(summary)}")
    else:
        summary, path = data, ""
    tag = summary.get("format")
    if tag is None:
        raise ConfigError(
            f'{where}: not a balbot result: no "format": "{SUMMARY_FORMAT}" tag '
            "(expected a saved `balbot check --json`, or its summary)"
        )
    if tag != SUMMARY_FORMAT:
        raise ConfigError(f"{where}: format {tag!r} is not supported (expected {SUMMARY_FORMAT!r})")
    _validate(summary, where, path)
    return summary


def _kind(v: Any) -> str:
    return {dict: "an object", list: "an array", str: "a string", bool: "a boolean"}.get(type(v), repr(v))


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _validate(summary: dict, where: str, root: str) -> None:
    """Check the fields that the requirement checks and the diff read."""

    def key(*parts: str) -> str:
        return ".".join(p for p in (root, *parts) if p)

    def bad(what: str, value: Any, expected: str) -> ConfigError:
        return ConfigError(f"{where}: {what} = {json.dumps(value)[:60]}: expected {expected}")

    def table(value: Any, *parts: str) -> dict:
        if not isinstance(value, dict):
            if value is None:
                raise ConfigError(f"{where}: {key(*parts)}: missing (expected an object)")
            raise bad(key(*parts), value, "an object")
        return value

    design = table(summary.get("design"), "design")
    for name in ("k10", "k11", "k20", "yaw_k", "yaw_pole"):
        if name not in design:
            raise ConfigError(f"{where}: {key('design', name)}: missing (expected a number)")
        if not _is_number(design[name]):
            raise bad(key("design", name), design[name], "a number")
    poles = design.get("poles")
    if not isinstance(poles, list) or not all(
        isinstance(p, list) and len(p) == 2 and all(_is_number(x) for x in p) for p in poles
    ):
        raise bad(key("design", "poles"), poles, "a list of [re, im] pairs")
    outer = design.get("outer", {})
    table(outer, "design", "outer")
    for name, v in outer.items():
        if not _is_number(v):
            raise bad(key("design", "outer", name), v, "a number")
    for loop in ("tilt_loop", "yaw_loop"):
        t = table(summary.get(loop), loop)
        if "stable" in t and not isinstance(t["stable"], bool):
            raise bad(key(loop, "stable"), t["stable"], "true or false")
        for name in _LOOP_NUMBERS:
            v = t.get(name)
            if v is not None and not _is_number(v):
                raise bad(key(loop, name), v, "a number or null")
    limits = summary.get("limits")
    if limits is not None:
        for name, v in table(limits, "limits").items():
            if not isinstance(v, bool) and not _is_number(v):
                raise bad(key("limits", name), v, "a number or true/false")
    scenarios = table(summary.get("scenarios", {}), "scenarios")
    for name, m in scenarios.items():
        m = table(m, "scenarios", name)
        for metric in ("max_tilt_deg", "final_error"):
            if not _is_number(m.get(metric)):
                raise bad(key("scenarios", name, metric), m.get(metric), "a number")
        for metric, v in m.items():
            if metric == "definition":
                table(v, "scenarios", name, "definition")
                continue
            if v is not None and not isinstance(v, bool | str) and not _is_number(v):
                raise bad(key("scenarios", name, metric), v, "a number, a boolean, a string or null")

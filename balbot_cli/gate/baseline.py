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
from collections.abc import Callable
from pathlib import Path

from ..config import loads_config, read_user_file
from ..errors import BalbotError, ConfigError
from ..pipeline import SUMMARY_FORMAT, Summary, run_pipeline, summarize

__all__ = ["baseline_of", "load_baseline", "summary_from_json", "summary_of_config_text"]


def load_baseline(path: str | Path, *, progress: Callable[[str], None] | None = None) -> Summary:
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
    Summary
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


def baseline_of(
    *,
    path: str | Path | None = None,
    ref: str | None = None,
    config: str | Path | None = None,
    progress: Callable[[str], None] | None = None,
    notice: Callable[[str], None] | None = None,
) -> tuple[Summary | None, str | None]:
    """The baseline of ``--baseline path`` or ``--baseline-ref ref`` (``config`` read at that revision), and its label.

    ``(None, None)`` without either, and when ``config`` does not exist at ``ref`` (the
    pull request that adds it: the config's own requirements judge it); ``notice`` is
    then called with one line that says so.

    Raises
    ------
    ConfigError
        Both given, ``ref`` without ``config``, or any problem of the baseline (see
        :func:`load_baseline`, :func:`~balbot_cli.gate.revision.config_at_revision`).
    """
    if path is not None and ref is not None:
        raise ConfigError("give --baseline or --baseline-ref, not both")
    if path is not None:
        return load_baseline(path, progress=progress), str(path)
    if ref is None:
        return None, None
    if config is None:
        raise ConfigError("--baseline-ref needs --config: the file to read at that revision")
    from .revision import AbsentAtRevision, config_at_revision

    try:
        text, label, folder, read_file = config_at_revision(config, ref)
    except AbsentAtRevision as exc:
        if notice is not None:
            notice(f"{exc}: no baseline, the config's own requirements judge it")
        return None, None
    return summary_of_config_text(text, label, folder, progress, read_file), label


def summary_of_config_text(
    text: str,
    source: str,
    folder: Path | None,
    progress: Callable[[str], None] | None = None,
    read_file: Callable[[Path], str] | None = None,
) -> Summary:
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


def summary_from_json(text: str, source: str) -> Summary:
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
    return Summary.from_json(summary, where, path)


def _kind(v: object) -> str:
    return {dict: "an object", list: "an array", str: "a string", bool: "a boolean"}.get(type(v), repr(v))

"""Writing values back into a ``balbot.toml``: keys set in tables, every other line and comment kept.

:class:`TomlEdit` is the one editor of a config's text (tomlkit keeps the layout):
:meth:`~TomlEdit.set` a key in a table (the table is made when missing; a dict value is
written as an inline table, ``m0 = { normal = "5%" }``), :meth:`~TomlEdit.remove` a key
(optionally leaving the old line readable as a comment), :meth:`~TomlEdit.drop` a table
(with the comment lines above its header, which describe it; the ones above the next
header stay with that table). A value that replaces one keeps the user's comment beside
it, with the note of who wrote it.

Comments go stale where they quote a figure of the values an edit changes: a figure is a
parenthesised group with a number in it (``(peak 1.5 N m)``, ``(tilt: 64 ms)``, ``(stall
10 N m at 24 V)``, ``(42 mm / 2)``; not a reference such as ``eq. (29)`` or ``(eq. 24)``).
:meth:`~TomlEdit.set` with ``figures=False`` drops them from the comment beside a value it
changes, :meth:`~TomlEdit.drop_figures` from every comment of a table (``[requirements]``,
whose figures are what the config's own design measured: a sample's robot or tuned gains
measure something else). :func:`checked` loads the edited text as balbot does, so a command never writes a
file balbot would reject; the file itself is written atomically by the CLI
(:mod:`balbot_cli.cli.output`).

On top of it: the gains of ``balbot design --write`` (:func:`with_gains`), those of
``balbot tune --write`` (:func:`with_tuned_gains`), the config of one sample of
``balbot robust --export-sample`` (:func:`sample_config_text`) and any keys set at once
(:func:`with_settings`: the estimates of ``balbot identify --write``). Every number is written
with round-trip precision.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path, PurePath
from typing import Any

from ..controller import InnerGains, OuterLoop
from ..errors import ConfigError
from ..model import RobotParams
from ..robust import ROBOT_KEYS
from .schema import Config

__all__ = [
    "TomlEdit",
    "checked",
    "rebased_data_files",
    "sample_config_text",
    "with_gains",
    "with_settings",
    "with_tuned_gains",
    "without_figures",
]

GAIN_UNITS = {"k10": "N m/rad", "k11": "N m s/rad", "k20": "N m s/m"}
"""Unit of each gain of eq. (32), written beside it."""


_FIGURE = re.compile(r"\s*\(([^()]*\d[^()]*)\)")
_REFERENCE = re.compile(r"\b(?:eqs?\.|figs?\.|section\b|sec\.)|^\d+[a-z]?$", re.I)
_HEADER = re.compile(r"^\s*\[\[?\s*([^\]]+?)\s*\]\]?\s*(?:#.*)?$")


def without_figures(comment: str) -> str:
    """``comment`` (with or without its ``#``) without the figures it quotes (see the module notes).

    ``"# N m per wheel (peak 1.5 N m)"`` becomes ``"# N m per wheel"``; ``eq. (29)``,
    ``(eq. 24)`` and ``(Fig. 5)`` are references, not figures, and stay. Empty when nothing
    but figures was said.
    """

    def keep(m: re.Match[str]) -> str:
        before = comment[max(0, m.start() - 5) : m.start()].lower()
        inner = m.group(1).strip()
        if before.rstrip().endswith(("eq.", "eqs.")) or _REFERENCE.search(inner):
            return m.group(0)
        return ""

    text = _FIGURE.sub(keep, comment).rstrip()
    text = re.sub(r"\s+([,;:.])", r"\1", text).rstrip(" ,;:")
    text = re.sub(r"^(#*)\s*[,;:.]\s*", r"\1 ", text)  # a figure that began the comment
    return "" if text.lstrip("#").strip() == "" else text


def _item(value: object) -> Any:
    """A tomlkit item for ``value``: a dict becomes an inline table, a float keeps every digit."""
    import tomlkit

    if isinstance(value, Mapping):
        table = tomlkit.inline_table()
        for k, v in value.items():
            table[k] = _item(v)
        return table
    return tomlkit.item(value)


class TomlEdit:
    """The text of a config being edited (see the module notes).

    Parameters
    ----------
    text : str
        TOML text.

    Raises
    ------
    ConfigError
        When the text is not TOML tomlkit can edit.
    """

    def __init__(self, text: str) -> None:
        import tomlkit
        from tomlkit.exceptions import TOMLKitError

        try:
            self.doc = tomlkit.parse(text)
        except TOMLKitError as exc:
            raise ConfigError(f"cannot edit the TOML: {exc}") from None

    def table(self, path: str, *, create: bool = True) -> Any:
        """The table at the dotted ``path`` (``controller.inner``), made when missing and ``create``.

        Raises
        ------
        ConfigError
            When ``path`` names something that is not a table, or is missing and not ``create``.
        """
        import tomlkit

        node: Any = self.doc
        for part in path.split("."):
            if part not in node:
                if not create:
                    raise ConfigError(f"no [{path}] table to write into")
                node[part] = tomlkit.table()
            node = node[part]
            if not hasattr(node, "items"):
                raise ConfigError(f"[{path}] is not a table")
        return node

    def has(self, path: str, key: str) -> bool:
        """Whether the table ``path`` exists and holds ``key``."""
        try:
            return key in self.table(path, create=False)
        except ConfigError:
            return False

    def set(self, path: str, key: str, value: object, *, comment: str | None = None, figures: bool = True) -> None:
        """Set ``key`` of table ``path`` to ``value``.

        ``comment`` is written beside it (not in an inline table, which cannot hold one);
        a comment of the user's beside the old value is kept before it (a comment a
        balbot command wrote is replaced). With ``figures=False`` a comment kept beside a
        value that changes loses the figures it quotes (:func:`without_figures`).
        """
        from tomlkit.items import InlineTable

        table = self.table(path)
        if not figures and key in table and not isinstance(table, InlineTable):
            old = table[key]
            trivia = getattr(old, "trivia", None)
            if trivia is not None and trivia.comment and old.unwrap() != value:
                trivia.comment = without_figures(trivia.comment)
                if not trivia.comment:
                    trivia.comment_ws = ""
        item = _item(value)
        if comment is not None and not isinstance(table, InlineTable):
            old = table.get(key)
            trivia = getattr(old, "trivia", None)
            found = trivia.comment.lstrip("#").strip() if trivia is not None and trivia.comment else ""
            user = _users_part(found)
            item.comment(f"{user} ({comment})" if user else comment)
            item.trivia.comment_ws = trivia.comment_ws if found and trivia is not None else "  "
        table[key] = item

    def remove(self, path: str, key: str, *, leave: str | None = None) -> None:
        """Remove ``key`` from table ``path`` (nothing when absent).

        With ``leave``, the old line stays readable as a comment, ``# {leave}: key = value``
        (with its own comment), where the table's keys end (before its trailing blank lines).
        """
        import tomlkit
        from tomlkit.items import InlineTable, Whitespace

        if not self.has(path, key):
            return
        table = self.table(path)
        old = table[key]
        line = f"{key} = {old.as_string().strip()}"
        trivia = getattr(old, "trivia", None)
        if trivia is not None and trivia.comment:
            line += f"{trivia.comment_ws or '  '}{trivia.comment}"
        del table[key]
        if leave is None or isinstance(table, InlineTable):
            return
        body = table.value.body
        trailing = []
        while body and body[-1][0] is None and isinstance(body[-1][1], Whitespace):
            trailing.append(body.pop()[1])
        table.add(tomlkit.comment(f"{leave}: {line}"))
        for ws in reversed(trailing):
            body.append((None, ws))

    def drop(self, path: str) -> None:
        """Remove the table ``path`` and its sub-tables (nothing when absent).

        The comment lines right above its header (they describe it) go with it; those right
        above the next header after it stay (they describe that table).
        """
        import tomlkit

        parent, _, name = path.rpartition(".")
        node = self.table(parent, create=False) if parent else self.doc
        if name not in node:
            return
        lines = tomlkit.dumps(self.doc).splitlines(keepends=True)

        def ours(i: int) -> bool | None:
            m = _HEADER.match(lines[i])
            if m is None:
                return None
            header = m.group(1).replace('"', "").replace(" ", "")
            return header == path or header.startswith(path + ".")

        starts = [i for i in range(len(lines)) if ours(i)]
        if not starts:  # not a [header] table (an inline or dotted one): tomlkit removes it
            del node[name]
            return
        keep = list(range(len(lines)))
        for h in starts:
            lo = h
            while lo > 0 and lines[lo - 1].lstrip().startswith("#"):
                lo -= 1  # its comment lines
            hi = h + 1
            while hi < len(lines) and ours(hi) is None:
                hi += 1
            nxt = hi
            while nxt > h + 1 and lines[nxt - 1].lstrip().startswith("#"):
                nxt -= 1  # the next table's comment lines
            drop = set(range(lo, nxt))
            keep = [i for i in keep if i not in drop]
        text = "".join(lines[i] for i in keep)
        self.doc = tomlkit.parse(re.sub(r"\n{3,}", "\n\n", text))

    def drop_figures(self, path: str) -> None:
        """Drop the figures quoted in every comment of the table ``path`` and its sub-tables (the
        comments beside its keys and its own comment lines), when it exists."""
        from tomlkit.items import AoT, Comment, Table, Whitespace

        try:
            table = self.table(path, create=False)
        except ConfigError:
            return

        def clean(tab: Any) -> None:
            body = tab.value.body
            for j in range(len(body) - 1, -1, -1):
                _, item = body[j]
                if isinstance(item, Table):
                    clean(item)
                    continue
                if isinstance(item, (Whitespace, AoT)):
                    continue
                trivia = getattr(item, "trivia", None)
                if trivia is None or not trivia.comment:
                    continue
                trivia.comment = without_figures(trivia.comment)
                if not trivia.comment:
                    trivia.comment_ws = ""
                    if isinstance(item, Comment):
                        del body[j]  # a comment line that said nothing but figures

        if hasattr(table, "value") and hasattr(table.value, "body"):
            clean(table)

    def text(self, *, note: str | None = None) -> str:
        """The edited text; ``note`` as a comment line on top."""
        import tomlkit

        out = tomlkit.dumps(self.doc)
        return out if note is None else f"# {note}\n{out}"


def _users_part(comment: str) -> str:
    """The user's part of a comment beside a value (a note a balbot command wrote is replaced).

    A command writes ``unit, note`` beside a value of its own and ``user (unit, note)``
    beside one that had the user's comment; the next write keeps ``user`` only.
    """
    notes = ("balbot design", "balbot tune", "balbot identify")
    at = min((i for i in (comment.find(n) for n in notes) if i >= 0), default=-1)
    if at < 0:
        return comment
    start = comment.rfind(" (", 0, at)
    return "" if start < 0 else comment[:start].rstrip()


def checked(text: str, source: str, folder: Path | None, survived: Callable[[Config], bool], what: str) -> str:
    """``text`` when balbot loads it (exactly as it loads the file ``source`` in ``folder``) and
    ``survived`` holds on the loaded config.

    Raises
    ------
    ConfigError
        The load's error (nothing may be written that balbot would reject), or
        ``{what} did not survive the round trip through TOML``.
    """
    from .load import loads_config

    if not survived(loads_config(text, source, folder)):
        raise ConfigError(f"{what} did not survive the round trip through TOML")
    return text


def rebased_data_files(text: str, config_dir: Path, target_dir: Path | None) -> str:
    """A config's text with its relative data files (every scenario's ``file``, the
    ``[model_validation] logs``) rewritten to name the same files from ``target_dir``.

    The paths are relative to the config's folder; a config written into another folder
    (``balbot robust --export-sample K --out DIR``) must still find them. ``target_dir``
    ``None`` (the text goes to stdout, to be saved anywhere) makes them absolute. Absolute
    paths, and a text in which no path changes, are returned as they are (every other
    line and comment kept).
    """
    import tomlkit
    from tomlkit.items import Array, String

    base = config_dir.resolve()

    def moved(name: str) -> str:
        if PurePath(name).is_absolute():
            return name
        path = base / name
        if target_dir is None:
            return path.as_posix()
        return PurePath(os.path.relpath(path, target_dir.resolve())).as_posix()

    doc = tomlkit.parse(text)
    changed = False

    def rebase(container: Any, key: Any) -> None:
        nonlocal changed
        item = container[key]
        if not isinstance(item, String) or moved(str(item)) == str(item):
            return
        new = tomlkit.string(moved(str(item)))
        new.trivia.comment_ws, new.trivia.comment = item.trivia.comment_ws, item.trivia.comment
        container[key] = new
        changed = True

    scenarios = doc.get("scenarios")
    for table in scenarios.values() if isinstance(scenarios, Mapping) else ():
        if isinstance(table, Mapping) and "file" in table:
            rebase(table, "file")
    validation = doc.get("model_validation")
    if isinstance(validation, Mapping) and isinstance(validation.get("logs"), Array):
        logs = validation["logs"]
        for i in range(len(logs)):
            rebase(logs, i)
    return tomlkit.dumps(doc) if changed else text


def _with_gains(edit: TomlEdit, gains: InnerGains, note: str) -> None:
    """``[controller.inner]`` set to k10, k11, k20: ``poles``/``lqr`` replaced (left as comments)."""
    if not edit.has("controller", "inner"):
        raise ConfigError("no [controller.inner] table to write the gains into")
    for key in ("poles", "lqr"):
        edit.remove("controller.inner", key, leave=f"replaced by {note or 'balbot design'}")
    for key, unit in GAIN_UNITS.items():
        edit.set("controller.inner", key, float(getattr(gains, key)), comment=unit + (f", {note}" if note else ""))


def with_gains(text: str, gains: InnerGains, *, note: str = "", changed: bool = False) -> str:
    """TOML text with ``[controller.inner]`` set to the gains k10, k11, k20 (``balbot design --write``).

    ``poles`` and ``lqr`` keys are removed (the config allows one of them or gains); a
    replaced line stays as a comment (with its own comment); existing gain keys are
    updated in place, their own comments kept beside the unit and ``note``. With
    ``changed`` (gains other than the file's own: new poles), the figures quoted in
    ``[requirements]``' comments, which the old gains measured, are dropped, as
    :func:`with_tuned_gains` does.

    Raises
    ------
    ConfigError
        When the text is not TOML tomlkit can edit, or has no ``[controller.inner]``.
    """
    edit = TomlEdit(text)
    _with_gains(edit, gains, note)
    if changed:
        edit.drop_figures("requirements")  # what the old gains measured (peak torque, margins)
    return edit.text()


def with_tuned_gains(
    text: str, gains: InnerGains, yaw_k: float, outer: OuterLoop, *, note: str, poles: str | None = None
) -> str:
    """TOML text with the gains of ``balbot tune --write``: k10, k11, k20 (:func:`with_gains`, noted
    with the searched ``poles``), the yaw k and the outer gains a1, a2, a3 (a0 when on, or when the
    file sets it), each noted with ``note``; the figures quoted in ``[requirements]``' comments,
    which the old gains measured, are dropped (see the module notes)."""
    edit = TomlEdit(text)
    _with_gains(edit, gains, note + ("" if poles is None else f" for poles {poles}"))
    edit.set("controller.yaw", "k", float(yaw_k), comment=f"1/s, {note}")
    for key, unit in (("a1", "1/s"), ("a2", "rad/s"), ("a3", "1/s")):
        edit.set("controller.outer", key, float(getattr(outer, key)), comment=f"{unit}, {note}")
    if outer.a0 or edit.has("controller.outer", "a0"):
        edit.set("controller.outer", "a0", float(outer.a0), comment=f"1/s, {note}")
    edit.drop_figures("requirements")  # what the old gains measured (peak torque, margins)
    return edit.text()


def with_settings(text: str, settings: Iterable[tuple[str, str, object, str | None]]) -> str:
    """TOML text with each ``(table, key, value, comment)`` set (:meth:`TomlEdit.set`; tables made when
    missing, every other line and comment kept): the estimates of ``balbot identify --write``."""
    edit = TomlEdit(text)
    for table, key, value, comment in settings:
        edit.set(table, key, value, comment=comment)
    return edit.text()


def sample_config_text(
    text: str,
    robot: RobotParams,
    gains: tuple[float, float, float],
    note: str,
    plant: Mapping[str, Mapping[str, float]] | None = None,
    settings: Iterable[tuple[str, str, object]] = (),
) -> str:
    """A config's text with ``[robot]`` set to ``robot`` and the inner gains fixed, ``[uncertainty]`` dropped.

    ``plant`` (:func:`~balbot_cli.robust.plant_of`) sets the sample's firmware-model keys
    (``{"motor": {"kt": ...}}``) in their tables, creating ``[sensors]`` if needed;
    ``settings`` further ``(table, key, value)`` (the engine the sweep ran, so that the
    sample's config runs it too). The nominal controller (gains designed on the nominal
    robot) is written as the gains k10, k11, k20 themselves, so that the sample's config
    runs the same controller as the sweep. Comments and the other tables are kept, but
    not the figures they quote of the values that changed (beside a changed robot or
    model key, and in ``[requirements]``: see the module notes), nor the comment lines
    describing ``[uncertainty]``.

    Raises
    ------
    ConfigError
        When the text cannot be edited as TOML.
    """
    edit = TomlEdit(text)
    for key in ROBOT_KEYS:
        value = getattr(robot, key)
        if value is not None:
            edit.set("robot", key, float(value), figures=False)
    for key in ("poles", "lqr", "k10", "k11", "k20"):
        edit.remove("controller.inner", key)
    for key, value in zip(("k10", "k11", "k20"), gains, strict=True):
        edit.set("controller.inner", key, float(value))
    for table, values in (plant or {}).items():
        for key, value in values.items():
            edit.set(table, key, float(value), figures=False)
    for table, key, value in settings:
        edit.set(table, key, value)
    edit.drop("uncertainty")
    edit.drop_figures("requirements")  # the nominal design's figures: the sample's robot measures others
    return edit.text(note=note)

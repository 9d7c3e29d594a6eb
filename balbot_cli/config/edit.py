"""Writing values back into a ``balbot.toml``: keys set in tables, every other line and comment kept.

:class:`TomlEdit` is the one editor of a config's text (tomlkit keeps the layout):
:meth:`~TomlEdit.set` a key in a table (the table is made when missing; a dict value is
written as an inline table, ``m0 = { normal = "5%" }``), :meth:`~TomlEdit.remove` a key
(optionally leaving the old line readable as a comment), :meth:`~TomlEdit.drop` a table.
A value that replaces one keeps the user's comment beside it, with the note of who wrote
it. :func:`checked` loads the edited text as balbot does, so a command never writes a
file balbot would reject; the file itself is written atomically by the CLI
(:mod:`balbot_cli.cli.output`).

On top of it: the gains of ``balbot design --write`` (:func:`with_gains`), those of
``balbot tune --write`` (:func:`with_tuned_gains`), the config of one sample of
``balbot robust --export-sample`` (:func:`sample_config_text`) and any keys set at once
(:func:`with_settings`: the estimates of ``balbot identify --write``). Every number is written
with round-trip precision.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from ..controller import InnerGains, OuterLoop
from ..errors import ConfigError
from ..model import RobotParams
from ..robust import ROBOT_KEYS
from .schema import Config

__all__ = ["TomlEdit", "checked", "sample_config_text", "with_gains", "with_settings", "with_tuned_gains"]

GAIN_UNITS = {"k10": "N m/rad", "k11": "N m s/rad", "k20": "N m s/m"}
"""Unit of each gain of eq. (32), written beside it."""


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

    def set(self, path: str, key: str, value: object, *, comment: str | None = None) -> None:
        """Set ``key`` of table ``path`` to ``value``.

        ``comment`` is written beside it (not in an inline table, which cannot hold one);
        a comment of the user's beside the old value is kept before it (a comment a
        balbot command wrote is replaced).
        """
        from tomlkit.items import InlineTable

        table = self.table(path)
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
        """Remove the table ``path`` (nothing when absent)."""
        parent, _, name = path.rpartition(".")
        node = self.table(parent, create=False) if parent else self.doc
        if name in node:
            del node[name]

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


def _with_gains(edit: TomlEdit, gains: InnerGains, note: str) -> None:
    """``[controller.inner]`` set to k10, k11, k20: ``poles``/``lqr`` replaced (left as comments)."""
    if not edit.has("controller", "inner"):
        raise ConfigError("no [controller.inner] table to write the gains into")
    for key in ("poles", "lqr"):
        edit.remove("controller.inner", key, leave=f"replaced by {note or 'balbot design'}")
    for key, unit in GAIN_UNITS.items():
        edit.set("controller.inner", key, float(getattr(gains, key)), comment=unit + (f", {note}" if note else ""))


def with_gains(text: str, gains: InnerGains, *, note: str = "") -> str:
    """TOML text with ``[controller.inner]`` set to the gains k10, k11, k20 (``balbot design --write``).

    ``poles`` and ``lqr`` keys are removed (the config allows one of them or gains); a
    replaced line stays as a comment (with its own comment); existing gain keys are
    updated in place, their own comments kept beside the unit and ``note``.

    Raises
    ------
    ConfigError
        When the text is not TOML tomlkit can edit, or has no ``[controller.inner]``.
    """
    edit = TomlEdit(text)
    _with_gains(edit, gains, note)
    return edit.text()


def with_tuned_gains(
    text: str, gains: InnerGains, yaw_k: float, outer: OuterLoop, *, note: str, poles: str | None = None
) -> str:
    """TOML text with the gains of ``balbot tune --write``: k10, k11, k20 (:func:`with_gains`, noted
    with the searched ``poles``), the yaw k and the outer gains a1, a2, a3 (a0 when on, or when the
    file sets it), each noted with ``note``."""
    edit = TomlEdit(text)
    _with_gains(edit, gains, note + ("" if poles is None else f" for poles {poles}"))
    edit.set("controller.yaw", "k", float(yaw_k), comment=f"1/s, {note}")
    for key, unit in (("a1", "1/s"), ("a2", "rad/s"), ("a3", "1/s")):
        edit.set("controller.outer", key, float(getattr(outer, key)), comment=f"{unit}, {note}")
    if outer.a0 or edit.has("controller.outer", "a0"):
        edit.set("controller.outer", "a0", float(outer.a0), comment=f"1/s, {note}")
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
    runs the same controller as the sweep. Comments and the other tables are kept.

    Raises
    ------
    ConfigError
        When the text cannot be edited as TOML.
    """
    edit = TomlEdit(text)
    for key in ROBOT_KEYS:
        value = getattr(robot, key)
        if value is not None:
            edit.set("robot", key, float(value))
    for key in ("poles", "lqr", "k10", "k11", "k20"):
        edit.remove("controller.inner", key)
    for key, value in zip(("k10", "k11", "k20"), gains, strict=True):
        edit.set("controller.inner", key, float(value))
    for table, values in (plant or {}).items():
        for key, value in values.items():
            edit.set(table, key, float(value))
    for table, key, value in settings:
        edit.set(table, key, value)
    edit.drop("uncertainty")
    return edit.text(note=note)

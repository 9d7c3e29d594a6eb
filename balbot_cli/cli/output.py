"""The one writer of every output file and folder: atomic, checked before the work, cleaned up.

Rules (the same for ``report``, ``check --junit/--summary/--report``, ``design --write``,
``simulate --out``, ``analyze --out`` and every later command):

* :func:`check_file_target` / :func:`check_folder_target` refuse a target that cannot
  be written *before* anything is computed (one line naming the option and the path).
* :func:`write_file` writes a temporary file beside the target and renames it over
  the target (``os.replace``): a reader sees the old file or the new one, never half.
  A symlink target is written through (the link is kept).
* :func:`write_folder` produces every file of a folder into a hidden temporary folder
  inside the target first; only when all exist are they renamed into place, one atomic
  rename each. Other files in the folder are kept. A producer that fails (a figure that
  cannot be drawn, a full disk) replaces nothing; folders created for the output are
  removed again while empty.
* Missing parent folders are created (a decision of the product owner).
* Every failure is a :class:`OutputError` (exit 2) with one line: the option, the path
  and what went wrong. Temporary files and folders are removed on any exit, SIGTERM
  included (:func:`terminate_cleanly` turns SIGTERM into a normal unwinding).
"""

from __future__ import annotations

import os
import shutil
import signal
import tempfile
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from types import FrameType

from ..errors import ConfigError

__all__ = [
    "OutputError",
    "Producer",
    "check_file_target",
    "check_folder_target",
    "terminate_cleanly",
    "write_file",
    "write_folder",
]

Producer = Callable[[], bytes | str]
"""Makes one file's content (``str`` is written as UTF-8)."""


class OutputError(ConfigError):
    """An output file or folder cannot be written (exit 2, one line)."""


def _why(exc: BaseException) -> str:
    if isinstance(exc, OSError):
        return exc.strerror or str(exc)
    text = str(exc).replace("\n", " ").strip()
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _label(option: str | None, path: Path) -> str:
    return f"{option} {path}" if option else str(path)


def _existing_ancestor(path: Path) -> Path:
    probe = path.absolute()
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    return probe


def check_file_target(option: str | None, path: Path | str | None) -> None:
    """Refuse a file path that cannot be written, before any work (:class:`OutputError`).

    A missing parent folder is fine (it will be created) as long as its nearest
    existing ancestor is a writable folder.
    """
    if path is None:
        return
    path = Path(path)
    where = _label(option, path)
    if path.is_dir():
        raise OutputError(f"{where}: is a folder, expected a file path")
    probe = _existing_ancestor(path.parent)
    if not probe.is_dir():
        raise OutputError(f"{where}: {probe} is not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise OutputError(f"{where}: folder {probe} is not writable")
    if path.exists() and not os.access(path, os.W_OK):
        raise OutputError(f"{where}: the file is not writable")


def check_folder_target(option: str | None, path: Path | str | None) -> None:
    """Refuse a folder path that cannot be written, before any work (:class:`OutputError`)."""
    if path is None:
        return
    path = Path(path)
    where = _label(option, path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"{where}: exists and is not a folder")
    probe = _existing_ancestor(path)
    if not probe.is_dir():
        raise OutputError(f"{where}: {probe} is not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise OutputError(f"{where}: folder {probe} is not writable")


def _missing_folders(path: Path) -> list[Path]:
    """The folders from ``path`` up that do not exist yet, deepest first."""
    out = []
    p = path.absolute()
    while not p.exists() and p != p.parent:
        out.append(p)
        p = p.parent
    return out


def _remove_empty(folders: list[Path]) -> None:
    for folder in folders:  # deepest first; only while empty
        try:
            folder.rmdir()
        except OSError:
            break


def _as_bytes(content: bytes | str) -> bytes:
    return content.encode("utf-8") if isinstance(content, str) else bytes(content)


def write_file(path: Path | str, content: bytes | str | Producer, *, option: str | None = None) -> None:
    """Write one file atomically (see the module notes).

    Parameters
    ----------
    path : path
        The target; a symlink is written through. Missing parent folders are created.
    content : bytes, str or callable
        The content, or a producer called after the temporary file exists (its failure
        leaves the target as it was).
    option : str or None
        The option that named the path, for messages (e.g. ``"--junit"``).

    Raises
    ------
    OutputError
        One line naming the option, the path and the reason.
    """
    path = Path(path)
    where = _label(option, path)
    target = Path(os.path.realpath(path))  # write through a symlink, keep the link
    created = _missing_folders(target.parent)
    tmp: str | None = None
    done = False
    try:
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
        except OSError as exc:
            raise OutputError(f"{where}: cannot write: {_why(exc)}") from None
        try:
            data = _as_bytes(content() if callable(content) else content)
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
            os.chmod(tmp, (target.stat().st_mode & 0o777) if target.exists() else 0o644)
            os.replace(tmp, target)
            done = True
        except OutputError:
            raise
        except (OSError, ValueError, RuntimeError, TypeError, MemoryError) as exc:
            raise OutputError(f"{where}: cannot write: {_why(exc)}") from None
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
        if not done:
            _remove_empty(created)


def write_folder(
    out_dir: Path | str,
    files: Mapping[str, bytes | str | Producer],
    *,
    option: str | None = "--out",
) -> list[Path]:
    """Write several files into a folder, all or nothing (see the module notes).

    Parameters
    ----------
    out_dir : path
        The folder (created with its missing parents).
    files : mapping of name to content or producer
        File names (no folders) in the order they are produced.
    option : str or None
        The option that named the folder, for messages.

    Returns
    -------
    list of pathlib.Path
        The written files, in order.

    Raises
    ------
    OutputError
        One line; nothing in ``out_dir`` was replaced (unless a rename itself fails
        part-way, when each file is still either the old or the new one).
    """
    out = Path(out_dir)
    where = _label(option, out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{where}: exists and is not a folder")
    for name in files:
        if not name or Path(name).name != name or name.startswith("."):
            raise ValueError(f"output file name {name!r} must be a plain file name")
    created = _missing_folders(out)
    tmp: Path | None = None
    done = False
    try:
        try:
            out.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(prefix=".balbot-", dir=out))
        except OSError as exc:
            raise OutputError(f"{where}: cannot write there: {_why(exc)}") from None
        current = ""
        try:
            for name, content in files.items():
                current = name
                data = _as_bytes(content() if callable(content) else content)
                (tmp / name).write_bytes(data)
                os.chmod(tmp / name, 0o644)
            current = ""
            for name in files:
                os.replace(tmp / name, out / name)
            done = True
        except OutputError:
            raise
        except (OSError, ValueError, RuntimeError, TypeError, MemoryError) as exc:
            what = f" {current}" if current else ""
            raise OutputError(f"{where}: cannot write{what}: {_why(exc)}") from None
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        if not done:
            _remove_empty(created)
    return [out / name for name in files]


class Terminated(BaseException):
    """Raised in the main thread on SIGTERM so that ``finally`` blocks clean up."""


@contextmanager
def terminate_cleanly() -> Iterator[None]:
    """Within this block SIGTERM unwinds like Ctrl-C (temporary outputs are removed).

    Outside the main thread (where signals cannot be set) it does nothing.
    """

    def handler(signum: int, frame: FrameType | None) -> None:
        raise Terminated()

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)

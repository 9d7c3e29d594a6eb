"""A config, and every data file it refers to, as they were at a git revision.

``balbot check --baseline-ref REV`` judges a pull request against the config at REV. A
waypoint file edited in the work tree but not committed must not leak into the
baseline: :func:`config_at_revision` gives the config's text and a reader that takes
every data file from the same revision (``git show REV:path``).
"""

from __future__ import annotations

import subprocess
from collections.abc import Callable
from pathlib import Path

from ..errors import ConfigError

__all__ = ["AbsentAtRevision", "config_at_revision"]


def _git(cwd: Path, ref: str, what: str, *args: str) -> str:
    try:
        proc = subprocess.run(["git", "-C", str(cwd), *args], capture_output=True, text=True, check=False)
    except OSError as exc:
        raise ConfigError(f"--baseline-ref {ref}: cannot run git: {exc.strerror or exc}") from None
    if proc.returncode != 0:
        msg = " ".join(line.strip() for line in proc.stderr.strip().splitlines()) or f"exit code {proc.returncode}"
        raise ConfigError(f"--baseline-ref {ref}: {what}: git says: {msg}")
    return proc.stdout


class AbsentAtRevision(ConfigError):
    """The config file itself does not exist at the revision: there is no baseline (the
    pull request that adds it). Its message says so in one line."""


def config_at_revision(config: str | Path, ref: str) -> tuple[str, str, Path, Callable[[Path], str]]:
    """``(text, label, folder, read_file)`` of ``config`` at git revision ``ref``.

    ``read_file(path)`` returns a data file's text at the same revision (paths as the
    config loader builds them: absolute, or under ``folder``).

    Raises
    ------
    AbsentAtRevision
        When the revision exists but has no such file (the commit that adds the config).
    ConfigError
        When the folder is not in a git work tree, the revision does not exist, or a
        file the config reads is not in that revision; the message names the revision,
        the file and what git said.
    """
    path = Path(config).resolve()
    folder = path.parent
    where = f"cannot read {path.name} at {ref}"
    top = Path(_git(folder, ref, f"{where}: {folder} is not in a git work tree", "rev-parse", "--show-toplevel"))
    top = Path(str(top).strip()).resolve()
    rel_config = path.relative_to(top).as_posix() if path.is_relative_to(top) else str(path)
    where = f"cannot read {rel_config} at {ref}"
    commit = _git(
        folder,
        ref,
        f"{where}: no such revision in the repository {top}",
        "rev-parse",
        "--verify",
        "--end-of-options",
        f"{ref}^{{commit}}",
    ).strip()

    def show(p: Path) -> tuple[str, str]:
        p = Path(p).resolve()
        try:
            rel = p.relative_to(top).as_posix()
        except ValueError:
            raise ConfigError(
                f"--baseline-ref {ref}: {p} is outside the repository {top}, so it has no version at {ref}"
            ) from None
        return _git(folder, ref, f"{rel} does not exist at {ref} ({commit[:12]})", "show", f"{commit}:{rel}"), rel

    probe = subprocess.run(
        ["git", "-C", str(folder), "cat-file", "-e", f"{commit}:{rel_config}"], capture_output=True, check=False
    )
    if probe.returncode != 0 and path.is_relative_to(top):
        raise AbsentAtRevision(f"--baseline-ref {ref}: {rel_config} does not exist at {ref} ({commit[:12]})")
    text, rel = show(path)

    def read_file(p: Path) -> str:
        return show(p)[0]

    return text, f"{rel}@{ref}", folder, read_file

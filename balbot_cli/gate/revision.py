"""A config file as it was at a git revision (``balbot check --baseline-ref``)."""

from __future__ import annotations

import subprocess
from pathlib import Path

from ..errors import ConfigError

__all__ = ["config_at_revision"]


def config_at_revision(config: str, ref: str) -> tuple[str, str, Path]:
    """Text of ``config`` at git revision ``ref``: ``(text, label, folder)``.

    Raises
    ------
    ConfigError
        When the file is not in a git work tree, or the revision or the file at that
        revision does not exist.
    """
    path = Path(config).resolve()

    def git(*args: str) -> str:
        try:
            proc = subprocess.run(
                ["git", "-C", str(path.parent), *args],
                capture_output=True,
                text=True,
                check=False,
            )
        except OSError as exc:
            raise ConfigError(f"--baseline-ref {ref}: cannot run git: {exc.strerror}") from None
        if proc.returncode != 0:
            msg = (proc.stderr.strip().splitlines() or ["git failed"])[-1]
            raise ConfigError(f"--baseline-ref {ref}: {msg}")
        return proc.stdout

    top = Path(git("rev-parse", "--show-toplevel").strip())
    rel = path.relative_to(top.resolve()).as_posix()
    git("rev-parse", "--verify", "--quiet", f"{ref}^{{commit}}")
    text = git("show", f"{ref}:{rel}")
    return text, f"{rel}@{ref}", path.parent

"""``balbot validate``: lint a config file and summarise it."""

from __future__ import annotations

import typer

from ..common import ConfigOption, guarded, load


def validate(config: ConfigOption = None) -> None:
    """Load a balbot.toml, report the first error (exit 2), else summarise it."""

    def run() -> None:
        from ...present.config_text import config_summary

        cfg = load(config)
        typer.echo(config_summary(cfg))

    guarded(run)

"""The command-line layer: ``balbot`` and its subcommands, a thin shell over the layers below.

Heavy modules (scipy, control, matplotlib) are imported inside the commands, so that
``balbot --help`` starts fast.
"""

from .app import app, main

__all__ = ["app", "main"]

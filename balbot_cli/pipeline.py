"""The one pipeline behind ``report`` and ``check``: config -> design -> analysis -> runs."""

from __future__ import annotations

from .design import resolve_gains

__all__ = ["resolve_gains"]

"""The one pipeline behind ``report`` and ``check``: config -> design -> analysis -> runs."""

from __future__ import annotations

from .config import Config
from .design import InnerGains, inner_loop_gains

__all__ = ["resolve_gains"]


def resolve_gains(config: Config) -> InnerGains:
    """The inner-loop gains of a config: given directly, or placed from its poles (eq. 39)."""
    inner = config.controller.inner
    if inner.poles is not None:
        return inner_loop_gains(config.robot, inner.poles)
    return InnerGains(k10=inner.k10, k11=inner.k11, k20=inner.k20)

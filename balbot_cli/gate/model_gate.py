"""What the gate says about ``[model_validation]`` beyond its rows.

The rows themselves (``model:<log>: min_model_fit``) are judged with the other
requirements (:mod:`.requirements`). A config that names logs of its robot but sets no
model requirement has them replayed and judged by nothing: :func:`model_validation_warnings`
says so, on stderr, without failing the gate.
"""

from __future__ import annotations

from ..catalogue import keys
from ..config import Config

__all__ = ["model_validation_warnings"]


def model_validation_warnings(cfg: Config) -> list[str]:
    """A warning when ``[model_validation]`` names logs and ``[requirements]`` no model-scope limit."""
    mv = cfg.model_validation
    if mv is None or not mv.logs:
        return []
    model_keys = keys(scope="model")
    if any(cfg.requirements.get(k) is not None for k in model_keys):
        return []
    return [
        f"{cfg.source}: [model_validation] names {len(mv.logs)} log(s) but [requirements] sets no "
        f"{' or '.join(model_keys)}: the gate does not judge how well [robot] explains them "
        "(set it a few percent below the fit balbot identify reports; docs/identify.md)"
    ]

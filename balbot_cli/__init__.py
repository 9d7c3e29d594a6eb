"""balbot: analysis, design and CI gating for two-wheeled self-balancing robots.

Implements the model and cascade controller of "Tracking control of a balancing
robot - a model-based approach" (Hamel's equations, eqs. 1-39 of the paper).
"""

__version__ = "0.1.0"

__all__ = ["__version__"]

"""Linear analysis of the cascade: loops, margins, Nyquist, root loci, sampled loops,
and the whole cascade linearised.

A pure core layer: frozen dataclasses holding read-only numpy arrays; no printing, no
files, no matplotlib. The modules, from the bottom up:

``kernel``     a loop ``L = C (sI - A)^-1 B`` broken at a plant input; poles, stability
``loops``      the robot's two loops (tilt/velocity at u2, yaw at u1)
``sampled``    the loops run by a sampled controller (ZOH, exact input delay)
``firmware_loop`` the loops as the firmware runs them (filter, measurement path, delay)
``frequency``  frequency responses, crossover frequencies
``nyquist``    Nyquist curve and encirclements
``margins``    gain, phase, delay and disk margins, peak |S|, |T|
``rootlocus``  root loci with pinned gains (branches by python-control, on demand)
``cascade``    the whole nonlinear closed loop linearised about tracking a line
               (exact Jacobian: ``cascade_jacobian``)
``run``        all of it for one design
``serialize``  JSON-ready values
``systems``    the loops as linear systems with named signals (``control.StateSpace``)
"""

from .cascade import (
    ALONG_TRACK_STATES,
    CASCADE_STATES,
    CascadeAnalysis,
    along_track_eigenvalues,
    along_track_matrix,
    cascade_analysis,
)
from .cascade_jacobian import cascade_matrices
from .firmware_loop import (
    FirmwareModel,
    firmware_cascade_loops,
    firmware_cascade_matrices,
    firmware_model,
    firmware_tilt_loop,
    firmware_yaw_loop,
)
from .frequency import frequency_grid, frequency_response
from .kernel import Loop, closed_loop_poles
from .loops import tilt_gain_loop, tilt_loop, yaw_loop
from .margins import Boundary, LoopAnalysis, Margins, analyze_loop, critical_delay, margins, stability_boundaries
from .nyquist import NyquistCurve, nyquist_curve
from .rootlocus import RootLocus, root_locus
from .run import Analysis, analyze
from .sampled import sampled_loop
from .serialize import as_dict, cascade_dict, loop_dict, margins_dict
from .systems import SYSTEMS_FORMAT, LinearSystem, as_statespace, loop_systems, statespaces

__all__ = [
    "ALONG_TRACK_STATES",
    "CASCADE_STATES",
    "SYSTEMS_FORMAT",
    "Analysis",
    "Boundary",
    "CascadeAnalysis",
    "FirmwareModel",
    "LinearSystem",
    "Loop",
    "LoopAnalysis",
    "Margins",
    "NyquistCurve",
    "RootLocus",
    "along_track_eigenvalues",
    "along_track_matrix",
    "analyze",
    "analyze_loop",
    "as_dict",
    "as_statespace",
    "cascade_analysis",
    "cascade_dict",
    "cascade_matrices",
    "closed_loop_poles",
    "critical_delay",
    "firmware_cascade_loops",
    "firmware_cascade_matrices",
    "firmware_model",
    "firmware_tilt_loop",
    "firmware_yaw_loop",
    "frequency_grid",
    "frequency_response",
    "loop_dict",
    "loop_systems",
    "margins",
    "margins_dict",
    "nyquist_curve",
    "root_locus",
    "sampled_loop",
    "stability_boundaries",
    "statespaces",
    "tilt_gain_loop",
    "tilt_loop",
    "yaw_loop",
]

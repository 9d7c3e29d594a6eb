"""Root loci with pinned gains (python-control computes the loci; the boundaries are ours).

Everything but the branches themselves (the gains, the crossings of the stability
boundary, the stable interval, the open-loop poles and zeros) comes from
:func:`~balbot_cli.analysis.margins.stability_boundaries` and eigenvalues, without
python-control. The branches (:attr:`RootLocus.loci`, ``control.root_locus_map``) are
computed, and python-control imported (slow: ``benchmarks/bench_commands.py``), only
when something reads them:
the root-locus figures.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .kernel import Loop, _is_stable, _ro, closed_loop_poles
from .margins import Boundary, _stable_interval, stability_boundaries

__all__ = ["RootLocus", "locus_branches", "root_locus"]


@dataclass(frozen=True, kw_only=True)
class RootLocus:
    """Closed-loop poles of ``A - kappa B C`` over a pinned set of gains.

    Attributes
    ----------
    name : str
        What is scaled: ``kappa`` (all tilt gains), ``k10``, ``k11``, ``k20`` or ``k``.
    nominal_gain : float
        The design value of the scaled gain at kappa = 1 (1 for the overall scale; N m/rad,
        N m s/rad, N m s/m or 1/s for a single gain).
    gains : numpy.ndarray
        kappa values, log-spaced, with 1 and values around every boundary crossing.
    open_loop_poles, open_loop_zeros : numpy.ndarray of complex
        Poles and finite zeros of the scaled loop L.
    design_poles : numpy.ndarray of complex
        Closed-loop poles at kappa = 1.
    crossings : tuple of Boundary
        Where the locus crosses the stability boundary.
    lower, upper : Boundary or None
        The crossings that limit the stable interval around kappa = 1 (these are the
        lower and upper gain margins of the loop).
    discrete : bool
        Loci in the z-plane.
    loop : Loop
        The loop whose gain is scaled (for :attr:`loci`).
    """

    name: str
    nominal_gain: float
    gains: np.ndarray
    open_loop_poles: np.ndarray
    open_loop_zeros: np.ndarray
    design_poles: np.ndarray
    crossings: tuple[Boundary, ...]
    lower: Boundary | None
    upper: Boundary | None
    discrete: bool = False
    loop: Loop = field(repr=False, compare=False)

    @cached_property
    def loci(self) -> np.ndarray:
        """Closed-loop poles at each kappa of :attr:`gains`, shape (len(gains), n), complex, 1/s or z.

        Computed on first use by :func:`locus_branches` (python-control), then kept.
        """
        return locus_branches(self.loop, self.gains)


def locus_branches(loop: Loop, gains: np.ndarray) -> np.ndarray:
    """The branches of the root locus: closed-loop poles of ``A - kappa B C`` at each gain.

    Parameters
    ----------
    loop : Loop
        The loop; kappa scales its controller row C.
    gains : array_like
        kappa values (dimensionless).

    Returns
    -------
    numpy.ndarray, shape (len(gains), n), complex
        ``control.root_locus_map(loop.to_control(), gains).loci`` (python-control orders
        the poles along continuous branches), read-only; 1/s or z.
    """
    import control

    data = control.root_locus_map(loop.to_control(), gains=np.asarray(gains, dtype=float))
    return _ro(np.asarray(data.loci), complex)


def _pinned_gains(bounds: Sequence[Boundary], n: int = 500) -> np.ndarray:
    ks = [b.kappa for b in bounds]
    lo = min([1e-2, *[k / 20 for k in ks]])
    hi = max([1e2, *[k * 20 for k in ks]])
    g: list[np.ndarray | list[float]] = [np.logspace(np.log10(lo), np.log10(hi), n), [1.0]]
    for k in ks:
        g.append(k * (1.0 + np.array([-1e-2, -1e-3, 0.0, 1e-3, 1e-2])))
    g.append(np.geomspace(0.5, 2.0, 101))  # resolve the neighbourhood of the design
    return np.unique(np.concatenate(g))


def root_locus(loop: Loop, nominal_gain: float = 1.0, gains: np.ndarray | None = None) -> RootLocus:
    """Root locus of a loop against its gain scale kappa, with pinned gains.

    Parameters
    ----------
    loop : Loop
        The loop; kappa scales its controller row C.
    nominal_gain : float, default 1
        Design value of the scaled gain (for labelling).
    gains : array_like or None
        kappa values; by default a deterministic log-spaced set (1e-2 .. 1e2, widened to
        include every crossing) plus kappa = 1 and points at +-0.1 %, +-1 % around each
        crossing. python-control's heuristic gain choice is never used.

    Needs no python-control: the branches (:attr:`RootLocus.loci`) are computed when
    first read.
    """
    bounds = stability_boundaries(loop)
    g = _pinned_gains(bounds) if gains is None else np.asarray(gains, dtype=float)
    zeros = loop.zeros()
    lower, upper = _stable_interval(loop, bounds) if _is_stable(loop) else (None, None)
    return RootLocus(
        name=loop.name,
        nominal_gain=float(nominal_gain),
        gains=_ro(g),
        open_loop_poles=_ro(np.linalg.eigvals(loop.A), complex),
        open_loop_zeros=_ro(zeros, complex),
        design_poles=closed_loop_poles(loop),
        crossings=bounds,
        lower=lower,
        upper=upper,
        discrete=loop.discrete,
        loop=loop,
    )

"""The analysed loops as linear systems with named, unit-carrying signals.

Each loop of :mod:`.loops`, :mod:`.sampled` and :mod:`.cascade` becomes a
:class:`LinearSystem` ``x' = A x + B u, y = C x + D u`` (``x[k+1] = ...`` for a sampled
one, sample time ``dt``) whose input is the plant input the loop is broken at and whose
output is the controller's feedback signal: the loop is closed by ``u = -y`` (negative
unity feedback), so ``L = C (sI - A)^-1 B`` is the loop transfer function the margins
describe and ``A - B C`` the closed loop. :func:`as_statespace` turns one into a
``control.StateSpace`` with the same names (python-control is imported only there).

Systems (keys of :func:`loop_systems`):

``tilt``            eq. (31) broken at u2 (N m); states alpha, alpha', v.
``yaw``             theta'' = w broken at u1; after eq. (27) the input is w (rad/s^2).
``tilt_sampled``    the tilt loop under a ZOH controller at the sample time, with the
``yaw_sampled``     input-delay states u[k-1], ... (only when a sample time is set).
``cascade``         the whole linearised cascade with both plant inputs (u1, u2, N m)
                    broken: ``A = J + B K``, ``C = K``; closing ``u = -y`` gives J.
``cascade_closed``  the closed cascade J with the two plant inputs as disturbance
                    inputs and all seven error coordinates as outputs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .kernel import Loop, _ro
from .run import Analysis

__all__ = ["SYSTEMS_FORMAT", "LinearSystem", "as_statespace", "loop_systems", "statespaces"]

SYSTEMS_FORMAT = "balbot-systems/1"
"""Format tag of the exported systems (``balbot analyze --export``)."""

_TILT_STATES = (("alpha", "rad"), ("alpha_dot", "rad/s"), ("v", "m/s"))
_YAW_STATES = (("theta_dot", "rad/s"),)
_CASCADE_STATES = (
    ("e_along", "m"),
    ("e_cross", "m"),
    ("e_theta", "rad"),
    ("alpha", "rad"),
    ("alpha_dot", "rad/s"),
    ("e_v", "m/s"),
    ("theta_dot", "rad/s"),
)


@dataclass(frozen=True, kw_only=True)
class LinearSystem:
    """``x' = A x + B u, y = C x + D u`` (or its sampled form) with named signals.

    Attributes
    ----------
    name : str
        Key of the system (``tilt``, ``yaw``, ``tilt_sampled``, ...).
    description : str
        What it is and where the loop is broken, in words.
    A, B, C, D : numpy.ndarray
        The matrices (read-only), shapes (n, n), (n, m), (p, n), (p, m).
    dt : float or None
        Sample time, s; ``None`` for a continuous system.
    states, inputs, outputs : tuple of str
        Signal names.
    state_units, input_units, output_units : tuple of str
        Their SI units.
    feedback : str
        How the loop is closed (``"u = -y"``) or ``"closed"``.
    """

    name: str
    description: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float | None
    states: tuple[str, ...]
    state_units: tuple[str, ...]
    inputs: tuple[str, ...]
    input_units: tuple[str, ...]
    outputs: tuple[str, ...]
    output_units: tuple[str, ...]
    feedback: str = "u = -y"

    def __post_init__(self) -> None:
        n, m, p = len(self.states), len(self.inputs), len(self.outputs)
        shapes = {"A": (n, n), "B": (n, m), "C": (p, n), "D": (p, m)}
        for key, shape in shapes.items():
            arr = np.asarray(getattr(self, key), dtype=float).reshape(shape)
            object.__setattr__(self, key, _ro(arr))
        if (len(self.state_units), len(self.input_units), len(self.output_units)) != (n, m, p):
            raise ValueError(f"{self.name}: one unit per signal expected")

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready values (matrices as nested lists, ``dt`` null when continuous)."""
        return {
            "description": self.description,
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "C": self.C.tolist(),
            "D": self.D.tolist(),
            "dt": self.dt,
            "states": list(self.states),
            "state_units": list(self.state_units),
            "inputs": list(self.inputs),
            "input_units": list(self.input_units),
            "outputs": list(self.outputs),
            "output_units": list(self.output_units),
            "feedback": self.feedback,
        }


def _from_loop(
    name: str,
    loop: Loop,
    states: tuple[tuple[str, str], ...],
    u: tuple[str, str],
) -> LinearSystem:
    """A SISO loop as a system: input the broken plant input, output the fed-back signal."""
    extra = loop.order - len(states)
    names = [s for s, _ in states] + [f"{u[0]}[k-{i}]" for i in range(1, extra + 1)]
    units = [s for _, s in states] + [u[1]] * extra
    return LinearSystem(
        name=name,
        description=f"{loop.description}; closed by {u[0]} = -y",
        A=loop.A,
        B=loop.B,
        C=loop.C,
        D=np.zeros((1, 1)),
        dt=loop.dt,
        states=tuple(names),
        state_units=tuple(units),
        inputs=(u[0],),
        input_units=(u[1],),
        outputs=(f"y_{u[0]}",),
        output_units=(u[1],),
    )


def loop_systems(analysis: Analysis) -> dict[str, LinearSystem]:
    """Every analysed loop of ``analysis`` as a :class:`LinearSystem` (see the module notes).

    Parameters
    ----------
    analysis : Analysis
        The result of :func:`~balbot_cli.analysis.analyze`.

    Returns
    -------
    dict of str to LinearSystem
        ``tilt``, ``yaw``; ``tilt_sampled``, ``yaw_sampled`` when a sample time was set;
        ``cascade`` and ``cascade_closed`` when the cascade was analysed.
    """
    u2 = ("u2", "N m")
    w = ("w", "rad/s^2")
    out = {
        "tilt": _from_loop("tilt", analysis.tilt.loop, _TILT_STATES, u2),
        "yaw": _from_loop("yaw", analysis.yaw.loop, _YAW_STATES, w),
    }
    if analysis.tilt_sampled is not None and analysis.yaw_sampled is not None:
        out["tilt_sampled"] = _from_loop("tilt_sampled", analysis.tilt_sampled.loop, _TILT_STATES, u2)
        out["yaw_sampled"] = _from_loop("yaw_sampled", analysis.yaw_sampled.loop, _YAW_STATES, w)
    c = analysis.cascade
    if c.available and c.input_matrix.size:
        J, Bu, K = np.asarray(c.jacobian), np.asarray(c.input_matrix), np.asarray(c.feedback)
        names = tuple(s for s, _ in _CASCADE_STATES)
        units = tuple(s for _, s in _CASCADE_STATES)
        out["cascade"] = LinearSystem(
            name="cascade",
            description=(
                f"whole cascade linearised about tracking a line at {c.speed:g} m/s, both plant inputs "
                "u1 = tau1 - tau2, u2 = tau1 + tau2 broken (A = J + B K, C = K); closed by u = -y"
            ),
            A=J + Bu @ K,
            B=Bu,
            C=K,
            D=np.zeros((2, 2)),
            dt=None,
            states=names,
            state_units=units,
            inputs=("u1", "u2"),
            input_units=("N m", "N m"),
            outputs=("y_u1", "y_u2"),
            output_units=("N m", "N m"),
        )
        out["cascade_closed"] = LinearSystem(
            name="cascade_closed",
            description=(
                f"whole cascade linearised about tracking a line at {c.speed:g} m/s, closed (A = J); "
                "inputs: torques added at the plant inputs u1, u2; outputs: the error coordinates"
            ),
            A=J,
            B=Bu,
            C=np.eye(len(names)),
            D=np.zeros((len(names), 2)),
            dt=None,
            states=names,
            state_units=units,
            inputs=("du1", "du2"),
            input_units=("N m", "N m"),
            outputs=names,
            output_units=units,
            feedback="closed",
        )
    return out


def as_statespace(system: LinearSystem) -> Any:
    """The system as a ``control.StateSpace`` with named states, inputs and outputs.

    ``dt`` is python-control's: 0 for a continuous system, the sample time (s) for a
    sampled one. Units are not part of python-control's model; they stay in
    :class:`LinearSystem`.
    """
    import control

    return control.ss(
        np.array(system.A),
        np.array(system.B),
        np.array(system.C),
        np.array(system.D),
        0 if system.dt is None else system.dt,
        states=list(system.states),
        inputs=list(system.inputs),
        outputs=list(system.outputs),
        name=system.name,
    )


def statespaces(analysis: Analysis) -> dict[str, Any]:
    """:func:`loop_systems` as ``control.StateSpace`` objects (see :func:`as_statespace`)."""
    return {name: as_statespace(s) for name, s in loop_systems(analysis).items()}
